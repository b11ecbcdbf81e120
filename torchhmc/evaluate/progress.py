"""Progress of a long study: one line per finished job, and a TensorBoard run that fills in.

A *sitting* is one launch of ``torchhmc-evaluate``: Hydra's sweep folder
``out/hydra/DATE_TIME`` (the same for every job of the launch, whatever the
launcher and wherever its jobs run). Every job of the sitting, when it ends
(tracked, skipped as done before, or its statistics recomputed), appends one
entry to the sitting's ledger ``out/hydra/DATE_TIME/progress.jsonl`` under the
study folder's lock (records.py: a file lock, so it holds across processes and
across hosts sharing the folder), reads the whole ledger back and reports:

    [3/10] walk_builtin__qrs__b200: tracked in 12.3 s; 7 remain, about 1 min 40 s left

The count of jobs is the sitting's grid (:func:`sweep_size`, from the sweep's
``multirun.yaml``); the estimate is the sitting's pace so far,
``elapsed / tracked * remaining`` (:func:`estimate`): wall time since the sweep
began, over the jobs tracked in it (skipped ones cost next to nothing), times
the jobs left, so it accounts for jobs running side by side. The same line goes
to ``out/progress.log`` (every sitting's lines, for ``tail -f`` on any host) and,
with TensorBoard on, into the run ``out/tensorboard/sittings/DATE_TIME``
(:func:`log_finished`).
"""

from __future__ import annotations

import json
import math
import os
import socket
import time
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from torchhmc.evaluate.records import ResultsStore

#: The ledger of a sitting, in its sweep folder.
LEDGER = "progress.jsonl"
#: Every sitting's progress lines, in the study folder.
PROGRESS_LOG = "progress.log"
#: What a job did: tracked its runs, skipped them (a record existed), or recomputed
#: an older record's statistics.
STATUSES = ("tracked", "skipped", "recomputed")


@dataclass(frozen=True)
class Finished:
    """One ledger entry: job ``key`` ended with ``status`` (:data:`STATUSES`) after
    ``seconds`` of wall time, at ``finished`` (seconds since the epoch), on ``host``."""

    key: str
    status: str
    seconds: float
    finished: float
    host: str = ""
    pid: int = 0

    def __post_init__(self) -> None:
        if self.status not in STATUSES:
            raise ValueError(f"status {self.status!r}, expected one of {STATUSES}")


@dataclass(frozen=True)
class Progress:
    """Where a sitting stands: ``done`` distinct jobs ended, ``tracked`` of them tracked,
    of ``total`` (None: unknown, a sweeper other than Hydra's basic one);
    ``elapsed_s`` since the sweep began; ``eta_s``: the estimate of the time left
    (None before any job was tracked, or without a total)."""

    done: int
    total: int | None
    tracked: int
    elapsed_s: float
    eta_s: float | None

    @property
    def remaining(self) -> int | None:
        return None if self.total is None else max(self.total - self.done, 0)


def estimate(
    entries: Sequence[Finished], total: int | None, started: float, now: float
) -> Progress:
    """The sitting's progress from its ledger ``entries``: a job that ended twice (run
    again after a kill, in the same sweep folder) counts once, by its last entry.
    ``started``, ``now``: seconds since the epoch. ETA = (now - started) / tracked x
    remaining; 0 when nothing remains; None when no job was tracked yet."""
    last = {e.key: e for e in entries}
    done = len(last)
    tracked = sum(1 for e in last.values() if e.status != "skipped")
    elapsed = max(now - started, 0.0)
    remaining = None if total is None else max(total - done, 0)
    if remaining == 0:
        eta: float | None = 0.0
    elif remaining is None or tracked == 0:
        eta = None
    else:
        eta = elapsed / tracked * remaining
    return Progress(done, total, tracked, elapsed, eta)


def duration(seconds: float) -> str:
    """``seconds`` for people: ``42 s``, ``3 min 5 s``, ``2 h 10 min``."""
    s = round(seconds)
    if s < 60:
        return f"{s} s"
    if s < 3600:
        return f"{s // 60} min {s % 60} s"
    return f"{s // 3600} h {s % 3600 // 60} min"


def progress_line(entry: Finished, progress: Progress) -> str:
    """The line a job prints when it ends (the module's docstring has an example)."""
    count = f"{progress.done}/{progress.total}" if progress.total is not None else progress.done
    verb = {"tracked": "tracked", "skipped": "done before", "recomputed": "recomputed"}
    line = f"[{count}] {entry.key}: {verb[entry.status]} in {entry.seconds:.1f} s"
    if progress.remaining is None:
        return line + "; of a grid of unknown size"
    if progress.remaining == 0:
        return line + f"; none remain, the sitting took {duration(progress.elapsed_s)}"
    left = "" if progress.eta_s is None else f", about {duration(progress.eta_s)} left"
    return line + f"; {progress.remaining} remain{left}"


def sweep_size(sweeper: Mapping[str, Any], task_overrides: Sequence[str]) -> int | None:
    """How many jobs Hydra's basic sweeper makes of ``sweeper`` (the sweep's
    ``hydra.sweeper`` node: ``_target_``, ``params``) and the command line's
    ``task_overrides`` (``hydra.overrides.task``): the product of each key's choices,
    a key on the command line replacing the preset's, as the sweeper does. None for
    another sweeper (its trials are not a fixed grid), or for overrides it could not
    enumerate (an interval): the progress line then goes without a count."""
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra.errors import HydraException

    if not str(sweeper.get("_target_", "")).endswith("BasicSweeper"):
        return None
    params = sweeper.get("params") or {}
    arguments = [f"{k}={v}" for k, v in params.items()] + list(task_overrides)
    sizes: dict[str, int] = {}
    try:
        for override in OverridesParser.create().parse_overrides(arguments):
            key = override.get_key_element()
            sweep = override.is_sweep_override()
            sizes[key] = len(list(override.sweep_string_iterator())) if sweep else 1
    except HydraException:
        return None
    return math.prod(sizes.values())


