"""Mask lookups: one padded uint8 buffer per frame, read at pixels through kornia.

The torch backend (cues/counts_torch.py) samples a layer with kornia's
``kornia.geometry.transform.remap`` (``grid_sample``, nearest, zeros outside);
the numba backend (cues/counts_numba.py) reads the same padded buffer by integer
index. Both read pixel ``(round(x), round(y))``, 0 outside the image.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import kornia
import torch


@dataclass(frozen=True)
class MaskLookup:
    """Silhouettes (C, H, W) as one flat (C * (H + 2) * (W + 2),) uint8 buffer with a
    one-pixel zero border, so that any pixel outside an image reads 0.

    ``flat`` is what the numba loop indexes; :meth:`read` samples the same padded
    images through kornia (nearest pixel, zeros beyond the border) from a float32
    copy made on the first read (``image``), at the pixels rounded to float32 (a
    float64 grid_sample measured twice as slow as the integer indexing it replaced,
    a float32 one not slower: docs/benchmarks.md).
    """

    flat: torch.Tensor
    height: int
    width: int

    @classmethod
    def from_masks(cls, masks: torch.Tensor) -> MaskLookup:
        """masks: (C, H, W) bool or uint8 (values kept)."""
        c, h, w = masks.shape
        padded = torch.zeros(c, h + 2, w + 2, dtype=torch.uint8, device=masks.device)
        padded[:, 1:-1, 1:-1] = masks.to(torch.uint8)
        return cls(padded.reshape(-1), h, w)

    @cached_property
    def image(self) -> torch.Tensor:
        """(C, 1, H + 2, W + 2) float32, the padded images (made on the first read)."""
        return self.flat.reshape(-1, 1, self.height + 2, self.width + 2).float()

    def lookup(self, pixels: torch.Tensor) -> torch.Tensor:
        """pixels: (..., C, P, 2) (x right, y down) -> (..., C, P) bool, False outside the image."""
        return self.read(pixels).bool()

    def read(self, pixels: torch.Tensor) -> torch.Tensor:
        """pixels: (..., C, P, 2) -> (..., C, P) the stored uint8 values (0 outside the
        image): a mask's 0/1, or an edge map's strength (torchhmc.observe.edges).

        Pixel ``(x, y)`` reads the nearest pixel centre, in float32 whatever the
        pixels' dtype (1e-4 px at 2000 px; ``grid_sample``'s nearest rounds a tie to
        even where the numba loop rounds it up: a point within that of the halfway
        line between two pixels may read the other one).
        """
        *lead, cameras, points, _ = pixels.shape
        flat = pixels.float().reshape(-1, cameras, points, 2).transpose(0, 1)  # (C, N, P, 2)
        sampled = kornia.geometry.transform.remap(
            self.image,
            flat[..., 0] + 1.0,  # the padded image's pixel of image pixel (0, 0) is (1, 1)
            flat[..., 1] + 1.0,
            mode="nearest",
            padding_mode="zeros",
            align_corners=True,  # pixel maps: align_corners=True keeps the pixel grid
        )  # (C, 1, N, P)
        return sampled[:, 0].transpose(0, 1).reshape(*lead, cameras, points).to(torch.uint8)
