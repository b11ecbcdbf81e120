"""``smooth=fit``: the smooth silhouette cost against an independent computation (a
brute-force distance transform, a hand-written bilinear read and nearest point), and the
gradient fit pulling perturbed poses back onto a rendered person."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
import torch
from scenes import rendered_scene

from torchhmc.body.geometry import project_cones
from torchhmc.cues.silhouette_distance import (
    SilhouetteTargets,
    pixel_cost,
    sample_visibility,
    silhouette_distance,
)
from torchhmc.filters.smoothing import filter_transition, parse_smoothing
from torchhmc.pipeline import TrackerSettings, build_tracker
from torchhmc.pipeline.fit_pass import Adam, FitParts, fit_estimate
from torchhmc.pipeline.tracker import Tracker
from torchhmc.sequence.loader import SequenceFolder, open_sequence


def _brute_distance(mask: np.ndarray) -> np.ndarray:
    """(H, W) the exact Euclidean distance from every pixel to the nearest True pixel."""
    ys, xs = np.nonzero(mask)
    gy, gx = np.mgrid[: mask.shape[0], : mask.shape[1]]
    d2 = (gy[..., None] - ys) ** 2 + (gx[..., None] - xs) ** 2
    return np.sqrt(d2.min(-1)).astype(np.float32)


def test_the_distance_maps_are_exact_and_the_points_lie_on_the_silhouette() -> None:
    rng = np.random.default_rng(3)
    masks = np.zeros((2, 2, 36, 44), bool)
    masks[0, 0, 5:20, 8:15] = True
    masks[0, 0, 25:30, 30:40] = True
    masks[0, 1] = rng.random((36, 44)) > 0.97
    masks[1, 0, 10:11, 0:44] = True  # camera (1, 1) sees nothing
    targets = SilhouetteTargets.from_silhouettes(masks, points=50)
    for b, c in ((0, 0), (0, 1), (1, 0)):
        np.testing.assert_allclose(
            targets.distance[b, c].numpy(), _brute_distance(masks[b, c]), atol=1e-3
        )
        pts = targets.points[b, c][targets.valid[b, c]].numpy().astype(int)
        assert len(pts) == min(50, masks[b, c].sum())
        assert masks[b, c][pts[:, 1], pts[:, 0]].all()
        assert len({tuple(p) for p in pts}) == len(pts)  # no pixel twice
    assert targets.seen.tolist() == [[True, True], [True, False]]
    assert not targets.valid[1, 1].any()


def test_the_same_silhouettes_give_the_same_maps_to_the_bit() -> None:
    """OpenCV's precise distance transform varies in its last bits from call to call with
    one thread (5.1: by the memory each call gets); the targets do not, so the fit move
    gives the same run for the same seed."""
    mask = np.zeros((1, 1, 240, 320), bool)
    mask[0, 0, 50:150, 100:130] = True
    mask[0, 0, 25:60, 200:210] = True
    threads = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        maps = set()
        for _ in range(12):
            np.random.default_rng(0).random((500, 500))  # other memory between the calls
            maps.add(SilhouetteTargets.from_silhouettes(mask).distance.numpy().tobytes())
    finally:
        cv2.setNumThreads(threads)
    assert len(maps) == 1
    np.testing.assert_allclose(
        SilhouetteTargets.from_silhouettes(mask[:, :, ::4, ::4].copy()).distance[0, 0].numpy(),
        _brute_distance(mask[0, 0, ::4, ::4]),
        atol=1e-4,
    )


def test_windowed_maps_are_the_whole_maps_there() -> None:
    """With a margin, each camera's map covers its silhouette's box grown by the margin
    (one size for all, inside the image: by an edge the window moves in), and holds there
    the whole image's exact distances; a camera with no foreground is not seen."""
    masks = np.zeros((2, 3, 60, 80), bool)
    masks[0, 0, 20:30, 30:36] = True  # in the middle
    masks[0, 1, 0:12, 70:80] = True  # in a corner: the window moves into the image
    masks[1, 0, 40:58, 2:5] = True
    masks[1, 0, 45:47, 20:22] = True  # two blobs: one box
    whole = SilhouetteTargets.from_silhouettes(masks, points=40)
    windowed = SilhouetteTargets.from_silhouettes(masks, points=40, margin=6)
    h, w = windowed.distance.shape[-2:]
    assert (h, w) == (18 + 6 + 2, 6 + 20 + 2)  # camera (1, 0)'s box grown by 6, to the image
    for b, c in ((0, 0), (0, 1), (1, 0)):
        x0, y0 = windowed.origin[b, c].int().tolist()
        assert 0 <= x0 <= 80 - w and 0 <= y0 <= 60 - h
        ys, xs = np.nonzero(masks[b, c])
        assert x0 <= xs.min() - min(6, xs.min()) and xs.max() + min(6, 79 - xs.max()) < x0 + w
        assert y0 <= ys.min() - min(6, ys.min()) and ys.max() + min(6, 59 - ys.max()) < y0 + h
        window = whole.distance[b, c, y0 : y0 + h, x0 : x0 + w]
        assert torch.equal(windowed.distance[b, c], window)
    assert windowed.origin[0, 1].tolist() == [80 - w, 0]
    assert windowed.seen.tolist() == [[True, True, False], [True, False, False]]
    for name in ("points", "valid", "seen"):
        assert torch.equal(getattr(windowed, name), getattr(whole, name))


