"""The edge cue: edge maps by hand, outlines against OpenCV's projection, the cost's range,
the cue on a rendered frame (it prefers the true pose to a moved limb), and the
likelihood's edge cue from the kernel's sums against the torch reference (outline
points, map reads, edge_cost)."""

from __future__ import annotations

import dataclasses
import math

import cv2
import numpy as np
import pytest
import torch
import yaml

from torchhmc.body.geometry import ProjectedAxes, project_axes
from torchhmc.body.model import BodyModel
from torchhmc.camera.rig import matrix_to_rodrigues
from torchhmc.cues.edges import (
    EdgeCue,
    edge_cost_from_sums,
    edge_sums,
    outline_points,
)
from torchhmc.cues.likelihood import Likelihood, PreparedObservation, cue_settings
from torchhmc.errors import InputError
from torchhmc.observe.edges import EdgeKnobs, edge_maps
from torchhmc.resources import config_file


def test_edge_maps_keep_the_edges_near_the_silhouette_only() -> None:
    """A bright square (the person) on grey, and a strong step in the background far
    from it: the square's border is full strength, its inside and the far step are 0."""
    image = np.full((1, 80, 120, 3), 100, np.uint8)
    image[0, 20:60, 40:80] = 200  # the person
    image[0, :, 110:] = 0  # a background edge at x = 110
    silhouette = np.zeros((1, 80, 120), bool)
    silhouette[0, 18:62, 38:82] = True
    edges = edge_maps(image, silhouette, np.array([True]), EdgeKnobs(dilate_px=5, blur_px=0))
    assert edges.dtype == np.uint8 and edges.shape == (1, 80, 120)
    assert edges[0, 40, 39:41].max() == 255 and edges[0, 19:21, 60].max() == 255
    assert edges[0, 40, 60] == 0  # inside the square: flat
    assert edges[0, :, 100:].max() == 0  # the background's step is far from the silhouette
    absent = edge_maps(image, silhouette, np.array([False]), EdgeKnobs())
    assert absent.max() == 0
    blurred = edge_maps(image, silhouette, np.array([True]), EdgeKnobs(dilate_px=5, blur_px=2.0))
    assert 0 < blurred[0, 40, 36] < 255  # a contour 4 px off still scores


def _axes(start, end, radius, depth=(2.0, 2.0)) -> ProjectedAxes:
    """One camera, one cone, given in pixels (the fields outline_points reads)."""
    t = torch.tensor
    pixels = t([[start, end]], dtype=torch.float64)[None]  # (1, 1, 2, 2)
    return ProjectedAxes(
        starts=torch.zeros(1, 3),
        ends=torch.zeros(1, 3),
        radius_metres=torch.zeros(1, 2),
        axis_pixels=pixels,
        axis_depth=t([[depth]], dtype=torch.float64),
        radius_pixels=t([[radius]], dtype=torch.float64),
        cap_pixels=t([[radius]], dtype=torch.float64),
    )


def test_outline_points_by_hand() -> None:
    """A horizontal axis from x = 10 to 90 at y = 50, radius 5 then 10 pixels: three points
    per side at 10, 50, 90 % of the axis, 5.5, 7.5, 9.5 pixels above and below."""
    pixels, valid = outline_points(_axes((10.0, 50.0), (90.0, 50.0), (5.0, 10.0)), 3)
    assert pixels.shape == (1, 1, 6, 2) and bool(valid.all())
    xs = [18.0, 50.0, 82.0]
    offsets = [5.5, 7.5, 9.5]
    expected = [(x, 50.0 + r) for x, r in zip(xs, offsets, strict=True)]
    expected += [(x, 50.0 - r) for x, r in zip(xs, offsets, strict=True)]
    torch.testing.assert_close(pixels[0, 0], torch.tensor(expected, dtype=torch.float64))
    _, end_on = outline_points(_axes((50.0, 50.0), (52.0, 50.0), (5.0, 5.0)), 3)
    _, behind = outline_points(_axes((10.0, 50.0), (90.0, 50.0), (5.0, 5.0), (2.0, -1.0)), 3)
    assert not bool(end_on.any()) and not bool(behind.any())


