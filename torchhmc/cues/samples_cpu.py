"""The silhouette and dual cues' counts on CPU in one compiled pass (numba).

For each pose and camera, :func:`sample_counts` places the sample pattern on
every cone in the image (as ``placement="image"`` does), removes hidden parts
(:func:`torchhmc.body.occlusion_cpu.hide_pose`), looks the visible points up
in the silhouette and sums what the two cues need: the visible points, those
on the silhouette, and the image area those stand for. Nothing of size
(poses × cameras × segments × points) is ever stored, which is what the
tensor path spends most of its time on. The tensor path gives the same
figures (tests compare them) and serves on other devices.
"""

from __future__ import annotations

import math

import numpy as np
import torch

from torchhmc import compiled
from torchhmc.body.geometry import ProjectedAxes
from torchhmc.body.occlusion_cpu import hide_pose
from torchhmc.compiled import jit, numba
from torchhmc.cues.masks import MaskLookup


@jit(parallel=True)
def _counts(
    axis_pixels: np.ndarray,
    axis_depth: np.ndarray,
    radius_pixels: np.ndarray,
    cap_pixels: np.ndarray,
    radius_metres: np.ndarray,
    pattern: np.ndarray,
    masks: np.ndarray,
    height: int,
    width: int,
    margin: float,
    hidden_parts: bool,
    seen: np.ndarray,
    hits: np.ndarray,
    covered: np.ndarray,
) -> None:
    """axis_pixels (N, C, S, 2, 2), axis_depth, radius_pixels and cap_pixels
    (N, C, S, 2), radius_metres (S, 2), pattern (K, 2), masks the MaskLookup
    buffer; writes seen, hits (N, C) int32 and covered (N, C) float64."""
    n_poses, cameras, segments = axis_pixels.shape[:3]
    points = pattern.shape[0]
    plane = (height + 2) * (width + 2)
    r_a = radius_metres[:, 0].copy()
    dr = radius_metres[:, 1] - radius_metres[:, 0]
    for i in numba.prange(n_poses * cameras):
        n, c = i // cameras, i % cameras
        qx = np.empty((segments, points), np.float32)
        qy = np.empty((segments, points), np.float32)
        front = np.empty((segments, points), np.float32)
        depth = np.empty((segments, points), np.float32)
        area = np.empty((segments, points), np.float32)
        hidden = np.zeros((segments, points), np.bool_)
        fields = np.empty((11, segments), np.float32)  # the ConeImages, as cone_images
        for s in range(segments):
            ax, ay = axis_pixels[n, c, s, 0, 0], axis_pixels[n, c, s, 0, 1]
            wx, wy = axis_pixels[n, c, s, 1, 0] - ax, axis_pixels[n, c, s, 1, 1] - ay
            length = np.float32(math.sqrt(wx * wx + wy * wy))
            if length > 1e-9:
                nx, ny = wy / length, -wx / length
            else:
                nx, ny = np.float32(1.0), np.float32(0.0)
            rp0, rp1 = radius_pixels[n, c, s, 0], radius_pixels[n, c, s, 1]
            z0, z1 = axis_depth[n, c, s, 0], axis_depth[n, c, s, 1]
            fields[0, s], fields[1, s], fields[2, s], fields[3, s] = ax, ay, wx, wy
            fields[4, s] = 1.0 / max(wx * wx + wy * wy, np.float32(1e-9))
            fields[5, s], fields[6, s] = rp0, rp1 - rp0
            fields[7, s], fields[8, s] = cap_pixels[n, c, s, 0], cap_pixels[n, c, s, 1]
            fields[9, s], fields[10, s] = z0, z1 - z0
            for k in range(points):
                t, across = pattern[k, 0], pattern[k, 1]
                rho = rp0 + t * (rp1 - rp0)
                qx[s, k] = ax + t * wx + (across * rho) * nx
                qy[s, k] = ay + t * wy + (across * rho) * ny
                z = z0 + t * (z1 - z0)
                r = r_a[s] + t * dr[s]
                front[s, k] = z - r * math.sqrt(max(np.float32(1.0) - across * across, 0.0))
                depth[s, k] = z
                area[s, k] = length * np.float32(2.0) * rho / np.float32(points)
        if hidden_parts and segments > 1:
            hide_pose(qx, qy, front, fields, r_a, dr, margin, hidden)
        n_seen, n_hits, area_sum = 0, 0, 0.0
        for s in range(segments):
            for k in range(points):
                if not depth[s, k] > 0 or hidden[s, k]:
                    continue
                n_seen += 1
                x = min(max(math.floor(qx[s, k] + 1.5), 0), width + 1)
                y = min(max(math.floor(qy[s, k] + 1.5), 0), height + 1)
                if masks[c * plane + y * (width + 2) + x] != 0:
                    n_hits += 1
                    area_sum += area[s, k]
        seen[n, c], hits[n, c], covered[n, c] = n_seen, n_hits, area_sum


def sample_counts(
    axes: ProjectedAxes,
    pattern: torch.Tensor,
    masks: MaskLookup,
    hidden_parts: bool = True,
    margin: float = 0.02,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Per pose and camera (..., C): the visible sample points, those on the
    silhouette, and the area those stand for (square pixels), from the cones'
    projected ``axes`` (CPU tensors, leading dims ...) and the pattern (K, 2)."""
    lead = axes.axis_pixels.shape[:-4]
    C = axes.axis_pixels.shape[-4]

    def flat(x: torch.Tensor, tail: int) -> np.ndarray:
        return x.detach().reshape(-1, *x.shape[-tail:]).to(torch.float32).contiguous().numpy()

    n = int(np.prod(lead)) if lead else 1
    seen = np.empty((n, C), np.int32)
    hits = np.empty((n, C), np.int32)
    covered = np.empty((n, C), np.float64)
    compiled.set_threads()
    _counts(
        flat(axes.axis_pixels, 4),
        flat(axes.axis_depth, 3),
        flat(axes.radius_pixels, 3),
        flat(axes.cap_pixels, 3),
        axes.radius_metres.detach().to(torch.float32).contiguous().numpy(),
        pattern.detach().to(torch.float32).contiguous().numpy(),
        masks.flat.contiguous().numpy(),
        masks.height,
        masks.width,
        np.float32(margin),
        hidden_parts,
        seen,
        hits,
        covered,
    )

    def back(a: np.ndarray) -> torch.Tensor:
        return torch.from_numpy(a).reshape(*lead, C)

    return back(seen), back(hits), back(covered)
