"""The search diagnostic: hand-computed shares and gaps, and real scores on a rendered frame."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from torchhmc.pipeline.search import search_diagnostic


def test_shares_and_gap_by_hand() -> None:
    truth = np.array([-10.0, -12.0, -8.0])  # (T,)
    estimate = np.array([[-20.0, -11.0, -8.0], [-10.0, -30.0, -9.0]])  # (R, T)
    error = np.array([[150.0, 120.0, 50.0], [30.0, 300.0, 200.0]])  # (R, T) mm
    d = search_diagnostic(truth, estimate, error, sharpness=30.0, fault_mm=100.0)
    # the estimate scores >= the truth at (0,1) 120 mm, (0,2) 50 mm, (1,0) 30 mm:
    # only (0,1) is also more than 100 mm off.
    assert d.cue_fault_share == pytest.approx(1 / 6)
    # truth - estimate: 10, -1, 0, 0, 18, 1 -> mean 28 / 6
    assert d.search_gap_nats == pytest.approx(28 / 6)
    assert d.truth_better_share == pytest.approx(3 / 6)
    assert d.as_dict()["search_gap_sharpness"] == 30.0


def test_frames_without_a_finite_score_are_left_out() -> None:
    truth = np.array([-10.0, -np.inf])
    estimate = np.array([[-12.0, -5.0]])
    d = search_diagnostic(truth, estimate, np.array([[200.0, 200.0]]), 30.0)
    assert d.search_gap_nats == pytest.approx(2.0) and d.cue_fault_share == 0.0
    empty = search_diagnostic(np.array([np.nan]), np.array([[-1.0]]), np.array([[1.0]]), 30.0)
    assert np.isnan(empty.search_gap_nats)
    with pytest.raises(ValueError, match="expected"):
        search_diagnostic(truth, estimate[0], np.array([1.0, 2.0]), 30.0)


def test_on_a_rendered_frame_the_truth_wins_against_a_far_pose(scene) -> None:
    """The cue prefers the truth to a pose 30 cm off (a search fault, not a cue fault);
    an estimate equal to the truth has no gap."""
    far = scene.pose.clone()
    far[0] += 0.3  # root_tx, metres
    poses = torch.stack([scene.pose, far])[None]  # (1, 2, D)
    with torch.inference_mode():
        scores = scene.likelihood(poses, scene.obs)[0].numpy()
    truth = scores[:1]
    d = search_diagnostic(truth, scores[None, 1:], np.array([[300.0]]), 30.0)
    assert d.search_gap_nats > 3.0 and d.cue_fault_share == 0.0
    same = search_diagnostic(truth, scores[None, :1], np.array([[0.0]]), 30.0)
    assert same.search_gap_nats == 0.0 and same.cue_fault_share == 0.0


def test_the_truths_fit_covers_every_truth_frame_and_is_handed_out_as_a_copy(
    model, tmp_path, monkeypatch
) -> None:
    from types import SimpleNamespace

    from torchhmc.initial_pose.truth_fit import TruthFits
    from torchhmc.pipeline.tracking import truth_poses

    monkeypatch.setenv("TORCHHMC_CACHE", str(tmp_path / "user-cache"))
    spec = model.spec
    joints = model.joints(model.neutral.expand(4, -1)).numpy()  # (4, J, 3) a standing truth
    truth = SimpleNamespace(joints=joints, names=spec.evaluation_joint_names, frames=np.arange(4))
    clip = SimpleNamespace(path=tmp_path / "seq", ground_truth=truth, num_frames=4)
    fits = TruthFits()
    first = truth_poses(clip, spec, fits)
    assert first.shape == (4, len(spec.dofs)) and first.dtype == torch.float32
    np.testing.assert_allclose(model.joints(first).numpy(), joints, atol=0.01)
    first += 1.0  # the caller's copy
    again = truth_poses(clip, spec, fits)
    np.testing.assert_allclose(model.joints(again).numpy(), joints, atol=0.01)
    assert fits.computed == 1
