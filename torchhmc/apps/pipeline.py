"""What ``torchhmc-track`` and ``torchhmc-evaluate`` share: a tracker built from the config.

The body, filter, cues and observe groups, the budget and the number of runs
become the model sized to the subject, the likelihood, the particle filter,
the observer and the initial particles' prior.
"""

from __future__ import annotations

import math
import zipfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from omegaconf import DictConfig

from torchhmc.apps.common import (
    device_name,
    flag,
    group_node,
    group_source,
    number,
    pose_values,
    read_yaml,
)
from torchhmc.body.model import BodyModel
from torchhmc.body.spec import BodySpec
from torchhmc.cues.likelihood import Likelihood, cue_settings
from torchhmc.errors import InputError
from torchhmc.filters.base import ParticleFilter
from torchhmc.filters.dynamics import RandomWalk
from torchhmc.filters.registry import FILTERS, make_filter
from torchhmc.motion.retarget import retarget, subject_from_recording
from torchhmc.observe.observation import Observation, Observer, observer_for_sequence
from torchhmc.sequence.loader import Frame, Sequence
from torchhmc.tracking import FrameRecord, TrackResult, track, truth_poses


@dataclass
class Tracker:
    """Everything :func:`torchhmc.tracking.track` needs besides the sequence.

    prior_mean: (D,) the first pose, radians and metres; prior_std: (D,) the
    initial particles' spread.
    """

    model: BodyModel
    likelihood: Likelihood
    particle_filter: ParticleFilter
    observer: Observer
    prior_mean: torch.Tensor
    prior_std: torch.Tensor

    def track(
        self,
        seq: Sequence,
        runs: int,
        seed: int,
        start: int,
        stop: int | None,
        on_frame: Callable[[Frame, Observation, FrameRecord], None] | None = None,
        diagnose: bool = True,
        should_stop: Callable[[], bool] | None = None,
    ) -> TrackResult:
        """:func:`torchhmc.tracking.track` of ``seq`` frames [start, stop) with this tracker;
        with ground truth and ``diagnose``, the search diagnostic's scores too;
        ``should_stop`` ends it early (see there)."""
        reference = truth_poses(seq, self.model.spec, start, stop) if diagnose else None
        return track(
            seq,
            self.model,
            self.likelihood,
            self.particle_filter,
            self.observer,
            self.prior_mean,
            self.prior_std,
            runs,
            seed,
            start,
            stop,
            on_frame,
            reference,
            should_stop,
        )


def device_from_config(cfg: DictConfig, app: str) -> torch.device:
    """``device=cpu|cuda|cuda:N``, with a clear error when no such GPU is there."""
    return torch.device(device_name(cfg, app))


def build_tracker(
    cfg: DictConfig,
    choices: Any,
    spec: BodySpec,
    seq: Sequence,
    budget: int,
    runs: int,
    start: int,
    device: torch.device,
) -> Tracker:
    """The tracker for ``seq`` from the body, filter, cues and observe groups of ``cfg``."""
    if budget < 1 or runs < 1:
        raise InputError("config", "budget" if budget < 1 else "runs", "expected an integer >= 1")
    filter_cfg = group_node(cfg, "filter")
    filter_source = group_source("filter", choices)
    options = filter_options(filter_cfg, filter_source)
    cues = cue_settings(group_node(cfg, "cues"), group_source("cues", choices))
    init_noise = number(cfg, "init_noise", "config", minimum=0.0)
    dynamics_scale = (
        number(cfg, "dynamics_scale", "config", above=0.0) if "dynamics_scale" in cfg else 1.0
    )
    compiled = flag(cfg, "compile", "config")
    subject, pose = initial_pose(cfg, spec, seq, start)
    # The filter's partition set decides the partition-aware likelihood's stages too.
    subject = subject.with_partition_set(str(filter_cfg.get("partition_set", "paper")))
    model = BodyModel.from_spec(subject, device=device)
    dynamics = dynamics_from_config(
        {**filter_cfg.get("dynamics", {}), "limit_mode": filter_cfg.get("limit_mode", "clamp")},
        model,
        group_source("filter", choices),
        fps=float(seq.fps),
        scale=dynamics_scale,
    )
    likelihood = Likelihood(model, seq.rig, cues)
    if compiled:
        from torchhmc.body.geometry import use_compiled_kernels

        use_compiled_kernels()
    for key, option in CONVERTED_FILTER_KEYS.items():
        if key in filter_cfg:
            options[option] = refine_std_from_config(
                filter_cfg[key],
                model,
                filter_source,
                fps=float(seq.fps),
                scale=float(cfg.get("dynamics_scale", 1.0)),
            )
    partitions = [torch.tensor(dofs, device=device) for _, dofs in subject.partitions]
    particle_filter = make_filter(
        str(filter_cfg.get("name", choices.get("filter"))),
        budget,
        dynamics,
        likelihood,
        partitions,
        runs=runs,
        resampler=str(filter_cfg.get("resampler", "multinomial")),
        layers=int(filter_cfg.get("layers", 3)),
        **options,
    )
    observer = observer_for_sequence(
        group_node(cfg, "observe"), seq, device=device, source=group_source("observe", choices)
    )
    return Tracker(model, likelihood, particle_filter, observer, pose, dynamics.std * init_noise)


