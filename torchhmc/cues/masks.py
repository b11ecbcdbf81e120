"""Fast mask lookups: one padded flat uint8 buffer per frame, indexed by integer pixels."""

from __future__ import annotations

from dataclasses import dataclass

import torch


@dataclass(frozen=True)
class MaskLookup:
    """Silhouettes (C, H, W) as one flat (C * (H + 2) * (W + 2),) uint8 buffer with a
    one-pixel zero border, so that any pixel outside an image reads 0 after clamping.

    Integer indexing into it was the fastest lookup measured (grid_sample
    nearest was about the same, bilinear slower).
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

    def lookup(self, pixels: torch.Tensor) -> torch.Tensor:
        """pixels: (..., C, P, 2) (x right, y down) -> (..., C, P) bool, False outside the image."""
        return self.read(pixels).bool()

    def inside(self, pixels: torch.Tensor) -> torch.Tensor:
        """pixels: (..., C, P, 2) -> (..., C, P) bool, whether :meth:`read` reads a pixel
        of the image (not its border: a point beyond the image, which no pixel observes;
        NaN is beyond)."""
        x, y = pixels[..., 0] + 1.5, pixels[..., 1] + 1.5
        return (x >= 1) & (x < self.width + 1) & (y >= 1) & (y < self.height + 1)

    def read(self, pixels: torch.Tensor) -> torch.Tensor:
        """pixels: (..., C, P, 2) -> (..., C, P) the stored uint8 values (0 outside the
        image): a mask's 0/1, or an edge map's strength (torchhmc.observe.edges)."""
        x = (pixels[..., 0] + 1.5).floor().clamp(0, self.width + 1).long()
        y = (pixels[..., 1] + 1.5).floor().clamp(0, self.height + 1).long()
        cameras = pixels.shape[-3]
        base = torch.arange(cameras, device=pixels.device) * ((self.height + 2) * (self.width + 2))
        index = base[:, None] + y * (self.width + 2) + x
        return self.flat[index]
