"""The empty scene learned from the clip itself, the person masked out by the other cameras.

A recording without plates learns its background from frames spread over the
clip (per pixel the median). Where the person covers a pixel in most of those
frames (someone walking along a camera's line of sight stays in the middle of
its image), that median is the person, and the camera no longer sees them
there. Two passes fix what can be fixed:

1. The per-pixel median and sigma of every camera
   (:meth:`BackgroundModel.from_frames`), and each learning frame segmented
   with them.
2. For every frame and camera, the visual hull of the *other* cameras'
   silhouettes (a coarse grid, :func:`torchhmc.observe.hull.inside_silhouettes`,
   its largest group) projected into this camera and widened: where the
   person is, as far as the others can tell. The median and sigma are learned
   again per pixel over the frames in which neither that projection nor the
   camera's own first-pass silhouette covers it, and at least the 30 % of
   frames in which the pixel lies farthest outside (or least deep inside)
   those masks, which are wider than the person.

A person who never leaves a place (exercises on the spot) still stays in the
background there. For them, :func:`learn_outside_person` learns each pixel's
median over the frames in which a person segmenter
(:mod:`torchhmc.observe.person_segmenter`, ``observe.person_segmenter``) does
not put the person there, and fills the pixels the person covers in every frame
from around them (OpenCV's Telea inpainting), so that the person stands out of
the background wherever they are. Images: (N, C, H, W, 3) uint8 BGR; world
metres, z up.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Sequence
from typing import Protocol

import cv2
import numpy as np
import torch
from tqdm import tqdm

from torchhmc.camera.rig import Rig
from torchhmc.observe.background import BackgroundModel, SegmentKnobs, StatisticalCamera
from torchhmc.observe.hull import BOTTOM_M, TOP_M, grid_centres, largest_group, rig_centre

#: The masking grid's voxel edge, metres (coarse: the mask is widened anyway).
VOXEL_M = 0.08
#: The projected hull is widened by this many voxel radii (the 2-camera hull's
#: ragged edge, the person's motion blur) and the own silhouette by this many pixels.
WIDEN_VOXELS = 0.6
OWN_WIDEN_PX = 7
#: A pixel learns from at least this share of the frames (those where it lies
#: farthest from where the person may be), however many cover it.
KEEP_SHARE = 0.3
#: Masked passes after the plain median (each sees the silhouettes the last one gave).
PASSES = 2
#: The radius of the inpainting that fills what the person covers in every frame, pixels.
INPAINT_RADIUS_PX = 5

log = logging.getLogger("torchhmc")


def _grid_in_cameras(rig: Rig) -> tuple[np.ndarray, np.ndarray, np.ndarray, tuple[int, ...]]:
    """The masking grid once for a static rig: flat pixel index (C, V), seen (C, V),
    depth (C, V) and the grid's shape."""
    centre = rig_centre(rig).cpu().numpy()
    reach = float(np.median(np.linalg.norm(rig.centres.double().cpu().numpy() - centre, axis=1)))
    lower = np.array([centre[0] - reach, centre[1] - reach, BOTTOM_M])
    upper = np.array([centre[0] + reach, centre[1] + reach, TOP_M])
    points, shape = grid_centres(lower, upper, VOXEL_M)
    pixels, depth = rig.to("cpu", torch.float32).project(points.float())  # (C, V, 2), (C, V)
    w, h = rig.canvas_size  # the flat index is into the canvas; each camera sees its own part
    own = torch.tensor(rig.image_sizes, dtype=torch.long)  # (C, 2)
    x = torch.round(pixels[..., 0]).long()
    y = torch.round(pixels[..., 1]).long()
    seen = (depth > 0) & (x >= 0) & (x < own[:, :1]) & (y >= 0) & (y < own[:, 1:])
    index = (y.clamp(0, h - 1) * w + x.clamp(0, w - 1)).numpy()
    return index, seen.numpy(), depth.numpy(), shape


