"""A tracked run's estimate, as the exports need it, and the run folder's export/.

:func:`write_exports` writes ``export/`` (joints.trc, joints.c3d, motion.bvh,
joints.json) from a :class:`RunMotion`; ``torchhmc-track`` calls it at the end
of every run, and :func:`load_run` rebuilds the :class:`RunMotion` of a run
folder written before (``torchhmc-export RUN_DIR``).

The BVH needs the subject's body (segment lengths and origins, which
``init=ground_truth`` measures on the subject); ``estimates.npz`` keeps them
(``segment_names``, ``segment_lengths``, ``segment_origins``). For a run
folder older than that they are measured again on the estimated joints
(:func:`torchhmc.motion.retarget.subject_from_recording`, exact for a body
whose segments the joints span, as cones22's), and in every case the body is
checked: its forward kinematics of the estimated poses must give the
estimated joints back.
"""

from __future__ import annotations

import json
import logging
import math
import zipfile
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
import yaml

from torchhmc.atomic import (
    MARKER,
    StagedFolder,
    check_writable_parent,
    is_empty_dir,
    is_ours,
    marker_of,
)
from torchhmc.body.model import BodyModel
from torchhmc.body.spec import BodySpec, load_body_spec, parse_body_spec
from torchhmc.errors import InputError
from torchhmc.export.bvh import bvh_layout, write_bvh
from torchhmc.export.c3d import write_c3d
from torchhmc.export.joints_json import write_joints_json
from torchhmc.export.trc import write_trc
from torchhmc.resources import config_file

#: The files of export/, in the order they are written.
log = logging.getLogger(__name__)
EXPORT_FILES = ("joints.trc", "joints.c3d", "motion.bvh", "joints.json")
#: Largest gap, metres, between the estimated joints and the body's kinematics of the poses.
BODY_TOLERANCE_M = 1e-3


@dataclass(frozen=True)
class RunMotion:
    """One run's estimate: the subject's ``spec``, poses (T, D) radians and
    metres, joints (T, J, 3) metres in torchhmc's world (z up) named ``names``,
    the recording's 0-based ``frames`` (T,) and frame rate ``fps``, the run's index."""

    spec: BodySpec
    poses: np.ndarray
    joints: np.ndarray
    names: tuple[str, ...]
    frames: np.ndarray
    fps: float
    run: int = 0


def body_arrays(spec: BodySpec) -> dict[str, np.ndarray]:
    """The subject's body as arrays for estimates.npz: segment names, cone
    lengths (S,) and origins (S, 3), metres."""
    return {
        "segment_names": np.array(spec.segment_names),
        "segment_lengths": np.array([s.cone.length for s in spec.segments], np.float64),
        "segment_origins": np.array([s.origin for s in spec.segments], np.float64),
    }


