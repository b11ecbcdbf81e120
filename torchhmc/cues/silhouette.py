"""The silhouette cue: do the model's limbs fall inside the segmented silhouette?"""

from __future__ import annotations

import torch

from torchhmc.cues.masks import MaskLookup


def silhouette_cost(
    sample_pixels: torch.Tensor, visible: torch.Tensor, masks: MaskLookup, present: torch.Tensor
) -> torch.Tensor:
    """Share of the model's visible sample points that fall outside the silhouette.

    sample_pixels: (..., C, S, K, 2) pixels; visible: (..., C, S, K) bool;
    present: (C,) bool cameras with an image. Returns (...,) in [0, 1],
    averaged over present cameras; 0 where no camera is present. A camera in
    which the whole model is out of sight scores 1 (nothing is explained).
    """
    lead = sample_pixels.shape[:-4]
    cameras = sample_pixels.shape[-4]
    flat = sample_pixels.reshape(*lead, cameras, -1, 2)
    inside = masks.lookup(flat).reshape(visible.shape)
    seen = visible.flatten(-2).sum(-1).to(sample_pixels.dtype)  # (..., C)
    hits = (inside & visible).flatten(-2).sum(-1).to(sample_pixels.dtype)
    per_camera = torch.where(seen > 0, 1.0 - hits / seen.clamp(min=1.0), torch.ones_like(seen))
    weight = present.to(sample_pixels.dtype)
    return (per_camera * weight).sum(-1) / weight.sum().clamp(min=1.0)
