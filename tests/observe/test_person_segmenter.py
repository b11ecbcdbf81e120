"""The person segmenter (observe.person_segmenter) and the background learned outside it.

The fast tests need nothing installed: a segmenter that returns the true masks shows
that the background is learned outside the person (the plain median keeps a person who
never moves), and the option is checked. The slow ones run MediaPipe's pose models (the
segment extra) on PARSEC bodytrack's real frames against the dataset's foreground masks.
"""

from __future__ import annotations

import shutil
from functools import lru_cache
from pathlib import Path

import cv2
import numpy as np
import pytest
from observe_scenes import iou, make_scene

from torchhmc.errors import InputError
from torchhmc.observe import person_segmenter
from torchhmc.observe.background import BackgroundModel, SegmentKnobs
from torchhmc.observe.clip_background import learn_outside_person
from torchhmc.observe.observation import check_config, observer_for_sequence, observer_from_config
from torchhmc.observe.person_segmenter import PoseSegmenter, missing
from torchhmc.sequence.loader import Frame, SequenceFolder, open_sequence

FRAMES = 5
SIZE = (240, 320)  # (H, W)


class TrueMasks:
    """A segmenter that knows the answer: the true mask of each image it was given."""

    def __init__(self, images: np.ndarray, masks: np.ndarray) -> None:
        self._masks = {im.tobytes(): m for im, m in zip(images, masks, strict=True)}

    def masks(self, images: np.ndarray) -> np.ndarray:
        return np.stack([self._masks[image.tobytes()] for image in images])


@lru_cache(maxsize=1)
def standing_person() -> tuple[np.ndarray, np.ndarray]:
    """FRAMES frames (N, 3, H, W, 3) of 3 cameras of 320 x 240 in which one person stands
    on one spot (only the sensor noise changes), and the true masks (N, 3, H, W)."""
    scenes = [make_scene(40 + c, *SIZE, room=50 + c, x=0.5, shadow_strength=0.0) for c in range(3)]
    rng = np.random.default_rng(0)
    images = np.stack(
        [
            [
                np.clip(s.image + rng.normal(0, 3, s.image.shape), 0, 255).astype(np.uint8)
                for s in scenes
            ]
            for _ in range(FRAMES)
        ]
    )
    masks = np.broadcast_to(np.stack([s.foreground for s in scenes]), images.shape[:4])
    return images, np.ascontiguousarray(masks)


def test_standing_person_is_learned_outside_the_mask() -> None:
    images, masks = standing_person()
    present = np.ones(images.shape[:2], bool)
    segmenter = TrueMasks(
        images.reshape(-1, *images.shape[2:]), masks.reshape(-1, *masks.shape[2:])
    )
    outside = learn_outside_person(images, present, segmenter, SegmentKnobs(), widen_px=5)
    median = BackgroundModel.from_frames(images, present, SegmentKnobs())
    found = outside.segment(images[0], present[0])
    absorbed = median.segment(images[0], present[0])
    for cam in range(3):
        assert iou(found[cam], masks[0, cam]) > 0.85
        # Without the mask the person is the median: the mechanism's absence fails above.
        assert iou(absorbed[cam], masks[0, cam]) < 0.1


def test_the_share_of_the_person_the_learned_silhouettes_hold() -> None:
    """``person_held``: a still person in their own colours is held whole; one whose
    trousers are a darker copy of the floor (what the shadow test looks for) over the
    floor filled in under them loses the legs: the share is the trunk's part of the
    person (a hand count: 800 of 1440 pixels), and a camera where the segmenter found
    nobody has none (NaN)."""
    images, masks = standing_person()
    present = np.ones(images.shape[:2], bool)
    whole = TrueMasks(images.reshape(-1, *images.shape[2:]), masks.reshape(-1, *masks.shape[2:]))
    held = learn_outside_person(images, present, whole, SegmentKnobs(), widen_px=5).person_held
    assert held is not None and held.min() > 0.95, held
    h, w, frames = 120, 160, 8
    floor = np.array([110.0, 125.0, 140.0], np.float32)
    rng = np.random.default_rng(3)
    trunk = np.zeros((h, w), bool)
    trunk[20:60, 70:90] = True  # 800 pixels in their own colour
    legs = np.zeros((h, w), bool)
    legs[60:100, 72:88] = True  # 640 pixels, 0.55 x the floor
    stack = np.empty((frames, 2, h, w, 3), np.uint8)
    for i in range(frames):
        image = np.broadcast_to(floor, (h, w, 3)).copy()
        image[trunk] = (40.0, 160.0, 60.0)
        image[legs] = 0.55 * floor
        image += rng.normal(0.0, 2.0, image.shape).astype(np.float32)
        stack[i, :] = np.clip(image, 0, 255).astype(np.uint8)
    person = np.broadcast_to(trunk | legs, (frames, h, w))

    class OneCamera:  # finds the person in camera 0's frames, nobody in camera 1's
        calls = 0

        def masks(self, images: np.ndarray) -> np.ndarray:
            self.calls += 1
            return person if self.calls == 1 else np.zeros_like(person)

    model = learn_outside_person(
        stack, np.ones((frames, 2), bool), OneCamera(), SegmentKnobs(), widen_px=5
    )
    assert model.person_held is not None
    assert model.person_held[0] == pytest.approx(800 / 1440, abs=0.04), model.person_held
    assert np.isnan(model.person_held[1])


