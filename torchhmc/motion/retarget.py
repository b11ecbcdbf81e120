"""Fit the body model's poses to recorded joint positions (retargeting).

Two steps. First the subject: cone lengths and shoulder and hip placements
measured from the recording (medians over frames), so that a tall or short
performer is fitted by a body of their own size. Then the poses: all frames
at once as one (T, D) tensor, by gradient descent with torch autograd through
the batched kinematics, minimising the squared joint distances plus a
temporal smoothness term and a penalty outside the joint limits; the result
is clamped into the limits.

The residual (distance between fitted and recorded joints) says how well the
22-DOF cone model can follow the recording: the real spine bends, the model's
torso does not.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch

from torchhmc.body.limits import apply_limits
from torchhmc.body.model import BodyModel
from torchhmc.body.spec import BodySpec
from torchhmc.errors import InputError


@dataclass(frozen=True)
class RetargetResult:
    """spec: the subject's body; poses: (T, D) radians and metres, inside the limits;
    fitted: (T, J, 3) the fitted model's joints for ``names``, metres;
    residual_mm: (J,) mean distance per joint over frames, millimetres."""

    spec: BodySpec
    poses: np.ndarray
    names: tuple[str, ...]
    fitted: np.ndarray
    residual_mm: np.ndarray

    @property
    def mean_residual_mm(self) -> float:
        """Mean residual over the evaluation joints present, millimetres."""
        required = self.spec.evaluation_joint_names
        keep = [i for i, n in enumerate(self.names) if n in required]
        return float(self.residual_mm[keep].mean())


def _median_distance(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.median(np.linalg.norm(a - b, axis=-1)))


def subject_from_recording(spec: BodySpec, joints: dict[str, np.ndarray]) -> BodySpec:
    """The subject's body: ``spec`` with cone lengths and limb origins measured
    from ``joints`` (name -> (T, 3) metres), medians over frames."""
    j = joints

    def both(upper: str, lower: str) -> float:
        return 0.5 * (
            _median_distance(j[f"l_{upper}"], j[f"l_{lower}"])
            + _median_distance(j[f"r_{upper}"], j[f"r_{lower}"])
        )

    lengths = {
        "torso": _median_distance(j["thorax"], j["pelvis"]),
        "head": _median_distance(j["head_top"], j["thorax"]),
    }
    for side in "lr":
        lengths[f"{side}_upper_arm"] = both("shoulder", "elbow")
        lengths[f"{side}_forearm"] = both("elbow", "wrist")
        lengths[f"{side}_thigh"] = both("hip", "knee")
        lengths[f"{side}_shin"] = both("knee", "ankle")
    # Shoulders and hips in the torso frame: half their spread across, their
    # height along the pelvis -> thorax axis and their offset forward of it.
    up = j["thorax"] - j["pelvis"]
    up = up / np.linalg.norm(up, axis=-1, keepdims=True)
    right = j["r_hip"] - j["l_hip"]
    right = right - (right * up).sum(-1, keepdims=True) * up
    right = right / np.linalg.norm(right, axis=-1, keepdims=True)
    forward = np.cross(up, right)
    origins = {}
    for joint, segment in (("shoulder", "upper_arm"), ("hip", "thigh")):
        half = 0.5 * _median_distance(j[f"l_{joint}"], j[f"r_{joint}"])
        middle = 0.5 * (j[f"l_{joint}"] + j[f"r_{joint}"]) - j["pelvis"]
        height = float(np.median((middle * up).sum(-1)))
        ahead = float(np.median((middle * forward).sum(-1)))
        origins[f"l_{segment}"] = (-half, ahead, height)
        origins[f"r_{segment}"] = (half, ahead, height)
    return spec.resized(lengths=lengths, origins=origins)


def _initial_poses(spec: BodySpec, j: dict[str, np.ndarray]) -> np.ndarray:
    """Root placed at the recorded pelvis, heading from the hips; limbs neutral. (T, D)."""
    frames = len(j["pelvis"])
    poses = np.tile(np.asarray(spec.neutral_pose), (frames, 1))
    for k, axis in enumerate("xyz"):
        poses[:, spec.dof_index(f"root_t{axis}")] = j["pelvis"][:, k]
    right = j["r_hip"] - j["l_hip"]
    poses[:, spec.dof_index("root_rz")] = np.arctan2(right[:, 1], right[:, 0])
    return poses


def retarget(
    spec: BodySpec,
    joints: np.ndarray,
    names: Sequence[str],
    smoothness: float = 0.05,
    iterations: int = 600,
    subject: BodySpec | None = None,
) -> RetargetResult:
    """Fit ``spec``'s poses to recorded joints (T, J, 3), metres, named by ``names``
    (the model's point names; its evaluation joints at least). ``smoothness``
    weighs squared second differences of the poses over time against squared
    joint errors. ``subject``: a body already sized for the performer (default:
    measured from ``joints``). Runs batched over all frames; a few seconds for
    600 frames."""
    names = tuple(names)
    required = spec.evaluation_joint_names
    missing = [n for n in required if n not in names]
    if missing:
        raise InputError(
            "retarget", "names", f"missing joints {missing}, expected all of {list(required)}"
        )
    unknown = [n for n in names if n not in spec.point_names]
    if unknown:
        raise InputError("retarget", "names", f"{unknown} are not points of the body {spec.name}")
    by_name = {n: joints[:, i].astype(np.float64) for i, n in enumerate(names)}
    subject = subject or subject_from_recording(spec, by_name)
    model = BodyModel.from_spec(subject, dtype=torch.float64)
    index = torch.tensor([subject.point_names.index(n) for n in names])
    target = torch.from_numpy(joints.astype(np.float64))
    poses = torch.from_numpy(_initial_poses(subject, by_name)).requires_grad_(True)

    def objective(weight: float) -> torch.Tensor:
        fitted = model.forward(poses).points[:, index]
        # Charbonnier: about the distance itself, so the fit minimises the mean
        # error that is reported, not the squared error that outliers dominate.
        loss = torch.sqrt(((fitted - target) ** 2).sum(-1) + 1e-6).mean()
        beyond = torch.relu(model.lower - poses) ** 2 + torch.relu(poses - model.upper) ** 2
        loss = loss + 1e2 * beyond.sum(-1).mean()
        if len(poses) > 2 and weight > 0:
            accel = poses[2:] - 2 * poses[1:-1] + poses[:-2]
            loss = loss + weight * (accel**2).sum(-1).mean()
        return loss

    # Two rounds: a smooth fit first keeps neighbouring frames out of different
    # local minima, then a light touch lets the poses follow the joints closely.
    # Quasi-Newton: plain gradient steps (Adam) left 10-40 mm on reachable motions.
    # Imported here, where a fit runs: building an optimiser imports torch._dynamo
    # (1-12 s), which a run whose truth fit is cached never needs.
    from torch.optim import LBFGS

    for weight in (smoothness, smoothness / 50.0):
        optimiser = LBFGS(
            [poses],
            lr=1.0,
            max_iter=iterations // 2,
            history_size=20,
            line_search_fn="strong_wolfe",
            tolerance_grad=1e-7,
            tolerance_change=1e-10,
        )

        def closure(optimiser: LBFGS = optimiser, weight: float = weight) -> torch.Tensor:
            optimiser.zero_grad()
            loss = objective(weight)
            loss.backward()
            return loss

        optimiser.step(closure)
    with torch.no_grad():
        final = apply_limits(poses, model.lower, model.upper, "clamp")
        fitted = model.forward(final).points[:, index]
        residual = (fitted - target).norm(dim=-1).mean(0) * 1e3
    return RetargetResult(subject, final.numpy(), names, fitted.numpy(), residual.numpy())
