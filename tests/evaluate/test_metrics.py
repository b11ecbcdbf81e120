"""The study's criteria against values worked out by hand on tiny arrays."""

from __future__ import annotations

import math

import numpy as np
import pytest

from torchhmc.evaluate.metrics import MetricSettings, lost_for_good, study_metrics

# Two runs, two frames, one joint, the truth at the origin (metres).
# run 0: 100 mm off along x on both frames; run 1: 300 mm off along y, then exact.
ESTIMATES = np.array(
    [
        [[[0.1, 0.0, 0.0]], [[0.1, 0.0, 0.0]]],
        [[[0.0, 0.3, 0.0]], [[0.0, 0.0, 0.0]]],
    ]
)
TRUTH = np.zeros((2, 1, 3))


def test_accuracy_and_failure_by_hand() -> None:
    m = study_metrics(ESTIMATES, TRUTH, MetricSettings(failure_mm=100.0, pck_mm=150.0))
    s = m.scalars
    # errors 100, 100, 300, 0 mm
    assert s["rmse_mm"].value == pytest.approx(math.sqrt((100**2 * 2 + 300**2) / 4))
    assert s["mpjpe_mm"].value == pytest.approx(125.0)
    assert s["pck"].value == pytest.approx(0.75)
    assert s["failure_rate"].value == pytest.approx(0.25)  # 100 is not above 100
    np.testing.assert_allclose(
        m.per_frame["rmse_mm"], [math.sqrt((100**2 + 300**2) / 2), 50 * 2**0.5]
    )
    np.testing.assert_allclose(m.per_run["rmse_mm"], [100.0, math.sqrt(300**2 / 2)])
    np.testing.assert_allclose(m.per_frame["mean_error_mm"], [200.0, 50.0])


def test_dispersion_and_bias_by_hand() -> None:
    m = study_metrics(ESTIMATES, TRUTH, MetricSettings())
    # frame 0: mean (50, 150, 0) mm, both runs sqrt(50² + 150²) = far from it, and so is the
    # truth: S² = 2 far² / (2 - 1), dispersion sqrt(2) far, b² = far² - S² / 2 = 0;
    # frame 1: mean (50, 0, 0), both runs 50 from it, the truth 50 from it: the same, with 50.
    far = math.hypot(50, 150)
    np.testing.assert_allclose(m.per_frame["dispersion_mm"], [2**0.5 * far, 2**0.5 * 50.0])
    np.testing.assert_allclose(m.per_frame["bias_mm"], [0.0, 0.0], atol=1e-6)
    assert m.scalars["dispersion_mm"].value == pytest.approx(2**0.5 * (far + 50) / 2)
    assert m.scalars["bias_mm"].value == pytest.approx(0.0, abs=1e-6)


def test_bias_removes_the_noise_floor_by_hand() -> None:
    """Three runs at x = 0, 60, 120 mm with the truth at -40 mm, one frame, one joint: the
    run mean is 100 mm off, S² = (60² + 0 + 60²) / 2 = 3600, b² = 100² - 3600 / 3 = 8800;
    and the mean squared error (140² + 100² + 160²) / 3 = b² + S² exactly."""
    truth = np.array([[[-0.04, 0.0, 0.0]]])
    estimates = np.array([[[[0.0, 0, 0]]], [[[0.06, 0, 0]]], [[[0.12, 0, 0]]]])
    m = study_metrics(estimates, truth, MetricSettings())
    assert m.scalars["dispersion_mm"].value == pytest.approx(60.0)
    assert m.scalars["bias_mm"].value == pytest.approx(math.sqrt(8800.0))
    assert m.scalars["rmse_mm"].value ** 2 == pytest.approx(8800.0 + 3600.0)


def test_bias_of_unbiased_runs_is_near_zero_not_the_floor() -> None:
    """30 runs scattered 60 mm per axis around the truth: the plain run-mean distance is about
    the floor sqrt(3) 60 / sqrt(30) = 19 mm in every cell; the corrected bias is near 0."""
    rng = np.random.default_rng(4)
    truth = rng.normal(size=(20, 15, 3))
    estimates = truth[None] + rng.normal(scale=0.06, size=(30, 20, 15, 3))
    plain = np.linalg.norm(estimates.mean(axis=0) - truth, axis=-1).mean() * 1e3
    m = study_metrics(estimates, truth, MetricSettings(bootstrap=200))
    assert 15.0 < plain < 20.0
    assert m.scalars["bias_mm"].value < 5.0


def test_identical_runs_have_no_dispersion_and_bias_equals_error() -> None:
    rng = np.random.default_rng(1)
    truth = rng.normal(size=(4, 3, 3))
    offset = np.array([0.03, -0.04, 0.0])  # 50 mm everywhere
    estimates = np.repeat((truth + offset)[None], 5, axis=0)
    m = study_metrics(estimates, truth, MetricSettings())
    assert m.scalars["dispersion_mm"].value == pytest.approx(0.0, abs=1e-6)
    assert m.scalars["bias_mm"].value == pytest.approx(50.0)
    assert m.scalars["rmse_mm"].value == pytest.approx(50.0)
    # every draw of identical runs is the same: a zero-width interval
    assert m.scalars["rmse_mm"].lo == pytest.approx(50.0)
    assert m.scalars["rmse_mm"].hi == pytest.approx(50.0)


