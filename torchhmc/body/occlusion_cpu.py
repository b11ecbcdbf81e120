"""Hidden part removal on CPU as one compiled loop (numba), the hot path's largest cost.

:func:`hidden_by_others_cpu` returns exactly what
:func:`torchhmc.body.geometry.hidden_by_others` does, for tensors on the CPU.
The tensor version spends most of its time making and reading temporaries:
every (point, occluder) pair passes through some twenty elementwise ops, each
a full array. Here each pair is tested where it is, after a box and depth
test per (segment, occluder) has dropped most of them, and the poses are
shared out over torch's number of threads. On other devices the tensor
version runs (the same code on a GPU).

The first call compiles the loop (a few seconds, then cached on disk).
Whether it runs is decided by :mod:`torchhmc.compiled`.
"""

from __future__ import annotations

import math

import numpy as np
import torch

from torchhmc.compiled import jit, numba, set_threads


@jit()
def hide_pose(
    qx: np.ndarray,
    qy: np.ndarray,
    depth: np.ndarray,
    fields: np.ndarray,
    r_a: np.ndarray,
    dr: np.ndarray,
    margin: float,
    out: np.ndarray,
) -> None:
    """One pose in one camera: qx, qy, depth (S, K) float32 sample pixels and their
    front-surface depth; fields (11, S) the ConeImages fields in order; r_a, dr
    (S,) metres; out (S, K) bool, set where another segment hides the point."""
    segments, points = qx.shape
    ax, ay, wx, wy, inv_len_sq = fields[0], fields[1], fields[2], fields[3], fields[4]
    rho_a, drho, cap_a, cap_b, za, dz = (
        fields[5],
        fields[6],
        fields[7],
        fields[8],
        fields[9],
        fields[10],
    )
    for s in range(segments):
        for k in range(points):
            out[s, k] = False
        # the segment's box and its farthest front surface
        sx0, sx1 = qx[s, 0], qx[s, 0]
        sy0, sy1 = qy[s, 0], qy[s, 0]
        far = depth[s, 0]
        for k in range(1, points):
            sx0, sx1 = min(sx0, qx[s, k]), max(sx1, qx[s, k])
            sy0, sy1 = min(sy0, qy[s, k]), max(sy1, qy[s, k])
            far = max(far, depth[s, k])
        for o in range(segments):
            if o == s or not (za[o] > 0 and za[o] + dz[o] > 0):
                continue
            reach = max(max(rho_a[o], rho_a[o] + drho[o]), max(cap_a[o], cap_b[o]))
            bx, by = ax[o] + wx[o], ay[o] + wy[o]
            if (
                sx0 > max(ax[o], bx) + reach
                or sx1 < min(ax[o], bx) - reach
                or sy0 > max(ay[o], by) + reach
                or sy1 < min(ay[o], by) - reach
            ):
                continue
            if not min(za[o], za[o] + dz[o]) - max(r_a[o], r_a[o] + dr[o]) < far - margin:
                continue  # wholly behind the segment
            for k in range(points):
                if out[s, k]:
                    continue
                dx, dy = qx[s, k] - ax[o], qy[s, k] - ay[o]
                tau_free = (dx * wx[o] + dy * wy[o]) * inv_len_sq[o]
                tau = min(max(tau_free, np.float32(0.0)), np.float32(1.0))
                ex, ey = dx - tau * wx[o], dy - tau * wy[o]
                dist_sq = ex * ex + ey * ey
                if tau_free >= 0.0 and tau_free <= 1.0:
                    rho = rho_a[o] + tau * drho[o]
                elif tau_free < 0.5:
                    rho = cap_a[o]
                else:
                    rho = cap_b[o]
                rho_sq = rho * rho
                if not dist_sq < rho_sq:
                    continue
                ratio_sq = min(dist_sq / max(rho_sq, np.float32(1e-12)), np.float32(1.0))
                front = (
                    za[o]
                    + tau * dz[o]
                    - (r_a[o] + tau * dr[o]) * math.sqrt(np.float32(1.0) - ratio_sq)
                )
                out[s, k] = front < depth[s, k] - margin


@jit(parallel=True)
def _hidden(
    qx: np.ndarray,
    qy: np.ndarray,
    depth: np.ndarray,
    fields: np.ndarray,
    r_a: np.ndarray,
    dr: np.ndarray,
    margin: float,
    out: np.ndarray,
) -> None:
    """:func:`hide_pose` for every pose: qx, qy, depth, out (N, S, K); fields (N, 11, S)."""
    for n in numba.prange(qx.shape[0]):
        hide_pose(qx[n], qy[n], depth[n], fields[n], r_a, dr, margin, out[n])


def hidden_by_others_cpu(
    pixels: torch.Tensor,
    depth: torch.Tensor,
    images: tuple[torch.Tensor, ...],
    radius_metres: torch.Tensor,
    margin: float = 0.02,
) -> torch.Tensor:
    """:func:`torchhmc.body.geometry.hidden_by_others` for CPU tensors: pixels
    (..., S, K, 2), depth (..., S, K), ``images`` a ConeImages with fields (..., S),
    radius_metres (S, 2). Returns (..., S, K) bool."""
    lead, (S, K) = pixels.shape[:-3], pixels.shape[-3:-1]
    flat = pixels.detach().reshape(-1, S, K, 2).to(torch.float32)
    qx = flat[..., 0].contiguous().numpy()
    qy = flat[..., 1].contiguous().numpy()
    d = depth.detach().reshape(-1, S, K).to(torch.float32).contiguous().numpy()
    fields = torch.stack([f.detach().reshape(-1, S) for f in images], dim=1).to(torch.float32)
    radius = radius_metres.detach().to(torch.float32)
    r_a = radius[:, 0].contiguous().numpy()
    dr = (radius[:, 1] - radius[:, 0]).contiguous().numpy()
    out = np.empty(d.shape, dtype=np.bool_)
    set_threads()
    _hidden(qx, qy, d, fields.contiguous().numpy(), r_a, dr, np.float32(margin), out)
    return torch.from_numpy(out).reshape(*lead, S, K)
