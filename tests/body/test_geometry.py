"""Cone sample points and closed-form hidden part removal, against a 3D ray-casting oracle."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from torchhmc.body.geometry import project_cones, silhouette_points, stratified_pattern
from torchhmc.body.model import BodyModel
from torchhmc.camera.rig import Rig


def test_pattern_is_stratified() -> None:
    pattern = stratified_pattern(5, 4)
    assert pattern.shape == (20, 2)
    along, across = pattern[:, 0], pattern[:, 1]
    assert torch.allclose(torch.unique(along), torch.tensor([0.1, 0.3, 0.5, 0.7, 0.9]))
    assert torch.allclose(torch.unique(across), torch.tensor([-0.75, -0.25, 0.25, 0.75]))
    with pytest.raises(ValueError, match="expected both >= 1"):
        stratified_pattern(0, 3)


def test_sample_points_lie_across_the_cone_facing_each_camera(model: BodyModel, rig: Rig) -> None:
    gen = torch.Generator().manual_seed(5)
    poses = model.neutral + 0.4 * torch.randn(8, 22, generator=gen)
    kin = model.forward(poses)
    starts, ends = model.cone_endpoints(kin)
    pattern = stratified_pattern(4, 3)
    points, front = silhouette_points(
        starts, ends, model.radius_start, model.radius_end, rig.centres, pattern
    )
    assert points.shape == (8, 3, 10, 12, 3) and front.shape == (8, 1, 10, 12)
    axis = ends - starts
    unit = axis / axis.norm(dim=-1, keepdim=True)
    rel = points - starts[:, None, :, None, :]
    t = (rel * unit[:, None, :, None, :]).sum(-1) / axis.norm(dim=-1)[:, None, :, None]
    radial = (
        rel - (rel * unit[:, None, :, None, :]).sum(-1, keepdim=True) * unit[:, None, :, None, :]
    ).norm(dim=-1)
    radius = (
        model.radius_start[:, None]
        + pattern[:, 0] * (model.radius_end - model.radius_start)[:, None]
    )
    assert torch.allclose(t, pattern[:, 0].expand_as(t), atol=1e-5)
    assert torch.allclose(radial, (pattern[:, 1].abs() * radius).expand_as(radial), atol=1e-5)
    # the offset from the axis is perpendicular to the ray from the camera to the cone's middle
    middle = 0.5 * (starts + ends)
    ray = middle[:, None] - rig.centres[None, :, None]
    offset = points - (starts[:, None, :, None] + t[..., None] * axis[:, None, :, None])
    cosine = (offset * ray[..., None, :]).sum(-1) / (
        offset.norm(dim=-1) * ray[..., None, :].norm(dim=-1)
    )
    off_axis = pattern[:, 1].abs() > 0.1
    assert cosine[..., off_axis].abs().max() < 1e-3


def _inside_cones(points: np.ndarray, starts, ends, r0, r1, skip: int) -> np.ndarray:
    """Oracle: which points (M, 3) lie inside any solid truncated cone but ``skip``."""
    inside = np.zeros(len(points), bool)
    for s in range(len(starts)):
        if s == skip:
            continue
        axis = ends[s] - starts[s]
        length = np.linalg.norm(axis)
        u = axis / length
        rel = points - starts[s]
        along = rel @ u
        radial = np.linalg.norm(rel - along[:, None] * u, axis=1)
        t = along / length
        inside |= (t >= 0) & (t <= 1) & (radial <= r0[s] + t * (r1[s] - r0[s]))
    return inside


def _oracle_visibility(
    model: BodyModel, rig: Rig, pose: torch.Tensor, pattern: torch.Tensor, margin: float
) -> np.ndarray:
    """March from each sample's front surface towards its camera; hidden if it enters
    another cone more than ``margin`` metres before reaching the surface. (C, S, K) bool."""
    model64 = BodyModel.from_spec(model.spec, dtype=torch.float64)
    rig64 = rig.to(dtype=torch.float64)
    kin = model64.forward(pose.double())
    starts, ends = model64.cone_endpoints(kin)
    points, front = silhouette_points(
        starts, ends, model64.radius_start, model64.radius_end, rig64.centres, pattern.double()
    )
    s_np, e_np = starts.numpy(), ends.numpy()
    r0, r1 = model64.radius_start.numpy(), model64.radius_end.numpy()
    C, S, K = points.shape[:3]
    visible = np.ones((C, S, K), bool)
    steps = np.linspace(0.0, 1.0, 400)[:, None]
    for c in range(C):
        centre = rig64.centres[c].numpy()
        for s in range(S):
            for k in range(K):
                p = points[c, s, k].numpy()
                to_cam = centre - p
                dist = np.linalg.norm(to_cam)
                surface = p + to_cam / dist * front[0, s, k].item()
                span = np.linalg.norm(centre - surface) - margin
                ray = surface + (centre - surface) / np.linalg.norm(centre - surface) * (
                    margin + steps * span
                )
                visible[c, s, k] = not _inside_cones(ray, s_np, e_np, r0, r1, skip=s).any()
    return visible


def test_hidden_part_removal_agrees_with_ray_casting(model: BodyModel, rig: Rig) -> None:
    pattern = stratified_pattern(5, 4)
    poses = [
        model.spec.pose_from_dict(
            {"root_rz": 35, "l_shoulder_flex": 80, "l_elbow_flex": 90, "r_shoulder_abd": 30}
        ),
        model.spec.pose_from_dict(
            {
                "root_rz": -60,
                "r_shoulder_flex": 95,
                "r_elbow_flex": 120,
                "l_hip_flex": 70,
                "l_knee_flex": 90,
            }
        ),
        model.spec.pose_from_dict(
            {"root_rz": 150, "l_shoulder_abd": 90, "r_shoulder_flex": 40, "neck_flex": 40}
        ),
    ]
    agree, hidden_total = [], 0
    for values in poses:
        pose = torch.tensor(values)
        cones = project_cones(model, model.forward(pose), rig, pattern)
        oracle = _oracle_visibility(model, rig, pose, pattern, margin=0.02)
        agree.append((cones.visible.numpy() == oracle).mean())
        hidden_total += int((~oracle).sum())
    assert hidden_total > 50  # the poses do put limbs in front of each other
    assert min(agree) > 0.93, agree


def test_forearms_across_the_chest_hide_it_from_the_front_only(model: BodyModel, rig: Rig) -> None:
    # The person faces +y, towards cam2; cam0 and cam1 see the back.
    pattern = stratified_pattern(6, 5)
    torso = model.spec.segment_names.index("torso")

    def torso_visible(degrees: dict[str, float]) -> torch.Tensor:
        pose = torch.tensor(model.spec.pose_from_dict(degrees))
        cones = project_cones(model, model.forward(pose), rig, pattern)
        assert cones.visible.shape == (3, 10, 30)
        return cones.visible[:, torso].sum(-1)  # (C,)

    hanging = torso_visible({})
    folded = {
        "l_elbow_flex": 90,
        "l_shoulder_twist": -90,
        "r_elbow_flex": 90,
        "r_shoulder_twist": -90,
    }
    raised = torso_visible({**folded, "l_shoulder_flex": 50, "r_shoulder_flex": 50})
    assert raised[2] < hanging[2] - 3  # from the front the forearms cover the chest
    assert (raised[:2] >= hanging[:2]).all()  # from behind they are hidden by it, not hiding it


def test_batched_projection_equals_one_by_one(model: BodyModel, rig: Rig) -> None:
    gen = torch.Generator().manual_seed(9)
    poses = model.neutral + 0.5 * torch.randn(2, 3, 22, generator=gen)
    pattern = stratified_pattern(3, 2)
    batched = project_cones(model, model.forward(poses), rig, pattern)
    for r in range(2):
        for n in range(3):
            single = project_cones(model, model.forward(poses[r, n]), rig, pattern)
            for a, b in zip(batched, single, strict=True):
                assert torch.allclose(a[r, n].float(), b.float(), atol=1e-4)


def test_culled_occlusion_equals_the_dense_test(model: BodyModel, rig: Rig) -> None:
    from torchhmc.body.geometry import hidden_by_others, hidden_by_others_culled

    gen = torch.Generator().manual_seed(11)
    poses = model.neutral + 0.5 * torch.randn(200, 22, generator=gen)
    cones = project_cones(
        model, model.forward(poses), rig, stratified_pattern(5, 4), hidden_parts=False
    )
    radius = torch.stack([model.radius_start, model.radius_end], dim=-1)
    dense = hidden_by_others(cones.sample_pixels, cones.sample_depth, cones.images(), radius)
    culled = hidden_by_others_culled(
        cones.sample_pixels, cones.sample_depth, cones.images(), radius
    )
    assert dense.any() and torch.equal(dense, culled)


def test_image_placement_matches_world_placement(model: BodyModel, rig: Rig) -> None:
    gen = torch.Generator().manual_seed(12)
    poses = model.neutral + 0.3 * torch.randn(50, 22, generator=gen)
    kin = model.forward(poses)
    pattern = stratified_pattern(5, 4)
    world = project_cones(model, kin, rig, pattern, placement="world")
    image = project_cones(model, kin, rig, pattern, placement="image")
    offset = (world.sample_pixels - image.sample_pixels).norm(dim=-1)
    assert offset.flatten().quantile(0.95) < 1.0  # pixels
    assert (world.visible == image.visible).float().mean() > 0.97
    with pytest.raises(ValueError, match="expected 'world' or 'image'"):
        project_cones(model, kin, rig, pattern, placement="screen")