#: conf/filter's `dynamics` keys: the random walk's std per second of motion.
DYNAMICS_KEYS = ("translation_m_per_s", "root_rotation_deg_per_s", "rotation_deg_per_s")
#: Optional: the heading's own rate (the root's turn about the vertical), else the root's.
HEADING_KEY = "heading_deg_per_s"


#: conf/filter keys every filter reads; the rest are its constructor's own options.
COMMON_FILTER_KEYS = ("name", "resampler", "limit_mode", "dynamics", "layers", "partition_set")
#: conf/filter keys in physical units per second, turned into the constructor option
#: named here (per frame) by the sequence's frame rate; allowed where the filter takes it.
CONVERTED_FILTER_KEYS = {"refine_stage": "refine_std"}


def filter_options(raw: dict[str, Any], source: str) -> dict[str, Any]:
    """The filter's own options in conf/filter (``weighting``, ``sobol_seed``,
    ``survival``, ``noise_decay``, ...), checked against what its scheme and its
    noise source take (``FilterRecipe.options`` of torchhmc.filters.registry): an
    unknown key is refused, naming it and the keys the filter takes."""
    name = str(raw.get("name", ""))
    if name not in FILTERS:
        raise InputError(source, "filter.name", f"got {name!r}, expected one of {list(FILTERS)}")
    takes = FILTERS[name].options
    converted = [k for k, option in CONVERTED_FILTER_KEYS.items() if option in takes]
    own = [p for p in takes if p not in (*COMMON_FILTER_KEYS, *CONVERTED_FILTER_KEYS.values())]
    known = [*COMMON_FILTER_KEYS, *own, *converted]
    unknown = sorted(set(raw) - set(known))
    if unknown:
        raise InputError(
            source, f"filter.{unknown[0]}", f"unknown option of {name}, expected one of {known}"
        )
    return {k: raw[k] for k in own if k in raw}


def refine_std_from_config(
    raw: Any, model: BodyModel, source: str, fps: float, scale: float = 1.0
) -> torch.Tensor:
    """PARTITIONED ANNEALED's refine stage from conf/filter's ``refine_stage``, a
    mapping of DOF name to its rate per second (deg/s for a rotation, m/s for a
    translation), as the per-frame std (D,) its constructor takes (``refine_std``):
    rate / fps x ``scale`` (dynamics_scale), 0 for the DOFs the stage leaves."""
    if not isinstance(raw, dict):
        raise InputError(
            source, "filter.refine_stage", f"got {raw!r}, expected a mapping of DOF name to rate"
        )
    names = [d.name for d in model.spec.dofs]
    std = [0.0] * len(names)
    for dof, rate in raw.items():
        if dof not in names:
            raise InputError(
                source, f"filter.refine_stage.{dof}", f"no such DOF, expected one of {names}"
            )
        try:
            value = float(rate)
        except (TypeError, ValueError):
            value = math.nan
        if not (math.isfinite(value) and value >= 0):
            raise InputError(
                source, f"filter.refine_stage.{dof}", f"got {rate!r}, expected a rate >= 0"
            )
        i = names.index(str(dof))
        per_second = value if model.spec.dofs[i].kind == "translation" else math.radians(value)
        std[i] = per_second * scale / fps
    return torch.tensor(std, device=model.device)


