"""A bare recording folder (videos + one calibration) opens as a sequence.

The folders are built here from a synthesised sequence: its frames written as
one mp4 per camera with cv2, its calibration in each format a user brings."""

from __future__ import annotations

import logging
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

from torchhmc.body.model import BodyModel
from torchhmc.camera.calibration import load_rig, save_rig
from torchhmc.camera.rig import Rig, matrix_to_rodrigues
from torchhmc.errors import SequenceError
from torchhmc.sequence.loader import SequenceFolder, open_sequence

FRAMES = 4


@pytest.fixture(scope="module")
def source(tmp_path_factory: pytest.TempPathFactory) -> SequenceFolder:
    """A synthesised 4-frame walk (torchhmc's own layout), rendered once."""
    from torchhmc.render.presets import load_preset
    from torchhmc.synth.synthesis import centre_on_floor_area, load_joints, synthesize

    spec = BodyModel.load("cones22").spec
    joints, provenance = load_joints("walking", spec, 25.0, 0.0, FRAMES / 25.0, seed=0)
    folder = tmp_path_factory.mktemp("synth") / "walk"
    synthesize(
        centre_on_floor_area(joints), provenance, folder, load_rig("trinocular"),
        load_preset("clean"), spec, 25.0, 0, video="png", fit_fps=0, progress=False,
    )  # fmt: skip
    return open_sequence(folder)


_DECODED: dict[Path, np.ndarray] = {}


def _frames(seq: SequenceFolder) -> np.ndarray:
    """(T, C, H, W, 3) uint8: every frame of every camera (the source's decoded once)."""
    if seq.metadata.get("format") != "recording" and seq.path in _DECODED:
        return _DECODED[seq.path]
    frames = np.stack([frame.images for frame in seq.frames()])
    if seq.metadata.get("format") != "recording":
        _DECODED[seq.path] = frames
    return frames


def _write_videos(
    folder: Path, seq: SequenceFolder, stems: list[str], lengths: list[int] | None = None
):
    folder.mkdir(parents=True, exist_ok=True)
    frames = _frames(seq)
    width, height = seq.rig.image_sizes[0]
    for c, stem in enumerate(stems):
        writer = cv2.VideoWriter(
            str(folder / f"{stem}.mp4"), cv2.VideoWriter_fourcc(*"mp4v"), 30.0, (width, height)
        )
        for t in range(FRAMES if lengths is None else lengths[c]):
            writer.write(frames[t, c])
        writer.release()


def _same_cameras(a: Rig, b: Rig) -> None:
    for key in ("K", "dist", "R", "t"):
        np.testing.assert_allclose(getattr(a, key).double(), getattr(b, key).double(), atol=1e-5)


def _close(decoded: np.ndarray, original: np.ndarray) -> float:
    return float(np.abs(decoded.astype(np.int16) - original.astype(np.int16)).mean())


def test_videos_named_after_the_cameras_and_a_pose2sim_toml(
    tmp_path: Path, source: SequenceFolder
) -> None:
    _write_videos(tmp_path, source, list(source.rig.names))
    save_rig(source.rig, tmp_path / "Calib.toml")
    seq = open_sequence(tmp_path)
    assert seq.metadata["format"] == "recording" and seq.ground_truth is None
    assert seq.rig.names == source.rig.names and seq.num_frames == FRAMES
    assert seq.fps == pytest.approx(30.0)  # the videos' rate, not the synthesiser's 25
    _same_cameras(seq.rig, source.rig)
    decoded, original = _frames(seq), _frames(source)
    for c in range(3):  # each camera's own video (lossy mp4v): close to its frames only
        assert _close(decoded[:, c], original[:, c]) < 3.0
        assert _close(decoded[:, c], original[:, (c + 1) % 3]) > 2 * _close(
            decoded[:, c], original[:, c]
        )


def test_other_names_match_in_sorted_order(
    tmp_path: Path, source: SequenceFolder, caplog: pytest.LogCaptureFixture
) -> None:
    # numbers compared as numbers: take_2 comes before take_10
    _write_videos(tmp_path, source, ["take_1", "take_2", "take_10"])
    save_rig(source.rig, tmp_path / "calibration.toml")
    with caplog.at_level(logging.INFO, logger="torchhmc"):
        seq = open_sequence(tmp_path)
    assert seq.metadata["sources"] == {
        "cam0": "take_1.mp4",
        "cam1": "take_2.mp4",
        "cam2": "take_10.mp4",
    }
    assert "matched in sorted order: cam0 <- take_1.mp4, cam1 <- take_2.mp4" in caplog.text
    decoded, original = _frames(seq), _frames(source)
    assert _close(decoded[:, 2], original[:, 2]) < 3.0


