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


def test_mosaic_places_every_view_in_a_full_grid() -> None:
    views = [np.full((4, 5, 3), 10 * (k + 1), np.uint8) for k in range(4)]
    grid = mosaic(views)
    assert grid.shape == (8, 10, 3)  # 2 x 2: nearer a screen's 16:9 than 4 x 1 or 1 x 4
    assert grid[0, 0, 0] == 10 and grid[0, 5, 0] == 20 and grid[4, 0, 0] == 30
    assert grid[4, 5, 0] == 40


@pytest.mark.parametrize(
    ("count", "size", "shape"),
    [
        (3, (640, 480), (480, 1920)),  # the default rig: side by side, as it always was
        (4, (1080, 1920), (853, 1920)),  # 4 portrait HD: one row of 4, shrunk to 1920 wide
        (6, (640, 480), (960, 1920)),  # 3 x 2
        (5, (640, 480), (288, 1920)),  # a prime: one row, every cell used
        (1, (1920, 1080), (1080, 1920)),
    ],
)
def test_mosaic_is_at_most_1920_wide_with_no_black_cell(
    count: int, size: tuple[int, int], shape: tuple[int, int]
) -> None:
    w, h = size
    views = [np.full((h, w, 3), 40 + 30 * k, np.uint8) for k in range(count)]
    grid = mosaic(views)
    assert grid.shape[:2] == shape and grid.shape[1] <= 1920
    # no cell is black: every view's grey shows up in the picture's blocks
    values = set(np.unique(grid[..., 0]).tolist())
    assert all(40 + 30 * k in values for k in range(count)), values
    assert grid.min() > 0


def test_mosaic_of_mixed_sizes_keeps_each_view_at_its_cells_top_left() -> None:
    views = [np.full((480, 640, 3), 100, np.uint8), np.full((470, 630, 3), 200, np.uint8)]
    grid = mosaic(views)
    assert grid.shape == (480, 1280, 3)
    assert grid[0, 640, 0] == 200 and grid[469, 1269, 0] == 200 and grid[479, 1279, 0] == 0
