"""Write files and folders so that a failure never leaves a half-written one in place of a good one.

Files: :func:`atomic_write` writes beside the target and renames over it.

Folders (a sequence, a track run, a drawing, a study): one policy for every app.

- A folder torchhmc makes holds a marker file, :data:`MARKER`, saying which
  kind of output it is. torchhmc deletes or replaces only marked folders:
  anything unmarked is the user's, whatever its name.
- :class:`StagedFolder` builds an output in a temporary sibling
  ``OUT.partial/`` (marked) and renames it to ``OUT`` when complete, so
  ``OUT`` is either the old output or the whole new one, never a mix.
- An existing non-empty ``OUT`` is refused unless ``overwrite``; with it, a
  marked ``OUT`` is replaced whole, an unmarked one is still refused.
- One writer per ``OUT``: a :class:`StagedFolder` holds a lock (``.OUT.partial.lock``
  beside it, the ``filelock`` library) from before it touches ``OUT.partial``
  until it is committed or given up; a second process asking for the same
  ``OUT`` is refused, naming the holder (its pid, host and start time, from
  the ``.partial``'s marker).
"""

from __future__ import annotations

import json
import os
import shutil
import socket
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from filelock import FileLock, Timeout

from torchhmc.errors import InputError

#: The file that marks a folder as made by torchhmc (JSON: kind, state).
MARKER = ".torchhmc"
#: Suffixes of the siblings a staged folder uses while it is being written and swapped.
PARTIAL, OLD = ".partial", ".old"


def atomic_write(path: str | Path, write: Callable[[Path], None]) -> Path:
    """Run ``write(tmp)`` on a temporary file beside ``path``, then rename it over ``path``.

    On any error ``path`` is left as it was and the temporary file is removed.
    The temporary file keeps ``path``'s suffix, for writers that choose the
    format by extension (OpenCV).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=path.suffix)
    os.close(fd)
    try:
        write(Path(tmp))
        os.chmod(tmp, 0o644)  # mkstemp makes 0600; outputs are for sharing
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path


def marker_of(folder: Path) -> dict[str, Any] | None:
    """The marker record of ``folder`` ({"kind": ..., "state": ...}), or None when unmarked."""
    path = folder / MARKER
    if not path.is_file():
        return None
    try:
        record = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return None
    return record if isinstance(record, dict) and "kind" in record else None


def is_ours(folder: Path) -> bool:
    """``folder`` is a directory torchhmc made (it holds a valid marker)."""
    return folder.is_dir() and marker_of(folder) is not None


def mark(
    folder: Path, kind: str, state: str = "complete", holder: dict[str, Any] | None = None
) -> None:
    """Mark ``folder`` as torchhmc's own output of ``kind`` (sequence, track, draw, study);
    ``holder``: who is writing it (an unfinished folder: pid, host, since)."""
    record: dict[str, Any] = {
        "kind": kind,
        "state": state,
        "note": "made by torchhmc; it may replace this folder",
    }
    if holder is not None:
        record["holder"] = holder
    atomic_write(folder / MARKER, lambda tmp: tmp.write_text(json.dumps(record) + "\n"))


def is_empty_dir(folder: Path) -> bool:
    return folder.is_dir() and not any(folder.iterdir())


#: The longest file name most file systems take (bytes), where the folder does not say.
NAME_MAX = 255
#: What a staged folder or an atomic write adds to a name: ``.partial``, or the
#: ``.NAME.XXXXXXXX.ext`` of a temporary file beside it.
NAME_SLACK = 24


def check_name(name: str, source: str | Path, field: str, what: str = "a name") -> str:
    """Refuse ``name`` (a user's string that becomes one file or folder name inside a
    folder torchhmc writes) unless it stays there: no ``/`` or ``\\``, not ``.`` or
    ``..``, no NUL, and short enough for torchhmc's own suffixes."""
    problem = None
    if not name or name.strip() != name:
        problem = "is empty or starts or ends with a space"
    elif any(c in name for c in "/\\\0") or name in (".", ".."):
        problem = "would leave its folder (a path separator, '.' or '..')"
    elif len(os.fsencode(name)) > NAME_MAX - NAME_SLACK:
        problem = f"is {len(os.fsencode(name))} bytes long"
    if problem is not None:
        raise InputError(
            source,
            field,
            f"{name!r} {problem}, expected {what}: one file name of at most "
            f"{NAME_MAX - NAME_SLACK} bytes, without path separators or '..'",
        )
    return name