def person_masks(
    silhouettes: np.ndarray, rig: Rig, grid: tuple[np.ndarray, ...] | None = None
) -> np.ndarray:
    """(C, H, W) bool: per camera, where the other cameras' hull (silhouettes (C, H, W)
    bool) puts the person, projected and widened; all False for a camera that fewer
    than two other cameras with a silhouette can place anything for."""
    index, seen, depth, shape = grid if grid is not None else _grid_in_cameras(rig)
    c, h, w = silhouettes.shape
    inside = np.take_along_axis(silhouettes.reshape(c, -1), index, axis=1) & seen  # (C, V)
    showing = silhouettes.reshape(c, -1).any(axis=1)
    fx = rig.K[:, 0, 0].cpu().numpy()
    out = np.zeros((c, h, w), bool)
    for cam in range(c):
        others = [o for o in range(c) if o != cam and showing[o]]
        if len(others) < 2:
            continue
        occupied = largest_group(inside[others].all(axis=0).reshape(shape)).reshape(-1)
        hits = occupied & seen[cam]
        if not hits.any():
            continue
        flat = np.zeros(h * w, np.uint8)
        flat[index[cam, hits]] = 1
        radius = WIDEN_VOXELS * VOXEL_M * fx[cam] / max(float(np.median(depth[cam, hits])), 0.1)
        size = 2 * int(np.ceil(radius)) + 1
        kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (size, size))
        out[cam] = cv2.dilate(flat.reshape(h, w), kernel) > 0
    return out


