"""One frame's observations for the likelihoods, and the Observer that makes them.

An :class:`Observation` holds, per camera, the silhouette, a fixed number of
pixels sampled from it, the skin blobs and whether the camera saw anything.
An :class:`Observer` turns a :class:`~torchhmc.sequence.loader.Frame` into
one: silhouettes from a background model (or the sequence's own masks),
skin blobs from a colour model, samples drawn with an explicit generator.
:func:`observer_from_config` builds one from conf/observe/default.yaml's
knobs, checked; :func:`observer_for_sequence` also fetches what the
background model learns from.

Pixel coordinates everywhere: x right, y down, the centre of the top-left
pixel at (0, 0) (torchhmc.camera.rig's convention).

Large images are observed at a reduced resolution (``max_pixels``): the
observer's :attr:`Observer.rig` is then the sequence's rig scaled to match
(:meth:`torchhmc.camera.rig.Rig.scaled`), and whatever pairs an observation
with cameras (the likelihood, the automatic initialisation) takes that rig.
Cameras of different image sizes share one canvas of the largest size, each
image at its top-left corner (pixel coordinates unchanged); a silhouette is
False outside its camera's own image.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Collection, Mapping, Sequence
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import torch
import yaml

from torchhmc.camera.rig import Rig, canvas_size
from torchhmc.errors import InputError
from torchhmc.field_checks import (
    Check,
    boolean,
    check_mapping,
    integer,
    number,
    one_of,
    pair,
    satisfies,
)
from torchhmc.observe.background import MODELS, BackgroundModel, SegmentKnobs
from torchhmc.observe.clip_background import learn_clip_background, learn_outside_person
from torchhmc.observe.edges import EdgeKnobs, edge_maps
from torchhmc.observe.person_segmenter import PERSON_SEGMENTERS, FollowedMasks, PoseSegmenter
from torchhmc.observe.skin import SkinBlobs, SkinDetector, SkinKnobs
from torchhmc.resources import config_file
from torchhmc.sequence.loader import Frame, SequenceFolder

logger = logging.getLogger("torchhmc")

SEGMENTATIONS = ("background", "given", "person")
#: Which frames a background model without plates learns from (``observe.learn_from``).
LEARN_FROM = ("clip", "start")
DEFAULT_SOURCE = "conf/observe/default.yaml"
#: The fewest pixels ``observe.max_pixels`` may ask for (64 x 64): below, a person is a speck.
MIN_PIXELS = 4096


#: The layers an Observer can make, by name, and how a user gets each one: what the
#: cues ask for (torchhmc.cues.registry: a cue names the layers it needs, the tracker
#: passes their union to the observer, which makes nothing else).
LAYERS: dict[str, str] = {
    "silhouette": "always made",
    "skin_blobs": "made where observe.skin is true (else the skin cue scores 0)",
    "foreground_samples": "made when a cue asks for them",
    "edges": "expected observe.edges: true",
}


def makeable_layers(edges: bool) -> frozenset[str]:
    """The layers an observer can make: every one of :data:`LAYERS`, edges only with
    edge knobs (``edges``: conf/observe ``edges: true``)."""
    return frozenset(name for name in LAYERS if name != "edges" or edges)


@dataclass(frozen=True)
class Observation:
    """What C cameras saw at one instant.

    index: the frame number. silhouette: (C, H, W) bool, True = person.
    foreground_samples: (C, M, 2) float32 pixel coordinates (x, y) of M
    silhouette pixels per camera, stratified over the silhouette in raster
    order, no pixel twice; foreground_valid: (C, M) bool, False for the
    padding rows (zeros) of a silhouette with fewer than M pixels; both None
    where the observer was not asked for "foreground_samples".
    blob_centres: (C, B, 2) float32 skin blob centroids (x, y), pixels;
    blob_areas: (C, B) float32 pixel counts; blob_valid: (C, B) bool
    (largest first, padding False). present: (C,) bool, False where the
    camera had no image (its silhouette is empty and means nothing).
    skin_enabled: False when the skin cue is off (grey images, or switched
    off), all blobs invalid then. image_size: (W, H) pixels. edges: (C, H, W)
    uint8 edge strength near the silhouette (torchhmc.observe.edges), or None
    when the observer makes none.
    """

    index: int
    silhouette: torch.Tensor
    foreground_samples: torch.Tensor | None
    foreground_valid: torch.Tensor | None
    blob_centres: torch.Tensor
    blob_areas: torch.Tensor
    blob_valid: torch.Tensor
    present: torch.Tensor
    skin_enabled: bool
    image_size: tuple[int, int]
    edges: torch.Tensor | None = None

    @property
    def num_cameras(self) -> int:
        return int(self.present.shape[0])

    @property
    def device(self) -> torch.device:
        return self.silhouette.device

    def to(self, device: str | torch.device) -> Observation:
        """The same observation with every tensor on ``device``."""
        device = torch.device(device)
        moved = {
            f.name: getattr(self, f.name).to(device)
            for f in fields(self)
            if isinstance(getattr(self, f.name), torch.Tensor)
        }
        return replace(self, **moved)


class Observer:
    """Makes an :class:`Observation` of each :class:`Frame`.

    segmentation: "background" (silhouettes from ``background``, a learned
    :class:`BackgroundModel`), "given" (the frame's own masks) or "person" (the person
    segmenter's mask of every frame, ``person``: a :class:`FollowedMasks`). skin: the
    skin detector's knobs, or None for no skin cue. num_samples: M, the
    foreground samples per camera. seed: the samples of frame ``index``
    come from a generator seeded with (seed, index), so they do not depend
    on which frames were observed before. edges: the edge maps' knobs, or
    None for none (the edge cue needs them). colour: False for grey sources
    (skin off); colour sources whose first frame turns out grey (equal
    channels) switch skin off too, with one logged note either way. device:
    where the observations' tensors go. source: how error messages name the
    configuration. rig: the cameras the observations are made in (their
    ``image_sizes`` the silhouettes'), or None; divisor: k, every frame is
    shrunk by k to ``rig``'s sizes (:func:`fit_images`) before anything else
    (the reduced resolution of ``max_pixels``; 1: frames observed as they come).
    layers: the layers to make (names of :data:`LAYERS`: what the active cues
    need, torchhmc.cues.likelihood.CueSettings.layers), or None for every one
    the knobs allow; the silhouette is always made (the rest stands on it).
    A layer it cannot make (edges without edge knobs, or a name it does not
    know) is an InputError naming ``observe`` (:attr:`provides` says what it can).
    """

    def __init__(
        self,
        *,
        rig: Rig | None = None,
        divisor: int = 1,
        segmentation: str = "background",
        background: BackgroundModel | None = None,
        person: FollowedMasks | None = None,
        skin: SkinKnobs | None = SkinKnobs(),  # noqa: B008 (frozen, so sharing it is safe)
        num_samples: int = 500,
        seed: int = 0,
        edges: EdgeKnobs | None = EdgeKnobs(),  # noqa: B008 (frozen)
        colour: bool = True,
        device: str | torch.device = "cpu",
        source: str = DEFAULT_SOURCE,
        layers: Collection[str] | None = None,
    ) -> None:
        if segmentation not in SEGMENTATIONS:
            raise InputError(
                source, "observe.segmentation", f"got {segmentation!r}, expected {SEGMENTATIONS}"
            )
        if segmentation == "background" and background is None:
            raise InputError(
                source,
                "observe.segmentation",
                "'background' needs background plates or frames to learn from, expected "
                "a BackgroundModel (or segmentation 'given' for a sequence with masks)",
            )
        if segmentation == "person" and person is None:
            raise InputError(
                source,
                "observe.segmentation",
                "'person' needs a person segmenter, expected a FollowedMasks",
            )
        if num_samples < 1:
            raise InputError(source, "observe.num_samples", f"got {num_samples}, expected >= 1")
        self.segmentation = segmentation
        self.person = person
        self.rig = rig
        if divisor < 1 or (divisor > 1 and rig is None):
            raise ValueError(f"divisor {divisor}, expected 1, or an integer >= 1 with a rig")
        self.divisor = int(divisor)
        self._outside = _outside_images(rig.image_sizes) if rig is not None else None
        self.background = background
        self.skin = SkinDetector(skin) if skin is not None else None
        self.max_blobs = skin.max_blobs if skin is not None else 1
        self.num_samples = int(num_samples)
        self.seed = int(seed)
        self.edges = edges
        self.colour = bool(colour)
        self.device = torch.device(device)
        self.source = source
        self._grey: bool | None = None if colour else True
        self._noted = False
        self._generator = torch.Generator()
        self.layers = self.provides if layers is None else frozenset({"silhouette", *layers})
        for name in sorted(self.layers - self.provides):
            how = LAYERS.get(name, f"expected one of {list(LAYERS)}")
            raise InputError(source, "observe", f"cannot make the layer {name!r} ({how})")

    @property
    def reads_masks(self) -> bool:
        """Whether :meth:`observe` reads the frames' own masks (``segmentation: given``),
        so a reader decodes them (SequenceFolder.frames' ``masks``) only then."""
        return self.segmentation == "given"

    @property
    def provides(self) -> frozenset[str]:
        """The layers this observer can make (:func:`makeable_layers`)."""
        return makeable_layers(self.edges is not None)

    def observe(self, frame: Frame) -> Observation:
        """The observation of ``frame`` (images (C, H, W, 3) uint8 BGR, present (C,) bool)."""
        images = self._fit(frame.images)
        c, h, w = images.shape[:3]
        present = np.asarray(frame.present, bool).copy()
        if self.segmentation == "given":
            if frame.masks is None:
                raise InputError(
                    self.source,
                    "observe.segmentation",
                    "'given' needs the sequence's foreground masks and this one has none, "
                    "expected 'background'",
                )
            silhouette = np.array(self._fit(frame.masks), bool)
            silhouette[~present] = False
        elif self.segmentation == "person":
            assert self.person is not None
            silhouette = self.person.segment(images, present)
        else:
            assert self.background is not None
            present &= self.background.ready
            silhouette = self.background.segment(images, present)
        if self._outside is not None:
            silhouette[self._outside] = False
        skin_on = "skin_blobs" in self.layers and self._skin_on(images, present)
        if skin_on and self.skin is not None:
            blobs = self.skin.detect(images, present, silhouette)
        else:
            blobs = SkinBlobs.empty(c, self.max_blobs)
        samples = valid = None
        if "foreground_samples" in self.layers:  # only the dual cue by samples reads them
            drawn, inside = self._sample(silhouette, frame.index)
            samples, valid = torch.from_numpy(drawn), torch.from_numpy(inside)
        edges = None
        if self.edges is not None and "edges" in self.layers:  # a few ms per frame
            edges = torch.from_numpy(edge_maps(images, silhouette, present, self.edges))
        observation = Observation(
            index=int(frame.index),
            silhouette=torch.from_numpy(silhouette),
            foreground_samples=samples,
            foreground_valid=valid,
            blob_centres=blobs.centres,
            blob_areas=blobs.areas,
            blob_valid=blobs.valid,
            present=torch.from_numpy(present),
            skin_enabled=skin_on,
            image_size=(w, h),
            edges=edges,
        )
        return observation if self.device.type == "cpu" else observation.to(self.device)

    def _fit(self, images: np.ndarray) -> np.ndarray:
        """Frames (C, H, W, ...) at the input sizes -> at the rig's (unchanged without scaling)."""
        if self.divisor == 1 or self.rig is None:
            return images
        return fit_images(images, self.rig.image_sizes, self.divisor)

    def _skin_on(self, images: np.ndarray, present: np.ndarray) -> bool:
        if self.skin is None:
            return False
        if self._grey is None:
            seen = np.flatnonzero(present)
            if len(seen) == 0:
                return False  # nothing to judge the source by yet
            # Decided once, on the first frame with an image: a colour source
            # shows unequal channels almost everywhere.
            self._grey = all(
                np.array_equal(images[cam, ..., 0], images[cam, ..., 1])
                and np.array_equal(images[cam, ..., 1], images[cam, ..., 2])
                for cam in seen
            )
        if self._grey and not self._noted:
            self._noted = True
            logger.info("observe: grey images, so the skin cue is off (no colour to find skin by)")
        return not self._grey

    def _sample(self, silhouette: np.ndarray, index: int) -> tuple[np.ndarray, np.ndarray]:
        """Samples (C, M, 2) float32 and their validity (C, M) bool from masks (C, H, W) bool."""
        c = silhouette.shape[0]
        # torch's CPU generator keeps only 32 bits of a seed: mix (seed, index) into 32 well.
        mixed = np.random.SeedSequence([self.seed, int(index) & 0xFFFFFFFF]).generate_state(1)
        self._generator.manual_seed(int(mixed[0]))
        jitter = torch.rand((c, self.num_samples), generator=self._generator, dtype=torch.float64)
        return spread_samples(silhouette, self.num_samples, jitter.numpy())


def spread_samples(
    silhouette: np.ndarray, m: int, jitter: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """M pixels (C, M, 2) float32 (x, y) of each camera's silhouette and their validity
    (C, M) bool, from masks (C, H, W) bool: one pixel from each of M equal runs of the
    raster-ordered silhouette, at ``jitter`` (C, M) in [0, 1) along its run, so the whole
    figure is covered and no pixel repeats; every pixel (the rest invalid) where a
    silhouette has fewer than M."""
    c = silhouette.shape[0]
    strata = np.arange(m + 1, dtype=np.int64)
    samples = np.zeros((c, m, 2), np.float32)
    valid = np.zeros((c, m), bool)
    for cam in range(c):
        # findNonZero gives (x, y) in raster order, ~10x faster than a 2-D np.nonzero.
        found = cv2.findNonZero(np.ascontiguousarray(silhouette[cam]).view(np.uint8))
        if found is None:
            continue
        points = found.reshape(-1, 2)  # (x, y) rows; OpenCV versions differ in the middle axis
        n = len(points)
        if n >= m:
            bounds = strata * n // m
            pick = bounds[:-1] + (jitter[cam] * np.diff(bounds)).astype(np.int64)
            samples[cam] = points[pick]
            valid[cam] = True
        else:
            samples[cam, :n] = points
            valid[cam, :n] = True
    return samples, valid


def reduction(rig: Rig, max_pixels: int) -> int:
    """k, the integer the images are divided by: the smallest whose shrunk largest image
    has at most ``max_pixels`` pixels (1: observed as they are, as with ``max_pixels`` 0).
    An integer: area averaging by 1/k is exact and OpenCV's fast path (0.6 ms against
    16 ms for a 1080 x 1920 image at 1/2 and at 0.385, one thread)."""
    largest = max(w * h for w, h in rig.image_sizes)
    if max_pixels == 0 or largest <= max_pixels:
        return 1
    return math.ceil(math.sqrt(largest / max_pixels) - 1e-9)


def observation_rig(rig: Rig, max_pixels: int) -> Rig:
    """The cameras observations are made in: ``rig`` itself when its largest image has
    at most ``max_pixels`` pixels (or ``max_pixels`` is 0), else ``rig.scaled(1 / k)``
    with k from :func:`reduction` (a 1080 x 1920 rig at 640 x 480's 307200: k 3, 360 x 640)."""
    k = reduction(rig, max_pixels)
    return rig if k == 1 else rig.scaled(1.0 / k)


def fit_images(images: np.ndarray, new_sizes: Sequence[tuple[int, int]], k: int) -> np.ndarray:
    """Shrink each camera's image by the integer ``k``, averaging k x k areas (cv2.INTER_AREA).

    images: (C, H, W, 3) uint8 or (C, H, W) bool/uint8 on a canvas, each camera's
    image at its top-left. new_sizes: the shrunk (width, height) per camera, as
    ``Rig.scaled(1 / k)`` gives them: camera ``c``'s first ``k w'`` columns and
    ``k h'`` rows are averaged (at most k - 1 dropped at the right and bottom).
    Returns the same kind on the canvas of ``new_sizes``, each image at its
    top-left, zeros (False) elsewhere. A bool mask is averaged as 0/255 and kept
    where at least half covered. ``k`` 1 returns ``images`` itself.
    """
    if k == 1:
        return images
    boolean = images.dtype == bool
    width, height = canvas_size(new_sizes)
    out = np.zeros((len(images), height, width, *images.shape[3:]), images.dtype)
    for c, (nw, nh) in enumerate(new_sizes):
        source = images[c, : k * nh, : k * nw]
        if boolean:
            source = source.view(np.uint8) * np.uint8(255)
        resized = cv2.resize(source, (nw, nh), interpolation=cv2.INTER_AREA)
        out[c, :nh, :nw] = resized >= 128 if boolean else resized
    return out


def _outside_images(sizes: Sequence[tuple[int, int]]) -> np.ndarray | None:
    """(C, H, W) bool: True on the canvas outside each camera's own image; None when
    every camera has the canvas's size."""
    width, height = canvas_size(sizes)
    if all((w, h) == (width, height) for w, h in sizes):
        return None
    outside = np.ones((len(sizes), height, width), bool)
    for c, (w, h) in enumerate(sizes):
        outside[c, :h, :w] = False
    return outside


def _pixels(lo: int, hi: int) -> Check:
    """``max_pixels``: 0 (full resolution) or an integer in [lo, hi]."""
    rule = integer(lo, hi)
    return satisfies(
        lambda v: integer(0, 0).accepts(v) or rule.accepts(v),
        f"0 (full resolution) or an integer in [{lo}, {hi}]",
        int,
    )


def _count(lo: int, hi: int) -> Check:
    return integer(lo, hi, interval=True)


#: Every observe knob's check (conf/observe/default.yaml holds the defaults).
RULES: dict[str, Check] = {
    "segmentation": one_of(("auto", *SEGMENTATIONS)),
    "learn_frames": _count(1, 100_000),
    "learn_from": one_of(LEARN_FROM),
    "learn_refine": boolean(),
    "person_segmenter": one_of(PERSON_SEGMENTERS),
    "person_widen_px": _count(0, 101),
    "model": one_of(MODELS),
    "threshold": number(0.1, 200.0),
    "noise_sigma": number(0.1, 100.0),
    "chroma_threshold": number(0.0, 200.0),
    "shadow_min_ratio": number(0.0, 1.0),
    "gain_compensation": boolean(),
    "mog2_var_threshold": number(0.1, 10_000.0),
    "mog2_learning_rate": number(0.0, 1.0),
    "open_px": _count(0, 101),
    "close_px": _count(0, 101),
    "hole_area": number(0.0, 1e8),
    "min_area": number(0.0, 1e8),
    "skin": boolean(),
    "skin_y": pair(0, 255, integers=True),
    "skin_cr": pair(0, 255, integers=True),
    "skin_cb": pair(0, 255, integers=True),
    "skin_in_foreground": boolean(),
    "skin_open_px": _count(0, 101),
    "min_blob_area": number(0.0, 1e8),
    "max_blobs": _count(1, 256),
    "edges": boolean(),
    "edge_dilate_px": _count(0, 101),
    "edge_blur_px": number(0.0, 50.0),
    "edge_percentile": number(1.0, 100.0),
    "num_samples": _count(1, 10_000_000),
    "seed": _count(0, 2**31 - 1),
    "max_pixels": _pixels(MIN_PIXELS, 10**9),
}
KNOBS: tuple[str, ...] = tuple(RULES)


def _shipped_defaults() -> dict[str, Any]:
    path = config_file("observe", "default")
    raw = yaml.safe_load(Path(path).read_text())
    return check_mapping(RULES, raw, str(path), "observe.")


def check_config(cfg: Mapping[str, Any], source: str = DEFAULT_SOURCE) -> dict[str, Any]:
    """Every knob, checked: ``cfg``'s values over the shipped defaults.

    Raises :class:`InputError` naming ``observe.<key>`` for an unknown key,
    a wrong type or a value out of range.
    """
    if not isinstance(cfg, Mapping):
        raise InputError(source, "observe", f"got {type(cfg).__name__}, expected a mapping")
    values = _shipped_defaults()
    values.update(check_mapping(RULES, cfg, source, "observe."))
    return values


def _fitted(images: np.ndarray, seen: Rig | None, divisor: int) -> np.ndarray:
    """Images (C, H, W, 3) uint8 (or plates) fitted to the observation's cameras ``seen``
    (reduced by ``divisor``); as they are without a rig."""
    return images if seen is None else fit_images(images, seen.image_sizes, divisor)


def _stacked(
    frames: Sequence[Frame], seen: Rig | None, divisor: int
) -> tuple[np.ndarray, np.ndarray]:
    """``frames``' images (N, C, H, W, 3) uint8, fitted as :func:`_fitted`, and their
    present flags (N, C) bool."""
    images = np.stack([_fitted(f.images, seen, divisor) for f in frames])
    return images, np.stack([np.asarray(f.present, bool) for f in frames])


def _background_model(
    k: dict[str, Any],
    background: np.ndarray | Sequence[Frame] | None,
    seen: Rig | None,
    divisor: int,
    source: str,
) -> BackgroundModel | None:
    """The background model segmentation "background" uses (None for "given", "person"): from the
    plates, or learned from the frames (outside a person segmenter's masks, or refined
    with the other cameras' hulls, or plainly), the images fitted to the observation's
    cameras ``seen`` (reduced by ``divisor``). k: the checked knobs."""

    model = None
    segmenter = None
    if k["segmentation"] == "background" and k["person_segmenter"] != "none":
        if k["model"] != "statistical":
            raise InputError(
                source,
                "observe.person_segmenter",
                f"{k['person_segmenter']!r} learns a statistical background and observe.model "
                f"is {k['model']!r}, expected observe.model statistical or person_segmenter none",
            )
        segmenter = PoseSegmenter(source=source)
    if k["segmentation"] == "background":
        knobs = SegmentKnobs(**{f.name: k[f.name] for f in fields(SegmentKnobs)})
        sizes = None if seen is None else seen.image_sizes
        if isinstance(background, np.ndarray):
            if segmenter is not None:
                logger.info("observe: background plates, so observe.person_segmenter is unused")
            plates = _fitted(background, seen, divisor)
            model = BackgroundModel.from_plates(plates, knobs, sizes=sizes)
        elif background is not None and len(background) > 0:
            images, present = _stacked(background, seen, divisor)
            if segmenter is not None:
                model = learn_outside_person(
                    images, present, segmenter, knobs, sizes, k["person_widen_px"]
                )
            elif k["learn_refine"] and seen is not None:
                model = learn_clip_background(images, present, seen, knobs)
            else:
                model = BackgroundModel.from_frames(images, present, knobs, sizes)
        else:
            raise InputError(
                source,
                "observe.segmentation",
                "'background' needs background plates or frames to learn from and got none, "
                "expected 'given' for a sequence with its own masks",
            )
    return model


def observer_from_config(
    cfg: Mapping[str, Any],
    background: np.ndarray | Sequence[Frame] | None,
    colour: bool,
    device: str | torch.device = "cpu",
    source: str = DEFAULT_SOURCE,
    rig: Rig | None = None,
    layers: Collection[str] | None = None,
) -> Observer:
    """An :class:`Observer` from conf/observe knobs (a plain dict; missing keys take the defaults).

    background: what segmentation "background" learns from: plates
    (C, H, W, 3) uint8 BGR, or frames of the sequence (a list of
    :class:`Frame`); ignored for "given"; for "person", frames whose surest detection
    per camera is where the segmenter looks first (:class:`FollowedMasks`; needs
    ``rig`` and the segment extra). colour: False for grey sources.
    rig: the sequence's cameras; with frames and ``learn_refine``, the
    background is learned again with the person masked out by the other
    cameras (:func:`torchhmc.observe.clip_background.learn_clip_background`);
    with frames and ``person_segmenter`` "pose", it is learned outside the person's
    masks instead (:func:`torchhmc.observe.clip_background.learn_outside_person`;
    needs the segment extra, an InputError naming it where absent).
    With a rig, images larger than ``max_pixels`` are observed reduced
    (:func:`observation_rig`; the observer's ``rig`` is the scaled one);
    without one, at the size they come. layers: what to make (:class:`Observer`).
    Raises :class:`InputError` naming ``observe.<key>`` for a bad knob, and
    ``observe.segmentation`` when "background" has nothing to learn from.
    """
    k = check_config(cfg, source)
    if k["segmentation"] == "auto":  # no sequence to ask for masks: learn a background
        k["segmentation"] = "background"
    divisor = reduction(rig, k["max_pixels"]) if rig is not None else 1
    seen = observation_rig(rig, k["max_pixels"]) if rig is not None else None
    if seen is not None and divisor > 1:
        logger.info(
            "observe: images observed at 1/%d, %s pixels (observe.max_pixels=%d; "
            "0: full resolution)",
            divisor,
            ", ".join(f"{w} x {h}" for w, h in dict.fromkeys(seen.image_sizes)),
            k["max_pixels"],
        )
    model = _background_model(k, background, seen, divisor, source)
    person = None
    if k["segmentation"] == "person":
        if k["person_segmenter"] != "none":
            logger.info(
                "observe: silhouettes from the person segmenter on every frame "
                "(observe.segmentation=person), so observe.person_segmenter is unused"
            )
        if rig is None:
            raise InputError(
                source, "observe.segmentation", "'person' needs the cameras, expected a rig"
            )
        segmenter = PoseSegmenter(source=source, option="observe.segmentation", name="person")
        frames = present = None
        if isinstance(background, Sequence) and len(background) > 0:  # where to look first
            frames, present = _stacked(background, seen, divisor)
        person = FollowedMasks(segmenter, list(seen.image_sizes), frames, present)
    skin = None
    if k["skin"]:
        skin = SkinKnobs(
            y=k["skin_y"],
            cr=k["skin_cr"],
            cb=k["skin_cb"],
            in_foreground=k["skin_in_foreground"],
            open_px=k["skin_open_px"],
            min_blob_area=k["min_blob_area"],
            max_blobs=k["max_blobs"],
        )
    edges = None
    if k["edges"]:
        edges = EdgeKnobs(k["edge_dilate_px"], k["edge_blur_px"], k["edge_percentile"])
    return Observer(
        rig=seen,
        divisor=divisor,
        segmentation=k["segmentation"],
        background=model,
        person=person,
        skin=skin,
        num_samples=k["num_samples"],
        seed=k["seed"],
        edges=edges,
        colour=colour,
        device=device,
        source=source,
        layers=layers,
    )


def observer_for_sequence(
    cfg: Mapping[str, Any],
    sequence: SequenceFolder,
    device: str | torch.device = "cpu",
    source: str = DEFAULT_SOURCE,
    layers: Collection[str] | None = None,
) -> Observer:
    """:func:`observer_from_config` for a sequence: its plates, else ``learn_frames`` of its
    frames (spread over the clip, or its first: ``learn_from``, :func:`learning_frames`).

    segmentation "auto" (the default) is "given" for a sequence with its own
    foreground masks (bodytrack's FG*; said in one logged line), else "background".
    """
    k = check_config(cfg, source)
    if k["segmentation"] == "auto":
        k["segmentation"] = "given" if sequence.has_foreground_masks else "background"
        if k["segmentation"] == "given":
            logger.info(
                "observe: silhouettes from the sequence's own foreground masks (FG*); "
                "observe.segmentation=background learns a background model instead"
            )
    cfg = {**cfg, "segmentation": k["segmentation"]}
    background: np.ndarray | list[Frame] | None = None
    if k["segmentation"] == "person":  # no background; frames to find the person in first
        indices = learning_frames(sequence.num_frames, k["learn_frames"], k["learn_from"])
        background = list(sequence.frames_at(indices))
    elif k["segmentation"] == "background":
        background = sequence.background()
        if background is None:
            indices = learning_frames(sequence.num_frames, k["learn_frames"], k["learn_from"])
            background = list(sequence.frames_at(indices))
    return observer_from_config(
        cfg, background, sequence.colour, device, source, sequence.rig, layers
    )


def learning_frames(num_frames: int, count: int, learn_from: str = "clip") -> list[int]:
    """The frames (ascending, unique) a background model without plates learns from.

    ``clip``: ``count`` frames spread evenly over the whole clip, first and
    last included, so that a person who moves at all uncovers each pixel in
    most of them (the per-pixel median is then the empty scene); ``start``:
    the first ``count``. A person who stands still through the whole clip
    stays in the median either way: such a recording needs plates.
    """
    count = max(1, min(int(count), int(num_frames)))
    if learn_from == "start":
        return list(range(count))
    if learn_from != "clip":
        raise ValueError(f"learn_from {learn_from!r}, expected one of {LEARN_FROM}")
    return sorted({int(i) for i in np.rint(np.linspace(0, num_frames - 1, count))})
