"""Skin blobs per camera: a YCrCb colour box, an opening, connected components.

A pixel is skin when its (Y, Cr, Cb) lies inside the box given by the
knobs (the default Cr and Cb ranges are the classic ones of Chai and Ngan,
1999; Y excludes the dark pixels whose chroma is mostly noise). Optionally
only pixels of the foreground mask count, which removes skin-coloured
furniture. Blob centres are pixel centroids: x right, y down, the centre of
the top-left pixel at (0, 0), as in torchhmc.camera.rig. Areas are pixel
counts.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import torch

Range = tuple[int, int]


@dataclass(frozen=True)
class SkinKnobs:
    """Knobs of the skin detector (conf/observe/default.yaml).

    y, cr, cb: inclusive (lo, hi) ranges of the YCrCb channels, 0..255
    (OpenCV's 8-bit YCrCb). in_foreground: only pixels of the foreground
    mask count. open_px: diameter of the opening that drops specks, pixels
    (0 or 1: none). min_blob_area: smaller blobs are dropped, pixels.
    max_blobs: blobs kept per camera, largest first (the padded size B).
    """

    y: Range = (40, 255)
    cr: Range = (133, 173)
    cb: Range = (77, 127)
    in_foreground: bool = True
    open_px: int = 3
    min_blob_area: float = 30.0
    max_blobs: int = 4

    def __post_init__(self) -> None:
        for name in ("y", "cr", "cb"):
            lo, hi = getattr(self, name)
            if not 0 <= lo <= hi <= 255:
                raise ValueError(f"{name} range {(lo, hi)}, expected 0 <= lo <= hi <= 255")
        if self.max_blobs < 1:
            raise ValueError(f"max_blobs {self.max_blobs}, expected at least 1")


@dataclass(frozen=True)
class SkinBlobs:
    """Skin blobs of C cameras, padded to B = max_blobs, largest first.

    centres: (C, B, 2) float32 pixel centroids (x, y). areas: (C, B)
    float32 pixel counts. valid: (C, B) bool; padding rows are zeros and
    False.
    """

    centres: torch.Tensor
    areas: torch.Tensor
    valid: torch.Tensor

    @staticmethod
    def empty(num_cameras: int, max_blobs: int) -> SkinBlobs:
        """No blob in any camera (the skin cue switched off, or nothing found)."""
        return SkinBlobs(
            torch.zeros(num_cameras, max_blobs, 2),
            torch.zeros(num_cameras, max_blobs),
            torch.zeros(num_cameras, max_blobs, dtype=torch.bool),
        )


class SkinDetector:
    """Finds skin blobs in (C, H, W, 3) uint8 BGR images."""

    def __init__(self, knobs: SkinKnobs | None = None) -> None:
        self.knobs = knobs or SkinKnobs()
        k = self.knobs
        self._lo = np.array([k.y[0], k.cr[0], k.cb[0]], np.uint8)
        self._hi = np.array([k.y[1], k.cr[1], k.cb[1]], np.uint8)
        self._kernel = (
            cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k.open_px, k.open_px))
            if k.open_px > 1
            else None
        )

    def mask(self, image: np.ndarray, foreground: np.ndarray | None = None) -> np.ndarray:
        """(H, W) uint8 skin mask, 0 or 255, of image (H, W, 3) uint8 BGR.

        foreground: (H, W) bool or uint8 (nonzero = foreground), used when
        ``in_foreground``. For pictures and checks; :meth:`detect` does not
        build the full-size mask.
        """
        skin, x, y = self._roi_mask(image, foreground)
        full = np.zeros(image.shape[:2], np.uint8)
        full[y : y + skin.shape[0], x : x + skin.shape[1]] = skin
        return full

    def _roi_mask(
        self, image: np.ndarray, foreground: np.ndarray | None
    ) -> tuple[np.ndarray, int, int]:
        """The skin mask of the foreground's bounding box (or the whole image), and its corner."""
        x = y = 0
        fg = None
        if self.knobs.in_foreground and foreground is not None:
            # A bool mask's bytes are 0/1: its uint8 view serves OpenCV without a copy.
            fg = foreground.view(np.uint8) if foreground.dtype == np.bool_ else foreground
            # Colour conversion and thresholds only inside the person's box: a
            # fifth of the image or less, where they are most of the cost.
            x, y, w, h = cv2.boundingRect(fg)
            if w == 0 or h == 0:
                return np.zeros((0, 0), np.uint8), 0, 0
            image, fg = image[y : y + h, x : x + w], fg[y : y + h, x : x + w]
        skin = cv2.inRange(cv2.cvtColor(image, cv2.COLOR_BGR2YCrCb), self._lo, self._hi)
        if fg is not None:
            cv2.multiply(skin, fg, dst=skin)  # saturating: 255 on the foreground, 0 elsewhere
        if self._kernel is not None:
            skin = cv2.morphologyEx(skin, cv2.MORPH_OPEN, self._kernel)
        return skin, x, y

    def blobs(
        self, image: np.ndarray, foreground: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Blob centres (K, 2) float32 (x, y) and areas (K,) float32 of image (H, W, 3) uint8 BGR.

        At most ``max_blobs``, largest first, none smaller than ``min_blob_area``.
        foreground: as in :meth:`mask`.
        """
        skin, x0, y0 = self._roi_mask(image, foreground)
        # Labelling only the box around the skin pixels: the labeller's cost
        # grows with the image it is given (~0.7 ms for a VGA image, even empty).
        x, y, w, h = cv2.boundingRect(skin) if skin.size else (0, 0, 0, 0)
        if w == 0 or h == 0:
            return np.zeros((0, 2), np.float32), np.zeros(0, np.float32)
        count, _, stats, centroids = cv2.connectedComponentsWithStats(
            skin[y : y + h, x : x + w], connectivity=8
        )
        areas = stats[1:count, cv2.CC_STAT_AREA].astype(np.float32)
        centres = (centroids[1:count] + np.array([x + x0, y + y0])).astype(np.float32)
        keep = np.flatnonzero(areas >= self.knobs.min_blob_area)
        # Stable sort on -area: equal areas keep the labeller's raster order, so runs repeat.
        keep = keep[np.argsort(-areas[keep], kind="stable")][: self.knobs.max_blobs]
        return centres[keep], areas[keep]

    def detect(
        self,
        images: np.ndarray,
        present: np.ndarray,
        foreground: np.ndarray | None = None,
    ) -> SkinBlobs:
        """Skin blobs of images (C, H, W, 3) uint8 BGR.

        present: (C,) bool; an absent camera has no blobs. foreground:
        (C, H, W) bool masks, used when ``in_foreground``.
        """
        c = images.shape[0]
        b = self.knobs.max_blobs
        centres = np.zeros((c, b, 2), np.float32)
        areas = np.zeros((c, b), np.float32)
        valid = np.zeros((c, b), bool)
        for cam in range(c):
            if not present[cam]:
                continue
            fg = None if foreground is None else foreground[cam]
            found_centres, found_areas = self.blobs(images[cam], fg)
            k = len(found_areas)
            centres[cam, :k], areas[cam, :k], valid[cam, :k] = found_centres, found_areas, True
        return SkinBlobs(
            torch.from_numpy(centres), torch.from_numpy(areas), torch.from_numpy(valid)
        )
