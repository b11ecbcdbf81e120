"""The linearised fit move's steps as one compiled CPU loop (numba; the ``numba`` backend
of torchhmc.pipeline.linear_descent, whose module docstring says what is computed).

Per run and step: the pixels p0 + J (x - x0); the cost's gradient in the pixels, by
hand: the bilinear distance map's slope under every visible point (grid_sample's
border rule: no slope where a point is clamped to the map's edge) and, for every
foreground point, the unit vector from its nearest model point (a hidden point
only where the camera sees none, as cues.silhouette_distance's penalty has it); the
gradient in the DOFs by J's transpose;
then Adam's update (fit_pass.Adam's, in float64) and the joint limits. About 0.2 ms a
step for 3 cameras, 200 model and 300 foreground points a camera, against 4-5 ms for
the exact torch step.
"""

from __future__ import annotations

import math
import sys

import numpy as np
import torch

from torchhmc.cues.counts_numba import _jit, numba
from torchhmc.cues.silhouette_distance import SilhouetteTargets
from torchhmc.pipeline.fit_pass import Adam
from torchhmc.pipeline.linear_descent import Linearised


def linear_steps(
    linear: Linearised,
    targets: SilhouetteTargets,
    lower: torch.Tensor,
    upper: torch.Tensor,
    steps: int,
    lr: float,
) -> torch.Tensor:
    """(R, D) float, the poses after the steps (linear_descent.descend_linearised)."""

    # C-contiguous arrays, so that one compiled version (compile_ahead's) serves every call
    def plain(*tensors: torch.Tensor) -> tuple[np.ndarray, ...]:
        return tuple(np.ascontiguousarray(t.cpu().numpy()) for t in tensors)

    run = plain(
        linear.start.double(), linear.pixels.double(), linear.jacobian.double(), linear.seen
    )
    frame = plain(
        targets.distance[0].double(),
        targets.origin[0].double(),
        targets.points[0].double(),
        targets.valid[0],
        targets.seen[0],
    )
    limits = plain(lower.double(), upper.double())
    x = _steps(run, frame, limits, steps, lr, *_ADAM)
    return torch.from_numpy(x).to(linear.start)


#: Adam's constants as the kernel takes them: beta1, beta2, eps.
_ADAM = (*Adam.BETAS, Adam.EPS)


def compile_ahead() -> None:
    """Compile the kernel into numba's disk cache now (a few seconds once; a load from
    the cache after): the tracker calls it when it is made with the fit move, so the
    first frame does not wait for the compiler."""
    if numba is None:
        return
    f8, yes = np.zeros, np.ones
    run = (f8((1, 1)), f8((1, 1, 1, 2)), f8((1, 1, 1, 2, 1)), yes((1, 1, 1), bool))
    frame = (f8((1, 2, 2)), f8((1, 2)), f8((1, 1, 2)), yes((1, 1), bool), yes(1, bool))
    _steps(run, frame, (f8(1), f8(1)), 1, 0.01, *_ADAM)


@_jit()
def _steps(
    run: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
    frame: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray],
    limits: tuple[np.ndarray, np.ndarray],
    steps: int,
    lr: float,
    beta1: float,
    beta2: float,
    eps: float,
) -> np.ndarray:
    """(R, D) the poses after the steps. run: the linearised projection, start (R, D),
    pixels (R, C, P, 2), jacobian (R, C, P, 2, D), seen (R, C, P); frame: the targets,
    maps (C, h, w), origin (C, 2), points (C, M, 2), valid (C, M), cameras (C,) seen;
    limits: lower, upper (D,)."""
    start, pixels, jacobian = run[0], run[1], run[2]
    cameras = frame[4]
    lower, upper = limits
    runs, dofs = start.shape
    n_cams, n_points = pixels.shape[1], pixels.shape[2]
    n_seen = 0
    for c in range(n_cams):
        if cameras[c]:
            n_seen += 1
    out = start.copy()
    moved = np.empty((n_cams, n_points, 2))
    slope = np.empty((n_cams, n_points, 2))
    for r in range(runs):
        x = start[r].copy()
        mean = np.zeros(dofs)
        square = np.zeros(dofs)
        for step in range(1, steps + 1):
            for c in range(n_cams):
                _camera_slope((r, c, n_seen), x, run, frame, moved, slope)
            gradient = np.zeros(dofs)  # J's transpose times the pixels' gradient
            for c in range(n_cams):
                for p in range(n_points):
                    sx, sy = slope[c, p, 0], slope[c, p, 1]
                    if sx == 0.0 and sy == 0.0:
                        continue
                    for d in range(dofs):
                        gradient[d] += sx * jacobian[r, c, p, 0, d] + sy * jacobian[r, c, p, 1, d]
            bias1 = 1 - beta1**step
            root2 = math.sqrt(1 - beta2**step)
            for d in range(dofs):
                mean[d] += (gradient[d] - mean[d]) * (1 - beta1)
                square[d] = square[d] * beta2 + (1 - beta2) * gradient[d] * gradient[d]
                x[d] -= lr / bias1 * mean[d] / (math.sqrt(square[d]) / root2 + eps)
                x[d] = min(max(x[d], lower[d]), upper[d])
        out[r] = x
    return out