def remove_inside(folder: Path, root: Path) -> None:
    """Remove ``folder`` (what a killed attempt left) only where it lies inside ``root``,
    a folder torchhmc marked: nothing outside a marked folder is ever deleted."""
    if not is_ours(root):
        raise InputError(root, None, f"has no {MARKER} marker, so nothing in it is removed")
    inside = folder.resolve(), root.resolve()
    if inside[0] == inside[1] or not inside[0].is_relative_to(inside[1]):
        raise InputError(folder, None, f"lies outside {root}, so it is not removed")
    if folder.is_dir() and not folder.is_symlink():
        shutil.rmtree(folder)
    elif folder.exists() or folder.is_symlink():
        folder.unlink()


def check_writable_parent(folder: Path, field: str = "out") -> None:
    """Refuse ``folder`` when it, or the nearest existing folder above it, cannot be written,
    or when its name is too long for the ``.partial`` sibling it is staged in."""
    if folder.exists() and not folder.is_dir():
        raise InputError(folder, field, "is a file, expected a folder (new or empty)")
    size = len(os.fsencode(folder.name))
    if size + NAME_SLACK > NAME_MAX:
        raise InputError(
            str(folder)[:60] + "...",
            field,
            f"its last name is {size} bytes long, expected at most {NAME_MAX - NAME_SLACK} "
            "(the file system takes 255, and torchhmc adds .partial)",
        )
    parent = folder.parent
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        raise InputError(folder, field, f"{parent} is a file, expected a folder above it")
    try:  # the real test (root passes os.access on a read-only mount)
        fd, probe = tempfile.mkstemp(dir=parent, prefix=".torchhmc-probe.")
    except OSError as exc:
        raise InputError(
            folder, field, f"{parent} cannot be written ({exc.strerror}), expected a writable place"
        ) from None
    os.close(fd)
    os.unlink(probe)


def _clear_ours(path: Path, out: Path, field: str) -> None:
    """Remove a staging sibling left by an earlier run, if and only if torchhmc marked it."""
    if not path.exists() and not path.is_symlink():
        return
    if path.is_dir() and not path.is_symlink() and is_ours(path):
        shutil.rmtree(path)
        return
    raise InputError(
        out,
        field,
        f"{path.name} beside it is not torchhmc's (no {MARKER} marker), so it is left alone; "
        "move it away or choose another out=",
    )


class StagedFolder:
    """An output folder built in ``out.partial/`` and renamed into place by :meth:`commit`.

    Construction checks everything before any work: ``out`` is new, empty, or
    (with ``overwrite``) a marked torchhmc output; the place is writable; the
    staging siblings are free or torchhmc's own. ``path`` is the folder to
    write into. Leaving without :meth:`commit` keeps ``out`` as it was and
    leaves ``out.partial`` (marked unfinished) for inspection; the next run
    with the same ``out`` removes it.
    """

    def __init__(
        self,
        out: str | Path,
        kind: str,
        overwrite: bool,
        field: str = "out",
        error: type[InputError] = InputError,
    ) -> None:
        self.out, self.kind = Path(out), kind
        self.check(self.out, overwrite, field, error, kind)
        self.partial = self.out.with_name(self.out.name + PARTIAL)
        self.old = self.out.with_name(self.out.name + OLD)
        self.committed = False
        self._lock = _writer_lock(self.out, self.partial, field, error)
        try:
            # again under the lock: a writer that committed between the check and the
            # lock made out non-empty
            self.check(self.out, overwrite, field, error, kind)
            try:
                _clear_ours(self.partial, self.out, field)
                _clear_ours(self.old, self.out, field)
            except InputError as exc:
                raise error(exc.source, exc.field, exc.problem) from None
            self.partial.mkdir(parents=True)
            holder = {
                "pid": os.getpid(),
                "host": socket.gethostname(),
                "since": time.strftime("%Y-%m-%d %H:%M:%S %Z"),
            }
            mark(self.partial, kind, state="unfinished", holder=holder)
        except BaseException:
            self._lock.release()
            raise
        self.path = self.partial

    @staticmethod
    def check(
        out: Path,
        overwrite: bool,
        field: str = "out",
        error: type[InputError] = InputError,
        kind: str | None = None,
    ) -> None:
        """The checks of the constructor, with nothing made: refuse ``out`` (as ``error``)
        where the policy would (for apps that check before long work). ``kind``: what
        may be replaced (a track run never replaces a sequence)."""
        try:
            if out.is_symlink():  # replaced whole, it would be the link, not its folder
                raise InputError(
                    out,
                    field,
                    f"is a symbolic link (to {os.readlink(out)}), expected a folder: give the "
                    "folder itself, or a new name",
                )
            check_writable_parent(out, field)
            if out.exists() and not is_empty_dir(out):
                if not overwrite:
                    raise InputError(
                        out,
                        field,
                        "exists and is not empty; pass overwrite=true to replace it, "
                        "or choose another out=",
                    )
                if not is_ours(out):
                    raise InputError(
                        out,
                        field,
                        f"exists and was not made by torchhmc (no {MARKER} marker), so "
                        "overwrite=true does not delete it; choose another out=",
                    )
                held = (marker_of(out) or {}).get("kind")
                if kind is not None and held != kind:
                    raise InputError(
                        out,
                        field,
                        f"holds a torchhmc {held}, not a {kind}: overwrite=true replaces "
                        f"only a {kind}; choose another out=",
                    )
            for sibling in (out.with_name(out.name + PARTIAL), out.with_name(out.name + OLD)):
                if (sibling.exists() or sibling.is_symlink()) and not (
                    sibling.is_dir() and not sibling.is_symlink() and is_ours(sibling)
                ):
                    _clear_ours(sibling, out, field)  # raises: it is the user's
        except InputError as exc:
            raise error(exc.source, exc.field, exc.problem) from None

    def discard(self) -> None:
        """Remove the staged folder (ours) without touching ``out``: a user mistake found
        after staging leaves nothing behind."""
        if not self.committed and is_ours(self.partial):
            shutil.rmtree(self.partial)
        self.release()

    def release(self) -> None:
        """Let another process write ``out`` (after :meth:`commit` or :meth:`discard`)."""
        self._lock.release()

    def __enter__(self) -> StagedFolder:
        return self

    def __exit__(self, kind: type[BaseException] | None, *rest: object) -> None:
        # a user's mistake or an interruption (Ctrl-C, SIGTERM): nothing to inspect;
        # anything else (a crash) keeps the unfinished folder, marked, for a look and for
        # the next run to clear
        if kind is not None and issubclass(kind, InputError | KeyboardInterrupt):
            self.discard()
        self.release()

    def commit(self) -> Path:
        """Mark the staged folder complete and swap it in for ``out`` (the old one is removed)."""
        mark(self.partial, self.kind, state="complete")
        if self.out.exists():
            # out was checked to be empty or ours; it goes aside whole, then away
            self.out.rename(self.old)
            self.partial.rename(self.out)
            shutil.rmtree(self.old)
        else:
            self.partial.rename(self.out)
        self.committed = True
        self.path = self.out
        self.release()
        return self.out


