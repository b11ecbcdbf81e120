"""A study job's settings: conf/evaluate.yaml's options as plain, checked values.

A job of ``torchhmc-evaluate`` is the tracker's settings
(:class:`torchhmc.pipeline.settings.TrackerSettings`: budget, runs, start, init,
auto_init, ...) plus what the study adds, :class:`StudyJob`: the results folder,
the clip or folder tracked, the blocks of renderings, the criteria's settings,
the job's label and what is logged. Each field's check is declared with it
(torchhmc.field_checks); the checks across fields (renderings against runs, the
block seeds' range, the label as a file name) are in ``__post_init__``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass
from typing import Any

import torch

from torchhmc.atomic import check_name
from torchhmc.errors import InputError
from torchhmc.evaluate.blocks import block_seed
from torchhmc.evaluate.cell import Cell
from torchhmc.evaluate.metrics import MetricSettings
from torchhmc.field_checks import (
    MAX_SEED,
    SEED,
    boolean,
    check_fields,
    checked,
    instance_of,
    integer,
    optional,
    required,
)
from torchhmc.pipeline.settings import TrackerSettings
from torchhmc.threads import THREADS

#: ``data``: what the job tracks (unset: it has nothing to track).
_DATA = required(
    "data",
    "a clip's name or a sequence folder",
    unset="no sequence: pick a study= preset or pass data=NAME|DIR",
)
#: The tracker's options a job's fingerprint holds as the config gave them (so that the
#: fingerprints of studies made before stay the same).
FINGERPRINT_OPTIONS = ("budget", "runs", "seed", "start", "frames", "init", "init_noise")
#: Config keys added after studies were recorded, by group, with the value that does what
#: the group did before the key existed: at that value a key is left out of the job's
#: fingerprint, so a study made before it resumes (and its records pair) as it was.
LATER_GROUP_KEYS: dict[str, dict[str, Any]] = {
    "cues": {"silhouette_beyond_image": "outside"},
    "filter": {"reseed_from": "limits"},
    # init=auto's knobs (in the fingerprint with init=auto only): the first frame's vote
    "auto_init": {"face_frames": 1},
}


def _without_later_keys(groups: Mapping[str, Any]) -> dict[str, Any]:
    """``groups`` with each :data:`LATER_GROUP_KEYS` key left out where it has its old value."""
    out = dict(groups)
    for group, keys in LATER_GROUP_KEYS.items():
        node = out.get(group)
        if isinstance(node, Mapping):
            out[group] = {k: v for k, v in node.items() if k not in keys or keys[k] != v}
    return out


@dataclass(frozen=True)
class StudyJob:
    """One study job (one Hydra multirun job: a cell of the preset's grid).

    tracker: the tracker's settings (its ``runs`` are the job's runs, split into
    ``renderings`` blocks, each tracked on its own rendering of the clip:
    torchhmc.evaluate.blocks); out: the study folder; data: a clip named in
    ``sequences`` or a sequence folder; seed: the runs' streams; frames: how many
    from ``tracker.start`` (None: to the end); label: a suffix of the job's name;
    sequences_dir: where the clips are rendered; mocap: the recordings' folder
    (None: ../shared/data/mocap); sequences: the study's clips by name (each
    checked by :class:`torchhmc.synth.clips.ClipRequest` when read); metrics:
    the criteria's settings; threads: the pools' size; search_diagnostic,
    tensorboard, progress: what is measured and logged. ``origin`` names the
    config in error messages.
    """

    tracker: TrackerSettings = checked(
        instance_of(TrackerSettings, "a torchhmc.pipeline.settings.TrackerSettings")
    )
    out: str = checked(required("out", "FOLDER for the results"))
    data: str = checked(_DATA)
    renderings: int = checked(integer(minimum=1), 1)
    seed: int = checked(SEED, 0)
    frames: int | None = checked(optional(integer(minimum=1)), None)
    label: str | None = checked(optional(required("label", "a name suffix")), None)
    sequences_dir: str = checked(required("sequences_dir", "FOLDER"), "sequences")
    mocap: str | None = checked(optional(required("mocap", "FOLDER")), None)
    sequences: Mapping[str, Any] = checked(
        instance_of(Mapping, "a mapping of clips by name"), default_factory=dict
    )
    metrics: MetricSettings = checked(
        instance_of(MetricSettings, "a torchhmc.evaluate.metrics.MetricSettings"),
        default_factory=MetricSettings,
    )
    threads: int | None = checked(THREADS, None)
    search_diagnostic: bool = checked(boolean(), True)
    tensorboard: bool = checked(boolean(), True)
    progress: bool = checked(boolean(), True)
    origin: str = "settings"

    def __post_init__(self) -> None:
        check_fields(self, self.origin)
        runs, renderings, seed = self.tracker.runs, self.renderings, self.seed
        if renderings > runs:
            raise InputError(
                self.origin, "renderings", f"got {renderings}, expected at most runs={runs}"
            )
        if block_seed(seed, renderings, renderings - 1) > MAX_SEED:
            raise InputError(
                self.origin,
                "seed",
                f"got {seed} with renderings={renderings}, expected seed * renderings "
                f"<= {MAX_SEED - renderings + 1} "
                "(each rendering's runs take seed * renderings + k)",
            )
        if self.label is not None:
            check_name(self.label, self.origin, "label")

    def fingerprint_settings(
        self, identity: Any, groups: Mapping[str, Any], options: Mapping[str, Any]
    ) -> dict[str, Any]:
        """What the job's record is stamped with: the sequence's ``identity``, the config
        ``groups`` (filter, cues, observe, body, metrics as plain dicts; a key added since
        studies were recorded left out at its old value, :data:`LATER_GROUP_KEYS`) and the
        tracker's ``options`` as the config gave them (:data:`FINGERPRINT_OPTIONS`)."""
        tracker = self.tracker
        return {
            "sequence": identity,
            **_without_later_keys(groups),
            **{k: options.get(k) for k in FINGERPRINT_OPTIONS},
            "init_file": None if tracker.init_file is None else str(tracker.init_file),
            "dynamics_scale": float(tracker.dynamics_scale),
            # Only when set: the fingerprints of studies made before renderings stay the same.
            **({"renderings": self.renderings} if self.renderings > 1 else {}),
            # Only with init=auto (the one start they change): other studies' fingerprints stay.
            **(
                _without_later_keys({"auto_init": asdict(tracker.auto_init)})
                if tracker.init == "auto"
                else {}
            ),
        }

    def cell(self, names: tuple[str, str, str], span: tuple[int, int], **record: Any) -> Cell:
        """The job as the cell :func:`torchhmc.evaluate.cell.run_cell` runs: ``names`` are
        its record's key, the clip's and the filter's; ``span`` the frames [start, stop);
        ``record``: study, stamp, settings, inputs and source, as :class:`Cell` names them."""
        tracker = self.tracker
        return Cell(
            key=names[0],
            name=names[1],
            filter_name=names[2],
            budget=tracker.budget,
            runs=tracker.runs,
            seed=self.seed,
            renderings=self.renderings,
            start=span[0],
            stop=span[1],
            dynamics_scale=float(tracker.dynamics_scale),
            label=self.label,
            device=torch.device(tracker.device),
            diagnose=self.search_diagnostic,
            tensorboard=self.tensorboard,
            progress=self.progress,
            measure=self.metrics,
            **record,
        )