def test_a_pixel_uncovered_in_some_frames_learns_from_those() -> None:
    images, masks = standing_person()
    present = np.ones(images.shape[:2], bool)
    # The true background where frames 1 and 3 are told the person is elsewhere: a
    # plate's colour there (the scene's pixels differ from the person's by far more).
    plate = make_scene(40, *SIZE, room=50, x=0.5, shadow_strength=0.0).plate
    images = images.copy()
    for i in (1, 3):
        images[i, 0][masks[0, 0]] = plate[masks[0, 0]]
    told = masks.copy()
    told[1, 0] = told[3, 0] = False
    segmenter = TrueMasks(images.reshape(-1, *images.shape[2:]), told.reshape(-1, *told.shape[2:]))
    model = learn_outside_person(images, present, segmenter, SegmentKnobs(), widen_px=0)
    mean, _ = model.statistics(0)
    inside = masks[0, 0]
    assert np.abs(mean[inside] - plate[inside].astype(np.float32)).mean() < 1.0


def test_the_option_is_checked() -> None:
    assert check_config({})["person_segmenter"] == "none"
    with pytest.raises(InputError, match=r"observe\.person_segmenter: got 'selfie', expected"):
        check_config({"person_segmenter": "selfie"})
    with pytest.raises(InputError, match=r"observe\.person_widen_px: got -1, expected an integer"):
        check_config({"person_widen_px": -1})
    frames = [Frame(0, standing_person()[0][0], np.ones(3, bool), None, None)]
    with pytest.raises(InputError, match=r"observe\.person_segmenter: 'pose' learns a statis"):
        observer_from_config({"person_segmenter": "pose", "model": "mog2"}, frames, True)


