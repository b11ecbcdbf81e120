"""A job's claim (records.py ResultsStore.job_claim) holds across processes: a second
process waits for the holder, and a holder killed by SIGKILL leaves the claim free."""

from __future__ import annotations

import multiprocessing
import os
import signal
import time
from pathlib import Path
from typing import Any

from torchhmc.evaluate.records import ResultsStore


def _hold(root: str, seconds: float, held: Any) -> None:
    with ResultsStore(root).job_claim("walk__qrs__b100"):
        held.set()
        time.sleep(seconds)


def _holder(root: Path, seconds: float) -> multiprocessing.Process:
    """A process of its own (forked: no second start-up) holding the claim for ``seconds``."""
    context = multiprocessing.get_context("fork")
    held = context.Event()
    job = context.Process(target=_hold, args=(str(root), seconds, held), daemon=True)
    job.start()
    assert held.wait(timeout=30), "the holder never took the claim"
    return job


def test_a_second_process_waits_for_the_holder(tmp_path: Path) -> None:
    store = ResultsStore(tmp_path)
    job = _holder(tmp_path, 1.0)
    held = time.monotonic()
    told: list[str] = []
    with store.job_claim("walk__qrs__b100", told.append):
        # not before the holder's second was over
        assert time.monotonic() - held > 0.9, "the claim was taken while its holder held it"
    job.join()
    assert told == [told[0]] and told[0].startswith(f"pid {job.pid} on ")
    # another job's claim is free meanwhile
    job = _holder(tmp_path, 30.0)
    try:
        waited: list[str] = []
        with store.job_claim("walk__qrs__b200", waited.append):
            assert waited == []
    finally:
        job.kill()
        job.join()


def test_a_holder_killed_leaves_the_claim_free(tmp_path: Path) -> None:
    job = _holder(tmp_path, 60.0)
    os.kill(job.pid, signal.SIGKILL)
    job.join()
    started = time.monotonic()
    waited: list[str] = []
    with ResultsStore(tmp_path).job_claim("walk__qrs__b100", waited.append):
        pass
    assert waited == [] and time.monotonic() - started < 1.0
    # nothing for the table to read: the claim file is hidden from the records
    assert list(ResultsStore(tmp_path).records()) == []
