"""Observation at a reduced resolution (``observe.max_pixels``): the rig scaled with the
images, against OpenCV's own area resize as the oracle of the half-pixel convention."""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np
import pytest
import torch
from observe_scenes import iou, make_scene

from torchhmc.camera.calibration import load_rig
from torchhmc.camera.rig import make_rig
from torchhmc.observe.observation import (
    fit_images,
    observation_rig,
    observer_from_config,
    reduction,
)
from torchhmc.sequence.loader import Frame


def _hd_rig(sizes: list[tuple[int, int]] | None = None):
    """Portrait HD cameras (1080 x 1920 by default) with distortion, looking at the origin."""
    sizes = sizes or [(1080, 1920), (1080, 1920)]
    base = load_rig("trinocular", dtype=torch.float64)
    K = []
    for w, h in sizes:
        K.append([[1500.0, 0.0, (w - 1) / 2 + 7.3], [0.0, 1498.0, (h - 1) / 2 - 5.1], [0, 0, 1]])
    c = len(sizes)
    dist = np.tile([-0.05, 0.14, 0.0006, 0.0007, 0.0], (c, 1))
    return make_rig(
        [f"cam{i}" for i in range(c)],
        np.array(K),
        dist,
        base.R[:c].numpy(),
        base.t[:c].numpy(),
        sizes,
        dtype=torch.float64,
    )


def test_the_default_leaves_a_vga_rig_alone_and_brings_hd_to_vga_pixel_counts() -> None:
    vga = load_rig("trinocular")
    assert observation_rig(vga, 640 * 480) is vga
    assert observation_rig(_hd_rig(), 0).image_sizes == ((1080, 1920),) * 2  # 0: full
    assert reduction(_hd_rig(), 640 * 480) == 3  # 1/2 would leave 518400 pixels
    scaled = observation_rig(_hd_rig(), 640 * 480)
    assert scaled.image_sizes == ((360, 640),) * 2
    assert reduction(load_rig("trinocular"), 640 * 480) == 1
    assert reduction(_hd_rig([(1088, 1920), (640, 480)]), 0) == 1
    assert observation_rig(_hd_rig([(1088, 1920), (640, 480)]), 640 * 480).image_sizes == (
        (362, 640),
        (213, 160),
    )  # one divisor for the rig, sizes floored


@pytest.mark.parametrize("factor", [0.25, 1 / 3, 0.5, 2.25])
def test_a_world_point_lands_on_the_scaled_pixel(factor: float) -> None:
    """p' = s (p + 0.5) - 0.5 on both axes, with distortion, depth unchanged."""
    rig = _hd_rig()
    small = rig.scaled(factor)
    points = torch.tensor(
        [[0.0, 0.0, 1.0], [0.4, -0.3, 1.7], [-0.6, 0.5, 0.2]], dtype=torch.float64
    )
    full, depth = rig.project(points)
    reduced, depth_small = small.project(points)
    torch.testing.assert_close(depth, depth_small)
    torch.testing.assert_close(reduced, factor * (full + 0.5) - 0.5, atol=1e-9, rtol=0)
    for (w, h), (nw, nh) in zip(rig.image_sizes, small.image_sizes, strict=True):
        assert (nw, nh) == (int(w * factor + 1e-9), int(h * factor + 1e-9))


@pytest.mark.parametrize("k", [2, 3, 4])
def test_the_scaled_pixel_is_where_cv2_resize_puts_a_spot(k: int) -> None:
    """A bright Gaussian spot drawn at a full-resolution pixel, shrunk by k with
    cv2.INTER_AREA: its centroid is at the scaled rig's pixel to a few hundredths (a
    convention off by half a pixel would miss by 0.25-0.38 px)."""
    rig = _hd_rig()
    small = rig.scaled(1 / k)
    w, h = rig.image_sizes[0]
    nw, nh = small.image_sizes[0]
    point = torch.tensor([[0.3, -0.2, 1.2]], dtype=torch.float64)
    (u, v), (su, sv) = rig.project(point)[0][0, 0].tolist(), small.project(point)[0][0, 0].tolist()
    assert 50 < u < w - 50 and 50 < v < h - 50
    ys, xs = np.mgrid[0:h, 0:w]
    spot = np.exp(-((xs - u) ** 2 + (ys - v) ** 2) / (2 * 6.0**2))
    image = np.rint(spot * 60000).astype(np.uint16)
    shrunk = cv2.resize(image[: k * nh, : k * nw], (nw, nh), interpolation=cv2.INTER_AREA)
    shrunk = shrunk.astype(np.float64)
    ys, xs = np.mgrid[0:nh, 0:nw]
    centroid = (
        float((xs * shrunk).sum() / shrunk.sum()),
        float((ys * shrunk).sum() / shrunk.sum()),
    )
    assert abs(centroid[0] - su) < 0.05 and abs(centroid[1] - sv) < 0.05, (centroid, (su, sv))


