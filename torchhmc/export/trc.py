"""OpenSim / Pose2Sim marker file (.trc): tab-separated joint positions per frame.

Layout (OpenSim's "PathFileType 4" marker file):

    PathFileType  4  (X/Y/Z)  joints.trc
    DataRate  CameraRate  NumFrames  NumMarkers  Units  OrigDataRate  OrigDataStartFrame
        OrigNumFrames   (one line)
    25  25  T  J  mm  25  FIRST  T
    Frame#  Time  pelvis      thorax      ...
                  X1  Y1  Z1  X2  Y2  Z2  ...
    (a blank line)
    1  0.000000  x  y  z  ...

Positions are millimetres in OpenSim's axes (Y up, X forward:
:func:`torchhmc.export.axes.to_opensim`); ``Frame#`` is the recording's
frame number counted from 1 (video frame 0 is ``Frame# 1``) and ``Time`` its
time in seconds from the recording's first frame, so a clip cut from the
middle keeps its place in the recording. A joint the estimate lacks in a frame
(any coordinate NaN) is left blank there (X, Y and Z), the TRC convention for a missing marker
(OpenSim and Pose2Sim read it as a gap), never the word ``nan``.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from torchhmc.atomic import atomic_write
from torchhmc.export.axes import to_opensim


def write_trc(
    path: str | Path,
    joints: np.ndarray,
    names: Sequence[str],
    frames: np.ndarray,
    fps: float,
) -> Path:
    """Write ``joints`` (T, J, 3), metres in torchhmc's world, as a TRC file.

    names: J marker names; frames: (T,) the recording's 0-based frame
    indices; fps: the recording's frame rate. Written atomically.
    """
    path = Path(path)
    joints = np.asarray(joints, np.float64)
    frames = np.asarray(frames, np.int64)
    count, markers = joints.shape[:2]
    if len(names) != markers or frames.shape != (count,):
        raise ValueError(f"{len(names)} names and {frames.shape} frames for joints {joints.shape}")
    if any(not name or any(c.isspace() for c in name) for name in names):
        raise ValueError(f"marker names must be single words, got {list(names)}")
    millimetres = to_opensim(joints) * 1000.0
    # a marker with any coordinate missing is missing whole (blank X, Y and Z)
    millimetres[~np.isfinite(millimetres).all(axis=-1)] = np.nan
    lines = [
        f"PathFileType\t4\t(X/Y/Z)\t{path.name}",
        "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate"
        "\tOrigDataStartFrame\tOrigNumFrames",
        f"{fps:.6g}\t{fps:.6g}\t{count}\t{markers}\tmm\t{fps:.6g}\t{int(frames[0]) + 1}\t{count}",
        "Frame#\tTime\t" + "\t\t\t".join(names) + "\t\t",
        "\t\t" + "\t".join(f"X{i}\tY{i}\tZ{i}" for i in range(1, markers + 1)),
        "",
    ]
    for frame, values in zip(frames, millimetres.reshape(count, -1), strict=True):
        row = "\t".join(f"{v:.3f}" if np.isfinite(v) else "" for v in values)
        lines.append(f"{int(frame) + 1}\t{frame / fps:.6f}\t{row}")
    text = "\n".join(lines) + "\n"
    return atomic_write(path, lambda tmp: tmp.write_text(text))
