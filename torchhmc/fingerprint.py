"""A short, stable hash of settings: what study records and rendered clips are stamped with;
and the identity of the files a job reads (contents, not paths), which a study record
keeps beside it so that a changed input is never a stale "done before"."""

from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any


def fingerprint(settings: Mapping[str, Any]) -> str:
    """A short hash of everything that decides a job's numbers (canonical JSON)."""
    text = json.dumps(settings, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


#: How much of a large file its identity reads: its size and this many first bytes.
HEAD_BYTES = 1 << 20


def file_identity(path: str | Path) -> str:
    """What a job read from file ``path``, short: its size and the hash of its contents
    (of its first :data:`HEAD_BYTES` for a larger file, a video). Not its time stamp: a
    copy, or a clip rendered again alike, is the same input."""
    path = Path(path)
    digest = hashlib.sha256()
    with path.open("rb") as fh:
        digest.update(fh.read(HEAD_BYTES))
    return f"{path.stat().st_size}:{digest.hexdigest()[:16]}"


def folder_identity(folder: str | Path) -> str:
    """:func:`file_identity` of every file under ``folder`` (a sequence: its calibration,
    videos or frames, masks, ground truth, metadata) by relative path, as one short hash;
    hidden files (torchhmc's marker, locks) are not inputs."""
    folder = Path(folder)
    files = {
        str(p.relative_to(folder)): file_identity(p)
        for p in sorted(folder.rglob("*"))
        if p.is_file() and not any(part.startswith(".") for part in p.relative_to(folder).parts)
    }
    return fingerprint(files)


def input_identities(paths: Mapping[str, str | Path | None]) -> dict[str, dict[str, str]]:
    """name -> {"path", "identity"} of the files and folders a job reads (None: not read;
    a path that is not there is left to the reader, which names it)."""
    out = {}
    for name, path in paths.items():
        if path is None:
            continue
        path = Path(path)
        if path.is_dir():
            out[name] = {"path": str(path), "identity": folder_identity(path)}
        elif path.is_file():
            out[name] = {"path": str(path), "identity": file_identity(path)}
    return out
