"""The dual silhouette cue (Sminchisescu & Triggs): is the silhouette covered by the model?

The silhouette cue alone rewards a model that shrinks into the person; this
one samples the segmented silhouette and asks how much of it the projected
model covers, so the model must fill the silhouette as well as stay inside it.
"""

from __future__ import annotations

import torch

from torchhmc.body.geometry import ConeImages, cover


def dual_cost(
    images: ConeImages, samples: torch.Tensor, valid: torch.Tensor, present: torch.Tensor
) -> torch.Tensor:
    """Share of the silhouette samples that no projected cone covers.

    images: the model's cone images, fields (..., C, S); samples: (C, M, 2)
    silhouette pixels; valid: (C, M) bool; present: (C,) bool. Returns (...,)
    in [0, 1], averaged over present cameras that have samples (0 if none).
    """
    qx, qy = samples[..., 0], samples[..., 1]  # (C, M)
    covered = torch.zeros(images.ax.shape[:-1] + qx.shape[-1:], dtype=torch.bool, device=qx.device)
    for o in range(images.ax.shape[-1]):  # a loop over segments with a running OR
        covered |= cover(qx, qy, images, o, point_dims=1)[0]
    dtype = samples.dtype
    count = valid.sum(-1).to(dtype)  # (C,)
    missed = (~covered & valid).sum(-1).to(dtype)  # (..., C)
    weight = (present & (count > 0)).to(dtype)
    per_camera = missed / count.clamp(min=1.0)
    return (per_camera * weight).sum(-1) / weight.sum().clamp(min=1.0)
