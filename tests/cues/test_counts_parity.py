"""Every backend of the sample-counts kernel gives the same counts and edge sums
(cues/counts.py).

One test, parametrised over every backend (numba, torch, torch-compile: the
last one slow, it compiles) x dtype (float32, float64) x scene, on the
``--device`` of the run (a backend that cannot serve the device is skipped:
numba on CUDA). The reference is the torch backend in float64 on the CPU, the
code that tests/body and tests/camera check against hand cases and OpenCV.
Scenes: perturbed poses of a rendered frame; the most foreshortened of many
random poses (a limb's axis within a few degrees of a viewing ray: the end
discs' ellipses and the placement's degenerate normal); the most occluded
(limbs across the torso and each other); the torso partition alone; the
pattern placed in the world; hidden part removal off (and no edge maps); a
body half behind a camera; bodies half outside the images; the outlines read
without sample points. Every scene but one reads the edge maps under the
cones' outlines: among them cones seen end-on (foreshortened), behind a
camera (behind_camera) and outline points outside the image (border, whose
edge map is a synthetic one, non-zero everywhere in the image and different
from pixel to pixel: a read's rounding, clamping or out-of-image 0 shows).
"""

from __future__ import annotations

import dataclasses

import pytest
import torch

from torchhmc.body.geometry import ProjectedCones, project_axes, project_cones
from torchhmc.body.model import BodyModel
from torchhmc.cues.backends import BACKENDS, select_backend
from torchhmc.cues.counts import SampleCounts, SampleScene
from torchhmc.cues.edges import outline_points
from torchhmc.cues.likelihood import CueSettings, Likelihood, cue_settings
from torchhmc.cues.masks import MaskLookup
from torchhmc.cues.registry import cue_types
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
    "border",
    "edges_only",
]
EDGE_POINTS = 6


@dataclasses.dataclass(frozen=True)
class Case:
    poses: torch.Tensor  # (N, D) float64
    scene: SampleScene  # float64, CPU
    expected: dict[torch.dtype, SampleCounts]  # the torch backend's on CPU, per dtype


