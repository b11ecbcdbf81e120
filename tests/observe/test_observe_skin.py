"""Skin blobs: found at known skin-coloured ellipses, other colours ignored, knobs honoured."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
import torch
from observe_scenes import SKIN_BGR, is_skin_colour

from torchhmc.observe.skin import SkinBlobs, SkinDetector, SkinKnobs

GREY_WALL = (128, 128, 128)
BLUE_SHIRT = (190, 90, 40)


def picture(ellipses: list[tuple[tuple[int, int], tuple[int, int], tuple[int, int, int]]]):
    """(480, 640, 3) uint8: a noisy grey wall with filled, rotated ellipses (centre, axes, BGR)."""
    rng = np.random.default_rng(0)
    image = np.full((480, 640, 3), GREY_WALL, np.float32)
    for centre, axes, colour in ellipses:
        cv2.ellipse(image, centre, axes, 30, 0, 360, colour, -1)
    image += rng.normal(0, 3, image.shape)
    return np.clip(np.rint(image), 0, 255).astype(np.uint8)


def test_colours_of_the_fixture() -> None:
    assert all(is_skin_colour(np.array(c)) for c in SKIN_BGR)
    assert not is_skin_colour(np.array(BLUE_SHIRT)) and not is_skin_colour(np.array(GREY_WALL))


def test_blobs_at_skin_ellipses_and_not_at_others() -> None:
    skin = [((150, 120), (30, 40)), ((420, 300), (14, 20)), ((560, 90), (22, 12))]
    ellipses = [(c, a, SKIN_BGR[i]) for i, (c, a) in enumerate(skin)]
    ellipses.append(((300, 380), (40, 30), BLUE_SHIRT))
    image = picture(ellipses)
    blobs = SkinDetector().detect(image[None], np.array([True]))
    assert blobs.centres.shape == (1, 4, 2) and blobs.centres.dtype == torch.float32
    assert blobs.areas.shape == (1, 4) and blobs.valid.dtype == torch.bool
    assert blobs.valid.tolist() == [[True, True, True, False]]
    # Largest first: the 30x40 one, then 22x12 (264 px * pi), then 14x20 (280 px * pi).
    expected = np.array([skin[0][0], skin[1][0], skin[2][0]], np.float32)
    order = np.argsort([-a[0] * a[1] for _, a in skin], kind="stable")
    found = blobs.centres[0, :3].numpy()
    assert np.abs(found - expected[order]).max() < 2.0
    areas = blobs.areas[0, :3].numpy()
    assert np.all(np.diff(areas) <= 0)
    assert np.allclose(areas, [np.pi * a[0] * a[1] for a in np.array([s[1] for s in skin])[order]],
                       rtol=0.1)  # fmt: skip
    assert blobs.centres[0, 3].abs().sum() == 0 and blobs.areas[0, 3] == 0


def test_max_blobs_and_min_area() -> None:
    sizes = [(30, 30), (25, 25), (20, 20), (15, 15), (2, 2)]
    centres = [(80 + 120 * i, 240) for i in range(5)]
    image = picture([(c, a, SKIN_BGR[0]) for c, a in zip(centres, sizes, strict=True)])
    three = SkinDetector(SkinKnobs(max_blobs=3)).detect(image[None], np.array([True]))
    assert three.valid.shape == (1, 3) and three.valid.all()
    assert np.abs(three.centres[0].numpy() - np.array(centres[:3])).max() < 2.0
    # The ellipse of semi-axes 2 (~13 px) is under min_blob_area 30.
    many = SkinDetector(SkinKnobs(max_blobs=8)).detect(image[None], np.array([True]))
    assert many.valid.sum() == 4
    small = SkinDetector(SkinKnobs(max_blobs=8, min_blob_area=1000)).detect(
        image[None], np.array([True])
    )
    assert small.valid.sum() == 3  # pi * 20 * 20 = 1257 > 1000 > pi * 15 * 15


def test_foreground_restriction_and_absent_cameras() -> None:
    image = picture([((150, 120), (30, 40), SKIN_BGR[0]), ((450, 300), (30, 40), SKIN_BGR[1])])
    foreground = np.zeros((480, 640), bool)
    foreground[200:400, 350:550] = True  # around the second ellipse only
    detector = SkinDetector()
    blobs = detector.detect(np.stack([image, image]), np.array([True, False]), foreground[None])
    assert blobs.valid.tolist() == [[True, False, False, False], [False] * 4]
    assert np.abs(blobs.centres[0, 0].numpy() - (450, 300)).max() < 2.0
    mask = detector.mask(image, foreground)
    assert mask.dtype == np.uint8 and set(np.unique(mask)) == {0, 255}
    assert mask[120, 150] == 0 and mask[300, 450] == 255
    off = SkinDetector(SkinKnobs(in_foreground=False)).detect(
        image[None], np.array([True]), foreground[None]
    )
    assert off.valid.sum() == 2
    empty = detector.detect(image[None], np.array([True]), np.zeros((1, 480, 640), bool))
    assert not empty.valid.any()


def test_empty_blobs_and_knob_checks() -> None:
    blobs = SkinBlobs.empty(3, 5)
    assert blobs.centres.shape == (3, 5, 2) and not blobs.valid.any()
    with pytest.raises(ValueError, match="cr range"):
        SkinKnobs(cr=(180, 140))
    with pytest.raises(ValueError, match="max_blobs"):
        SkinKnobs(max_blobs=0)
