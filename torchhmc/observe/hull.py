"""Where the person stands: the visual hull of one instant's silhouettes.

A voxel belongs to the hull when its centre projects inside the silhouette of
every camera used (in front of it and inside its image): the intersection of
the silhouettes' viewing cones, a superset of the body. :func:`locate_person`
carves a coarse grid over the space the cameras look at, keeps the largest
group of voxels standing together (the columns of the hull seen from above,
grouped by 8-connectivity: one person, not a ghost where two cameras' cones
cross elsewhere), then carves a fine grid around it. It gives the hull's
centroid, its lowest and highest points and its volume.

World: metres, z up, the floor at z = 0 (as everywhere in torchhmc). The
search space is a box around the point nearest to every camera's optical
axis (the rig's centre), as wide as the cameras are far from it, from the
floor to ``TOP_M`` (below the floor, cameras that look down carve cones
reaching under the feet).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import torch

from torchhmc.camera.rig import Rig

#: Coarse and fine voxel edges, metres: the coarse pass finds the person (a torso is
#: 3-4 coarse voxels across), the fine one measures them.
COARSE_M = 0.08
FINE_M = 0.02
#: The search box's lowest and highest z, metres: the floor (z = 0), since cameras that
#: look down carve cones that reach below a standing person's feet.
BOTTOM_M = 0.0
TOP_M = 2.6
#: The head's top is looked for within this distance of the hull's centroid, seen from
#: above, metres: the torso's half width, short of a hand held beside the head.
CROWN_RADIUS_M = 0.15
#: Points projected per call (bounds the (C, P, 2) temporaries).
_CHUNK = 262_144


@dataclass(frozen=True)
class HullEstimate:
    """The person's visual hull at one instant.

    centre: (3,) the centroid of the hull's voxels, metres, world frame.
    bottom_z, top_z: the lowest and highest voxel faces, metres (the floor is
    z = 0: ``bottom_z`` near 0 is a person standing on it). crown_z: the
    highest voxel face within ``CROWN_RADIUS_M`` of the centroid's vertical
    (the head's top, where a raised hand beside it is not). volume_m3: the
    hull's volume. voxel_m: the fine voxel's edge.
    """

    centre: tuple[float, float, float]
    bottom_z: float
    top_z: float
    crown_z: float
    volume_m3: float
    voxel_m: float

    @property
    def height_m(self) -> float:
        """The crown above the floor: the person's stature when they stand on it (the
        lowest point is no measure: shadow suppression often takes the feet)."""
        return self.crown_z


def rig_centre(rig: Rig) -> torch.Tensor:
    """(3,) the point nearest to every camera's optical axis (least squares), metres."""
    centres = rig.centres.double()
    axes = rig.optical_axes.double()
    eye = torch.eye(3, dtype=torch.float64, device=centres.device)
    across = eye - axes[:, :, None] * axes[:, None, :]  # (C, 3, 3): off-axis part
    return torch.linalg.solve(across.sum(0), (across @ centres[..., None]).sum(0)[:, 0])


def inside_silhouettes(
    points: torch.Tensor, silhouettes: torch.Tensor, cameras: torch.Tensor, rig: Rig
) -> torch.Tensor:
    """(P,) bool: world points (P, 3), metres, inside the silhouette of every camera
    marked in ``cameras`` (C,) bool: in front of it, inside its image and on a True
    pixel of ``silhouettes`` (C, H, W) bool (the pixel nearest the projection)."""
    rig = rig.to(points.device, torch.float32)
    c, h, w = silhouettes.shape
    used = torch.nonzero(cameras).flatten()
    out = torch.empty(points.shape[0], dtype=torch.bool, device=points.device)
    for first in range(0, points.shape[0], _CHUNK):
        chunk = points[first : first + _CHUNK].float()
        pixels, depth = rig.project(chunk)  # (C, P, 2), (C, P)
        x = torch.round(pixels[..., 0]).long()
        y = torch.round(pixels[..., 1]).long()
        seen = (depth > 0) & (x >= 0) & (x < w) & (y >= 0) & (y < h)
        flat = silhouettes.reshape(c, -1)
        index = (y.clamp(0, h - 1) * w + x.clamp(0, w - 1)).clamp(0, h * w - 1)
        on = torch.gather(flat, 1, index) & seen  # (C, P)
        out[first : first + _CHUNK] = on[used].all(dim=0)
    return out


