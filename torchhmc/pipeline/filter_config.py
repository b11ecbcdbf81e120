"""conf/filter's mapping turned into the filter's parts: its own options (checked
against what its scheme and noise source take), the random walk and PARTITIONED
ANNEALED's refine stage, both given in physical units of time and turned into
per-frame stds by the sequence's frame rate.

Two time scalings, chosen by the `dynamics` keys' names (one family per filter):

- ``*_per_s`` (speed): std per frame = rate x dt. The walk covers how far a
  part moves between two frames at that speed.
- ``*_per_sqrt_s`` (diffusion): std per frame = rate x sqrt(dt), dt in seconds.
  A random walk's variance grows linearly with time, so its std grows as the
  square root of the interval: halving the frame rate widens each step by
  sqrt(2), not 2 (tuned on 15 and 25 fps clips, docs/benchmarks.md).

The refine stage's rates follow the dynamics' scaling (deg/s or deg/sqrt(s)).
"""

from __future__ import annotations

import math
from typing import Any

import torch

from torchhmc.body.model import BodyModel
from torchhmc.errors import InputError
from torchhmc.filters.dynamics import RandomWalk
from torchhmc.filters.registry import FILTERS
from torchhmc.initial_pose.auto_search import standard_poses

#: conf/filter's `dynamics` keys: the random walk's std per second of motion.
DYNAMICS_KEYS = ("translation_m_per_s", "root_rotation_deg_per_s", "rotation_deg_per_s")
#: Optional: the heading's own rate (the root's turn about the vertical), else the root's.
HEADING_KEY = "heading_deg_per_s"
#: The same keys with the diffusion scaling: std per square root of a second.
DIFFUSION_SUFFIX = "_per_sqrt_s"
#: Power of the frame interval per key family: std per frame = rate x dt ** power.
TIME_POWERS = {"_per_s": 1.0, DIFFUSION_SUFFIX: 0.5}


def _diffusion(key: str) -> str:
    return key.removesuffix("_per_s") + DIFFUSION_SUFFIX


def time_power(raw: dict[str, Any], source: str) -> float:
    """The power p of the frame interval in std per frame = rate x dt ** p: 1 for
    conf/filter `dynamics` keys ``*_per_s`` (speed), 0.5 for ``*_per_sqrt_s``
    (diffusion); both families in one mapping are refused."""
    speed = [k for k in (*DYNAMICS_KEYS, HEADING_KEY) if k in raw]
    diffusion = [_diffusion(k) for k in (*DYNAMICS_KEYS, HEADING_KEY) if _diffusion(k) in raw]
    if speed and diffusion:
        raise InputError(
            source,
            f"filter.dynamics.{diffusion[0]}",
            f"mixes time scalings with {speed[0]}: expected all keys *_per_s or all *_per_sqrt_s",
        )
    return TIME_POWERS[DIFFUSION_SUFFIX] if diffusion else TIME_POWERS["_per_s"]


#: conf/filter keys every filter reads; the rest are its constructor's own options.
COMMON_FILTER_KEYS = ("name", "resampler", "limit_mode", "dynamics", "layers", "partition_set")
#: conf/filter keys turned into the constructor option named here by
#: :func:`converted_filter_option` (a rate per second into a per-frame std, a body
#: partition set's name into DOF index lists); allowed where the filter takes it.
CONVERTED_FILTER_KEYS = {
    "refine_stage": "refine_std",
    "crossover_parts": "crossover_parts",
    "reseed_from": "reseed_poses",
}
#: conf/filter ``reseed_from``: what PARTITIONED ANNEALED's reseed draws a limb from.
RESEED_SOURCES = ("limits", "standard_poses")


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


def converted_filter_option(
    key: str,
    raw: Any,
    model: BodyModel,
    source: str,
    fps: float,
    scale: float = 1.0,
    power: float = 1.0,
) -> Any:
    """The constructor option for conf/filter's ``key`` of :data:`CONVERTED_FILTER_KEYS`,
    from its value ``raw``: ``refine_stage`` by :func:`refine_std_from_config` (rates
    with the dynamics' time ``power``), ``crossover_parts`` by
    :func:`crossover_parts_from_config`."""
    if key == "crossover_parts":
        return crossover_parts_from_config(raw, model, source)
    if key == "reseed_from":
        return reseed_poses_from_config(raw, model, source)
    return refine_std_from_config(raw, model, source, fps=fps, scale=scale, power=power)


