"""Forward kinematics on CPU as one compiled loop (numba).

:func:`forward_cpu` computes what :meth:`torchhmc.body.model.BodyModel.forward`
does (frames and named points of every pose) for CPU tensors without
gradients. The tensor version walks the tree one depth level at a time with
a dozen small tensor operations per level, and those operations, not the
arithmetic, were the tracker's largest cost once the cues were compiled.
The tensor version still serves for gradients (retargeting) and on other
devices; a test compares the two.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
import torch

from torchhmc import compiled
from torchhmc.compiled import jit, numba

if TYPE_CHECKING:
    from torchhmc.body.model import BodyModel


@jit(parallel=True)
def _forward(
    poses: np.ndarray,
    order: np.ndarray,
    parents: np.ndarray,
    offsets: np.ndarray,
    rot_dofs: np.ndarray,
    rot_axes: np.ndarray,
    trans_dofs: np.ndarray,
    point_segments: np.ndarray,
    point_local: np.ndarray,
    rotations: np.ndarray,
    origins: np.ndarray,
    points: np.ndarray,
) -> None:
    """poses (N, D); order (S,) segments parents first; the model's tables; writes
    rotations (N, S, 3, 3), origins (N, S, 3), points (N, P, 3)."""
    slots = rot_dofs.shape[1]
    for n in numba.prange(poses.shape[0]):
        local = np.empty((3, 3), np.float32)
        step = np.empty((3, 3), np.float32)
        product = np.empty((3, 3), np.float32)
        offset = np.empty(3, np.float32)
        for s in order:
            for a in range(3):
                for b in range(3):
                    local[a, b] = 1.0 if a == b else 0.0
            for k in range(slots):
                dof = rot_dofs[s, k]
                angle = poses[n, dof] if dof >= 0 else np.float32(0.0)
                sin, cos = math.sin(angle), math.cos(angle)
                x, y, z = rot_axes[s, k, 0], rot_axes[s, k, 1], rot_axes[s, k, 2]
                # Rodrigues: I + sin [a]x + (1 - cos) [a]x^2, as the tensor version
                one_c = 1.0 - cos
                step[0, 0] = 1.0 - one_c * (y * y + z * z)
                step[0, 1] = -sin * z + one_c * x * y
                step[0, 2] = sin * y + one_c * x * z
                step[1, 0] = sin * z + one_c * x * y
                step[1, 1] = 1.0 - one_c * (x * x + z * z)
                step[1, 2] = -sin * x + one_c * y * z
                step[2, 0] = -sin * y + one_c * x * z
                step[2, 1] = sin * x + one_c * y * z
                step[2, 2] = 1.0 - one_c * (x * x + y * y)
                for a in range(3):
                    for b in range(3):
                        product[a, b] = (
                            local[a, 0] * step[0, b]
                            + local[a, 1] * step[1, b]
                            + local[a, 2] * step[2, b]
                        )
                local[:, :] = product
            for a in range(3):
                dof = trans_dofs[s, a]
                offset[a] = offsets[s, a] + (poses[n, dof] if dof >= 0 else np.float32(0.0))
            p = parents[s]
            if p < 0:
                rotations[n, s] = local
                origins[n, s] = offset
                continue
            for a in range(3):
                for b in range(3):
                    rotations[n, s, a, b] = (
                        rotations[n, p, a, 0] * local[0, b]
                        + rotations[n, p, a, 1] * local[1, b]
                        + rotations[n, p, a, 2] * local[2, b]
                    )
                origins[n, s, a] = origins[n, p, a] + (
                    rotations[n, p, a, 0] * offset[0]
                    + rotations[n, p, a, 1] * offset[1]
                    + rotations[n, p, a, 2] * offset[2]
                )
        for i in range(point_segments.shape[0]):
            s = point_segments[i]
            for a in range(3):
                points[n, i, a] = origins[n, s, a] + (
                    rotations[n, s, a, 0] * point_local[i, 0]
                    + rotations[n, s, a, 1] * point_local[i, 1]
                    + rotations[n, s, a, 2] * point_local[i, 2]
                )


serves = compiled.serves_values  # float32 CPU values that need no gradient


def forward_cpu(
    model: BodyModel, poses: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Rotations (..., S, 3, 3), origins (..., S, 3) and points (..., P, 3) of poses (..., D)."""
    lead = poses.shape[:-1]
    flat = poses.detach().reshape(-1, poses.shape[-1]).contiguous().numpy()
    n, S, P = flat.shape[0], model.num_segments, model.point_segments.shape[0]
    rotations = np.empty((n, S, 3, 3), np.float32)
    origins = np.empty((n, S, 3), np.float32)
    points = np.empty((n, P, 3), np.float32)
    compiled.set_threads()
    _forward(
        flat,
        torch.cat(list(model.levels)).numpy(),
        model.parents.numpy(),
        model.offsets.numpy(),
        model.rot_dofs.numpy(),
        model.rot_axes.numpy(),
        model.trans_dofs.numpy(),
        model.point_segments.numpy(),
        model.point_local.numpy(),
        rotations,
        origins,
        points,
    )
    return (
        torch.from_numpy(rotations).reshape(*lead, S, 3, 3),
        torch.from_numpy(origins).reshape(*lead, S, 3),
        torch.from_numpy(points).reshape(*lead, P, 3),
    )
