"""The study through a distributed engine, unchanged: Hydra's submitit launcher with its
local executor (the code path of SLURM: every job a process of its own, started by
submitit from a pickled job) and, where hydra-ray-launcher is installed, Hydra's Ray
launcher on a local Ray cluster the test starts and stops (the code path of a Ray
cluster: jobs in Ray's worker processes). Each writes into the shared study folder. The
table equals the plain launcher's; a job killed by SIGKILL mid-job leaves a study that,
started again, ends with the uninterrupted table, nothing lost or tracked twice
(docs/study.md "Scaling past one process")."""

from __future__ import annotations

import contextlib
import csv
import importlib.util
import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest
from app_runner import run_app

from torchhmc.evaluate.records import CLAIMS_DIR, ResultsStore

pytestmark = pytest.mark.slow  # each study here starts a process per job

# The quick study's clip, 2 filters x 2 budgets, 2 runs, 6 frames: 4 jobs.
GRID = ("filter=condensation,qrs", "budget=30,200", "runs=2", "frames=6", "threads=1")
TIMING = {"fps", "seconds", "code_version"}


@dataclass(frozen=True)
class Engine:
    """A launcher: its command-line options and what it says when it starts."""

    name: str
    options: tuple[str, ...]
    banner: str


def _environment() -> dict[str, str]:
    # the job processes the engines start import this checkout, as the test does; Ray
    # 2.5x asks for a token on every node unless told its (local) cluster runs without
    return {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path), "RAY_AUTH_MODE": "disabled"}


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


@pytest.fixture(scope="module")
def ray_cluster() -> Iterator[str]:
    """A local Ray cluster's address: ``ray start --head --block`` in a session of its
    own, stopped (its whole process group) when the module's tests are done."""
    if importlib.util.find_spec("hydra_plugins.hydra_ray_launcher") is None:
        pytest.skip("hydra-ray-launcher is not installed (docs/study.md: a Ray cluster)")
    ray = Path(sys.executable).with_name("ray")
    if not ray.is_file():
        pytest.skip(f"no ray command beside {sys.executable}")
    port = _free_port()
    folder = Path(tempfile.mkdtemp(prefix="ray", dir="/tmp"))  # short: Ray's socket paths
    log = (folder / "head.log").open("w")
    head = subprocess.Popen(
        [
            str(ray),
            *("start", "--head", "--block", "--num-cpus=2", "--include-dashboard=false"),
            *(f"--port={port}", "--node-ip-address=127.0.0.1", f"--temp-dir={folder}"),
            "--disable-usage-stats",
        ],
        stdout=log,
        stderr=subprocess.STDOUT,
        start_new_session=True,
        env=_environment(),
    )
    try:
        deadline = time.time() + 180
        while "Ray runtime started" not in (folder / "head.log").read_text():
            assert head.poll() is None, (folder / "head.log").read_text()[-3000:]
            assert time.time() < deadline, "the Ray head did not start in 3 minutes"
            time.sleep(0.5)
        yield f"127.0.0.1:{port}"
    finally:
        os.killpg(head.pid, signal.SIGTERM)
        with contextlib.suppress(subprocess.TimeoutExpired):
            head.wait(timeout=20)
        os.killpg(head.pid, signal.SIGKILL)  # what did not stop on SIGTERM
        head.wait()
        log.close()


@pytest.fixture(params=["submitit", "ray"])
def engine(request: pytest.FixtureRequest) -> Engine:
    if request.param == "submitit":
        if importlib.util.find_spec("hydra_plugins.hydra_submitit_launcher") is None:
            pytest.skip("hydra-submitit-launcher is not installed: pip install -e '.[cluster]'")
        # submitit's local executor, two jobs at a time (the basic sweeper's batches)
        return Engine(
            "submitit",
            ("hydra/launcher=submitit_local", "hydra.sweeper.max_batch_size=2"),
            "Submitit 'local' sweep output dir",
        )
    address = request.getfixturevalue("ray_cluster")
    return Engine(
        "ray",
        (
            "hydra/launcher=ray",
            f"hydra.launcher.ray.init.address={address}",
            # hydra-ray-launcher 1.2.2 passes a default object store size, which Ray
            # refuses for an existing cluster (hydra issue 2893); null takes it out
            "+hydra.launcher.ray.init.object_store_memory=null",
            "hydra.sweeper.max_batch_size=2",
        ),
        "Ray Launcher is launching",
    )


