"""Projection into every camera on CPU as one compiled loop (numba).

:func:`project_cpu` computes what :meth:`torchhmc.camera.rig.Rig.project`
does (the camera transform, the division by depth, OpenCV's
radial-tangential distortion and the intrinsics) for CPU tensors without
gradients, in one pass instead of some thirty tensor operations over
(poses × cameras × points). A test compares it with the tensor version.
"""

from __future__ import annotations

import numpy as np
import torch

from torchhmc import compiled
from torchhmc.compiled import jit, numba


@jit(parallel=True)
def _project(
    points: np.ndarray,
    R: np.ndarray,
    t: np.ndarray,
    K: np.ndarray,
    dist: np.ndarray,
    pixels: np.ndarray,
    depth: np.ndarray,
) -> None:
    """points (N, P, 3); R (C, 3, 3), t (C, 3), K (C, 3, 3), dist (C, 5); writes
    pixels (N, C, P, 2) and depth (N, C, P)."""
    n_poses, n_points = points.shape[:2]
    cameras = R.shape[0]
    for i in numba.prange(n_poses * cameras):
        n, c = i // cameras, i % cameras
        k1, k2, p1, p2, k3 = dist[c, 0], dist[c, 1], dist[c, 2], dist[c, 3], dist[c, 4]
        fx, skew, cx, fy, cy = K[c, 0, 0], K[c, 0, 1], K[c, 0, 2], K[c, 1, 1], K[c, 1, 2]
        for p in range(n_points):
            px, py, pz = points[n, p, 0], points[n, p, 1], points[n, p, 2]
            xc = R[c, 0, 0] * px + R[c, 0, 1] * py + R[c, 0, 2] * pz + t[c, 0]
            yc = R[c, 1, 0] * px + R[c, 1, 1] * py + R[c, 1, 2] * pz + t[c, 1]
            zc = R[c, 2, 0] * px + R[c, 2, 1] * py + R[c, 2, 2] * pz + t[c, 2]
            z = max(zc, np.float32(1e-6))
            x, y = xc / z, yc / z
            r2 = x * x + y * y
            radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
            xy = x * y
            xd = x * radial + 2.0 * p1 * xy + p2 * (r2 + 2.0 * x * x)
            yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * xy
            pixels[n, c, p, 0] = fx * xd + skew * yd + cx
            pixels[n, c, p, 1] = fy * yd + cy
            depth[n, c, p] = zc


serves = compiled.serves_values  # float32 CPU values that need no gradient


def project_cpu(
    points: torch.Tensor, R: torch.Tensor, t: torch.Tensor, K: torch.Tensor, dist: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """World points (..., P, 3), metres -> pixels (..., C, P, 2) and depth (..., C, P)."""
    lead, P, C = points.shape[:-2], points.shape[-2], R.shape[0]
    flat = points.detach().reshape(-1, P, 3).contiguous().numpy()
    pixels = np.empty((flat.shape[0], C, P, 2), np.float32)
    depth = np.empty((flat.shape[0], C, P), np.float32)

    def arr(x: torch.Tensor) -> np.ndarray:
        return x.detach().to(torch.float32).contiguous().numpy()

    compiled.set_threads()
    _project(flat, arr(R), arr(t), arr(K), arr(dist), pixels, depth)
    return (
        torch.from_numpy(pixels).reshape(*lead, C, P, 2),
        torch.from_numpy(depth).reshape(*lead, C, P),
    )