def test_adam_written_out_is_torch_adam_to_the_bit() -> None:
    """The descent's Adam against torch.optim.Adam (the oracle) over gradients of many
    scales, in float32 and float64."""
    gen = torch.Generator().manual_seed(0)
    for dtype in (torch.float32, torch.float64):
        mine = torch.randn((3, 2, 22), generator=gen, dtype=dtype)
        theirs = mine.clone().requires_grad_(True)
        oracle, adam = torch.optim.Adam([theirs], lr=0.01), Adam(mine)
        for k in range(30):
            gradient = torch.randn(mine.shape, generator=gen, dtype=dtype) * 10.0 ** (k % 5 - 2)
            theirs.grad = gradient.clone()
            oracle.step()
            adam.step(mine, gradient)
            assert torch.equal(mine, theirs.detach()), (dtype, k)


@pytest.fixture(scope="module")
def walk(tmp_path_factory: pytest.TempPathFactory) -> tuple[SequenceFolder, Tracker]:
    scene = rendered_scene(tmp_path_factory.mktemp("fit"), "walking", 2.0, 0.24)
    seq = open_sequence(scene.path)
    return seq, build_tracker(TrackerSettings(budget=60, runs=2), seq)


def _truth(seq: SequenceFolder, tracker: Tracker) -> torch.Tensor:
    poses = tracker.fits.poses(seq, tracker.model.spec)
    assert poses is not None
    return torch.from_numpy(poses).float()  # (T, D)


