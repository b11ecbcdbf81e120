"""The torchhmc sequence folder: what is where, and how it is written safely.

```
DIR/
  metadata.json         written last: its presence marks a complete sequence
  calibration/          intri.yml + extri.yml (EasyMocap layout, metres)
  background/CAM.png    the empty scene per camera (the background plate)
  video/CAM.mp4         per-camera video (OpenCV, mp4v)   -- or --
  frames/CAM/000000.png per-camera image frames (lossless)
  masks/CAM/000000.png  ground-truth foreground masks (0/255), when rendered
  skin/CAM/000000.png   ground-truth skin masks (0/255), when rendered
  ground_truth.npz      joints (T, J, 3) float32 metres, names (J,), fps, frames (T,)
```

A writer builds everything in ``DIR.partial/`` and renames it to ``DIR`` only
when all is written, so an interrupted run never leaves a folder that looks
complete (torchhmc.atomic.StagedFolder: the folder policy of every app).
See docs/sequences.md.
"""

from __future__ import annotations

import json
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from torchhmc.atomic import StagedFolder, atomic_write
from torchhmc.errors import SequenceError
from torchhmc.text_files import parse_text_file

FORMAT_NAME = "torchhmc-sequence"
FORMAT_VERSION = 1
METADATA = "metadata.json"
GROUND_TRUTH = "ground_truth.npz"
CALIBRATION = "calibration"
BACKGROUND = "background"
VIDEO = "video"
FRAMES = "frames"
MASKS = "masks"
SKIN = "skin"


@dataclass(frozen=True)
class GroundTruth:
    """joints: (T, J, 3) float32, metres, world z up; names: J joint names;
    fps: frames per second; frames: (T,) frame indices into the videos.

    Optionally the body model's best fit to the recording (not ground truth:
    for initialising a tracker): fit_poses (K, D) radians and metres at video
    frames fit_frames (K,), DOFs named by dof_names (D,).
    """

    joints: np.ndarray
    names: tuple[str, ...]
    fps: float
    frames: np.ndarray
    fit_poses: np.ndarray | None = None
    fit_frames: np.ndarray | None = None
    dof_names: tuple[str, ...] | None = None


def finish_output(staged: StagedFolder, metadata: dict[str, Any]) -> Path:
    """Write metadata.json last, then swap the staged folder into place."""
    write_json(staged.path / METADATA, metadata)
    return staged.commit()


def write_json(path: Path, data: dict[str, Any]) -> None:
    atomic_write(
        path, lambda tmp: tmp.write_text(json.dumps(data, indent=2, sort_keys=True) + "\n")
    )


def unfinished_hint(folder: Path) -> str:
    """A note for error messages when an interrupted writer left ``folder``.partial."""
    partial = folder.with_name(folder.name + ".partial")
    return (
        f" (an unfinished {partial.name} lies beside it: its run did not finish)"
        if partial.exists()
        else ""
    )


def read_metadata(folder: Path) -> dict[str, Any]:
    path = folder / METADATA
    if not path.is_file():
        hint = unfinished_hint(folder)
        raise SequenceError(folder, METADATA, f"missing: not a complete torchhmc sequence{hint}")
    data = parse_text_file(path, json.loads, "JSON", json.JSONDecodeError, SequenceError)
    if not isinstance(data, dict):
        raise SequenceError(path, None, "expected a JSON object")
    if data.get("format") != FORMAT_NAME:
        raise SequenceError(path, "format", f"got {data.get('format')!r}, expected {FORMAT_NAME!r}")
    for key in ("cameras", "num_frames", "fps", "video"):
        if key not in data:
            raise SequenceError(path, key, "missing")
    return data


def write_ground_truth(path: Path, truth: GroundTruth) -> None:
    def write(tmp: Path) -> None:
        with tmp.open("wb") as handle:
            fit = {}
            if truth.fit_poses is not None:
                fit = {
                    "fit_poses": truth.fit_poses.astype(np.float32),
                    "fit_frames": np.asarray(truth.fit_frames, np.int64),
                    "dof_names": np.array(truth.dof_names),
                }
            np.savez_compressed(
                handle,
                joints=truth.joints.astype(np.float32),
                names=np.array(truth.names),
                fps=np.float64(truth.fps),
                frames=truth.frames.astype(np.int64),
                **fit,
            )

    atomic_write(path, write)


def read_ground_truth(path: Path) -> GroundTruth:
    try:
        with np.load(path) as data:
            joints, names = data["joints"], tuple(str(n) for n in data["names"])
            fps, frames = float(data["fps"]), data["frames"]
            fit_poses = data.get("fit_poses")
            fit_frames = data.get("fit_frames")
            dof_names = tuple(str(n) for n in data["dof_names"]) if "dof_names" in data else None
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        raise SequenceError(path, None, f"unreadable, expected an .npz ({exc})") from None
    except KeyError as exc:
        raise SequenceError(path, str(exc.args[0]), "missing") from None
    if (
        joints.dtype.kind not in "fiu"
        or np.asarray(frames).dtype.kind not in "iu"
        or joints.ndim != 3
        or joints.shape[1:] != (len(names), 3)
        or np.ndim(frames) != 1
        or len(frames) != len(joints)
    ):
        raise SequenceError(
            path, "joints", f"shape {joints.shape} with {len(names)} names and {len(frames)} frames"
        )
    return GroundTruth(joints, names, fps, frames, fit_poses, fit_frames, dof_names)
