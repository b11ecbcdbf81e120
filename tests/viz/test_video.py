"""H.264 videos: the codec probed with PyAV, the frames decoded by OpenCV's own FFmpeg."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from torchhmc.viz.overlay import mosaic
from torchhmc.viz.video import H264Writer, video_codec


def _frames(count: int, height: int, width: int) -> list[np.ndarray]:
    frames = []
    for t in range(count):
        image = np.full((height, width, 3), 30, np.uint8)
        image[:, : 10 * (t + 1)] = (40, 60, 220)  # a red band growing frame by frame
        frames.append(image)
    return frames


@pytest.mark.parametrize("preset", ["veryfast", "ultrafast"])
def test_h264_that_another_decoder_reads(tmp_path: Path, preset: str) -> None:
    frames = _frames(6, 121, 161)  # odd sizes: padded to even for yuv420p
    with H264Writer(tmp_path / "v.mp4", 12.5, preset=preset) as video:
        for image in frames:
            video.write(image)
    assert video_codec(tmp_path / "v.mp4") == ("h264", 6, (162, 122))
    capture = cv2.VideoCapture(str(tmp_path / "v.mp4"))
    assert capture.get(cv2.CAP_PROP_FPS) == pytest.approx(12.5)
    decoded = []
    while True:
        ok, image = capture.read()
        if not ok:
            break
        decoded.append(image)
    assert len(decoded) == 6
    for t, image in enumerate(decoded):
        band = image[5:115, 2 : 10 * (t + 1) - 2].reshape(-1, 3).mean(axis=0)
        rest = image[5:115, 10 * (t + 1) + 3 : 155].reshape(-1, 3).mean(axis=0)
        assert np.abs(band - (40, 60, 220)).max() < 12 and np.abs(rest - 30).max() < 12


def test_an_aborted_video_leaves_no_file(tmp_path: Path) -> None:
    with pytest.raises(RuntimeError), H264Writer(tmp_path / "v.mp4", 25.0) as video:
        video.write(_frames(1, 64, 64)[0])
        raise RuntimeError("tracking failed")
    assert not list(tmp_path.iterdir())
    with pytest.raises(ValueError, match="size"), H264Writer(tmp_path / "w.mp4", 25.0) as video:
        video.write(_frames(1, 64, 64)[0])
        video.write(_frames(1, 32, 64)[0])
    assert not list(tmp_path.iterdir())


def test_mosaic_places_every_view() -> None:
    views = [np.full((4, 5, 3), 10 * (k + 1), np.uint8) for k in range(4)]
    grid = mosaic(views)
    assert grid.shape == (8, 15, 3)
    assert grid[0, 0, 0] == 10 and grid[0, 5, 0] == 20 and grid[0, 10, 0] == 30
    assert grid[4, 0, 0] == 40 and grid[4, 5:].max() == 0  # empty cells black
