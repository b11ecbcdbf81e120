"""Background plates of a recording folder: background/CAM.png, or a short clip of the
empty scene background/CAM.mp4 whose per-pixel median is the plate."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from torchhmc.camera.calibration import load_rig, save_rig
from torchhmc.errors import SequenceError
from torchhmc.sequence.loader import open_sequence


def _write_video(path: Path, frames: list[np.ndarray], fps: float = 25.0) -> None:
    height, width = frames[0].shape[:2]
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), fps, (width, height))
    for frame in frames:
        writer.write(frame)
    writer.release()


def _scene(seed: int) -> np.ndarray:
    """(480, 640, 3) uint8 a smooth 'empty scene' (blurred noise: mp4v keeps it well)."""
    noise = np.random.default_rng(seed).integers(0, 256, (480, 640, 3), dtype=np.uint8)
    return cv2.GaussianBlur(noise, (0, 0), 12) * 3 - 200


@pytest.fixture()
def recording(tmp_path: Path) -> Path:
    """A 3-camera recording folder (Calib.toml + one 2-frame video per camera)."""
    rig = load_rig("trinocular")
    save_rig(rig, tmp_path / "Calib.toml")
    for c, name in enumerate(rig.names):
        _write_video(tmp_path / f"{name}.mp4", [_scene(10 + c)] * 2)
    (tmp_path / "background").mkdir()
    return tmp_path


def _error(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.abs(a.astype(np.int16) - b.astype(np.int16)).mean())


def test_a_plate_clip_is_the_median_of_the_empty_scene(recording: Path) -> None:
    """A 12-frame clip of the empty scene with a passer-by (a white block) in its first
    4 frames, and sensor noise: the plate is the scene without the passer-by; the
    first frame (the clip's mutant: one frame as the plate) has the block."""
    names = load_rig("trinocular").names
    scenes = [_scene(c) for c in range(3)]
    rng = np.random.default_rng(0)
    for c, name in enumerate(names[:2]):
        clip = []
        for t in range(12):
            frame = np.clip(scenes[c] + rng.normal(0, 3, scenes[c].shape), 0, 255).astype(np.uint8)
            if t < 4:
                frame[100:300, 200:320] = 255
            clip.append(frame)
        _write_video(recording / "background" / f"{name}.mp4", clip)
    cv2.imwrite(str(recording / "background" / f"{names[2]}.png"), scenes[2])
    plates = open_sequence(recording).background()
    assert plates is not None and plates.shape == (3, 480, 640, 3)
    for c in range(2):
        assert _error(plates[c], scenes[c]) < 3.0
        block = plates[c, 100:300, 200:320]
        assert _error(block, scenes[c][100:300, 200:320]) < 4.0
        first = cv2.VideoCapture(str(recording / "background" / f"{names[c]}.mp4")).read()[1]
        assert _error(first[100:300, 200:320], scenes[c][100:300, 200:320]) > 40.0
    np.testing.assert_array_equal(plates[2], scenes[2])  # the png as it is


@pytest.mark.parametrize("case", ["missing", "both", "size"])
def test_bad_plates_are_refused_naming_the_file(recording: Path, case: str) -> None:
    names = load_rig("trinocular").names
    for name in names[1:]:
        cv2.imwrite(str(recording / "background" / f"{name}.png"), _scene(1))
    if case == "both":
        cv2.imwrite(str(recording / "background" / f"{names[0]}.png"), _scene(1))
        _write_video(recording / "background" / f"{names[0]}.mp4", [_scene(1)] * 3)
    if case == "size":
        _write_video(recording / "background" / f"{names[0]}.mp4", [_scene(1)[:240, :320]] * 3)
    with pytest.raises(SequenceError) as raised:
        open_sequence(recording).background()
    message = str(raised.value)
    if case == "size":
        assert f"{names[0]}.mp4: size: 320 x 240" in message
    else:
        assert "background: plate:" in message and f"{names[0]}.mp4 (a short clip" in message
        assert ("none" if case == "missing" else f"'{names[0]}.mp4'") in message