def write_exports(folder: str | Path, motion: RunMotion) -> list[Path]:
    """Write joints.trc, joints.c3d, motion.bvh and joints.json into ``folder``;
    returns the paths written. Each file is written atomically. A missing value (NaN
    or infinite, a diverged run) is each format's own gap: blank in the TRC, a negative
    residual in the C3D (ezc3d writes a NaN point so), null in the JSON; BVH has no
    gap of its own, so a run with such a pose gets no motion.bvh (a warning says why)."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    names = list(motion.names)
    write_trc(folder / "joints.trc", motion.joints, names, motion.frames, motion.fps)
    write_c3d(folder / "joints.c3d", motion.joints, names, motion.frames, motion.fps)
    written = [folder / "joints.trc", folder / "joints.c3d"]
    bad = np.flatnonzero(~np.isfinite(motion.poses).all(axis=-1))
    if bad.size:
        layout = bvh_layout(motion.spec, names)[0]
        (folder / "motion.bvh").unlink(missing_ok=True)  # not an older run's motion
        log.warning(
            "%s: motion.bvh not written: the estimate has NaN or infinite values in %d "
            "frame(s) (frame %d first) and BVH has no missing-value convention",
            folder,
            bad.size,
            int(bad[0]),
        )
    else:
        layout = write_bvh(folder / "motion.bvh", motion.spec, motion.poses, motion.fps, names)
        written.append(folder / "motion.bvh")
    write_joints_json(
        folder / "joints.json",
        motion.joints,
        names,
        motion.frames,
        motion.fps,
        motion.poses,
        motion.spec.dof_names,
        [d.unit for d in motion.spec.dofs],
        motion.run,
        layout.points,
    )
    return [*written, folder / "joints.json"]


#: The marker kind of a folder torchhmc-export wrote (``--out DIR``).
EXPORT_KIND = "export"


def export_run(run_dir: str | Path, out: str | Path | None, motion: RunMotion) -> list[Path]:
    """Write ``motion``'s exports for ``torchhmc-export``, never over a user's files.

    ``out`` None: ``RUN_DIR/export``. That folder (given or by default) is rewritten in
    place where RUN_DIR is a marked torchhmc-track run folder (its export/ is
    torchhmc's). Anywhere else ``out`` must be
    new, empty, or a folder torchhmc-export wrote before (marked ``export``), which is
    replaced whole (torchhmc.atomic.StagedFolder): a folder holding a user's joints.trc
    is refused. Raises :class:`InputError` (field ``--out``) before writing anything.
    """
    run_dir = Path(run_dir)
    folder = run_dir / "export" if out is None else Path(out)
    if folder.resolve() == (run_dir / "export").resolve() and is_ours(run_dir):
        check_writable_parent(folder, "--out")
        return write_exports(folder, motion)
    if folder.is_dir() and not is_empty_dir(folder):
        kind = (marker_of(folder) or {}).get("kind")
        if kind != EXPORT_KIND:
            what = f"a torchhmc {kind}" if kind else f"files it did not write (no {MARKER} marker)"
            raise InputError(
                folder,
                "--out",
                f"holds {what}, so nothing there is replaced; expected a new or empty folder, "
                "or one torchhmc-export wrote before",
            )
    with StagedFolder(folder, EXPORT_KIND, overwrite=True, field="--out") as staged:
        write_exports(staged.path, motion)
        done = staged.commit()
    return [done / name for name in EXPORT_FILES]


def _base_body(run_dir: Path) -> BodySpec:
    """The body the run was configured with: .hydra/config.yaml's ``body``, else cones22."""
    config = run_dir / ".hydra" / "config.yaml"
    if config.is_file():
        try:
            raw = yaml.safe_load(config.read_text()) or {}
        except yaml.YAMLError as exc:
            mark_ = getattr(exc, "problem_mark", None)
            where = f"line {mark_.line + 1}" if mark_ is not None else None
            problem = getattr(exc, "problem", None) or "syntax error"
            raise InputError(config, where, f"not valid YAML ({problem})") from None
        if isinstance(raw, dict) and isinstance(raw.get("body"), dict):
            return parse_body_spec(raw["body"], f"{config}: body")
    return load_body_spec(config_file("body", "cones22"))


def _subject(base: BodySpec, arrays: Any, joints: np.ndarray, names: tuple[str, ...]) -> BodySpec:
    """The subject's body: stored in estimates.npz, else measured on the joints."""
    if "segment_lengths" in arrays and "segment_origins" in arrays:
        segments = [str(s) for s in arrays["segment_names"]]
        lengths = dict(zip(segments, np.asarray(arrays["segment_lengths"], float), strict=True))
        origins = {
            s: tuple(float(v) for v in o)
            for s, o in zip(segments, np.asarray(arrays["segment_origins"]), strict=True)
        }
        return base.resized(lengths=lengths, origins=origins)
    from torchhmc.motion.retarget import subject_from_recording

    flat = joints.reshape(-1, *joints.shape[-2:]).astype(np.float64)
    try:
        return subject_from_recording(base, {n: flat[:, j] for j, n in enumerate(names)})
    except KeyError:
        return base  # joints that do not span this body's segments: the body as configured


def _fps(run_dir: Path, arrays: Any, fps: float | None) -> float:
    """The recording's frame rate: given, else estimates.npz's, else the sequence's."""
    if fps is not None:
        if not (math.isfinite(fps) and fps > 0):
            raise InputError("torchhmc-export", "--fps", f"got {fps}, expected a number > 0")
        return float(fps)
    if "fps" in arrays:
        stored = float(np.asarray(arrays["fps"]).reshape(-1)[0]) if np.size(arrays["fps"]) else 0
        if not (math.isfinite(stored) and stored > 0):
            raise InputError(
                run_dir / "estimates.npz", "fps", f"got {stored}, expected a number > 0"
            )
        return stored
    metrics = run_dir / "metrics.json"
    sequence = None
    if metrics.is_file():
        try:
            sequence = json.loads(metrics.read_text()).get("sequence")
        except (ValueError, AttributeError):
            sequence = None  # a damaged metrics.json: ask for --fps below
    if sequence and Path(sequence).is_dir():
        from torchhmc.sequence.loader import open_sequence

        return float(open_sequence(sequence).fps)
    raise InputError(
        run_dir / "estimates.npz",
        "fps",
        f"missing, and the run's sequence ({sequence}) is not there to read it from; "
        "expected --fps FRAMES_PER_SECOND",
    )


def load_run(run_dir: str | Path, run: int = 0, fps: float | None = None) -> RunMotion:
    """The :class:`RunMotion` of run ``run`` of a ``torchhmc-track`` run folder.

    fps: the recording's frame rate, for run folders that do not record it.
    Raises :class:`InputError` naming the folder or file and what was expected.
    """
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise InputError(run_dir, None, "no such folder, expected a torchhmc-track run folder")
    path = run_dir / "estimates.npz"
    if not path.is_file():
        raise InputError(
            run_dir, "estimates.npz", "missing, expected a torchhmc-track run folder holding it"
        )
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, zlib.error) as exc:
        message = " ".join(str(exc).split()) or type(exc).__name__
        raise InputError(
            path, None, f"unreadable ({message}), expected a whole NumPy .npz"
        ) from None
    for key in ("joints", "poses", "names", "dof_names", "frames"):
        if key not in arrays:
            raise InputError(path, key, "missing, expected torchhmc-track's estimates")
    joints, poses = np.asarray(arrays["joints"]), np.asarray(arrays["poses"])
    names = tuple(str(n) for n in arrays["names"])
    if joints.ndim != 4 or poses.ndim != 3 or joints.shape[:2] != poses.shape[:2]:
        raise InputError(
            path, "joints", f"shape {joints.shape} with poses {poses.shape}, expected (R, T, J, 3)"
        )
    if not 0 <= run < joints.shape[0]:
        raise InputError(
            "torchhmc-export", "--run", f"got {run}, expected 0..{joints.shape[0] - 1}"
        )
    for key, values in (("joints", joints[run]), ("poses", poses[run])):
        bad = ~np.isfinite(values).reshape(len(values), -1).all(axis=1)
        if bad.any():
            where = np.flatnonzero(bad)
            raise InputError(
                path,
                key,
                f"run {run} has NaN or infinite values in {len(where)} frame(s) (row "
                f"{int(where[0])} first), expected finite estimates to export",
            )
    base = _base_body(run_dir)
    dof_names = tuple(str(n) for n in arrays["dof_names"])
    if dof_names != base.dof_names:
        raise InputError(
            path, "dof_names", f"{list(dof_names)} differ from the body {base.name}'s DOFs"
        )
    spec = _subject(base, arrays, joints, names)
    check = BodyModel.from_spec(spec, dtype=torch.float64)
    unknown = [n for n in names if n not in spec.point_names]
    if unknown:
        raise InputError(path, "names", f"{unknown} are no points of the body {spec.name}")
    index = [spec.point_names.index(n) for n in names]
    points = check.forward(torch.from_numpy(poses[run].astype(np.float64))).points[:, index]
    gap = float(np.abs(points.numpy() - joints[run]).max())
    if gap > BODY_TOLERANCE_M:
        raise InputError(
            path,
            "poses",
            f"the body's kinematics of the poses miss the joints by {gap * 1e3:.1f} mm, "
            f"expected the body the run was tracked with ({spec.source})",
        )
    return RunMotion(
        spec=spec,
        poses=poses[run].astype(np.float64),
        joints=joints[run].astype(np.float64),
        names=names,
        frames=np.asarray(arrays["frames"], np.int64),
        fps=_fps(run_dir, arrays, fps),
        run=run,
    )
