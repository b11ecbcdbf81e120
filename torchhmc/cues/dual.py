"""The dual silhouette cue (Sminchisescu & Triggs): is the silhouette covered by the model?

The silhouette cue alone rewards a model that shrinks into the person; this
one asks how much of the segmented silhouette the projected model covers, so
the model must fill the silhouette as well as stay inside it. Two ways to
measure the same share:

- ``samples`` (the cue's classic form): M pixels sampled from the silhouette,
  each tested against every projected cone: O(S × M) per particle and camera.
- ``area``: the silhouette area that the model's visible sample points cover
  (each point standing for its stratum's share of its cone's image, hidden
  parts removed so overlaps count once) over the silhouette's area: O(S × K),
  reusing the silhouette cue's points. A test checks that both agree.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import torch

from torchhmc.body.geometry import ConeImages, cone_images, cover
from torchhmc.cues.registry import Block, Cue, Reads, register
from torchhmc.field_checks import checked, one_of

#: How the dual cue measures coverage (conf/cues ``dual_method``).
DUAL_METHODS = ("area", "samples")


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


def sample_areas(
    cones_axis_pixels: torch.Tensor, radius_pixels: torch.Tensor, pattern: torch.Tensor
) -> torch.Tensor:
    """Image area each pattern point stands for: (..., C, S, K) square pixels.

    cones_axis_pixels: (..., C, S, 2, 2); radius_pixels: (..., C, S, 2);
    pattern: (K, 2) (along, across). A point's stratum spans 1/n_along of the
    projected axis length and 1/n_across of the cone's width 2 rho(t) there.
    """
    axis = cones_axis_pixels[..., 1, :] - cones_axis_pixels[..., 0, :]
    length = axis.norm(dim=-1)  # (..., C, S)
    along = pattern[:, 0]
    rho = (
        radius_pixels[..., 0, None]
        + along * (radius_pixels[..., 1] - radius_pixels[..., 0])[..., None]
    )
    return length[..., None] * 2.0 * rho / pattern.shape[0]


def dual_area_cost_from_covered(
    covered: torch.Tensor, silhouette_area: torch.Tensor, present: torch.Tensor, dtype: torch.dtype
) -> torch.Tensor:
    """Share of the silhouette's area that the model leaves uncovered: covered
    (..., C), the square pixels of the silhouette that the visible points on it
    stand for (the kernel's sum of :func:`sample_areas`); silhouette_area: (C,)
    pixel counts; present: (C,) bool. Returns (...,) in [0, 1] of ``dtype`` (the
    poses'), averaged over present cameras with a non-empty silhouette (0 if none)."""
    covered = covered.to(dtype)
    share = (covered / silhouette_area.clamp(min=1.0)).clamp(max=1.0)
    weight = (present & (silhouette_area > 0)).to(covered.dtype)
    return ((1.0 - share) * weight).sum(-1) / weight.sum().clamp(min=1.0)


@register
@dataclass(frozen=True)
class DualCue(Cue):
    """The dual silhouette cue (conf/cues ``dual: weight``, ``dual_method``): by
    ``area``, the interior sample points read under the silhouette layer; by
    ``samples``, the observation's foreground samples tested against the cones'
    images (torch, from the block's projected axes)."""

    name: ClassVar[str] = "dual"
    flat: ClassVar[dict[str, str]] = {"dual_method": "method"}
    weight: float = 1.0
    method: str = checked(one_of(DUAL_METHODS), "area")

    def layers(self) -> frozenset[str]:
        return frozenset({"silhouette" if self.method == "area" else "foreground_samples"})

    def reads(self) -> Reads:
        return Reads(interior="silhouette") if self.method == "area" else Reads()

    def cost(self, block: Block) -> torch.Tensor:
        obs = block.obs
        if self.method == "area":
            covered = block.interior("silhouette").covered
            return dual_area_cost_from_covered(
                covered, obs.silhouette_area, obs.present, block.poses.dtype
            )
        axes = block.axes
        images = cone_images(axes.axis_pixels, axes.axis_depth, axes.radius_pixels, axes.cap_pixels)
        samples, valid = obs.foreground_samples, obs.foreground_valid
        assert samples is not None and valid is not None  # its layer is checked
        return dual_cost(images, samples, valid, obs.present)
