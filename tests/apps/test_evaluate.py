"""torchhmc-evaluate end to end: the grid, the table, resuming after a kill, joblib, bad input."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from app_runner import Finished, run_app

from torchhmc.sequence.loader import open_sequence

# A small grid on the quick study's clip: 2 filters x 2 budgets, 2 runs, 6 frames.
GRID = ("filter=condensation,partitioned_qrs", "budget=30,60", "runs=2", "frames=6")
INTERFACE_COLUMNS = (
    "sequence",
    "filter",
    "budget",
    "runs",
    "rmse_mm",
    "dispersion_mm",
    "failure_rate",
    "bias_mm",
    "fps",
)
TIMING = {"fps", "seconds", "code_version"}


def _arguments(out: Path, *args: str) -> list[str]:
    return ["study=quick", f"out={out}", "progress=false", *args]


def _command(out: Path, *args: str) -> list[str]:
    return [sys.executable, "-m", "torchhmc.apps.evaluate", *_arguments(out, *args)]


def _evaluate(out: Path, *args: str) -> Finished:
    """torchhmc-evaluate in this process (tests/apps/app_runner.py)."""
    return run_app("torchhmc.apps.evaluate", *_arguments(out, *args))


def _evaluate_process(out: Path, *args: str) -> subprocess.CompletedProcess[str]:
    """torchhmc-evaluate as a process of its own: the entry point itself."""
    return subprocess.run(_command(out, *args), capture_output=True, text=True, timeout=600)


def _table(out: Path) -> list[dict[str, str]]:
    with (out / "results.csv").open() as fh:
        return list(csv.DictReader(fh))


@pytest.fixture(scope="module")
def study(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("study") / "grid"
    done = _evaluate(out, *GRID)
    assert done.returncode == 0, done.stderr[-3000:]
    return out


def test_the_grid_fills_the_table(study: Path) -> None:
    rows = _table(study)
    assert {(r["filter"], int(r["budget"])) for r in rows} == {
        (f, b) for f in ("condensation", "partitioned_qrs") for b in (30, 60)
    }
    for row in rows:
        for column in INTERFACE_COLUMNS:
            assert row[column] != "", column
        assert row["sequence"] == "walk_builtin" and int(row["runs"]) == 2
        assert int(row["frames"]) == 6
        assert float(row["rmse_mm_lo"]) <= float(row["rmse_mm"]) <= float(row["rmse_mm_hi"])
    assert json.loads((study / "results.json").read_text())[0].keys() == rows[0].keys()


def test_a_record_holds_what_the_table_says(study: Path) -> None:
    record = json.loads((study / "records" / "walk_builtin__partitioned_qrs__b60.json").read_text())
    arrays = np.load(study / "records" / "walk_builtin__partitioned_qrs__b60.npz")
    assert record["particles"] == 30  # two partitions share the budget of 60
    assert record["code_version"].startswith("0.1.0")
    assert record["settings"]["filter"]["name"] == "partitioned_qrs"
    # the RMSE recomputed by hand from the stored estimates and the sequence's truth
    truth = open_sequence(study / "sequences" / "walk_builtin").ground_truth
    assert truth is not None
    index = [truth.names.index(n) for n in record["joint_names"]]
    estimates = arrays["estimates"]
    assert estimates.shape == (2, 6, 15, 3)
    gt = truth.joints[arrays["frames"]][:, index]
    rmse = np.sqrt(((estimates - gt[None]) ** 2).sum(-1).mean()) * 1e3
    assert record["metrics"]["rmse_mm"] == pytest.approx(rmse, rel=1e-5)
    assert arrays["per_joint_rmse_mm"].shape == (15,)
    assert arrays["per_frame_dispersion_mm"].shape == (6,)
    # the search diagnostic, recomputed from the stored scores
    gap = np.mean(arrays["truth_log_l"][None] - arrays["estimate_log_l"])
    assert record["search"]["search_gap_nats"] == pytest.approx(gap, abs=1e-3)
    row = next(r for r in _table(study) if r["filter"] == "partitioned_qrs" and r["budget"] == "60")
    assert float(row["search_gap_nats"]) == pytest.approx(gap, abs=1e-3)
    assert 0.0 <= float(row["cue_fault_share"]) <= 1.0


def test_tensorboard_has_frames_and_hparams(study: Path) -> None:
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    log = EventAccumulator(str(study / "tensorboard" / "walk_builtin__condensation__b30"))
    log.Reload()
    tags = log.Tags()["scalars"]
    # the study's own tags, and those torchhmc-track logs too (torchhmc.viz.tensorboard)
    for tag in ("frame/rmse_mm", "frame/dispersion_mm", "study/rmse_mm", "ess/stage0"):
        assert tag in tags, tags
    for tag in ("joint_error_mm/mean", "joint_error_mm/l_wrist", "likelihood_calls", "fps"):
        assert tag in tags, tags
    assert len(log.Scalars("frame/rmse_mm")) == 6
    arrays = np.load(study / "records" / "walk_builtin__condensation__b30.npz")
    mean_error = [e.value for e in log.Scalars("joint_error_mm/mean")]
    np.testing.assert_allclose(mean_error, arrays["per_frame_mean_error_mm"], rtol=1e-5)
    from tensorboard.plugins.hparams import plugin_data_pb2

    content = log.PluginTagToContent("hparams")["_hparams_/session_start_info"]
    hparams = plugin_data_pb2.HParamsPluginData.FromString(content).session_start_info.hparams
    assert {"filter", "budget", "sequence", "runs"} <= set(hparams)  # as torchhmc-track's
    assert hparams["filter"].string_value == "condensation"
    assert log.Scalars("study/rmse_mm")[0].value == pytest.approx(
        float(
            next(
                r["rmse_mm"]
                for r in _table(study)
                if r["filter"] == "condensation" and r["budget"] == "30"
            )
        ),
        rel=1e-5,
    )


@pytest.mark.slow  # 28 s: a whole grid tracked twice
def test_a_study_killed_halfway_ends_with_the_same_table(study: Path, tmp_path: Path) -> None:
    out = tmp_path / "resumed"
    job = subprocess.Popen(
        _command(out, *GRID),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    deadline = time.time() + 300
    while len(list((out / "records").glob("*.json"))) < 2 and time.time() < deadline:
        assert job.poll() is None, "the study ended before it could be killed"
        time.sleep(0.05)
    os.killpg(job.pid, signal.SIGKILL)
    job.wait()
    finished = len(list((out / "records").glob("*.json")))
    assert 2 <= finished < 4
    again = _evaluate(out, *GRID)
    assert again.returncode == 0, again.stderr[-3000:]
    assert again.stdout.count("done before, skipped") == finished
    resumed, whole = _table(out), _table(study)
    assert len(resumed) == len(whole) == 4
    for a, b in zip(resumed, whole, strict=True):
        for column, value in a.items():
            if column in TIMING:
                continue
            try:
                assert float(value) == pytest.approx(float(b[column]), rel=1e-6), column
            except ValueError:
                assert value == b[column], column


def test_changed_settings_are_refused_not_mixed_in(study: Path) -> None:
    before = (study / "results.csv").read_text()
    changed = _evaluate(study, "filter=condensation", "budget=30", "runs=3", "frames=6")
    assert changed.returncode == 2
    assert "walk_builtin__condensation__b30.json: fingerprint" in changed.stderr
    assert "other settings" in changed.stderr and "changed: runs)" in changed.stderr
    assert (study / "results.csv").read_text() == before


@pytest.mark.slow  # 20 s of process start-up; the grid itself runs in the fast suite
def test_joblib_runs_jobs_in_parallel_processes(tmp_path: Path) -> None:
    out = tmp_path / "joblib"
    done = _evaluate_process(
        out,
        "hydra/launcher=joblib",
        "hydra.launcher.n_jobs=2",
        "threads=1",
        "filter=qrs",
        "budget=20,40",
        "runs=2",
        "frames=3",
        "tensorboard=false",
        "search_diagnostic=false",
    )
    assert done.returncode == 0, done.stderr[-3000:]
    assert "Joblib" in done.stdout + done.stderr
    assert sorted(int(r["budget"]) for r in _table(out)) == [20, 40]
    records = [json.loads(p.read_text()) for p in (out / "records").glob("*.json")]
    assert {r["threads"] for r in records} == {1}


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("data=nowhere",), "data: 'nowhere' is neither a sequence folder nor a clip"),
        (("metrics.failure_mm=-1",), "metrics.failure_mm: got -1, expected a number > 0"),
        (("+metrics.colour=1",), "metrics.colour: unknown"),
        (("+sequences.walk_builtin.speed=2",), "sequences.walk_builtin.speed: unknown"),
    ],
)
def test_bad_options_are_named(
    study: Path, tmp_path: Path, args: tuple[str, ...], message: str
) -> None:
    # the clip the study fixture rendered, reused (a bad option is found after it is ready)
    done = _evaluate(
        tmp_path / "bad",
        f"sequences_dir={study / 'sequences'}",
        "filter=qrs",
        "budget=20",
        "runs=1",
        "frames=2",
        *args,
    )
    assert done.returncode == 2, done.stderr[-2000:]
    assert message in done.stderr


def test_the_report_of_a_study(study: Path) -> None:
    from torchhmc.apps.report import main as report

    assert report([str(study)]) == 0
    text = (study / "report.md").read_text()
    assert "walk_builtin" in text and "partitioned_qrs" in text
    for name in ("rmse_mm", "dispersion_mm", "failure_rate", "bias_mm", "fps", "search_gap_nats"):
        assert (study / "plots" / f"{name}.png").stat().st_size > 1000
        assert f"plots/{name}.png" in text
    rmse = float(next(r["rmse_mm"] for r in _table(study) if r["budget"] == "60"))
    assert f"{rmse:.1f}" in text


def test_an_archived_study_reports_the_same_and_resumes_without_tracking(
    study: Path, tmp_path: Path
) -> None:
    """torchhmc-report --archive: the records without their estimates, a fraction of the
    size; the archive's report says what the study's says, and a study folder seeded with
    the archive's records skips every job (their fingerprints match) with the same table."""
    import shutil

    from torchhmc.apps.report import main as report
    from torchhmc.evaluate.archive import DROPPED

    archive = tmp_path / "archive"
    assert report([str(study), "--archive", str(archive)]) == 0
    assert report([str(study), "--archive", str(archive)]) == 0  # again: nothing to add
    names = sorted(p.name for p in (archive / "records").iterdir())
    assert names == sorted(p.name for p in (study / "records").iterdir())
    key = "walk_builtin__partitioned_qrs__b60"
    with (
        np.load(archive / "records" / f"{key}.npz") as kept,
        np.load(study / "records" / f"{key}.npz") as whole,
    ):
        assert "estimates" not in kept.files and "ess" not in kept.files
        assert set(kept.files) == set(whole.files) - set(DROPPED)
        assert {"estimate_log_l", "truth_log_l"} <= set(DROPPED)
        np.testing.assert_array_equal(kept["draws_rmse_mm"], whole["draws_rmse_mm"])
    assert (archive / "records" / f"{key}.json").read_bytes() == (
        study / "records" / f"{key}.json"
    ).read_bytes()
    assert report([str(archive)]) == 0
    ours, theirs = (
        [x for x in (f / "report.md").read_text().splitlines() if f.name not in x]
        for f in (study, archive)
    )  # the line naming the folder aside
    assert ours == theirs and len(ours) > 20
    resumed = tmp_path / "resumed"
    shutil.copytree(archive, resumed)
    again = _evaluate(resumed, *GRID)
    assert again.returncode == 0, again.stderr[-3000:]
    assert again.stdout.count("done before, skipped") == 4
    assert _table(resumed) == _table(study)
    # an archived record of older statistics has no estimates to recompute them from
    path = resumed / "records" / f"{key}.json"
    record = json.loads(path.read_text())
    record.pop("statistics")
    path.write_text(json.dumps(record))
    old = _evaluate(resumed, *GRID)
    assert old.returncode == 2 and f"{key}.npz: estimates: an archived record" in old.stderr


