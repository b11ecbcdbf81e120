"""The study through a distributed engine: Hydra's submitit launcher with its local
executor (the code path of SLURM: every job a process of its own, started by submitit
from a pickled job, writing into the shared study folder). Its table equals the plain
launcher's; a job killed by SIGKILL mid-job leaves a study that, started again, ends with
the uninterrupted table, nothing lost or tracked twice (docs/study.md "Scaling past one
process")."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from app_runner import run_app

from torchhmc.evaluate.records import ResultsStore

pytest.importorskip("hydra_plugins.hydra_submitit_launcher", reason="pip install -e '.[cluster]'")

pytestmark = pytest.mark.slow  # each study here starts a process per job

# The quick study's clip, 2 filters x 2 budgets, 2 runs, 6 frames: 4 jobs.
GRID = ("filter=condensation,qrs", "budget=30,200", "runs=2", "frames=6", "threads=1")
# submitit's local executor, two jobs at a time (the basic sweeper's batches)
ENGINE = ("hydra/launcher=submitit_local", "hydra.sweeper.max_batch_size=2")
TIMING = {"fps", "seconds", "code_version"}


def _arguments(out: Path, sequences: Path, *args: str) -> list[str]:
    # the clip is rendered once for the module, outside the study folders
    return ["study=quick", f"out={out}", f"sequences_dir={sequences}", "progress=false", *args]


def _command(out: Path, sequences: Path, *args: str) -> list[str]:
    return [sys.executable, "-m", "torchhmc.apps.evaluate", *_arguments(out, sequences, *args)]


def _environment() -> dict[str, str]:
    # the job processes submitit starts import this checkout, as the test does
    return {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}


def _table(out: Path) -> list[dict[str, str]]:
    with (out / "results.csv").open() as fh:
        return list(csv.DictReader(fh))


def _assert_same_table(a: Path, b: Path) -> None:
    mine, theirs = _table(a), _table(b)
    assert len(mine) == len(theirs) == 4
    for row, other in zip(mine, theirs, strict=True):
        assert row.keys() == other.keys()
        for column, value in row.items():
            if column not in TIMING:
                assert value == other[column], (row["filter"], row["budget"], column)


@pytest.fixture(scope="module")
def plain(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """The study through the plain launcher (one process), and the rendered clips."""
    root = tmp_path_factory.mktemp("engine")
    out, sequences = root / "plain", root / "sequences"
    done = run_app("torchhmc.apps.evaluate", *_arguments(out, sequences, *GRID))
    assert done.returncode == 0, done.stderr[-3000:]
    return out, sequences


def _ledger(out: Path) -> dict[str, list[dict]]:
    """Each sitting's progress ledger (torchhmc/evaluate/progress.py), by sweep folder."""
    return {
        p.parent.name: [json.loads(line) for line in p.read_text().splitlines()]
        for p in sorted((out / "hydra").glob("*/progress.jsonl"))
    }


def test_the_engine_gives_the_plain_launchers_table(
    plain: tuple[Path, Path], tmp_path: Path
) -> None:
    reference, sequences = plain
    out = tmp_path / "submitit"
    done = subprocess.run(
        _command(out, sequences, *GRID, *ENGINE),
        capture_output=True,
        text=True,
        timeout=900,
        env=_environment(),
    )
    assert done.returncode == 0, done.stderr[-3000:]
    assert "Submitit 'local' sweep output dir" in done.stdout + done.stderr
    _assert_same_table(out, reference)
    # every job ran in a process of its own, none in the launching one
    (entries,) = _ledger(out).values()
    assert sorted(e["status"] for e in entries) == ["tracked"] * 4
    assert len({e["pid"] for e in entries}) == 4
    assert {e["pid"] for e in entries}.isdisjoint({os.getpid()})
    lines = (out / "progress.log").read_text().splitlines()
    assert sorted(line.split("] ")[0].split("[")[1] for line in lines) == [
        "1/4",
        "2/4",
        "3/4",
        "4/4",
    ]
    assert "none remain" in lines[-1]
    assert len(list((out / "tensorboard" / "sittings").glob("*/events.out.tfevents.*"))) == 4


def _in_flight(out: Path) -> tuple[str, int] | None:
    """A job that holds its claim and has no record yet: (key, pid of its process)."""
    for claim in (out / "records").glob(".*.claim"):
        key = claim.name[1 : -len(".claim")]
        held = claim.read_text().split()
        if len(held) >= 2 and not (out / "records" / f"{key}.json").exists():
            return key, int(held[1])
    return None


def test_a_job_killed_under_the_engine_resumes_to_the_same_table(
    plain: tuple[Path, Path], tmp_path: Path
) -> None:
    reference, sequences = plain
    out = tmp_path / "killed"
    errors = (tmp_path / "launch.err").open("w")
    launch = subprocess.Popen(
        _command(out, sequences, *GRID, *ENGINE),
        stdout=subprocess.DEVNULL,
        stderr=errors,
        start_new_session=True,
        env=_environment(),
    )
    try:
        deadline = time.time() + 600
        found = None
        # the second batch: one batch already done, so the killed sitting has records
        while time.time() < deadline:
            assert launch.poll() is None, "the study ended before a job could be killed"
            if len(list((out / "records").glob("*.json"))) >= 2:
                found = _in_flight(out)
                if found is not None:
                    break
            time.sleep(0.01)
        assert found is not None, "no job was seen running"
        key, pid = found
        os.kill(pid, signal.SIGKILL)  # the job's process, not the launcher
        launch.wait(timeout=600)
    finally:
        if launch.poll() is None:
            os.killpg(launch.pid, signal.SIGKILL)
            launch.wait()
    errors.close()
    # the launcher reports the lost job in one line, no traceback
    assert launch.returncode == 1
    told = (tmp_path / "launch.err").read_text()
    assert "error: a job's process was lost (UncompletedJobError" in told, told[-3000:]
    assert "run the same command again to resume" in told and "Traceback" not in told
    assert not (out / "records" / f"{key}.json").exists(), f"{key} ended before its kill"
    # a job of the killed launch's batch that still runs is waited for (its claim)
    store = ResultsStore(out)
    for claim in (out / "records").glob(".*.claim"):
        with store.job_claim(claim.name[1 : -len(".claim")]):
            pass
    kept = {p.stem for p in (out / "records").glob("*.json")}
    assert 2 <= len(kept) < 4
    again = subprocess.run(
        _command(out, sequences, *GRID, *ENGINE),
        capture_output=True,
        text=True,
        timeout=900,
        env=_environment(),
    )
    assert again.returncode == 0, again.stderr[-3000:]
    _assert_same_table(out, reference)
    # the second sitting tracked only what the first had not finished: the killed job
    # and any its batch had not reached; each job once
    second = _ledger(out)[max(_ledger(out))]
    status = {e["key"]: e["status"] for e in second}
    assert len(second) == len(status) == 4
    assert {k for k, s in status.items() if s == "skipped"} == kept
    assert status[key] == "tracked"
