"""``fit_move=S``: the fit as a move inside the filter. The cloud follows its estimate's
fit where the cues agree (nearer the truth) and stays where they do not, and the loop
records which runs moved and counts the check's poses. What the move does to the
error over whole clips is measured in docs/benchmarks.md (rules G and H)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
from scenes import rendered_scene

from torchhmc.cues.likelihood import Likelihood, PreparedObservation
from torchhmc.cues.silhouette_distance import SilhouetteTargets, silhouette_distance
from torchhmc.filters.state import Diagnostics, FilterState
from torchhmc.pipeline import TrackerSettings, build_tracker
from torchhmc.pipeline.fit_move import CHECK_CALLS, fit_move, move_targets
from torchhmc.pipeline.tracker import Tracker
from torchhmc.sequence.loader import SequenceFolder, open_sequence


@pytest.fixture(scope="module")
def walk(tmp_path_factory: pytest.TempPathFactory) -> SequenceFolder:
    scene = rendered_scene(tmp_path_factory.mktemp("move"), "walking", 2.0, 0.4)
    return open_sequence(scene.path)


def _tracker(seq: SequenceFolder, steps: int, every: int = 1) -> Tracker:
    return build_tracker(
        TrackerSettings(budget=60, runs=2, fit_move=steps, fit_move_every=every), seq
    )


def _joint_gap_mm(tracker: Tracker, a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """(R,) mean joint distance (mm) between poses a (R, D) and b (R, D) or (D,)."""
    ja, jb = tracker.model.joints(a), tracker.model.joints(b.expand_as(a))
    return 1e3 * (ja - jb).norm(dim=-1).mean(-1)


def _frame(seq: SequenceFolder, tracker: Tracker) -> tuple[torch.Tensor, PreparedObservation]:
    """Frame 0's silhouettes (C, H, W) and its observation prepared for the cues."""
    obs = tracker.observer.observe(next(iter(seq.frames(0, 1))))
    return obs.silhouette, tracker.likelihood.prepare(obs)


def _cloud(tracker: Tracker, truth: torch.Tensor, n: int = 16) -> FilterState:
    """Two runs of n particles around the truth's pose moved off it (0.12 rad on the
    angles, 3 cm on the root's position), equal weights."""
    gen = torch.Generator().manual_seed(2)
    model = tracker.model
    moving = (model.upper > model.lower).float()
    offset = torch.randn((2, 1, truth.shape[0]), generator=gen) * 0.12
    offset[..., :3] *= 0.03 / 0.12  # the root's position, metres
    spread = torch.randn((2, n, truth.shape[0]), generator=gen) * 0.01
    x = truth + (offset + spread) * moving
    x = torch.minimum(torch.maximum(x, model.lower), model.upper)
    log_w = torch.full((2, n), -float(np.log(n)))
    return FilterState(x, log_w, dataclasses.replace(Diagnostics.empty(2), likelihood_calls=60))


class _Scores:
    """The likelihood's rig and sample pattern, with scores that prefer the fitted pose
    (``fit_wins``) or the estimate: the check's two outcomes, whatever the cues say."""

    def __init__(self, likelihood: Likelihood, fit_wins: bool) -> None:
        self.rig, self.pattern, self.fit_wins = likelihood.rig, likelihood.pattern, fit_wins

    def __call__(self, poses: torch.Tensor, obs: PreparedObservation) -> torch.Tensor:
        scores = torch.zeros(poses.shape[:-1])
        scores[:, 1] = 1.0 if self.fit_wins else -1.0
        return scores


