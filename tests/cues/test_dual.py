"""The dual silhouette cue by area (the default) against the paper's form, silhouette
samples, on random, foreshortened and occluded poses, in log-likelihood units.

The oracle is the samples form fed with every silhouette pixel (the exact share of
the silhouette that the projected cones leave uncovered); the paper's form with the
observer's 400 samples is measured beside it, so the area estimate must be as close
to the exact share as sampling is.
"""

from __future__ import annotations

import dataclasses
import math

import pytest
import torch

from torchhmc.cues.likelihood import Likelihood, PreparedObservation, cue_settings

#: conf/cues/all.yaml's sharpness x dual weight: log p moves by this per unit of cost.
NATS_PER_COST = 30.0 * 1.0
#: Largest |log p_area - log p_exact| allowed at any pose (nats). Measured: 0.6-0.8;
#: the 400-sample form is 0.5-0.7 off; counting hidden points (no hidden part removal)
#: is 3.3-5.9 off.
TOLERANCE_NATS = 1.2
#: Largest spread over a set's poses of log p_area - log p_exact (nats).
SPREAD_NATS = 0.5


def dense(obs: PreparedObservation, silhouette: torch.Tensor) -> PreparedObservation:
    """obs with every silhouette pixel (x, y) as a dual sample, silhouette (C, H, W)."""
    pixels = [torch.nonzero(s).flip(-1).to(obs.foreground_samples.dtype) for s in silhouette]
    m = max(len(p) for p in pixels)
    samples = torch.zeros(len(pixels), m, 2, dtype=obs.foreground_samples.dtype)
    valid = torch.zeros(len(pixels), m, dtype=torch.bool)
    for c, p in enumerate(pixels):
        samples[c, : len(p)], valid[c, : len(p)] = p, True
    return dataclasses.replace(
        obs, foreground_samples=samples, foreground_valid=valid & obs.present[:, None]
    )


def pose_sets(scene) -> dict[str, torch.Tensor]:
    """(P, D) poses: random articulations in the body's limits (the root at the truth's,
    and shifted); arms and a thigh pointing forward, turned all round (foreshortened in
    some camera); forearms folded across the front of the torso, turned all round
    (occluding the torso or occluded by it)."""
    model, pose = scene.model, scene.pose
    dof = model.spec.dof_index
    g = torch.Generator().manual_seed(0)
    span = model.upper - model.lower
    rand = model.lower + span * torch.rand(32, pose.numel(), generator=g, dtype=pose.dtype)
    rand[:, :6] = pose[:6]
    rand[16:, dof("root_tx")] += 0.15 * (torch.rand(16, generator=g) - 0.5)
    rand[16:, dof("root_ty")] += 0.15 * (torch.rand(16, generator=g) - 0.5)
    turns = pose[dof("root_rz")] + torch.arange(16) * (2 * math.pi / 16)
    fore = pose.expand(16, -1).clone()
    fore[:, dof("root_rz")] = turns
    for name, deg in (("l_shoulder_flex", 90), ("r_shoulder_flex", 90), ("l_hip_flex", 80)):
        fore[:, dof(name)] = math.radians(deg)
    occluded = pose.expand(16, -1).clone()
    occluded[:, dof("root_rz")] = turns
    for side in ("l", "r"):
        for name, deg in (("shoulder_flex", 60), ("shoulder_abd", -30), ("elbow_flex", 90)):
            occluded[:, dof(f"{side}_{name}")] = math.radians(deg)
    return {
        name: poses.clamp(model.lower, model.upper)
        for name, poses in (("random", rand), ("foreshortened", fore), ("occluded", occluded))
    }


@pytest.fixture(scope="module")
def dual_costs(scene) -> dict[str, dict[str, torch.Tensor]]:
    """Per pose set: the dual cost by area, by 400 samples and exact (every pixel)."""
    rig = scene.likelihood.rig
    only_dual = {"silhouette": 0.0, "skin": 0.0}
    area = Likelihood(scene.model, rig, cue_settings({"dual_method": "area", **only_dual}))
    samples = Likelihood(scene.model, rig, cue_settings({"dual_method": "samples", **only_dual}))
    observation = scene.observations[scene.frame]
    exact_obs = dense(scene.obs, observation.silhouette & observation.present[:, None, None])
    return {
        name: {
            "area": area.costs(poses, scene.obs)["dual"],
            "samples": samples.costs(poses, scene.obs)["dual"],
            "exact": samples.costs(poses, exact_obs)["dual"],
        }
        for name, poses in pose_sets(scene).items()
    }


@pytest.mark.parametrize("poses", ["random", "foreshortened", "occluded"])
def test_the_area_estimate_is_within_a_nat_of_the_exact_dual_cue(dual_costs, poses) -> None:
    costs = dual_costs[poses]
    area = NATS_PER_COST * (costs["area"] - costs["exact"])
    sampled = NATS_PER_COST * (costs["samples"] - costs["exact"])
    print(
        f"\n{poses}: log p by area - exact: max |.| {area.abs().max():.2f} nats, "
        f"mean {area.mean():+.2f}, sd {area.std():.2f}; by 400 samples: "
        f"max |.| {sampled.abs().max():.2f}, sd {sampled.std():.2f}"
    )
    assert costs["exact"].max() - costs["exact"].min() > 0.05  # the poses differ
    assert area.abs().max() < TOLERANCE_NATS
    # What moves the weights is the difference between poses, not a common offset:
    # its spread over the poses (measured 0.19-0.35 nats; 400 samples 0.15-0.21).
    assert area.std() < SPREAD_NATS