@_jit()
def _camera_slope(
    at: tuple[int, int, int],
    x: np.ndarray,
    run: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
    frame: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray],
    moved: np.ndarray,
    slope: np.ndarray,
) -> None:
    """Camera c's moved pixels of run r into ``moved[c]`` (P, 2) and the cost's gradient
    in them into ``slope[c]`` (P, 2) (module docstring); ``at``: (r, c, the number of
    cameras that see foreground)."""
    r, c, n_seen = at
    start, pixels, jacobian, seen = run
    maps, origin, points, valid, cameras = frame
    n_points, dofs = pixels.shape[2], x.shape[0]
    h, w = maps.shape[1], maps.shape[2]
    for p in range(n_points):
        for k in range(2):
            value = pixels[r, c, p, k]
            for d in range(dofs):
                value += jacobian[r, c, p, k, d] * (x[d] - start[r, d])
            moved[c, p, k] = value
            slope[c, p, k] = 0.0
    if not cameras[c]:
        return
    n_visible = 0
    for p in range(n_points):
        if seen[r, c, p]:
            n_visible += 1
    share = 1.0 / max(n_visible, 1) / max(n_seen, 1)
    for p in range(n_points):  # outside: the map's slope under the point
        if not seen[r, c, p]:
            continue
        ix, gx = _clamped(moved[c, p, 0] - origin[c, 0], w)
        iy, gy = _clamped(moved[c, p, 1] - origin[c, 1], h)
        x0, y0 = min(int(ix), w - 1), min(int(iy), h - 1)  # ix, iy >= 0
        x1, y1 = min(x0 + 1, w - 1), min(y0 + 1, h - 1)
        tx, ty = ix - x0, iy - y0
        v00, v01 = maps[c, y0, x0], maps[c, y0, x1]
        v10, v11 = maps[c, y1, x0], maps[c, y1, x1]
        slope[c, p, 0] += share * gx * ((v01 - v00) * (1 - ty) + (v11 - v10) * ty)
        slope[c, p, 1] += share * gy * ((v10 - v00) * (1 - tx) + (v11 - v01) * tx)
    n_valid = 0
    for m in range(points.shape[1]):
        if valid[c, m]:
            n_valid += 1
    share = 1.0 / max(n_valid, 1) / max(n_seen, 1)
    # unexplained: each foreground point pulled by its nearest model point. A hidden
    # point is HIDDEN_PX farther: it is the nearest only where the camera sees no point
    # (the image is far smaller), so the search is by squares among the visible
    # points, or among all where none is visible
    candidates = np.empty(n_points, np.int64)  # the visible points, in order
    n_candidates = 0
    for p in range(n_points):
        if seen[r, c, p] or n_visible == 0:
            candidates[n_candidates] = p
            n_candidates += 1
    cx, cy = np.empty(n_candidates), np.empty(n_candidates)
    for q in range(n_candidates):
        cx[q], cy[q] = moved[c, candidates[q], 0], moved[c, candidates[q], 1]
    squares = np.empty(n_candidates)
    for m in range(points.shape[1]):
        if not valid[c, m]:
            continue
        fx, fy = points[c, m, 0], points[c, m, 1]
        least = np.inf
        for q in range(n_candidates):  # loops the compiler vectorises: squares, minimum
            squares[q] = (fx - cx[q]) ** 2 + (fy - cy[q]) ** 2
        for q in range(n_candidates):
            least = min(least, squares[q])
        first = 0  # the first of equals, as torch's argmin
        while first < n_candidates - 1 and squares[first] != least:
            first += 1
        best = candidates[first]
        dx, dy = fx - moved[c, best, 0], fy - moved[c, best, 1]
        length = math.hypot(dx, dy)
        if length > 0:
            slope[c, best, 0] -= share * dx / length
            slope[c, best, 1] -= share * dy / length


@_jit()
def _clamped(coordinate: float, size: int) -> tuple[float, float]:
    """grid_sample's border rule (align_corners): the coordinate clamped to [0, size - 1]
    and its slope, 0 where clamped (at the edge included, as torch has it)."""
    if coordinate <= 0:
        return 0.0, 0.0
    if coordinate >= size - 1:
        return float(size - 1), 0.0
    return coordinate, 1.0


if __name__ == "__main__":  # python -m torchhmc.pipeline.linear_descent_numba: compile ahead
    compile_ahead()
    sys.exit(0)
