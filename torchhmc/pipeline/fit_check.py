"""Does the estimate explain the silhouettes? A check of every run that needs no truth.

Every third frame (:data:`EVERY`), run 0's estimate (its MMSE pose) is laid over
the silhouettes it was tracked in, per camera:

- **unexplained**: the share of the silhouette's pixels that no cone of the
  model covers (:func:`torchhmc.body.geometry.cover`: the cone's image, end
  discs included; cones in front of the camera);
- **outside**: the share of the model's pixels (those its cones cover) off
  the silhouette;

both counted on a grid of about :data:`GRID_PX` pixels across the image.

A person absorbed into a background learned from the clip leaves little
foreground and a model off it (outside high); a model lost beside the person
leaves both high; a model that covers a part of a larger silhouette (a body too
small, another person) leaves the foreground unexplained. Over the run, each
camera's median over the frames measured; the run's figures are the mean of
those over the cameras. A run is **poor** when either exceeds its threshold, or when the
worst camera's outside share exceeds its own (one camera where the model lies off the
silhouette, which the mean over cameras hides) (:data:`THRESHOLDS`, set on tuning runs
by the rule in docs/tracking.md, "Fit check"). For silhouettes from a background learned
outside a person segmenter's masks, a fourth figure needs no estimate: the share of the
person the segmenter found in the learning frames that the learned background's own
silhouettes of those frames hold (``person_held``, mean over cameras); a run whose
silhouettes lack a still person's limbs is poor however well the model fits them
(its threshold set by the rule in docs/benchmarks.md, "The person the silhouettes
hold"). The tracker then says so in one line naming the likely cause and the fix
(:func:`poor_fit_message`), and torchhmc-track marks metrics.json and exits 2.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from torchhmc.body.geometry import cone_images, cover, project_axes
from torchhmc.body.model import BodyModel
from torchhmc.camera.rig import Rig
from torchhmc.observe.observation import Observation

#: The silhouette is read on a grid about this many pixels across (the longer side).
GRID_PX = 120
#: Every this many frames is measured (one measure of three VGA cameras: about 7 ms of
#: CPU time, one thread, on the busy 2-core machine; a tracked frame takes 35-70 ms).
EVERY = 3
#: Frames at the start whose foreground share is reported (foreground_share_first).
FIRST_FRAMES = 5


@dataclass(frozen=True)
class FitThresholds:
    """A run is poor when the mean over cameras of the per-camera median share of the
    foreground left unexplained exceeds ``unexplained``, or that of the model's points
    outside the foreground exceeds ``outside``, or the largest of the per-camera
    outside shares exceeds ``worst_outside``, or, for silhouettes from a background
    learned outside a person segmenter's masks, the mean over cameras of the share of
    the person the segmenter found that they hold is below ``person_held`` (shares in
    [0, 1]; :attr:`torchhmc.observe.background.BackgroundModel.person_held`)."""

    unexplained: float
    outside: float
    worst_outside: float = 1.0
    person_held: float = 0.0

    def loses_person(self, held_share: float) -> bool:
        """A person-held share (:func:`person_held_share`) below ``person_held``; NaN
        (none measured) is not."""
        return bool(np.isfinite(held_share) and held_share < self.person_held)


def person_held_share(person_held: np.ndarray | None) -> float:
    """The mean over cameras of a background's ``person_held`` (C,), the cameras that
    measured one (NaN without any)."""
    return float("nan") if person_held is None else _mean(np.asarray(person_held, np.float64))


#: Set by the rules written before the tuning runs (docs/tracking.md, "Fit check";
#: person_held: docs/benchmarks.md, "The person the silhouettes hold").
THRESHOLDS = FitThresholds(unexplained=0.337, outside=0.54, worst_outside=0.58, person_held=0.613)


class FitMeter:
    """The per-frame shares of one pose against one observation (module docstring).

    model: the tracker's body (its spec is used, on the CPU, float32); rig: the cameras
    the observations are made in (the observer's, scaled where it reduces images);
    every: the tracker measures every ``every``-th frame (the first included).
    """

    def __init__(self, model: BodyModel, rig: Rig, every: int = EVERY) -> None:
        self.every = int(every)
        self.model = BodyModel.from_spec(model.spec)
        self.rig = rig.to("cpu")
        width, height = self.rig.canvas_size
        self.stride = max(1, round(max(width, height) / GRID_PX))
        ys = torch.arange(0, height, self.stride, dtype=torch.float32)
        xs = torch.arange(0, width, self.stride, dtype=torch.float32)
        self.qy, self.qx = torch.meshgrid(ys, xs, indexing="ij")  # (Hg, Wg) pixels
        sizes = torch.tensor(self.rig.image_sizes, dtype=torch.float32)  # (C, 2) w, h
        #: (C, Hg, Wg) the grid cells inside each camera's own image
        self.inside = (self.qx < sizes[:, 0, None, None]) & (self.qy < sizes[:, 1, None, None])

    def __call__(self, pose: torch.Tensor, obs: Observation) -> np.ndarray:
        """(C, 3) float64 per camera: the foreground's share of the image, the share of
        the foreground unexplained, the share of the model outside it; NaN where the
        camera has no image (all three), no foreground (the second) or no model in
        view (the third). pose: (D,) radians and metres."""
        with torch.inference_mode():
            kin = self.model.forward(pose.detach().to("cpu", torch.float32)[None])
            axes = project_axes(self.model, kin, self.rig)
            images = cone_images(
                axes.axis_pixels[0], axes.axis_depth[0], axes.radius_pixels[0], axes.cap_pixels[0]
            )  # fields (C, S)
            in_front = (axes.axis_depth[0] > 0).all(-1)  # (C, S)
            # The cones cover nothing outside the box around their images in every camera:
            # only the grid rows and columns inside it are tested.
            reach = axes.radius_pixels[0].amax(-1, keepdim=True)[..., None]  # (C, S, 1, 1)
            ends = axes.axis_pixels[0][in_front]  # (S', 2, 2) the cones in front
            spans = [
                torch.nonzero(
                    (line >= float((ends - reach[in_front])[..., k].min()))
                    & (line <= float((ends + reach[in_front])[..., k].max()))
                )
                for k, line in ((0, self.qx[0]), (1, self.qy[:, 0]))
            ] if len(ends) else []  # fmt: skip
            covered = torch.zeros(self.inside.shape, dtype=torch.bool)
            if spans and all(len(span) for span in spans):
                cols = slice(int(spans[0][0]), int(spans[0][-1]) + 1)
                rows = slice(int(spans[1][0]), int(spans[1][-1]) + 1)
                qx, qy = self.qx[rows, cols], self.qy[rows, cols]
                window = covered[:, rows, cols]  # a view: written in place
                for o in range(in_front.shape[-1]):  # the body's segments: a handful of cones
                    inside = cover(qx, qy, images, o, point_dims=2)[0]  # (C, h, w)
                    window |= inside & in_front[:, o, None, None]
            covered &= self.inside
            silhouette = obs.silhouette.to("cpu")[:, :: self.stride, :: self.stride]
            silhouette = silhouette & self.inside
            present = obs.present.to("cpu")
            foreground = silhouette.sum((-2, -1)).double()
            model = covered.sum((-2, -1)).double()
            both = (silhouette & covered).sum((-2, -1)).double()
            cells = self.inside.sum((-2, -1)).double()
        nan = torch.full_like(foreground, float("nan"))
        shares = torch.stack(
            [
                foreground / cells,
                torch.where(foreground > 0, 1.0 - both / foreground.clamp(min=1), nan),
                torch.where(model > 0, 1.0 - both / model.clamp(min=1), nan),
            ],
            dim=-1,
        )
        shares[~present] = float("nan")
        return shares.numpy()


@dataclass(frozen=True)
class FitCheck:
    """The run's fit (module docstring). unexplained, outside: (C,) per camera the
    median over frames; foreground_first: the foreground's mean share of the image
    over the first frames; frames: how many frames were measured; person_held: (C,)
    the learned background's hold on the person the segmenter found (None where the
    silhouettes did not come from such a background)."""

    names: tuple[str, ...]
    unexplained: np.ndarray
    outside: np.ndarray
    foreground_first: float
    frames: int
    thresholds: FitThresholds
    person_held: np.ndarray | None = None

    @property
    def person_held_share(self) -> float:
        """The mean over cameras of :attr:`person_held` (NaN without it)."""
        return person_held_share(self.person_held)

    @property
    def person_lost(self) -> bool:
        """The silhouettes hold too little of the person the segmenter found."""
        return self.thresholds.loses_person(self.person_held_share)

    @property
    def unexplained_share(self) -> float:
        return _mean(self.unexplained)

    @property
    def outside_share(self) -> float:
        return _mean(self.outside)

    @property
    def worst_outside_share(self) -> float:
        """The largest per-camera outside share (NaN where no camera measured one)."""
        finite = self.outside[np.isfinite(self.outside)]
        return float(finite.max()) if len(finite) else float("nan")

    @property
    def worst_camera(self) -> str:
        """The camera of :attr:`worst_outside_share` (the first where none measured)."""
        return self.names[int(np.nanargmax(np.where(np.isnan(self.outside), -1, self.outside)))]

    @property
    def poor(self) -> bool:
        """A share above its threshold (a camera-less run, NaN, counts as poor)."""
        u, o, w = self.unexplained_share, self.outside_share, self.worst_outside_share
        t = self.thresholds
        fits = u <= t.unexplained and o <= t.outside and w <= t.worst_outside
        return not fits or self.person_lost

    def as_dict(self) -> dict[str, Any]:
        """metrics.json's ``fit_check`` entry."""

        def rounded(values: np.ndarray) -> dict[str, float | None]:
            return {
                n: None if np.isnan(v) else round(float(v), 3)
                for n, v in zip(self.names, values, strict=True)
            }

        return {
            "verdict": "poor" if self.poor else "ok",
            "unexplained_share": _rounded(self.unexplained_share),
            "outside_share": _rounded(self.outside_share),
            "worst_outside_share": _rounded(self.worst_outside_share),
            "worst_camera": self.worst_camera,
            "unexplained_per_camera": rounded(self.unexplained),
            "outside_per_camera": rounded(self.outside),
            "foreground_share_first": _rounded(self.foreground_first),
            "frames": self.frames,
            "person_held_share": _rounded(self.person_held_share),
            "person_held_per_camera": (
                None if self.person_held is None else rounded(self.person_held)
            ),
            "thresholds": {
                "unexplained": self.thresholds.unexplained,
                "outside": self.thresholds.outside,
                "worst_outside": self.thresholds.worst_outside,
                "person_held": self.thresholds.person_held,
            },
        }