def test_an_archive_never_takes_a_job_of_other_settings(study: Path, tmp_path: Path) -> None:
    from torchhmc.apps.report import main as report

    archive = tmp_path / "archive"
    assert report([str(study), "--archive", str(archive)]) == 0
    key = "walk_builtin__condensation__b30"
    path = archive / "records" / f"{key}.json"
    record = json.loads(path.read_text())
    record["fingerprint"] = "another"
    path.write_text(json.dumps(record))
    (archive / "records" / "walk_builtin__qrs__b30.json").unlink(missing_ok=True)
    before = {p.name: p.read_bytes() for p in (archive / "records").iterdir()}
    done = run_app("torchhmc.apps.report", str(study), "--archive", str(archive))
    assert done.returncode == 2
    assert f"{key}.json: fingerprint: archived with other settings" in done.stderr
    assert len(done.stderr.strip().splitlines()) == 1
    assert {p.name: p.read_bytes() for p in (archive / "records").iterdir()} == before
    users = tmp_path / "users"
    users.mkdir()
    (users / "notes.txt").write_text("mine")
    done = run_app("torchhmc.apps.report", str(study), "--archive", str(users))
    assert done.returncode == 2 and "archive: exists, is not empty" in done.stderr
    assert sorted(p.name for p in users.iterdir()) == ["notes.txt"]


