"""Every backend of the sample-counts kernel gives the same counts (cues/counts.py).

One test, parametrised over every backend (numba, torch, torch-compile: the
last one slow, it compiles) x dtype (float32, float64) x scene, on the
``--device`` of the run (a backend that cannot serve the device is skipped:
numba on CUDA). The reference is the torch backend in float64 on the CPU, the
code that tests/body and tests/camera check against hand cases and OpenCV.
Scenes: perturbed poses of a rendered frame; the most foreshortened of many
random poses (a limb's axis within a few degrees of a viewing ray: the end
discs' ellipses and the placement's degenerate normal); the most occluded
(limbs across the torso and each other); the torso partition alone; the
pattern placed in the world; hidden part removal off; a body half behind a
camera.
"""

from __future__ import annotations

import dataclasses

import pytest
import torch

from torchhmc.body.geometry import project_axes
from torchhmc.body.model import BodyModel
from torchhmc.cues.backends import BACKENDS, select_backend
from torchhmc.cues.counts import SampleCounts, SampleScene
from torchhmc.cues.likelihood import CueSettings, Likelihood, cue_settings
from torchhmc.cues.masks import MaskLookup
from torchhmc.errors import InputError

BACKEND_PARAMS = [
    pytest.param("numba", id="numba"),
    pytest.param("torch", id="torch"),
    pytest.param("torch-compile", id="torch-compile", marks=pytest.mark.slow),
]
DTYPE_PARAMS = [
    pytest.param(torch.float32, id="float32"),
    pytest.param(torch.float64, id="float64"),
]
SCENES = [
    "perturbed",
    "foreshortened",
    "occluded",
    "torso",
    "world",
    "no_hidden",
    "behind_camera",
]


@dataclasses.dataclass(frozen=True)
class Case:
    poses: torch.Tensor  # (N, D) float64
    scene: SampleScene  # float64, CPU
    expected: dict[torch.dtype, SampleCounts]  # the torch backend's on CPU, per dtype


def _scene(likelihood: Likelihood, obs, partition: int = -1, **options) -> SampleScene:
    return SampleScene(
        likelihood.model,
        likelihood.rig,
        likelihood.pattern,
        likelihood._segments[partition],
        likelihood._skin_points[partition],
        obs.masks,
        **options,
    )


@pytest.fixture(scope="module")
def cases(scene) -> dict[str, Case]:
    """The scenes' poses (float64) and the torch backend's counts on CPU per dtype."""
    model = BodyModel.from_spec(scene.model.spec, "cpu", torch.float64)
    likelihood = Likelihood(model, scene.likelihood.rig, CueSettings())
    obs = likelihood.prepare(scene.observations[scene.frame])
    pose = scene.pose.double()
    gen = torch.Generator().manual_seed(11)
    perturbed = pose + 0.15 * torch.randn(40, model.num_dofs, generator=gen, dtype=torch.float64)
    wild = pose + 0.9 * torch.randn(500, model.num_dofs, generator=gen, dtype=torch.float64)
    wild[:, :3] = pose[:3] + 0.1 * torch.randn(500, 3, generator=gen, dtype=torch.float64)
    base = _scene(likelihood, obs)
    torch_backend = BACKENDS["torch"]
    # foreshortened: |cos(axis, ray)| of some limb near 1 (cap / radius pixels is that cosine)
    axes = project_axes(model, model.forward(wild), likelihood.rig)
    cosine = (axes.cap_pixels / axes.radius_pixels).amax(dim=(-3, -2, -1))
    foreshortened = wild[cosine.argsort(descending=True)[:30]]
    assert (cosine.sort(descending=True).values[:30] > 0.995).all()
    # occluded: the most points hidden by other limbs
    hidden = (
        torch_backend.counts(wild, dataclasses.replace(base, hidden_parts=False)).seen
        - torch_backend.counts(wild, base).seen
    ).sum(-1)
    occluded = wild[hidden.argsort(descending=True)[:30]]
    assert (hidden.sort(descending=True).values[:30] >= 40).all()
    # camera 0 inside the body: about half of it behind the camera
    centre = likelihood.rig.centres[0]
    behind = perturbed[:20].clone()
    behind[:, :3] = centre + 0.05 * torch.randn(20, 3, generator=gen, dtype=torch.float64)
    scenes = {
        "perturbed": (perturbed, base),
        "foreshortened": (foreshortened, base),
        "occluded": (occluded, base),
        "torso": (perturbed, _scene(likelihood, obs, partition=0)),
        "world": (perturbed, dataclasses.replace(base, placement="world")),
        "no_hidden": (occluded, dataclasses.replace(base, hidden_parts=False)),
        "behind_camera": (behind, base),
    }
    return {
        name: Case(
            poses,
            sc,
            {
                dtype: torch_backend.counts(poses.to(dtype), _moved(sc, torch.device("cpu"), dtype))
                for dtype in (torch.float32, torch.float64)
            },
        )
        for name, (poses, sc) in scenes.items()
    }


def _moved(scene: SampleScene, device: torch.device, dtype: torch.dtype) -> SampleScene:
    """The scene on ``device`` in ``dtype`` (the model rebuilt from its spec)."""
    masks = scene.masks
    return dataclasses.replace(
        scene,
        model=BodyModel.from_spec(scene.model.spec, device, dtype),
        rig=scene.rig.to(device, dtype),
        pattern=scene.pattern.to(device, dtype),
        segments=scene.segments.to(device),
        skin_points=scene.skin_points.to(device),
        masks=MaskLookup(masks.flat.to(device), masks.height, masks.width),
    )