def test_the_cloud_follows_its_fit_where_the_cues_agree(walk: SequenceFolder) -> None:
    """With the cues' check, every run's cloud moves by one shift, its estimate's fit, which
    brings the estimate nearer the truth; the two scored poses are counted."""
    tracker = _tracker(walk, 10)
    truth = torch.from_numpy(tracker.fits.poses(walk, tracker.model.spec)[0]).float()
    silhouettes, prepared = _frame(walk, tracker)
    state = _cloud(tracker, truth)
    moved_state, moved = fit_move(
        tracker.model, tracker.likelihood, 10, state, move_targets(silhouettes), prepared
    )
    assert moved.all()  # the cues agree on this clean frame: both runs move
    shift = moved_state.particles - state.particles  # (R, N, D)
    common = shift.median(dim=1).values[:, None].expand_as(shift)  # (R, N, D) each run's
    model = tracker.model
    free = (moved_state.particles > model.lower) & (moved_state.particles < model.upper)
    assert free.float().mean() > 0.8  # the joint limits clamp the rest
    np.testing.assert_allclose(shift[free], common[free], atol=1e-6)
    before = _joint_gap_mm(tracker, state.mmse(), truth)
    after = _joint_gap_mm(tracker, moved_state.mmse(), truth)
    assert (after < 0.8 * before).all(), (before, after)
    torch.testing.assert_close(moved_state.log_weights, state.log_weights)
    assert moved_state.diagnostics.likelihood_calls == 60 + CHECK_CALLS


@pytest.mark.parametrize("fit_wins", [True, False])
def test_the_cues_decide_whether_the_cloud_moves(walk: SequenceFolder, fit_wins: bool) -> None:
    tracker = _tracker(walk, 3)
    truth = torch.from_numpy(tracker.fits.poses(walk, tracker.model.spec)[0]).float()
    silhouettes, prepared = _frame(walk, tracker)
    state = _cloud(tracker, truth)
    scores = _Scores(tracker.likelihood, fit_wins)
    targets = move_targets(silhouettes)
    got, moved = fit_move(tracker.model, scores, 3, state, targets, prepared)  # type: ignore[arg-type]
    assert moved.tolist() == [fit_wins, fit_wins]
    unchanged = torch.equal(got.particles, state.particles)
    assert unchanged != fit_wins


def test_the_loop_records_the_move_and_counts_its_checks(walk: SequenceFolder) -> None:
    """The same runs (seeds) with and without the move: the first frame's filter step is
    the same, so there the moved runs' estimates are the unmoved ones fitted (a lower
    silhouette cost) and a run the cues kept still is as without the move; every frame's
    record says which runs moved, and its likelihood calls hold the check's two poses."""
    still_tracker, moving_tracker = _tracker(walk, 0), _tracker(walk, 10)
    still = still_tracker.track(walk, 2, seed=3, stop=4, diagnose=False)
    moving = moving_tracker.track(walk, 2, seed=3, stop=4, diagnose=False)
    assert still.moved is None and moving.moved is not None and moving.moved.shape == (2, 4)
    np.testing.assert_array_equal(moving.calls, still.calls + CHECK_CALLS)
    first = moving.moved[:, 0]
    assert first.any()
    a, b = torch.from_numpy(still.poses[:, 0]), torch.from_numpy(moving.poses[:, 0])
    np.testing.assert_allclose(b[~first], a[~first], atol=1e-6)
    assert not torch.allclose(b[first], a[first], atol=1e-3)
    obs = moving_tracker.observer.observe(next(iter(walk.frames(0, 1))))
    targets = SilhouetteTargets.from_silhouettes(obs.silhouette.numpy()[None])
    likelihood = moving_tracker.likelihood

    def cost(poses: torch.Tensor) -> torch.Tensor:
        return silhouette_distance(
            moving_tracker.model, likelihood.rig, poses[:, None], targets, likelihood.pattern
        )[:, 0]

    assert (cost(b[first]) < cost(a[first])).all()


def test_the_move_follows_every_kth_frame_only(walk: SequenceFolder) -> None:
    """fit_move_every=2: the 0th, 2nd and 4th frames moved (their checks counted), the
    others not; the first frame is the every-frame move's."""
    every_frame, every_other = _tracker(walk, 3), _tracker(walk, 3, every=2)
    still = _tracker(walk, 0).track(walk, 2, seed=3, stop=5, diagnose=False)
    each = every_frame.track(walk, 2, seed=3, stop=5, diagnose=False)
    other = every_other.track(walk, 2, seed=3, stop=5, diagnose=False)
    assert other.moved is not None and each.moved is not None
    assert not other.moved[:, 1::2].any() and other.moved[:, 0].any()
    np.testing.assert_array_equal(other.calls[1::2], still.calls[1::2])  # (T,)
    np.testing.assert_array_equal(other.calls[::2], still.calls[::2] + CHECK_CALLS)
    np.testing.assert_array_equal(other.poses[:, 0], each.poses[:, 0])