def test_counts_that_disagree_list_both(tmp_path: Path, source: SequenceFolder) -> None:
    _write_videos(tmp_path, source, ["a", "b"], lengths=[1, 1])
    save_rig(source.rig, tmp_path / "Calib.toml")
    with pytest.raises(SequenceError) as info:
        open_sequence(tmp_path)
    assert str(info.value) == (
        f"{tmp_path}: videos: 2 videos ['a', 'b'] for 3 cameras ['cam0', 'cam1', 'cam2'], "
        "expected one video per camera, named after it"
    )


def test_unequal_lengths_are_cut_to_the_shortest(
    tmp_path: Path, source: SequenceFolder, caplog: pytest.LogCaptureFixture
) -> None:
    _write_videos(tmp_path, source, list(source.rig.names), lengths=[4, 2, 3])
    save_rig(source.rig, tmp_path / "Calib.toml")
    with caplog.at_level(logging.WARNING, logger="torchhmc"):
        seq = open_sequence(tmp_path)
    assert seq.num_frames == 2 and len(list(seq.frames())) == 2
    assert "cut to the shortest, 2" in caplog.text and "cam1 2" in caplog.text


def test_image_folders_with_easymocap_calibration(
    tmp_path: Path, source: SequenceFolder, caplog: pytest.LogCaptureFixture
) -> None:
    for name in source.rig.names:
        shutil.copytree(source.path / "frames" / name, tmp_path / name)
    save_rig(source.rig, tmp_path, format="easymocap")  # intri.yml + extri.yml
    with caplog.at_level(logging.INFO, logger="torchhmc"):
        seq = open_sequence(tmp_path)
    assert seq.fps == 25.0 and "25 fps assumed" in caplog.text
    np.testing.assert_array_equal(_frames(seq), _frames(source))  # lossless


def _write_bouguet(folder: Path, rig: Rig) -> None:
    """Bouguet .cal files: fc, cc, alpha_c, kc(5), R (9), T in mm, Rodrigues."""
    rig = rig.to(dtype=torch.float64)
    for c, name in enumerate(rig.names):
        K = rig.K[c]
        numbers = [K[0, 0], K[1, 1], K[0, 2], K[1, 2], K[0, 1] / K[0, 0], *rig.dist[c]]
        numbers += [*rig.R[c].reshape(-1), *(rig.t[c] * 1000.0), *matrix_to_rodrigues(rig.R[c])]
        (folder / f"{name}.cal").write_text(" ".join(f"{float(v):.12g}" for v in numbers))


def test_bouguet_files_take_the_videos_size(tmp_path: Path, source: SequenceFolder) -> None:
    _write_videos(tmp_path, source, list(source.rig.names), lengths=[1, 1, 1])
    _write_bouguet(tmp_path, source.rig)
    seq = open_sequence(tmp_path)
    _same_cameras(seq.rig, source.rig)
    assert seq.rig.image_sizes == source.rig.image_sizes


def test_a_video_of_another_size_is_refused(tmp_path: Path, source: SequenceFolder) -> None:
    _write_videos(tmp_path, source, list(source.rig.names), lengths=[1, 1, 1])
    wide = Rig(**{**source.rig.__dict__, "image_sizes": ((800, 600),) * 3})
    save_rig(wide, tmp_path / "Calib.toml")
    with pytest.raises(SequenceError) as info:
        open_sequence(tmp_path)
    assert str(info.value) == (
        f"{tmp_path / 'cam0.mp4'}: size: 640 x 480 images, but the calibration's camera "
        "'cam0' is 800 x 600, expected the calibrated size, or one cropped by at most "
        "16 x 12 px at the right and bottom edges with the principal point (319.5, 239.5) "
        "in the central half of the video's image"
    )


def test_two_calibrations_are_refused(tmp_path: Path, source: SequenceFolder) -> None:
    _write_videos(tmp_path, source, list(source.rig.names), lengths=[1, 1, 1])
    save_rig(source.rig, tmp_path / "Calib.toml")
    save_rig(source.rig, tmp_path, format="easymocap")
    with pytest.raises(SequenceError, match=r"calibration: 2 calibrations \['Calib.toml"):
        open_sequence(tmp_path)


