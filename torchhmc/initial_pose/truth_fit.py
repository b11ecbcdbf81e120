"""The body model's fit to a sequence's ground truth, computed once per sequence and kept on disk.

The fit (:func:`torchhmc.motion.retarget.retarget` of every ground-truth
frame, for the subject's body) serves twice in a run: the first pose of
``init=ground_truth`` and the search diagnostic's reference pose of every
frame. It takes seconds to tens of seconds (L-BFGS over all frames), so it
is made once and stored beside the sequence:

    SEQUENCE/.torchhmc-cache/truth_fit-<fingerprint>.npz   (poses (F, D) float64)

The fingerprint covers what decides the numbers: the ground truth's arrays
(joints, names, frames), the body's kinematics (DOFs, segments, points,
evaluation joints, neutral pose: not its partitions, which the fit does not
read), the retarget's settings and the code that computes it (the source of
retarget.py and of the kinematics, torch's version). Anything else changed
gives another file name, so a stale fit is never read. A sequence folder that
cannot be written falls back to the user's cache folder (``TORCHHMC_CACHE``,
else ``$XDG_CACHE_HOME/torchhmc``, else ``~/.cache/torchhmc``), and when that
fails too the fit lives only in the :class:`TruthFits` object of the run:
the run never fails for want of a cache.
"""

from __future__ import annotations

import hashlib
import logging
import os
import zipfile
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch

from torchhmc.atomic import atomic_write
from torchhmc.body.spec import BodySpec
from torchhmc.fingerprint import fingerprint
from torchhmc.initial_pose.progress import busy
from torchhmc.sequence.loader import SequenceFolder

log = logging.getLogger("torchhmc")

#: The folder inside a sequence that holds what torchhmc derived from it.
CACHE_FOLDER = ".torchhmc-cache"
#: Raised by hand when the fit's meaning changes in a way the hashed sources do not show.
FIT_VERSION = 1
#: The retarget's settings used for the truth (its defaults, written out so that the
#: fingerprint names them).
SMOOTHNESS = 0.05
ITERATIONS = 600


def user_cache_dir() -> Path:
    """The per-user cache folder: ``TORCHHMC_CACHE``, ``$XDG_CACHE_HOME/torchhmc`` or
    ``~/.cache/torchhmc``."""
    if os.environ.get("TORCHHMC_CACHE"):
        return Path(os.environ["TORCHHMC_CACHE"])
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "torchhmc"


def _code_digest() -> str:
    """A hash of the source files that compute the fit, so that editing them misses the cache."""
    from torchhmc.body import limits, model
    from torchhmc.motion import retarget

    digest = hashlib.sha256()
    for module in (retarget, model, limits):
        try:
            digest.update(Path(str(module.__file__)).read_bytes())
        except OSError:  # no source beside the module (a frozen install): its name alone
            digest.update(module.__name__.encode())
    return digest.hexdigest()[:16]


def fit_fingerprint(seq: SequenceFolder, spec: BodySpec) -> str | None:
    """The fit's fingerprint for ``seq``'s ground truth and the body ``spec``; None without truth.

    The truth is hashed as read (joints, names, frames) rather than as file bytes:
    the same motion rewritten (a new zip timestamp) is the same fit."""
    truth = seq.ground_truth
    if truth is None:
        return None
    joints = np.ascontiguousarray(truth.joints)
    digest = hashlib.sha256(joints.tobytes())
    digest.update(repr((joints.dtype.str, joints.shape, truth.names)).encode())
    digest.update(np.ascontiguousarray(truth.frames).tobytes())
    body = (spec.dofs, spec.segments, spec.points, spec.evaluation_joints, spec.neutral_pose)
    return fingerprint(
        {
            "truth": digest.hexdigest(),
            "body": hashlib.sha256(repr(body).encode()).hexdigest(),
            "smoothness": SMOOTHNESS,
            "iterations": ITERATIONS,
            "code": _code_digest(),
            "torch": torch.__version__,
            "version": FIT_VERSION,
        }
    )


def fit_truth(seq: SequenceFolder, spec: BodySpec) -> np.ndarray:
    """(F, D) float64: ``spec``'s poses fitted to all F frames of ``seq``'s ground truth
    (radians and metres, inside the limits), computed now (no cache involved)."""
    from torchhmc.motion.retarget import retarget

    truth = seq.ground_truth
    if truth is None:
        raise ValueError(f"{seq.path} has no ground truth to fit")
    joints = truth.joints.astype(np.float64)
    fit = retarget(
        spec, joints, truth.names, smoothness=SMOOTHNESS, iterations=ITERATIONS, subject=spec
    )
    return np.ascontiguousarray(fit.poses, dtype=np.float64)


