"""joints.json: the estimate as plain JSON, for scripts in any language.

{"format": "torchhmc-joints", "version": 1,
 "units": "m", "axes": "torchhmc world: z up, x and y horizontal",
 "fps": 25.0, "run": 0,
 "names": [J joint names], "frames": [T 0-based frame indices of the recording],
 "time_s": [T seconds from the recording's first frame],
 "joints": [T x J x [x, y, z]] metres,
 "dof_names": [D], "dof_units": [D: "rad" or "m"], "poses": [T x D],
 "bvh_points": {joint name: the BVH joint or End Site that carries it}}

A value the estimate lacks (NaN or infinite) is ``null``: the file is always valid JSON.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from torchhmc.atomic import atomic_write

FORMAT = "torchhmc-joints"
VERSION = 1


def _values(array: np.ndarray, decimals: int) -> list:
    """``array`` rounded to ``decimals`` as nested lists, non-finite values as None (null)."""
    array = np.asarray(array, np.float64)
    return np.where(np.isfinite(array), np.round(array, decimals), None).tolist()


def write_joints_json(
    path: str | Path,
    joints: np.ndarray,
    names: Sequence[str],
    frames: np.ndarray,
    fps: float,
    poses: np.ndarray,
    dof_names: Sequence[str],
    dof_units: Sequence[str],
    run: int = 0,
    bvh_points: Mapping[str, str] | None = None,
) -> Path:
    """Write joints (T, J, 3) metres and poses (T, D) radians and metres as JSON
    (rounded to 0.01 mm and 1e-6 rad; NaN as null). Written atomically."""
    joints = np.asarray(joints, np.float64)
    frames = np.asarray(frames, np.int64)
    record = {
        "format": FORMAT,
        "version": VERSION,
        "units": "m",
        "axes": "torchhmc world: z up, x and y horizontal",
        "fps": float(fps),
        "run": int(run),
        "names": list(names),
        "frames": frames.tolist(),
        "time_s": _values(frames / fps, 6),
        "joints": _values(joints, 5),
        "dof_names": list(dof_names),
        "dof_units": list(dof_units),
        "poses": _values(poses, 6),
        "bvh_points": dict(bvh_points or {}),
    }
    text = json.dumps(record, separators=(",", ":"), allow_nan=False) + "\n"
    return atomic_write(path, lambda tmp: tmp.write_text(text))