def masked_median(values: np.ndarray, keep: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-pixel median (H, W, 3) float32 of values (N, H, W, 3) over the frames where
    ``keep`` (N, H, W) is True, and (H, W) bool where no frame is kept."""
    stacked = np.where(keep[..., None], values.astype(np.float32), np.nan)
    ordered = np.sort(stacked, axis=0)  # NaN last
    count = keep.sum(axis=0)  # (H, W)
    low = np.clip((count - 1) // 2, 0, None)[None, ..., None]
    high = np.clip(count // 2, 0, None)[None, ..., None]
    low = np.broadcast_to(low, (1, *values.shape[1:]))
    high = np.broadcast_to(high, (1, *values.shape[1:]))
    median = 0.5 * (
        np.take_along_axis(ordered, low, axis=0)[0] + np.take_along_axis(ordered, high, axis=0)[0]
    )
    return median, count == 0


def learn_clip_background(
    images: np.ndarray, present: np.ndarray, rig: Rig, knobs: SegmentKnobs | None = None
) -> BackgroundModel:
    """The statistical background model of frames images (N, C, H, W, 3) uint8 BGR,
    present (N, C) bool, learned in the two passes of the module docstring (MOG2,
    or fewer than three cameras: the first pass alone)."""
    knobs = knobs or SegmentKnobs()
    n, c = images.shape[:2]
    passes = PASSES if knobs.model == "statistical" and c >= 3 else 0
    # Minutes on HD video: say what is going on, and show it on a terminal.
    log.info(
        "background: learning the empty scene from %d frames of %d cameras (no plates): "
        "a median, then %d passes with the person masked out",
        n,
        c,
        passes,
    )
    begun = time.perf_counter()
    with tqdm(
        total=1 + passes * (n + c), desc="background", unit="step", leave=False, disable=None
    ) as bar:
        model = BackgroundModel.from_frames(images, present, knobs, rig.image_sizes)
        bar.update()
        for _ in range(passes):
            model = _relearn(model, images, present, rig, knobs, bar.update)
    log.info("background: learned in %.1f s", time.perf_counter() - begun)
    return model


def _relearn(
    first: BackgroundModel,
    images: np.ndarray,
    present: np.ndarray,
    rig: Rig,
    knobs: SegmentKnobs,
    step: Callable[[], object] = lambda: None,
) -> BackgroundModel:
    """One more pass: the frames segmented with ``first``, the person masked out;
    ``step`` is called after each frame masked and each camera learned (progress)."""
    n, c = images.shape[:2]
    silhouettes = np.stack([first.segment(images[i], present[i]) for i in range(n)])
    grid = _grid_in_cameras(rig)
    own = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * OWN_WIDEN_PX + 1,) * 2)
    cameras: list[StatisticalCamera | None] = [None] * c
    covered = np.zeros(silhouettes.shape, bool)
    for i in range(n):
        others = person_masks(silhouettes[i], rig, grid)
        for cam in range(c):
            widened = cv2.dilate(silhouettes[i, cam].view(np.uint8), own) > 0
            covered[i, cam] = others[cam] | widened
        step()
    for cam in range(c):
        frames = present[:, cam]
        statistics = first.statistics(cam)
        step()
        if not frames.any() or statistics is None:
            continue
        mean, sigma = statistics
        w, h = first.sizes[cam]
        stack = images[frames, cam, :h, :w]
        keep = _frames_to_keep(np.ascontiguousarray(covered[frames, cam, :h, :w]))
        median, never = masked_median(stack, keep)
        median[never] = mean[never]
        centre = np.abs(stack.astype(np.float32) - median)
        spread, _ = masked_median(centre, keep)
        new_sigma = np.maximum(knobs.noise_sigma, 1.4826 * spread.mean(axis=-1))
        new_sigma = np.where(never | (keep.sum(axis=0) < 3), sigma, new_sigma)
        cameras[cam] = StatisticalCamera(median, new_sigma.astype(np.float32), knobs)
    return BackgroundModel(cameras, first.image_size, knobs, first.sizes)


def _frames_to_keep(covered: np.ndarray) -> np.ndarray:
    """(N, H, W) bool: the frames each pixel learns from, given where the person may
    be, covered (N, H, W) bool. Every frame that leaves the pixel uncovered, and at
    least the ``KEEP_SHARE`` of the frames in which it lies farthest outside the
    mask, or least deep inside it (the masks are wider than the person: a pixel that
    every mask covers is still uncovered where it sits at a mask's edge)."""
    n = covered.shape[0]
    signed = np.empty(covered.shape, np.float32)
    for i in range(n):
        inside = covered[i].astype(np.uint8)
        outside = cv2.distanceTransform(1 - inside, cv2.DIST_L2, 3)
        depth = cv2.distanceTransform(inside, cv2.DIST_L2, 3)
        signed[i] = outside - depth
    least = max(1, int(np.ceil(KEEP_SHARE * n)))
    rank = np.argsort(np.argsort(-signed, axis=0), axis=0)  # 0: farthest outside
    return ~covered | (rank < least)


class PersonMasker(Protocol):
    """What :func:`learn_outside_person` needs of a person segmenter
    (:class:`torchhmc.observe.person_segmenter.PoseSegmenter`)."""

    def masks(self, images: np.ndarray) -> np.ndarray:
        """(N, H, W) bool: the person in each of one camera's frames (N, H, W, 3) uint8 BGR."""
        ...


def learn_outside_person(
    images: np.ndarray,
    present: np.ndarray,
    segmenter: PersonMasker,
    knobs: SegmentKnobs | None = None,
    sizes: Sequence[tuple[int, int]] | None = None,
    widen_px: int = 9,
) -> BackgroundModel:
    """The statistical background model of frames images (N, C, H, W, 3) uint8 BGR,
    present (N, C) bool, learned outside the person.

    Per camera, ``segmenter``'s masks of the person in its frames, widened by ``widen_px``
    pixels (its ragged edge, hair, motion blur), is left out: each pixel's mean is
    the median of the frames that leave it uncovered, its sigma 1.4826 times their
    median absolute deviation (with at least 3 such frames; floored at
    ``knobs.noise_sigma``). The pixels the person covers in every frame are filled
    from around them (:data:`INPAINT_RADIUS_PX`, OpenCV's Telea inpainting), mean
    and sigma alike. ``sizes``: each camera's (width, height) at the top-left of the
    canvas (default: every camera fills it). A camera present in no frame gets no model.
    """
    knobs = knobs or SegmentKnobs()
    if knobs.model != "statistical":
        raise ValueError(f"model {knobs.model!r}: learning outside the person needs 'statistical'")
    images = np.asarray(images)
    n, c, canvas_h, canvas_w = images.shape[:4]
    present = np.asarray(present, bool)
    sizes = tuple(sizes) if sizes is not None else ((canvas_w, canvas_h),) * c
    size = 2 * max(int(widen_px), 0) + 1
    widen = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (size, size))
    log.info(
        "background: learning the empty scene from %d frames of %d cameras (no plates) "
        "outside the person segmenter's masks (observe.person_segmenter)",
        n,
        c,
    )
    begun = time.perf_counter()
    cameras: list[StatisticalCamera | None] = []
    found_person: list[np.ndarray | None] = []  # per camera (N_c, h, w): its present frames
    with tqdm(total=n * c, desc="background", unit="image", leave=False, disable=None) as bar:
        for cam, (w, h) in enumerate(sizes):
            stack = images[present[:, cam], cam, :h, :w]
            if len(stack) == 0:
                cameras.append(None)
                found_person.append(None)
                bar.update(n)
                continue
            person = np.asarray(segmenter.masks(np.ascontiguousarray(stack)), bool)
            found_person.append(person)
            covered = np.empty(stack.shape[:3], bool)
            for i in range(len(stack)):
                covered[i] = cv2.dilate(person[i].view(np.uint8), widen) > 0
            bar.update(n)
            cameras.append(_outside_person(stack, ~covered, knobs))
            found = int(covered.any(axis=(1, 2)).sum())
            log.info(
                "background: camera %d: the person found in %d of %d frames, covering %.1f %% "
                "of its pixels in every frame (filled from around them)",
                cam,
                found,
                len(stack),
                100.0 * covered.all(axis=0).mean(),
            )
            if found < len(stack) / 2:
                log.warning(
                    "background: camera %d: the person segmenter found no person in %d of %d "
                    "frames, so a person who stays in place may stay in its background there "
                    "(record background plates: docs/sequences.md)",
                    cam,
                    len(stack) - found,
                    len(stack),
                )
    model = BackgroundModel(cameras, (canvas_w, canvas_h), knobs, sizes)
    held = model.person_held = person_held(model, images, present, found_person)
    log.info(
        "background: learned in %.1f s; its silhouettes of the learning frames hold %s of "
        "the person the segmenter finds",
        time.perf_counter() - begun,
        ", ".join("-" if np.isnan(v) else f"{v:.0%}" for v in held),
    )
    return model


def person_held(
    model: BackgroundModel,
    images: np.ndarray,
    present: np.ndarray,
    person: Sequence[np.ndarray | None],
) -> np.ndarray:
    """(C,) per camera, the median over the learning frames images (N, C, H, W, 3) uint8,
    present (N, C) bool, of the share of the segmenter's mask of the person (``person``:
    per camera (N_c, h, w) bool over its present frames, or None) that ``model``'s own
    silhouette of the same frame holds; NaN where the segmenter found nobody. A person
    who stays in place and whose still limbs the learned background keeps (or its
    shadow test drops) leaves a low share: the silhouettes lack what the segmenter sees."""
    n, c = present.shape
    shares: list[list[float]] = [[] for _ in range(c)]
    seen = np.zeros(c, np.int64)  # each camera's next row in ``person``
    for i in range(n):
        silhouettes = model.segment(images[i], present[i])
        for cam in range(c):  # a handful of cameras, once per learning frame
            if not present[i, cam] or person[cam] is None:
                continue
            mask = person[cam][seen[cam]]
            seen[cam] += 1
            h, w = mask.shape
            area = int(mask.sum())
            if area:
                shares[cam].append(float((silhouettes[cam, :h, :w] & mask).sum()) / area)
    return np.array([float(np.median(v)) if v else float("nan") for v in shares])


def _outside_person(stack: np.ndarray, keep: np.ndarray, knobs: SegmentKnobs) -> StatisticalCamera:
    """One camera's model from its frames stack (N, H, W, 3) uint8 where keep (N, H, W)
    bool is True (:func:`learn_outside_person`)."""
    median, never = masked_median(stack, keep)
    median[never] = 0.0
    spread, _ = masked_median(np.abs(stack.astype(np.float32) - median), keep)
    sigma = np.maximum(knobs.noise_sigma, 1.4826 * spread.mean(axis=-1))
    sigma = np.where(keep.sum(axis=0) < 3, knobs.noise_sigma, sigma).astype(np.float32)
    if never.any():
        hole = never.view(np.uint8)
        mean = np.clip(np.rint(median), 0, 255).astype(np.uint8)
        median = cv2.inpaint(mean, hole, INPAINT_RADIUS_PX, cv2.INPAINT_TELEA).astype(np.float32)
        sigma = cv2.inpaint(sigma, hole, INPAINT_RADIUS_PX, cv2.INPAINT_TELEA)
    return StatisticalCamera(median, sigma, knobs)
