"""The fit check against an independent rasteriser: the model's cones filled with OpenCV
(trapezoids and end discs from the projected axes), pixels counted."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
import torch

from torchhmc.body.geometry import project_axes
from torchhmc.body.model import BodyModel
from torchhmc.camera.calibration import load_rig
from torchhmc.observe.observation import Observation
from torchhmc.pipeline.fit_check import FitMeter, FitThresholds, fit_check, poor_fit_message


@pytest.fixture(scope="module")
def scene() -> tuple[BodyModel, object]:
    return BodyModel.load("cones22"), load_rig("trinocular")


def _drawn(model: BodyModel, rig, pose: torch.Tensor) -> np.ndarray:
    """(C, H, W) bool the pose's cones filled by OpenCV: per cone the trapezoid swept by
    its projected axis and radii, and at each end the disc of the end's half-width
    (the cone's image as torchhmc.body.geometry defines it)."""
    axes = project_axes(model, model.forward(pose[None]), rig)
    w, h = rig.image_sizes[0]
    masks = np.zeros((rig.num_cameras, h, w), np.uint8)
    for c in range(rig.num_cameras):
        for a, b, (ra, rb), (ca, cb) in zip(
            axes.axis_pixels[0, c, :, 0].double().numpy(),
            axes.axis_pixels[0, c, :, 1].double().numpy(),
            axes.radius_pixels[0, c].double().numpy(),
            axes.cap_pixels[0, c].double().numpy(),
            strict=True,
        ):
            d = (b - a) / np.linalg.norm(b - a)
            n = np.array([-d[1], d[0]])
            quad = np.array([a + ra * n, b + rb * n, b - rb * n, a - ra * n])
            cv2.fillConvexPoly(masks[c], np.round(quad * 16).astype(np.int32), 1, shift=4)
            for end, r in ((a, ca), (b, cb)):
                centre = tuple(int(v) for v in np.round(end * 16))
                cv2.circle(masks[c], centre, round(float(r) * 16), 1, -1, shift=4)
    return masks.astype(bool)


def _observation(silhouette: np.ndarray) -> Observation:
    c, h, w = silhouette.shape
    return Observation(
        index=0,
        silhouette=torch.from_numpy(silhouette),
        foreground_samples=None,
        foreground_valid=None,
        blob_centres=torch.zeros(c, 1, 2),
        blob_areas=torch.zeros(c, 1),
        blob_valid=torch.zeros(c, 1, dtype=torch.bool),
        present=torch.ones(c, dtype=torch.bool),
        skin_enabled=False,
        image_size=(w, h),
    )


@pytest.mark.parametrize("shift_m", [0.0, 0.12, 0.6])
def test_shares_match_counted_pixels(scene, shift_m: float) -> None:
    """The silhouette is the model drawn 0, 0.12 or 0.6 m to the side; the meter's shares
    match the pixel counts of the drawn masks within 0.06 (a grid and sample points
    against every pixel)."""
    model, rig = scene
    pose = model.neutral.clone()
    silhouette = _drawn(model, rig, pose)
    moved = pose.clone()
    moved[model.spec.dof_names.index("root_tx")] += shift_m
    model_mask = _drawn(model, rig, moved)
    shares = FitMeter(model, rig)(moved, _observation(silhouette))
    for c in range(rig.num_cameras):
        s, m = silhouette[c], model_mask[c]
        unexplained = (s & ~m).sum() / s.sum()
        outside = (m & ~s).sum() / m.sum()
        assert shares[c, 0] == pytest.approx(s.mean(), abs=0.005)
        assert shares[c, 1] == pytest.approx(unexplained, abs=0.06), c
        assert shares[c, 2] == pytest.approx(outside, abs=0.06), c
    if shift_m == 0.6:  # the mutant "the meter ignores the pose" fails here
        assert shares[:, 1].min() > 0.6 and shares[:, 2].min() > 0.6


def test_verdict_and_message() -> None:
    """Medians over frames, the mean over cameras, the thresholds; the message names
    plates for a background learned from the clip, and not with plates."""
    thresholds = FitThresholds(unexplained=0.5, outside=0.3)
    good = np.tile([0.05, 0.3, 0.1], (10, 3, 1))
    good[0, 0] = [0.05, 0.99, 0.99]  # one bad frame does not move a median
    check = fit_check(good, ("a", "b", "c"), thresholds)
    assert not check.poor and check.as_dict()["verdict"] == "ok"
    assert check.unexplained_share == pytest.approx(0.3)
    bad = good.copy()
    bad[:, :, 2] = 0.4
    check = fit_check(bad, ("a", "b", "c"), thresholds)
    assert check.poor and check.as_dict()["outside_share"] == 0.4
    clip = poor_fit_message(check, "clip")
    assert "\n" not in clip and "background plates" in clip and "person segmenter" in clip
    assert (
        "plates" not in poor_fit_message(check, "plates").split("likely cause")[1].split("fix")[0]
    )
    assert "observe.segmentation=person" in clip  # the mode a rule chose (docs/observe.md)
    segmented = poor_fit_message(check, "clip+segmenter")
    assert "person segmenter's masks" in segmented and "background plates" in segmented
    assert "observe.segmentation=person" in segmented.split("fix:")[1]
    every_frame = poor_fit_message(check, "segmenter")  # observe.segmentation=person
    assert "masks of each frame" in every_frame and "background plates" in every_frame
    assert "absorbed" not in every_frame
    assert "fit_move=10" in every_frame.split("fix:")[1]  # the search may have missed it
    assert "fit_move" not in poor_fit_message(check, "segmenter", fit_move=10)
    assert "fit_move" not in clip  # a background that absorbs the person: not the search
    # one camera off while the mean over cameras passes: poor, that camera named
    one_off = good.copy()
    one_off[:, 1, 2] = 0.6  # camera b: 60% of the model off its silhouette; mean 0.27
    lenient = FitThresholds(unexplained=0.5, outside=0.3, worst_outside=0.7)
    assert not fit_check(one_off, ("a", "b", "c"), lenient).poor
    check = fit_check(one_off, ("a", "b", "c"), FitThresholds(0.5, 0.3, worst_outside=0.5))
    assert check.outside_share < 0.3 and check.poor
    assert check.as_dict()["worst_camera"] == "b" and check.worst_outside_share == 0.6
    said = poor_fit_message(check, "plates")
    assert "in camera 'b' the model lies off the silhouette" in said and "\n" not in said
    empty = np.full((4, 3, 3), np.nan)
    assert fit_check(empty, ("a", "b", "c"), thresholds).poor  # nothing seen: not ok
    # silhouettes with no foreground at all (the person absorbed into the background): the
    # message says so, never "nan%"
    absorbed = np.tile([0.0, np.nan, 1.0], (4, 3, 1))
    said = poor_fit_message(fit_check(absorbed, ("a", "b", "c"), thresholds), "clip")
    assert "the silhouettes are empty and 100% of the model lies outside" in said
    assert "nan" not in said


def test_silhouettes_that_lose_the_segmenters_person_make_a_poor_run() -> None:
    """A background learned outside a person segmenter's masks whose silhouettes hold
    too little of the person it found: poor even where the estimate fits those
    silhouettes, the message names what they lost and the two fixes; a share at or
    above the threshold, none measured (NaN) or no such background (None) leave the
    verdict to the other figures."""
    thresholds = FitThresholds(unexplained=0.5, outside=0.3, person_held=0.8)
    fits = np.tile([0.05, 0.2, 0.1], (10, 3, 1))
    names = ("a", "b", "c")
    lost = fit_check(fits, names, thresholds, person_held=np.array([0.95, 0.5, 0.6]))
    assert lost.person_held_share == pytest.approx(0.6833, abs=1e-3)
    assert lost.poor and lost.as_dict()["verdict"] == "poor"
    assert lost.as_dict()["person_held_per_camera"] == {"a": 0.95, "b": 0.5, "c": 0.6}
    said = poor_fit_message(lost, "clip+segmenter")
    assert "\n" not in said and "hold 68% of the person the segmenter finds" in said
    assert "observe.segmentation=person" in said.split("fix:")[1]
    assert "background plates" in said.split("fix:")[1]
    held = fit_check(fits, names, thresholds, person_held=np.array([0.95, 0.8, 0.7]))
    assert held.person_held_share == pytest.approx(0.8167, abs=1e-3) and not held.poor
    unmeasured = fit_check(fits, names, thresholds, person_held=np.full(3, np.nan))
    assert not unmeasured.poor and unmeasured.as_dict()["person_held_share"] is None
    plain = fit_check(fits, names, thresholds)
    assert not plain.poor and plain.as_dict()["person_held_per_camera"] is None


def test_the_tracker_reads_the_backgrounds_hold_on_the_person(
    caplog: pytest.LogCaptureFixture,
) -> None:
    """torchhmc-track's verdict takes the observer's background's ``person_held``: a
    run whose shares fit is poor with the learned background's hold below the shipped
    threshold, and ok above it or without it; the tracker warns before tracking only
    below it."""
    import logging
    from types import SimpleNamespace

    from torchhmc.apps.track import _fit_verdict
    from torchhmc.pipeline.fit_check import THRESHOLDS
    from torchhmc.pipeline.tracker import _warn_person_lost

    seq = SimpleNamespace(path="REC", rig=SimpleNamespace(names=("a", "b", "c")))
    result = SimpleNamespace(fit_shares=np.tile([0.05, 0.2, 0.1], (10, 3, 1)))
    low = np.full(3, THRESHOLDS.person_held - 0.05)
    high = np.full(3, THRESHOLDS.person_held + 0.05)

    def tracker(held: np.ndarray | None) -> SimpleNamespace:
        background = SimpleNamespace(person_held=held)
        return SimpleNamespace(
            observer=SimpleNamespace(background=background),
            background_source="clip+segmenter",
            fit_move=0,
        )

    with caplog.at_level(logging.WARNING, logger="torchhmc"):
        fit, poor = _fit_verdict(result, seq, tracker(low))
        assert fit is not None and fit.poor and poor is not None
        assert "of the person the segmenter finds" in poor
        for held in (high, None):
            fit, poor = _fit_verdict(result, seq, tracker(held))
            assert fit is not None and not fit.poor and poor is None
        caplog.clear()
        _warn_person_lost(tracker(low).observer, seq)
        assert len(caplog.records) == 1 and "REC: observe: the silhouettes" in caplog.text
        caplog.clear()
        _warn_person_lost(tracker(high).observer, seq)
        _warn_person_lost(tracker(None).observer, seq)
        _warn_person_lost(SimpleNamespace(background=None), seq)
        assert not caplog.records