def grid_centres(
    lower: np.ndarray, upper: np.ndarray, voxel: float
) -> tuple[torch.Tensor, tuple[int, ...]]:
    """Voxel centres (X * Y * Z, 3) of the box [lower, upper], metres, x slowest."""
    axes = [
        torch.arange(lo + voxel / 2, hi, voxel, dtype=torch.float64)
        for lo, hi in zip(lower, upper, strict=True)
    ]
    mesh = torch.meshgrid(*axes, indexing="ij")
    return torch.stack([m.reshape(-1) for m in mesh], dim=-1), tuple(len(a) for a in axes)


def largest_group(occupied: np.ndarray) -> np.ndarray:
    """The voxels (X, Y, Z) bool of the largest group of columns touching from above."""
    columns = occupied.sum(axis=2)  # (X, Y) voxels per column
    count, labels = cv2.connectedComponents((columns > 0).astype(np.uint8), connectivity=8)
    if count <= 1:
        return np.zeros_like(occupied)
    sizes = np.bincount(labels.ravel(), weights=columns.ravel(), minlength=count)
    sizes[0] = 0
    keep = labels == int(np.argmax(sizes))
    return occupied & keep[:, :, None]


def _carve(
    lower: np.ndarray,
    upper: np.ndarray,
    voxel: float,
    silhouettes: torch.Tensor,
    cameras: torch.Tensor,
    rig: Rig,
) -> tuple[np.ndarray, np.ndarray]:
    """The largest group's voxel centres (V, 3) and its (X, Y, Z) bool occupancy."""
    centres, shape = grid_centres(lower, upper, voxel)
    occupied = inside_silhouettes(centres, silhouettes, cameras, rig).cpu().numpy()
    person = largest_group(occupied.reshape(shape))
    return centres.numpy()[person.reshape(-1)], person


def locate_person(
    silhouettes: torch.Tensor,
    cameras: torch.Tensor,
    rig: Rig,
    coarse_m: float = COARSE_M,
    fine_m: float = FINE_M,
) -> HullEstimate | None:
    """The person's hull from silhouettes (C, H, W) bool of the cameras marked in
    ``cameras`` (C,) bool (at least two); None when the silhouettes' cones meet
    nowhere in the search space (module docstring)."""
    silhouettes = silhouettes.to(torch.bool)
    cameras = cameras.to(torch.bool) & silhouettes.flatten(1).any(dim=1)
    if int(cameras.sum()) < 2:
        return None
    centre = rig_centre(rig).cpu().numpy()
    reach = float(np.median(np.linalg.norm(rig.centres.double().cpu().numpy() - centre, axis=1)))
    lower = np.array([centre[0] - reach, centre[1] - reach, BOTTOM_M])
    upper = np.array([centre[0] + reach, centre[1] + reach, TOP_M])
    coarse, _ = _carve(lower, upper, coarse_m, silhouettes, cameras, rig)
    if len(coarse) == 0:
        return None
    # The fine pass: the coarse group's box, one coarse voxel wider on every side
    # (the coarse test misses limbs thinner than its voxel).
    margin = 1.5 * coarse_m
    lower = np.maximum(coarse.min(axis=0) - margin, [-np.inf, -np.inf, BOTTOM_M])
    upper = np.minimum(coarse.max(axis=0) + margin, [np.inf, np.inf, TOP_M])
    fine, _ = _carve(lower, upper, fine_m, silhouettes, cameras, rig)
    if len(fine) == 0:
        return None
    middle = fine.mean(axis=0)
    near = np.linalg.norm(fine[:, :2] - middle[:2], axis=1) <= CROWN_RADIUS_M
    column = fine[near] if near.any() else fine
    return HullEstimate(
        centre=tuple(float(v) for v in middle),  # type: ignore[arg-type]
        bottom_z=float(fine[:, 2].min() - fine_m / 2),
        top_z=float(fine[:, 2].max() + fine_m / 2),
        crown_z=float(column[:, 2].max() + fine_m / 2),
        volume_m3=float(len(fine) * fine_m**3),
        voxel_m=float(fine_m),
    )
