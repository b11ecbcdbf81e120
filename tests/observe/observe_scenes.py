"""Generated test images with known answers: a textured room, a person-like blob, a soft shadow.

Also imported by scripts/bench_observe.py (which puts this folder on sys.path).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

#: BGR colours inside the default YCrCb skin box, light to dark.
SKIN_BGR = ((120, 150, 215), (95, 125, 185), (70, 95, 150))


@dataclass(frozen=True)
class Scene:
    """One camera's generated view.

    plate: (H, W, 3) uint8 empty scene. image: (H, W, 3) uint8 with the
    person, shadow and noise. foreground: (H, W) bool person pixels.
    shadow: (H, W) bool pixels darkened by at least a fifth, outside the person.
    skin: (H, W) bool face and hands. skin_centres: (K, 2) float ellipse
    centres (x, y) of the face and hands, pixels.
    """

    plate: np.ndarray
    image: np.ndarray
    foreground: np.ndarray
    shadow: np.ndarray
    skin: np.ndarray
    skin_centres: np.ndarray


def textured_background(rng: np.random.Generator, h: int = 480, w: int = 640) -> np.ndarray:
    """(H, W, 3) uint8: smooth colour patches, a tiled floor, some sharp clutter."""
    coarse = rng.uniform(70, 190, (6, 8, 3)).astype(np.float32)
    image = cv2.resize(coarse, (w, h), interpolation=cv2.INTER_CUBIC)
    fine = cv2.GaussianBlur(rng.normal(0, 18, (h, w, 3)).astype(np.float32), (0, 0), 2.0)
    image += fine
    floor = int(0.62 * h)
    image[floor:] *= 0.85
    for x in range(0, w, 48):
        image[floor:, x : x + 2] *= 0.7
    for y in range(floor, h, 24):
        image[y : y + 2] *= 0.7
    for _ in range(12):
        x, y = int(rng.integers(0, w - 40)), int(rng.integers(0, floor - 40))
        colour = tuple(float(v) for v in rng.uniform(40, 220, 3))
        cv2.rectangle(image, (x, y), (x + int(rng.integers(10, 40)), y + 30), colour, -1)
    return np.clip(image, 0, 255).astype(np.uint8)


def person(
    h: int, w: int, cx: float, feet_y: float, height: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Label images (H, W) uint8 of a standing figure: 1 shirt, 2 trousers, 3 skin.

    Returns labels, the skin ellipse centres (3, 2) (face, left hand, right
    hand), the person's footprint centre (x, y) and its half width.
    """
    labels = np.zeros((h, w), np.uint8)
    s = height / 300.0
    top = feet_y - height

    def ellipse(centre: tuple[float, float], axes: tuple[float, float], angle: float, v: int):
        c = (round(centre[0]), round(centre[1]))
        cv2.ellipse(labels, c, (round(axes[0]), round(axes[1])), angle, 0, 360, v, -1)

    ellipse((cx - 14 * s, feet_y - 70 * s), (13 * s, 75 * s), 4, 2)
    ellipse((cx + 14 * s, feet_y - 70 * s), (13 * s, 75 * s), -4, 2)
    ellipse((cx, top + 110 * s), (34 * s, 65 * s), 0, 1)
    ellipse((cx - 44 * s, top + 110 * s), (10 * s, 55 * s), 20, 1)
    ellipse((cx + 44 * s, top + 110 * s), (10 * s, 55 * s), -20, 1)
    centres = np.array(
        [
            (cx, top + 25 * s),
            (cx - 64 * s, top + 160 * s),
            (cx + 64 * s, top + 160 * s),
        ]
    )
    ellipse(tuple(centres[0]), (17 * s, 23 * s), 0, 3)
    ellipse(tuple(centres[1]), (8 * s, 11 * s), 20, 3)
    ellipse(tuple(centres[2]), (8 * s, 11 * s), -20, 3)
    return labels, centres, np.array([cx, feet_y]), np.array(30 * s)


