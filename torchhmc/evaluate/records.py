"""The study's results folder: one record per job, written atomically, and the aggregate table.

Layout of RESULTS_DIR::

    records/SEQUENCE__FILTER__bBUDGET.json   one job: its settings, fingerprint, metrics, timing
    records/SEQUENCE__FILTER__bBUDGET.npz    its arrays: estimates, per joint / frame / run figures,
                                             draws_CRITERION: the bootstrap draws (B,) of each
                                             criterion (paired across jobs: evaluate/paired.py)
    results.csv, results.json                 one row per job, made from the records

A job's .npz is written before its .json, and each by rename, so a record
that exists is whole: a study killed at any point and started again redoes
only the jobs without one. A job runs under its claim (:meth:`ResultsStore.job_claim`:
an exclusive lock on ``.claims/KEY.claim``, which the kernel, or an NFS server,
drops when the process dies however it dies), so two launches of one study, on
one host or several sharing the folder, never track a job twice at once. A
record holds the fingerprint of the settings that made it; a job whose
settings changed is refused rather than mixed into the table or silently
overwritten.
"""

from __future__ import annotations

import csv
import fcntl
import io
import json
import os
import socket
import subprocess
import time
import zipfile
import zlib
from collections.abc import Callable, Iterable, Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from torchhmc.atomic import atomic_write
from torchhmc.errors import InputError

# The columns every results.csv has, first, in this order (docs/study.md).
KEY_COLUMNS = ("sequence", "filter", "budget", "runs", "frames", "particles")
METRIC_COLUMNS = (
    "rmse_mm",
    "mpjpe_mm",
    "pck",
    "dispersion_mm",
    "failure_rate",
    "lost_runs",
    "bias_mm",
)
#: The search diagnostic (torchhmc.pipeline.search), NaN in records made before it.
SEARCH_COLUMNS = ("cue_fault_share", "search_gap_nats")
TAIL_COLUMNS = ("fps", "seconds", "seed", "label", "device", "code_version", "fingerprint")


#: criterion -> (sequence, budget, filter) -> a job's bootstrap draws (B,)
StudyDraws = dict[str, dict[tuple[str, int, str], np.ndarray]]


def paired_draws(jobs: Iterable[tuple[Mapping[str, Any], Mapping[str, np.ndarray]]]) -> StudyDraws:
    """The draws of the jobs that pair: criterion -> (sequence, budget, filter) -> (B,).

    A (sequence, budget) cell counts when every job in it has draws and they share the
    seed, run count, renderings, clip settings and bootstrap count (hence the resampled
    run indices, torchhmc.evaluate.metrics.bootstrap_weights, and run r's rendering);
    records made before the draws were kept, or a cell mixing settings, are left out.
    ``jobs``: (record, draws) pairs, from one results folder or several
    (:meth:`ResultsStore.jobs_with_draws`); a filter name must be unique per cell.
    """
    cells: dict[tuple[str, int], list[tuple[Mapping[str, Any], Mapping[str, np.ndarray]]]] = {}
    for record, found in jobs:
        cells.setdefault((str(record["sequence"]), int(record["budget"])), []).append(
            (record, found)
        )
    out: StudyDraws = {}
    for (sequence, budget), cell in cells.items():
        pairing = {
            (
                r.get("seed"),
                r.get("runs"),
                r.get("renderings"),
                json.dumps((r.get("settings") or {}).get("sequence"), sort_keys=True),
                tuple(sorted((k, v.shape) for k, v in d.items())),
            )
            for r, d in cell
        }
        if len(pairing) != 1 or not cell[0][1]:
            continue
        names = [str(r["filter"]) for r, _ in cell]
        if len(set(names)) != len(names):
            raise ValueError(f"two jobs of one filter in cell {sequence!r} at budget {budget}")
        for record, found in cell:
            for criterion, values in found.items():
                key = (sequence, budget, str(record["filter"]))
                out.setdefault(criterion, {})[key] = np.asarray(values, np.float64)
    return out


def job_key(sequence: str, filter_name: str, budget: int) -> str:
    """The record's name: ``SEQUENCE__FILTER__bBUDGET``."""
    return f"{sequence}__{filter_name}__b{budget}"


