"""The tracker's settings: plain, typed values, checked when made.

The filter, cues, observe and body groups are each a shipped config's name
(``"partitioned_qrs"`` is conf/filter/partitioned_qrs.yaml), a path of a
user's YAML file, or the mapping itself (the keys of that conf/ group's files,
docs/filters.md, docs/cues.md, docs/observe.md); the body may also be a
BodySpec. Groups are read and checked when the tracker is built
(:func:`torchhmc.pipeline.tracker.build_tracker`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from torchhmc.config_files import check_device
from torchhmc.errors import InputError
from torchhmc.field_checks import (
    SEED,
    boolean,
    check_fields,
    checked,
    instance_of,
    integer,
    number,
    one_of,
    optional,
    required,
)
from torchhmc.filters.smoothing import parse_smoothing
from torchhmc.initial_pose.auto_search import SearchKnobs
from torchhmc.initial_pose.choice import INIT_MODES
from torchhmc.threads import THREADS

#: A config group's value: a shipped name, a user's YAML file, or its mapping.
Group = str | Path | Mapping[str, Any]


@dataclass(frozen=True)
class TrackerSettings:
    """What a tracker is built from (conf/track.yaml's options, by the same names).

    budget: likelihood evaluations per frame and run; runs: independent runs,
    one tensor; start: the frame tracking starts at (the initial pose is fitted
    there); init: ``ground_truth``, ``file`` (with ``init_file``, a YAML of
    DOF values in degrees and metres, or an .npz with ``pose``), ``auto`` (found
    in the images: torchhmc.initial_pose.auto_search) or None (``ground_truth`` where
    the sequence has ground truth, else ``auto``); auto_init: the search of
    ``init=auto``, a :class:`torchhmc.initial_pose.auto_search.SearchKnobs` (its
    particles, layers and spreads, each checked when made); init_noise:
    the initial particles' spread in units of the dynamics' std;
    dynamics_scale: multiplies the filter's random walk (and refine stage);
    device: ``cpu``, ``cuda`` or ``cuda:N``; compile: the likelihood's
    kernel through torch.compile (its ``torch-compile`` backend, whatever
    ``cues.backend`` says); smooth: the offline smoother over the stored clouds,
    ``none``, ``ffbs``, ``lag:N``, ``passes:K`` (K tracking passes) or ``fit[:S[:W]]``
    (the estimate fitted to the silhouettes by S gradient steps; a string or a
    :class:`torchhmc.filters.smoothing.Smoothing`; docs/tracking.md); fit_move: after
    every frame's filter step, this many gradient steps of the estimate down the
    frame's silhouette cost, the cloud following where the cues agree (0: off;
    torchhmc.pipeline.fit_move); fit_move_every: the move on every this-many-th frame
    only (1: every frame), the first frame moved. ``sources``
    names where a group given as a mapping came from (an app passes the file
    Hydra read), and ``origin`` the settings themselves, for error messages.
    """

    filter: Group = "partitioned_annealed"
    budget: int = checked(integer(minimum=1), 1000)
    runs: int = checked(integer(minimum=1), 1)
    cues: Any = "all_edges"  # a Group or a torchhmc.cues.likelihood.CueSettings
    observe: Group = "default"
    body: Any = "cones22"  # a Group or a torchhmc.body.spec.BodySpec
    start: int = checked(integer(minimum=0), 0)
    init: str | None = checked(optional(one_of(INIT_MODES)), None)
    init_file: str | Path | None = checked(optional(instance_of((str, Path), "a path")), None)
    auto_init: SearchKnobs = checked(
        instance_of(SearchKnobs, "a torchhmc.initial_pose.auto_search.SearchKnobs"),
        default_factory=SearchKnobs,
    )
    init_noise: float = checked(number(minimum=0), 1.0)
    dynamics_scale: float = checked(number(above=0), 1.0)
    device: str = "cpu"  # checked in __post_init__ against the visible GPUs
    compile: bool = checked(boolean(), False)
    smooth: Any = "none"  # read by parse_smoothing in __post_init__
    fit_move: int = checked(integer(minimum=0), 0)
    fit_move_every: int = checked(integer(minimum=1), 1)
    sources: Mapping[str, str] = field(default_factory=dict)
    origin: str = "settings"

    def __post_init__(self) -> None:
        check_fields(self, self.origin)
        if self.init == "file" and self.init_file is None:
            raise InputError(
                self.origin,
                "init_file",
                "init=file needs init_file=PATH (YAML of DOF values or .npz)",
            )
        # the GPU asked for must be there, the smoother's spelling read: their own messages
        check_device(str(self.device), self.origin)
        parse_smoothing(self.smooth, self.origin)


@dataclass(frozen=True)
class TrackRun:
    """What one ``torchhmc-track`` run does beyond the tracker's settings (conf/track.yaml's
    other options, by the same names): data, the sequence folder or built-in name; out,
    the run folder (overwrite: replace one torchhmc made); seed, the runs' random
    streams; frames, how many from ``start`` (None: to the end); threads, the pools'
    size (None: the cores); search_diagnostic, fit_check, overlay, plot, tensorboard,
    progress: what is measured and written (docs/tracking.md)."""

    data: str = checked(required("data", "FOLDER or a built-in name"), "default")
    out: str = checked(required("out", "FOLDER"), "outputs/track")
    overwrite: bool = checked(boolean(), False)
    seed: int = checked(SEED, 0)
    frames: int | None = checked(optional(integer(minimum=1)), None)
    threads: int | None = checked(THREADS, None)
    search_diagnostic: bool = checked(boolean(), True)
    fit_check: bool = checked(boolean(), True)
    overlay: bool = checked(boolean(), True)
    plot: bool = checked(boolean(), True)
    tensorboard: bool = checked(boolean(), True)
    progress: bool = checked(boolean(), True)
    origin: str = "settings"

    def __post_init__(self) -> None:
        check_fields(self, self.origin)