@pytest.mark.slow
def test_records_of_older_statistics_are_recomputed_not_retracked(
    study: Path, tmp_path: Path
) -> None:
    """A study folder from before statistics v2 (no draws, the old bias) resumes: the jobs
    are not tracked again, their criteria are recomputed from the stored estimates."""
    import shutil

    old = tmp_path / "old"
    shutil.copytree(study, old)
    key = "walk_builtin__partitioned_qrs__b60"
    path = old / "records" / f"{key}.json"
    record = json.loads(path.read_text())
    fresh = dict(record["metrics"])
    record.pop("statistics")
    record["metrics"]["bias_mm"] = -1.0
    path.write_text(json.dumps(record))
    with np.load(old / "records" / f"{key}.npz") as data:
        kept = {k: data[k] for k in data.files if not k.startswith("draws_")}
    np.savez_compressed(old / "records" / f"{key}.npz", **kept)
    again = _evaluate(old, *GRID)
    assert again.returncode == 0, again.stderr[-3000:]
    assert again.stdout.count("statistics recomputed") == 1
    assert again.stdout.count("done before, skipped") == 3
    record = json.loads(path.read_text())
    assert record["statistics"] == 2
    for name, value in fresh.items():  # float32 estimates: the same figures to 1e-4
        assert record["metrics"][name] == pytest.approx(value, rel=1e-4, abs=1e-6), name
    with np.load(old / "records" / f"{key}.npz") as data:
        assert data["draws_bias_mm"].shape == (1000,)