def code_version() -> str:
    """The package version and, in a git checkout, the commit (``+dirty`` with local changes)."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        base = version("torchhmc")
    except PackageNotFoundError:
        base = "unknown"
    root = Path(__file__).resolve().parents[2]
    try:
        commit = subprocess.run(
            ["git", "-C", str(root), "describe", "--always", "--dirty"],
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return base
    return f"{base}+{commit}" if commit else base


#: The jobs' claims, beside records/ in the study folder (one lock file per job).
CLAIMS_DIR = ".claims"


class ResultsStore:
    """The records and the table of one results folder."""

    def __init__(self, root: str | Path):
        self.root = Path(root)
        self.records_dir = self.root / "records"

    def record_path(self, key: str) -> Path:
        return self.records_dir / f"{key}.json"

    def read(self, key: str) -> dict[str, Any] | None:
        """The record of job ``key``, or None when it has not finished."""
        path = self.record_path(key)
        if not path.is_file():
            return None
        try:
            return json.loads(path.read_text())
        except json.JSONDecodeError as exc:
            raise InputError(path, None, f"not a valid record ({exc}); delete it to redo") from None

    def is_done(
        self,
        key: str,
        print_: str,
        settings: Mapping[str, Any] | None = None,
        inputs: Mapping[str, Mapping[str, str]] | None = None,
    ) -> bool:
        """Whether job ``key`` already has a record made with fingerprint ``print_``.

        A record made with other settings is an error: mixing them in one table
        would compare unlike jobs, and replacing it would lose a finished job.
        With ``settings`` (those ``print_`` was made from) the message names the
        settings that changed. ``inputs`` (torchhmc.fingerprint.input_identities:
        the contents of the files the job reads) must match the record's too: a
        changed init file, calibration or video is refused the same way. A record
        made before inputs were kept has none to compare.
        """
        record = self.read(key)
        if record is None:
            return False
        if record.get("fingerprint") != print_:
            changed = ""
            if settings is not None and isinstance(record.get("settings"), Mapping):
                before = json.loads(json.dumps(record["settings"], default=str))
                now = json.loads(json.dumps(settings, default=str))
                keys = sorted(k for k in set(before) | set(now) if before.get(k) != now.get(k))
                changed = f"; changed: {', '.join(keys)}" if keys else ""
            raise InputError(
                self.record_path(key),
                "fingerprint",
                f"this job was run with other settings ({record.get('fingerprint')} there, "
                f"{print_} now{changed}); use another out=, or delete the record to redo it",
            )
        kept = record.get("inputs")
        if inputs is not None and isinstance(kept, Mapping):
            changed_inputs = sorted(
                name
                for name in set(kept) | set(inputs)
                if (kept.get(name) or {}).get("identity")
                != (inputs.get(name) or {}).get("identity")
            )
            if changed_inputs:
                name = changed_inputs[0]
                path = (inputs.get(name) or kept.get(name) or {}).get("path")
                raise InputError(
                    self.record_path(key),
                    "inputs",
                    f"{', '.join(changed_inputs)} changed on disk since this job ran ({name}: "
                    f"{path}); use another out=, or delete the record to redo it",
                )
        return True

    @contextmanager
    def job_claim(self, key: str, waiting: Callable[[str], None] | None = None) -> Iterator[None]:
        """Hold job ``key``'s claim while the body runs: an exclusive ``flock`` on
        ``.claims/KEY.claim`` (a POSIX lock on NFS: it holds across hosts sharing the
        folder). Another process holding it (the same job launched twice: a study
        started again while a cluster still runs the first launch's jobs) is waited
        for, ``waiting(who)`` told who holds it (the pid, host and time it wrote into
        the file); the body then finds that job's record and skips it. A holder that
        dies, even by SIGKILL, drops the lock with its process, so a killed job
        leaves nothing to clean: its claim is free and it has no record."""
        claims = self.root / CLAIMS_DIR  # not records/: a job refused under its claim
        claims.mkdir(parents=True, exist_ok=True)  # leaves no records folder
        path = claims / f"{key}.claim"
        with path.open("a+") as fh:
            try:
                fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                fh.seek(0)
                if waiting is not None:
                    waiting(fh.read().strip() or "another process")
                fcntl.flock(fh, fcntl.LOCK_EX)
            try:
                fh.truncate(0)
                fh.write(
                    f"pid {os.getpid()} on {socket.gethostname()} since "
                    f"{time.strftime('%Y-%m-%d %H:%M:%S %Z')}\n"
                )
                fh.flush()
                yield
            finally:
                fcntl.flock(fh, fcntl.LOCK_UN)

    @contextmanager
    def locked(self) -> Iterator[None]:
        """The study folder's lock (``.results.lock``): the table and the sittings'
        progress ledgers (progress.py) are written under it."""
        self.root.mkdir(parents=True, exist_ok=True)
        with _locked(self.root / ".results.lock"):
            yield

    def write(self, record: Mapping[str, Any], arrays: Mapping[str, np.ndarray]) -> Path:
        """Write one job's arrays, then its record (the record marks the job done)."""
        key = str(record["key"])

        def write_npz(tmp: Path) -> None:
            with tmp.open("wb") as fh:
                np.savez_compressed(fh, **arrays)

        atomic_write(self.records_dir / f"{key}.npz", write_npz)
        text = json.dumps(record, indent=2, sort_keys=True, default=_json_default)
        return atomic_write(self.record_path(key), lambda tmp: tmp.write_text(text + "\n"))

    def records(self) -> Iterator[dict[str, Any]]:
        """Every finished record, sorted by sequence, filter and budget; a record that is
        not whole (not JSON, a key or metric missing, its .npz gone) is refused, named."""
        if not self.records_dir.is_dir():
            return iter(())
        found = []
        for path in self.records_dir.glob("*.json"):
            if path.name.startswith("."):
                continue  # a temporary file a killed job left behind
            try:
                record = json.loads(path.read_text())
            except (json.JSONDecodeError, UnicodeDecodeError) as exc:
                raise InputError(
                    path, None, f"not a valid record ({exc}); delete it to redo"
                ) from None
            found.append(_checked(path, record))
        return iter(sorted(found, key=lambda r: (r["sequence"], r["filter"], int(r["budget"]))))

    def rows(self) -> list[dict[str, Any]]:
        """One table row per record: the key columns, every metric with its interval, timing."""
        rows = []
        for record in self.records():
            row = {c: record[c] for c in KEY_COLUMNS}
            for name in METRIC_COLUMNS:
                for suffix in ("", "_lo", "_hi"):
                    row[name + suffix] = record["metrics"][name + suffix]
            search = record.get("search") or {}
            row.update({c: search.get(c, float("nan")) for c in SEARCH_COLUMNS})
            row.update({c: record[c] for c in TAIL_COLUMNS})
            rows.append(row)
        return rows

    def jobs_with_draws(self) -> list[tuple[dict[str, Any], dict[str, np.ndarray]]]:
        """Every record with its bootstrap draws (criterion -> (B,); empty for records made
        before the draws were kept)."""
        jobs = []
        for record in self.records():
            path = self.records_dir / f"{record['key']}.npz"
            try:
                with np.load(path) as data:
                    found = {
                        k[len("draws_") :]: data[k] for k in data.files if k.startswith("draws_")
                    }
            except (OSError, ValueError, EOFError, zipfile.BadZipFile, zlib.error) as exc:
                message = " ".join(str(exc).split()) or type(exc).__name__
                raise InputError(
                    path, None, f"unreadable ({message}); delete it and its .json to redo the job"
                ) from None
            jobs.append((record, found))
        return jobs

    def draws(self) -> StudyDraws:
        """criterion -> (sequence, budget, filter) -> that job's bootstrap draws (B,):
        :func:`paired_draws` of this folder's jobs."""
        return paired_draws(self.jobs_with_draws())

    def aggregate(self) -> list[dict[str, Any]]:
        """Rewrite results.csv and results.json from the records, under a lock so that
        jobs finishing at once (joblib, a cluster's shared disk) leave a whole table."""
        with self.locked():
            rows = self.rows()
            columns = (
                list(rows[0])
                if rows
                else list(KEY_COLUMNS + METRIC_COLUMNS + SEARCH_COLUMNS + TAIL_COLUMNS)
            )
            buffer = io.StringIO()
            writer = csv.DictWriter(buffer, fieldnames=columns, lineterminator="\n")
            writer.writeheader()
            writer.writerows(rows)
            atomic_write(self.root / "results.csv", lambda tmp: tmp.write_text(buffer.getvalue()))
            text = json.dumps(rows, indent=2, default=_json_default)
            atomic_write(self.root / "results.json", lambda tmp: tmp.write_text(text + "\n"))
        return rows


#: What every record holds at its top level (the table's columns and its file's name).
RECORD_KEYS = ("key", "metrics", *KEY_COLUMNS, *TAIL_COLUMNS)


def _checked(path: Path, record: Any) -> dict[str, Any]:
    """``record`` (read from ``path``) when it holds what the table reads, else InputError."""
    if not isinstance(record, dict):
        raise InputError(path, None, "not a record (a JSON object); delete it to redo the job")
    missing = [k for k in RECORD_KEYS if k not in record]
    metrics = record.get("metrics")
    if not missing and isinstance(metrics, dict):
        missing = [
            f"metrics.{m}{s}"
            for m in METRIC_COLUMNS
            for s in ("", "_lo", "_hi")
            if f"{m}{s}" not in metrics
        ]
    elif not missing:
        missing = ["metrics"]
    if missing:
        raise InputError(
            path, missing[0], "missing, expected a whole record; delete it to redo the job"
        )
    if not isinstance(record["budget"], int) or record["key"] != path.stem:
        raise InputError(
            path,
            "key",
            f"{record['key']!r} with budget {record['budget']!r}, expected "
            f"{path.stem!r} (the file's name) and an integer budget",
        )
    return record


@contextmanager
def _locked(path: Path) -> Iterator[None]:
    with path.open("a") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def _json_default(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")
