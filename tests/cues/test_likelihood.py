"""The likelihood on rendered frames: it peaks at the truth, each cue does its job."""

from __future__ import annotations

import dataclasses
import math

import pytest
import torch

from torchhmc.body.model import BodyModel
from torchhmc.cues.likelihood import CueSettings, Likelihood, cue_settings
from torchhmc.errors import InputError

# (DOF, step per perturbation: metres or radians)
GROUPS = [
    ("root_tx", 0.04),
    ("root_ty", 0.04),
    ("root_tz", 0.04),
    ("root_rz", math.radians(8)),
    ("root_rx", math.radians(6)),
    ("l_shoulder_abd", math.radians(12)),
    ("r_shoulder_abd", math.radians(12)),
    ("l_elbow_flex", math.radians(15)),
    ("r_elbow_flex", math.radians(15)),
    ("l_hip_flex", math.radians(10)),
    ("r_hip_flex", math.radians(10)),
    ("l_knee_flex", math.radians(12)),
    ("r_knee_flex", math.radians(12)),
    ("neck_flex", math.radians(10)),
]


def _perturbed(scene, dof: str, step: float, count: int = 5) -> torch.Tensor:
    """(2, count, D): the truth moved 0..count-1 steps up and down one DOF."""
    index = scene.model.spec.dof_index(dof)
    poses = scene.pose.expand(2, count, -1).clone()
    k = torch.arange(count, dtype=poses.dtype) * step
    poses[0, :, index] += k
    poses[1, :, index] -= k
    lower, upper = scene.model.lower[index], scene.model.upper[index]
    return (
        poses.clamp(scene.model.lower, scene.model.upper)
        if bool((poses[..., index] < lower).any() | (poses[..., index] > upper).any())
        else poses
    )


@pytest.mark.parametrize(("dof", "step"), GROUPS)
def test_likelihood_peaks_at_the_truth(scene, dof: str, step: float) -> None:
    poses = _perturbed(scene, dof, step)
    values = scene.likelihood(poses, scene.obs)
    assert values.shape == (2, 5)
    index = scene.model.spec.dof_index(dof)
    checked = 0
    for direction in range(2):
        moved = values[direction]
        if abs(float(poses[direction, -1, index] - poses[direction, 0, index])) < 3.9 * step:
            continue  # a joint limit is near on this side: too little room to test
        checked += 1
        # lower as the pose moves away, allowing plateaus of the fixed sample pattern
        assert (moved[1:] <= moved[:-1] + 0.25).all(), (dof, direction, moved.tolist())
        assert moved[-1] < moved[0] - 1.0, (dof, direction, moved.tolist())
    assert checked >= 1


@pytest.mark.parametrize("method", ["area", "samples"])
def test_a_thinner_model_loses_with_the_dual_cue(scene, method: str) -> None:
    thin_spec = scene.model.spec
    thin_segments = tuple(
        dataclasses.replace(
            s,
            cone=dataclasses.replace(
                s.cone, radius_start=0.5 * s.cone.radius_start, radius_end=0.5 * s.cone.radius_end
            ),
        )
        for s in thin_spec.segments
    )
    thin = BodyModel.from_spec(dataclasses.replace(thin_spec, segments=thin_segments))
    rig = scene.likelihood.rig
    for dual, thinner_wins in ((0.0, True), (1.0, False)):
        settings = cue_settings({"dual": dual, "skin": 0.0, "dual_method": method})
        normal = Likelihood(scene.model, rig, settings)(scene.pose, scene.obs)
        slim = Likelihood(thin, rig, settings)(scene.pose, scene.obs)
        assert bool(slim >= normal) == thinner_wins, (dual, float(slim), float(normal))


def test_skin_cue_pulls_a_misplaced_hand_back(scene) -> None:
    settings = cue_settings({"silhouette": 0.0, "dual": 0.0, "skin": 1.0})
    skin_only = Likelihood(scene.model, scene.likelihood.rig, settings)
    index = scene.model.spec.dof_index("r_elbow_flex")
    poses = scene.pose.expand(6, -1).clone()
    poses[:, index] = (poses[:, index] + torch.linspace(0.0, 1.0, 6)).clamp(
        max=float(scene.model.upper[index])
    )
    cost = skin_only.costs(poses, scene.obs)["skin"]
    assert cost[0] < cost[-1] - 0.05
    assert (cost[1:] >= cost[:-1] - 0.02).all(), cost.tolist()


def test_torso_partition_ignores_the_members(scene) -> None:
    gen = torch.Generator().manual_seed(0)
    poses = scene.pose.expand(8, -1).clone()
    members = torch.tensor(scene.model.spec.partitions[1][1])
    poses[:, members] += 0.5 * torch.randn(8, len(members), generator=gen)
    torso_only = scene.likelihood(poses, scene.obs, partition=0)
    assert torch.allclose(torso_only, torso_only[0].expand(8))
    full = scene.likelihood(poses, scene.obs, partition=1)
    assert full.std() > 0.1
    torso = torch.tensor(scene.model.spec.partitions[0][1])
    moved = scene.pose.expand(2, -1).clone()
    moved[1, torso[0]] += 0.2
    values = scene.likelihood(moved, scene.obs, partition=0)
    assert values[1] < values[0]


