"""Pictures of the body model in the cameras: filled cones, joints, sample points.

Everything here is for people to look at (demo pictures, overlays); nothing
on the filtering path depends on it. Images are (H, W, 3) uint8 BGR, as OpenCV.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np

from torchhmc.atomic import atomic_write
from torchhmc.body.geometry import ProjectedCones

_PALETTE = [  # BGR, one per segment, cycling
    (80, 80, 200),
    (60, 180, 230),
    (200, 120, 40),
    (230, 170, 90),
    (60, 160, 60),
    (120, 210, 120),
    (150, 60, 150),
    (200, 130, 200),
    (40, 140, 160),
    (100, 200, 210),
    (160, 160, 60),
]


#: Pixels further than this from the image are not drawn (cv2 takes 32-bit integers).
_FAR_PX = 1e5


def draw_cones(
    image: np.ndarray,
    cones: ProjectedCones,
    camera: int,
    joints: np.ndarray | None = None,
    show_samples: bool = False,
    alpha: float = 1.0,
) -> np.ndarray:
    """Paint one pose's cones into ``image`` (H, W, 3) uint8 for camera ``camera``.

    ``cones`` holds a single pose (no leading dims): axis_pixels (C, S, 2, 2) etc.
    Cones are painted far to near; ``joints`` (J, 2) pixels are dotted on top;
    ``show_samples`` adds the pattern's points, white where visible, red where hidden.
    Returns a new image.
    """
    canvas = image.copy()
    axis = cones.axis_pixels[camera].detach().cpu().double().numpy()  # (S, 2, 2)
    radius = cones.radius_pixels[camera].detach().cpu().double().numpy()  # (S, 2)
    depth = cones.axis_depth[camera].detach().cpu().double().numpy()  # (S, 2)
    order = np.argsort(-depth.mean(axis=1))
    for s in order:
        # behind the camera, or so near its plane that the pixels overflow cv2's integers
        if (depth[s] <= 0).any() or not (np.abs(axis[s]) < _FAR_PX).all():
            continue
        a, b = axis[s]
        direction = b - a
        length = np.linalg.norm(direction)
        normal = (
            np.array([-direction[1], direction[0]]) / length
            if length > 1e-6
            else np.array([1.0, 0.0])
        )
        quad = np.array(
            [
                a + radius[s, 0] * normal,
                b + radius[s, 1] * normal,
                b - radius[s, 1] * normal,
                a - radius[s, 0] * normal,
            ]
        )
        colour = _PALETTE[s % len(_PALETTE)]
        shade = tuple(int(c * 0.55) for c in colour)
        cv2.fillConvexPoly(
            canvas, np.round(quad * 16).astype(np.int32), colour, cv2.LINE_AA, shift=4
        )
        for end, r in ((a, radius[s, 0]), (b, radius[s, 1])):
            centre = tuple(int(v) for v in np.round(end * 16))
            cv2.circle(canvas, centre, round(float(r) * 16), colour, -1, cv2.LINE_AA, shift=4)
        cv2.polylines(
            canvas, [np.round(quad * 16).astype(np.int32)], True, shade, 1, cv2.LINE_AA, shift=4
        )
    if alpha < 1.0:
        canvas = cv2.addWeighted(canvas, alpha, image, 1.0 - alpha, 0.0)
    if show_samples:
        pixels = cones.sample_pixels[camera].detach().cpu().numpy().reshape(-1, 2)
        visible = cones.visible[camera].detach().cpu().numpy().reshape(-1)
        for (x, y), seen in zip(pixels, visible, strict=True):
            if not (abs(x) < _FAR_PX and abs(y) < _FAR_PX):
                continue
            cv2.circle(
                canvas,
                (round(float(x)), round(float(y))),
                1,
                (255, 255, 255) if seen else (0, 0, 255),
                -1,
            )
    if joints is not None:
        for x, y in joints[(np.abs(joints) < _FAR_PX).all(axis=-1)]:
            cv2.circle(canvas, (round(float(x)), round(float(y))), 3, (20, 20, 20), -1, cv2.LINE_AA)
    return canvas


def blank_views(image_sizes: Sequence[tuple[int, int]], grey: int = 235) -> list[np.ndarray]:
    """One plain (H, W, 3) uint8 canvas per camera, with a faint grid to show the frame."""
    views = []
    for w, h in image_sizes:
        view = np.full((h, w, 3), grey, np.uint8)
        for x in range(0, w, 40):
            cv2.line(view, (x, 0), (x, h - 1), (grey - 15,) * 3, 1)
        for y in range(0, h, 40):
            cv2.line(view, (0, y), (w - 1, y), (grey - 15,) * 3, 1)
        views.append(view)
    return views


def tile_views(views: Sequence[np.ndarray], labels: Sequence[str]) -> np.ndarray:
    """Panels side by side, each labelled at its top left, one picture (H, sum W, 3)."""
    height = max(v.shape[0] for v in views)
    panels = []
    for view, label in zip(views, labels, strict=True):
        panel = np.full((height, view.shape[1], 3), 255, np.uint8)
        panel[: view.shape[0]] = view
        cv2.putText(
            panel, label, (10, 26), cv2.FONT_HERSHEY_SIMPLEX, 0.8, (0, 0, 0), 2, cv2.LINE_AA
        )
        cv2.rectangle(panel, (0, 0), (panel.shape[1] - 1, height - 1), (0, 0, 0), 1)
        panels.append(panel)
    return np.concatenate(panels, axis=1)


def write_png(path: str | Path, image: np.ndarray) -> Path:
    """Write ``image`` to ``path`` atomically, so a failure leaves no half picture."""

    def write(tmp: Path) -> None:
        if not cv2.imwrite(str(tmp), image):
            raise OSError(f"{path}: OpenCV could not write the PNG")

    return atomic_write(path, write)
