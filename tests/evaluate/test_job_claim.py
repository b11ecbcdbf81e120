"""A job's claim (records.py ResultsStore.job_claim) holds across processes: a second
process waits for the holder, and a holder killed by SIGKILL leaves the claim free."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from torchhmc.evaluate.records import ResultsStore

HOLD = """
import sys, time
from torchhmc.evaluate.records import ResultsStore
with ResultsStore(sys.argv[1]).job_claim("walk__qrs__b100"):
    print("held", flush=True)
    time.sleep(float(sys.argv[2]))
"""


def _holder(root: Path, seconds: float) -> subprocess.Popen[str]:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    job = subprocess.Popen(
        [sys.executable, "-c", HOLD, str(root), str(seconds)],
        stdout=subprocess.PIPE,
        text=True,
        env=env,
    )
    assert job.stdout is not None and job.stdout.readline().strip() == "held"
    return job


def test_a_second_process_waits_for_the_holder(tmp_path: Path) -> None:
    store = ResultsStore(tmp_path)
    job = _holder(tmp_path, 1.5)
    held = time.monotonic()
    told: list[str] = []
    with store.job_claim("walk__qrs__b100", told.append):
        # not before the holder's 1.5 s were over
        assert time.monotonic() - held > 1.3, "the claim was taken while its holder held it"
    job.wait()
    assert told == [told[0]] and told[0].startswith(f"pid {job.pid} on ")
    # another job's claim is free meanwhile
    job = _holder(tmp_path, 30.0)
    try:
        waited: list[str] = []
        with store.job_claim("walk__qrs__b200", waited.append):
            assert waited == []
    finally:
        job.kill()
        job.wait()


def test_a_holder_killed_leaves_the_claim_free(tmp_path: Path) -> None:
    job = _holder(tmp_path, 60.0)
    os.kill(job.pid, signal.SIGKILL)
    job.wait()
    started = time.monotonic()
    waited: list[str] = []
    with ResultsStore(tmp_path).job_claim("walk__qrs__b100", waited.append):
        pass
    assert waited == [] and time.monotonic() - started < 1.0
    # nothing for the table to read: the claim file is hidden from the records
    assert list(ResultsStore(tmp_path).records()) == []