def test_outlines_match_opencv_projected_contour_generators(scene) -> None:
    """Each cone's outline points against an independent construction: the 3D points
    of the cone's surface where the view ray grazes it (axis point +- radius along
    axis x ray), projected by cv2.projectPoints; within 1.5 px away from the caps."""
    model = BodyModel.from_spec(scene.model.spec, dtype=torch.float64)
    rig = scene.likelihood.rig.to(dtype=torch.float64)
    pose = scene.pose.double().clone()
    pose[model.spec.dof_index("l_shoulder_abd")] = math.radians(70)
    pose[model.spec.dof_index("r_hip_flex")] = math.radians(30)
    axes = project_axes(model, model.forward(pose[None]), rig)
    points = 5
    pixels, valid = outline_points(axes, points)
    starts, ends = axes.starts[0].double(), axes.ends[0].double()  # (S, 3)
    t = torch.linspace(0.1, 0.9, points, dtype=torch.float64)
    radii = axes.radius_metres.double()
    rvecs = matrix_to_rodrigues(rig.R.double()).numpy()
    checked = 0
    for c in range(rig.num_cameras):
        for s in range(starts.shape[0]):
            if not bool(valid[0, c, s]):
                continue
            centre = starts[s] + t[:, None] * (ends[s] - starts[s])  # (P, 3)
            radius = (1 - t) * radii[s, 0] + t * radii[s, 1]
            ray = centre - rig.centres[c].double()
            side = torch.linalg.cross((ends[s] - starts[s]).expand(points, 3), ray, dim=-1)
            side = side / side.norm(dim=-1, keepdim=True)
            world = torch.cat([centre + radius[:, None] * side, centre - radius[:, None] * side])
            projected, _ = cv2.projectPoints(
                world.numpy(),
                rvecs[c],
                rig.t[c].double().numpy(),
                rig.K[c].double().numpy(),
                rig.dist[c].double().numpy(),
            )
            projected = torch.from_numpy(projected.reshape(-1, 2))
            ours = pixels[0, c, s].double()
            # the two sides may come in either order
            err = torch.minimum(
                (ours - projected).norm(dim=-1).max(),
                (ours - projected.roll(points, 0)).norm(dim=-1).max(),
            )
            assert float(err) < 1.5, (c, s, float(err))
            checked += 1
    assert checked >= 20


def edge_cost(
    strength: torch.Tensor, valid: torch.Tensor, present: torch.Tensor, dtype=torch.float32
) -> torch.Tensor:
    """The edge cost from the outline points' reads themselves: strength (..., C, S, P)
    uint8, valid (..., C, S) bool, present (C,) bool -> (...,) (edge_sums, then
    edge_cost_from_sums, as the kernels and the cue do)."""
    total, count = edge_sums(strength, valid)
    return edge_cost_from_sums(total, count, present, dtype)


def test_edge_cost_range_and_absent_cameras() -> None:
    valid = torch.ones(2, 3, 4, dtype=torch.bool)  # (..., C, S)
    full = torch.full((2, 3, 4, 6), 255, dtype=torch.uint8)
    present = torch.tensor([True, True, True])
    torch.testing.assert_close(edge_cost(full, valid, present), torch.zeros(2))
    torch.testing.assert_close(edge_cost(torch.zeros_like(full), valid, present), torch.ones(2))
    half = full.clone()
    half[:, 0] = 0  # camera 0 sees no edges under the outlines
    torch.testing.assert_close(edge_cost(half, valid, present), torch.full((2,), 1 / 3))
    torch.testing.assert_close(
        edge_cost(half, valid, torch.tensor([False, True, True])), torch.zeros(2)
    )
    none_valid = torch.zeros_like(valid)
    torch.testing.assert_close(edge_cost(full, none_valid, present), torch.ones(2))
    # the sums the kernels return: strength / 255 over the valid cones' points, their count
    strength = torch.arange(2 * 3 * 4 * 6).reshape(2, 3, 4, 6).to(torch.uint8)
    valid[0, 1, 2] = False
    total, count = edge_sums(strength, valid)
    assert count.dtype == torch.int32 and count.tolist() == [[24, 18, 24], [24, 24, 24]]
    assert total.dtype == torch.float64
    assert float(total[0, 1]) == (sum(range(24, 48)) - sum(range(36, 42))) / 255
    mean = total / count
    torch.testing.assert_close(
        edge_cost_from_sums(total, count, present, torch.float32), (1 - mean.float()).mean(-1)
    )
    # the cost follows the dtype asked for (the poses'), not torch's default
    in64 = edge_cost_from_sums(total, count, present, torch.float64)
    assert in64.dtype == torch.float64
    torch.testing.assert_close(in64, (1 - mean).mean(-1))


