"""Edge maps: where the image's brightness changes sharply, near the silhouette.

The silhouette cues see only the outline of the person: an arm held in front
of the torso, or a leg inside wide trousers, leaves the silhouette as it was.
The brightness edges inside and around the silhouette (a sleeve against the
shirt, a shaded limb against a lit one) still show it, which is what PARSEC
bodytrack's edge cue reads. Per camera:

1. the gradient magnitude of the grey image (3 x 3 Sobel, OpenCV);
2. kept only within ``dilate_px`` of the silhouette (the background's own
   texture would otherwise attract the model's contours);
3. divided by its ``percentile`` within that region and clipped to [0, 1], so
   that contrast and exposure do not change the cue's scale;
4. blurred by a Gaussian of ``blur_px`` (a contour a few pixels off still
   scores, so the likelihood has a slope to climb);
5. stored as uint8, 0..255.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np


@dataclass(frozen=True)
class EdgeKnobs:
    """dilate_px: how far beyond the silhouette edges count, pixels (diameter of the
    dilation; 0 or 1: only inside it); blur_px: the Gaussian's sigma, pixels (0: none);
    percentile: the gradient magnitude that maps to full strength (0-100)."""

    dilate_px: int = 9
    blur_px: float = 2.0
    percentile: float = 90.0


def edge_maps(
    images: np.ndarray, silhouette: np.ndarray, present: np.ndarray, knobs: EdgeKnobs
) -> np.ndarray:
    """Edge strength (C, H, W) uint8 (255: as strong as the ``percentile``'s gradient or
    more) of images (C, H, W, 3) uint8 BGR near silhouettes (C, H, W) bool; zeros for a
    camera that is not ``present`` (C,) or sees no silhouette."""
    c, h, w = silhouette.shape
    out = np.zeros((c, h, w), np.uint8)
    kernel = (
        cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (knobs.dilate_px, knobs.dilate_px))
        if knobs.dilate_px > 1
        else None
    )
    margin = max(knobs.dilate_px, 1) + int(np.ceil(3 * knobs.blur_px)) + 2
    for cam in range(c):  # per camera: OpenCV filters take one image
        mask = silhouette[cam].view(np.uint8)
        if not present[cam] or not mask.any():
            continue
        # Only the box around the silhouette (and what the dilation and the blur reach)
        # can hold edges: a person fills a fifth of the image or less.
        x, y, bw, bh = cv2.boundingRect(mask)
        x0, y0 = max(x - margin, 0), max(y - margin, 0)
        x1, y1 = min(x + bw + margin, w), min(y + bh + margin, h)
        box = (slice(y0, y1), slice(x0, x1))
        grey = cv2.cvtColor(images[cam][box], cv2.COLOR_BGR2GRAY).astype(np.float32)
        magnitude = cv2.magnitude(
            cv2.Sobel(grey, cv2.CV_32F, 1, 0, ksize=3), cv2.Sobel(grey, cv2.CV_32F, 0, 1, ksize=3)
        )
        near = (cv2.dilate(mask[box], kernel) if kernel is not None else mask[box]) > 0
        magnitude[~near] = 0.0
        reference = float(np.percentile(magnitude[near], knobs.percentile))
        strength = np.clip(magnitude / max(reference, 1e-6), 0.0, 1.0)
        if knobs.blur_px > 0:
            strength = cv2.GaussianBlur(strength, (0, 0), knobs.blur_px)
        out[cam][box] = np.round(strength * 255.0).astype(np.uint8)
    return out
