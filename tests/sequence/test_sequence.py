"""The sequence folder: write, reopen, stream; refusals; the bodytrack layout."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from torchhmc.camera.calibration import load_rig
from torchhmc.camera.rig import Rig
from torchhmc.errors import SequenceError
from torchhmc.sequence.format import GroundTruth
from torchhmc.sequence.loader import open_sequence
from torchhmc.sequence.writer import SequenceWriter


def _frames(rig: Rig, count: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Smooth test images (video compression keeps them close) and box masks."""
    rng = np.random.default_rng(seed)
    (w, h) = rig.image_sizes[0]
    yy, xx = np.mgrid[0:h, 0:w]
    images = np.zeros((count, rig.num_cameras, h, w, 3), np.uint8)
    masks = np.zeros((count, rig.num_cameras, h, w), bool)
    for t in range(count):
        for c in range(rig.num_cameras):
            base = 100 + 60 * np.sin(xx / 40.0 + t * 0.3 + c) * np.cos(yy / 50.0)
            images[t, c] = np.clip(base[..., None] + rng.integers(0, 3, (1, 1, 3)) * 20, 0, 255)
            x0 = 100 + 20 * t + 50 * c
            masks[t, c, 100:300, x0 : x0 + 80] = True
    return images, masks


def _write(
    out: Path, rig: Rig, video: str, count: int = 6, overwrite: bool = False
) -> tuple[np.ndarray, np.ndarray, GroundTruth]:
    images, masks = _frames(rig, count)
    truth = GroundTruth(
        joints=np.random.default_rng(1).normal(size=(count, 15, 3)).astype(np.float32),
        names=tuple(f"j{i}" for i in range(15)),
        fps=25.0,
        frames=np.arange(count),
    )
    with SequenceWriter(out, rig, 25.0, video=video, overwrite=overwrite) as writer:
        writer.write_background(images[0])
        for t in range(count):
            writer.write_frame(
                images[t], masks[t], masks[t] & (np.arange(masks.shape[-1]) % 2 == 0)
            )
        writer.finish(truth, {"seed": 3, "preset": "clean", "source": "test"})
    return images, masks, truth


@pytest.mark.parametrize("video", ["png", "mp4"])
def test_round_trip(tmp_path: Path, rig: Rig, video: str) -> None:
    images, masks, truth = _write(tmp_path / "seq", rig, video)
    seq = open_sequence(tmp_path / "seq")
    assert seq.num_frames == 6 and seq.fps == 25.0 and seq.rig.names == rig.names
    assert seq.metadata["seed"] == 3 and seq.metadata["torchhmc_version"]
    np.testing.assert_allclose(seq.rig.K.numpy(), rig.K.numpy(), rtol=1e-6)
    assert seq.ground_truth is not None
    np.testing.assert_array_equal(seq.ground_truth.joints, truth.joints)
    assert seq.ground_truth.names == truth.names
    frames = list(seq.frames())
    assert [f.index for f in frames] == list(range(6))
    for t, frame in enumerate(frames):
        assert frame.images.shape == (3, 480, 640, 3) and frame.present.all()
        np.testing.assert_array_equal(frame.masks, masks[t])
        error = np.abs(frame.images.astype(int) - images[t].astype(int)).mean()
        assert error == 0 if video == "png" else error < 4.0
    np.testing.assert_array_equal(seq.background(), images[0])
    # streaming from the middle
    assert [f.index for f in seq.frames(start=4)] == [4, 5]
    # without the shipped masks: the same images, no mask read
    bare = list(seq.frames(masks=False))
    assert all(f.masks is None and f.skin is None for f in bare)
    for frame, full in zip(bare, frames, strict=True):
        np.testing.assert_array_equal(frame.images, full.images)


@pytest.mark.parametrize("block", [1, 4, 6, 50, None])
def test_frames_backwards_are_the_frames_last_first(tmp_path: Path, rig: Rig, block: int) -> None:
    """Decoded by blocks of ``block`` frames, handed out last first: the same images and
    masks as the forward stream's, in the reverse order, also for a sub-range."""
    _write(tmp_path / "seq", rig, "mp4", count=7)
    seq = open_sequence(tmp_path / "seq")
    forward = list(seq.frames())
    backward = list(seq.frames_backwards(block=block))
    assert [f.index for f in backward] == list(range(6, -1, -1))
    for frame in backward:
        np.testing.assert_array_equal(frame.images, forward[frame.index].images)
        np.testing.assert_array_equal(frame.masks, forward[frame.index].masks)
    part = [f.index for f in seq.frames_backwards(2, 5, masks=False, block=block)]
    assert part == [4, 3, 2]


