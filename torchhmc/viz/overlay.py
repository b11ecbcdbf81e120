"""Overlay pictures: the estimate's cones, the truth's skeleton and a caption
drawn over a camera image, and every camera in one mosaic.

Images are (H, W, 3) uint8 BGR; pixels x right, y down.
"""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np

#: HumanEva's 15 markers joined as a stick figure (pairs of joint names).
STICK_FIGURE = (
    ("pelvis", "thorax"),
    ("thorax", "head_top"),
    ("thorax", "l_shoulder"),
    ("l_shoulder", "l_elbow"),
    ("l_elbow", "l_wrist"),
    ("thorax", "r_shoulder"),
    ("r_shoulder", "r_elbow"),
    ("r_elbow", "r_wrist"),
    ("pelvis", "l_hip"),
    ("l_hip", "l_knee"),
    ("l_knee", "l_ankle"),
    ("pelvis", "r_hip"),
    ("r_hip", "r_knee"),
    ("r_knee", "r_ankle"),
)
#: BGR colours: the truth's stick figure and the estimate's joints.
TRUTH_COLOUR = (40, 200, 40)
ESTIMATE_COLOUR = (70, 70, 255)


def draw_stick_figure(
    image: np.ndarray,
    pixels: np.ndarray,
    depth: np.ndarray,
    names: Sequence[str],
    colour: tuple[int, int, int],
    thickness: int = 2,
) -> np.ndarray:
    """Draw joints pixels (J, 2) named ``names`` and the bones of
    :data:`STICK_FIGURE` among them into a copy of ``image``; joints with
    depth (J,) <= 0 (behind the camera) are left out."""
    canvas = image.copy()
    where = {n: i for i, n in enumerate(names)}
    seen = np.asarray(depth) > 0
    points = np.round(np.asarray(pixels, np.float64) * 16).astype(np.int64)
    for a, b in STICK_FIGURE:
        if a in where and b in where and seen[where[a]] and seen[where[b]]:
            cv2.line(
                canvas,
                tuple(int(v) for v in points[where[a]]),
                tuple(int(v) for v in points[where[b]]),
                colour,
                thickness,
                cv2.LINE_AA,
                shift=4,
            )
    for i in range(len(names)):
        if seen[i]:
            centre = tuple(int(v) for v in points[i])
            cv2.circle(canvas, centre, 3 * 16, colour, -1, cv2.LINE_AA, shift=4)
    return canvas


def caption(image: np.ndarray, lines: Sequence[tuple[str, tuple[int, int, int]]]) -> np.ndarray:
    """Write text lines (text, BGR colour) at the top left of a copy of ``image``,
    on a translucent dark band so they read on any background."""
    canvas = image.copy()
    scale = max(0.45, image.shape[0] / 900.0)
    height = int(24 * scale / 0.6)
    width = max(cv2.getTextSize(t, cv2.FONT_HERSHEY_SIMPLEX, scale, 1)[0][0] for t, _ in lines)
    band = canvas[: height * len(lines) + 8, : min(canvas.shape[1], width + 16)]
    band[:] = (band * 0.45).astype(np.uint8)
    for k, (text, colour) in enumerate(lines):
        cv2.putText(
            canvas,
            text,
            (8, height * (k + 1)),
            cv2.FONT_HERSHEY_SIMPLEX,
            scale,
            colour,
            1,
            cv2.LINE_AA,
        )
    return canvas


#: The widest mosaic written (H.264 level 4.2 and most players stop at 1920 x 1080).
MOSAIC_MAX_WIDTH = 1920
#: The grid's shape is chosen closest to a screen's aspect.
MOSAIC_ASPECT = 16 / 9


def mosaic(views: Sequence[np.ndarray], max_width: int = MOSAIC_MAX_WIDTH) -> np.ndarray:
    """Every camera's view in one picture: a full grid, no empty cell, at most
    ``max_width`` pixels wide.

    views: C images (H_c, W_c, 3) uint8 BGR. The grid is the ``columns x rows`` with
    ``columns * rows = C`` whose picture's aspect is nearest :data:`MOSAIC_ASPECT`
    (log ratio; ties to more columns): 3 VGA views side by side (1920 x 480), 4
    portrait HD views in a row, 4 VGA views 2 x 2. Each cell is the largest view's
    size, a smaller view at its top-left. A grid wider than ``max_width`` is shrunk
    by area averaging, both axes by one factor. Returns (H, W, 3) uint8.
    """
    count = len(views)
    height = max(v.shape[0] for v in views)
    width = max(v.shape[1] for v in views)

    def misfit(columns: int) -> float:
        rows = count // columns
        return abs(np.log(columns * width / (rows * height) / MOSAIC_ASPECT))

    exact = [c for c in range(count, 0, -1) if count % c == 0]
    columns = min(exact, key=misfit)
    rows = count // columns
    grid = np.zeros((rows * height, columns * width, 3), np.uint8)
    for k, view in enumerate(views):
        r, c = divmod(k, columns)
        h, w = view.shape[:2]
        grid[r * height : r * height + h, c * width : c * width + w] = view
    if grid.shape[1] > max_width:
        scale = max_width / grid.shape[1]
        size = (max_width, max(1, round(grid.shape[0] * scale)))
        grid = cv2.resize(grid, size, interpolation=cv2.INTER_AREA)
    return grid
