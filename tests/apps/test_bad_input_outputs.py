"""The output policy (torchhmc.atomic) and interrupted runs: nothing lost, nothing mixed.

A staged folder replaces ``out`` whole or not at all; torchhmc removes only
folders it marked; a study folder is claimed once and resumed; Ctrl-C or
SIGTERM during ``torchhmc-track`` keeps the frames done (a subprocess test,
marked slow; the signal handling itself is tested in-process).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import pytest

from torchhmc.apps.common import stop_requests
from torchhmc.atomic import MARKER, StagedFolder, claim_folder, is_ours, marker_of
from torchhmc.errors import InputError


def _stage(out: Path, files: dict[str, str], overwrite: bool = False) -> Path:
    staged = StagedFolder(out, "track", overwrite)
    for name, text in files.items():
        (staged.path / name).parent.mkdir(parents=True, exist_ok=True)
        (staged.path / name).write_text(text)
    return staged.commit()


def test_overwrite_replaces_the_whole_folder_never_a_mix(tmp_path: Path) -> None:
    out = tmp_path / "run"
    _stage(out, {"estimates.npz": "first", "overlay/cam0.mp4": "old video"})
    assert marker_of(out) == {
        "kind": "track",
        "state": "complete",
        "note": "made by torchhmc; it may replace this folder",
    }
    with pytest.raises(InputError, match="exists and is not empty; pass overwrite=true"):
        StagedFolder(out, "track", overwrite=False)
    _stage(out, {"estimates.npz": "second"}, overwrite=True)  # a rerun with overlay=false
    assert (out / "estimates.npz").read_text() == "second"
    assert not (out / "overlay").exists()  # the old run's overlays went with it
    # no .partial, no .old: only the one-writer lock, hidden, stays beside it
    assert sorted(p.name for p in tmp_path.iterdir()) == [".run.partial.lock", "run"]


def test_a_staged_folder_not_committed_leaves_out_as_it_was(tmp_path: Path) -> None:
    out = tmp_path / "run"
    _stage(out, {"a.txt": "kept"})
    staged = StagedFolder(out, "track", overwrite=True)
    (staged.path / "a.txt").write_text("half")
    assert (out / "a.txt").read_text() == "kept"  # a crash here changes nothing in out
    assert marker_of(staged.path)["state"] == "unfinished"
    staged.release()  # the process that crashed: its lock went with it
    # a user's mistake found after staging leaves nothing behind
    with pytest.raises(InputError), StagedFolder(out, "track", overwrite=True):
        raise InputError("x", "y", "z")
    assert not staged.path.exists() and (out / "a.txt").read_text() == "kept"


def test_only_marked_folders_are_ever_removed(tmp_path: Path) -> None:
    user = tmp_path / "mine"
    user.mkdir()
    (user / "notes.txt").write_text("mine")
    with pytest.raises(InputError, match="was not made by torchhmc"):
        StagedFolder(user, "track", overwrite=True)
    fake = tmp_path / "fake"
    fake.mkdir()
    (fake / MARKER).write_text("not json")  # a marker must be torchhmc's own record
    assert not is_ours(fake)
    with pytest.raises(InputError, match="was not made by torchhmc"):
        StagedFolder(fake, "track", overwrite=True)
    for suffix in (".partial", ".old"):
        sibling = tmp_path / f"run{suffix}"
        sibling.mkdir()
        (sibling / "thesis.txt").write_text("years")
        with pytest.raises(InputError, match=f"run{suffix} beside it is not torchhmc's"):
            StagedFolder(tmp_path / "run", "track", overwrite=False)
        assert (sibling / "thesis.txt").read_text() == "years"
        sibling.rename(tmp_path / f"kept{suffix}")
    (tmp_path / "afile").write_text("x")
    with pytest.raises(InputError, match="is a file"):
        StagedFolder(tmp_path / "afile", "track", overwrite=True)
    assert (user / "notes.txt").read_text() == "mine" and (tmp_path / "afile").read_text() == "x"


def test_overwrite_replaces_only_its_own_kind(tmp_path: Path) -> None:
    seq = tmp_path / "seq"
    staged = StagedFolder(seq, "sequence", overwrite=False)
    (staged.path / "metadata.json").write_text("{}")
    staged.commit()
    with pytest.raises(InputError, match="holds a torchhmc sequence, not a track"):
        StagedFolder(seq, "track", overwrite=True)
    assert (seq / "metadata.json").exists()


def test_a_study_folder_is_claimed_once_and_resumed(tmp_path: Path) -> None:
    study = tmp_path / "study"
    (study / "hydra").mkdir(parents=True)  # what Hydra made for this launch
    assert claim_folder(study, "study", allowed=("hydra",)) == study
    (study / "records").mkdir()
    (study / "records" / "a.json").write_text("{}")
    claim_folder(study, "study", allowed=("hydra",))  # resumed: nothing removed
    assert (study / "records" / "a.json").read_text() == "{}"
    user = tmp_path / "mine"
    user.mkdir()
    (user / "notes.txt").write_text("mine")
    with pytest.raises(InputError, match="is not empty and is not a torchhmc study"):
        claim_folder(user, "study", allowed=("hydra",))
    assert not (user / MARKER).exists()
    run = _stage(tmp_path / "run", {"a": "b"})
    with pytest.raises(InputError, match="holds a torchhmc track, expected a study"):
        claim_folder(run, "study")


def test_the_first_signal_asks_to_stop_the_second_stops_at_once() -> None:
    before = signal.getsignal(signal.SIGINT)
    with stop_requests() as stopped:
        assert not stopped
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(0.05)
        assert stopped and stopped.name == "SIGTERM"
        with pytest.raises(KeyboardInterrupt):
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.05)
    assert signal.getsignal(signal.SIGINT) is before


SYNTH = ("seconds=8", "fit_fps=0", "progress=false")
# A budget and a length that keep the 200 frames tracking well past the signal on one
# thread (at 60 the whole run was over, interpreter shutdown and all, before the signal
# came; 100 frames at 2000 were 93 done after the 4 s on a quiet machine, and all of them
# on a quicker one).
TRACK = ("budget=2000", "progress=false")


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_an_interrupted_track_keeps_the_frames_done(tmp_path: Path, sig: signal.Signals) -> None:
    env = {**os.environ, "OMP_NUM_THREADS": "1", "NUMBA_NUM_THREADS": "1"}
    seq, out = tmp_path / "seq", tmp_path / "run"
    made = subprocess.run(
        [sys.executable, "-m", "torchhmc.apps.synth", "motion=walking", f"out={seq}", *SYNTH],
        capture_output=True,
        text=True,
        env=env,
        timeout=600,
    )
    assert made.returncode == 0, made.stderr
    run = subprocess.Popen(
        [sys.executable, "-m", "torchhmc.apps.track", f"data={seq}", f"out={out}", *TRACK],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    partial = out.with_name("run.partial")
    deadline = time.time() + 300
    while not (partial / "overlay").is_dir() and time.time() < deadline:
        time.sleep(0.2)
    time.sleep(4.0)  # a few frames
    run.send_signal(sig)
    _, stderr = run.communicate(timeout=300)
    assert run.returncode == 130, stderr
    lines = [line for line in stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith(f"interrupted ({sig.name})"), stderr
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["partial"] is True and metrics["stopped_by"] == sig.name
    done = metrics["frames"]
    assert 1 <= done < metrics["frames_asked"] == 200
    estimates = np.load(out / "estimates.npz")
    assert estimates["joints"].shape[1] == done
    np.testing.assert_array_equal(estimates["frames"], np.arange(done))
    for name in ("cam0", "cam1", "cam2"):  # closed properly: readable to the last frame
        video = cv2.VideoCapture(str(out / "overlay" / f"{name}.mp4"))
        assert int(video.get(cv2.CAP_PROP_FRAME_COUNT)) == done
        count = 0
        while video.read()[0]:
            count += 1
        assert count == done
    assert not partial.exists()


def _tiny_sequence(out: Path, frames: int, white_camera: int | None = None) -> None:
    from torchhmc.camera.calibration import load_rig
    from torchhmc.sequence import format as fmt
    from torchhmc.sequence.writer import SequenceWriter

    rig = load_rig("trinocular")
    w, h = rig.image_sizes[0]
    with SequenceWriter(out, rig, 25.0, video="png") as writer:
        for t in range(frames):
            images = np.zeros((3, h, w, 3), np.uint8)
            images[..., 1] = np.arange(w, dtype=np.uint8)
            images[:, 100:200, 100 + t : 200 + t] = 250
            if white_camera is not None:
                images[white_camera] = 255
            writer.write_frame(images)
        truth = fmt.GroundTruth(
            np.zeros((frames, 2, 3), np.float32), ("a", "b"), 25.0, np.arange(frames)
        )
        writer.finish(truth, {})


def test_blank_frames_are_warned_about_once_per_camera(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    from torchhmc.sequence.loader import open_sequence

    _tiny_sequence(tmp_path / "seq", 3, white_camera=1)
    with caplog.at_level("WARNING", logger="torchhmc"):
        frames = list(open_sequence(tmp_path / "seq").frames())
    assert len(frames) == 3
    warned = [r.getMessage() for r in caplog.records if "one flat colour" in r.getMessage()]
    assert len(warned) == 1 and "camera cam1, frame 0" in warned[0], warned


def test_a_shorter_truth_is_refused_unless_the_frames_fit_inside_it(tmp_path: Path) -> None:
    from torchhmc.errors import SequenceError
    from torchhmc.sequence import format as fmt
    from torchhmc.sequence.loader import open_sequence

    _tiny_sequence(tmp_path / "seq", 4)
    truth = fmt.read_ground_truth(tmp_path / "seq" / fmt.GROUND_TRUTH)
    fmt.write_ground_truth(
        tmp_path / "seq" / fmt.GROUND_TRUTH,
        fmt.GroundTruth(truth.joints[:3], truth.names, 25.0, np.arange(3)),
    )
    seq = open_sequence(tmp_path / "seq")
    seq.check_truth_covers(0, 3)  # frames=3 fits inside the truth
    seq.check_truth_covers(1, 3)
    with pytest.raises(SequenceError, match=r"ground_truth.npz: joints: 3 frames .* frames=N"):
        seq.check_truth_covers(0, 4)
    # a truth longer than the videos, or out of order, is an error at open
    fmt.write_ground_truth(
        tmp_path / "seq" / fmt.GROUND_TRUTH,
        fmt.GroundTruth(np.zeros((5, 2, 3), np.float32), truth.names, 25.0, np.arange(5)),
    )
    with pytest.raises(SequenceError, match="5 frames for 4 video frames"):
        open_sequence(tmp_path / "seq")
    fmt.write_ground_truth(
        tmp_path / "seq" / fmt.GROUND_TRUTH,
        fmt.GroundTruth(truth.joints, truth.names, 25.0, np.array([0, 2, 1, 3])),
    )
    with pytest.raises(SequenceError, match=r"frames: expected 0\.\.3 in order"):
        open_sequence(tmp_path / "seq")


def test_the_clip_is_resampled_alone_with_the_numbers_of_the_whole() -> None:
    """Bounded memory: only the clip's frames are made, equal to those rows of the whole."""
    from torchhmc.motion.resample import resample, resampled_length
    from torchhmc.motion.types import Motion

    rng = np.random.default_rng(3)
    motion = Motion(rng.normal(size=(241, 4, 3)), ("a", "b", "c", "d"), (-1, 0, 1, 2), 120.0, "m")
    whole = resample(motion, 25.0)
    assert len(whole.positions) == resampled_length(motion, 25.0) == 51
    for first, count in ((0, 51), (7, 10), (40, 100), (51, 3)):
        part = resample(motion, 25.0, first, count)
        np.testing.assert_array_equal(part.positions, whole.positions[first : first + count])


