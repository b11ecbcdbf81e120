"""Truncated-cone geometry in the cameras: sample points on each projected limb,
and hidden part removal in closed form.

A cone's image is close to the trapezoid swept by its axis, widened by the
radius across the viewing ray. Each segment carries the same fixed stratified
pattern of K points in its own (along, across) coordinates; placed in a
camera, point k sits at ``X(t_k) + s_k r(t_k) u`` where ``X(t)`` runs along the
axis, ``r(t)`` is the radius and ``u`` is the unit vector perpendicular to both
the axis and the ray to the camera. So every particle has the same K points
per segment and camera, and the points cover the limb's projected area.

Visibility: a sample point counts as visible in a camera when no other
segment covers its pixel with a surface nearer the camera. Each occluder is
tested in closed form in the image: the distance from the pixel to the
projected axis against the projected radius there, and beyond either end the
flat end disc (an ellipse of half-width radius × |cos(axis, ray)|), with the depth of its
front surface ``z(t) - r(t) sqrt(1 - (d / rho(t))^2)`` compared against the
point's own front-surface depth. Weak perspective per segment: radii scale by
focal / depth; distortion moves the axis but not the radius.
"""

from __future__ import annotations

from typing import NamedTuple

import torch

from torchhmc.body.model import BodyModel, Kinematics
from torchhmc.camera.rig import Rig, distort_to_pixels


def stratified_pattern(
    n_along: int,
    n_across: int,
    dtype: torch.dtype = torch.float32,
    device: torch.device | str = "cpu",
) -> torch.Tensor:
    """(K, 2) strata centres, K = n_along × n_across: column 0 the fraction along the
    axis in (0, 1), column 1 the signed fraction of the radius across it in (-1, 1)."""
    if n_along < 1 or n_across < 1:
        raise ValueError(f"pattern: n_along={n_along}, n_across={n_across}, expected both >= 1")
    t = (torch.arange(n_along, dtype=dtype, device=device) + 0.5) / n_along
    s = (torch.arange(n_across, dtype=dtype, device=device) + 0.5) / n_across * 2.0 - 1.0
    grid_t, grid_s = torch.meshgrid(t, s, indexing="ij")
    return torch.stack([grid_t.reshape(-1), grid_s.reshape(-1)], dim=-1)


class ProjectedCones(NamedTuple):
    """Every segment of a batch of poses seen by every camera.

    sample_pixels: (..., C, S, K, 2) the pattern's points, pixels.
    sample_depth:  (..., C, S, K) depth of the limb's front surface there, metres.
    visible:       (..., C, S, K) bool, in front of the camera and not hidden by another segment.
    axis_pixels:   (..., C, S, 2, 2) projected start and end of each cone axis, pixels.
    axis_depth:    (..., C, S, 2) their depths, metres.
    radius_pixels: (..., C, S, 2) projected radius at start and end, pixels.
    cap_pixels:    (..., C, S, 2) half-width of each flat end disc's image, pixels.
    """

    sample_pixels: torch.Tensor
    sample_depth: torch.Tensor
    visible: torch.Tensor
    axis_pixels: torch.Tensor
    axis_depth: torch.Tensor
    radius_pixels: torch.Tensor
    cap_pixels: torch.Tensor

    def images(self) -> ConeImages:
        """The cones' images for :func:`cover` (fields (..., C, S))."""
        return cone_images(self.axis_pixels, self.axis_depth, self.radius_pixels, self.cap_pixels)