def _writer_lock(out: Path, partial: Path, field: str, error: type[InputError]) -> FileLock:
    """The lock of ``out``'s one writer (``.OUT.partial.lock`` beside it), taken now; refused in one
    line naming the holder (from ``partial``'s marker) when another process holds it."""
    lock = FileLock(out.with_name(f".{out.name}{PARTIAL}.lock"), timeout=0)
    try:
        lock.acquire()
    except Timeout:
        holder = (marker_of(partial) or {}).get("holder") or {}
        who = (
            f"pid {holder.get('pid')} on {holder.get('host')} since {holder.get('since')}"
            if holder
            else "starting up"
        )
        raise error(
            out,
            field,
            f"another torchhmc process is writing it ({who}, into {partial.name}); "
            "wait for it to end, or choose another out=",
        ) from None
    except OSError as exc:
        raise error(out, field, f"cannot take its lock ({exc.strerror})") from None
    return lock


def claim_folder(
    out: str | Path,
    kind: str,
    allowed: tuple[str, ...] = (),
    field: str = "out",
    check_only: bool = False,
) -> Path:
    """Use ``out`` in place as a resumable output of ``kind`` (the study): new, empty, or
    already marked as this kind; anything else is refused. ``allowed``: entries that
    may be there unmarked (what the launcher made for this very run, e.g. Hydra's ``hydra/``).
    ``check_only``: refuse as claiming would, but make and mark nothing (an app that has
    more to check before it may claim the folder)."""
    out = Path(out)
    check_writable_parent(out, field)
    record = marker_of(out) if out.is_dir() else None
    if record is not None:
        if record.get("kind") != kind:
            raise InputError(
                out, field, f"holds a torchhmc {record.get('kind')}, expected a {kind} folder"
            )
        return out
    stray = (
        [
            p.name
            for p in out.iterdir()
            if p.name not in allowed
            and not p.name.startswith(f".{MARKER}.")  # a marker being written
        ]
        if out.is_dir()
        else []
    )
    if out.exists() and (stray or not out.is_dir()):
        raise InputError(
            out,
            field,
            f"exists, is not empty and is not a torchhmc {kind} folder (no {MARKER} marker); "
            "choose a new or empty folder",
        )
    if not check_only:
        out.mkdir(parents=True, exist_ok=True)
        mark(out, kind)
    return out