def test_nothing_outside_a_marked_folder_is_removed(tmp_path: Path) -> None:
    """A job's leftovers are removed only inside the marked study folder (issue #25: a
    label with '..' led the removal of a killed job's TensorBoard folder to a user's)."""
    from torchhmc.atomic import mark, remove_inside

    study, victim = tmp_path / "study", tmp_path / "victim"
    (study / "tensorboard" / "job").mkdir(parents=True)
    victim.mkdir()
    (victim / "thesis.txt").write_text("years")
    with pytest.raises(InputError, match=r"has no \.torchhmc marker"):
        remove_inside(study / "tensorboard" / "job", study)
    mark(study, "study")
    with pytest.raises(InputError, match="lies outside"):
        remove_inside(study / "tensorboard" / "x" / ".." / ".." / ".." / "victim", study)
    with pytest.raises(InputError, match="lies outside"):
        remove_inside(study, study)
    (study / "link").symlink_to(victim)
    with pytest.raises(InputError, match="lies outside"):
        remove_inside(study / "link", study)
    assert (victim / "thesis.txt").read_text() == "years"
    remove_inside(study / "tensorboard" / "job", study)
    assert not (study / "tensorboard" / "job").exists() and (study / "tensorboard").is_dir()


def test_one_writer_per_out(tmp_path: Path) -> None:
    """A second writer of one out= is refused, naming the first, and leaves its files alone
    (issue #25: two torchhmc-track on one out= mixed their files)."""
    out = tmp_path / "run"
    first = StagedFolder(out, "track", overwrite=False)
    (first.path / "estimates.npz").write_text("first")
    with pytest.raises(
        InputError, match=rf"another torchhmc process is writing it \(pid {os.getpid()} on "
    ):
        StagedFolder(out, "track", overwrite=True)
    assert (first.path / "estimates.npz").read_text() == "first"
    assert marker_of(first.path)["holder"]["pid"] == os.getpid()
    first.commit()
    second = StagedFolder(out, "track", overwrite=True)  # the lock went with the commit
    second.discard()
    with StagedFolder(out, "track", overwrite=True) as third:  # and with a given-up one
        pass
    assert third.path.exists() and (out / "estimates.npz").read_text() == "first"
    StagedFolder(out, "track", overwrite=True).discard()