def test_refuses_to_overwrite_and_leaves_nothing_half_done(tmp_path: Path, rig: Rig) -> None:
    _write(tmp_path / "seq", rig, "png")
    before = (tmp_path / "seq" / "metadata.json").read_text()
    with pytest.raises(SequenceError, match="exists and is not empty; pass overwrite=true"):
        _write(tmp_path / "seq", rig, "png")
    assert (tmp_path / "seq" / "metadata.json").read_text() == before
    _write(tmp_path / "seq", rig, "png", count=4, overwrite=True)
    assert open_sequence(tmp_path / "seq").num_frames == 4
    assert not (tmp_path / "seq.partial").exists() and not (tmp_path / "seq.old").exists()
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "notes.txt").write_text("mine")
    with pytest.raises(SequenceError, match="not empty; pass overwrite=true"):
        _write(tmp_path / "other", rig, "png")
    # overwrite=true replaces only what torchhmc marked as its own
    with pytest.raises(SequenceError, match="was not made by torchhmc"):
        _write(tmp_path / "other", rig, "png", overwrite=True)
    assert (tmp_path / "other" / "notes.txt").read_text() == "mine"


def test_a_users_partial_or_old_folder_is_never_deleted(tmp_path: Path, rig: Rig) -> None:
    for suffix in (".partial", ".old"):
        user = tmp_path / f"work{suffix}"
        user.mkdir()
        (user / "thesis.txt").write_text("years of it")
        with pytest.raises(SequenceError, match=f"work{suffix} beside it is not torchhmc's"):
            _write(tmp_path / "work", rig, "png")
        assert (user / "thesis.txt").read_text() == "years of it"
        assert not (tmp_path / "work").exists()
        user.rename(tmp_path / f"kept{suffix}")
    # an unfinished folder torchhmc itself left is cleared by the next run
    with pytest.raises(RuntimeError), SequenceWriter(tmp_path / "work", rig, 25.0, "png"):
        raise RuntimeError("killed")
    assert (tmp_path / "work.partial").is_dir()
    _write(tmp_path / "work", rig, "png")
    assert open_sequence(tmp_path / "work").num_frames == 6
    assert not (tmp_path / "work.partial").exists()


def test_interrupted_write_does_not_look_complete(tmp_path: Path, rig: Rig) -> None:
    images, masks = _frames(rig, 2)
    with (
        pytest.raises(RuntimeError),
        SequenceWriter(tmp_path / "seq", rig, 25.0, video="png") as writer,
    ):
        writer.write_frame(images[0], masks[0])
        raise RuntimeError("killed")
    assert not (tmp_path / "seq").exists()
    with pytest.raises(SequenceError, match=r"no such folder \(an unfinished seq\.partial"):
        open_sequence(tmp_path / "seq")


def test_inconsistent_folders_are_reported(tmp_path: Path, rig: Rig) -> None:
    _write(tmp_path / "seq", rig, "png")
    victim = sorted((tmp_path / "seq" / "frames" / "cam1").glob("*.png"))[-1]
    victim.unlink()
    with pytest.raises(SequenceError, match=r"frames/cam1: frames: 5 images, metadata says 6"):
        open_sequence(tmp_path / "seq")
    meta = tmp_path / "seq" / "metadata.json"
    meta.write_text(json.dumps({"format": "something-else"}))
    with pytest.raises(SequenceError, match="expected 'torchhmc-sequence'"):
        open_sequence(tmp_path / "seq")
    with pytest.raises(SequenceError, match="no such folder"):
        open_sequence(tmp_path / "nowhere")
    with pytest.raises(SequenceError, match="expected mp4 or png"):
        SequenceWriter(tmp_path / "x", rig, 25.0, video="avi")


def test_bodytrack_layout(bodytrack: Path) -> None:
    seq = open_sequence(bodytrack)
    assert seq.rig.num_cameras == 4 and seq.num_frames == 1
    assert not seq.colour and seq.ground_truth is None and seq.has_masks
    (frame,) = list(seq.frames())
    assert frame.images.shape == (4, 480, 640, 3) and frame.present.all()
    assert (frame.images[..., 0] == frame.images[..., 1]).all()  # grey in three channels
    assert frame.masks is not None and frame.masks.dtype == bool
    share = frame.masks.mean(axis=(1, 2))
    assert ((share > 0.01) & (share < 0.5)).all()  # a person, not an empty or full mask


def test_bodytrack_cameras_with_different_frame_counts(tmp_path: Path, bodytrack: Path) -> None:
    import shutil

    copy = tmp_path / "bt"
    shutil.copytree(bodytrack, copy)
    shutil.copy(copy / "CAM2" / "image0000.bmp", copy / "CAM2" / "image0001.bmp")
    with pytest.raises(SequenceError, match="cameras with different frame counts"):
        open_sequence(copy)


def test_frames_of_another_size_than_calibrated_are_refused_at_open(tmp_path: Path) -> None:
    """Cameras may differ in size (each its own), but each camera's frames must be its
    calibrated size: found when the folder is opened, naming the first image."""
    import dataclasses

    rig = load_rig("trinocular")
    odd = dataclasses.replace(rig, image_sizes=((640, 480), (640, 480), (800, 600)))
    _write(tmp_path / "seq", rig, "png")
    from torchhmc.camera.calibration import save_rig

    save_rig(odd, tmp_path / "seq" / "calibration", format="easymocap")
    with pytest.raises(SequenceError, match=r"cam2/000000.png: size: 640x480, calibration says"):
        open_sequence(tmp_path / "seq")