def test_bias_is_below_error_when_runs_scatter_around_the_truth() -> None:
    # Runs spread symmetrically around the truth: large error, no bias.
    truth = np.zeros((1, 1, 3))
    estimates = np.array([[[[0.2, 0, 0]]], [[[-0.2, 0, 0]]]])
    m = study_metrics(estimates, truth, MetricSettings())
    assert m.scalars["bias_mm"].value == pytest.approx(0.0, abs=1e-9)
    assert m.scalars["dispersion_mm"].value == pytest.approx(200.0 * 2**0.5)  # R - 1 = 1
    assert m.scalars["mpjpe_mm"].value == pytest.approx(200.0)


def test_lost_for_good_needs_a_failing_stretch_to_the_end() -> None:
    errors = np.array(
        [
            [10, 300, 300, 300, 300],  # fails from frame 1 to the end: 4 frames
            [300, 300, 300, 300, 10],  # recovers at the end
            [300, 10, 10, 300, 300],  # fails only for the final 2 frames
            [300, 300, 300, 300, 300],
        ],
        dtype=float,
    )
    np.testing.assert_array_equal(lost_for_good(errors, 250.0, 3), [True, False, False, True])
    np.testing.assert_array_equal(lost_for_good(errors, 250.0, 2), [True, False, True, True])
    # A sequence shorter than the minimum: lost only when every frame fails.
    np.testing.assert_array_equal(lost_for_good(errors, 250.0, 100), [False, False, False, True])


def test_lost_runs_share() -> None:
    truth = np.zeros((30, 1, 3))
    estimates = np.zeros((4, 30, 1, 3))
    estimates[1, 5:, 0, 0] = 0.5  # lost at frame 5 for good
    estimates[2, 10:20, 0, 0] = 0.5  # lost for 10 frames, then found again
    m = study_metrics(estimates, truth, MetricSettings(lost_mm=250.0, lost_min_frames=25))
    np.testing.assert_array_equal(m.per_run["lost"], [False, True, False, False])
    assert m.scalars["lost_runs"].value == pytest.approx(0.25)


def test_bootstrap_interval_matches_the_t_interval_of_a_mean() -> None:
    # For a mean of many iid runs the percentile bootstrap and the t interval agree.
    rng = np.random.default_rng(7)
    runs, frames = 200, 3
    truth = np.zeros((frames, 1, 3))
    radius = rng.uniform(0.05, 0.25, size=runs)  # each run a constant error, metres
    estimates = np.zeros((runs, frames, 1, 3))
    estimates[:, :, 0, 0] = radius[:, None]
    m = study_metrics(estimates, truth, MetricSettings(bootstrap=4000, seed=3))
    mean = radius.mean() * 1e3
    half = 1.972 * radius.std(ddof=1) * 1e3 / math.sqrt(runs)  # t(0.975, 199)
    got = m.scalars["mpjpe_mm"]
    assert got.value == pytest.approx(mean)
    assert got.lo == pytest.approx(mean - half, rel=0.01)
    assert got.hi == pytest.approx(mean + half, rel=0.01)


def test_every_interval_holds_its_value() -> None:
    rng = np.random.default_rng(0)
    truth = rng.normal(size=(20, 15, 3))
    estimates = truth[None] + rng.normal(scale=0.08, size=(30, 20, 15, 3))
    m = study_metrics(estimates, truth, MetricSettings())
    for name, interval in m.scalars.items():
        assert interval.lo <= interval.value <= interval.hi, name
    for name in ("rmse_mm", "mpjpe_mm", "pck", "dispersion_mm", "failure_rate", "bias_mm"):
        assert m.scalars[name].hi > m.scalars[name].lo, name
    assert m.scalars["lost_runs"].value == m.scalars["lost_runs"].hi == 0.0  # nobody is lost
    row = m.flat()
    assert row["rmse_mm"] == m.scalars["rmse_mm"].value
    assert row["bias_mm_hi"] == m.scalars["bias_mm"].hi
    assert m.per_joint["rmse_mm"].shape == (15,)
    assert m.per_frame["dispersion_mm"].shape == (20,)


def test_bad_shapes_and_settings_are_named() -> None:
    with pytest.raises(ValueError, match=r"truth must be \(T, J, 3\)"):
        study_metrics(ESTIMATES, np.zeros((3, 1, 3)), MetricSettings())
    with pytest.raises(ValueError, match="estimates must be"):
        study_metrics(np.zeros((2, 3)), TRUTH, MetricSettings())
    with pytest.raises(ValueError, match="failure_mm"):
        MetricSettings(failure_mm=0.0)
    with pytest.raises(ValueError, match="confidence"):
        MetricSettings(confidence=1.5)