def test_an_interrupted_staged_folder_leaves_nothing(tmp_path: Path) -> None:
    """Ctrl-C or SIGTERM while a synth or draw writes: OUT as it was, no marked .partial."""
    out = tmp_path / "seq"
    with pytest.raises(KeyboardInterrupt), StagedFolder(out, "sequence", overwrite=False) as s:
        (s.path / "half.png").write_text("x")
        raise KeyboardInterrupt
    assert sorted(p.name for p in tmp_path.iterdir() if not p.name.endswith(".lock")) == []


def test_sigterm_stops_an_app_as_ctrl_c_does(capsys: pytest.CaptureFixture) -> None:
    """Every app: SIGTERM is one line and status 130, as SIGINT (issue #25: 143, no line)."""
    from torchhmc.apps.common import user_errors_exit

    before = signal.getsignal(signal.SIGTERM)

    @user_errors_exit
    def task() -> None:
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(5)
        raise AssertionError("not stopped")

    with pytest.raises(SystemExit) as stopped:
        task()
    assert stopped.value.code == 130
    lines = capsys.readouterr().err.splitlines()
    assert lines == ["interrupted (SIGTERM): nothing was completed or replaced"], lines
    assert signal.getsignal(signal.SIGTERM) is before


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_an_interrupted_synth_leaves_nothing(tmp_path: Path, sig: signal.Signals) -> None:
    """Ctrl-C or SIGTERM while synth renders: status 130, one line, no marked .partial."""
    env = {**os.environ, "OMP_NUM_THREADS": "1", "NUMBA_NUM_THREADS": "1"}
    out = tmp_path / "seq"
    run = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "torchhmc.apps.synth",
            f"out={out}",
            "seconds=40",  # 1000 frames: still rendering when the signal comes, however quick
            "fit_fps=0",
            "progress=false",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    partial = tmp_path / "seq.partial"
    deadline = time.time() + 300
    while not (partial / "calibration").exists() and time.time() < deadline:
        time.sleep(0.2)
    time.sleep(1.0)
    assert run.poll() is None, "synth finished before the signal: render a longer clip"
    run.send_signal(sig)
    _, stderr = run.communicate(timeout=300)
    lines = [line for line in stderr.splitlines() if line.strip()]
    assert run.returncode == 130 and len(lines) == 1, stderr
    assert lines[0].startswith(f"interrupted ({sig.name})"), stderr
    assert not out.exists() and not partial.exists()