def test_the_edge_cue_prefers_the_true_limbs(scene) -> None:
    """On a rendered frame, the truth's edge cost is below that of the same pose with
    one limb moved by 25 degrees, for every limb tried."""
    settings = cue_settings({"silhouette": 0.0, "dual": 0.0, "skin": 0.0, "edge": 1.0})
    edges_only = Likelihood(scene.model, scene.likelihood.rig, settings)
    assert "edges" in scene.obs.layers
    dofs = ["l_shoulder_abd", "r_shoulder_flex", "l_elbow_flex", "r_hip_flex", "l_knee_flex"]
    poses = scene.pose.expand(2 * len(dofs) + 1, -1).clone()
    for i, dof in enumerate(dofs):
        index = scene.model.spec.dof_index(dof)
        for j, sign in enumerate((1.0, -1.0)):
            poses[1 + 2 * i + j, index] += sign * math.radians(25)
    poses = poses.clamp(scene.model.lower, scene.model.upper)
    cost = edges_only.costs(poses, scene.obs)["edge"]
    moved = (poses - scene.pose).abs().sum(-1) > 1e-3
    assert bool(moved[1:].sum() >= 8)
    assert bool((cost[1:][moved[1:]] > cost[0]).all()), cost.tolist()


def test_edge_settings_are_checked_and_the_paper_cues_are_unchanged(scene) -> None:
    assert cue_settings({"edge": 2.0, "edge_points": 4})["edge"] == EdgeCue(2.0, 4)
    with pytest.raises(InputError, match=r"cues\.edge_points"):
        cue_settings({"edge_points": 0})
    with pytest.raises(InputError, match=r"cues\.edge: got -1"):
        cue_settings({"edge": -1.0})
    # the paper's likelihood (edge weight 0) reads no edge maps
    layers = {k: v for k, v in scene.obs.layers.items() if k != "edges"}
    provides = scene.obs.provides - {"edges"}
    without = dataclasses.replace(scene.obs, layers=layers, provides=provides)
    poses = scene.pose.expand(3, -1)
    torch.testing.assert_close(scene.likelihood(poses, without), scene.likelihood(poses, scene.obs))
    settings = scene.likelihood.settings.with_cue("edge", weight=1.0)
    missing = r"cues\.edge: needs the observation layer 'edges'.*observe\.edges: true"
    with pytest.raises(InputError, match=missing):
        Likelihood(scene.model, scene.likelihood.rig, settings)(poses, without)


def _reference_edge_cost(
    likelihood: Likelihood, poses: torch.Tensor, obs: PreparedObservation, m: int
) -> torch.Tensor:
    """The edge cue as the likelihood computed it before the kernel read the outlines:
    torch kinematics, project_axes, outline_points, MaskLookup.read, edge_cost."""
    model = likelihood.model
    axes = project_axes(model, model.forward(poses), likelihood.rig, likelihood._segments[m])
    pixels, valid = outline_points(axes, likelihood.settings["edge"].points)
    strength = obs.layers["edges"].read(pixels.flatten(-3, -2)).reshape(pixels.shape[:-1])
    return edge_cost(strength, valid, obs.present, poses.dtype)


@pytest.mark.parametrize("backend", ["numba", "torch"])
def test_the_default_likelihood_equals_the_torch_edge_reference(scene, backend: str) -> None:
    """cues=all_edges (the default likelihood), every partition: the edge cost from the
    kernel's sums equals the reference's, and the log-likelihood equals the paper's
    three cues minus sharpness x weight x the reference's edge cost. torch: within float
    rounding (1e-6 in cost). numba computes its outline points in its own float
    arithmetic: a point within rounding of a pixel border may read its neighbour,
    moving a cost by at most 1 / (points x cameras), about 1e-3, so 90 % of poses are
    held to 1e-6 and all to 3e-3."""
    raw = yaml.safe_load(config_file("cues", "all_edges").read_text())
    settings = cue_settings({**raw, "backend": backend}, "all_edges")
    assert settings["edge"].weight > 0
    rig = scene.likelihood.rig
    default = Likelihood(scene.model, rig, settings)
    paper = Likelihood(scene.model, rig, settings.with_cue("edge", weight=0.0))
    gen = torch.Generator().manual_seed(5)
    poses = scene.pose + 0.1 * torch.randn(2, 40, scene.model.num_dofs, generator=gen)
    weight = settings.sharpness * settings["edge"].weight
    for m in range(default.num_partitions):
        reference = _reference_edge_cost(default, poses, scene.obs, m)
        assert float(reference.std()) > 0.005  # the poses differ in the cue
        cost = default.costs(poses, scene.obs, partition=m)["edge"]
        log_p = default(poses, scene.obs, partition=m)
        want = paper(poses, scene.obs, partition=m) - weight * reference
        apart = (cost - reference).abs()
        if backend == "torch":
            assert float(apart.max()) < 1e-6
            torch.testing.assert_close(log_p, want, atol=1e-4, rtol=1e-6)
        else:
            assert float(apart.max()) < 3e-3 and float((apart < 1e-6).float().mean()) >= 0.9
            close = (log_p - want).abs() <= 1e-4 + 1e-6 * want.abs()
            assert float(close.float().mean()) >= 0.9
            assert float((log_p - want).abs().max()) <= weight * 3e-3 + 1e-4
