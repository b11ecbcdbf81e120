"""Built-in motions made procedurally, so the default sequence needs no file.

Each motion is a function of time giving the cones22 DOFs (degrees and
metres); a seeded subject body (segment lengths varied by a few percent from
the tracker's model) turns them into joint positions, so that even the
built-in sequences are not exactly the tracker's own model. The person stays
inside the central 2 x 1.5 m of the default rig's floor area.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch

from torchhmc.body.model import BodyModel
from torchhmc.body.spec import BodySpec
from torchhmc.errors import InputError
from torchhmc.motion.types import Motion

Curves = dict[str, np.ndarray]  # DOF name -> (T,) values, degrees or metres


def _walking(t: np.ndarray) -> Curves:
    """A walk once around an ellipse of 1.6 x 1.0 m, 1.1 strides per second."""
    phase = 2 * np.pi * 1.1 * t
    lap = 2 * np.pi * t / 14.0  # one lap per 14 s
    x, y = 0.8 * np.cos(lap), 0.5 * np.sin(lap)
    heading = np.degrees(np.arctan2(0.5 * np.cos(lap), -0.8 * np.sin(lap))) - 90.0
    swing = np.sin(phase)
    return {
        "root_tx": x,
        "root_ty": y,
        "root_tz": 0.93 + 0.015 * np.cos(2 * phase),
        "root_rz": np.mod(heading + 180.0, 360.0) - 180.0,  # inside the DOF limits however long
        "root_rx": 4.0 + 0 * t,
        "neck_flex": 5.0 + 0 * t,
        "l_hip_flex": 25 * swing,
        "r_hip_flex": -25 * swing,
        "l_knee_flex": 35 * np.clip(np.sin(phase - 1.2), 0, None) + 5,
        "r_knee_flex": 35 * np.clip(np.sin(phase + np.pi - 1.2), 0, None) + 5,
        "l_shoulder_flex": -20 * swing,
        "r_shoulder_flex": 20 * swing,
        "l_shoulder_abd": 8 + 0 * t,
        "r_shoulder_abd": 8 + 0 * t,
        "l_elbow_flex": 20 + 10 * np.clip(-swing, 0, None),
        "r_elbow_flex": 20 + 10 * np.clip(swing, 0, None),
    }


def _arm_waving(t: np.ndarray) -> Curves:
    """Standing, turning slowly, waving the right hand overhead at 1.5 Hz."""
    wave = np.sin(2 * np.pi * 1.5 * t)
    raise_ = np.clip(t / 1.0, 0, 1)  # the arm goes up in the first second
    return {
        "root_tx": 0.1 * np.sin(2 * np.pi * t / 9),
        "root_rz": 40 * np.sin(2 * np.pi * t / 12),
        "r_shoulder_abd": 150 * raise_,
        "r_shoulder_flex": 10 * raise_,
        "r_elbow_flex": raise_ * (45 + 30 * wave),
        "r_shoulder_twist": raise_ * 60,
        "l_shoulder_abd": 10 + 5 * np.sin(2 * np.pi * t / 5),
        "l_elbow_flex": 15 + 0 * t,
        "neck_yaw": 15 * np.sin(2 * np.pi * t / 6),
    }


def _pointing(t: np.ndarray) -> Curves:
    """Points in turn with the right and left arm at targets around the room, every 3 s."""
    cycle = np.mod(t, 3.0) / 3.0
    reach = np.clip(np.sin(np.pi * cycle) * 1.6, 0, 1)  # out, hold, back
    right = (np.floor(t / 3.0) % 2) == 0
    aim = 30 * np.sin(2 * np.pi * t / 7.3)
    return {
        "root_rz": -25 + 50 * np.sin(2 * np.pi * t / 10),
        "root_ty": 0.2 * np.sin(2 * np.pi * t / 11),
        "r_shoulder_flex": np.where(right, 85 * reach, 0),
        "r_shoulder_abd": np.where(right, (20 + aim) * reach, 5),
        "r_elbow_flex": np.where(right, 10 * reach, 10),
        "l_shoulder_flex": np.where(~right, 85 * reach, 0),
        "l_shoulder_abd": np.where(~right, (20 - aim) * reach, 5),
        "l_elbow_flex": np.where(~right, 10 * reach, 10),
        "neck_yaw": np.where(right, -20, 20) * reach,
        "neck_flex": 10 * reach,
    }


def _jumping_jacks(t: np.ndarray) -> Curves:
    """Jumping jacks at 0.8 per second: arms and legs out and in, the body bouncing."""
    open_ = 0.5 - 0.5 * np.cos(2 * np.pi * 0.8 * t)
    hop = np.abs(np.sin(2 * np.pi * 0.8 * t))
    return {
        "root_tz": 0.93 + 0.06 * hop,
        "root_rz": 20 + 0 * t,
        "l_shoulder_abd": 10 + 150 * open_,
        "r_shoulder_abd": 10 + 150 * open_,
        "l_elbow_flex": 10 + 10 * open_,
        "r_elbow_flex": 10 + 10 * open_,
        "l_hip_abd": 22 * open_,
        "r_hip_abd": 22 * open_,
        "l_knee_flex": 10 + 10 * hop,
        "r_knee_flex": 10 + 10 * hop,
        "l_hip_flex": 5 + 5 * hop,
        "r_hip_flex": 5 + 5 * hop,
    }


def _bending(t: np.ndarray) -> Curves:
    """Bending forward from the hips to 60 degrees and up again every 2.5 s (the torso's
    lean up to 75 degrees per second), the legs kept upright, the arms hanging, the body
    turning slowly and swaying to the sides."""
    lean = 60 * (0.5 - 0.5 * np.cos(2 * np.pi * t / 2.5))
    return {
        "root_rz": 30 * np.sin(2 * np.pi * t / 11),
        "root_rx": 4 + lean,
        "root_ry": 8 * np.sin(2 * np.pi * t / 4),
        "neck_flex": 5 + 0.3 * lean,
        "l_hip_flex": lean,  # the pelvis leans with the torso: the thighs stay upright
        "r_hip_flex": lean,
        "l_knee_flex": 5 + lean / 6,
        "r_knee_flex": 5 + lean / 6,
        "l_shoulder_flex": 0.9 * lean,  # the arms hang towards the floor
        "r_shoulder_flex": 0.9 * lean,
        "l_shoulder_abd": 8 + 0 * t,
        "r_shoulder_abd": 8 + 0 * t,
        "l_elbow_flex": 10 + 0 * t,
        "r_elbow_flex": 10 + 0 * t,
    }


BUILTIN_MOTIONS: dict[str, Callable[[np.ndarray], Curves]] = {
    "walking": _walking,
    "arm_waving": _arm_waving,
    "pointing": _pointing,
    "jumping_jacks": _jumping_jacks,
    "bending": _bending,
}


def subject_body(spec: BodySpec, seed: int) -> BodySpec:
    """A seeded subject: stature within ±5 % and each limb within ±4 % of ``spec``."""
    rng = np.random.default_rng(seed)
    stature = 1.0 + rng.uniform(-0.05, 0.05)
    lengths = {
        seg.name: seg.cone.length * stature * (1.0 + rng.uniform(-0.04, 0.04))
        for seg in spec.segments
    }
    for left, right in (
        ("l_upper_arm", "r_upper_arm"),
        ("l_forearm", "r_forearm"),
        ("l_thigh", "r_thigh"),
        ("l_shin", "r_shin"),
    ):
        lengths[right] = lengths[left]  # people are about symmetric
    return spec.resized(lengths=lengths)


def builtin_poses(spec: BodySpec, name: str, seconds: float, fps: float) -> np.ndarray:
    """(T, D) poses of a built-in motion in radians and metres, T = seconds × fps frames."""
    if name not in BUILTIN_MOTIONS:
        raise InputError(
            name,
            "motion",
            f"not a file and not a built-in motion; built-in: {sorted(BUILTIN_MOTIONS)}",
        )
    t = np.arange(round(seconds * fps)) / fps
    curves = BUILTIN_MOTIONS[name](t)
    poses = np.tile(np.asarray(spec.neutral_pose), (len(t), 1))
    for dof, values in curves.items():
        index = spec.dof_index(dof)
        scale = np.pi / 180 if spec.dofs[index].kind == "rotation" else 1.0
        poses[:, index] = values * scale
    return np.clip(poses, [d.lower for d in spec.dofs], [d.upper for d in spec.dofs])


def builtin_motion(spec: BodySpec, name: str, seconds: float, fps: float, seed: int = 0) -> Motion:
    """A built-in motion as joint positions of a seeded subject (all of ``spec``'s named points)."""
    subject = subject_body(spec, seed)
    poses = torch.from_numpy(builtin_poses(subject, name, seconds, fps))
    model = BodyModel.from_spec(subject, dtype=torch.float64)
    points = model.forward(poses).points.numpy()
    parents = tuple(-1 for _ in subject.points)
    return Motion(points, subject.point_names, parents, float(fps), f"builtin:{name}")
