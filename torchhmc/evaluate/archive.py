"""A study's records, kept small enough to live under version control.

A long grid (``study=full``: 390 jobs, hours of job time) outlives one sitting
of the machine that runs it. Its records are what the report and the paired
statistics read, so an archive of them lets later sittings carry on and anyone
remake the report without tracking again. A job's full record is its JSON and
an .npz whose bulk is the estimates (R, T, J, 3) and the ESS (T, R, S); the
report (torchhmc.evaluate.report), the claims and the paired differences read
neither: they read the JSON's metrics and the bootstrap draws. The archive
keeps each job's JSON as it is and its .npz without :data:`DROPPED` (the
search diagnostic's raw scores too), 50-90 kB a job against 0.3-3 MB.

An archive folder is itself a study folder (marked as one, with ``records/``):
``torchhmc-report`` reads it, and a copy of it is a study folder the study resumes
in, its finished jobs skipped by their fingerprints (ResultsStore.is_done).
What an archived record cannot do is have its statistics recomputed from its
estimates (torchhmc.evaluate.cell.upgrade_statistics): such a job is redone.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from torchhmc.atomic import atomic_write, claim_folder
from torchhmc.errors import InputError
from torchhmc.evaluate.records import ResultsStore

#: The arrays an archived record leaves out, the bulk of a record, read by nothing that
#: makes the report or the claims: the estimates (R, T, J, 3) m, the ESS (T, R, S), and
#: the search diagnostic's raw scores truth_log_l (T,) or (K, T) and estimate_log_l (R, T)
#: (its figures are in the record's JSON).
DROPPED = ("estimates", "ess", "truth_log_l", "estimate_log_l")


@dataclass(frozen=True)
class ArchiveCount:
    """What one :func:`archive_study` call did, in jobs."""

    added: int
    already: int


def archive_study(study: str | Path, archive: str | Path) -> ArchiveCount:
    """Copy every finished record of results folder ``study`` into ``archive``'s records/.

    A job already archived with the same fingerprint is left as it is; one archived with
    another fingerprint is refused (one line naming the file) before anything is written,
    so an archive never mixes settings or loses a job. Each file is written by rename
    (the .npz before the .json, as the study itself writes them).
    """
    source = ResultsStore(study)
    jobs = source.jobs_with_draws()  # checks every record is whole before any is copied
    # a new or empty folder, or an archive made before: never a folder of the user's
    target = ResultsStore(claim_folder(archive, "study", field="archive", check_only=True))
    todo = []
    for record, _ in jobs:
        kept = target.read(str(record["key"]))
        if kept is None:
            todo.append(record)
        elif kept.get("fingerprint") != record.get("fingerprint"):
            raise InputError(
                target.record_path(str(record["key"])),
                "fingerprint",
                f"archived with other settings ({kept.get('fingerprint')} there, "
                f"{record.get('fingerprint')} in {source.records_dir}); archive into another "
                "folder, or delete the archived record first",
            )
    claim_folder(archive, "study", field="archive")
    target.records_dir.mkdir(parents=True, exist_ok=True)
    for record in todo:
        key = str(record["key"])
        with np.load(source.records_dir / f"{key}.npz", allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files if k not in DROPPED}

        def write_npz(tmp: Path, arrays: dict[str, np.ndarray] = arrays) -> None:
            with tmp.open("wb") as fh:
                np.savez_compressed(fh, **arrays)

        atomic_write(target.records_dir / f"{key}.npz", write_npz)
        # the JSON as the study wrote it, byte for byte (its fingerprint and settings)
        text = source.record_path(key).read_text()
        atomic_write(target.record_path(key), lambda tmp, text=text: tmp.write_text(text))
    return ArchiveCount(added=len(todo), already=len(jobs) - len(todo))