def test_more_renderings_than_runs_are_refused_before_any_work(tmp_path: Path) -> None:
    too_many = _evaluate(tmp_path / "r2", "runs=2", "renderings=3", "frames=2")
    assert too_many.returncode == 2
    assert "renderings: got 3, expected at most runs=2" in too_many.stderr
    assert not (tmp_path / "r2" / "sequences").exists()


@pytest.mark.slow
def test_renderings_refused_for_a_motion_drawn_from_the_seed(tmp_path: Path) -> None:
    done = _evaluate(
        tmp_path / "r",
        "sequences.walk_builtin.seconds=0.2",
        "filter=qrs",
        "budget=20",
        "runs=2",
        "frames=2",
        "renderings=2",
    )
    assert done.returncode == 2, done.stderr[-2000:]
    assert "renderings" in done.stderr and "moves differently" in done.stderr
    assert not (tmp_path / "r" / "records").exists()  # refused before any tracking


SHARED_WALK = (
    Path(__file__).resolve().parents[2]
    / ".."
    / "shared"
    / "data"
    / "mocap"
    / "bandai-namco"
    / "dataset-1_walk_normal_001.bvh"
)


@pytest.mark.slow
@pytest.mark.skipif(not SHARED_WALK.is_file(), reason="../shared/data/mocap is not here")
def test_runs_split_over_renderings(tmp_path: Path) -> None:
    """renderings=2 on a recording: runs 0 and 1 track two renderings (subject and noise from
    seeds 0 and 1000) of one motion, against one truth, with their own seeds."""
    out = tmp_path / "blocks"
    done = _evaluate(
        out,
        "+sequences.rec={motion:bandai-namco/dataset-1_walk_normal_001.bvh,seconds:0.3,fps:10}",
        "data=rec",
        "filter=condensation",
        "budget=20",
        "runs=2",
        "renderings=2",
        "tensorboard=false",
    )
    assert done.returncode == 0, done.stderr[-3000:]
    meta = [
        json.loads((out / "sequences" / n / "metadata.json").read_text())
        for n in ("rec", "rec__r1")
    ]
    assert [m["clip"]["seed"] for m in meta] == [0, 1000]
    record = json.loads((out / "records" / "rec__condensation__b20.json").read_text())
    assert record["renderings"] == 2 and record["settings"]["renderings"] == 2
    with np.load(out / "records" / "rec__condensation__b20.npz") as data:
        assert data["estimates"].shape[:2] == (2, 3)
        assert data["truth_log_l"].shape == (2, 3)  # one row per rendering
        assert not np.allclose(data["truth_log_l"][0], data["truth_log_l"][1])


