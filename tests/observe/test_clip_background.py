"""The background learned from the clip with the person masked out: the masked median
against numpy's, the frames kept, the other cameras' mask of the person, and the
progress it shows."""

from __future__ import annotations

import numpy as np
import pytest

from torchhmc.observe.clip_background import (
    KEEP_SHARE,
    PASSES,
    _frames_to_keep,
    learn_clip_background,
    masked_median,
    person_masks,
)


@pytest.mark.filterwarnings("ignore:All-NaN slice")  # numpy's, for the pixel no frame keeps
def test_masked_median_is_numpys_nanmedian() -> None:
    rng = np.random.default_rng(3)
    values = rng.integers(0, 256, (9, 6, 7, 3)).astype(np.uint8)
    keep = rng.random((9, 6, 7)) < 0.6
    keep[:, 0, 0] = False  # a pixel no frame keeps
    median, never = masked_median(values, keep)
    expected = np.nanmedian(np.where(keep[..., None], values.astype(np.float64), np.nan), axis=0)
    assert never[0, 0] and never.sum() == (~keep.any(axis=0)).sum()
    np.testing.assert_allclose(median[~never], expected[~never])


def test_frames_kept_are_the_uncovered_and_the_farthest_outside() -> None:
    n, h, w = 10, 21, 21
    covered = np.zeros((n, h, w), bool)
    for i in range(n):  # a square that covers the centre in every frame, shifted along x
        covered[i, 5:16, 2 + i : 13 + i] = True
    keep = _frames_to_keep(covered)
    assert (keep | covered).all()  # every uncovered frame is kept
    least = int(np.ceil(KEEP_SHARE * n))
    assert (keep.sum(axis=0) >= least).all()
    # The centre (10, 10): uncovered in the last frame (x from 11 to 21), at the
    # square's left edge in frame 8, a pixel inside it in frame 7, deep in the middle
    # in frame 4; it learns from the last three.
    assert covered[:, 10, 10].sum() == n - 1
    assert keep[:, 10, 10].tolist() == [False] * 7 + [True] * 3


def test_other_cameras_place_the_person(scene) -> None:
    obs = scene.observations[scene.frame]
    silhouettes = obs.silhouette.numpy()
    masks = person_masks(silhouettes, scene.likelihood.rig)
    for cam in range(silhouettes.shape[0]):
        own = silhouettes[cam]
        # The two others' hull projected here holds nearly all of the person, and is
        # wider than them but not the whole picture.
        assert (masks[cam] & own).sum() >= 0.9 * own.sum()
        assert own.sum() < masks[cam].sum() < 8 * own.sum()
    # With one camera blind, the other two cannot place anyone in it: only the blind
    # camera's own mask comes from the two that see.
    blind = silhouettes.copy()
    blind[0] = False
    masks = person_masks(blind, scene.likelihood.rig)
    assert masks[0].any() and not masks[1].any() and not masks[2].any()


def test_learning_says_what_it_does_and_its_bar_reaches_its_total(
    rig, monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    from torchhmc.observe import clip_background

    bars: list[dict[str, int]] = []

    class Bar:
        """tqdm's part the learning uses, counting."""

        def __init__(self, total: int, **_: object) -> None:
            bars.append({"total": total, "done": 0})

        def __enter__(self) -> Bar:
            return self

        def __exit__(self, *_: object) -> None:
            return None

        def update(self, n: int = 1) -> None:
            bars[-1]["done"] += n

    monkeypatch.setattr(clip_background, "tqdm", Bar)
    w, h = rig.image_sizes[0]
    images = np.full((3, len(rig.names), h, w, 3), 90, np.uint8)
    present = np.ones(images.shape[:2], bool)
    with caplog.at_level("INFO", logger="torchhmc"):
        learn_clip_background(images, present, rig)
    assert "learning the empty scene from 3 frames of 3 cameras" in caplog.text
    assert "background: learned in" in caplog.text
    # the median, then per pass every frame masked and every camera learned again
    assert bars == [{"total": 1 + PASSES * (3 + 3), "done": 1 + PASSES * (3 + 3)}]
