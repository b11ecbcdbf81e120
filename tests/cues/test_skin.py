"""The skin cue's hidden points: which head and hand points another part hides
(against a ray cast in numpy through the model's truncated cones), and that
``skin_hidden: skip`` leaves them out of the cost."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from torchhmc.cues.likelihood import CueSettings, Likelihood, cue_settings
from torchhmc.cues.skin import skin_cost
from torchhmc.errors import InputError


def hands_behind_the_back(scene, turns: int = 16) -> torch.Tensor:
    """(turns, D): the scene's pose with both hands folded behind the back, and the
    body turned all round, so each camera sees a hand hidden by the torso in some turns."""
    dof, pose = scene.model.spec.dof_index, scene.pose
    poses = pose.expand(turns, -1).clone()
    poses[:, dof("root_rz")] = pose[dof("root_rz")] + torch.arange(turns) * (2 * math.pi / turns)
    for side in ("l", "r"):
        poses[:, dof(f"{side}_shoulder_flex")] = math.radians(-40)
        poses[:, dof(f"{side}_elbow_flex")] = math.radians(110)
    return poses.clamp(scene.model.lower, scene.model.upper)


def ray_cast_visible(scene, poses: torch.Tensor, margin: float = 0.05) -> np.ndarray:
    """(P, C, S) bool, independent of the cue's geometry: skin point s of pose p is
    hidden in camera c where the segment from the camera centre to the point, short of
    the point by ``margin`` metres, passes inside another segment's truncated cone."""
    model, rig = scene.model, scene.likelihood.rig
    kin = model.forward(poses)
    skin = list(model.spec.skin_points)
    points = kin.points[:, skin].double().numpy()  # (P, S, 3)
    starts, ends = (e.double().numpy() for e in model.cone_endpoints(kin))  # (P, G, 3)
    r0, r1 = model.radius_start.double().numpy(), model.radius_end.double().numpy()
    own = [model.spec.points[i].segment for i in skin]
    centres = rig.centres.double().numpy()  # (C, 3)
    lam = np.linspace(0.0, 1.0, 400)
    out = np.ones((len(poses), len(centres), len(skin)), bool)
    for p in range(len(poses)):
        for c, centre in enumerate(centres):
            for s, point in enumerate(points[p]):
                ray = point - centre
                short = 1.0 - margin / np.linalg.norm(ray)
                samples = centre + (lam * short)[:, None] * ray  # (L, 3)
                for g in range(len(r0)):
                    if g == own[s]:
                        continue
                    a, axis = starts[p, g], ends[p, g] - starts[p, g]
                    t = ((samples - a) @ axis) / (axis @ axis)
                    off = samples - a - t[:, None] * axis
                    radius = r0[g] + np.clip(t, 0, 1) * (r1[g] - r0[g])
                    inside = (t >= 0) & (t <= 1) & (np.linalg.norm(off, axis=1) < radius)
                    if inside.any():
                        out[p, c, s] = False
    return out


def test_hidden_skin_points_match_a_ray_cast(scene) -> None:
    poses = hands_behind_the_back(scene)
    lik = scene.likelihood
    kin = scene.model.forward(poses)
    pixels, depth = lik.rig.project(kin.points[:, list(scene.model.spec.skin_points)])
    got = lik.skin_points_visible(kin, pixels, depth, lik.num_partitions - 1).numpy()
    want = ray_cast_visible(scene, poses)
    assert (~want).sum() >= 8 and want.sum() >= 8  # both kinds, in several cameras
    agree = float((got == want).mean())
    print(f"\nskin points hidden: cue {(~got).sum()}, ray cast {(~want).sum()}, agree {agree:.3f}")
    assert agree >= 0.95
    # Nothing hides the head in these poses.
    names = [scene.model.spec.points[i].name for i in scene.model.spec.skin_points]
    assert got[:, :, names.index("head")].all()


def test_skip_leaves_hidden_points_out_of_the_cost(scene) -> None:
    """skin_cost with ``visible``: each camera's mean over its visible points (by hand),
    a camera with none says nothing; the likelihood's skip form is that cost."""
    pixels = torch.tensor([[[[10.0, 0.0], [30.0, 0.0]], [[0.0, 0.0], [40.0, 0.0]]]])
    depth = torch.ones(1, 2, 2)
    blobs, valid, present = (
        torch.zeros(2, 1, 2),
        torch.ones(2, 1, dtype=torch.bool),
        torch.ones(2, dtype=torch.bool),
    )
    every = skin_cost(pixels, depth, blobs, valid, present, 40.0)
    assert every.item() == pytest.approx(((0.25 + 0.75) / 2 + (0.0 + 1.0) / 2) / 2)
    seen = torch.tensor([[[True, False], [False, False]]])
    assert skin_cost(pixels, depth, blobs, valid, present, 40.0, seen).item() == pytest.approx(0.25)
    poses = hands_behind_the_back(scene)
    rig = scene.likelihood.rig
    skip = Likelihood(scene.model, rig, cue_settings({"skin_hidden": "skip"}))
    score = Likelihood(scene.model, rig, CueSettings())
    obs = scene.obs
    kin = scene.model.forward(poses)
    pixels, depth = rig.project(kin.points[:, list(scene.model.spec.skin_points)])
    visible = skip.skin_points_visible(kin, pixels, depth, skip.num_partitions - 1)
    args = (obs.blob_centres, obs.blob_valid, obs.present, 40.0)
    want = skin_cost(pixels, depth, *args, visible)
    assert torch.allclose(skip.costs(poses, obs)["skin"], want)
    assert torch.allclose(score.costs(poses, obs)["skin"], skin_cost(pixels, depth, *args))
    assert not torch.allclose(want, skin_cost(pixels, depth, *args))  # the hidden hands matter
    # The other cues are untouched.
    for cue in ("silhouette", "dual"):
        assert torch.equal(skip.costs(poses, obs)[cue], score.costs(poses, obs)[cue])


def test_skin_hidden_is_checked() -> None:
    assert cue_settings({"skin_hidden": "skip"})["skin"].hidden == "skip"
    assert CueSettings()["skin"].hidden == "score"  # the form the study ran
    with pytest.raises(InputError, match=r"cues\.skin_hidden: got 'drop'"):
        cue_settings({"skin_hidden": "drop"})