def _mean(values: np.ndarray) -> float:
    finite = values[np.isfinite(values)]
    return float(finite.mean()) if len(finite) else float("nan")


def _rounded(value: float) -> float | None:
    return None if not np.isfinite(value) else round(value, 3)


def fit_check(
    shares: np.ndarray,
    names: tuple[str, ...],
    thresholds: FitThresholds = THRESHOLDS,
    person_held: np.ndarray | None = None,
) -> FitCheck:
    """The run's :class:`FitCheck` from the per-frame shares (T, C, 3) of :class:`FitMeter`
    and, for silhouettes learned outside a person segmenter's masks, the background's
    ``person_held`` (C,)."""
    shares = np.asarray(shares, np.float64)

    def median(values: np.ndarray) -> np.ndarray:  # (T, C) -> (C,), NaN where none
        out = np.full(values.shape[1], np.nan)
        for c in range(values.shape[1]):  # C is a handful: not a hot path
            finite = values[:, c][np.isfinite(values[:, c])]
            if len(finite):
                out[c] = np.median(finite)
        return out

    first = shares[:FIRST_FRAMES, :, 0]
    return FitCheck(
        names=tuple(names),
        unexplained=median(shares[..., 1]),
        outside=median(shares[..., 2]),
        foreground_first=_mean(first.reshape(-1)),
        frames=int(shares.shape[0]),
        thresholds=thresholds,
        person_held=None if person_held is None else np.asarray(person_held, np.float64),
    )


