"""Projection against OpenCV's cv2.projectPoints and kornia, distortion included."""

from __future__ import annotations

import cv2
import kornia
import numpy as np
import pytest
import torch

from torchhmc.camera.calibration import load_rig
from torchhmc.camera.rig import Rig, matrix_to_rodrigues


def _points_in_view(rig: Rig, n: int, seed: int) -> torch.Tensor:
    """World points in front of every camera, around the rig's working volume (metres)."""
    gen = torch.Generator().manual_seed(seed)
    centre = rig.centres.mean(0) * torch.tensor([1.0, 1.0, 0.0]) + torch.tensor([0.0, 0.0, 1.0])
    return centre + torch.tensor([2.0, 1.5, 0.9]) * (
        2 * torch.rand(n, 3, generator=gen, dtype=torch.float64) - 1
    )


def _opencv(rig: Rig, points: np.ndarray) -> np.ndarray:
    rvecs = matrix_to_rodrigues(rig.R.double()).numpy()
    out = []
    for c in range(rig.num_cameras):
        pixels, _ = cv2.projectPoints(
            points,
            rvecs[c],
            rig.t[c].double().numpy(),
            rig.K[c].double().numpy(),
            rig.dist[c].double().numpy(),
        )
        out.append(pixels.reshape(-1, 2))
    return np.stack(out)


@pytest.mark.parametrize("dtype", [torch.float64, torch.float32])
def test_fast_path_matches_opencv(rig: Rig, dtype: torch.dtype) -> None:
    points = _points_in_view(rig, 500, seed=1)
    expected = _opencv(rig, points.numpy())
    pixels, depth = rig.to(dtype=dtype).project(points.to(dtype))
    assert pixels.shape == (3, 500, 2) and depth.shape == (3, 500)
    assert (depth > 0).all()
    tolerance = 1e-3 if dtype == torch.float64 else 2e-3
    np.testing.assert_allclose(pixels.double().numpy(), expected, atol=tolerance)


def test_projection_on_the_device_matches_opencv(
    rig: Rig, device: torch.device, dtype: torch.dtype
) -> None:
    """The tensor code (what a GPU runs), on --device and --dtype, distortion included."""
    points = _points_in_view(rig, 4 * 50, seed=4)
    expected = _opencv(rig, points.numpy())  # (C, 200, 2)
    batched = points.to(device, dtype).reshape(4, 50, 3)
    pixels, depth = rig.to(device, dtype).project(batched)
    assert pixels.shape == (4, 3, 50, 2) and depth.shape == (4, 3, 50)
    assert pixels.device.type == device.type and pixels.dtype == dtype
    got = pixels.permute(1, 0, 2, 3).reshape(3, 200, 2).cpu().double().numpy()
    np.testing.assert_allclose(got, expected, atol=2e-3)


def _kornia_projection(rig: Rig, points: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """The oracle: rig.project's model through kornia (transform_points, project_points,
    distort_points); points (..., P, 3) -> pixels (..., C, P, 2), depth (..., C, P)."""
    extrinsics = torch.eye(4, dtype=rig.R.dtype).repeat(rig.num_cameras, 1, 1)
    extrinsics[:, :3, :3] = rig.R
    extrinsics[:, :3, 3] = rig.t
    lead, p = points.shape[:-2], points.shape[-2]
    flat = points.reshape(-1, p, 3)  # (B, P, 3)
    cam = kornia.geometry.linalg.transform_points(
        extrinsics[None].expand(flat.shape[0], -1, -1, -1),
        flat[:, None].expand(-1, rig.num_cameras, -1, -1),
    )  # (B, C, P, 3)
    ideal = kornia.geometry.camera.project_points(cam, rig.K[None, :, None])
    pixels = kornia.geometry.calibration.distort_points(ideal, rig.K[None], rig.dist[None])
    return (
        pixels.reshape(*lead, rig.num_cameras, p, 2),
        cam[..., 2].reshape(*lead, rig.num_cameras, p),
    )


def test_fast_path_matches_kornia_on_batches(rig: Rig) -> None:
    rig64 = rig.to(dtype=torch.float64)
    points = _points_in_view(rig, 4 * 6 * 15, seed=2).reshape(4, 6, 15, 3)
    fast, fast_depth = rig64.project(points)
    ref, ref_depth = _kornia_projection(rig64, points)
    assert fast.shape == (4, 6, 3, 15, 2)
    np.testing.assert_allclose(fast.numpy(), ref.numpy(), atol=1e-6)
    np.testing.assert_allclose(fast_depth.numpy(), ref_depth.numpy(), atol=1e-9)


def test_depth_is_distance_along_the_optical_axis(rig: Rig) -> None:
    points = _points_in_view(rig, 20, seed=3)
    _, depth = rig.to(dtype=torch.float64).project(points)
    rig64 = rig.to(dtype=torch.float64)
    along = ((points[None] - rig64.centres[:, None]) * rig64.optical_axes[:, None]).sum(-1)
    np.testing.assert_allclose(depth.numpy(), along.numpy(), atol=1e-9)


def test_bodytrack_projection_matches_opencv(bodytrack) -> None:
    rig = load_rig(bodytrack / "CALIB", dtype=torch.float64)
    # bodytrack's world is millimetres around its floor origin; ours is metres
    points = torch.tensor(
        [[0.0, 0.0, 0.0], [0.3, -0.2, 0.9], [-0.4, 0.5, 1.5]], dtype=torch.float64
    )
    pixels, _ = rig.project(points)
    np.testing.assert_allclose(pixels.numpy(), _opencv(rig, points.numpy()), atol=1e-3)
