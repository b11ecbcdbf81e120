"""Observations: shapes, samples, determinism, grey sources, bodytrack's given masks, config."""

from __future__ import annotations

import logging
from functools import lru_cache
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch
import yaml
from observe_scenes import iou, make_scene

from torchhmc.camera.calibration import load_rig
from torchhmc.errors import InputError
from torchhmc.observe.background import BackgroundModel, SegmentKnobs
from torchhmc.observe.edges import EdgeKnobs
from torchhmc.observe.observation import (
    KNOBS,
    Observation,
    Observer,
    check_config,
    learning_frames,
    observer_for_sequence,
    observer_from_config,
)
from torchhmc.observe.skin import SkinKnobs
from torchhmc.resources import config_file
from torchhmc.sequence.loader import Frame, open_sequence
from torchhmc.sequence.writer import SequenceWriter


@lru_cache(maxsize=1)
def three_cameras() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Plates (3, H, W, 3), images (3, H, W, 3) and true silhouettes (3, H, W) of three scenes."""
    scenes = [make_scene(seed) for seed in (0, 1, 2)]
    return (
        np.stack([s.plate for s in scenes]),
        np.stack([s.image for s in scenes]),
        np.stack([s.foreground for s in scenes]),
    )


def frame(index: int = 0, present: tuple[bool, ...] = (True, True, True)) -> Frame:
    _, images, truth = three_cameras()
    return Frame(index, images, np.array(present), truth, None)


def test_observation_shapes_and_dtypes() -> None:
    plates, _, truth = three_cameras()
    observer = observer_from_config({"num_samples": 300, "max_blobs": 5}, plates, colour=True)
    obs = observer.observe(frame(4))
    assert isinstance(obs, Observation) and obs.index == 4 and obs.num_cameras == 3
    assert obs.image_size == (640, 480) and obs.skin_enabled
    expected = {
        "silhouette": ((3, 480, 640), torch.bool),
        "foreground_samples": ((3, 300, 2), torch.float32),
        "foreground_valid": ((3, 300), torch.bool),
        "blob_centres": ((3, 5, 2), torch.float32),
        "blob_areas": ((3, 5), torch.float32),
        "blob_valid": ((3, 5), torch.bool),
        "present": ((3,), torch.bool),
    }
    for name, (shape, dtype) in expected.items():
        value = getattr(obs, name)
        assert tuple(value.shape) == shape and value.dtype == dtype, name
    for cam in range(3):
        assert iou(obs.silhouette[cam].numpy(), truth[cam]) > 0.9
    # Face and both hands in every view (the scenes' skin is inside the silhouette).
    assert (obs.blob_valid.sum(1) >= 3).all()
    moved = obs.to("meta")
    assert moved.silhouette.device.type == "meta" and moved.blob_valid.device.type == "meta"
    assert moved.image_size == obs.image_size and obs.device.type == "cpu"


def test_samples_lie_inside_the_silhouette_without_repeats() -> None:
    plates, _, _ = three_cameras()
    obs = observer_from_config({}, plates, colour=True).observe(frame())
    assert obs.foreground_valid.all()
    for cam in range(3):
        xy = obs.foreground_samples[cam].long()
        assert (obs.foreground_samples[cam] == xy.float()).all()  # pixel centres
        assert obs.silhouette[cam][xy[:, 1], xy[:, 0]].all()
        flat = xy[:, 1] * 640 + xy[:, 0]
        assert len(torch.unique(flat)) == len(flat)
        # Stratified: the samples reach from the head to the feet.
        rows = torch.nonzero(obs.silhouette[cam])[:, 0]
        assert xy[:, 1].min() - rows.min() < 10 and rows.max() - xy[:, 1].max() < 10


def test_small_silhouettes_are_padded() -> None:
    masks = np.zeros((2, 48, 64), bool)
    masks[0, 10:15, 20:30] = True  # 50 pixels
    images = np.zeros((2, 48, 64, 3), np.uint8)
    observer = Observer(segmentation="given", skin=None, num_samples=80)
    obs = observer.observe(Frame(0, images, np.array([True, True]), masks, None))
    assert obs.foreground_valid[0].sum() == 50 and not obs.foreground_valid[1].any()
    picked = obs.foreground_samples[0][obs.foreground_valid[0]].long()
    assert masks[0][picked[:, 1].numpy(), picked[:, 0].numpy()].all()
    assert (obs.foreground_samples[0][50:] == 0).all() and (obs.foreground_samples[1] == 0).all()
    assert not obs.skin_enabled and not obs.blob_valid.any()


def test_the_observer_makes_only_the_layers_asked_for() -> None:
    """What the cues need and nothing else: no foreground samples, edge maps or skin
    blobs unless asked for (each costs time per frame), and what is made is the same
    as when every layer is; a layer it cannot make is one InputError."""
    plates, _, _ = three_cameras()
    everything = observer_from_config({"edges": True}, plates, colour=True).observe(frame(2))
    assert everything.foreground_samples is not None and everything.edges is not None
    bare = observer_from_config({"edges": True}, plates, colour=True, layers=())
    assert bare.layers == {"silhouette"}
    obs = bare.observe(frame(2))
    assert obs.foreground_samples is None and obs.foreground_valid is None
    assert obs.edges is None and not obs.skin_enabled and not obs.blob_valid.any()
    assert torch.equal(obs.silhouette, everything.silhouette)
    asked = observer_from_config(
        {"edges": True}, plates, colour=True, layers={"edges", "foreground_samples"}
    ).observe(frame(2))
    assert torch.equal(asked.edges, everything.edges)
    assert torch.equal(asked.foreground_samples, everything.foreground_samples)
    assert not asked.blob_valid.any()
    with_skin = observer_from_config({}, plates, colour=True, layers={"skin_blobs"})
    assert torch.equal(with_skin.observe(frame(2)).blob_centres, everything.blob_centres)
    with pytest.raises(InputError, match=r"observe: cannot make the layer 'edges' \(expected"):
        observer_from_config({"edges": False}, plates, colour=True, layers={"edges"})
    with pytest.raises(InputError, match=r"observe: cannot make the layer 'depth'"):
        observer_from_config({}, plates, colour=True, layers={"depth"})


def test_deterministic_for_a_fixed_seed() -> None:
    plates, _, _ = three_cameras()
    a = observer_from_config({"seed": 3}, plates, colour=True)
    b = observer_from_config({"seed": 3}, plates, colour=True)
    c = observer_from_config({"seed": 4}, plates, colour=True)
    a.observe(frame(0))  # history must not matter: samples hang on (seed, index) only
    first, second, other = a.observe(frame(1)), b.observe(frame(1)), c.observe(frame(1))
    assert torch.equal(first.foreground_samples, second.foreground_samples)
    assert torch.equal(first.silhouette, second.silhouette)
    assert torch.equal(first.blob_centres, second.blob_centres)
    assert not torch.equal(first.foreground_samples, other.foreground_samples)
    assert not torch.equal(first.foreground_samples, a.observe(frame(2)).foreground_samples)


def test_absent_camera_is_marked_absent() -> None:
    plates, _, _ = three_cameras()
    obs = observer_from_config({}, plates, colour=True).observe(frame(0, (True, False, True)))
    assert obs.present.tolist() == [True, False, True]
    assert obs.silhouette[1].sum() == 0 and not obs.foreground_valid[1].any()
    assert not obs.blob_valid[1].any() and obs.blob_valid[0].any()
    # A camera whose plate is missing has no model: absent too, though it has an image.
    model = BackgroundModel.from_plates(plates, SegmentKnobs(), present=np.array([1, 1, 0], bool))
    obs = Observer(background=model, skin=SkinKnobs()).observe(frame())
    assert obs.present.tolist() == [True, True, False]


def test_bodytrack_given_masks_and_grey_note(
    bodytrack: Path, caplog: pytest.LogCaptureFixture
) -> None:
    seq = open_sequence(bodytrack)
    observer = observer_from_config({"segmentation": "given"}, None, seq.colour)
    first = next(seq.frames())
    with caplog.at_level(logging.INFO, logger="torchhmc"):
        obs = observer.observe(first)
        again = observer.observe(first)
    for cam in range(4):
        fg = cv2.imread(str(bodytrack / f"FG{cam + 1}" / "image0000.bmp"), cv2.IMREAD_GRAYSCALE)
        assert np.array_equal(obs.silhouette[cam].numpy(), fg > 127)
    assert obs.present.all() and obs.image_size == (640, 480)
    assert not obs.skin_enabled and not again.skin_enabled and not obs.blob_valid.any()
    notes = [r for r in caplog.records if "skin" in r.getMessage()]
    assert len(notes) == 1 and "grey" in notes[0].getMessage()
    assert obs.foreground_valid.all()
    xy = obs.foreground_samples.long()
    for cam in range(4):
        assert obs.silhouette[cam][xy[cam, :, 1], xy[cam, :, 0]].all()


def test_grey_images_found_by_their_channels(
    bodytrack: Path, caplog: pytest.LogCaptureFixture
) -> None:
    first = next(open_sequence(bodytrack).frames())
    observer = observer_from_config({"segmentation": "given"}, None, colour=True)
    with caplog.at_level(logging.INFO, logger="torchhmc"):
        obs = observer.observe(first)
        observer.observe(first)
    assert not obs.skin_enabled
    assert len([r for r in caplog.records if "skin" in r.getMessage()]) == 1


def test_missing_masks_and_missing_background_name_the_option() -> None:
    plates, _, _ = three_cameras()
    given = observer_from_config({"segmentation": "given"}, None, colour=True)
    no_masks = Frame(0, plates, np.ones(3, bool), None, None)
    with pytest.raises(InputError, match=r"observe\.segmentation") as info:
        given.observe(no_masks)
    assert info.value.field == "observe.segmentation"
    assert info.value.source == "conf/observe/default.yaml"
    with pytest.raises(InputError, match=r"observe\.segmentation"):
        observer_from_config({}, None, colour=True)
    with pytest.raises(InputError, match=r"observe\.segmentation"):
        Observer(segmentation="background", background=None)


@pytest.mark.parametrize(
    ("key", "value"),
    [
        ("segmentaton", "given"),
        ("segmentation", "magic"),
        ("model", "knn"),
        ("threshold", "high"),
        ("threshold", -1.0),
        ("noise_sigma", float("nan")),
        ("shadow_min_ratio", 1.5),
        ("gain_compensation", 1),
        ("open_px", 2.5),
        ("skin", "yes"),
        ("skin_cr", [180, 140]),
        ("skin_cb", [77]),
        ("skin_y", [0.5, 200]),
        ("max_blobs", 0),
        ("num_samples", True),
        ("seed", -1),
        ("max_pixels", -5),
        ("max_pixels", 100),
        ("max_pixels", 3.5e5),
        ("max_pixels", True),
        ("max_pixels", "vga"),
    ],
)
def test_bad_config_names_the_key(key: str, value: object) -> None:
    with pytest.raises(InputError) as info:
        observer_from_config({key: value}, None, colour=True, source="conf/observe/mine.yaml")
    assert info.value.field == f"observe.{key}"
    assert info.value.source == "conf/observe/mine.yaml"
    assert "expected" in str(info.value)


def test_shipped_config_has_every_knob_and_matches_the_defaults() -> None:
    shipped = yaml.safe_load(config_file("observe", "default").read_text())
    assert tuple(shipped) == KNOBS
    values = check_config({})
    segment, skin = SegmentKnobs(), SkinKnobs()
    for name in ("model", "threshold", "noise_sigma", "chroma_threshold", "shadow_min_ratio"):
        assert values[name] == getattr(segment, name), name
    for name in ("gain_compensation", "open_px", "close_px", "hole_area", "min_area"):
        assert values[name] == getattr(segment, name), name
    assert (values["skin_y"], values["skin_cr"], values["skin_cb"]) == (skin.y, skin.cr, skin.cb)
    assert values["min_blob_area"] == skin.min_blob_area
    assert values["max_blobs"] == skin.max_blobs and values["skin_open_px"] == skin.open_px
    assert check_config({"max_blobs": 7})["max_blobs"] == 7
    edges = EdgeKnobs()
    assert (values["edge_dilate_px"], values["edge_blur_px"], values["edge_percentile"]) == (
        edges.dilate_px,
        edges.blur_px,
        edges.percentile,
    )


def test_observer_for_a_sequence_with_and_without_plates(tmp_path: Path) -> None:
    rig = load_rig("trinocular")
    room = [make_scene(40 + c, room=50 + c) for c in range(3)]
    with SequenceWriter(tmp_path / "plates", rig, 25.0, video="png") as writer:
        writer.write_background(np.stack([s.plate for s in room]))
        writer.write_frame(np.stack([s.image for s in room]))
        writer.finish(None, {"source": "test"})
    seq = open_sequence(tmp_path / "plates")
    obs = observer_for_sequence({}, seq).observe(next(seq.frames()))
    for cam in range(3):
        assert iou(obs.silhouette[cam].numpy(), room[cam].foreground) > 0.9
    # No plates: the first frames, with the person walking across, teach the model.
    walk = [
        [make_scene(60 + t, room=50 + c, x=0.1 + 0.13 * t, shadow_strength=0.3) for c in range(3)]
        for t in range(7)
    ]
    with SequenceWriter(tmp_path / "walk", rig, 25.0, video="png") as writer:
        for views in walk:
            writer.write_frame(np.stack([s.image for s in views]))
        writer.finish(None, {"source": "test"})
    seq = open_sequence(tmp_path / "walk")
    observer = observer_for_sequence({"learn_frames": 7}, seq)
    scores = [
        iou(observer.observe(f).silhouette[c].numpy(), walk[f.index][c].foreground)
        for f in seq.frames()
        for c in range(3)
    ]
    # Where the person stands in two of the seven frames and a shadow falls
    # in a third, the median is no longer the background: a few frames lose some.
    assert min(scores) > 0.85 and np.mean(scores) > 0.93


def test_given_masks_by_default_only_where_the_sequence_has_its_own(
    tmp_path: Path, bodytrack: Path, caplog: pytest.LogCaptureFixture
) -> None:
    """segmentation=auto: bodytrack's FG* masks observed (one logged line); a rendered
    sequence's masks are ground truth, so a background model is learned instead."""
    rig = load_rig("trinocular")
    room = [make_scene(40 + c, room=50 + c) for c in range(3)]
    with SequenceWriter(tmp_path / "rendered", rig, 25.0, video="png") as writer:
        writer.write_background(np.stack([s.plate for s in room]))
        writer.write_frame(
            np.stack([s.image for s in room]), masks=np.stack([s.foreground for s in room])
        )
        writer.finish(None, {"source": "test"})
    rendered = open_sequence(tmp_path / "rendered")
    assert rendered.has_masks and not rendered.has_foreground_masks
    with caplog.at_level(logging.INFO, logger="torchhmc"):
        assert observer_for_sequence({}, rendered).segmentation == "background"
        assert not [r for r in caplog.records if "foreground masks" in r.getMessage()]
        seq = open_sequence(bodytrack)
        observer = observer_for_sequence({}, seq)
        assert observer.segmentation == "given"
        notes = [r for r in caplog.records if "foreground masks" in r.getMessage()]
        assert len(notes) == 1 and "observe.segmentation=background" in notes[0].getMessage()
    obs = observer.observe(next(seq.frames()))
    fg = cv2.imread(str(bodytrack / "FG1" / "image0000.bmp"), cv2.IMREAD_GRAYSCALE)
    assert np.array_equal(obs.silhouette[0].numpy(), fg > 127)
    # asked for by name, a background model is learned from bodytrack's frames
    assert (
        observer_for_sequence({"segmentation": "background", "learn_frames": 2}, seq).segmentation
        == "background"
    )