def silhouette_points(
    starts: torch.Tensor,
    ends: torch.Tensor,
    radius_start: torch.Tensor,
    radius_end: torch.Tensor,
    centres: torch.Tensor,
    pattern: torch.Tensor,
) -> tuple[torch.Tensor, torch.Tensor]:
    """World points of the pattern spread across each cone as seen from each camera.

    starts, ends: (..., S, 3) cone axis ends, metres; radius_start, radius_end: (S,) metres;
    centres: (C, 3) camera centres, metres; pattern: (K, 2) from :func:`stratified_pattern`.
    Returns points (..., C, S, K, 3), metres, and the front-surface offset (..., 1, S, K)
    towards the camera, ``r(t) sqrt(1 - s^2)``, metres.
    """
    along, across = pattern[:, 0], pattern[:, 1]
    axis = ends - starts  # (..., S, 3)
    middle = 0.5 * (starts + ends)
    view = middle.unsqueeze(-3) - centres[:, None, :]  # (..., C, S, 3)
    side = torch.linalg.cross(axis.unsqueeze(-3).expand_as(view), view, dim=-1)
    norm = side.norm(dim=-1, keepdim=True)
    # An axis pointing at the camera has no "across": any perpendicular will do.
    fallback = torch.linalg.cross(axis, torch.ones_like(axis), dim=-1).unsqueeze(-3).expand_as(side)
    side = torch.where(norm > 1e-9, side, fallback)
    side = side / side.norm(dim=-1, keepdim=True).clamp(min=1e-12)
    radius = radius_start[:, None] + along * (radius_end - radius_start)[:, None]  # (S, K)
    on_axis = starts.unsqueeze(-2) + along[:, None] * axis.unsqueeze(-2)  # (..., S, K, 3)
    points = on_axis.unsqueeze(-4) + (across * radius)[..., None] * side.unsqueeze(-2)
    front = radius * torch.sqrt((1.0 - across * across).clamp(min=0.0))  # (S, K)
    return points, front.expand(*starts.shape[:-2], 1, *front.shape)


class ConeImages(NamedTuple):
    """Each cone's image in the terms the coverage test needs, all (..., S) per
    camera: axis start (ax, ay) and direction (wx, wy) in pixels, 1 / |w|^2,
    radius at the start and its change along the axis (pixels), the end discs'
    half-widths (pixels), and depth at the start and its change (metres)."""

    ax: torch.Tensor
    ay: torch.Tensor
    wx: torch.Tensor
    wy: torch.Tensor
    inv_length_sq: torch.Tensor
    rho_a: torch.Tensor
    drho: torch.Tensor
    cap_a: torch.Tensor
    cap_b: torch.Tensor
    za: torch.Tensor
    dz: torch.Tensor


def cone_images(
    axis_pixels: torch.Tensor,
    axis_depth: torch.Tensor,
    radius_pixels: torch.Tensor,
    cap_pixels: torch.Tensor,
) -> ConeImages:
    """From axis_pixels (..., S, 2, 2), axis_depth (..., S, 2), radius_pixels and
    cap_pixels (..., S, 2)."""
    ax, ay = axis_pixels[..., 0, 0], axis_pixels[..., 0, 1]
    wx, wy = axis_pixels[..., 1, 0] - ax, axis_pixels[..., 1, 1] - ay
    return ConeImages(
        ax,
        ay,
        wx,
        wy,
        1.0 / (wx * wx + wy * wy).clamp(min=1e-9),
        radius_pixels[..., 0],
        radius_pixels[..., 1] - radius_pixels[..., 0],
        cap_pixels[..., 0],
        cap_pixels[..., 1],
        axis_depth[..., 0],
        axis_depth[..., 1] - axis_depth[..., 0],
    )


