"""The torch backend's projections against OpenCV's cv2.projectPoints, an independent
oracle, on the shipped rig (trinocular, with its lens distortion): the cones' axis
ends, the pattern's points placed in the world and the skin points, as the backend
computes them (body.geometry.project_axes / project_cones, cues.counts_torch), on
the run's --device and --dtype."""

from __future__ import annotations

import cv2
import numpy as np
import torch

from torchhmc.body.geometry import (
    project_axes,
    project_cones,
    silhouette_points,
    stratified_pattern,
)
from torchhmc.body.model import BodyModel
from torchhmc.camera.rig import Rig, matrix_to_rodrigues
from torchhmc.cues.counts import SampleScene
from torchhmc.cues.counts_torch import TorchBackend
from torchhmc.cues.masks import MaskLookup


def _opencv(rig: Rig, points: torch.Tensor) -> np.ndarray:
    """World points (C, P, 3), camera c's own in row c -> pixels (C, P, 2) by cv2.projectPoints."""
    rig64 = rig.to("cpu", torch.float64)
    rvecs = matrix_to_rodrigues(rig64.R).numpy()
    out = []
    for c in range(rig64.num_cameras):
        pixels, _ = cv2.projectPoints(
            points[c].cpu().double().numpy(),
            rvecs[c],
            rig64.t[c].numpy(),
            rig64.K[c].numpy(),
            rig64.dist[c].numpy(),
        )
        out.append(pixels.reshape(-1, 2))
    return np.stack(out)


def _poses(model: BodyModel, n: int) -> torch.Tensor:
    """(n, D) float64 poses around the neutral one, standing at the rig's look-at point."""
    gen = torch.Generator().manual_seed(3)
    poses = model.neutral.double() + 0.3 * torch.randn(n, model.num_dofs, generator=gen).double()
    poses[:, :3] = model.neutral[:3].double() + 0.2 * torch.randn(n, 3, generator=gen).double()
    return poses


def test_the_torch_backend_projects_as_opencv(
    rig: Rig, device: torch.device, dtype: torch.dtype
) -> None:
    assert rig.dist.abs().amax() > 0.01  # the shipped rig has a lens distortion to test
    spec_model = BodyModel.load("cones22")
    model = BodyModel.from_spec(spec_model.spec, device, dtype)
    cams = rig.to(device, dtype)
    poses = _poses(spec_model, 8).to(device, dtype)
    kin = model.forward(poses)
    tolerance = 1e-3 if dtype == torch.float64 else 2e-3
    C = cams.num_cameras

    # the cones' axis ends (every placement starts from them)
    axes = project_axes(model, kin, cams)
    ends = torch.stack([axes.starts, axes.ends], dim=-2).reshape(-1, 3)  # (n * S * 2, 3)
    got = axes.axis_pixels.reshape(8, C, -1, 2).transpose(0, 1).reshape(C, -1, 2)
    want = _opencv(rig, ends.expand(C, -1, -1))
    assert bool((axes.axis_depth > 0).all())
    np.testing.assert_allclose(got.cpu().double().numpy(), want, atol=tolerance)

    # the pattern's points placed in the world, each projected with the distortion
    pattern = stratified_pattern(5, 4, dtype, device)
    cones = project_cones(model, kin, cams, pattern, placement="world", hidden_parts=False)
    points, _ = silhouette_points(
        axes.starts,
        axes.ends,
        axes.radius_metres[:, 0],
        axes.radius_metres[:, 1],
        cams.centres,
        pattern,
    )  # (n, C, S, K, 3)
    world = points.transpose(0, 1).reshape(C, -1, 3)
    got = cones.sample_pixels.transpose(0, 1).reshape(C, -1, 2)
    np.testing.assert_allclose(got.cpu().double().numpy(), _opencv(rig, world), atol=tolerance)

    # the skin points, through the kernel's contract
    w, h = cams.canvas_size
    empty = MaskLookup.from_masks(torch.zeros(C, h, w, dtype=torch.uint8, device=device))
    named = torch.arange(kin.points.shape[-2], device=device)
    scene = SampleScene(
        model,
        cams,
        pattern,
        torch.arange(model.radius_start.shape[0], device=device),
        named,
        {"silhouette": empty},
        interior_layer="silhouette",
    )
    counts = TorchBackend().counts(poses, scene)
    got = counts.skin_pixels.transpose(0, 1).reshape(C, -1, 2)
    want = _opencv(rig, kin.points.reshape(-1, 3).expand(C, -1, -1))
    np.testing.assert_allclose(got.cpu().double().numpy(), want, atol=tolerance)
    assert bool((counts.hits == 0).all())  # an empty silhouette: no hit anywhere