@pytest.mark.parametrize("name", SCENES)
@pytest.mark.parametrize("dtype", DTYPE_PARAMS)
@pytest.mark.parametrize("backend", BACKEND_PARAMS)
def test_every_backend_gives_the_reference_counts(
    cases: dict[str, Case], backend: str, dtype: torch.dtype, name: str, device: torch.device
) -> None:
    case = cases[name]
    poses = case.poses.to(device, dtype)
    reason = BACKENDS[backend].serves(poses.device, dtype, False)
    if reason is not None:
        pytest.skip(f"{backend}: {reason}")
    got = BACKENDS[backend].counts(poses, _moved(case.scene, device, dtype))
    N, C = poses.shape[0], case.scene.rig.num_cameras
    P = case.scene.skin_points.shape[0]
    assert got.seen.shape == got.hits.shape == got.covered.shape == (N, C)
    assert got.skin_pixels.shape == (N, C, P, 2) and got.skin_pixels.dtype == dtype
    assert got.seen.dtype == got.hits.dtype == torch.int32 and got.covered.dtype == torch.float64
    # Against the torch backend in the same dtype, and in float64. Where a cone crosses a
    # camera's plane (behind_camera, camera 0) its far end projects through a depth near 0
    # to pixels of 1e6 and more, where float32 rounding moves whole segments' points:
    # float32 is held there to the other cameras only (torch's own float32 parts ways too).
    if name == "behind_camera" and dtype == torch.float32:
        got = _cameras(got, slice(1, None))
        references = [_cameras(case.expected[dtype], slice(1, None))]
    else:
        references = [case.expected[dtype], case.expected[torch.float64]]
    for want in references:
        _assert_same_counts(got, want, exact=dtype == torch.float64)


def _cameras(counts: SampleCounts, index: slice) -> SampleCounts:
    return SampleCounts(*(getattr(counts, f.name)[:, index] for f in dataclasses.fields(counts)))


def _assert_same_counts(got: SampleCounts, want: SampleCounts, exact: bool) -> None:
    seen, hits, covered = got.seen.cpu(), got.hits.cpu(), got.covered.cpu()
    # the poses differ: the counts are not all alike
    assert (want.seen * 1000 + want.hits).unique().numel() > 10
    # A point within rounding of a pixel border or of an occluder's outline may land
    # either side: a stray point or two per (pose, camera) at most, and rarely.
    for mine, ref in ((seen, want.seen), (hits, want.hits)):
        assert (mine - ref).abs().max() <= (1 if exact else 2)
        assert (mine != ref).float().mean() <= (0.005 if exact else 0.03)
    same = (seen == want.seen) & (hits == want.hits)
    torch.testing.assert_close(covered[same], want.covered[same], rtol=1e-4, atol=1e-3)
    depth = want.skin_depth.double()
    torch.testing.assert_close(got.skin_depth.cpu().double(), depth, atol=1e-5, rtol=0)
    front = depth > 0.05  # behind a camera the pixels mean nothing (the cue skips them)
    tol = 1e-6 if exact else 2e-3  # pixels
    torch.testing.assert_close(
        got.skin_pixels.cpu().double()[front], want.skin_pixels.double()[front], atol=tol, rtol=0
    )


def test_the_scenes_exercise_the_hard_cases(cases: dict[str, Case]) -> None:
    """Occlusion hides points, the torso partition scores fewer points, world placement
    moves them, and behind camera 0 nothing of the body is seen by it."""
    expected = {name: case.expected[torch.float64] for name, case in cases.items()}
    seen = {name: counts.seen for name, counts in expected.items()}
    assert (seen["no_hidden"] - seen["occluded"]).sum(-1).min() >= 40
    assert (seen["torso"] < seen["perturbed"]).all()
    assert not torch.equal(seen["world"], seen["perturbed"])
    assert (
        seen["behind_camera"][:, 0].float().mean() < 0.8 * seen["perturbed"][:20, 0].float().mean()
    )
    assert (expected["behind_camera"].skin_depth[:, 0] < 0).any()


def test_the_selection_rule() -> None:
    poses = torch.zeros(3, 22)
    assert select_backend("auto", poses).name == "numba"
    assert select_backend("auto", poses.double()).name == "numba"
    wanted = poses.clone().requires_grad_(True)
    assert select_backend("auto", wanted).name == "torch"  # the gradient is kept
    with torch.no_grad():
        assert select_backend("auto", wanted).name == "numba"
    with pytest.raises(ValueError, match="backend 'numba' cannot score these poses: it keeps no"):
        select_backend("numba", wanted)
    with pytest.raises(ValueError, match="expected one of"):
        select_backend("fortran", poses)
    assert select_backend("torch", poses).name == "torch"
    with pytest.raises(InputError, match=r"cues\.backend: got 'gpu', expected one of"):
        cue_settings({"backend": "gpu"})
    assert cue_settings({"backend": "torch"}).backend == "torch"


def test_a_likelihood_follows_its_backend(scene) -> None:
    """The settings' backend is the one that runs: a fault planted in the numba loop's
    output shows in the numba likelihood only (no process-wide switch)."""
    poses = scene.pose + 0.1 * torch.randn(2, 30, 22, generator=torch.Generator().manual_seed(2))
    rig = scene.likelihood.rig
    by = {
        name: Likelihood(scene.model, rig, CueSettings(backend=name)).costs(poses, scene.obs)
        for name in ("numba", "torch", "auto")
    }
    for cue in ("silhouette", "dual", "skin"):
        torch.testing.assert_close(by["numba"][cue], by["auto"][cue], atol=0, rtol=0)
        torch.testing.assert_close(by["numba"][cue], by["torch"][cue], atol=4e-3, rtol=0)