def _bilinear(image: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """image (H, W) read at (x, y) pixels, bilinear, clamped to the image."""
    h, w = image.shape
    x, y = np.clip(x, 0, w - 1), np.clip(y, 0, h - 1)
    x0, y0 = np.minimum(np.floor(x).astype(int), w - 2), np.minimum(np.floor(y).astype(int), h - 2)
    fx, fy = x - x0, y - y0
    top = image[y0, x0] * (1 - fx) + image[y0, x0 + 1] * fx
    bottom = image[y0 + 1, x0] * (1 - fx) + image[y0 + 1, x0 + 1] * fx
    return top * (1 - fy) + bottom * fy


def _two_frames(
    seq: SequenceFolder, tracker: Tracker
) -> tuple[np.ndarray, SilhouetteTargets, torch.Tensor]:
    """The first two frames' silhouettes (2, C, H, W), their targets, and two runs of
    poses (2, 2, D): the truth's and the truth moved by 0.05 on every DOF."""
    frames = list(seq.frames(0, 2))
    sil = np.stack([tracker.observer.observe(f).silhouette.cpu().numpy() for f in frames])
    truth = _truth(seq, tracker)[:2]
    poses = torch.stack((truth, truth + 0.05 * torch.randn(truth.shape)))
    return sil, SilhouetteTargets.from_silhouettes(sil), poses


def test_the_cost_is_the_hand_computed_one(walk: tuple[SequenceFolder, Tracker]) -> None:
    seq, tracker = walk
    sil, targets, poses = _two_frames(seq, tracker)
    model, rig, pattern = tracker.model, tracker.likelihood.rig, tracker.likelihood.pattern
    got = silhouette_distance(model, rig, poses, targets, pattern).numpy()
    cones = project_cones(model, model.forward(poses), rig, pattern, placement="image")
    pixels = cones.sample_pixels.flatten(-3, -2).numpy()
    visible = cones.visible.flatten(-2).numpy()
    for r in range(2):
        for b in range(2):
            per_camera = []
            for c in range(sil.shape[1]):
                if not sil[b, c].any():
                    continue
                seen = visible[r, b, c]
                p = pixels[r, b, c][seen]
                dist = targets.distance[b, c].numpy()  # exact: the test above
                outside = _bilinear(dist, p[:, 0], p[:, 1]).mean()
                fg = targets.points[b, c][targets.valid[b, c]].numpy()
                nearest = np.sqrt(((fg[:, None] - p[None]) ** 2).sum(-1)).min(-1)
                per_camera.append(outside + nearest.mean())
            assert got[r, b] == pytest.approx(np.mean(per_camera), rel=1e-3, abs=1e-2)
    assert (got[1] > got[0]).all()  # the truth's pose explains its silhouettes best


def test_a_kept_visibility_is_the_poses_own_at_their_pose(
    walk: tuple[SequenceFolder, Tracker],
) -> None:
    """The cost of the points' pixels with the visibility found at the poses (the fit
    move's, kept over its steps) is the cost with the hidden part removal, at those
    poses; points the kept visibility hides count as hidden."""
    seq, tracker = walk
    sil, targets, poses = _two_frames(seq, tracker)
    model, rig, pattern = tracker.model, tracker.likelihood.rig, tracker.likelihood.pattern
    kept = sample_visibility(model, rig, poses, pattern)
    assert kept.shape[:3] == (2, 2, sil.shape[1]) and kept.any() and not kept.all()
    own = silhouette_distance(model, rig, poses, targets, pattern)
    cones = project_cones(
        model, model.forward(poses), rig, pattern, placement="image", hidden_parts=False
    )
    pixels, seen = cones.sample_pixels.flatten(-3, -2), kept.flatten(-2)
    torch.testing.assert_close(pixel_cost(pixels, seen, targets), own)
    # the maps over windows around the silhouettes: the same cost (the points lie within)
    windowed = SilhouetteTargets.from_silhouettes(sil, margin=64)
    assert windowed.distance.shape[-2:] != targets.distance.shape[-2:]
    torch.testing.assert_close(pixel_cost(pixels, seen, windowed), own, rtol=1e-5, atol=1e-4)
    blind = pixel_cost(pixels, torch.zeros_like(seen), targets)
    assert (blind > own + 100).all()  # every model point hidden: nothing explains the silhouette


def _joint_gap_mm(tracker: Tracker, a: torch.Tensor, b: torch.Tensor) -> float:
    ja, jb = tracker.model.joints(a), tracker.model.joints(b)
    return float(1e3 * (ja - jb).norm(dim=-1).mean())


def _perturbed(truth: torch.Tensor, tracker: Tracker, runs: int = 2) -> torch.Tensor:
    """(runs, T, D) the truth with seeded noise on every moving DOF: 0.15 rad on the
    angles, 4 cm on the root's position, within the limits."""
    gen = torch.Generator().manual_seed(5)
    noise = torch.randn((runs, *truth.shape), generator=gen) * 0.15
    noise[..., :3] *= 0.04 / 0.15  # the first three DOFs: the root's position, metres
    moving = tracker.model.upper > tracker.model.lower
    x = truth + noise * moving
    return torch.minimum(torch.maximum(x, tracker.model.lower), tracker.model.upper)


def test_the_fit_pulls_perturbed_poses_back_to_the_person(
    walk: tuple[SequenceFolder, Tracker],
) -> None:
    """From the truth's poses perturbed (130 mm), 30 steps bring the joints back to
    less than half that error (40 mm; 133 with steps 1000 times shorter), and the cost
    falls on every frame of every run."""
    seq, tracker = walk
    assert tracker.model.spec.dofs[0].name.startswith("root_t")  # the noise's premise
    truth = _truth(seq, tracker)
    start = _perturbed(truth, tracker)
    parts = FitParts(tracker.model, tracker.likelihood, tracker.particle_filter, tracker.observer)
    fitted = fit_estimate(seq, start.numpy(), parse_smoothing("fit"), parts)
    assert fitted is not None and fitted.poses.shape == start.shape
    before = _joint_gap_mm(tracker, start, truth)
    after = _joint_gap_mm(tracker, torch.from_numpy(fitted.poses), truth)
    assert before > 80 and after < 0.5 * before, (before, after)
    assert (fitted.cost_after < fitted.cost_before).all()


def test_the_temporal_term_smooths_the_trajectory(walk: tuple[SequenceFolder, Tracker]) -> None:
    """With a heavy temporal weight the fitted trajectory's second differences (over
    the walk's std) are smaller than without it, from the same start."""
    seq, tracker = walk
    start = _perturbed(_truth(seq, tracker), tracker).numpy()
    parts = FitParts(tracker.model, tracker.likelihood, tracker.particle_filter, tracker.observer)
    std = filter_transition(tracker.particle_filter).std.numpy()
    moving = (std > 0) & (tracker.model.upper > tracker.model.lower).numpy()

    def roughness(smooth: str) -> float:
        fitted = fit_estimate(seq, start, parse_smoothing(smooth), parts)
        assert fitted is not None
        second = np.diff(fitted.poses, n=2, axis=1)[..., moving] / std[moving]
        return float((second**2).mean())

    assert roughness("fit:30:10") < 0.5 * roughness("fit:30:0")


def test_a_stop_drops_the_fit(walk: tuple[SequenceFolder, Tracker]) -> None:
    seq, tracker = walk
    start = _perturbed(_truth(seq, tracker), tracker).numpy()
    parts = FitParts(tracker.model, tracker.likelihood, tracker.particle_filter, tracker.observer)
    done: list[tuple[int, int]] = []
    fit = parse_smoothing("fit:2")
    got = fit_estimate(seq, start, fit, parts, lambda *a: done.append(a), lambda: True)
    assert got is None and done == [(start.shape[1], start.shape[1])]