def is_skin_colour(bgr: np.ndarray, margin: float = 0.0) -> bool:
    """Whether a BGR colour lies in the default YCrCb skin box grown by ``margin`` levels."""
    pixel = np.clip(np.rint(bgr), 0, 255).astype(np.uint8).reshape(1, 1, 3)
    y, cr, cb = (float(v) for v in cv2.cvtColor(pixel, cv2.COLOR_BGR2YCrCb)[0, 0])
    return (
        y >= 40 - margin
        and 133 - margin <= cr <= 173 + margin
        and 77 - margin <= cb <= 127 + margin
    )


def _clothing(rng: np.random.Generator, lo: float = 30, hi: float = 220) -> np.ndarray:
    """A BGR clothing colour well outside the skin box (the skin tests need it to be)."""
    while True:
        colour = rng.uniform(lo, hi, 3)
        if not is_skin_colour(colour, margin=12) and not is_skin_colour(colour * 1.1, margin=12):
            return colour


def make_scene(
    seed: int,
    h: int = 480,
    w: int = 640,
    noise: float = 3.0,
    shadow_strength: float = 0.5,
    gain: float = 1.0,
    room: int | None = None,
    x: float | None = None,
) -> Scene:
    """A textured room with a figure, its soft floor shadow, Gaussian noise and a global gain.

    room: seed of the background (default ``seed``), so that several scenes
    can share a room. x: the figure's centre as a fraction of the width
    (default: drawn from ``seed``).
    """
    rng = np.random.default_rng(seed)
    plate = textured_background(np.random.default_rng(seed if room is None else room), h, w)
    height = float(rng.uniform(0.55, 0.7) * h)
    cx = float(rng.uniform(0.3, 0.7) * w)
    if x is not None:
        cx = x * w
    feet_y = float(rng.uniform(0.85, 0.95) * h)
    labels, centres, foot, half_width = person(h, w, cx, feet_y, height)
    # The soft shadow: a flat ellipse from the feet away to one side, blurred edges.
    darkness = np.zeros((h, w), np.float32)
    side = float(rng.choice([-1.0, 1.0]))
    centre = (round(foot[0] + side * 3.0 * float(half_width)), round(foot[1] - 4))
    axes = (round(4.0 * float(half_width)), round(1.0 * float(half_width)))
    cv2.ellipse(darkness, centre, axes, 0, 0, 360, 1.0, -1)
    darkness = cv2.GaussianBlur(darkness, (0, 0), 6.0) * shadow_strength
    # Shadows are lit by the ambient light alone, slightly bluer than the direct light.
    tint = np.array([1.06, 1.0, 0.95], np.float32)
    image = plate.astype(np.float32) * (1.0 - darkness[..., None] * tint)
    shirt, trousers = _clothing(rng), _clothing(rng, 20, 90)
    skin = np.array(SKIN_BGR[int(rng.integers(0, len(SKIN_BGR)))], np.float32)
    # Vertical shading so the figure is not flat colour.
    shade = np.linspace(1.1, 0.85, h, dtype=np.float32)[:, None, None]
    for value, colour in ((1, shirt), (2, trousers), (3, skin)):
        where = labels == value
        image[where] = np.broadcast_to(colour[None, None, :] * shade, (h, w, 3))[where]
    image = image * gain + rng.normal(0, noise, image.shape)
    foreground = labels > 0
    return Scene(
        plate=plate,
        image=np.clip(np.rint(image), 0, 255).astype(np.uint8),
        foreground=foreground,
        shadow=(darkness > 0.2) & ~foreground,
        skin=labels == 3,
        skin_centres=centres,
    )


def iou(a: np.ndarray, b: np.ndarray) -> float:
    """Intersection over union of two bool masks of the same shape."""
    union = np.logical_or(a, b).sum()
    return float(np.logical_and(a, b).sum() / union) if union else 1.0