def test_absent_cameras_and_empty_masks_stay_finite(scene) -> None:
    obs = scene.observations[3]
    poses = scene.pose + 0.1 * torch.randn(4, 22, generator=torch.Generator().manual_seed(1))
    absent = dataclasses.replace(obs, present=torch.tensor([False, True, False]))
    nobody = dataclasses.replace(
        obs,
        present=torch.zeros(3, dtype=torch.bool),
        silhouette=torch.zeros_like(obs.silhouette),
        foreground_valid=torch.zeros_like(obs.foreground_valid),
        blob_valid=torch.zeros_like(obs.blob_valid),
    )
    empty = dataclasses.replace(
        obs,
        silhouette=torch.zeros_like(obs.silhouette),
        foreground_valid=torch.zeros_like(obs.foreground_valid),
    )
    for variant in (absent, nobody, empty):
        values = scene.likelihood(poses, scene.likelihood.prepare(variant))
        assert torch.isfinite(values).all()
        for partition in (0, 1):
            assert torch.isfinite(
                scene.likelihood(poses, scene.likelihood.prepare(variant), partition)
            ).all()
    # far outside every image: finite, and worse than the truth
    far = scene.pose.clone()
    far[0] += 30.0
    both = scene.likelihood(torch.stack([scene.pose, far]), scene.obs)
    assert torch.isfinite(both).all() and both[1] < both[0]


def test_batched_call_equals_one_by_one_and_blocks(scene) -> None:
    gen = torch.Generator().manual_seed(2)
    poses = scene.pose + 0.05 * torch.randn(3, 7, 22, generator=gen)
    whole = scene.likelihood(poses, scene.obs)
    small_blocks = Likelihood(scene.model, scene.likelihood.rig, CueSettings(block=4))(
        poses, scene.obs
    )
    assert whole.shape == (3, 7)
    assert torch.allclose(whole, small_blocks, atol=1e-5)
    single = torch.stack([scene.likelihood(p, scene.obs) for p in poses.reshape(-1, 22)]).reshape(
        3, 7
    )
    assert torch.allclose(whole, single, atol=1e-5)


def test_settings_are_checked() -> None:
    assert cue_settings({"dual": 0, "block": 256})["dual"].weight == 0.0
    with pytest.raises(InputError, match=r"cues\.sharpnes: unknown key"):
        cue_settings({"sharpnes": 3})
    with pytest.raises(InputError, match=r"cues\.skin: got -1, expected a number >= 0"):
        cue_settings({"skin": -1})
    with pytest.raises(InputError, match=r"cues\.hidden_parts: got 'yes', expected true or false"):
        cue_settings({"hidden_parts": "yes"})


def test_dual_area_agrees_with_dual_samples(scene) -> None:
    rig = scene.likelihood.rig
    index = scene.model.spec.dof_index("root_tx")
    poses = scene.pose.expand(6, -1).clone()
    poses[:, index] += torch.linspace(0.0, 0.25, 6)
    by_area = Likelihood(scene.model, rig, cue_settings({"dual_method": "area"}))
    area = by_area.costs(poses, scene.obs)["dual"]
    samples = Likelihood(scene.model, rig, cue_settings({"dual_method": "samples"})).costs(
        poses, scene.obs
    )["dual"]
    assert (area[1:] >= area[:-1] - 0.02).all() and (samples[1:] >= samples[:-1] - 0.02).all()
    assert area[-1] > area[0] + 0.2 and samples[-1] > samples[0] + 0.2
    assert (area - samples).abs().max() < 0.12, (area.tolist(), samples.tolist())


@pytest.mark.parametrize("name", ["all", "all_edges", "silhouette", "dual", "skin"])
def test_shipped_cue_groups_load(name: str) -> None:
    import yaml

    from torchhmc.resources import config_file

    raw = yaml.safe_load(config_file("cues", name).read_text())
    settings = cue_settings(raw, name)
    # every group names its backend, so that cues.backend=torch overrides it in Hydra
    assert raw["backend"] == "auto" and cue_settings({**raw, "backend": "torch"}).backend == "torch"
    weights = {cue: settings[cue].weight for cue in ("silhouette", "dual", "skin")}
    on = {cue for cue, w in weights.items() if w > 0}
    paper = {"silhouette", "dual", "skin"}
    assert on == (paper if name.startswith("all") else {name})
    assert (settings["edge"].weight > 0) == (name == "all_edges")


@pytest.mark.parametrize("backend", ["numba", "torch"])
def test_costs_follow_the_poses_dtype(scene, backend: str) -> None:
    """Float64 poses on a float64 model get float64 costs from every cue (not torch's
    default float32), close to the float32 likelihood's on the same frame."""
    settings = cue_settings({"edge": 1.0, "backend": backend})
    rig = scene.likelihood.rig
    model64 = BodyModel.from_spec(scene.model.spec, dtype=torch.float64)
    in64 = Likelihood(model64, rig, settings)
    poses = scene.pose.expand(4, -1).clone()
    poses[1:, scene.model.spec.dof_index("root_tx")] += torch.tensor([0.03, 0.08, 0.15])
    obs = scene.observations[-1]
    costs64 = in64.costs(poses.double(), in64.prepare(obs))
    in32 = Likelihood(scene.model, rig, settings)
    costs32 = in32.costs(poses, in32.prepare(obs))
    assert set(costs64) == {"silhouette", "dual", "skin", "edge"}
    for name, cost in costs64.items():
        assert cost.dtype == torch.float64, name
        assert costs32[name].dtype == torch.float32, name
        assert float((cost - costs32[name].double()).abs().max()) < 0.02, name
