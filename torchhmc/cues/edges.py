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
"""

from __future__ import annotations

import torch

from torchhmc.body.geometry import ProjectedAxes


def outline_points(axes: ProjectedAxes, points: int) -> tuple[torch.Tensor, torch.Tensor]:
    """The cones' outline points and which cones have outlines.

    axes: the projected cones (axis_pixels (..., C, S, 2, 2), radius_pixels
    (..., C, S, 2), axis_depth (..., C, S, 2)). Returns pixels (..., C, S, 2
    ``points``, 2), x right and y down: ``points`` evenly spread along each of
    the two lines, from 10 % to 90 % of the axis (the ends are the caps, not
    outlines); and valid (..., C, S) bool: in front of the camera and longer
    than wide in the image.
    """
    start, end = axes.axis_pixels[..., 0, :], axes.axis_pixels[..., 1, :]  # (..., C, S, 2)
    along = end - start
    length = along.norm(dim=-1)
    normal = (
        torch.stack([-along[..., 1], along[..., 0]], dim=-1) / length.clamp(min=1e-6)[..., None]
    )
    t = torch.linspace(0.1, 0.9, points, dtype=start.dtype, device=start.device)
    centre = start[..., None, :] + t[:, None] * along[..., None, :]  # (..., C, S, P, 2)
    r0, r1 = axes.radius_pixels[..., 0:1], axes.radius_pixels[..., 1:2]
    offset = normal[..., None, :] * ((1.0 - t) * r0 + t * r1)[..., None]  # (..., C, S, P, 2)
    pixels = torch.cat([centre + offset, centre - offset], dim=-2)
    valid = (axes.axis_depth.min(dim=-1).values > 0) & (
        length > axes.radius_pixels.max(dim=-1).values
    )
    return pixels, valid


def edge_cost(strength: torch.Tensor, valid: torch.Tensor, present: torch.Tensor) -> torch.Tensor:
    """One minus the mean edge strength under the outlines, averaged over cameras.

    strength: (..., C, S, P) uint8 edge map values at the outline points; valid:
    (..., C, S) bool cones with outlines; present: (C,) bool cameras with an
    image. Returns (...,) in [0, 1]: 0 when every outline lies on full-strength
    edges, 1 when none does or nothing is seen.
    """
    dtype = torch.get_default_dtype()
    weight = valid.to(dtype)[..., None].expand(strength.shape)
    per_camera_sum = (strength.to(dtype) / 255.0 * weight).flatten(-2).sum(-1)  # (..., C)
    per_camera_count = weight.flatten(-2).sum(-1)
    seen = per_camera_count > 0
    mean = per_camera_sum / per_camera_count.clamp(min=1.0)
    cost = torch.where(seen, 1.0 - mean, torch.ones_like(mean))
    cameras = present.to(dtype)
    return (cost * cameras).sum(-1) / cameras.sum().clamp(min=1.0)