def test_learning_frames_spread_over_the_clip() -> None:
    # linspace(0, 99, 5) = 0, 24.75, 49.5, 74.25, 99, rounded half to even.
    assert learning_frames(100, 5, "clip") == [0, 25, 50, 74, 99]
    assert learning_frames(100, 5, "start") == [0, 1, 2, 3, 4]
    assert learning_frames(3, 25, "clip") == [0, 1, 2]  # no more than the clip has
    assert learning_frames(1, 25, "clip") == [0]


@pytest.mark.slow  # 10 rendered rooms: ~10 s quiet; learning_frames' test above is the fast one
def test_background_from_the_clip_leaves_out_a_person_who_waits_at_the_start(
    tmp_path: Path,
) -> None:
    """The person stands at one place for the first 4 of 10 frames, then elsewhere:
    the median of the first 5 holds them (the background is wrong there), the median
    of 5 spread over the clip (frames 0, 2, 4, 7, 9) does not."""
    rig = load_rig("trinocular")
    places = [0.25] * 4 + list(np.linspace(0.4, 0.75, 6))
    views = [
        [make_scene(70 + t, room=80 + c, x=x, shadow_strength=0.0) for c in range(3)]
        for t, x in enumerate(places)
    ]
    with SequenceWriter(tmp_path / "wait", rig, 25.0, video="png") as writer:
        for frame in views:
            writer.write_frame(np.stack([s.image for s in frame]))
        writer.finish(None, {"source": "test"})
    seq = open_sequence(tmp_path / "wait")
    first = next(seq.frames())
    scores = {}
    for learn_from, refine in (("clip", False), ("start", False), ("clip", True)):
        knobs = {"learn_frames": 5, "learn_from": learn_from, "learn_refine": refine}
        silhouette = observer_for_sequence(knobs, seq).observe(first).silhouette.numpy()
        scores[learn_from, refine] = [iou(silhouette[c], views[0][c].foreground) for c in range(3)]
    # The plain median (no masked passes) shows what spreading the frames does.
    assert min(scores["clip", False]) > 0.85
    assert max(scores["start", False]) < 0.3
    assert min(scores["clip", True]) > 0.85  # the masked passes keep it
