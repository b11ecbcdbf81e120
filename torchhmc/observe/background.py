"""Foreground segmentation per camera against a learned background, with shadow suppression.

Two models share one interface and one morphological clean-up:

``statistical`` (the default; docs/observe.md has the comparison that chose it)
    A per-pixel mean colour B and noise sigma. A pixel *changed* when the
    summed absolute difference of its three channels to B exceeds
    ``threshold * sigma`` (full resolution, uint8 arithmetic). A changed pixel
    is *shadow*, not foreground, when it is a darker copy of the background:
    its brightness ratio ``alpha = (I . B) / |B|^2`` lies in
    ``[shadow_min_ratio, 1]`` and its chromatic distortion ``|I - alpha B|``
    stays below ``chroma_threshold * sigma``. The shadow test runs on images
    halved by area averaging (shadows are soft, so nothing is lost and it
    costs a quarter). A global gain change of the camera (auto exposure,
    flicker) is measured as the median ``alpha`` and divided out first.
``mog2``
    OpenCV's ``BackgroundSubtractorMOG2`` with ``detectShadows``, its
    variance floor set to ``noise_sigma**2`` so that a model learned from a
    single plate is not too sure of itself.

Images are (C, H, W, 3) uint8 BGR; masks (C, H, W) bool, True = foreground.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

MODELS = ("statistical", "mog2")
_SUM3 = np.ones((1, 3), np.float32)
# Stride of the subsample the gain is measured on: ~5000 values of a halved VGA image.
_GAIN_STRIDE = 4
# Below this change the gain is taken as exact: rescaling the plate costs more than it fixes.
_GAIN_TOLERANCE = 0.01


@dataclass(frozen=True)
class SegmentKnobs:
    """Knobs of the background model and the clean-up (conf/observe/default.yaml).

    model: "statistical" or "mog2". threshold: a pixel changed when the sum of
    its three absolute channel differences exceeds ``threshold * sigma``
    (statistical model). noise_sigma: per-channel noise standard deviation,
    grey levels: the sigma of a model learned from one plate, and the floor
    of a sigma estimated from frames. chroma_threshold: the largest chromatic
    distortion of a shadow, in sigmas. shadow_min_ratio: the darkest a shadow
    can be, as a fraction of the background's brightness (both models; 1
    turns shadow suppression off). gain_compensation: divide out a global
    brightness change per camera (statistical model). mog2_var_threshold:
    MOG2's squared Mahalanobis distance threshold. mog2_learning_rate: MOG2's
    update rate per frame while segmenting (0 keeps the learned model).
    open_px, close_px: diameters of the elliptic opening (drops specks) and
    closing (bridges cracks) in pixels, 0 or 1 for none. hole_area: holes
    smaller than this are filled, pixels. min_area: components smaller than
    this are dropped, pixels (areas are those of the outline polygon through
    the boundary pixels' centres).
    """

    model: str = "statistical"
    threshold: float = 6.0
    noise_sigma: float = 4.0
    chroma_threshold: float = 2.0
    shadow_min_ratio: float = 0.4
    gain_compensation: bool = True
    mog2_var_threshold: float = 16.0
    mog2_learning_rate: float = 0.0
    open_px: int = 3
    close_px: int = 5
    hole_area: float = 200.0
    min_area: float = 300.0

    def __post_init__(self) -> None:
        if self.model not in MODELS:
            raise ValueError(f"model {self.model!r}, expected one of {MODELS}")


def _kernel(diameter: int) -> np.ndarray | None:
    if diameter <= 1:
        return None
    return cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (diameter, diameter))


class MaskCleaner:
    """Opening, closing, small-hole filling and small-component removal of a binary mask.

    Keeps its work buffers between calls (fresh VGA-sized arrays cost more
    in page faults than the filtering itself), so one cleaner serves one
    thread.
    """

    def __init__(self, open_px: int, close_px: int, hole_area: float, min_area: float) -> None:
        self._open = _kernel(open_px)
        self._close = _kernel(close_px)
        self.hole_area = float(hole_area)
        self.min_area = float(min_area)
        self._buffers: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]] = {}

    def __call__(self, mask: np.ndarray) -> np.ndarray:
        """The cleaned (H, W) uint8 mask, 0 or 255.

        The result may be ``mask`` itself or a buffer of the cleaner's, valid
        until the next call.
        """
        if mask.shape not in self._buffers:
            self._buffers[mask.shape] = (np.empty_like(mask), np.empty_like(mask))
        first, second = self._buffers[mask.shape]
        if self._open is not None:
            mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, self._open, dst=first)
        if self._close is not None:
            mask = cv2.morphologyEx(
                mask, cv2.MORPH_CLOSE, self._close, dst=second if mask is first else first
            )
        if self.hole_area <= 0 and self.min_area <= 0:
            return mask
        # Contours rather than connectedComponentsWithStats: its statistics pass
        # costs ~0.7 ms per VGA image even when empty, the contour trace ~0.06 ms.
        contours, hierarchy = cv2.findContours(mask, cv2.RETR_CCOMP, cv2.CHAIN_APPROX_SIMPLE)
        if not contours:
            return mask
        parents = hierarchy[0][:, 3]
        areas = [cv2.contourArea(c) for c in contours]
        dropped = {i for i, p in enumerate(parents) if p < 0 and areas[i] < self.min_area}
        # Drops go first: erasing a component also erases what lies in its
        # holes (all smaller than it, so dropped too), and a small hole of a
        # dropped component must not be filled back in.
        for i in dropped:
            cv2.drawContours(mask, contours, i, 0, cv2.FILLED)
        for i, p in enumerate(parents):
            if p >= 0 and p not in dropped and areas[i] < self.hole_area:
                cv2.drawContours(mask, contours, i, 255, cv2.FILLED)
        return mask


class StatisticalCamera:
    """One camera's per-pixel mean and sigma, and the buffers its test works in."""

    def __init__(self, mean: np.ndarray, sigma: np.ndarray, knobs: SegmentKnobs) -> None:
        h, w = mean.shape[:2]
        self.statistics = (mean.astype(np.float32), sigma.astype(np.float32))
        self.size = (w, h)
        self.size_half = (max(w // 2, 1), max(h // 2, 1))
        self.mean = np.clip(np.rint(mean), 0, 255).astype(np.uint8)
        # Per-pixel L1 threshold as uint8, so the full-resolution test is one compare.
        self.threshold = np.clip(np.rint(knobs.threshold * sigma), 1, 255).astype(np.uint8)
        half = cv2.resize(mean.astype(np.float32), self.size_half, interpolation=cv2.INTER_AREA)
        sigma_half = cv2.resize(
            sigma.astype(np.float32), self.size_half, interpolation=cv2.INTER_AREA
        )
        self.bb = np.maximum(cv2.transform(half * half, _SUM3), 1.0)
        # B / |B|^2: one multiply-and-sum gives alpha directly.
        self.direction = (half / self.bb[..., None]).astype(np.float32)
        self.cd_limit = ((knobs.chroma_threshold * sigma_half) ** 2).astype(np.float32)
        self.ratio = (float(knobs.shadow_min_ratio), 1.0)
        self.gain_compensation = knobs.gain_compensation
        # Work buffers: fresh VGA arrays would cost more in page faults than the arithmetic.
        hh, wh = self.size_half[1], self.size_half[0]
        self._small = np.empty((hh, wh, 3), np.uint8)
        self._small_f = np.empty((hh, wh, 3), np.float32)
        self._product = np.empty((hh, wh, 3), np.float32)
        self._alpha = np.empty((hh, wh), np.float32)
        self._chroma = np.empty((hh, wh), np.float32)
        self._scratch = np.empty((hh, wh), np.float32)
        self._shadow_half = np.empty((hh, wh), np.uint8)
        self._low_chroma = np.empty((hh, wh), np.uint8)
        self._shadow = np.empty((h, w), np.uint8)
        self._reference = self.mean.copy()
        self._diff = np.empty((h, w, 3), np.uint8)
        self._channels = [np.empty((h, w), np.uint8) for _ in range(3)]
        self._changed = np.empty((h, w), np.uint8)

    def changed(self, image: np.ndarray) -> np.ndarray:
        """(H, W) uint8 mask, 255 where ``image`` (H, W, 3) uint8 is foreground (before clean-up).

        The result is a buffer of this camera's, valid until its next call.
        """
        cv2.resize(image, self.size_half, dst=self._small, interpolation=cv2.INTER_AREA)
        small = self._small_f
        np.copyto(small, self._small, casting="unsafe")
        alpha, chroma, scratch = self._alpha, self._chroma, self._scratch
        cv2.transform(cv2.multiply(small, self.direction, dst=self._product), _SUM3, dst=alpha)
        # |I - alpha B|^2 = |I|^2 - alpha^2 |B|^2 since alpha B is I's projection on B.
        cv2.transform(cv2.multiply(small, small, dst=self._product), _SUM3, dst=chroma)
        cv2.multiply(alpha, alpha, dst=scratch)
        cv2.multiply(scratch, self.bb, dst=scratch)
        cv2.subtract(chroma, scratch, dst=chroma)
        reference = self.mean
        if self.gain_compensation:
            gain = float(np.median(alpha[::_GAIN_STRIDE, ::_GAIN_STRIDE]))
            if gain > 0 and abs(gain - 1.0) > _GAIN_TOLERANCE:
                reference = cv2.convertScaleAbs(self.mean, dst=self._reference, alpha=gain)
                cv2.multiply(alpha, 1.0 / gain, dst=alpha)
        shadow = cv2.inRange(alpha, *self.ratio, dst=self._shadow_half)
        low_chroma = cv2.compare(chroma, self.cd_limit, cv2.CMP_LE, dst=self._low_chroma)
        cv2.bitwise_and(shadow, low_chroma, dst=shadow)
        shadow = cv2.resize(shadow, self.size, dst=self._shadow, interpolation=cv2.INTER_NEAREST)
        b, g, r = cv2.split(cv2.absdiff(image, reference, dst=self._diff), self._channels)
        total = cv2.add(b, g, dst=b)  # saturates at 255, above any threshold
        cv2.add(total, r, dst=total)
        changed = cv2.compare(total, self.threshold, cv2.CMP_GT, dst=self._changed)
        return cv2.subtract(changed, shadow, dst=changed)  # saturating: changed AND NOT shadow


class _Mog2Camera:
    """One camera's OpenCV MOG2 subtractor."""

    def __init__(self, knobs: SegmentKnobs) -> None:
        self.subtractor = cv2.createBackgroundSubtractorMOG2(
            history=500, varThreshold=knobs.mog2_var_threshold, detectShadows=True
        )
        variance = float(knobs.noise_sigma) ** 2
        self.subtractor.setVarInit(variance)
        self.subtractor.setVarMin(variance)
        self.subtractor.setVarMax(max(variance, self.subtractor.getVarMax()))
        self.subtractor.setShadowThreshold(float(knobs.shadow_min_ratio))
        self.learning_rate = float(knobs.mog2_learning_rate)
        self._raw: np.ndarray | None = None
        self._changed: np.ndarray | None = None

    def learn(self, image: np.ndarray, rate: float) -> None:
        self.subtractor.apply(image, learningRate=rate)

    def changed(self, image: np.ndarray) -> np.ndarray:
        """(H, W) uint8 mask, 255 where ``image`` is foreground (shadows, 127, dropped)."""
        if self._raw is None or self._changed is None:
            self._raw = np.empty(image.shape[:2], np.uint8)
            self._changed = np.empty(image.shape[:2], np.uint8)
        raw = self.subtractor.apply(image, self._raw, learningRate=self.learning_rate)
        return cv2.compare(raw, 200, cv2.CMP_GT, dst=self._changed)


class BackgroundModel:
    """A foreground segmenter for C cameras.

    Build it with :meth:`from_plates` (one empty-scene image per camera) or
    :meth:`from_frames` (the first frames of the sequence; the person should
    move through them, since each pixel's background is the median over
    them). ``ready`` (C,) bool tells which cameras have a model; a camera
    without one, like an absent camera, gets an all-False mask. The model
    keeps work buffers between calls, so one model serves one thread.
    ``person_held``: (C,) for a model learned outside a person segmenter's masks
    (:func:`torchhmc.observe.clip_background.learn_outside_person`): per camera, the
    share of the person the segmenter found in the learning frames that this model's
    own silhouettes of those frames hold (the median over the frames; NaN where it
    found nobody); None for any other model.
    """

    def __init__(
        self,
        cameras: Sequence[StatisticalCamera | _Mog2Camera | None],
        image_size: tuple[int, int],
        knobs: SegmentKnobs,
        sizes: Sequence[tuple[int, int]] | None = None,
    ) -> None:
        self._cameras = list(cameras)
        self.person_held: np.ndarray | None = None
        self.image_size = image_size
        #: each camera's own (width, height) at the top-left of the image_size canvas
        self.sizes = tuple(sizes) if sizes is not None else (image_size,) * len(self._cameras)
        self.knobs = knobs
        self._clean = MaskCleaner(knobs.open_px, knobs.close_px, knobs.hole_area, knobs.min_area)

    @property
    def num_cameras(self) -> int:
        return len(self._cameras)

    def statistics(self, camera: int) -> tuple[np.ndarray, np.ndarray] | None:
        """Camera ``camera``'s per-pixel mean (H, W, 3) float32 and sigma (H, W), grey
        levels, for the statistical model; None for MOG2 or a camera without a model."""
        model = self._cameras[camera]
        return model.statistics if isinstance(model, StatisticalCamera) else None

    @property
    def ready(self) -> np.ndarray:
        """(C,) bool: True where the camera has a background model."""
        return np.array([c is not None for c in self._cameras], bool)

    @classmethod
    def from_plates(
        cls,
        plates: np.ndarray,
        knobs: SegmentKnobs | None = None,
        present: np.ndarray | None = None,
        sizes: Sequence[tuple[int, int]] | None = None,
    ) -> BackgroundModel:
        """A model from background plates (C, H, W, 3) uint8 BGR, noise sigma ``knobs.noise_sigma``.

        ``present`` (C,) bool marks cameras without a plate (default: all have one).
        ``sizes``: each camera's (width, height) at the top-left of the plates'
        canvas when they differ (default: every camera fills it).
        """
        knobs = knobs or SegmentKnobs()
        plates = _check_images(plates)
        c, h, w = plates.shape[:3]
        sizes = _sizes(sizes, c, (w, h))
        present = np.ones(c, bool) if present is None else np.asarray(present, bool)
        cameras: list[StatisticalCamera | _Mog2Camera | None] = []
        for cam, (cw, ch) in enumerate(sizes):
            plate = plates[cam, :ch, :cw]
            if not present[cam]:
                cameras.append(None)
            elif knobs.model == "statistical":
                sigma = np.full((ch, cw), knobs.noise_sigma, np.float32)
                cameras.append(StatisticalCamera(plate.astype(np.float32), sigma, knobs))
            else:
                mog = _Mog2Camera(knobs)
                mog.learn(np.ascontiguousarray(plate), 1.0)  # rate 1: the plate is the model
                cameras.append(mog)
        return cls(cameras, (w, h), knobs, sizes)

    @classmethod
    def from_frames(
        cls,
        images: np.ndarray,
        present: np.ndarray,
        knobs: SegmentKnobs | None = None,
        sizes: Sequence[tuple[int, int]] | None = None,
    ) -> BackgroundModel:
        """A model from N frames: images (N, C, H, W, 3) uint8 BGR, present (N, C) bool;
        ``sizes`` as in :meth:`from_plates`.

        Statistical: per pixel the median colour and a sigma from the median
        absolute deviation (floored at ``noise_sigma``). MOG2: every present
        frame fed in order at MOG2's own rate. A camera present in no frame
        gets no model.
        """
        knobs = knobs or SegmentKnobs()
        images = np.asarray(images)
        if images.ndim != 5:
            raise ValueError(f"images of shape {images.shape}, expected (N, C, H, W, 3)")
        _check_images(images[0])
        present = np.asarray(present, bool)
        c, canvas_h, canvas_w = images.shape[1:4]
        sizes = _sizes(sizes, c, (canvas_w, canvas_h))
        cameras: list[StatisticalCamera | _Mog2Camera | None] = []
        for cam, (w, h) in enumerate(sizes):
            stack = images[present[:, cam], cam, :h, :w]
            if len(stack) == 0:
                cameras.append(None)
            elif knobs.model == "statistical":
                median = np.median(stack, axis=0).astype(np.float32)
                sigma = np.full((h, w), knobs.noise_sigma, np.float32)
                if len(stack) >= 3:
                    # 1.4826 MAD estimates a Gaussian's sigma and ignores a
                    # person who covers a pixel in fewer than half the frames.
                    centre = np.rint(median).astype(np.int16)  # int16: half float32's memory
                    mad = np.median(np.abs(stack.astype(np.int16) - centre), axis=0)
                    sigma = np.maximum(sigma, 1.4826 * mad.mean(axis=-1)).astype(np.float32)
                cameras.append(StatisticalCamera(median, sigma, knobs))
            else:
                mog = _Mog2Camera(knobs)
                for image in stack:
                    mog.learn(np.ascontiguousarray(image), -1.0)
                cameras.append(mog)
        return cls(cameras, (canvas_w, canvas_h), knobs, sizes)

    def segment(self, images: np.ndarray, present: np.ndarray) -> np.ndarray:
        """Foreground masks (C, H, W) bool of images (C, H, W, 3) uint8 BGR.

        present: (C,) bool; an absent camera, or one without a model, gets an
        all-False mask (the caller marks it absent: see :attr:`ready`).
        """
        images = _check_images(images)
        c, h, w = images.shape[:3]
        if c != self.num_cameras or (w, h) != self.image_size:
            raise ValueError(
                f"images {images.shape}, expected {self.num_cameras} cameras of {self.image_size}"
            )
        masks = np.zeros((c, h, w), bool)
        # cv2 writes 0/1 straight into the bool array's bytes, so no conversion pass.
        out = masks.view(np.uint8)
        for cam, model in enumerate(self._cameras):
            if model is None or not present[cam]:
                continue
            cw, ch = self.sizes[cam]
            if (cw, ch) == (w, h):
                mask = self._clean(model.changed(images[cam]))
                cv2.threshold(mask, 127, 1, cv2.THRESH_BINARY, dst=out[cam])
            else:  # a smaller camera: its own corner of the canvas, False elsewhere
                mask = self._clean(model.changed(np.ascontiguousarray(images[cam, :ch, :cw])))
                masks[cam, :ch, :cw] = mask > 127
        return masks


def _sizes(
    sizes: Sequence[tuple[int, int]] | None, cameras: int, canvas: tuple[int, int]
) -> tuple[tuple[int, int], ...]:
    """Each camera's (width, height): ``sizes`` checked against the canvas, or the canvas."""
    if sizes is None:
        return (canvas,) * cameras
    sizes = tuple((int(w), int(h)) for w, h in sizes)
    if len(sizes) != cameras or any(w > canvas[0] or h > canvas[1] for w, h in sizes):
        raise ValueError(f"camera sizes {sizes}, expected {cameras} within the canvas {canvas}")
    return sizes


def _check_images(images: np.ndarray) -> np.ndarray:
    images = np.asarray(images)
    if images.ndim != 4 or images.shape[-1] != 3 or images.dtype != np.uint8:
        raise ValueError(f"images {images.shape} {images.dtype}, expected (C, H, W, 3) uint8")
    return images