def reseed_poses_from_config(raw: Any, model: BodyModel, source: str) -> torch.Tensor | None:
    """PARTITIONED ANNEALED's ``reseed_poses`` from conf/filter's ``reseed_from``:
    ``limits`` (None: each DOF redrawn uniformly within its limits) or ``standard_poses``
    (init=auto's standard poses of the body, (K, D) in the model's dtype and device: a
    limb redrawn whole to its part of one of them)."""
    if raw not in RESEED_SOURCES:
        raise InputError(
            source, "filter.reseed_from", f"got {raw!r}, expected one of {list(RESEED_SOURCES)}"
        )
    if raw == "limits":
        return None
    return standard_poses(model.spec).to(device=model.device, dtype=model.lower.dtype)


def crossover_parts_from_config(raw: Any, model: BodyModel, source: str) -> list[list[int]]:
    """APF's ``crossover_parts`` from conf/filter's value, the name of a partition set
    of the body YAML (``subtrees``: torso, head, each leg, each arm), as the DOF index
    lists its constructor takes."""
    sets = dict(model.spec.partition_sets)
    if not isinstance(raw, str) or raw not in sets:
        raise InputError(
            source,
            "filter.crossover_parts",
            f"got {raw!r}, expected a partition set of the body, one of {list(sets)}",
        )
    return [list(dofs) for _, dofs in sets[raw]]


def refine_std_from_config(
    raw: Any,
    model: BodyModel,
    source: str,
    fps: float,
    scale: float = 1.0,
    power: float = 1.0,
) -> torch.Tensor:
    """PARTITIONED ANNEALED's refine stage from conf/filter's ``refine_stage``, a
    mapping of DOF name to its rate (deg for a rotation, m for a translation, per
    second with ``power`` 1, per square root of a second with 0.5: the dynamics'
    :func:`time_power`), as the per-frame std (D,) its constructor takes
    (``refine_std``): rate x (1 / fps) ** power x ``scale`` (dynamics_scale), 0
    for the DOFs the stage leaves."""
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
        std[i] = per_second * scale * (1.0 / fps) ** power
    return torch.tensor(std, device=model.device)


def dynamics_from_config(
    raw: dict[str, Any], model: BodyModel, source: str, fps: float, scale: float = 1.0
) -> RandomWalk:
    """The random walk from conf/filter's `dynamics`, in physical units of time
    (translation_m_per_s, root_rotation_deg_per_s, rotation_deg_per_s, and optionally
    heading_deg_per_s for the root's turn about the vertical; or the same names
    ending ``_per_sqrt_s``), turned into the per-frame std (D,) of a sequence at
    ``fps`` frames per second, times ``scale``.

    std per frame = rate x dt ** p with dt = 1 / fps and p = :func:`time_power`
    (1 for rates per second, 0.5 for the diffusion's rates per sqrt(second)), so
    one setting holds at 15, 25 and 50 fps.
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
    power = time_power(raw, source)
    keys, heading_key = DYNAMICS_KEYS, HEADING_KEY
    if power != TIME_POWERS["_per_s"]:
        keys, heading_key = tuple(_diffusion(k) for k in keys), _diffusion(heading_key)
    try:
        translation, root, limbs = (float(raw[k]) for k in keys)
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError(
            source, "filter.dynamics", f"{exc}: expected numbers {list(keys)}"
        ) from None
    try:
        heading = float(raw.get(heading_key, root))
    except (TypeError, ValueError):
        raise InputError(
            source, f"filter.dynamics.{heading_key}", f"got {raw[heading_key]!r}, expected a number"
        ) from None
    for key, value in zip((*keys, heading_key), (translation, root, limbs, heading), strict=True):
        if not (math.isfinite(value) and value >= 0):
            raise InputError(source, f"filter.dynamics.{key}", f"got {value}, expected >= 0")
    per_frame = scale * (1.0 / fps) ** power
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