@pytest.mark.slow
def test_track_a_recording_folder(tmp_path: Path, source: SequenceFolder) -> None:
    """torchhmc-track data=DIR out=RUN on three mp4 files and a Calib.toml."""
    import subprocess
    import sys

    data = tmp_path / "recording"
    _write_videos(data, source, list(source.rig.names))
    save_rig(source.rig, data / "Calib.toml")
    # with plates, as docs/sequences.md asks: three frames learned as a background would
    # absorb the person, which the fit check refuses (exit 2)
    (data / "background").mkdir()
    for c, name in enumerate(source.rig.names):
        cv2.imwrite(str(data / "background" / f"{name}.png"), source.background()[c])
    pelvis = source.ground_truth.joints[0, 0]
    init = tmp_path / "pose.yaml"
    init.write_text(
        f"root_tx: {pelvis[0]:.4f}\nroot_ty: {pelvis[1]:.4f}\nroot_tz: {pelvis[2]:.4f}\n"
    )
    command = [sys.executable, "-m", "torchhmc.apps.track", f"data={data}"]
    options = ["init=file", f"init_file={init}", "frames=3", "budget=50", "progress=false"]
    done = subprocess.run(
        [*command, f"out={tmp_path / 'run'}", *options, "overlay=false", "tensorboard=false"],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    assert (tmp_path / "run" / "estimates.csv").is_file()


def test_pose2sim_project_layout(tmp_path: Path, source: SequenceFolder) -> None:
    """videos/, calibration/Calib_scene.toml (beside Pose2Sim's intrinsics/ image folders)
    and a Config.toml at the top that is Pose2Sim's settings, not a calibration."""
    _write_videos(tmp_path / "videos", source, list(source.rig.names), lengths=[2, 2, 2])
    (tmp_path / "calibration" / "intrinsics" / "int_cam0_img").mkdir(parents=True)
    save_rig(source.rig, tmp_path / "calibration" / "Calib_scene.toml")
    (tmp_path / "Config.toml").write_text(
        "[project]\nmulti_person = false\nframe_range = []\n"
        '[calibration]\ncalibration_type = "convert"\n'
    )
    seq = open_sequence(tmp_path)
    assert seq.metadata["calibration"] == str(tmp_path / "calibration" / "Calib_scene.toml")
    assert seq.metadata["sources"] == {n: f"{n}.mp4" for n in source.rig.names}
    _same_cameras(seq.rig, source.rig)
    decoded, original = _frames(seq), _frames(source)[:2]
    assert _close(decoded[:, 1], original[:, 1]) < 3.0


def test_a_folder_without_a_known_calibration_names_what_it_saw(
    tmp_path: Path, source: SequenceFolder
) -> None:
    _write_videos(tmp_path, source, list(source.rig.names), lengths=[1, 1, 1])
    (tmp_path / "Calib.txt").write_text("not a calibration")
    (tmp_path / "Config.toml").write_text("[project]\nname = 'x'\n")
    with pytest.raises(SequenceError) as info:
        open_sequence(tmp_path)
    message = str(info.value)
    assert message.startswith(f"{tmp_path}: calibration: 0 calibrations []; ")
    assert "['Calib.txt', 'Config.toml']" in message and "Qualisys .qca.txt" in message
    assert "\n" not in message


QCA = Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "calibration"
QCA = QCA / "qualisys.qca.txt"


def _blank_videos(folder: Path, names: list[str], size: tuple[int, int], frames: int = 2) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(0)
    for name in names:
        writer = cv2.VideoWriter(
            str(folder / f"{name}.mp4"), cv2.VideoWriter_fourcc(*"mp4v"), 60.0, size
        )
        for _ in range(frames):
            writer.write(rng.integers(0, 255, (size[1], size[0], 3), dtype=np.uint8))
        writer.release()


def test_a_qualisys_calibration_in_a_recording_folder(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    """Pose2Sim's layout with the real Qualisys export as calibration/Calib.qca.txt, as the
    lab recording came: two cameras' videos 1080 wide where the calibrated field of view
    is 1088 (read as a crop at the right edge), two at 1088: one rig of mixed sizes."""
    if not QCA.is_file():
        pytest.skip(f"shared calibration data absent: {QCA}")
    names = ["cam01", "cam02", "cam03", "cam04"]
    _blank_videos(tmp_path / "videos", names[:2], (1080, 1920))
    _blank_videos(tmp_path / "videos", names[2:], (1088, 1920))
    (tmp_path / "calibration").mkdir()
    shutil.copy(QCA, tmp_path / "calibration" / "Calib.qca.txt")
    with caplog.at_level(logging.INFO, logger="torchhmc"):
        seq = open_sequence(tmp_path)
    assert seq.rig.names == tuple(names)
    assert seq.rig.image_sizes == ((1080, 1920),) * 2 + ((1088, 1920),) * 2
    assert "cropped by 8 px at the right edge and 0 px at the bottom" in caplog.text
    _same_cameras(seq.rig, load_rig(QCA))
    assert seq.fps == pytest.approx(60.0) and seq.num_frames == 2
    frame = next(seq.frames())
    assert frame.images.shape == (4, 1920, 1088, 3) and frame.present.all()
    assert not frame.images[:2, :, 1080:].any() and frame.images[2:, :, 1080:].any()
    # observed at 1/3 (observe.max_pixels' default): one divisor, each camera its own size
    from torchhmc.observe.observation import observer_for_sequence

    observer = observer_for_sequence({}, seq)
    assert observer.divisor == 3
    assert observer.rig.image_sizes == ((360, 640),) * 2 + ((362, 640),) * 2
    obs = observer.observe(frame)
    assert tuple(obs.silhouette.shape) == (4, 640, 362)
    assert not obs.silhouette[:2, :, 360:].any()


def test_an_hd_recording_tracks_in_the_observers_scaled_cameras(
    tmp_path: Path, source: SequenceFolder
) -> None:
    """The walk's frames upscaled 3x (1920 x 1440) with the calibration scaled to match:
    observed at 1/3 by default, and the tracker's likelihood scores poses in the
    observer's cameras (the full-size rig would put every point 3x off)."""
    from torchhmc.pipeline.settings import TrackerSettings
    from torchhmc.pipeline.tracker import build_tracker

    big = source.rig.scaled(3.0)
    assert big.image_sizes == ((1920, 1440),) * 3
    frames = _frames(source)
    (tmp_path / "background").mkdir()
    for c, name in enumerate(big.names):
        writer = cv2.VideoWriter(
            str(tmp_path / f"{name}.mp4"), cv2.VideoWriter_fourcc(*"mp4v"), 25.0, (1920, 1440)
        )
        for t in range(2):
            writer.write(cv2.resize(frames[t, c], (1920, 1440), interpolation=cv2.INTER_CUBIC))
        writer.release()
        plate = cv2.resize(source.background()[c], (1920, 1440), interpolation=cv2.INTER_CUBIC)
        cv2.imwrite(str(tmp_path / "background" / f"{name}.png"), plate)
    save_rig(big, tmp_path / "Calib.toml")
    seq = open_sequence(tmp_path)
    pelvis = source.ground_truth.joints[0, 0]
    init = tmp_path / "pose.yaml"
    init.write_text(
        f"root_tx: {pelvis[0]:.4f}\nroot_ty: {pelvis[1]:.4f}\nroot_tz: {pelvis[2]:.4f}\n"
    )
    tracker = build_tracker(TrackerSettings(init="file", init_file=init, budget=50), seq)
    assert tracker.observer.rig.image_sizes == ((640, 480),) * 3
    assert tracker.likelihood.rig.image_sizes == ((640, 480),) * 3
    torch.testing.assert_close(tracker.likelihood.rig.K, source.rig.K, atol=1e-4, rtol=0)
    result = tracker.track(seq, stop=2, diagnose=False)
    truth = source.ground_truth
    index = [list(result.names).index(n) for n in truth.names]
    error = np.linalg.norm(result.joints[0][:, index] - truth.joints[:2], axis=-1).mean()
    assert error < 0.2, error  # metres: on the person, not beside them


def test_cameras_without_a_video_are_left_out_with_a_warning(
    tmp_path: Path, source: SequenceFolder, caplog: pytest.LogCaptureFixture
) -> None:
    _write_videos(tmp_path, source, ["cam0", "cam2"], lengths=[1, 1])
    save_rig(source.rig, tmp_path / "Calib.toml")
    with caplog.at_level(logging.WARNING, logger="torchhmc"):
        seq = open_sequence(tmp_path)
    assert seq.rig.names == ("cam0", "cam2")
    _same_cameras(seq.rig, source.rig.subset([0, 2]))
    assert "cameras ['cam1'] have no video and are left out" in caplog.text
    decoded, original = _frames(seq), _frames(source)
    assert _close(decoded[:, 1], original[:1, 1]) < 3.0  # cam2.mp4 holds the second stream
