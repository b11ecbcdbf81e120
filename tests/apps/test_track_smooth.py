"""torchhmc-track smooth=: the smoothed estimate beside the filtered one (metrics.json,
estimates.npz, export/smoothed/), the filtered one left as it was, bad values refused."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from app_runner import run_app
from test_track import sequence  # noqa: F401  (the module's rendered walk)

from torchhmc.errors import InputError
from torchhmc.filters.smoothing import parse_smoothing
from torchhmc.observe.observation import Observation
from torchhmc.pipeline import TrackerSettings, build_tracker
from torchhmc.sequence.loader import Frame, open_sequence

RUN = ("progress=false", "budget=60", "runs=2", "frames=5", "seed=1", "overlay=false")
QUIET = ("plot=false", "tensorboard=false", "search_diagnostic=false")


def _error_mm(joints: np.ndarray, folder: Path, names: np.ndarray) -> float:
    """Mean joint error (mm) of joints (R, T, J, 3) against the truth of sequence ``folder``."""
    truth = np.load(folder / "ground_truth.npz")
    truth_names = [str(n) for n in truth["names"]]
    index = [truth_names.index(str(n)) for n in names]
    frames = joints.shape[1]
    gap = joints - truth["joints"][None, :frames, index]
    return float(1e3 * np.linalg.norm(gap, axis=-1).mean())


def test_smooth_adds_the_smoothed_estimate_beside_the_filtered_one(
    sequence: Path,  # noqa: F811
    tmp_path: Path,
) -> None:
    out = tmp_path / "lag"
    done = run_app(
        "torchhmc.apps.track", f"data={sequence}", *RUN, *QUIET, f"out={out}", "smooth=lag:2"
    )
    assert done.returncode == 0, done.stderr
    assert "lag:2 smoothed:" in done.stdout
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["smooth"] == "lag:2" and metrics["smoothing_ms_per_frame"] > 0
    est = np.load(out / "estimates.npz")
    assert est["smoothed_joints"].shape == est["joints"].shape == (2, 5, 15, 3)
    assert est["smoothed_poses"].shape == (2, 5, 22)
    assert not np.allclose(est["smoothed_joints"][:, :-1], est["joints"][:, :-1])
    # the last frame has no later frame to learn from: smoothed == filtered there
    np.testing.assert_allclose(est["smoothed_joints"][:, -1], est["joints"][:, -1], atol=1e-5)
    # the criterion stays the filtered joints' error; the smoothed one is reported beside it
    names = est["names"]
    error = _error_mm(est["joints"], sequence, names)
    assert metrics["mean_joint_error_mm"] == pytest.approx(error, abs=0.02)
    smoothed_error = _error_mm(est["smoothed_joints"], sequence, names)
    assert metrics["smoothed_mean_joint_error_mm"] == pytest.approx(smoothed_error, abs=0.02)
    assert len(metrics["smoothed_mean_joint_error_mm_per_run"]) == 2
    # export/smoothed/: the same four files, of the smoothed run 0
    files = sorted(p.name for p in (out / "export" / "smoothed").iterdir())
    assert files == ["joints.c3d", "joints.json", "joints.trc", "motion.bvh"]
    trc = np.loadtxt(out / "export" / "smoothed" / "joints.trc", skiprows=6, delimiter="\t")
    run0 = est["smoothed_joints"][0].astype(np.float64)
    trc_joints = trc[:, 2:].reshape(run0.shape)
    np.testing.assert_allclose(trc_joints, run0[..., [1, 2, 0]] * 1e3, atol=1e-2)


@pytest.mark.parametrize("method", ["ffbs", "passes:2", "fit:5"])
def test_smoothing_leaves_the_filtered_estimate_as_it_was(
    sequence: Path,  # noqa: F811
    tmp_path: Path,
    method: str,
) -> None:
    plain, smoothed = tmp_path / "plain", tmp_path / "smoothed"
    for out, extra in ((plain, ()), (smoothed, (f"smooth={method}",))):
        args = (f"data={sequence}", *RUN, *QUIET, f"out={out}", *extra)
        done = run_app("torchhmc.apps.track", *args)
        assert done.returncode == 0, done.stderr
    a = json.loads((plain / "metrics.json").read_text())
    b = json.loads((smoothed / "metrics.json").read_text())
    assert a["mean_joint_error_mm"] == b["mean_joint_error_mm"] and a["smooth"] == "none"
    assert "smoothed_mean_joint_error_mm" not in a
    assert b["smooth"] == str(parse_smoothing(method)) and b["smoothed_mean_joint_error_mm"] > 0
    # passes:K counts what its later passes spent; the smoothers of one pass spend nothing
    assert ("smoothing_likelihood_calls_per_frame" in b) == method.startswith("passes")
    if method.startswith("fit"):  # the fit's own measure: its cost falls in every run
        costs = b["fit_silhouette_px_per_run"]
        assert len(costs["fitted"]) == 2
        assert all(f < u for f, u in zip(costs["fitted"], costs["filtered"], strict=True))
    else:
        assert "fit_silhouette_px_per_run" not in b
    joints = np.load(plain / "estimates.npz")["joints"]
    assert np.array_equal(np.load(smoothed / "estimates.npz")["joints"], joints)
    assert not (plain / "export" / "smoothed").exists()


@pytest.mark.parametrize("value", ["lag:0", "fixed", "lag:x", "fit:0", "fit:5:-1"])
def test_a_bad_smooth_value_is_one_line_and_writes_nothing(
    sequence: Path,  # noqa: F811
    tmp_path: Path,
    value: str,
) -> None:
    out = tmp_path / "run"
    done = run_app("torchhmc.apps.track", f"data={sequence}", *RUN, f"out={out}", f"smooth={value}")
    assert done.returncode == 2
    assert "track: smooth: got" in done.stderr and "Traceback" not in done.stderr
    assert not out.exists()


def test_tracker_settings_check_smooth() -> None:
    assert str(TrackerSettings(smooth="ffbs").smooth) == "ffbs"
    with pytest.raises(InputError) as caught:
        TrackerSettings(smooth="lag:-3")
    assert caught.value.source == "settings" and caught.value.field == "smooth"


def test_passes_track_again_backwards_and_smooth_over_every_pass(
    sequence: Path,  # noqa: F811
) -> None:
    """smooth=passes:3 from Python: the frames are observed forwards, backwards, then
    forwards again, each pass starting where the last one ended; the filtered estimate
    is the single pass's; the passes' calls are counted (each later pass: its steps and
    N to score its cloud on every frame but its first, where the cloud is the previous
    pass's, the first backward pass N more a frame for the forward run's)."""
    frames = 5
    plain = build_tracker(TrackerSettings(budget=60, runs=2), open_sequence(sequence))
    alone = plain.track(open_sequence(sequence), seed=1, stop=frames, diagnose=False)
    settings = TrackerSettings(budget=60, runs=2, smooth="passes:3")
    seq = open_sequence(sequence)
    tracker = build_tracker(settings, seq)
    seen: list[int] = []
    observe = tracker.observer.observe

    def spy(frame: Frame) -> Observation:
        seen.append(frame.index)
        return observe(frame)

    tracker.observer.observe = spy  # type: ignore[method-assign]
    progress: list[tuple[int, int]] = []
    result = tracker.track(
        seq, seed=1, stop=frames, diagnose=False, on_pass_frame=lambda *a: progress.append(a)
    )
    forward = list(range(frames))
    assert seen == forward + forward[::-1] + forward
    assert progress == [(k, 2 * frames) for k in range(1, 2 * frames + 1)]
    np.testing.assert_array_equal(result.joints, alone.joints)  # the filtered run unchanged
    smoothed = result.smoothed
    assert smoothed is not None and smoothed.method == "passes:3"
    n, step_calls = tracker.particle_filter.n, int(result.calls[-1])
    want = 2 * (step_calls + n) * (frames - 1) / frames + n
    assert smoothed.likelihood_calls_per_frame == pytest.approx(want)
    assert smoothed.joints.shape == result.joints.shape
    assert not np.allclose(smoothed.joints, result.joints)


def test_a_stop_during_the_passes_keeps_the_filtered_run(sequence: Path) -> None:  # noqa: F811
    seq = open_sequence(sequence)
    tracker = build_tracker(TrackerSettings(budget=60, runs=1, smooth="passes:2"), seq)
    asked = {"n": 0}

    def should_stop() -> bool:  # asked after each of the 4 forward frames, then in the passes
        asked["n"] += 1
        return asked["n"] > 6

    result = tracker.track(seq, stop=4, diagnose=False, should_stop=should_stop)
    assert result.joints.shape[1] == 4 and result.smoothed is None


def test_a_stop_during_the_fit_keeps_the_filtered_run(sequence: Path) -> None:  # noqa: F811
    """smooth=fit: a stop asked after the forward frames (before the fit, then after its
    chunk) leaves ``smoothed`` None and the filtered frames as they were."""
    seq = open_sequence(sequence)
    tracker = build_tracker(TrackerSettings(budget=60, runs=1, smooth="fit:2"), seq)
    asked = {"n": 0}

    def should_stop() -> bool:  # 4 forward frames, once before the fit, once after its chunk
        asked["n"] += 1
        return asked["n"] > 5

    result = tracker.track(seq, stop=4, diagnose=False, should_stop=should_stop)
    assert result.joints.shape[1] == 4 and result.smoothed is None and asked["n"] == 6
    assert result.clouds is None  # fit keeps no clouds