def test_a_missing_extra_is_one_line_naming_it(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(person_segmenter, "model_files", lambda: None)
    frames = [Frame(0, standing_person()[0][0], np.ones(3, bool), None, None)]
    with pytest.raises(InputError) as info:
        observer_from_config({"person_segmenter": "pose"}, frames, True)
    message = str(info.value)
    assert info.value.field == "observe.person_segmenter" and "\n" not in message
    assert "segment extra" in message and "torchhmc[segment]" in message
    assert "mediapipe==0.10.14" in message
    # Not chosen: nothing is asked of the extra.
    observer_from_config({}, frames, True)


def _needs_extra() -> None:
    why = missing()
    if why is not None:
        pytest.skip(f"the segment extra is not installed: {why}")


def _bodytrack(folder: Path) -> tuple[np.ndarray, np.ndarray]:
    images = [cv2.imread(str(folder / f"CAM{c}" / "image0000.bmp")) for c in range(1, 5)]
    masks = [cv2.imread(str(folder / f"FG{c}" / "image0000.bmp"), 0) > 127 for c in range(1, 5)]
    return np.stack(images), np.stack(masks)


#: Measured 0.87, 0.86, 0.77, 0.78 (docs/observe.md). Mutants tried: an inverted mask
#: scores 0.01, the crop left upright (not turned to the body's axis) 0.64 to 0.79, every
#: pixel the person 0.05 to 0.08; RGB read as BGR cannot show on grey images (the colour
#: clip's test below catches it: 0.0 in one view).
MIN_MASK_IOU = 0.7
MIN_MEAN_MASK_IOU = 0.75


@pytest.mark.slow
def test_person_masks_match_bodytrack_foreground(bodytrack: Path) -> None:
    _needs_extra()
    images, truth = _bodytrack(bodytrack)
    segmenter = PoseSegmenter()
    scores = [iou(segmenter.mask(images[c]), truth[c]) for c in range(4)]
    assert min(scores) > MIN_MASK_IOU, scores
    assert np.mean(scores) > MIN_MEAN_MASK_IOU, scores


@pytest.mark.slow
def test_silhouettes_learned_outside_the_person_on_bodytrack(bodytrack: Path) -> None:
    """One frame per camera: the person covers their pixels in every frame learned
    from, so the silhouette is what stands out of the background filled around them."""
    _needs_extra()
    images, truth = _bodytrack(bodytrack)
    k = check_config({})
    knobs = SegmentKnobs(**{f: k[f] for f in SegmentKnobs.__dataclass_fields__})
    present = np.ones((1, 4), bool)
    model = learn_outside_person(images[None], present, PoseSegmenter(), knobs, None, 9)
    found = model.segment(images, present[0])
    plain = BackgroundModel.from_frames(images[None], present, knobs).segment(images, present[0])
    scores = [iou(found[c], truth[c]) for c in range(4)]
    assert min(scores) > 0.4 and np.mean(scores) > 0.5, scores  # measured 0.47 to 0.62
    assert not plain.any()  # learned from the frame itself, the person is background


def _render(folder: Path, preset: str, seed: int) -> SequenceFolder:
    """A rendered person waving on one spot, 3 cameras, 6 frames over 4 s."""
    from torchhmc.body.model import BodyModel
    from torchhmc.synth.clips import ClipRequest, render_clip

    request = ClipRequest(
        "arm_waving", seconds=4.0, fps=1.5, preset=preset, seed=seed, video="png", fit_fps=0.0
    )
    return render_clip(request, folder, BodyModel.load("cones22").spec)


@pytest.mark.slow
def test_person_masks_match_a_rendered_colour_clip(tmp_path: Path) -> None:
    """Colour images (bodytrack's are grey, so they cannot tell RGB from BGR), each
    segmented alone, against the renderer's true masks; then the same clip as a
    recording without plates, with and without the segmenter."""
    _needs_extra()
    seq = _render(tmp_path / "wave", "clean", 0)
    segmenter = PoseSegmenter()
    scores = [
        iou(segmenter.mask(frame.images[c]), np.asarray(frame.masks[c], bool))
        for frame in seq.frames()
        for c in range(seq.rig.num_cameras)
    ]
    assert len(scores) == 18 and min(scores) > 0.85, np.round(scores, 3)
    # The person, who stays in place, is learned into the background unless it is
    # learned outside their masks.
    shutil.rmtree(tmp_path / "wave" / "background")
    recording = open_sequence(tmp_path / "wave")
    assert recording.background() is None
    first = next(recording.frames())
    truth = np.asarray(first.masks, bool)
    seen = {}
    for name in ("none", "pose"):
        observer = observer_for_sequence({"person_segmenter": name}, recording)
        silhouette = observer.observe(first).silhouette.numpy()
        seen[name] = [iou(silhouette[c], truth[c]) for c in range(3)]
    assert min(seen["pose"]) > 0.7 and max(seen["none"]) < min(seen["pose"]) - 0.2, seen


@pytest.mark.slow
def test_frames_the_detector_is_unsure_of_take_the_surest_crop(tmp_path: Path) -> None:
    """The hard preset's camera 0 sees the person from the side with an arm up: the
    detector is unsure of 4 of its 6 frames (IoU 0.0 each, segmented alone), and
    segmented together they take the surest frame's crop (0.95 or so)."""
    _needs_extra()
    seq = _render(tmp_path / "wave", "hard", 1)
    frames = list(seq.frames())
    images = np.stack([frame.images for frame in frames])  # (N, C, H, W, 3)
    truth = np.stack([np.asarray(frame.masks, bool) for frame in frames])
    segmenter = PoseSegmenter()
    scores = [
        iou(found, true)
        for c in range(seq.rig.num_cameras)
        for found, true in zip(segmenter.masks(images[:, c]), truth[:, c], strict=True)
    ]
    assert len(scores) == 18 and min(scores) > 0.85, np.round(scores, 3)


class _Followed:
    """A segmenter stand-in for FollowedMasks: it finds the person (the true mask) in a
    frame whose image it knows when it is given a crop (``hint``) or the frame is one the
    detector is sure of (``sure``); it records the hints it was given."""

    def __init__(self, images: np.ndarray, masks: np.ndarray, sure: set[bytes]) -> None:
        self._masks = {im.tobytes(): m for im, m in zip(images, masks, strict=True)}
        self.sure = sure
        self.hints: list[object] = []

    def followed(self, image: np.ndarray, hint: np.ndarray | None = None):
        self.hints.append(None if hint is None else hint.tobytes())
        key = image.tobytes()
        if key in self.sure:
            return self._masks[key].astype(np.float32), np.frombuffer(key[:8], np.uint8)
        if hint is not None:
            return self._masks[key].astype(np.float32), hint
        return np.zeros(image.shape[:2], np.float32), None

    def surest(self, images: np.ndarray) -> np.ndarray | None:
        found = [im.tobytes() for im in images if im.tobytes() in self.sure]
        return np.frombuffer(found[0][:8], np.uint8) if found else None


def test_silhouettes_from_the_segmenter_on_every_frame_follow_the_person() -> None:
    """observe.segmentation=person: each camera's silhouette is the segmenter's mask of that
    frame, no background learned. A frame the detector is unsure of is cropped where the
    camera last found the person, the first of them where the surest of the frames given
    at the start put them; a camera with no image stays empty."""
    from torchhmc.observe.observation import Observer
    from torchhmc.observe.person_segmenter import FollowedMasks

    images, masks = standing_person()
    flat, flat_masks = images.reshape(-1, *images.shape[2:]), masks.reshape(-1, *masks.shape[2:])
    # camera 0: sure only of frame 2; cameras 1 and 2: sure of every frame
    sure = {images[2, 0].tobytes()} | {
        images[i, c].tobytes() for i in range(FRAMES) for c in (1, 2)
    }
    stand_in = _Followed(flat, flat_masks, sure)
    sizes = [(SIZE[1], SIZE[0])] * 3
    person = FollowedMasks(stand_in, sizes, images, np.ones(images.shape[:2], bool))  # type: ignore[arg-type]
    observer = Observer(segmentation="person", person=person, skin=None, edges=None)
    present = np.ones(3, bool)
    for i in range(FRAMES):
        silhouette = observer.observe(Frame(i, images[i], present, None, None)).silhouette
        np.testing.assert_array_equal(silhouette.numpy(), masks[i])
    primed = images[2, 0].tobytes()[:8]
    # camera 0's first hint is the surest frame's crop, then the crop it was last found in
    assert stand_in.hints[0] == primed and all(h == primed for h in stand_in.hints[::3])
    # without the start frames camera 0 finds no one until its sure frame, then follows
    bare = Observer(
        segmentation="person", person=FollowedMasks(stand_in, sizes), skin=None, edges=None
    )  # type: ignore[arg-type]
    found = [
        bool(bare.observe(Frame(i, images[i], present, None, None)).silhouette[0].any())
        for i in range(FRAMES)
    ]
    assert found == [False, False, True, True, True]
    gone = observer.observe(Frame(9, images[0], np.array([True, False, True]), None, None))
    assert not gone.silhouette[1].any() and gone.silhouette[0].any()
    with pytest.raises(InputError, match=r"observe\.segmentation: 'person' needs a person"):
        Observer(segmentation="person", skin=None, edges=None)


def test_silhouettes_from_the_segmenter_need_the_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    """observe.segmentation=person without the segment extra: one line naming the option;
    no background is learned for it (nothing to learn from is no error)."""
    from torchhmc.camera.calibration import load_rig

    assert check_config({"segmentation": "person"})["segmentation"] == "person"
    monkeypatch.setattr(person_segmenter, "model_files", lambda: None)
    rig = load_rig("trinocular")
    with pytest.raises(InputError) as info:
        observer_from_config({"segmentation": "person"}, None, True, rig=rig)
    message = str(info.value)
    assert info.value.field == "observe.segmentation" and "\n" not in message
    assert "'person' needs the segment extra" in message and "torchhmc[segment]" in message


@pytest.mark.slow
def test_silhouettes_from_the_segmenter_on_a_hard_recording_without_plates(
    tmp_path: Path,
) -> None:
    """observe.segmentation=person on the hard clip without its plates (camera 0 sees the
    person from the side with an arm up; its detector is unsure of 4 of 6 frames): every
    frame of every camera within IoU 0.85 of the true masks, no background learned."""
    _needs_extra()
    _render(tmp_path / "wave", "hard", 1)
    shutil.rmtree(tmp_path / "wave" / "background")
    recording = open_sequence(tmp_path / "wave")
    observer = observer_for_sequence({"segmentation": "person"}, recording)
    assert observer.background is None
    scores = [
        iou(observer.observe(frame).silhouette[c].numpy(), np.asarray(frame.masks[c], bool))
        for frame in recording.frames()
        for c in range(recording.rig.num_cameras)
    ]
    assert len(scores) == 18 and min(scores) > 0.85, np.round(scores, 3)