def dynamics_from_config(
    raw: dict[str, Any], model: BodyModel, source: str, fps: float, scale: float = 1.0
) -> RandomWalk:
    """The random walk from conf/filter's `dynamics`, in physical units per second
    (translation_m_per_s, root_rotation_deg_per_s, rotation_deg_per_s, and optionally
    heading_deg_per_s for the root's turn about the vertical), turned into
    the per-frame std (D,) of a sequence at ``fps`` frames per second, times ``scale``.

    std per frame = rate / fps: the walk must cover how far a part moves between
    two frames, which is its speed times the frame interval, so one setting holds
    at 15, 25 and 50 fps.
    """
    if not scale > 0:
        raise InputError(source, "dynamics_scale", f"got {scale}, expected > 0")
    if not fps > 0:
        raise InputError(source, "fps", f"got {fps}, expected the sequence's frame rate > 0")
    old = sorted({"translation_m", "root_rotation_deg", "rotation_deg"} & set(raw))
    if old:
        raise InputError(
            source,
            f"filter.dynamics.{old[0]}",
            f"per-frame settings were replaced by rates per second, expected {list(DYNAMICS_KEYS)}",
        )
    try:
        translation, root, limbs = (float(raw[k]) for k in DYNAMICS_KEYS)
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError(
            source, "filter.dynamics", f"{exc}: expected numbers {list(DYNAMICS_KEYS)}"
        ) from None
    try:
        heading = float(raw.get(HEADING_KEY, root))
    except (TypeError, ValueError):
        raise InputError(
            source, f"filter.dynamics.{HEADING_KEY}", f"got {raw[HEADING_KEY]!r}, expected a number"
        ) from None
    for key, value in zip(
        (*DYNAMICS_KEYS, HEADING_KEY), (translation, root, limbs, heading), strict=True
    ):
        if not (math.isfinite(value) and value >= 0):
            raise InputError(source, f"filter.dynamics.{key}", f"got {value}, expected >= 0")
    per_frame = scale / fps
    root, limbs, heading = math.radians(root), math.radians(limbs), math.radians(heading)
    torso = set(model.spec.root_dofs)
    yaw = model.spec.root_heading_dof
    std = [
        translation
        if d.kind == "translation"
        else (heading if i == yaw else root if i in torso else limbs)
        for i, d in enumerate(model.spec.dofs)
    ]
    return RandomWalk(
        torch.tensor(std, device=model.device) * per_frame,
        model.lower,
        model.upper,
        limit_mode=str(raw.get("limit_mode", "clamp")),
    )


def initial_pose(
    cfg: DictConfig, spec: BodySpec, seq: Sequence, start: int
) -> tuple[BodySpec, torch.Tensor]:
    """The subject's body and the first pose: fitted to the ground truth, or read from a file."""
    if cfg.init == "ground_truth":
        truth = seq.ground_truth
        if truth is None:
            raise InputError(
                seq.path,
                "init",
                "ground_truth needs a sequence with ground truth; use init=file init_file=PATH",
            )
        joints = truth.joints.astype(np.float64)
        by_name = {n: joints[:, i] for i, n in enumerate(truth.names)}
        subject = subject_from_recording(spec, by_name)
        fit = retarget(spec, joints[start : start + 3], truth.names, subject=subject)
        return subject, torch.from_numpy(fit.poses[0]).float()
    if cfg.init == "file":
        if cfg.init_file is None:
            raise InputError(
                "track", "init_file", "init=file needs init_file=PATH (YAML of DOF values or .npz)"
            )
        path = Path(str(cfg.init_file))
        if not path.is_file():
            raise InputError(path, "init_file", "no such file")
        if path.suffix == ".npz":
            try:
                with np.load(path, allow_pickle=False) as data:
                    if "pose" not in data:
                        raise InputError(
                            path, "pose", "missing, expected a (D,) array in radians and metres"
                        )
                    pose = torch.from_numpy(np.asarray(data["pose"], np.float32))
            except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
                raise InputError(path, None, f"not a readable .npz ({exc})") from None
            if pose.shape != (len(spec.dofs),) or not torch.isfinite(pose).all():
                raise InputError(
                    path,
                    "pose",
                    f"shape {tuple(pose.shape)}, expected ({len(spec.dofs)},) finite numbers",
                )
            return spec, pose
        return spec, torch.tensor(
            spec.pose_from_dict(pose_values(read_yaml(path), path)), dtype=torch.float32
        )
    raise InputError("track", "init", f"got {cfg.init!r}, expected ground_truth or file")
