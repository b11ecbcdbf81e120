"""torchhmc-track end to end on a short rendered sequence: filters, outputs, seeds, options."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from app_runner import Finished, run_app

from torchhmc.body.model import BodyModel
from torchhmc.camera.calibration import load_rig
from torchhmc.render.presets import load_preset
from torchhmc.synth.synthesis import centre_on_floor_area, load_joints, synthesize


@pytest.fixture(scope="module")
def sequence(tmp_path_factory: pytest.TempPathFactory) -> Path:
    spec = BodyModel.load("cones22").spec
    joints, provenance = load_joints("walking", spec, 25.0, 1.0, 0.32, seed=2)
    out = tmp_path_factory.mktemp("track") / "walk"
    synthesize(
        centre_on_floor_area(joints),
        provenance,
        out,
        load_rig("trinocular"),
        load_preset("clean"),
        spec,
        25.0,
        2,
        video="png",
        fit_fps=0,
        progress=False,
    )
    return out


def _track(*args: str) -> Finished:
    """torchhmc-track in this process (tests/apps/app_runner.py)."""
    return run_app("torchhmc.apps.track", "progress=false", *args)


def _track_process(*args: str) -> subprocess.CompletedProcess[str]:
    """torchhmc-track as a process of its own: the entry point itself."""
    return subprocess.run(
        [sys.executable, "-m", "torchhmc.apps.track", "progress=false", *args],
        capture_output=True,
        text=True,
        timeout=300,
    )


@pytest.mark.parametrize(
    "name",
    ["condensation", "qrs", "partitioned", "partitioned_qrs", "apf", "partitioned_annealed"],
)
def test_every_filter_tracks_with_its_budget(sequence: Path, tmp_path: Path, name: str) -> None:
    out = tmp_path / name
    done = _track(
        f"data={sequence}",
        f"filter={name}",
        "budget=120",
        "runs=2",
        f"out={out}",
        "overlay=false",
        "plot=false",
    )
    assert done.returncode == 0, done.stderr
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["likelihood_calls_per_frame"] == 120 and metrics["frames"] == 8
    assert (
        metrics["mean_joint_error_mm"] < 250.0
    )  # it follows the person, if roughly at this budget
    estimates = np.load(out / "estimates.npz")
    assert estimates["joints"].shape == (2, 8, 15, 3) and estimates["poses"].shape == (2, 8, 22)
    diagnostics = np.load(out / "diagnostics.npz")
    assert (diagnostics["calls"] == 120).all()
    # the search diagnostic: the truth's pose and the estimates scored every frame
    assert diagnostics["truth_log_l"].shape == (8,)
    assert diagnostics["estimate_log_l"].shape == (2, 8)
    gap = float(np.mean(diagnostics["truth_log_l"][None] - diagnostics["estimate_log_l"]))
    assert metrics["search_gap_nats"] == pytest.approx(gap, abs=1e-3)
    assert 0.0 <= metrics["cue_fault_share"] <= 1.0 and metrics["search_gap_sharpness"] == 30.0


def test_outputs_and_same_seed_same_estimates(sequence: Path, tmp_path: Path) -> None:
    first, second, other = tmp_path / "a", tmp_path / "b", tmp_path / "c"
    # the first run in a process of its own, the others in this one: the same seed gives
    # the same numbers either way (nothing leaks from one run into the next)
    for out, seed in ((first, 3), (second, 3), (other, 4)):
        done = (_track_process if out == first else _track)(
            f"data={sequence}",
            "budget=100",
            "frames=4",
            f"seed={seed}",
            f"out={out}",
            "search_diagnostic=false",
            # the pictures once: the seeds' runs need only their estimates
            *(() if out == first else ("overlay=false", "plot=false", "tensorboard=false")),
        )
        assert done.returncode == 0, done.stderr
        assert "mean joint error" in done.stdout
    a, b, c = (np.load(p / "estimates.npz")["joints"] for p in (first, second, other))
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    assert (first / "estimates.csv").read_text().startswith("run,frame,joint,x,y,z")
    assert len((first / "estimates.csv").read_text().splitlines()) == 1 + 4 * 15
    assert sorted(p.name for p in (first / "overlay").glob("*.mp4")) == [
        "cam0.mp4",
        "cam1.mp4",
        "cam2.mp4",
        "mosaic.mp4",
    ]
    _check_views(first)
    _check_exports(first)
    # overwrite=true replaces the run whole: a rerun without pictures keeps none of the old
    again = _track(
        f"data={sequence}",
        "budget=100",
        "frames=4",
        "seed=4",
        f"out={first}",
        "overwrite=true",
        "search_diagnostic=false",
        "overlay=false",
        "plot=false",
        "tensorboard=false",
    )
    assert again.returncode == 0, again.stderr
    assert not (first / "overlay").exists() and not (first / "errors.png").exists()
    assert not (first / "tensorboard").exists()
    assert np.array_equal(np.load(first / "estimates.npz")["joints"], c)


def _check_views(run: Path) -> None:
    """H.264 overlays that another decoder (OpenCV's) reads, the error plot, TensorBoard tags."""
    import cv2
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    from torchhmc.viz.video import video_codec

    for name, width in (("cam0", 640), ("mosaic", 3 * 640)):
        assert video_codec(run / "overlay" / f"{name}.mp4") == ("h264", 4, (width, 480))
        capture = cv2.VideoCapture(str(run / "overlay" / f"{name}.mp4"))
        frames = []
        while True:
            ok, image = capture.read()
            if not ok:
                break
            frames.append(image)
        assert len(frames) == 4 and frames[0].shape == (480, width, 3)
        assert frames[0].std() > 10  # a picture, not a blank
    assert (run / "errors.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    log = EventAccumulator(str(run / "tensorboard"))
    log.Reload()
    tags = log.Tags()["scalars"]
    for tag in ("joint_error_mm/mean", "joint_error_mm/r_ankle", "ess/stage0", "fps"):
        assert tag in tags, tags
    metrics = json.loads((run / "metrics.json").read_text())
    mean = np.mean([e.value for e in log.Scalars("joint_error_mm/mean")])
    assert mean == pytest.approx(metrics["mean_joint_error_mm"], abs=0.01)
    assert _hparams(log) == {"filter", "budget", "sequence", "runs", "seed"}


def _hparams(log: Any) -> set[str]:
    """The hparam names a TensorBoard log holds (the study logs the same: test_evaluate)."""
    from tensorboard.plugins.hparams import plugin_data_pb2

    content = log.PluginTagToContent("hparams")["_hparams_/session_start_info"]
    return set(plugin_data_pb2.HParamsPluginData.FromString(content).session_start_info.hparams)


def _check_exports(run: Path) -> None:
    """export/: the BVH's joints (torchhmc's reader) and the TRC give run 0's estimate back."""
    from torchhmc.motion.bvh import read_bvh

    estimates = np.load(run / "estimates.npz")
    joints = estimates["joints"][0].astype(np.float64)  # (T, J, 3) metres
    record = json.loads((run / "export" / "joints.json").read_text())
    assert record["fps"] == 25.0 and record["names"] == list(estimates["names"])
    motion = read_bvh(run / "export" / "motion.bvh", scale=0.01, up="y")
    bvh = np.stack([motion.joint(record["bvh_points"][n]) for n in record["names"]], axis=1)
    np.testing.assert_allclose(bvh, joints, atol=1e-4)
    trc = np.loadtxt(run / "export" / "joints.trc", skiprows=6, delimiter="\t")
    np.testing.assert_allclose(
        trc[:, 2:].reshape(joints.shape), joints[..., [1, 2, 0]] * 1e3, atol=1e-2
    )
    assert (run / "export" / "joints.c3d").read_bytes()[1] == 0x50


def test_init_from_a_pose_file(sequence: Path, tmp_path: Path) -> None:
    pose = tmp_path / "pose.yaml"
    pose.write_text("root_tx: 0.0\nroot_ty: 0.0\nroot_rz: 0\n")
    done = _track(
        f"data={sequence}",
        "init=file",
        f"init_file={pose}",
        "budget=60",
        "frames=2",
        f"out={tmp_path / 'f'}",
        "overlay=false",
        "plot=false",
        "search_diagnostic=false",
    )
    assert done.returncode == 0, done.stderr


def test_bad_options_are_named(sequence: Path, tmp_path: Path) -> None:
    unknown = _track(f"data={sequence}", "filter=kalman", f"out={tmp_path / 'x'}")
    assert unknown.returncode != 0 and "filter/kalman" in unknown.stderr
    nowhere = _track("data=/no/such/folder", f"out={tmp_path / 'y'}")
    assert nowhere.returncode == 2 and "data: no such folder" in nowhere.stderr
    no_file = _track(f"data={sequence}", "init=file", f"out={tmp_path / 'z'}")
    assert no_file.returncode == 2 and "init_file" in no_file.stderr
    bad_budget = _track(f"data={sequence}", "budget=0", f"out={tmp_path / 'w'}")
    assert bad_budget.returncode == 2 and "budget" in bad_budget.stderr
    # the filter's own options are checked (in-process checks: tests/apps/test_pipeline_dynamics.py)
    bad_key = _track(f"data={sequence}", "+filter.bogus=1", f"out={tmp_path / 'v'}")
    assert bad_key.returncode == 2 and "filter.bogus: unknown option" in bad_key.stderr
    # sobol_seed belongs to the Sobol noise source: the QRS variants' option only
    not_sobol = _track(f"data={sequence}", "+filter.sobol_seed=3", f"out={tmp_path / 't'}")
    assert not_sobol.returncode == 2 and "filter.sobol_seed: unknown option" in not_sobol.stderr
    # a process of its own: the status reaches the shell
    no_threads = _track_process(f"data={sequence}", "threads=0", f"out={tmp_path / 'u'}")
    assert no_threads.returncode == 2 and "track: threads: got 0" in no_threads.stderr


def test_the_library_tracker_gives_the_apps_estimates(sequence: Path, tmp_path: Path) -> None:
    """A tracker built from Python alone (torchhmc.pipeline, shipped groups by name) gives
    the app's estimates for the same seed, bit for bit; another seed does not."""
    from torchhmc.pipeline import TrackerSettings, build_tracker
    from torchhmc.sequence.loader import open_sequence

    out = tmp_path / "app"
    options = ("filter=partitioned_qrs", "budget=60", "runs=2", "frames=3", "seed=5")
    done = _track(f"data={sequence}", *options, f"out={out}", "overlay=false", "plot=false")
    assert done.returncode == 0, done.stderr
    app = np.load(out / "estimates.npz")
    seq = open_sequence(sequence)
    tracker = build_tracker(TrackerSettings(filter="partitioned_qrs", budget=60, runs=2), seq)
    result = tracker.track(seq, seed=5, stop=3)
    assert np.array_equal(result.joints, app["joints"])
    assert np.array_equal(result.poses, app["poses"])
    diagnostics = np.load(out / "diagnostics.npz")
    assert np.array_equal(result.truth_log_l, diagnostics["truth_log_l"])
    other = tracker.track(seq, seed=6, stop=3)
    assert not np.array_equal(other.joints, app["joints"])


def test_a_filter_constructors_refusal_names_the_filter_file(
    sequence: Path, tmp_path: Path
) -> None:
    """A value the filter itself refuses (conf/filter/apf.yaml's crossover share) is one
    line naming the group's file and the option, exit status 2 (the options' flow from
    conf into the filters: tests/pipeline/test_filter_config.py)."""
    done = _track(f"data={sequence}", "filter=apf", "filter.crossover=2", f"out={tmp_path / 'x'}")
    assert done.returncode == 2, done.stderr
    assert "apf.yaml: filter.crossover: got 2, expected a number in [0, 1]" in done.stderr
    assert len(done.stderr.strip().splitlines()) == 1


def test_edge_maps_are_made_only_for_the_edge_cue(sequence: Path) -> None:
    """The observer makes the layers the likelihood reads and no more: edge maps for
    the edge cue (cues=all_edges, the default), not for the paper's cues alone
    (cues=all); foreground samples only for the dual cue by samples. Each costs time
    every frame."""
    import yaml

    from torchhmc.pipeline import TrackerSettings, build_tracker
    from torchhmc.resources import config_file
    from torchhmc.sequence.loader import open_sequence

    seq = open_sequence(sequence)
    frame = next(seq.frames())
    with_edges = build_tracker(TrackerSettings(budget=60), seq)
    without = build_tracker(TrackerSettings(budget=60, cues="all"), seq)
    assert with_edges.likelihood.layers == {"silhouette", "skin_blobs", "edges"}
    assert with_edges.observer.observe(frame).edges is not None
    assert without.observer.observe(frame).edges is None
    assert with_edges.observer.observe(frame).foreground_samples is None
    paper = yaml.safe_load(config_file("cues", "all").read_text())
    by_samples = build_tracker(
        TrackerSettings(budget=60, cues={**paper, "dual_method": "samples", "backend": "torch"}),
        seq,
    )
    seen = by_samples.observer.observe(frame)
    assert seen.foreground_samples is not None and seen.edges is None


def test_a_poor_fit_is_kept_marked_and_exits_2(sequence: Path, tmp_path: Path) -> None:
    """A first pose 1.5 m beside the person (init=file): the model never meets the
    silhouettes, so the run ends with one line naming the fit, the cause and the fix,
    exit 2, and the run folder kept with metrics.json's fit_check verdict poor."""
    pose = tmp_path / "beside.yaml"
    pose.write_text("root_tx: 1.5\nroot_tz: 0.95\n")
    out = tmp_path / "run"
    done = _track(
        f"data={sequence}", "budget=60", "frames=4", f"out={out}", "init=file",
        f"init_file={pose}", "overlay=false", "plot=false", "tensorboard=false",
    )  # fmt: skip
    lines = [line for line in done.stderr.splitlines() if line.strip()]
    assert done.returncode == 2, done.stderr
    assert len(lines) == 1 and ": fit: poor: the estimate leaves" in lines[0], lines
    assert "likely cause: the model is far from the silhouettes" in lines[0]
    assert f"the run is kept in {out}" in lines[0]
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["fit_check"]["verdict"] == "poor"
    assert metrics["fit_check"]["outside_share"] > 0.9
    assert np.load(out / "diagnostics.npz")["fit_shares"].shape == (2, 3, 3)  # frames 0, 3
