"""Joint maps: a motion file's joints -> the body model's named points.

A map is a YAML file in ``conf/joint_map/`` (or a user's own path)::

    family: cmu_bvh
    scale: 0.056444      # metres per file unit (BVH only)
    up: y                # the file's up axis
    joints:
      l_knee: LeftLeg                    # one file joint
      pelvis: [LeftUpLeg, RightUpLeg]    # the mean of several
      l_hand: {LeftHand: 1.5, LeftForeArm: -0.5}   # weights summing to 1

The weighted form is an affine combination, so it stays attached to the body
wherever the person walks; with a weight above 1 it extrapolates along a bone,
for points a file lacks (a Bandai-Namco head has no top, its hands no fingers).
"""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from torchhmc.errors import InputError
from torchhmc.field_checks import is_number, number
from torchhmc.motion.layout import infer_skeleton_map
from torchhmc.motion.types import Motion
from torchhmc.resources import config_dir, config_file

log = logging.getLogger("torchhmc")

#: HumanEva's 15 evaluation joints, in the body model's order (conf/body/cones22.yaml).
EVALUATION_JOINTS = (
    "pelvis",
    "thorax",
    "head_top",
    "l_shoulder",
    "l_elbow",
    "l_wrist",
    "r_shoulder",
    "r_elbow",
    "r_wrist",
    "l_hip",
    "l_knee",
    "l_ankle",
    "r_hip",
    "r_knee",
    "r_ankle",
)

#: The skin cue's points.
SKIN_POINTS = ("head", "l_hand", "r_hand")

#: Every point a shipped map gives: the evaluation joints, then the skin points.
MAPPED_JOINTS = EVALUATION_JOINTS + SKIN_POINTS

_WEIGHT_TOLERANCE = 1e-6


def _terms(value: Any, source: str | None, field: str) -> list[tuple[str, float]]:
    """(file joint, weight) pairs of one map entry, weights summing to 1."""
    if isinstance(value, str) and value:
        return [(value, 1.0)]
    if isinstance(value, list) and value and all(isinstance(v, str) and v for v in value):
        return [(name, 1.0 / len(value)) for name in value]
    if isinstance(value, Mapping) and value:
        terms = []
        for name, weight in value.items():
            if not isinstance(name, str) or not is_number(weight):
                raise InputError(
                    source, f"{field}.{name}", f"{weight!r}, expected a finite number weight"
                )
            terms.append((name, float(weight)))
        total = sum(w for _, w in terms)
        if abs(total - 1.0) > _WEIGHT_TOLERANCE:
            raise InputError(
                source, field, f"weights sum to {total:g}, expected 1 (an affine combination)"
            )
        return terms
    raise InputError(
        source,
        field,
        f"{value!r}, expected a joint name, a list of names (their mean) "
        "or a mapping name -> weight (weights summing to 1)",
    )


def load_skeleton_map(name_or_path: str | Path) -> dict[str, Any]:
    """Read a joint map: a shipped name (``cmu_bvh``, ``cmu_asf``, ``bandai``) or a path.

    Returns the YAML's mapping with ``joints`` checked and ``source`` (the
    file read) added; ``scale`` (metres per file unit) and ``up`` are checked
    when present.
    """
    path = config_file("joint_map", str(name_or_path))
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (OSError, yaml.YAMLError) as err:
        raise InputError(path, None, f"cannot read the joint map ({err})") from None
    if not isinstance(data, dict):
        raise InputError(path, None, "expected a mapping with 'joints'")
    joints = data.get("joints")
    if not isinstance(joints, dict) or not joints:
        raise InputError(path, "joints", "missing or empty, expected a mapping name -> joints")
    for name, value in joints.items():
        _terms(value, str(path), f"joints.{name}")
    if "scale" in data:
        scale = data["scale"]
        if not number(above=0).accepts(scale):
            raise InputError(path, "scale", f"{scale!r}, expected metres per file unit > 0")
    if "up" in data and data["up"] not in ("y", "z"):
        raise InputError(path, "up", f"{data['up']!r}, expected 'y' or 'z'")
    return {**data, "source": str(path)}


def map_joints(
    motion: Motion, joint_map: Mapping[str, Any], names: Sequence[str] = MAPPED_JOINTS
) -> np.ndarray:
    """Positions of the named points: (T, len(names), 3) float64, metres, world frame.

    joint_map: a map from :func:`load_skeleton_map` (its ``joints`` are used
    and its ``source`` named in errors) or a bare mapping name -> entry.
    Raises InputError naming the map, the field (``joints.<name>``) and the
    file joint a motion lacks.
    """
    source = joint_map.get("source")
    entries = joint_map.get("joints", joint_map)
    index = {name: i for i, name in enumerate(motion.names)}
    out = np.zeros((motion.num_frames, len(names), 3))
    for k, name in enumerate(names):
        field = f"joints.{name}"
        if name not in entries:
            raise InputError(source, field, f"not in the map, which gives {sorted(entries)}")
        for joint, weight in _terms(entries[name], source, field):
            if joint not in index:
                raise InputError(
                    source,
                    field,
                    f"joint {joint!r} is not in {motion.source}, which has {list(motion.names)}",
                )
            out[:, k] += weight * motion.positions[:, index[joint]]
    return out


def shipped_map_for(names: Sequence[str]) -> dict[str, Any] | None:
    """The first shipped map (conf/joint_map/, by file name) whose every joint is in
    ``names``, or None. Shipped maps are the overrides of inferred ones: they
    were checked by hand on their families' files."""
    have = set(names)
    for candidate in sorted((config_dir() / "joint_map").glob("*.yaml")):
        joint_map = load_skeleton_map(candidate)
        needed = {
            joint
            for name in MAPPED_JOINTS
            if name in joint_map["joints"]
            for joint, _ in _terms(joint_map["joints"][name], joint_map["source"], name)
        }
        if set(MAPPED_JOINTS) <= set(joint_map["joints"]) and needed <= have:
            return joint_map
    return None


def auto_skeleton_map(motion: Motion) -> dict[str, Any]:
    """The joint map for ``motion`` (positions in metres): a shipped map that fits
    its joint names, else one inferred from its names and hierarchy
    (:func:`torchhmc.motion.layout.infer_skeleton_map`), logged either way."""
    joint_map = shipped_map_for(motion.names)
    if joint_map is not None:
        log.info("%s: joint map %s (shipped)", motion.source, joint_map["source"])
        return joint_map
    joint_map = infer_skeleton_map(motion)
    log.info("%s: joint map inferred (%s)", motion.source, joint_map["layout"])
    return joint_map