def _damaged_video_sequence(out: Path, frames: int = 10) -> None:
    """An mp4 sequence without truth whose cam1 video has damaged bytes (header intact):
    OpenCV decodes some of its frames, not others."""
    from torchhmc.camera.calibration import load_rig
    from torchhmc.sequence import format as fmt
    from torchhmc.sequence.writer import SequenceWriter

    rig = load_rig("trinocular")
    w, h = rig.image_sizes[0]
    with SequenceWriter(out, rig, 25.0, video="mp4") as writer:
        for t in range(frames):
            images = np.zeros((3, h, w, 3), np.uint8)
            images[..., 1] = np.arange(w, dtype=np.uint8)
            images[:, 100:300, 250 + 5 * t : 350 + 5 * t] = 250
            writer.write_frame(images)
        writer.finish(None, {})
    video = out / fmt.VIDEO / "cam1.mp4"
    data = bytearray(video.read_bytes())
    first, size = int(len(data) * 0.3), int(len(data) * 0.4)
    data[first : first + size] = np.random.default_rng(0).bytes(size)
    video.write_bytes(bytes(data))


def test_frames_a_camera_could_not_decode_are_said_and_counted(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    """Issue #25: a damaged video dropped a camera for 7 of 10 frames with no word in the
    log or metrics.json; now one warning per camera at the first, and the count per
    camera in metrics.json (missing_images) and in the log at the end."""
    from app_runner import run_app

    from torchhmc.sequence.loader import MissingImages, open_sequence

    seq = tmp_path / "seq"
    _damaged_video_sequence(seq)
    with caplog.at_level("WARNING", logger="torchhmc"):
        frames = list(open_sequence(seq).frames())
    lost = sum(not f.present[1] for f in frames)
    assert 1 <= lost < 10 and all(f.present[0] and f.present[2] for f in frames)
    warned = [r.getMessage() for r in caplog.records if "no image could be read" in r.getMessage()]
    assert len(warned) == 1 and "camera cam1" in warned[0], warned
    counted = MissingImages(("cam0", "cam1", "cam2"))
    for frame in frames:
        counted.add(frame)
    assert counted.counts == {"cam0": 0, "cam1": lost, "cam2": 0}
    pose = tmp_path / "pose.yaml"
    pose.write_text("root_tz: 0.9\n")
    done = run_app(
        "torchhmc.apps.track",
        f"data={seq}",
        f"out={tmp_path / 'run'}",
        "init=file",
        f"init_file={pose}",
        "budget=30",
        "frames=6",
        "overlay=false",
        "plot=false",
        "tensorboard=false",
        "progress=false",
    )
    # from a pose that is no fit to this scene the fit check may say so (exit 2); the run
    # is kept either way, and its counts are what this test reads
    fit_poor = done.returncode == 2 and ": fit: poor:" in done.stderr
    assert done.returncode == 0 or fit_poor, done.stderr[-2000:]
    metrics = json.loads((tmp_path / "run" / "metrics.json").read_text())
    expected = sum(not f.present[1] for f in frames[:6])
    assert expected >= 1
    assert metrics["missing_images"] == {"cam0": 0, "cam1": expected, "cam2": 0}
    assert f"frames without an image: cam1 {expected} of 6" in done.stdout + done.stderr


def test_a_stop_after_the_last_frame_leaves_a_complete_run(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Issue #25: Ctrl-C once the last frame was tracked marked a complete run partial."""
    from app_runner import run_app

    import torchhmc.apps.track as track_app
    from torchhmc.sequence.loader import MissingImages

    class StopAtTheLast(MissingImages):
        def add(self, frame) -> None:  # type: ignore[no-untyped-def]
            super().add(frame)
            if frame.index == 2:  # the last of frames=3: the signal lands during it
                os.kill(os.getpid(), signal.SIGTERM)
                time.sleep(0.05)

    monkeypatch.setattr(track_app, "MissingImages", StopAtTheLast)
    seq = tmp_path / "seq"
    _damaged_video_sequence(seq, frames=4)
    pose = tmp_path / "pose.yaml"
    pose.write_text("root_tz: 0.9\n")
    done = run_app(
        "torchhmc.apps.track",
        f"data={seq}",
        f"out={tmp_path / 'run'}",
        "init=file",
        f"init_file={pose}",
        "budget=30",
        "frames=3",
        "overlay=false",
        "plot=false",
        "tensorboard=false",
        "progress=false",
    )
    assert done.returncode == 130, done.stderr[-2000:]
    assert "interrupted (SIGTERM) after the last frame: the run is complete" in done.stderr
    metrics = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert metrics["partial"] is False and metrics["frames"] == 3


@pytest.mark.slow
def test_a_stop_during_the_smoothing_passes_keeps_the_tracked_run(tmp_path: Path) -> None:
    """smooth=passes:K: Ctrl-C once the frames are tracked and the passes run keeps the
    whole filtered run (not partial), says it is not smoothed, and writes no smoothed
    estimate; exit 130."""
    env = {**os.environ, "OMP_NUM_THREADS": "1", "NUMBA_NUM_THREADS": "1"}
    seq, out = tmp_path / "seq", tmp_path / "run"
    made = subprocess.run(
        [sys.executable, "-m", "torchhmc.apps.synth", "motion=walking", f"out={seq}",
         "seconds=2", "fit_fps=0", "progress=false"],
        capture_output=True, text=True, env=env, timeout=600,
    )  # fmt: skip
    assert made.returncode == 0, made.stderr
    run = subprocess.Popen(
        [sys.executable, "-m", "torchhmc.apps.track", f"data={seq}", f"out={out}",
         "budget=200", "smooth=passes:60", "overlay=false", "tensorboard=false"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env,
    )  # fmt: skip
    assert run.stderr is not None
    seen = b""
    deadline = time.time() + 300
    while b"smooth passes:60" not in seen and time.time() < deadline:
        chunk = os.read(run.stderr.fileno(), 4096)  # the progress bars, as they come
        if not chunk:
            break
        seen += chunk
    assert b"smooth passes:60" in seen, seen[-2000:]
    run.send_signal(signal.SIGINT)
    _, rest = run.communicate(timeout=300)
    stderr = (seen + rest).decode(errors="replace")
    assert run.returncode == 130, stderr[-2000:]
    assert "after the last frame" in stderr and "not smoothed (passes:60 was stopped)" in stderr
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["partial"] is False and metrics["stopped_by"] == "SIGINT"
    assert metrics["smooth"] == "passes:60" and "smoothed_mean_joint_error_mm" not in metrics
    estimates = np.load(out / "estimates.npz")
    assert estimates["joints"].shape[1] == 50 and "smoothed_joints" not in estimates.files
    assert not (out / "export" / "smoothed").exists()