def cover(
    qx: torch.Tensor, qy: torch.Tensor, images: ConeImages, o: int, point_dims: int
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """Does cone ``o``'s image cover the pixels (qx, qy)?

    qx, qy: (..., *P) pixels, the last ``point_dims`` dims being points;
    ``images`` fields (..., S). Inside the cone's body: the distance to the
    projected axis is below the projected radius there; beyond either end:
    inside the flat end disc, foreshortened to an ellipse.
    Returns inside (..., *P) bool, tau (the fraction along the axis, clamped),
    the squared distance to the axis and the squared radius there.
    """
    index = (..., o) + (None,) * point_dims

    def of(values: torch.Tensor) -> torch.Tensor:
        return values[index]

    dx, dy = qx - of(images.ax), qy - of(images.ay)
    tau_free = (dx * of(images.wx) + dy * of(images.wy)) * of(images.inv_length_sq)
    tau = tau_free.clamp(0.0, 1.0)
    ex, ey = dx - tau * of(images.wx), dy - tau * of(images.wy)
    dist_sq = ex * ex + ey * ey
    cap = torch.where(tau_free < 0.5, of(images.cap_a), of(images.cap_b))
    body = (tau_free >= 0.0) & (tau_free <= 1.0)
    rho = torch.where(body, of(images.rho_a) + tau * of(images.drho), cap)
    rho_sq = rho * rho
    return dist_sq < rho_sq, tau, dist_sq, rho_sq


def hidden_by_others(
    pixels: torch.Tensor,
    depth: torch.Tensor,
    images: ConeImages,
    radius_metres: torch.Tensor,
    margin: float = 0.02,
) -> torch.Tensor:
    """Which sample points another segment's nearer surface covers.

    pixels: (..., S, K, 2) and depth: (..., S, K) front-surface depth of segment
    S's samples; ``images``: the same S segments as occluders, fields (..., S);
    radius_metres: (S, 2). A point is hidden when an occluder's front surface
    ``z(t) - r(t) sqrt(1 - (d / rho(t))^2)`` is more than ``margin`` metres
    nearer. Returns (..., S, K) bool.

    One pass per occluder with a running OR: the full (points × occluders)
    broadcast was 3× slower on CPU, its temporaries far outgrowing the caches.
    """
    qx, qy = pixels[..., 0], pixels[..., 1]  # (..., S, K)
    r_a, dr = radius_metres[:, 0], radius_metres[:, 1] - radius_metres[:, 0]
    in_front = images.za > 0
    threshold = depth - margin
    hidden = torch.zeros(qx.shape, dtype=torch.bool, device=pixels.device)
    for o in range(pixels.shape[-3]):
        inside, tau, dist_sq, rho_sq = cover(qx, qy, images, o, point_dims=2)
        ratio_sq = (dist_sq / rho_sq.clamp(min=1e-12)).clamp(max=1.0)
        za, dz = images.za[..., o, None, None], images.dz[..., o, None, None]
        front = za + tau * dz - (r_a[o] + tau * dr[o]) * torch.sqrt(1.0 - ratio_sq)
        cover_o = inside & (front < threshold) & in_front[..., o, None, None] & (za + dz > 0)
        cover_o[..., o, :] = False  # a segment does not hide itself
        hidden |= cover_o
    return hidden


def _pair_cover(
    px: torch.Tensor,
    py: torch.Tensor,
    pd: torch.Tensor,
    picked: ConeImages,
    radius_a: torch.Tensor,
    radius_d: torch.Tensor,
    margin: float,
) -> torch.Tensor:
    """Pointwise part of the culled test: points (P, K) against their pair's
    occluder (fields (P, 1)); True where the occluder's front surface hides them."""
    inside, tau, dist_sq, rho_sq = cover(px, py, picked, 0, point_dims=1)
    ratio_sq = (dist_sq / rho_sq.clamp(min=1e-12)).clamp(max=1.0)
    front = picked.za + tau * picked.dz - (radius_a + tau * radius_d) * torch.sqrt(1.0 - ratio_sq)
    return inside & (front < pd - margin)


def hidden_by_others_culled(
    pixels: torch.Tensor,
    depth: torch.Tensor,
    images: ConeImages,
    radius_metres: torch.Tensor,
    margin: float = 0.02,
) -> torch.Tensor:
    """:func:`hidden_by_others` computed only for the (segment, occluder) pairs
    that can overlap: same arguments (leading dims flattened to one), same result.

    Most pairs of limbs are far apart in the image or lie behind each other, so
    a bounding-box and depth test on (poses, cameras, S, S) drops most of them
    before the point-wise test runs on the rest, gathered into one flat batch.
    """
    lead = pixels.shape[:-3]
    S, K = pixels.shape[-3:-1]
    qx, qy = pixels[..., 0], pixels[..., 1]  # (..., S, K)
    r_a, dr = radius_metres[:, 0], radius_metres[:, 1] - radius_metres[:, 0]
    # Boxes of each segment's samples and of each occluder's image (radius and caps included).
    sx0, sx1 = qx.min(-1).values, qx.max(-1).values  # (..., S)
    sy0, sy1 = qy.min(-1).values, qy.max(-1).values
    reach = torch.maximum(
        torch.maximum(images.rho_a, images.rho_a + images.drho),
        torch.maximum(images.cap_a, images.cap_b),
    )
    bx, by = images.ax + images.wx, images.ay + images.wy
    ox0, ox1 = torch.minimum(images.ax, bx) - reach, torch.maximum(images.ax, bx) + reach
    oy0, oy1 = torch.minimum(images.ay, by) - reach, torch.maximum(images.ay, by) + reach
    nearest = torch.minimum(images.za, images.za + images.dz) - radius_metres.max(-1).values
    farthest = depth.max(-1).values  # (..., S) the farthest front surface of each segment
    pairs = (
        (sx0[..., :, None] <= ox1[..., None, :])
        & (sx1[..., :, None] >= ox0[..., None, :])
        & (sy0[..., :, None] <= oy1[..., None, :])
        & (sy1[..., :, None] >= oy0[..., None, :])
        & (nearest[..., None, :] < farthest[..., :, None] - margin)
        & (images.za > 0)[..., None, :]
        & (images.za + images.dz > 0)[..., None, :]
        & ~torch.eye(S, dtype=torch.bool, device=pixels.device)
    )  # (..., S, O)
    flat_pairs = pairs.reshape(-1, S, S)
    n, s_idx, o_idx = flat_pairs.nonzero(as_tuple=True)
    hidden = torch.zeros(flat_pairs.shape[0] * S, K, dtype=torch.int32, device=pixels.device)
    if len(n):
        row = n * S + s_idx  # which (pose, segment) the points belong to
        px = qx.reshape(-1, K)[row]  # (P, K)
        py = qy.reshape(-1, K)[row]
        pd = depth.reshape(-1, K)[row]
        occ = n * S + o_idx

        def pick(values: torch.Tensor) -> torch.Tensor:
            return values.reshape(-1)[occ][:, None]  # (P, 1)

        picked = ConeImages(*(pick(v) for v in images))
        radius_a, radius_d = r_a[o_idx, None], dr[o_idx, None]
        covered = _pair_cover(px, py, pd, picked, radius_a, radius_d, margin).to(torch.int32)
        hidden.index_put_((row,), covered, accumulate=True)  # any cover hides: counts > 0
    return hidden.reshape(*lead, S, K) > 0


def _sample_projection(
    starts: torch.Tensor,
    ends: torch.Tensor,
    radius_start: torch.Tensor,
    radius_end: torch.Tensor,
    centres: torch.Tensor,
    pattern: torch.Tensor,
    R: torch.Tensor,
    t: torch.Tensor,
    K: torch.Tensor,
    dist: torch.Tensor,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The pattern's points on every cone, projected: pixels (..., C, S, K, 2), their
    front-surface depth (..., C, S, K) and the points' own depth, metres."""
    points, front = silhouette_points(starts, ends, radius_start, radius_end, centres, pattern)
    lead = points.shape[:-4]
    C, S, K_ = points.shape[-4:-1]
    # Camera c's points go to camera c only: one einsum over the camera blocks.
    flat = points.reshape(*lead, C, S * K_, 3)
    cam = torch.einsum("cij,...cpj->...cpi", R, flat) + t[:, None, :]
    z = cam[..., 2]
    u, v = distort_to_pixels(
        cam[..., 0] / z.clamp(min=1e-6), cam[..., 1] / z.clamp(min=1e-6), K, dist
    )
    pixels = torch.stack([u, v], dim=-1).reshape(*lead, C, S, K_, 2)
    z = z.reshape(*lead, C, S, K_)
    return pixels, z - front, z


def _image_samples(
    axis_pixels: torch.Tensor,
    axis_depth: torch.Tensor,
    radius_pixels: torch.Tensor,
    radius_metres: torch.Tensor,
    pattern: torch.Tensor,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The pattern placed in the image from each cone's projected axis: pixels
    (..., C, S, K, 2), front-surface depth and axis depth (..., C, S, K), metres.

    axis_pixels (..., C, S, 2, 2), axis_depth (..., C, S, 2), radius_pixels
    (..., C, S, 2), radius_metres (S, 2). Point k sits at a + t w + s rho(t) n,
    n the image normal of the axis: the same trapezoid that the coverage test
    uses, without projecting every point (weak perspective along the cone).
    """
    t, s = pattern[:, 0], pattern[:, 1]
    a = axis_pixels[..., 0, :]  # (..., C, S, 2)
    w = axis_pixels[..., 1, :] - a
    length = w.norm(dim=-1, keepdim=True)
    # (w_y, -w_x): the side that "world" placement's cross(axis, ray) lands on
    normal = torch.stack([w[..., 1], -w[..., 0]], dim=-1) / length.clamp(min=1e-9)
    normal = torch.where(
        length > 1e-9, normal, torch.tensor([1.0, 0.0], dtype=w.dtype, device=w.device)
    )
    rho = (
        radius_pixels[..., 0, None] + t * (radius_pixels[..., 1] - radius_pixels[..., 0])[..., None]
    )
    pixels = (
        a.unsqueeze(-2) + t[:, None] * w.unsqueeze(-2) + (s * rho)[..., None] * normal.unsqueeze(-2)
    )
    z = axis_depth[..., 0, None] + t * (axis_depth[..., 1] - axis_depth[..., 0])[..., None]
    r = radius_metres[:, 0, None] + t * (radius_metres[:, 1] - radius_metres[:, 0])[:, None]
    front = z - r * torch.sqrt((1.0 - s * s).clamp(min=0.0))
    return pixels, front, z


class ProjectedAxes(NamedTuple):
    """The cones of some poses seen by every camera, without sample points.

    starts, ends: (..., S, 3) axis ends, metres (world); radius_metres: (S, 2);
    axis_pixels (..., C, S, 2, 2), axis_depth (..., C, S, 2), radius_pixels and
    cap_pixels (..., C, S, 2) as in :class:`ProjectedCones`.
    """

    starts: torch.Tensor
    ends: torch.Tensor
    radius_metres: torch.Tensor
    axis_pixels: torch.Tensor
    axis_depth: torch.Tensor
    radius_pixels: torch.Tensor
    cap_pixels: torch.Tensor


def project_axes(
    model: BodyModel, kin: Kinematics, rig: Rig, segments: torch.Tensor | None = None
) -> ProjectedAxes:
    """Each cone's projected axis, radii and end-disc half-widths in every camera
    (``segments``: (S',) indices of the segments, default all)."""
    starts, ends = model.cone_endpoints(kin)  # (..., S, 3)
    radius_start, radius_end = model.radius_start, model.radius_end
    if segments is not None:
        starts, ends = starts[..., segments, :], ends[..., segments, :]
        radius_start, radius_end = radius_start[segments], radius_end[segments]
    lead = starts.shape[:-2]
    C, S = rig.num_cameras, starts.shape[-2]
    ends_pixels, ends_depth = rig.project(
        torch.stack([starts, ends], dim=-2).reshape(*lead, S * 2, 3)
    )
    axis_pixels = ends_pixels.reshape(*lead, C, S, 2, 2)
    axis_depth = ends_depth.reshape(*lead, C, S, 2)
    focal = 0.5 * (rig.K[:, 0, 0] + rig.K[:, 1, 1])  # (C,)
    radius_metres = torch.stack([radius_start, radius_end], dim=-1)  # (S, 2)
    radius_pixels = focal[:, None, None] * radius_metres / axis_depth.clamp(min=1e-6)
    axis_unit = (ends - starts) / (ends - starts).norm(dim=-1, keepdim=True)
    ray = 0.5 * (starts + ends).unsqueeze(-3) - rig.centres[:, None, :]  # (..., C, S, 3)
    cos_view = ((axis_unit.unsqueeze(-3) * ray).sum(-1) / ray.norm(dim=-1)).abs()
    cap_pixels = radius_pixels * cos_view[..., None]
    return ProjectedAxes(
        starts, ends, radius_metres, axis_pixels, axis_depth, radius_pixels, cap_pixels
    )


def project_cones(
    model: BodyModel,
    kin: Kinematics,
    rig: Rig,
    pattern: torch.Tensor,
    margin: float = 0.02,
    chunk: int = 256,
    segments: torch.Tensor | None = None,
    hidden_parts: bool = True,
    placement: str = "world",
    dense: bool = False,
) -> ProjectedCones:
    """Project the cones of ``kin`` (leading dims ...) into every camera of ``rig``,
    with the pattern's sample points and their visibility (see :class:`ProjectedCones`).

    ``segments``: (S',) indices of the segments to project (default all); only
    they can hide each other. ``hidden_parts``: False skips hidden part removal
    (every point in front of the camera counts as visible). ``placement``:
    "world" spreads the pattern across each cone in 3D and projects every
    point (with distortion); "image" places it in the image from the
    projected axis and radii (cheaper; within 0.5 px of "world" for 95 % of
    points on a rendered walking frame). ``margin``: metres
    an occluder must be nearer to hide a point. The occlusion test runs on the
    (segment, occluder) pairs that can overlap, gathered in blocks of ``chunk``
    poses (fastest eager); ``dense`` tests every pair instead (fixed shapes, as
    torch.compile and GPUs want; the same result).
    """
    starts, ends, radius_metres, axis_pixels, axis_depth, radius_pixels, cap_pixels = project_axes(
        model, kin, rig, segments
    )
    lead = starts.shape[:-2]
    C, S, K = rig.num_cameras, starts.shape[-2], pattern.shape[0]
    if placement == "world":
        sample_pixels, sample_depth, z = _sample_projection(
            starts,
            ends,
            radius_metres[:, 0],
            radius_metres[:, 1],
            rig.centres,
            pattern,
            rig.R,
            rig.t,
            rig.K,
            rig.dist,
        )
    elif placement == "image":
        sample_pixels, sample_depth, z = _image_samples(
            axis_pixels, axis_depth, radius_pixels, radius_metres, pattern
        )
    else:
        raise ValueError(f"placement: got {placement!r}, expected 'world' or 'image'")
    in_front = z > 0
    if hidden_parts and S > 1 and dense:
        images = cone_images(axis_pixels, axis_depth, radius_pixels, cap_pixels)
        hidden = hidden_by_others(sample_pixels, sample_depth, images, radius_metres, margin)
        visible = in_front & ~hidden
    elif hidden_parts and S > 1:
        per_pose = (sample_pixels, sample_depth, axis_pixels, axis_depth, radius_pixels, cap_pixels)
        flat = [x.reshape(-1, *x.shape[len(lead) :]) for x in per_pose]
        # Blocks of poses bound the memory of the gathered point-occluder pairs.
        blocks = []
        for i in range(0, flat[0].shape[0], chunk):
            pix, dep, axp, axd, rad, cap = (x[i : i + chunk] for x in flat)
            images = cone_images(axp, axd, rad, cap)
            blocks.append(hidden_by_others_culled(pix, dep, images, radius_metres, margin))
        visible = in_front & ~torch.cat(blocks).reshape(*lead, C, S, K)
    else:
        visible = in_front
    return ProjectedCones(
        sample_pixels, sample_depth, visible, axis_pixels, axis_depth, radius_pixels, cap_pixels
    )
