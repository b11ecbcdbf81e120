"""Background models on generated scenes: overlap with the truth, shadows, absent cameras."""

from __future__ import annotations

from functools import lru_cache

import cv2
import numpy as np
import pytest
from observe_scenes import Scene, iou, make_scene

from torchhmc.observe.background import BackgroundModel, MaskCleaner, SegmentKnobs

ONE = np.array([True])
CONDITIONS = {
    "noise 3": {},
    "noise 6": {"noise": 6.0},
    "gain 1.1": {"gain": 1.1},
    "gain 0.9": {"gain": 0.9},
}


@lru_cache(maxsize=64)
def scene(seed: int, condition: str = "noise 3") -> Scene:
    return make_scene(seed, **CONDITIONS[condition])


def segment_one(s: Scene, knobs: SegmentKnobs) -> np.ndarray:
    model = BackgroundModel.from_plates(s.plate[None], knobs)
    return model.segment(s.image[None], ONE)[0]


@pytest.mark.parametrize("model", ["statistical", "mog2"])
def test_person_found_and_shadow_suppressed(model: str) -> None:
    for seed in range(4):
        s = scene(seed)
        mask = segment_one(s, SegmentKnobs(model=model))
        assert mask.dtype == bool and mask.shape == s.foreground.shape
        assert iou(mask, s.foreground) > 0.9, (model, seed)
        assert s.shadow.sum() > 2000  # the scene does have a real shadow
        assert mask[s.shadow].mean() < 0.02, (model, seed)


def test_shadow_is_foreground_without_suppression() -> None:
    # The check above means something only if the shadow is visible to the change test.
    s = scene(0)
    mask = segment_one(s, SegmentKnobs(shadow_min_ratio=1.0))
    assert mask[s.shadow].mean() > 0.5


def test_models_compared() -> None:
    """The statistical model (the default) is at least as good as MOG2 in every condition."""
    seeds = range(6)
    table = {}
    for condition in CONDITIONS:
        row = {}
        for model in ("statistical", "mog2"):
            scores = [iou(segment_one(scene(i, condition), SegmentKnobs(model=model)),
                          scene(i, condition).foreground) for i in seeds]  # fmt: skip
            row[model] = (float(np.mean(scores)), float(np.min(scores)))
        table[condition] = row
        print(
            f"{condition:9s} IoU mean/min  statistical {row['statistical'][0]:.3f}/"
            f"{row['statistical'][1]:.3f}  mog2 {row['mog2'][0]:.3f}/{row['mog2'][1]:.3f}"
        )
    assert SegmentKnobs().model == "statistical"
    for condition, row in table.items():
        assert row["statistical"][0] >= row["mog2"][0] - 0.005, condition
        # Seed 5's dark trousers on a floor of similar hue pass for shadow
        # in both models (docs/observe.md, limits); the others score > 0.98.
        assert row["statistical"][0] > 0.95, condition
    # MOG2 has no gain compensation: a 10 % brighter camera floods it.
    assert table["gain 1.1"]["mog2"][0] < 0.5


def test_absent_camera_gets_empty_mask() -> None:
    scenes = [scene(0), scene(1)]
    plates = np.stack([s.plate for s in scenes])
    images = np.stack([s.image for s in scenes])
    for model in ("statistical", "mog2"):
        bg = BackgroundModel.from_plates(plates, SegmentKnobs(model=model))
        masks = bg.segment(images, np.array([True, False]))
        assert masks.shape == (2, 480, 640)
        assert masks[1].sum() == 0 and iou(masks[0], scenes[0].foreground) > 0.9


def test_learned_from_frames_with_a_moving_person() -> None:
    frames = [make_scene(10 + i, room=7, x=0.12 + 0.19 * i) for i in range(5)]
    images = np.stack([f.image for f in frames])[:, None]
    present = np.ones((5, 1), bool)
    test = make_scene(20, room=7, x=0.5)
    scores = {}
    for model in ("statistical", "mog2"):
        bg = BackgroundModel.from_frames(images, present, SegmentKnobs(model=model))
        assert bg.ready.tolist() == [True]
        scores[model] = iou(bg.segment(test.image[None], ONE)[0], test.foreground)
    print(f"learned from 5 frames: IoU {scores}")
    # The median ignores the person; MOG2 keeps it as a minor mode that
    # partly counts as background after only five frames.
    assert scores["statistical"] > 0.95 and scores["mog2"] > 0.75


def test_camera_never_seen_has_no_model() -> None:
    s = scene(0)
    images = np.stack([np.stack([s.plate, s.plate])] * 3)
    present = np.array([[True, False]] * 3)
    bg = BackgroundModel.from_frames(images, present)
    assert bg.ready.tolist() == [True, False]
    masks = bg.segment(np.stack([s.image, s.image]), np.array([True, True]))
    assert masks[1].sum() == 0 and masks[0].sum() > 0


def test_cleaner_drops_specks_and_fills_small_holes() -> None:
    mask = np.zeros((200, 200), np.uint8)
    cv2.rectangle(mask, (20, 20), (120, 120), 255, -1)
    cv2.circle(mask, (50, 50), 3, 0, -1)  # small hole: filled
    cv2.rectangle(mask, (70, 70), (110, 110), 0, -1)  # big hole: kept
    cv2.rectangle(mask, (85, 85), (95, 95), 255, -1)  # small island in the big hole: dropped
    cv2.circle(mask, (170, 170), 4, 255, -1)  # speck: dropped
    cleaned = MaskCleaner(open_px=0, close_px=0, hole_area=100, min_area=200)(mask.copy())
    assert cleaned[50, 50] == 255
    assert cleaned[75, 75] == 0 and cleaned[90, 90] == 0
    assert cleaned[170, 170] == 0
    assert cleaned[30, 30] == 255 and cleaned[115, 115] == 255
    opened = MaskCleaner(open_px=5, close_px=0, hole_area=0, min_area=0)
    assert opened(np.pad(np.full((1, 1), 255, np.uint8), 5)).sum() == 0


def test_wrong_image_shape_is_refused() -> None:
    s = scene(0)
    bg = BackgroundModel.from_plates(s.plate[None])
    with pytest.raises(ValueError, match="expected 1 cameras"):
        bg.segment(np.stack([s.image, s.image]), np.array([True, True]))
    with pytest.raises(ValueError, match="uint8"):
        bg.segment(s.image[None].astype(np.float32), ONE)