def sitting_size(sweep_dir: Path) -> int | None:
    """:func:`sweep_size` of the sitting whose sweep folder is ``sweep_dir`` (its
    ``multirun.yaml``, written by the sweeper before any job starts); None without one."""
    from omegaconf import OmegaConf

    path = sweep_dir / "multirun.yaml"
    if not path.is_file():
        return None
    conf = OmegaConf.load(path)
    hydra = conf.get("hydra") or {}
    sweeper = OmegaConf.to_container(hydra.get("sweeper") or {}, resolve=False)
    task = list((hydra.get("overrides") or {}).get("task") or [])
    return sweep_size(sweeper, [str(t) for t in task])  # type: ignore[arg-type]


def read_ledger(path: Path) -> list[Finished]:
    """The entries of a ledger; a line a killed writer left half-written is passed over."""
    if not path.is_file():
        return []
    entries = []
    for line in path.read_text().splitlines():
        try:
            entries.append(Finished(**json.loads(line)))
        except (json.JSONDecodeError, TypeError, ValueError):
            continue
    return entries


def note_finished(
    sweep_dir: Path, entry: Finished, total: int | None, now: float | None = None
) -> Progress:
    """Append ``entry`` to the sitting's ledger and return the sitting's progress.
    The caller holds the study folder's lock (:meth:`ResultsStore.locked`)."""
    path = sweep_dir / LEDGER
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("a") as fh:
        fh.write(json.dumps(asdict(entry)) + "\n")
        fh.flush()
        os.fsync(fh.fileno())
    entries = read_ledger(path)
    multirun = sweep_dir / "multirun.yaml"
    started = (
        multirun.stat().st_mtime
        if multirun.is_file()
        else min(e.finished - e.seconds for e in entries)
    )
    return estimate(entries, total, started, time.time() if now is None else now)


def finished_now(key: str, status: str, seconds: float) -> Finished:
    """The entry of job ``key`` ending now, in this process on this host."""
    return Finished(key, status, float(seconds), time.time(), socket.gethostname(), os.getpid())


def log_finished(
    folder: Path, entry: Finished, progress: Progress, record: Mapping[str, Any]
) -> None:
    """Add job ``entry`` to the sitting's TensorBoard run ``folder``
    (out/tensorboard/sittings/DATE_TIME; each job writes its own event file there,
    TensorBoard reads them as one run):

    - ``progress/done``, ``progress/remaining``, ``progress/eta_min`` at step = done;
    - ``cells``: a text, at step = done, one line per job: key, status, seconds, RMSE
      with its interval, dispersion, failure rate, bias;
    - ``rmse_mm/SEQUENCE/FILTER`` and ``dispersion_mm/SEQUENCE/FILTER`` at step =
      the budget: each (sequence, filter)'s curve over the budgets (Fig. 2) grows as
      its cells finish.

    ``record``: the job's record (records.py), its ``metrics`` in mm."""
    from torch.utils.tensorboard import SummaryWriter

    metrics = record["metrics"]
    writer = SummaryWriter(str(folder), filename_suffix=f".{entry.key}")
    try:
        step = progress.done
        writer.add_scalar("progress/done", progress.done, step)
        if progress.remaining is not None:
            writer.add_scalar("progress/remaining", progress.remaining, step)
        if progress.eta_s is not None:
            writer.add_scalar("progress/eta_min", progress.eta_s / 60.0, step)
        writer.add_text(
            "cells",
            f"{entry.key}: {entry.status} in {entry.seconds:.1f} s; RMSE "
            f"{metrics['rmse_mm']:.1f} mm [{metrics['rmse_mm_lo']:.1f}, "
            f"{metrics['rmse_mm_hi']:.1f}], dispersion {metrics['dispersion_mm']:.1f} mm, "
            f"failure {metrics['failure_rate']:.1%}, bias {metrics['bias_mm']:.1f} mm",
            step,
        )
        cell = f"{record['sequence']}/{record['filter']}"
        for name in ("rmse_mm", "dispersion_mm"):
            writer.add_scalar(f"{name}/{cell}", float(metrics[name]), int(record["budget"]))
    finally:
        writer.close()


def job_ended(
    store: ResultsStore,
    sweep_dir: Path,
    key: str,
    status: str,
    seconds: float,
    tensorboard: bool,
) -> str:
    """Note that job ``key`` of the sitting in ``sweep_dir`` ended with ``status`` after
    ``seconds``: its ledger entry, the line (returned, and appended to out/progress.log)
    and, with ``tensorboard``, its entry in the sitting's TensorBoard run; all under the
    study folder's lock, so that jobs ending at once on any host count in turn."""
    entry = finished_now(key, status, seconds)
    total = sitting_size(sweep_dir)
    with store.locked():
        progress = note_finished(sweep_dir, entry, total)
        line = progress_line(entry, progress)
        stamp = time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(entry.finished))
        with (store.root / PROGRESS_LOG).open("a") as fh:
            fh.write(f"{stamp} {sweep_dir.name} {line}\n")
        record = store.read(key)
        if tensorboard and record is not None:
            log_finished(
                store.root / "tensorboard" / "sittings" / sweep_dir.name, entry, progress, record
            )
    return line
