"""The writer beside the frame loop: every item in order, a bounded queue, its
errors raised in the caller's thread, and the overlay videos it writes whole and
in order."""

from __future__ import annotations

import threading
from pathlib import Path

import numpy as np
import pytest
import torch

from torchhmc.body.model import BodyModel
from torchhmc.camera.rig import Rig
from torchhmc.cues.likelihood import CueSettings
from torchhmc.pipeline import outputs
from torchhmc.pipeline.outputs import LiveOutputs
from torchhmc.pipeline.tracking import FrameRecord
from torchhmc.pipeline.writer import BackgroundWriter
from torchhmc.sequence.loader import Frame


class Broken(Exception):
    """The writer's own failure, to be told apart from anything else."""


def test_items_are_handled_once_each_in_order_and_close_waits_for_all() -> None:
    seen: list[int] = []
    gate = threading.Event()

    def work(item: int) -> None:
        gate.wait(5.0)  # the caller runs ahead until the queue is full
        seen.append(item)

    writer: BackgroundWriter[int] = BackgroundWriter(work, depth=2)
    waiter = threading.Thread(target=lambda: [writer.put(i) for i in range(6)])
    waiter.start()
    waiter.join(0.3)
    assert waiter.is_alive()  # the queue is bounded: put() waits for the worker
    gate.set()
    waiter.join(5.0)
    writer.close()
    assert seen == list(range(6)) and not writer.alive


def test_an_error_in_the_worker_is_raised_in_the_caller_as_itself() -> None:
    done: list[int] = []

    def work(item: int) -> None:
        if item == 2:
            raise Broken(f"item {item}")
        done.append(item)

    writer: BackgroundWriter[int] = BackgroundWriter(work, depth=1)
    with pytest.raises(Broken, match="item 2"):
        for i in range(200):  # some put() after the failure raises it
            writer.put(i)
    writer.abort()
    assert done == [0, 1] and not writer.alive
    late: BackgroundWriter[int] = BackgroundWriter(work, depth=4)
    for i in range(3):
        late.put(i)
    with pytest.raises(Broken):  # failed after the last put(): close() raises it
        late.close()
    with pytest.raises(RuntimeError):
        late.put(9)


def test_abort_drops_what_is_queued() -> None:
    seen: list[int] = []
    gate, holding = threading.Event(), threading.Event()

    def work(item: int) -> None:
        holding.set()
        gate.wait(5.0)
        seen.append(item)

    writer: BackgroundWriter[int] = BackgroundWriter(work, depth=8)
    for i in range(5):
        writer.put(i)
    assert holding.wait(5.0)  # the worker holds item 0 until the gate opens
    stopper = threading.Thread(target=writer.abort)
    stopper.start()
    stopper.join(0.3)
    assert stopper.is_alive()  # abort waits for the item in hand
    gate.set()
    stopper.join(5.0)
    assert seen == [0] and not writer.alive


def _frames(rig: Rig, count: int) -> list[Frame]:
    """Frames whose grey level says their index (20, 40, 60, ...)."""
    w, h = rig.image_sizes[0]
    c = len(rig.names)
    return [
        Frame(i, np.full((c, h, w, 3), 20 * (i + 1), np.uint8), np.ones(c, bool), None, None)
        for i in range(count)
    ]


def _record(model: BodyModel, index: int) -> FrameRecord:
    pose = model.neutral[None].clone()
    return FrameRecord(index, pose, model.joints(pose), torch.ones(1, 2), 100, 0.01)


def _overlays(
    out: Path, model: BodyModel, rig: Rig, depth: int, cues: CueSettings | None = None
) -> LiveOutputs:
    """Overlay videos only (no TensorBoard, no truth) at 25 fps, ``depth`` frames queued."""
    return LiveOutputs(
        out,
        model,
        rig,
        25.0,
        None,
        overlay=True,
        tensorboard=False,
        cues=cues or CueSettings(),
        depth=depth,
    )


def test_the_overlay_videos_hold_every_frame_in_order(
    tmp_path: Path, model: BodyModel, rig: Rig
) -> None:
    from torchhmc.viz.video import video_codec

    av = pytest.importorskip("av")
    live = _overlays(tmp_path, model, rig, 2)
    frames = _frames(rig, 9)
    for frame in frames:
        live(frame, None, _record(model, frame.index))  # type: ignore[arg-type]
    live.close()
    for name in (*rig.names, "mosaic"):
        path = tmp_path / "overlay" / f"{name}.mp4"
        codec, count, _ = video_codec(path)
        assert codec == "h264" and count == len(frames)
    with av.open(str(tmp_path / "overlay" / f"{rig.names[0]}.mp4")) as container:
        levels = [float(np.median(f.to_ndarray(format="gray"))) for f in container.decode(video=0)]
    np.testing.assert_allclose(levels, [20 * (i + 1) for i in range(len(frames))], atol=6)


def test_a_failing_overlay_writer_fails_the_run_and_leaves_no_video(
    tmp_path: Path, model: BodyModel, rig: Rig, monkeypatch: pytest.MonkeyPatch
) -> None:
    real = outputs.H264Writer.write

    def write(self: outputs.H264Writer, image: np.ndarray) -> None:
        if self.frames == 3:
            raise Broken("disk full")
        real(self, image)

    monkeypatch.setattr(outputs.H264Writer, "write", write)
    live = _overlays(tmp_path, model, rig, 2)
    with pytest.raises(Broken, match="disk full"):
        for frame in _frames(rig, 8):
            live(frame, None, _record(model, frame.index))  # type: ignore[arg-type]
        live.close()  # the last frames' failure is raised here
    live.close(completed=False)  # what the app does on the way out: nothing raised again
    assert not list((tmp_path / "overlay").glob("*.mp4"))


def test_a_writer_failing_after_the_last_frame_fails_finish_and_keeps_no_video(
    tmp_path: Path, model: BodyModel, rig: Rig, monkeypatch: pytest.MonkeyPatch
) -> None:
    real = outputs.H264Writer.write

    def write(self: outputs.H264Writer, image: np.ndarray) -> None:
        if self.frames == 4:
            raise Broken("disk full")
        real(self, image)

    monkeypatch.setattr(outputs.H264Writer, "write", write)
    live = _overlays(tmp_path, model, rig, 8)
    for frame in _frames(rig, 5):  # the queue takes them all: the failure comes later
        live(frame, None, _record(model, frame.index))  # type: ignore[arg-type]
    with pytest.raises(Broken, match="disk full"):
        live.finish({}, 1.0, None)
    live.close()  # the app's finally: the failed run keeps no video
    assert not list((tmp_path / "overlay").glob("*.mp4"))


@pytest.mark.parametrize("placement", ["image", "world"])
def test_the_overlay_places_the_cones_as_the_cues_score_them(
    tmp_path: Path, model: BodyModel, rig: Rig, monkeypatch: pytest.MonkeyPatch, placement: str
) -> None:
    pytest.importorskip("av")
    real = outputs.project_cones
    used: list[str] = []

    def project_cones(*args, **kwargs):
        used.append(kwargs["placement"])
        return real(*args, **kwargs)

    monkeypatch.setattr(outputs, "project_cones", project_cones)
    live = _overlays(tmp_path, model, rig, 2, CueSettings(placement=placement))
    for frame in _frames(rig, 2):
        live(frame, None, _record(model, frame.index))  # type: ignore[arg-type]
    live.close()
    assert used == [placement, placement]
