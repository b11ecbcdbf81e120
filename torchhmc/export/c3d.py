"""C3D file (biomechanics' binary point format) through ezc3d.

Points are the joints in millimetres in torchhmc's world axes, z up (the
laboratory convention of C3D files; POINT:X_SCREEN/Y_SCREEN say so to
viewers), labelled by joint name, at the recording's frame rate; the
header's first frame is the recording's frame number counted from 1, as in
the TRC file.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from torchhmc.atomic import atomic_write


def write_c3d(
    path: str | Path,
    joints: np.ndarray,
    names: Sequence[str],
    frames: np.ndarray,
    fps: float,
) -> Path:
    """Write ``joints`` (T, J, 3), metres in torchhmc's world, as a C3D file.

    names: J point labels; frames: (T,) the recording's 0-based frame
    indices (consecutive); fps: the recording's frame rate. Written atomically.
    """
    import ezc3d  # a compiled extension: loaded only when a C3D is written

    joints = np.asarray(joints, np.float64)
    frames = np.asarray(frames, np.int64)
    count, markers = joints.shape[:2]
    if len(names) != markers or frames.shape != (count,):
        raise ValueError(f"{len(names)} names and {frames.shape} frames for joints {joints.shape}")
    if count > 1 and not (np.diff(frames) == 1).all():
        raise ValueError("C3D frames must be consecutive")
    points = np.ones((4, markers, count))  # x, y, z, 1 (homogeneous) per point and frame
    points[:3] = (joints * 1000.0).transpose(2, 1, 0)
    c3d = ezc3d.c3d()
    c3d["parameters"]["POINT"]["RATE"]["value"] = [float(fps)]
    c3d["parameters"]["POINT"]["LABELS"]["value"] = tuple(names)
    c3d["parameters"]["POINT"]["UNITS"]["value"] = ["mm"]
    c3d.add_parameter("POINT", "X_SCREEN", ["+X"])
    c3d.add_parameter("POINT", "Y_SCREEN", ["+Z"])
    c3d["data"]["points"] = points
    c3d["header"]["points"]["first_frame"] = int(frames[0])  # ezc3d counts from 0, the file from 1

    def write(tmp: Path) -> None:
        c3d.write(str(tmp))

    return atomic_write(path, write)