def poor_fit_message(check: FitCheck, background: str | None, fit_move: int = 0) -> str:
    """One line: what the check measured, the likely cause and the fix.

    background: where the silhouettes' background came from: "plates", the frames of
    the recording it was learned from ("clip", "start", with "+segmenter" where it was
    learned outside a person segmenter's masks), "segmenter" (no background: the person
    segmenter's mask of every frame), or None (the sequence's own masks). fit_move: the
    run's steps of the fit move (torchhmc.pipeline.fit_move); where it was off and the
    silhouettes are the segmenter's, the move is named for a pose the search missed.
    """
    u, o, t = check.unexplained_share, check.outside_share, check.thresholds
    # no foreground in any measured frame: nothing to explain (the silhouettes are empty)
    left = (
        "the silhouettes are empty"
        if np.isnan(u)
        else f"the estimate leaves {u:.0%} of the foreground unexplained"
    )
    measured = (
        f"{left} and {o:.0%} of the model "
        f"lies outside it (medians over {check.frames} frames, mean of the cameras; worst "
        f"camera {check.worst_camera!r}, {check.worst_outside_share:.0%} outside; thresholds "
        f"{t.unexplained:.0%}, {t.outside:.0%} and {t.worst_outside:.0%} for one camera)"
    )
    segmenter = (
        "the person segmenter on every frame (observe.segmentation=person, the segment extra: "
        "docs/observe.md)"
    )
    if background == "segmenter":
        cause = (
            "the person segmenter's masks of each frame (observe.segmentation=person) leave "
            "silhouettes the model does not explain (limbs the segmenter missed or a pose the "
            "search did not find)"
        )
        fix = (
            "record background plates (background/CAM.png, or a short clip of the empty scene "
            "background/CAM.mp4: docs/sequences.md), or start= at a frame where the person is "
            "seen alone and whole"
        )
        if fit_move == 0:  # the silhouettes are the person's: the search may be at fault
            fix = (
                "fit_move=10 (every frame's estimate pulled onto the silhouettes, for a pose "
                f"the search did not find: docs/tracking.md), {fix}"
            )
    elif check.person_lost:
        measured = (
            f"the silhouettes of the learning frames hold {check.person_held_share:.0%} of the "
            f"person the segmenter finds there (mean of the cameras; threshold "
            f"{t.person_held:.0%}); {measured}"
        )
        cause = (
            "the background learned outside the person segmenter's masks keeps part of a "
            "person who stays in place (their still limbs over the filled-in background are "
            "taken for background or shadow), so the silhouettes lack them"
        )
        fix = (
            f"use {segmenter}, or record background plates (background/CAM.png, or a short "
            "clip of the empty scene background/CAM.mp4: docs/sequences.md)"
        )
    elif background is not None and background.endswith("+segmenter"):
        cause = (
            "the background learned outside the person segmenter's masks leaves silhouettes "
            "the model does not explain (limbs the segmenter missed, other people)"
        )
        fix = (
            f"use {segmenter}, record background plates (background/CAM.png, or a short "
            "clip of the empty scene background/CAM.mp4: docs/sequences.md), or start= at a "
            "frame where the person is seen alone and whole"
        )
    elif background not in (None, "plates"):
        cause = (
            f"the background was learned from the recording ({background}): a person who "
            "stays in place is absorbed into it (and other people who move stay in the "
            "foreground)"
        )
        fix = (
            "record background plates (background/CAM.png, or a short clip of the empty scene "
            f"background/CAM.mp4: docs/sequences.md), or use {segmenter}"
        )
    elif u > t.unexplained and o <= t.outside and check.worst_outside_share <= t.worst_outside:
        cause = (
            "the model covers only part of the silhouettes (another person, a moving object, "
            "a body too small)"
        )
        fix = f"start= at a frame where the person is seen alone and whole, or {segmenter}"
    elif u <= t.unexplained and o <= t.outside:  # only the worst camera's share is over
        cause = (
            f"in camera {check.worst_camera!r} the model lies off the silhouette while the "
            "other cameras fit (that camera's silhouettes or calibration, or a track lost there)"
        )
        fix = (
            f"check camera {check.worst_camera!r}'s calibration and plate (the overlay shows its "
            "silhouette and the model), or start= at a frame where the person is seen whole"
        )
    else:
        cause = "the model is far from the silhouettes (a wrong first pose, or the track was lost)"
        fix = (
            "start= at a frame where the person is seen whole, init=file init_file=PATH, "
            "and check that the plates show this scene"
        )
    return f"fit: poor: {measured}; likely cause: {cause}; fix: {fix}"