def _arguments(out: Path, sequences: Path, *args: str) -> list[str]:
    # the clip is rendered once for the module, outside the study folders
    return ["study=quick", f"out={out}", f"sequences_dir={sequences}", "progress=false", *args]


def _launch(out: Path, sequences: Path, engine: Engine, **kwargs) -> subprocess.Popen[str]:
    command = [sys.executable, "-m", "torchhmc.apps.evaluate"]
    command += _arguments(out, sequences, *GRID, *engine.options)
    return subprocess.Popen(command, text=True, env=_environment(), **kwargs)


def _run(out: Path, sequences: Path, engine: Engine) -> tuple[int, int, str]:
    """The study launched to its end: (exit status, the launcher's pid, its output)."""
    launch = _launch(out, sequences, engine, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    told, _ = launch.communicate(timeout=900)
    return launch.returncode, launch.pid, told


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
    plain: tuple[Path, Path], engine: Engine, tmp_path: Path
) -> None:
    reference, sequences = plain
    out = tmp_path / engine.name
    status, launcher, told = _run(out, sequences, engine)
    assert status == 0, told[-3000:]
    assert engine.banner in told
    _assert_same_table(out, reference)
    # every job ran once, in a process other than the launching one
    (entries,) = _ledger(out).values()
    assert sorted(e["key"] for e in entries) == sorted(_records(out))
    assert [e["status"] for e in entries] == ["tracked"] * 4
    assert launcher not in {e["pid"] for e in entries}
    lines = (out / "progress.log").read_text().splitlines()
    assert [line.split("] ")[0].split("[")[1] for line in lines] == ["1/4", "2/4", "3/4", "4/4"]
    assert "none remain" in lines[-1]
    assert len(list((out / "tensorboard" / "sittings").glob("*/events.out.tfevents.*"))) == 4


def _records(out: Path) -> set[str]:
    """The jobs with a record (not the temporary file of a record a killed job was writing)."""
    return {p.stem for p in (out / "records").glob("*.json") if not p.name.startswith(".")}


def _in_flight(out: Path) -> tuple[str, int] | None:
    """A job that holds its claim and has no record yet: (key, pid of its process)."""
    for claim in (out / CLAIMS_DIR).glob("*.claim"):
        key = claim.name[: -len(".claim")]
        held = claim.read_text().split()
        if len(held) >= 2 and not (out / "records" / f"{key}.json").exists():
            return key, int(held[1])
    return None


def test_a_job_killed_under_the_engine_resumes_to_the_same_table(
    plain: tuple[Path, Path], engine: Engine, tmp_path: Path
) -> None:
    reference, sequences = plain
    out = tmp_path / "killed"
    errors = (tmp_path / "launch.log").open("w")
    launch = _launch(out, sequences, engine, stdout=errors, stderr=subprocess.STDOUT)
    try:
        deadline = time.time() + 600
        found = None
        # in the second batch: the killed sitting has finished jobs too
        while time.time() < deadline:
            assert launch.poll() is None, "the study ended before a job could be killed"
            if len(_records(out)) >= 2:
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
    told = (tmp_path / "launch.log").read_text()
    killed_sitting = _ledger(out)
    if engine.name == "submitit":
        # the launcher reports the lost job in one line, no traceback
        assert launch.returncode == 1, told[-3000:]
        assert "error: a job's process was lost (UncompletedJobError" in told, told[-3000:]
        assert "run the same command again to resume" in told and "Traceback" not in told
    # (Ray runs a task whose worker died once more, up to its max_retries: the sitting
    # may end whole; each job still ended once in it)
    (first,) = killed_sitting.values()
    assert len({e["key"] for e in first}) == len(first)
    # a job of the killed launch that still runs is waited for (its claim)
    store = ResultsStore(out)
    for claim in (out / CLAIMS_DIR).glob("*.claim"):
        with store.job_claim(claim.name[: -len(".claim")]):
            pass
    kept = _records(out)
    assert len(kept) >= 2
    status, _, again = _run(out, sequences, engine)
    assert status == 0, again[-3000:]
    _assert_same_table(out, reference)
    # the second sitting tracked only what the first had not finished, each job once
    second = _ledger(out)[max(_ledger(out))]
    status_of = {e["key"]: e["status"] for e in second}
    assert len(second) == len(status_of) == 4
    assert {k for k, s in status_of.items() if s == "skipped"} == kept
    assert status_of[key] == ("skipped" if key in kept else "tracked")
    if engine.name == "submitit":
        assert key not in kept and status_of[key] == "tracked"
