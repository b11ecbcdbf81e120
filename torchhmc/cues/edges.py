"""The edge cue: do the model's outlines lie on the image's edges?

Each cone's two outline lines in an image are the projected axis shifted by
the projected radius to either side (the same image-placed geometry as the
silhouette cue's sample pattern, torchhmc.body.geometry.project_axes).
``points`` points along each line read the edge map (torchhmc.observe.edges);
the cost is one minus their mean strength. A cone seen end-on (its projected
axis shorter than its projected radius) has no outline lines and is left out,
and so is a cone behind a camera. Hidden outlines are not removed: a limb
in front of another hides part of its outline, which then reads the front
limb's edges (PARSEC bodytrack's edge cue does the same).

:func:`outline_points` is the geometry in torch (the torch backend of the
sample-counts kernel reads the maps with it, cues/counts_torch.py; the numba
loop follows it line by line, cues/counts_numba.py); the kernels return each
camera's summed strength and point count, from which
:func:`edge_cost_from_sums` computes the cost.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import torch

from torchhmc.body.geometry import ProjectedAxes, ProjectedCones
from torchhmc.cues.registry import Block, Cue, Reads, register

#: Where along the axis the outline points lie: from 10 % to 90 % (the ends are the caps).
OUTLINE_SPAN = (0.1, 0.9)


def outline_fractions(points: int, dtype: torch.dtype, device: torch.device | str) -> torch.Tensor:
    """(points,) the outline points' fractions along the axis, evenly spread over
    :data:`OUTLINE_SPAN` (every backend takes these very values)."""
    return torch.linspace(*OUTLINE_SPAN, points, dtype=dtype, device=device)


def outline_points(
    axes: ProjectedAxes | ProjectedCones, points: int
) -> tuple[torch.Tensor, torch.Tensor]:
    """The cones' outline points and which cones have outlines.

    axes: the projected cones (axis_pixels (..., C, S, 2, 2), radius_pixels
    (..., C, S, 2), axis_depth (..., C, S, 2)). Returns pixels (..., C, S, 2
    ``points``, 2), x right and y down: ``points`` evenly spread along each of
    the two lines, from 10 % to 90 % of the axis (the ends are the caps, not
    outlines), first the side of the normal (-w_y, w_x) of the axis w, then the
    other; and valid (..., C, S) bool: in front of the camera and longer than
    wide in the image.
    """
    start, end = axes.axis_pixels[..., 0, :], axes.axis_pixels[..., 1, :]  # (..., C, S, 2)
    along = end - start
    length = along.norm(dim=-1)
    normal = (
        torch.stack([-along[..., 1], along[..., 0]], dim=-1) / length.clamp(min=1e-6)[..., None]
    )
    t = outline_fractions(points, start.dtype, start.device)
    centre = start[..., None, :] + t[:, None] * along[..., None, :]  # (..., C, S, P, 2)
    r0, r1 = axes.radius_pixels[..., 0:1], axes.radius_pixels[..., 1:2]
    offset = normal[..., None, :] * ((1.0 - t) * r0 + t * r1)[..., None]  # (..., C, S, P, 2)
    pixels = torch.cat([centre + offset, centre - offset], dim=-2)
    valid = (axes.axis_depth.min(dim=-1).values > 0) & (
        length > axes.radius_pixels.max(dim=-1).values
    )
    return pixels, valid


def edge_sums(strength: torch.Tensor, valid: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Each camera's summed edge strength and outline point count, as the kernels
    return them (cues/counts.py, SampleCounts.edge_strength and edge_count).

    strength: (..., C, S, P) uint8 edge map values at the outline points; valid:
    (..., C, S) bool cones with outlines. Returns (..., C) float64, the valid
    points' strengths summed in [0, 1] units (value / 255: the integer sum
    divided once, so every backend's sum of the same reads is the same number),
    and (..., C) int32 the valid points' count.
    """
    weight = valid[..., None].expand(strength.shape)
    total = torch.where(weight, strength.long(), 0).flatten(-2).sum(-1)
    return total.double() / 255.0, weight.flatten(-2).sum(-1).to(torch.int32)


def edge_cost_from_sums(
    strength: torch.Tensor, count: torch.Tensor, present: torch.Tensor, dtype: torch.dtype
) -> torch.Tensor:
    """One minus the mean edge strength under the outlines, averaged over cameras.

    strength: (..., C) the strengths (in [0, 1]) summed over each camera's
    outline points; count: (..., C) how many points that is; present: (C,)
    bool cameras with an image. Returns (...,) in [0, 1] of ``dtype`` (the poses'):
    0 when every outline lies on full-strength edges, 1 when none does or nothing
    is seen.
    """
    count = count.to(torch.float64)
    seen = count > 0
    mean = (strength.to(torch.float64) / count.clamp(min=1.0)).to(dtype)
    cost = torch.where(seen, 1.0 - mean, torch.ones_like(mean))
    cameras = present.to(dtype)
    return (cost * cameras).sum(-1) / cameras.sum().clamp(min=1.0)


@register
@dataclass(frozen=True)
class EdgeCue(Cue):
    """The edge cue (conf/cues ``edge: weight``, ``edge_points``; off by default):
    the outline points read under the edge layer (torchhmc.observe.edges)."""

    name: ClassVar[str] = "edge"
    flat: ClassVar[dict[str, str]] = {"edge_points": "points"}
    weight: float = 0.0
    points: int = 6  # outline points per side of each cone

    def layers(self) -> frozenset[str]:
        return frozenset({"edges"})

    def reads(self) -> Reads:
        return Reads(outline="edges", outline_points=self.points)

    def cost(self, block: Block) -> torch.Tensor:
        counts = block.outline("edges", self.points)
        return edge_cost_from_sums(
            counts.edge_strength, counts.edge_count, block.obs.present, block.poses.dtype
        )