def test_the_default_observation_of_a_vga_rig_is_unchanged_bit_for_bit() -> None:
    rig = load_rig("trinocular")
    scenes = [make_scene(seed) for seed in (0, 1, 2)]
    plates = np.stack([s.plate for s in scenes])
    frame = Frame(0, np.stack([s.image for s in scenes]), np.ones(3, bool), None, None)
    plain = observer_from_config({}, plates, colour=True).observe(frame)
    default = observer_from_config({}, plates, colour=True, rig=rig)
    assert default.rig is rig
    seen = default.observe(frame)
    for name in ("silhouette", "foreground_samples", "blob_centres", "edges"):
        assert torch.equal(getattr(plain, name), getattr(seen, name)), name


def test_hd_images_are_observed_reduced_with_the_rig_to_match() -> None:
    """Two portrait HD cameras: the silhouettes come at 360 x 640, where the full-size
    true silhouettes shrunk by area land (IoU), and the observer's rig is the scaled one."""
    rig = _hd_rig()
    scenes = [make_scene(seed, h=1920, w=1080) for seed in (3, 4)]
    plates = np.stack([s.plate for s in scenes])
    frame = Frame(0, np.stack([s.image for s in scenes]), np.ones(2, bool), None, None)
    observer = observer_from_config({}, plates, colour=True, rig=rig)
    assert observer.rig.image_sizes == ((360, 640),) * 2 and observer.divisor == 3
    sx = sy = 1 / 3
    K, K0 = observer.rig.K, rig.K
    torch.testing.assert_close(K[:, 0, 0], sx * K0[:, 0, 0])
    torch.testing.assert_close(K[:, 1, 1], sy * K0[:, 1, 1])
    torch.testing.assert_close(K[:, 0, 2], sx * (K0[:, 0, 2] + 0.5) - 0.5)
    torch.testing.assert_close(K[:, 1, 2], sy * (K0[:, 1, 2] + 0.5) - 0.5)
    obs = observer.observe(frame)
    assert tuple(obs.silhouette.shape) == (2, 640, 360) and obs.image_size == (360, 640)
    truth = fit_images(np.stack([s.foreground for s in scenes]), ((360, 640),) * 2, 3)
    for c in range(2):
        assert iou(obs.silhouette[c].numpy(), truth[c]) > 0.9
    full = observer_from_config({"max_pixels": 0}, plates, colour=True, rig=rig)
    assert full.rig is rig and tuple(full.observe(frame).silhouette.shape) == (2, 1920, 1080)


def test_fit_images_averages_areas_and_keeps_each_camera_at_the_top_left() -> None:
    """k = 4: each output pixel is the rounded mean of its 4 x 4 block (what area averaging
    means); a smaller second camera, 34 x 42 (not a multiple of 4: its last 2 columns and
    rows dropped), keeps its own corner of the canvas."""
    rng = np.random.default_rng(0)
    images = np.zeros((2, 64, 48, 3), np.uint8)
    images[0] = rng.integers(0, 256, (64, 48, 3))
    images[1, :42, :34] = rng.integers(0, 256, (42, 34, 3))
    sizes = load_rig("trinocular").subset([0, 1])
    sizes = dataclasses.replace(sizes, image_sizes=((48, 64), (34, 42))).scaled(1 / 4).image_sizes
    assert sizes == ((12, 16), (8, 10))
    out = fit_images(images, sizes, 4)
    assert out.shape == (2, 16, 12, 3) and out.dtype == np.uint8
    blocks = images[0].reshape(16, 4, 12, 4, 3).astype(np.float64).mean(axis=(1, 3))
    assert np.abs(out[0].astype(np.float64) - blocks).max() <= 0.5 + 1e-9
    blocks = images[1, :40, :32].reshape(10, 4, 8, 4, 3).astype(np.float64).mean(axis=(1, 3))
    assert np.abs(out[1, :10, :8].astype(np.float64) - blocks).max() <= 0.5 + 1e-9
    assert not out[1, 10:].any() and not out[1, :, 8:].any()
    masks = np.zeros((1, 8, 8), bool)
    masks[0, :, :3] = True  # columns 0-2: the first 4 x 4 blocks are 3/4 covered
    assert fit_images(masks, [(2, 2)], 4).tolist() == [[[True, False], [True, False]]]
    assert fit_images(images, [(48, 64), (34, 42)], 1) is images
