"""The tracker's settings: plain, typed values, checked when made.

The filter, cues, observe and body groups are each a shipped config's name
(``"partitioned_qrs"`` is conf/filter/partitioned_qrs.yaml), a path of a
user's YAML file, or the mapping itself (the keys of that conf/ group's files,
docs/filters.md, docs/cues.md, docs/observe.md); the body may also be a
BodySpec. Groups are read and checked when the tracker is built
(:func:`torchhmc.pipeline.tracker.build_tracker`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from torchhmc.errors import InputError
from torchhmc.filters.smoothing import parse_smoothing
from torchhmc.pipeline.auto_init import SearchKnobs
from torchhmc.pipeline.config_files import check_device
from torchhmc.pipeline.initial_pose import INIT_MODES

#: A config group's value: a shipped name, a user's YAML file, or its mapping.
Group = str | Path | Mapping[str, Any]


@dataclass(frozen=True)
class TrackerSettings:
    """What a tracker is built from (conf/track.yaml's options, by the same names).

    budget: likelihood evaluations per frame and run; runs: independent runs,
    one tensor; start: the frame tracking starts at (the initial pose is fitted
    there); init: ``ground_truth``, ``file`` (with ``init_file``, a YAML of
    DOF values in degrees and metres, or an .npz with ``pose``), ``auto`` (found
    in the images: torchhmc.pipeline.auto_init) or None (``ground_truth`` where
    the sequence has ground truth, else ``auto``); auto_init: the search of
    ``init=auto``, a :class:`torchhmc.pipeline.auto_init.SearchKnobs` (its
    particles, layers and spreads, each checked when made); init_noise:
    the initial particles' spread in units of the dynamics' std;
    dynamics_scale: multiplies the filter's random walk (and refine stage);
    device: ``cpu``, ``cuda`` or ``cuda:N``; compile: the likelihood's
    kernel through torch.compile (its ``torch-compile`` backend, whatever
    ``cues.backend`` says); smooth: the offline smoother over the stored clouds,
    ``none``, ``ffbs`` or ``lag:N`` (a string or a
    :class:`torchhmc.filters.smoothing.Smoothing`; docs/tracking.md). ``sources``
    names where a group given as a mapping came from (an app passes the file
    Hydra read), and ``origin`` the settings themselves, for error messages.
    """

    filter: Group = "partitioned_annealed"
    budget: int = 1000
    runs: int = 1
    cues: Any = "all_edges"  # a Group or a torchhmc.cues.likelihood.CueSettings
    observe: Group = "default"
    body: Any = "cones22"  # a Group or a torchhmc.body.spec.BodySpec
    start: int = 0
    init: str | None = None
    init_file: str | Path | None = None
    auto_init: SearchKnobs = field(default_factory=SearchKnobs)
    init_noise: float = 1.0
    dynamics_scale: float = 1.0
    device: str = "cpu"
    compile: bool = False
    smooth: Any = "none"  # a str or a torchhmc.filters.smoothing.Smoothing
    sources: Mapping[str, str] = field(default_factory=dict)
    origin: str = "settings"

    def __post_init__(self) -> None:
        for key, minimum in (("budget", 1), ("runs", 1), ("start", 0)):
            value = getattr(self, key)
            if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
                raise InputError(
                    self.origin, key, f"got {value!r}, expected an integer >= {minimum}"
                )
        for key, positive in (("init_noise", False), ("dynamics_scale", True)):
            value = getattr(self, key)
            if (
                isinstance(value, bool)
                or not isinstance(value, int | float)
                or not math.isfinite(value)
                or value < 0
                or (positive and value == 0)
            ):
                bound = "> 0" if positive else ">= 0"
                raise InputError(self.origin, key, f"got {value!r}, expected a number {bound}")
        if self.init is not None and self.init not in INIT_MODES:
            raise InputError(
                self.origin,
                "init",
                f"got {self.init!r}, expected one of {list(INIT_MODES)} or null",
            )
        if self.init == "file" and self.init_file is None:
            raise InputError(
                self.origin,
                "init_file",
                "init=file needs init_file=PATH (YAML of DOF values or .npz)",
            )
        if not isinstance(self.auto_init, SearchKnobs):
            raise InputError(
                self.origin,
                "auto_init",
                f"got {self.auto_init!r}, expected a torchhmc.pipeline.auto_init.SearchKnobs",
            )
        if not isinstance(self.compile, bool):
            raise InputError(self.origin, "compile", f"got {self.compile!r}, expected a bool")
        check_device(str(self.device), self.origin)
        parse_smoothing(self.smooth, self.origin)
