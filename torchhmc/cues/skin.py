"""The skin blob cue: are the model's head and hands near skin blobs in each image?"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import torch

from torchhmc.cues.registry import Block, Cue, Reads, register
from torchhmc.field_checks import checked, number, one_of

#: What the skin cue does with a head or hand that another part hides in a camera:
#: "score" it as if seen (the form the study ran), or "skip" it (docs/cues.md).
SKIN_HIDDEN = ("score", "skip")


def skin_cost(
    point_pixels: torch.Tensor,
    point_depth: torch.Tensor,
    blob_centres: torch.Tensor,
    blob_valid: torch.Tensor,
    present: torch.Tensor,
    max_distance: float,
    visible: torch.Tensor | None = None,
) -> torch.Tensor:
    """Mean truncated distance from the projected skin points to the nearest blob.

    point_pixels: (..., C, P, 2) the head and hands projected, pixels;
    point_depth: (..., C, P) metres; blob_centres: (C, B, 2) pixels;
    blob_valid: (C, B) bool; present: (C,) bool. Each point's distance to the
    nearest valid blob of its camera, truncated at ``max_distance`` pixels and
    divided by it: a missed or hidden hand or a spurious blob costs at most 1.
    Cameras with no blob say nothing. ``visible``: (..., C, P) bool or None; where
    given, a hidden point (False) is left out of its camera's mean, and a camera
    whose points are all hidden says nothing. Returns (...,) in [0, 1].
    """
    # squared distances, the root of the nearest only (the root is monotone: the same
    # value as the nearest root), x and y apart (no (..., C, P, B, 2) temporary)
    dx = point_pixels[..., 0:1] - blob_centres[:, None, :, 0]  # (..., C, P, B)
    dy = point_pixels[..., 1:2] - blob_centres[:, None, :, 1]
    dist_sq = torch.where(blob_valid[:, None, :], dx * dx + dy * dy, float("inf"))
    nearest = dist_sq.amin(dim=-1).sqrt().clamp(max=max_distance) / max_distance  # (..., C, P)
    nearest = torch.where(point_depth > 0, nearest, torch.ones_like(nearest))
    weight = (present & blob_valid.any(-1)).to(point_pixels.dtype)  # (C,)
    if visible is None:
        per_camera = nearest.mean(-1)
        return (per_camera * weight).sum(-1) / weight.sum().clamp(min=1.0)
    counted = visible.to(nearest.dtype)
    seen = counted.sum(-1)  # (..., C)
    per_camera = (nearest * counted).sum(-1) / seen.clamp(min=1.0)
    weight = weight * (seen > 0).to(weight.dtype)  # (..., C)
    return (per_camera * weight).sum(-1) / weight.sum(-1).clamp(min=1.0)


@register
@dataclass(frozen=True)
class SkinCue(Cue):
    """The skin blob cue (conf/cues ``skin: weight``, ``skin_max_distance_px``,
    ``skin_hidden``): the model's skin points projected, against the skin blobs."""

    name: ClassVar[str] = "skin"
    flat: ClassVar[dict[str, str]] = {
        "skin_max_distance_px": "max_distance_px",
        "skin_hidden": "hidden",
    }
    weight: float = 0.5
    # a head or hand this far (pixels) from every blob costs 1
    max_distance_px: float = checked(number(above=0), 40.0)
    hidden: str = checked(one_of(SKIN_HIDDEN), "score")

    def layers(self) -> frozenset[str]:
        return frozenset({"skin_blobs"})

    def reads(self) -> Reads:
        return Reads(skin=True)

    def cost(self, block: Block) -> torch.Tensor:
        obs, m = block.obs, block.partition
        counts = block.skin()
        # no blobs looked for (grey images, observe.skin off) or no skin point placed
        # by this partition: the cue says nothing
        if not obs.skin_enabled or counts.skin_pixels.shape[-2] == 0:
            return block.poses.new_zeros(block.poses.shape[0])
        visible = None
        if self.hidden == "skip":
            visible = block.likelihood.skin_points_visible(
                block.kin, counts.skin_pixels, counts.skin_depth, m, block.axes
            )
        return skin_cost(
            counts.skin_pixels,
            counts.skin_depth,
            obs.blob_centres,
            obs.blob_valid,
            obs.present,
            self.max_distance_px,
            visible,
        )
