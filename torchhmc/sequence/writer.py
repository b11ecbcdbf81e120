"""Write a sequence folder frame by frame (see torchhmc/sequence/format.py for the layout)."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from torchhmc import __version__
from torchhmc.atomic import StagedFolder
from torchhmc.camera.calibration import save_rig
from torchhmc.camera.rig import Rig
from torchhmc.errors import SequenceError
from torchhmc.sequence import format as fmt

_PNG_FAST = [cv2.IMWRITE_PNG_COMPRESSION, 1]


class SequenceWriter:
    """Writes into ``out``.partial/ and moves it to ``out`` on :meth:`finish`.

    ``video``: "mp4" (one OpenCV mp4v file per camera, lossy) or "png"
    (lossless image frames). Masks are always lossless PNG.
    Use as a context manager: leaving it by an exception leaves ``out`` as it
    was (the .partial folder stays, marked unfinished, for inspection).
    An existing non-empty ``out`` is refused unless ``overwrite``, which
    replaces a torchhmc-made folder whole (torchhmc.atomic.StagedFolder).
    """

    def __init__(
        self, out: Path, rig: Rig, fps: float, video: str = "mp4", overwrite: bool = False
    ):
        if video not in ("mp4", "png"):
            raise SequenceError(out, "video", f"got {video!r}, expected mp4 or png")
        self.out, self.rig, self.fps, self.video = Path(out), rig, float(fps), video
        self.staged = StagedFolder(self.out, "sequence", overwrite, error=SequenceError)
        self.scratch = self.staged.path
        self.count = 0
        self._writers: list[cv2.VideoWriter] = []
        self._started = time.time()
        save_rig(rig, self.scratch / fmt.CALIBRATION, format="easymocap")
        for name, (w, h) in zip(rig.names, rig.image_sizes, strict=True):
            if video == "mp4":
                (self.scratch / fmt.VIDEO).mkdir(exist_ok=True)
                path = self.scratch / fmt.VIDEO / f"{name}.mp4"
                writer = cv2.VideoWriter(
                    str(path), cv2.VideoWriter_fourcc(*"mp4v"), self.fps, (w, h)
                )
                if not writer.isOpened():
                    raise SequenceError(
                        path, None, "OpenCV cannot open an mp4 writer here; use video=png"
                    )
                self._writers.append(writer)
            else:
                (self.scratch / fmt.FRAMES / name).mkdir(parents=True)

    def __enter__(self) -> SequenceWriter:
        return self

    def __exit__(self, kind: type[BaseException] | None, *rest: object) -> None:
        for writer in self._writers:
            writer.release()
        self.staged.__exit__(kind, *rest)

    def write_background(self, plates: np.ndarray) -> None:
        """plates: (C, H, W, 3) uint8 BGR, the empty scene per camera."""
        (self.scratch / fmt.BACKGROUND).mkdir(exist_ok=True)
        for name, plate in zip(self.rig.names, plates, strict=True):
            cv2.imwrite(str(self.scratch / fmt.BACKGROUND / f"{name}.png"), plate)

    def write_frame(
        self, images: np.ndarray, masks: np.ndarray | None = None, skin: np.ndarray | None = None
    ) -> None:
        """images: (C, H, W, 3) uint8 BGR; masks, skin: (C, H, W) bool ground truth or None."""
        index = self.count
        for c, name in enumerate(self.rig.names):
            if self.video == "mp4":
                self._writers[c].write(np.ascontiguousarray(images[c]))
            else:
                path = self.scratch / fmt.FRAMES / name / f"{index:06d}.png"
                cv2.imwrite(str(path), images[c], _PNG_FAST)
            for kind, planes in ((fmt.MASKS, masks), (fmt.SKIN, skin)):
                if planes is None:
                    continue
                folder = self.scratch / kind / name
                folder.mkdir(parents=True, exist_ok=True)
                cv2.imwrite(
                    str(folder / f"{index:06d}.png"), planes[c].astype(np.uint8) * 255, _PNG_FAST
                )
        self.count += 1

    def finish(self, truth: fmt.GroundTruth | None, metadata: dict[str, Any]) -> Path:
        """Write ground truth and metadata.json, then move the folder into place."""
        for writer in self._writers:
            writer.release()
        if truth is not None:
            if len(truth.joints) != self.count:
                raise SequenceError(
                    self.out, "ground_truth", f"{len(truth.joints)} frames for {self.count} images"
                )
            fmt.write_ground_truth(self.scratch / fmt.GROUND_TRUTH, truth)
        record = {
            "format": fmt.FORMAT_NAME,
            "format_version": fmt.FORMAT_VERSION,
            "torchhmc_version": __version__,
            "cameras": list(self.rig.names),
            "image_sizes": [list(s) for s in self.rig.image_sizes],
            "num_frames": self.count,
            "fps": self.fps,
            "video": self.video,
            "colour": True,
            "has_masks": (self.scratch / fmt.MASKS).is_dir(),
            "has_ground_truth": truth is not None,
            "seconds_to_write": round(time.time() - self._started, 3),
            **metadata,
        }
        return fmt.finish_output(self.staged, record)
