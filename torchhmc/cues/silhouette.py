"""The silhouette cue: do the model's limbs fall inside the segmented silhouette?"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import torch

from torchhmc.cues.registry import Block, Cue, Reads, register
from torchhmc.field_checks import checked, one_of

#: What a sample point beyond the image's border counts as (conf/cues
#: ``silhouette_beyond_image``): ``outside`` the silhouette (the paper's form: a
#: read there is 0), or ``unseen`` (left out of the camera's share, as a hidden point).
BEYOND_IMAGE = ("outside", "unseen")


def silhouette_cost_from_counts(
    seen: torch.Tensor, hits: torch.Tensor, present: torch.Tensor, dtype: torch.dtype
) -> torch.Tensor:
    """Share of the model's visible sample points that fall outside the silhouette,
    from the counts per camera: seen (..., C) visible sample points, hits (..., C)
    those on the silhouette; present: (C,) bool cameras with an image. Returns
    (...,) in [0, 1] of ``dtype`` (the poses'), averaged over present cameras; 0
    where no camera is present. A camera in which the whole model is out of sight
    scores 1 (nothing is explained)."""
    seen, hits = seen.to(dtype), hits.to(dtype)
    per_camera = torch.where(seen > 0, 1.0 - hits / seen.clamp(min=1.0), torch.ones_like(seen))
    weight = present.to(dtype)
    return (per_camera * weight).sum(-1) / weight.sum().clamp(min=1.0)


@register
@dataclass(frozen=True)
class SilhouetteCue(Cue):
    """The silhouette cue (conf/cues ``silhouette: weight``): the interior sample
    points read under the silhouette layer. ``beyond_image`` (:data:`BEYOND_IMAGE`):
    whether a point beyond the image's border counts as outside the silhouette or is
    left out (a leg below a near camera's frame is not evidence against the pose)."""

    name: ClassVar[str] = "silhouette"
    flat: ClassVar[dict[str, str]] = {"silhouette_beyond_image": "beyond_image"}
    weight: float = 1.0
    beyond_image: str = checked(one_of(BEYOND_IMAGE), "outside")

    def layers(self) -> frozenset[str]:
        return frozenset({"silhouette"})

    def reads(self) -> Reads:
        return Reads(interior="silhouette")

    def cost(self, block: Block) -> torch.Tensor:
        counts = block.interior("silhouette")
        seen = counts.framed if self.beyond_image == "unseen" else counts.seen
        return silhouette_cost_from_counts(seen, counts.hits, block.obs.present, block.poses.dtype)
