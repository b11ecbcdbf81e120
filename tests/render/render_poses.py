"""Poses for the render tests: cones22 poses turned into the renderer's 18 joints."""

from __future__ import annotations

import numpy as np
import torch

from torchhmc.body.model import BodyModel
from torchhmc.render.person import JOINTS


def pose_of(model: BodyModel, **degrees: float) -> torch.Tensor:
    """The neutral pose (D,) with the named rotation DOFs set, degrees."""
    pose = model.neutral.clone()
    for name, value in degrees.items():
        pose[model.spec.dof_index(name)] = float(np.radians(value))
    return pose


def joints_of(model: BodyModel, pose: torch.Tensor) -> np.ndarray:
    """The renderer's 18 joints (18, 3), metres, of a cones22 pose, in JOINTS order."""
    points = model.forward(pose).points.double().numpy()
    names = model.spec.point_names
    return points[[names.index(j) for j in JOINTS]]
