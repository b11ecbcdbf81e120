"""H.264 video files through PyAV (FFmpeg's libraries and the x264 encoder ship in its wheel).

H.264 in an MP4 with yuv420p pixels is what browsers, Jupyter, VS Code and
every player open; OpenCV's own writers here give only MPEG-4 Part 2. Frames
are (H, W, 3) uint8 BGR, as OpenCV; odd sizes are padded by one black row or
column (yuv420p halves the colour planes).
"""

from __future__ import annotations

import os
from fractions import Fraction
from pathlib import Path
from types import TracebackType

import cv2
import numpy as np

#: The codec every video of torchhmc's is written with.
CODEC = "libx264"
#: x264's speed preset by default (its quality per bit against its CPU time).
PRESET = "veryfast"


class H264Writer:
    """Write frames to ``path`` (.mp4) at ``fps``; the file appears complete
    at :meth:`close` (written beside it, then renamed), never half-written.

    crf: x264's constant quality (lower is better, 18 looks lossless); preset:
    x264's speed preset (``ultrafast`` takes about half ``veryfast``'s CPU time
    for files two to three times as large).
    """

    def __init__(self, path: str | Path, fps: float, crf: int = 20, preset: str = PRESET) -> None:
        import av  # FFmpeg's libraries: loaded only where a video is written

        if not fps > 0:
            raise ValueError(f"fps must be > 0, got {fps}")
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._tmp = self.path.with_name(f".{self.path.stem}.partial{self.path.suffix}")
        # faststart: the index up front, so a browser plays the file while it loads
        self._container = av.open(str(self._tmp), mode="w", options={"movflags": "+faststart"})
        self._rate = Fraction(fps).limit_denominator(1001)
        self._stream = self._container.add_stream(CODEC, rate=self._rate)
        self._stream.pix_fmt = "yuv420p"
        self._stream.options = {"crf": str(crf), "preset": preset}
        self._size: tuple[int, int] | None = None
        self.frames = 0

    def write(self, image: np.ndarray) -> None:
        """Append one (H, W, 3) uint8 BGR frame; every frame must have the first one's size."""
        import av

        height, width = image.shape[:2]
        if self._size is None:
            self._size = (height + height % 2, width + width % 2)
            self._stream.height, self._stream.width = self._size
        if (height + height % 2, width + width % 2) != self._size:
            raise ValueError(f"frame of {width}x{height}, expected the first frame's size")
        if (height, width) != self._size:
            padded = np.zeros((*self._size, 3), np.uint8)
            padded[:height, :width] = image
            image = padded
        # OpenCV's BGR -> I420 (BT.601, limited range: what FFmpeg's scaler gives for
        # bgr24 -> yuv420p) takes a third of the scaler's time; it runs once per frame
        # and stream beside the tracker, so it counts.
        planes = cv2.cvtColor(np.ascontiguousarray(image), cv2.COLOR_BGR2YUV_I420)
        frame = av.VideoFrame.from_ndarray(planes, format="yuv420p")
        for packet in self._stream.encode(frame):
            self._container.mux(packet)
        self.frames += 1

    def close(self) -> None:
        """Flush the encoder and put the file in place (nothing when no frame came)."""
        if self._container is None:
            return
        try:
            if self.frames:
                for packet in self._stream.encode():
                    self._container.mux(packet)
        finally:
            self._container.close()
            self._container = None
        if self.frames:
            os.replace(self._tmp, self.path)
        else:
            self._tmp.unlink(missing_ok=True)

    def abort(self) -> None:
        """Drop what was written (after an error): no file appears."""
        if self._container is not None:
            self._container.close()
            self._container = None
        self._tmp.unlink(missing_ok=True)

    def __enter__(self) -> H264Writer:
        return self

    def __exit__(
        self,
        kind: type[BaseException] | None,
        error: BaseException | None,
        trace: TracebackType | None,
    ) -> None:
        if kind is None:
            self.close()
        else:
            self.abort()


def video_codec(path: str | Path) -> tuple[str, int, tuple[int, int]]:
    """(codec name, frame count, (width, height)) of a video file's first video stream."""
    import av

    with av.open(str(path)) as container:
        stream = container.streams.video[0]
        frames = sum(1 for _ in container.decode(stream))
        return stream.codec_context.name, frames, (stream.width, stream.height)
