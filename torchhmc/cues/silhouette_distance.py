"""A smooth silhouette cost, in pixels, that a gradient can climb down.

The likelihood's cues count sample points inside masks (cues/counts.py): a step
function of the pose, whose gradient is zero almost everywhere. This cost measures
the same two disagreements by distances instead, so it falls smoothly as the model
moves onto the silhouette:

- **outside**: the mean, over the model's visible interior sample points, of the
  distance (pixels) from the point to the silhouette (0 inside it): the exact
  Euclidean distance transform of the background (OpenCV's precise mask, made
  reproducible to the bit), read bilinearly; beyond the image, its edge's value.
  With a ``margin`` (the fit move's), each map covers only a window of the image
  holding its silhouette and ``margin`` pixels around it, where it is still exact
  (every foreground pixel is inside); beyond the window it reads the window's edge
  (a point that far off gets its pull from the unexplained term);
- **unexplained**: the mean, over the silhouette's foreground points (a fixed number
  per camera, spread evenly over the silhouette in raster order), of the distance to
  the nearest visible model point: a limb the model left out pulls the model there.

Per camera the sum of the two, averaged over the cameras that see some foreground.
Cameras of different sizes sit at the top-left of one canvas, as the observer lays
them out: the canvas beyond a smaller image reads as background at its distance.
Used by the offline fit of the filtered estimate (``smooth=fit``,
torchhmc.pipeline.fit_pass); the filters' likelihood stays the cues' counts.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import torch
import torch.nn.functional as F

from torchhmc.body.geometry import project_cones
from torchhmc.body.model import BodyModel
from torchhmc.camera.rig import Rig
from torchhmc.observe.observation import spread_samples

#: Foreground points per camera for the unexplained term.
FOREGROUND_POINTS = 300
#: Added to the distance of a hidden model point, so that no foreground point takes it
#: as its nearest (pixels).
HIDDEN_PX = 1.0e4


@dataclass(frozen=True)
class SilhouetteTargets:
    """What the cost compares a frame's poses with, for B frames and C cameras.

    distance: (B, C, h, w) float32, pixels from each pixel of a map to the nearest
    silhouette pixel (0 on it); origin: (B, C, 2) float32, the image pixel (x, y) of each
    map's top-left (0 where a map is the whole image); points: (B, C, M, 2) float32
    foreground pixels (x, y); valid: (B, C, M) bool (False for padding); seen: (B, C)
    bool, cameras with any foreground.
    """

    distance: torch.Tensor
    origin: torch.Tensor
    points: torch.Tensor
    valid: torch.Tensor
    seen: torch.Tensor

    @classmethod
    def from_silhouettes(
        cls, silhouettes: np.ndarray, points: int = FOREGROUND_POINTS, margin: int | None = None
    ) -> SilhouetteTargets:
        """Targets from silhouettes (B, C, H, W) bool; ``margin`` (pixels): maps over a
        window around the silhouettes (module docstring), one size for all, else (None)
        over the whole images."""
        b, c, h, w = silhouettes.shape
        seen = silhouettes.reshape(b, c, -1).any(-1)
        origin, (map_h, map_w) = np.zeros((b, c, 2), np.int64), (h, w)
        if margin is not None and seen.any():
            origin, (map_h, map_w) = _windows(silhouettes, seen, margin)
        distance = np.zeros((b, c, map_h, map_w), np.float32)
        drawn = np.zeros((b, c, points, 2), np.float32)
        valid = np.zeros((b, c, points), bool)
        half = np.full((c, points), 0.5)  # the middle of each stratum: the same every time
        # one OpenCV call per image (it has no batched transform): B C calls, B = 1 in
        # the fit move's frame (torchhmc.pipeline.fit_move), 3-4 cameras
        for i in range(b):
            drawn[i], valid[i] = spread_samples(silhouettes[i], points, half)
            for cam in np.flatnonzero(seen[i]):
                x0, y0 = origin[i, cam]
                window = silhouettes[i, cam, y0 : y0 + map_h, x0 : x0 + map_w]
                background = (~window).astype(np.uint8)
                exact = cv2.distanceTransform(background, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
                # OpenCV's last bits vary from call to call (5.1: up to 6e-5 px far from
                # the silhouette, by the memory the call gets); an exact distance is the
                # root of a whole number, which rounding the square recovers, so the same
                # silhouettes give the same map (the fit move feeds it back into the
                # filter, where one flipped comparison parts two runs of one seed). In
                # float32: the square's error stays below 0.2 up to 800 px, and the root of
                # a whole number rounds as float64's does.
                distance[i, cam] = np.sqrt(np.rint(np.square(exact)))
        return cls(
            torch.from_numpy(distance),
            torch.from_numpy(origin.astype(np.float32)),
            torch.from_numpy(drawn),
            torch.from_numpy(valid),
            torch.from_numpy(seen),
        )

    def to(self, device: torch.device | str) -> SilhouetteTargets:
        """The same targets on ``device``."""
        return SilhouetteTargets(*(t.to(device) for t in vars(self).values()))

    def for_autograd(self) -> SilhouetteTargets:
        """The same targets, normal copies of any made in inference mode (autograd cannot
        save those for backward)."""
        return SilhouetteTargets(
            *(t.clone() if t.is_inference() else t for t in vars(self).values())
        )


def _windows(
    silhouettes: np.ndarray, seen: np.ndarray, margin: int
) -> tuple[np.ndarray, tuple[int, int]]:
    """The maps' windows for silhouettes (B, C, H, W) bool with foreground where
    ``seen`` (B, C): each image's silhouette box grown by ``margin`` pixels, all made
    the size (h, w) of the largest (within the image), each placed over its own box
    (inside the image): origins (B, C, 2) int (x, y) and (h, w)."""
    h, w = silhouettes.shape[-2:]
    rows, cols = silhouettes.any(-1), silhouettes.any(-2)  # (B, C, H), (B, C, W)

    def span(hit: np.ndarray, size: int) -> tuple[np.ndarray, np.ndarray]:
        first = hit.argmax(-1)
        last = size - 1 - hit[..., ::-1].argmax(-1)
        return np.maximum(first - margin, 0), np.minimum(last + margin + 1, size)

    (top, bottom), (left, right) = span(rows, h), span(cols, w)
    map_h = int(np.max(np.where(seen, bottom - top, 0)))
    map_w = int(np.max(np.where(seen, right - left, 0)))
    # a box smaller than the window: the window centred on it, then moved into the image
    y0 = np.clip((top + bottom - map_h) // 2, 0, h - map_h)
    x0 = np.clip((left + right - map_w) // 2, 0, w - map_w)
    origin = np.where(seen[..., None], np.stack((x0, y0), -1), 0)
    return origin, (map_h, map_w)


def silhouette_distance(
    model: BodyModel,
    rig: Rig,
    poses: torch.Tensor,
    targets: SilhouetteTargets,
    pattern: torch.Tensor,
) -> torch.Tensor:
    """The cost (module docstring) of poses (R, B, D) (radians, metres) against the
    targets of B frames: (R, B) pixels, differentiable in the poses. ``pattern``: (K, 2)
    the interior sample pattern (body.geometry.stratified_pattern). A frame with no
    camera seeing foreground costs 0."""
    cones = project_cones(model, model.forward(poses), rig, pattern, placement="image")
    return pixel_cost(cones.sample_pixels.flatten(-3, -2), cones.visible.flatten(-2), targets)


def pixel_cost(
    pixels: torch.Tensor, seen: torch.Tensor, targets: SilhouetteTargets
) -> torch.Tensor:
    """The cost (module docstring) of model sample points at ``pixels`` (R, B, C, P, 2)
    (x, y), ``seen`` (R, B, C, P) bool where visible, against the targets of B frames:
    (R, B) pixels, differentiable in the pixels (:func:`silhouette_distance` projects
    the poses; the linearised fit move, torchhmc.pipeline.linear_descent, moves the
    pixels by its Jacobian)."""
    r, b = pixels.shape[:2]
    hidden = ~seen  # (R, B, C, P)
    visible = seen.to(pixels.dtype)
    c, h, w = targets.distance.shape[1:]
    p = pixels.shape[-2]
    # outside: the distance map read bilinearly at every point (beyond the map: its
    # edge); the runs ride in the grid's rows, so no map is copied per run
    local = pixels - targets.origin.to(pixels)[:, :, None]  # the maps' own pixels
    grid = torch.stack((local[..., 0] / (w - 1), local[..., 1] / (h - 1)), -1) * 2 - 1
    grid = grid.permute(1, 2, 0, 3, 4).reshape(b * c, r, p, 2)
    maps = targets.distance.to(pixels).reshape(b * c, 1, h, w)
    read = F.grid_sample(maps, grid, align_corners=True, padding_mode="border")
    read = read.reshape(b, c, r, p).permute(2, 0, 1, 3)  # (R, B, C, P)
    outside = (read * visible).sum(-1) / visible.sum(-1).clamp(min=1)  # (R, B, C)
    # unexplained: each foreground point to its nearest visible model point, found
    # without a gradient (the minimum's gradient is its argument's) and then measured
    points = targets.points.to(pixels)  # (B, C, M, 2)
    penalty = hidden.to(pixels.dtype) * HIDDEN_PX  # (R, B, C, P)
    with torch.no_grad():
        gaps = torch.cdist(points.expand(r, b, c, -1, 2), pixels) + penalty.unsqueeze(-2)
        nearest_index = gaps.argmin(-1)  # (R, B, C, M)
    chosen = pixels.gather(-2, nearest_index.unsqueeze(-1).expand(-1, -1, -1, -1, 2))
    nearest = torch.linalg.vector_norm(points - chosen, dim=-1) + penalty.gather(-1, nearest_index)
    valid = targets.valid.to(pixels)
    unexplained = (nearest * valid).sum(-1) / valid.sum(-1).clamp(min=1)  # (R, B, C)
    cameras = targets.seen.to(pixels)
    return ((outside + unexplained) * cameras).sum(-1) / cameras.sum(-1).clamp(min=1)


def sample_visibility(
    model: BodyModel, rig: Rig, poses: torch.Tensor, pattern: torch.Tensor
) -> torch.Tensor:
    """(R, B, C, S, K) bool: which sample points of poses (R, B, D) are seen (in front of
    the camera, hidden by no other cone), found once and kept by the linearised fit move
    (:func:`pixel_cost`'s ``seen``). No gradient (a visibility is a step of the pose)."""
    with torch.no_grad():
        kin = model.forward(poses)
        return project_cones(model, kin, rig, pattern, placement="image").visible