class TruthFits:
    """The truth fits of one run (or one study worker): looked up on disk, computed
    when missing, kept here so that a run asks the disk once per body.

    ``places``: where fits are read and written, in order (default: the
    sequence's ``.torchhmc-cache/``, then :func:`user_cache_dir`). ``progress``:
    show an elapsed-time line while a fit runs (on a terminal). ``deferred``: a
    fit made is written only by :meth:`store` (a tracker being built stores
    nothing until it tracks, so that a run refused while it is built leaves the
    sequence folder as it was).
    """

    def __init__(
        self, places: Sequence[Path] | None = None, progress: bool = True, deferred: bool = False
    ) -> None:
        self.places = None if places is None else tuple(Path(p) for p in places)
        self.progress = progress
        self.deferred = deferred
        self._held: dict[str, np.ndarray] = {}
        self._unstored: dict[str, tuple[tuple[Path, ...], np.ndarray]] = {}
        #: How many fits this object computed (not read): what the tests look at.
        self.computed = 0

    def _places(self, seq: SequenceFolder) -> tuple[Path, ...]:
        if self.places is not None:
            return self.places
        return (seq.path / CACHE_FOLDER, user_cache_dir())

    def poses(self, seq: SequenceFolder, spec: BodySpec) -> np.ndarray | None:
        """(F, D) float64 the fit of ``seq``'s ground truth for ``spec``, one row per
        truth frame (video frame f is row f); None without ground truth. A copy: the
        caller may change it."""
        key = fit_fingerprint(seq, spec)
        if key is None:
            return None
        if key in self._held:
            return self._held[key].copy()
        frames, dofs = len(seq.ground_truth.joints), len(spec.dofs)  # type: ignore[union-attr]
        places = self._places(seq)
        for place in places:
            poses = _read(place / _file_name(key), key, (frames, dofs))
            if poses is not None:
                self._held[key] = poses
                return poses.copy()
        with busy(
            f"truth fit: fitting the body to the {frames} ground-truth frames of {seq.path.name} "
            f"(once; kept in {places[0]})",
            self.progress,
        ):
            poses = fit_truth(seq, spec)
        self.computed += 1
        self._held[key] = poses
        self._unstored[key] = (places, poses)
        if not self.deferred:
            self.store()
        return poses.copy()

    def store(self) -> None:
        """Write the fits made and not yet written, each to the first of its places
        that takes it (nothing to do for fits read from disk)."""
        for key, (places, poses) in list(self._unstored.items()):
            for place in places:
                if _write(place / _file_name(key), key, poses):
                    break
            else:
                log.info("truth fit: no writable cache (%s), kept for this run only", places)
            del self._unstored[key]


def _file_name(key: str) -> str:
    return f"truth_fit-{key}.npz"


def _read(path: Path, key: str, shape: tuple[int, int]) -> np.ndarray | None:
    """The poses stored at ``path`` when they are this fit's and whole, else None (a
    damaged or foreign file is ignored: it is computed again and overwritten)."""
    if not path.is_file():
        return None
    try:
        with np.load(path, allow_pickle=False) as data:
            poses = np.asarray(data["poses"])
            stored = str(data["fingerprint"])
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as exc:
        log.warning("truth fit: %s unreadable (%s), fitting again", path, exc)
        return None
    if stored != key or poses.shape != shape or poses.dtype != np.float64:
        log.warning("truth fit: %s does not hold this fit, fitting again", path)
        return None
    if not np.isfinite(poses).all():
        log.warning("truth fit: %s holds non-finite poses, fitting again", path)
        return None
    return poses


def _write(path: Path, key: str, poses: np.ndarray) -> bool:
    """Store ``poses`` at ``path`` atomically (a reader never sees half a file; two
    runs writing at once leave one whole file); False where the place is not writable."""

    def write(tmp: Path) -> None:
        with tmp.open("wb") as handle:
            np.savez(handle, poses=poses, fingerprint=np.array(key))

    try:
        atomic_write(path, write)
    except OSError as exc:
        log.debug("truth fit: cannot write %s (%s)", path, exc)
        return False
    return True