def _scene(likelihood: Likelihood, obs, partition: int = -1, **options) -> SampleScene:
    """The silhouette under the interior points, the edge maps under the outlines."""
    return SampleScene(
        likelihood.model,
        likelihood.rig,
        likelihood.pattern,
        likelihood._segments[partition],
        likelihood._skin_points[partition],
        obs.layers,
        interior_layer="silhouette",
        outline_layer="edges",
        edge_points=EDGE_POINTS,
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
    # border: bodies moved 1.5-3 m sideways and up, half out of some camera's image
    shift = torch.rand(300, 3, generator=gen, dtype=torch.float64)
    shift = shift * torch.tensor([6.0, 6.0, 1.5], dtype=torch.float64) - torch.tensor(
        [3.0, 3.0, 0.0], dtype=torch.float64
    )
    moved = perturbed[torch.arange(300) % 40] + torch.nn.functional.pad(
        shift, (0, model.num_dofs - 3)
    )
    pixels, valid = outline_points(project_axes(model, model.forward(moved), likelihood.rig), 6)
    x, y = pixels[..., 0], pixels[..., 1]
    edges = obs.layers["edges"]
    outside = (x < 0) | (x >= edges.width) | (y < 0) | (y >= edges.height)
    outside = (outside & valid[..., None]).flatten(-2).sum(-1)  # (N, C)
    straddles = ((outside > 10) & (valid.sum(-1) * 2 * EDGE_POINTS > outside + 10)).sum(-1)
    border = moved[straddles.argsort(descending=True, stable=True)[:30]]
    assert (straddles.sort(descending=True).values[:30] >= 1).all()
    C, H, W = likelihood.rig.num_cameras, edges.height, edges.width
    ramp = torch.arange(C)[:, None, None] * 29 + torch.arange(H)[:, None] * 13 + torch.arange(W) * 7
    busy = MaskLookup.from_masks((ramp % 251 + 1).to(torch.uint8))  # 1..251, no 0 inside
    scenes = {
        "perturbed": (perturbed, base),
        "foreshortened": (foreshortened, base),
        "occluded": (occluded, base),
        "torso": (perturbed, _scene(likelihood, obs, partition=0)),
        "world": (perturbed, dataclasses.replace(base, placement="world")),
        "no_hidden": (occluded, dataclasses.replace(base, hidden_parts=False, outline_layer=None)),
        "behind_camera": (behind, base),
        "border": (border, dataclasses.replace(base, layers={**base.layers, "edges": busy})),
        "edges_only": (perturbed, dataclasses.replace(base, interior_layer=None)),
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
    return dataclasses.replace(
        scene,
        model=BodyModel.from_spec(scene.model.spec, device, dtype),
        rig=scene.rig.to(device, dtype),
        pattern=scene.pattern.to(device, dtype),
        segments=scene.segments.to(device),
        skin_points=scene.skin_points.to(device),
        layers={
            name: MaskLookup(layer.flat.to(device), layer.height, layer.width)
            for name, layer in scene.layers.items()
        },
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
    assert got.edge_strength.shape == got.edge_count.shape == (N, C)
    assert got.edge_strength.dtype == torch.float64 and got.edge_count.dtype == torch.int32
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


@pytest.mark.parametrize("dtype", DTYPE_PARAMS)
def test_compiling_ahead_makes_the_version_every_scene_runs(
    cases: dict[str, Case], dtype: torch.dtype
) -> None:
    """``make test`` compiles the numba loop ahead on a blank scene
    (counts_numba.compile_ahead): every scene here then runs that same machine code, no
    second version of the loop (a blank scene of other argument types would leave the
    workers compiling again, a minute each)."""
    from torchhmc.cues import counts_numba

    if counts_numba.numba is None:
        pytest.skip("numba is not installed")
    loop = counts_numba.sample_counts_loop
    counts_numba.compile_ahead(dtype)
    ahead = set(loop.signatures)
    for case in cases.values():
        scene = _moved(case.scene, torch.device("cpu"), dtype)
        BACKENDS["numba"].counts(case.poses.to(dtype), scene)
    assert set(loop.signatures) == ahead
    assert sum(str(sig[0].dtype) == str(dtype).split(".")[-1] for sig in ahead) == 1
    assert counts_numba.main(["float16"]) == 2


def test_a_compile_is_said_once_before_it_starts() -> None:
    """The backend's first call for a dtype that is neither loaded nor cached says that
    numba compiles (a minute of silence otherwise); loaded, cached or unreadable: nothing."""
    from torchhmc.cues.counts_numba import compile_note

    said = compile_note("float32", set(), {"float64"})
    assert said is not None and "compiling the numba kernel for float32" in said
    assert compile_note("float32", {"float32"}, set()) is None
    assert compile_note("float32", set(), {"float32"}) is None
    assert compile_note("float32", set(), None) is None


def _cameras(counts: SampleCounts, index: slice) -> SampleCounts:
    return SampleCounts(*(getattr(counts, f.name)[:, index] for f in dataclasses.fields(counts)))


def _assert_same_counts(got: SampleCounts, want: SampleCounts, exact: bool) -> None:
    _assert_same_edge_sums(got, want, exact)
    seen, hits, covered = got.seen.cpu(), got.hits.cpu(), got.covered.cpu()
    framed = got.framed.cpu()
    assert framed.shape == seen.shape and framed.dtype == torch.int32
    if not want.seen.any():  # no sample points placed (edges_only)
        assert not seen.any() and not hits.any() and not covered.any() and not framed.any()
        return
    # the poses differ: the counts are not all alike
    assert (want.seen * 1000 + want.hits).unique().numel() > 10
    # A point within rounding of a pixel border or of an occluder's outline may land
    # either side: a stray point or two per (pose, camera) at most, and rarely.
    for mine, ref in ((seen, want.seen), (hits, want.hits), (framed, want.framed)):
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


def _assert_same_edge_sums(got: SampleCounts, want: SampleCounts, exact: bool) -> None:
    """The same cones have outlines (the point counts equal, exactly), and the edge sums
    are the same integer sums of reads / 255 but for a stray point that lands on the
    other side of a pixel border: it moves its (pose, camera) sum by at most 1 (one
    read), in at most 0.5 % of them (float64; float32: 2 reads, 3 %)."""
    count, strength = got.edge_count.cpu(), got.edge_strength.cpu()
    assert torch.equal(count, want.edge_count)
    if not want.edge_count.any():  # no edge maps in the scene
        assert not strength.any()
        return
    apart = (strength - want.edge_strength).abs()
    assert float(apart.max()) <= (1.0 if exact else 2.0)
    assert float((apart > 1e-9).float().mean()) <= (0.005 if exact else 0.03)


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
    # the outlines: every cone's 2 x 6 points where it has outlines; end-on cones have
    # none (foreshortened), nor do those crossing camera 0's plane (behind_camera)
    edge_count = {name: counts.edge_count for name, counts in expected.items()}
    every = 2 * EDGE_POINTS * cases["perturbed"].scene.segments.numel()
    assert (edge_count["perturbed"] <= every).all() and (edge_count["perturbed"] > 0).all()
    assert (edge_count["foreshortened"].amin(-1) < every).all()
    assert (
        edge_count["behind_camera"][:, 0].float().mean()
        < 0.8 * edge_count["perturbed"][:20, 0].float().mean()
    )
    assert not edge_count["no_hidden"].any()  # no edge maps: nothing read
    for name in ("perturbed", "foreshortened", "occluded", "torso", "border"):
        # the outlines meet edges, and not all alike
        assert (expected[name].edge_strength * 255).unique().numel() > 10, name
    assert not expected["edges_only"].seen.any()
    assert torch.equal(edge_count["edges_only"], edge_count["perturbed"])
    # framed: the visible points inside the image, by hand from the projected points
    # (round to the nearest pixel, inside [0, W - 1] x [0, H - 1]); fewer than seen only
    # where the bodies leave the images
    for name in ("perturbed", "border"):
        case = cases[name]
        axes = _projected(case)
        layer = case.scene.layers["silhouette"]
        u = torch.floor(axes.sample_pixels[..., 0] + 0.5)
        v = torch.floor(axes.sample_pixels[..., 1] + 0.5)
        inside = (u >= 0) & (u <= layer.width - 1) & (v >= 0) & (v <= layer.height - 1)
        by_hand = (axes.visible & inside).flatten(-2).sum(-1).to(torch.int32)
        assert torch.equal(expected[name].framed, by_hand), name
    assert torch.equal(expected["perturbed"].framed, seen["perturbed"])
    assert (expected["border"].framed < seen["border"]).any()
    assert torch.equal(expected["edges_only"].edge_strength, expected["perturbed"].edge_strength)


def _projected(case: Case) -> ProjectedCones:
    """The case's cones projected as the scene places its sample points (float64)."""
    sc = case.scene
    return project_cones(
        sc.model,
        sc.model.forward(case.poses),
        sc.rig,
        sc.pattern,
        margin=sc.margin,
        segments=sc.segments,
        hidden_parts=sc.hidden_parts,
        placement=sc.placement,
    )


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
        name: Likelihood(scene.model, rig, cue_settings({"edge": 2.0, "backend": name})).costs(
            poses, scene.obs
        )
        for name in ("numba", "auto")
    }
    for cue in ("silhouette", "dual", "skin", "edge"):
        torch.testing.assert_close(by["numba"][cue], by["auto"][cue], atol=0, rtol=0)


def _alone(name: str, **knobs) -> dict:
    """conf/cues settings with the cue ``name`` the only one on (weight 1)."""
    raw: dict = {other: 0.0 for other in cue_types()}
    raw[name] = {"weight": 1.0, **knobs}
    return raw


CUE_VARIANTS = [
    pytest.param(name, knobs, id=name + "".join(f"-{v}" for v in knobs.values()))
    for name in cue_types()
    for knobs in ([{}, {"method": "samples"}] if name == "dual" else [{}])
    + ([{"hidden": "skip"}] if name == "skin" else [])
]


@pytest.mark.parametrize(("cue", "knobs"), CUE_VARIANTS)
@pytest.mark.parametrize("backend", BACKEND_PARAMS)
def test_every_registered_cue_costs_the_same_on_every_backend(
    scene, backend: str, cue: str, knobs: dict, device: torch.device
) -> None:
    """Each registered cue alone, its cost from each backend's reads against the torch
    backend's in float64 on the CPU (the reference of the counts above), over the full
    body and the torso partition; the poses differ, so the costs do too."""
    model64 = BodyModel.from_spec(scene.model.spec, "cpu", torch.float64)
    reference = Likelihood(
        model64, scene.likelihood.rig, cue_settings({**_alone(cue, **knobs), "backend": "torch"})
    )
    obs_raw = scene.observations[scene.frame]
    gen = torch.Generator().manual_seed(8)
    poses = scene.pose.double() + 0.12 * torch.randn(60, 22, generator=gen, dtype=torch.float64)
    model = BodyModel.from_spec(scene.model.spec, device, torch.float32)
    if BACKENDS[backend].serves(model.device, torch.float32, False) is not None:
        pytest.skip(f"{backend} cannot score float32 poses on {device}")
    settings = cue_settings({**_alone(cue, **knobs), "backend": backend})
    mine = Likelihood(model, scene.likelihood.rig, settings)
    obs, obs64 = mine.prepare(obs_raw), reference.prepare(obs_raw)
    for partition in range(mine.num_partitions):
        want = reference.costs(poses, obs64, partition)[cue]
        got = mine.costs(poses.to(device, torch.float32), obs, partition)[cue].cpu()
        if cue != "skin" or partition > 0:  # the torso partition places no skin point
            assert want.unique().numel() > 20, (cue, partition)
        # a stray point either side of a pixel border or an outline moves a cost a little
        torch.testing.assert_close(got.double(), want.double(), atol=4e-3, rtol=0)