def test_a_changed_input_is_never_done_before(study: Path, tmp_path: Path) -> None:
    """The record keeps the contents of what the job read (issue #25: a study resumed after
    the init pose file or the data's calibration changed said "done before, skipped"):
    the same job on a changed init file, or on a sequence folder whose calibration
    changed, is one line and status 2, its record as it was."""
    import shutil

    pose = tmp_path / "pose.yaml"
    pose.write_text("l_elbow_flex: 10\n")
    seq = tmp_path / "walk"
    shutil.copytree(study / "sequences" / "walk_builtin", seq)
    job = (
        f"data={seq}",
        "filter=condensation",
        "budget=30",
        "runs=2",
        "frames=2",
        "init=file",
        f"init_file={pose}",
        "search_diagnostic=false",
        "tensorboard=false",
    )
    out = tmp_path / "s"
    first = _evaluate(out, *job)
    assert first.returncode == 0, first.stderr[-3000:]
    (record,) = (out / "records").glob("*.json")
    kept = record.read_text()
    assert set(json.loads(kept)["inputs"]) == {"init_file", "sequence"}
    again = _evaluate(out, *job)
    assert again.returncode == 0 and "done before, skipped" in again.stdout
    pose.write_text("l_elbow_flex: 20\n")  # the same path, other contents
    changed = _evaluate(out, *job)
    lines = changed.stderr.strip().splitlines()
    assert changed.returncode == 2 and len(lines) == 1, changed.stderr
    assert "inputs: init_file changed on disk since this job ran" in lines[0], lines
    pose.write_text("l_elbow_flex: 10\n")
    calibration = next(p for p in sorted((seq / "calibration").iterdir()) if p.is_file())
    calibration.write_text(calibration.read_text() + "\n# moved camera\n")
    changed = _evaluate(out, *job)
    assert changed.returncode == 2 and "inputs: sequence changed on disk" in changed.stderr
    assert record.read_text() == kept
