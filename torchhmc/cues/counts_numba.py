"""The sample-counts kernel on CPU as one compiled loop over poses (numba).

One pass per pose does what the torch backend does in some hundred tensor
operations: forward kinematics, the cones' axes projected into every camera
(OpenCV distortion), the sample pattern placed on each cone, hidden part
removal, the mask lookup and the sums, the outline points placed from the
projected axes and the edge map read under them, and the skin points'
projection.
Nothing of size (poses × cameras × segments × points) is stored: per pose
the loop keeps a few arrays of (segments × points) and writes its sums.
The formulas are the torch backend's (counts_torch.py: the tensor code of
body/model.py, camera/rig.py, body/geometry.py, cues/edges.py and cues/masks.py);
tests/cues/test_counts_parity.py holds every backend to the same counts.

Poses are shared among numba's threads in blocks of a few; a block's
scratch arrays are allocated once. The loop is generic in the float type:
float32 and float64 inputs each get a machine-code version (compiled on
first use, then cached on disk).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import torch

from torchhmc.cues.counts import SampleCounts, SampleScene
from torchhmc.cues.edges import outline_fractions

try:
    import numba
except ImportError:  # the torch backend serves
    numba = None


def _jit(**options: Any) -> Any:
    """numba.njit(cache=True, **options) where numba is installed; else the plain
    function (never run: the registry offers this backend only with numba)."""

    def wrap(fn: Any) -> Any:
        return numba.njit(cache=True, **options)(fn) if numba is not None else fn

    return wrap


BLOCK = 16  # poses per block of a thread's work (scratch allocated once per block)

# Rows of a camera's cone table (S columns): geometry.ConeImages' terms, then each
# cone's box in the image (with its radius and end discs) and nearest surface for
# the culling, its radius in metres, whether it can hide anything (both ends in
# front of the camera), and the end's projected radius and depth as project_axes
# gives them (the outline's validity and offsets, cues.edges.outline_points).
AX, AY, WX, WY, INV_LEN_SQ, RHO_A, DRHO, CAP_A, CAP_B, ZA, DZ = range(11)
X0, X1, Y0, Y1, NEAR, R_A, DR, OCCLUDES, RHO_B, ZB = range(11, 21)
CONE_ROWS = 21
# Rows of a camera's point table (S × K): pixels, front-surface depth, the point's
# own depth (in front of the camera: > 0) and the image area it stands for.
QX, QY, FRONT, DEPTH, AREA = range(5)
POINT_ROWS = 5
# Rows of the typed constants (the poses' float type: float32 arithmetic stays float32)
ZERO, HALF, ONE, TWO, PAD, TINY, EPS = range(7)


@_jit()
def _frames(
    pose: np.ndarray,
    order: np.ndarray,
    parents: np.ndarray,
    offsets: np.ndarray,
    rot_dofs: np.ndarray,
    rot_axes: np.ndarray,
    trans_dofs: np.ndarray,
    rotations: np.ndarray,
    origins: np.ndarray,
    local: np.ndarray,
    step: np.ndarray,
    product: np.ndarray,
) -> None:
    """BodyModel.forward for one pose (D,): writes rotations (S, 3, 3) and origins (S, 3);
    local, step, product (3, 3) scratch."""
    slots = rot_dofs.shape[1]
    for s in order:
        for a in range(3):
            for b in range(3):
                local[a, b] = 1.0 if a == b else 0.0
        for k in range(slots):
            dof = rot_dofs[s, k]
            if dof < 0:
                continue  # an empty slot: the identity (multiplying by it changes no bit)
            angle = pose[dof]
            sin, cos = math.sin(angle), math.cos(angle)
            x, y, z = rot_axes[s, k, 0], rot_axes[s, k, 1], rot_axes[s, k, 2]
            # Rodrigues: I + sin [a]x + (1 - cos) [a]x^2, as model._axis_rotations
            one_c = 1.0 - cos
            step[0, 0] = 1.0 - one_c * (y * y + z * z)
            step[0, 1] = -sin * z + one_c * x * y
            step[0, 2] = sin * y + one_c * x * z
            step[1, 0] = sin * z + one_c * x * y
            step[1, 1] = 1.0 - one_c * (x * x + z * z)
            step[1, 2] = -sin * x + one_c * y * z
            step[2, 0] = -sin * y + one_c * x * z
            step[2, 1] = sin * x + one_c * y * z
            step[2, 2] = 1.0 - one_c * (x * x + y * y)
            for a in range(3):
                for b in range(3):
                    product[a, b] = (
                        local[a, 0] * step[0, b]
                        + local[a, 1] * step[1, b]
                        + local[a, 2] * step[2, b]
                    )
            local[:, :] = product
        p = parents[s]
        o0 = offsets[s, 0] + (pose[trans_dofs[s, 0]] if trans_dofs[s, 0] >= 0 else 0.0)
        o1 = offsets[s, 1] + (pose[trans_dofs[s, 1]] if trans_dofs[s, 1] >= 0 else 0.0)
        o2 = offsets[s, 2] + (pose[trans_dofs[s, 2]] if trans_dofs[s, 2] >= 0 else 0.0)
        if p < 0:
            rotations[s] = local
            origins[s, 0], origins[s, 1], origins[s, 2] = o0, o1, o2
            continue
        for a in range(3):
            for b in range(3):
                rotations[s, a, b] = (
                    rotations[p, a, 0] * local[0, b]
                    + rotations[p, a, 1] * local[1, b]
                    + rotations[p, a, 2] * local[2, b]
                )
            origins[s, a] = origins[p, a] + (
                rotations[p, a, 0] * o0 + rotations[p, a, 1] * o1 + rotations[p, a, 2] * o2
            )


@_jit()
def _project(
    R: np.ndarray,
    t: np.ndarray,
    K: np.ndarray,
    dist: np.ndarray,
    c: int,
    px: float,
    py: float,
    pz: float,
) -> tuple[float, float, float]:
    """Rig.project of one world point (metres) into camera c: pixels u, v and depth."""
    xc = R[c, 0, 0] * px + R[c, 0, 1] * py + R[c, 0, 2] * pz + t[c, 0]
    yc = R[c, 1, 0] * px + R[c, 1, 1] * py + R[c, 1, 2] * pz + t[c, 1]
    zc = R[c, 2, 0] * px + R[c, 2, 1] * py + R[c, 2, 2] * pz + t[c, 2]
    z = max(zc, 1e-6)
    x, y = xc / z, yc / z
    k1, k2, p1, p2, k3 = dist[c, 0], dist[c, 1], dist[c, 2], dist[c, 3], dist[c, 4]
    r2 = x * x + y * y
    radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    xy = x * y
    xd = x * radial + 2.0 * p1 * xy + p2 * (r2 + 2.0 * x * x)
    yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * xy
    return K[c, 0, 0] * xd + K[c, 0, 1] * yd + K[c, 0, 2], K[c, 1, 1] * yd + K[c, 1, 2], zc


@_jit()
def _cone_table(
    c: int,
    starts: np.ndarray,
    ends: np.ndarray,
    R: np.ndarray,
    t: np.ndarray,
    K: np.ndarray,
    dist: np.ndarray,
    centres: np.ndarray,
    const: np.ndarray,
    cones: np.ndarray,
) -> None:
    """geometry.project_axes and cone_images in camera c for cones from starts to
    ends (S, 3), metres: fills the rows AX..OCCLUDES of cones (CONE_ROWS, S); R_A and
    DR are set by the caller."""
    half, one = const[HALF], const[ONE]
    focal = half * (K[c, 0, 0] + K[c, 1, 1])
    for j in range(starts.shape[0]):
        u0, v0, z0 = _project(R, t, K, dist, c, starts[j, 0], starts[j, 1], starts[j, 2])
        u1, v1, z1 = _project(R, t, K, dist, c, ends[j, 0], ends[j, 1], ends[j, 2])
        r_a, dr = cones[R_A, j], cones[DR, j]
        rp0 = focal * r_a / max(z0, 1e-6)
        rp1 = focal * (r_a + dr) / max(z1, 1e-6)
        e0, e1, e2 = ends[j, 0] - starts[j, 0], ends[j, 1] - starts[j, 1], ends[j, 2] - starts[j, 2]
        length = math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
        g0 = half * (starts[j, 0] + ends[j, 0]) - centres[c, 0]
        g1 = half * (starts[j, 1] + ends[j, 1]) - centres[c, 1]
        g2 = half * (starts[j, 2] + ends[j, 2]) - centres[c, 2]
        ray = math.sqrt(g0 * g0 + g1 * g1 + g2 * g2)
        cos_view = abs((e0 / length) * g0 + (e1 / length) * g1 + (e2 / length) * g2) / ray
        wx, wy = u1 - u0, v1 - v0
        cones[AX, j], cones[AY, j], cones[WX, j], cones[WY, j] = u0, v0, wx, wy
        cones[INV_LEN_SQ, j] = one / max(wx * wx + wy * wy, 1e-9)
        cones[RHO_A, j], cones[DRHO, j] = rp0, rp1 - rp0
        cones[CAP_A, j], cones[CAP_B, j] = rp0 * cos_view, rp1 * cos_view
        cones[ZA, j], cones[DZ, j] = z0, z1 - z0
        # the culling's terms, as geometry.hidden_by_others_culled
        rho_b = cones[RHO_A, j] + cones[DRHO, j]
        reach = max(max(cones[RHO_A, j], rho_b), max(cones[CAP_A, j], cones[CAP_B, j]))
        bx, by = u0 + wx, v0 + wy
        cones[X0, j], cones[X1, j] = min(u0, bx) - reach, max(u0, bx) + reach
        cones[Y0, j], cones[Y1, j] = min(v0, by) - reach, max(v0, by) + reach
        z_b = cones[ZA, j] + cones[DZ, j]
        cones[NEAR, j] = min(cones[ZA, j], z_b) - max(r_a, r_a + dr)
        cones[OCCLUDES, j] = 1.0 if cones[ZA, j] > 0 and z_b > 0 else 0.0
        cones[RHO_B, j], cones[ZB, j] = rp1, z1


@_jit(inline="always")
def _place_in_image(
    cones: np.ndarray,
    along: np.ndarray,
    across: np.ndarray,
    root: np.ndarray,
    const: np.ndarray,
    points: np.ndarray,
) -> None:
    """geometry._image_samples and dual.sample_areas: the pattern (along, across, and
    root = sqrt(1 - across^2), each (K,)) on every cone of the table, from its
    projected axis; fills points (POINT_ROWS, S, K)."""
    zero, one, two = const[ZERO], const[ONE], const[TWO]
    count = one * along.shape[0]
    for j in range(cones.shape[1]):
        ax, ay, wx, wy = cones[AX, j], cones[AY, j], cones[WX, j], cones[WY, j]
        rho_a, drho, za, dz = cones[RHO_A, j], cones[DRHO, j], cones[ZA, j], cones[DZ, j]
        r_a, dr = cones[R_A, j], cones[DR, j]
        length = math.sqrt(wx * wx + wy * wy)
        # (w_y, -w_x): the side that world placement's cross(axis, ray) lands on
        nx, ny = (wy / length, -wx / length) if length > 1e-9 else (one, zero)
        for k in range(along.shape[0]):  # no branch: SIMD lanes
            rho = rho_a + along[k] * drho
            points[QX, j, k] = ax + along[k] * wx + (across[k] * rho) * nx
            points[QY, j, k] = ay + along[k] * wy + (across[k] * rho) * ny
            z = za + along[k] * dz
            points[FRONT, j, k] = z - (r_a + along[k] * dr) * root[k]
            points[DEPTH, j, k] = z
            points[AREA, j, k] = length * two * rho / count


@_jit()
def _place_in_world(
    c: int,
    starts: np.ndarray,
    ends: np.ndarray,
    R: np.ndarray,
    t: np.ndarray,
    K: np.ndarray,
    dist: np.ndarray,
    centres: np.ndarray,
    cones: np.ndarray,
    along: np.ndarray,
    across: np.ndarray,
    root: np.ndarray,
    const: np.ndarray,
    points: np.ndarray,
) -> None:
    """geometry.silhouette_points and _sample_projection: the pattern spread across each
    cone in 3D, perpendicular to the axis and the ray to camera c, every point
    projected; fills points (POINT_ROWS, S, K) as :func:`_place_in_image`."""
    half, two, tiny = const[HALF], const[TWO], const[TINY]
    count = const[ONE] * along.shape[0]
    for j in range(starts.shape[0]):
        e0, e1, e2 = ends[j, 0] - starts[j, 0], ends[j, 1] - starts[j, 1], ends[j, 2] - starts[j, 2]
        g0 = half * (starts[j, 0] + ends[j, 0]) - centres[c, 0]
        g1 = half * (starts[j, 1] + ends[j, 1]) - centres[c, 1]
        g2 = half * (starts[j, 2] + ends[j, 2]) - centres[c, 2]
        h0, h1, h2 = e1 * g2 - e2 * g1, e2 * g0 - e0 * g2, e0 * g1 - e1 * g0
        norm = math.sqrt(h0 * h0 + h1 * h1 + h2 * h2)
        if not norm > 1e-9:  # the axis points at the camera: any perpendicular will do
            h0, h1, h2 = e1 - e2, e2 - e0, e0 - e1
            norm = math.sqrt(h0 * h0 + h1 * h1 + h2 * h2)
        norm = max(norm, tiny)
        h0, h1, h2 = h0 / norm, h1 / norm, h2 / norm
        wx, wy = cones[WX, j], cones[WY, j]
        length = math.sqrt(wx * wx + wy * wy)
        for k in range(along.shape[0]):
            r = cones[R_A, j] + along[k] * cones[DR, j]
            offset = across[k] * r
            u, v, z = _project(
                R, t, K, dist, c,
                starts[j, 0] + along[k] * e0 + offset * h0,
                starts[j, 1] + along[k] * e1 + offset * h1,
                starts[j, 2] + along[k] * e2 + offset * h2,
            )  # fmt: skip
            points[QX, j, k], points[QY, j, k] = u, v
            points[FRONT, j, k] = z - r * root[k]
            points[DEPTH, j, k] = z
            rho = cones[RHO_A, j] + along[k] * cones[DRHO, j]
            points[AREA, j, k] = length * two * rho / count


@_jit(inline="always")
def _hide(
    cones: np.ndarray, points: np.ndarray, margin: float, const: np.ndarray, hidden: np.ndarray
) -> None:
    """geometry.hidden_by_others_culled: hidden (S, K) True where another cone's front
    surface is more than ``margin`` metres nearer over the point. A (segment,
    occluder) pair is tested only where the segment's points' box meets the
    occluder's and the occluder's nearest surface is nearer than the segment's
    farthest point; then point by point, without branches."""
    zero, half, one, tiny = const[ZERO], const[HALF], const[ONE], const[TINY]
    S, n_points = hidden.shape
    for j in range(S):
        qx, qy, front = points[QX, j], points[QY, j], points[FRONT, j]
        sx0, sx1, sy0, sy1, far = qx[0], qx[0], qy[0], qy[0], front[0]
        for k in range(1, n_points):
            sx0, sx1 = min(sx0, qx[k]), max(sx1, qx[k])
            sy0, sy1 = min(sy0, qy[k]), max(sy1, qy[k])
            far = max(far, front[k])
        for o in range(S):
            if (
                o == j
                or cones[OCCLUDES, o] == 0
                or sx0 > cones[X1, o]
                or sx1 < cones[X0, o]
                or sy0 > cones[Y1, o]
                or sy1 < cones[Y0, o]
                or not cones[NEAR, o] < far - margin
            ):
                continue
            ax, ay, wx, wy = cones[AX, o], cones[AY, o], cones[WX, o], cones[WY, o]
            inv_len_sq, rho_a, drho = cones[INV_LEN_SQ, o], cones[RHO_A, o], cones[DRHO, o]
            cap_a, cap_b, za, dz = cones[CAP_A, o], cones[CAP_B, o], cones[ZA, o], cones[DZ, o]
            r_a, dr = cones[R_A, o], cones[DR, o]
            for k in range(n_points):  # geometry.cover and the occluder's front surface
                dx, dy = qx[k] - ax, qy[k] - ay
                tau_free = (dx * wx + dy * wy) * inv_len_sq
                tau = min(max(tau_free, zero), one)
                ex, ey = dx - tau * wx, dy - tau * wy
                dist_sq = ex * ex + ey * ey
                cap = cap_a if tau_free < half else cap_b
                rho = rho_a + tau * drho if tau_free >= zero and tau_free <= one else cap
                rho_sq = rho * rho
                ratio_sq = min(dist_sq / max(rho_sq, tiny), one)
                surface = za + tau * dz - (r_a + tau * dr) * math.sqrt(one - ratio_sq)
                hidden[j, k] |= (dist_sq < rho_sq) & (surface < front[k] - margin)


@_jit(inline="always")
def _count(
    points: np.ndarray,
    hidden: np.ndarray,
    masks: np.ndarray,
    c: int,
    height: int,
    width: int,
    const: np.ndarray,
) -> tuple[int, int, float]:
    """The visible points (in front of camera c, not hidden), those on its silhouette
    (MaskLookup.lookup: floor(x + 1.5) clamped to the padded image) and the area they
    stand for."""
    zero, pad = const[ZERO], const[PAD]
    x_max, y_max = const[ONE] * (width + 1), const[ONE] * (height + 1)
    base = c * (height + 2) * (width + 2)
    seen, hits, area = 0, 0, 0.0
    S, n_points = hidden.shape
    for j in range(S):
        for k in range(n_points):
            visible = (points[DEPTH, j, k] > zero) & ~hidden[j, k]
            # the int clamp too: a NaN pixel never reads outside the buffer
            x = min(max(int(min(max(points[QX, j, k] + pad, zero), x_max)), 0), width + 1)
            y = min(max(int(min(max(points[QY, j, k] + pad, zero), y_max)), 0), height + 1)
            on = visible & (masks[base + y * (width + 2) + x] != 0)
            seen += visible
            hits += on
            area += points[AREA, j, k] if on else 0.0  # not a product: areas can overflow
    return seen, hits, area


@_jit(inline="always")
def _edge_sums(
    cones: np.ndarray,
    fractions: np.ndarray,
    edges: np.ndarray,
    c: int,
    height: int,
    width: int,
    const: np.ndarray,
) -> tuple[int, int]:
    """cues.edges.outline_points and edge_sums in camera c: the edge map's values
    (MaskLookup.read: floor(x + 1.5) clamped to the padded image, 0 outside it) summed
    over the outline points of every cone with outlines (both ends in front of the
    camera, the projected axis longer than the larger projected radius), and their
    count. fractions (P,): the points' places along the axis (edges.outline_fractions)."""
    zero, one, pad, eps = const[ZERO], const[ONE], const[PAD], const[EPS]
    x_max, y_max = one * (width + 1), one * (height + 1)
    base = c * (height + 2) * (width + 2)
    total, count = 0, 0
    for j in range(cones.shape[1]):
        ax, ay, wx, wy = cones[AX, j], cones[AY, j], cones[WX, j], cones[WY, j]
        rho_a, rho_b = cones[RHO_A, j], cones[RHO_B, j]
        length = math.sqrt(wx * wx + wy * wy)
        if not (min(cones[ZA, j], cones[ZB, j]) > zero and length > max(rho_a, rho_b)):
            continue  # end-on, or behind the camera: no outline lines
        norm = max(length, eps)
        nx, ny = -wy / norm, wx / norm
        for k in range(fractions.shape[0]):
            t = fractions[k]
            cx, cy = ax + t * wx, ay + t * wy
            r = (one - t) * rho_a + t * rho_b
            ox, oy = nx * r, ny * r
            for sign in range(2):  # the normal's side, then the other
                px, py = (cx + ox, cy + oy) if sign == 0 else (cx - ox, cy - oy)
                # the int clamp too: a NaN pixel never reads outside the buffer
                x = min(max(int(min(max(px + pad, zero), x_max)), 0), width + 1)
                y = min(max(int(min(max(py + pad, zero), y_max)), 0), height + 1)
                total += edges[base + y * (width + 2) + x]
        count += 2 * fractions.shape[0]
    return total, count


@_jit(parallel=True)
def sample_counts_loop(
    poses: np.ndarray,
    order: np.ndarray,
    parents: np.ndarray,
    offsets: np.ndarray,
    rot_dofs: np.ndarray,
    rot_axes: np.ndarray,
    trans_dofs: np.ndarray,
    cone_axes: np.ndarray,
    cone_lengths: np.ndarray,
    radius_start: np.ndarray,
    radius_end: np.ndarray,
    segments: np.ndarray,
    skin_segments: np.ndarray,
    skin_local: np.ndarray,
    R: np.ndarray,
    t: np.ndarray,
    K: np.ndarray,
    dist: np.ndarray,
    centres: np.ndarray,
    pattern: np.ndarray,
    masks: np.ndarray,
    height: int,
    width: int,
    margin: float,
    hidden_parts: bool,
    world_placement: bool,
    samples: bool,
    edge_reads: bool,
    edges: np.ndarray,
    edge_height: int,
    edge_width: int,
    fractions: np.ndarray,
    seen: np.ndarray,
    hits: np.ndarray,
    covered: np.ndarray,
    skin_pixels: np.ndarray,
    skin_depth: np.ndarray,
    edge_strength: np.ndarray,
    edge_count: np.ndarray,
) -> None:
    """Every pose's counts per camera.

    poses (N, D); the BodyModel's tables (order: segments parents first); segments
    (S',) the scored segments; skin_segments (P',), skin_local (P', 3) the skin
    points; the Rig's R, t, K, dist and centres (C, ...); pattern (K, 2); masks the
    MaskLookup buffer of (C, height + 2, width + 2); margin in the poses' dtype.
    samples: place and count the sample points (else seen, hits, covered are 0).
    edge_reads: read edges, the edge maps' MaskLookup buffer of (C, edge_height +
    2, edge_width + 2), under the outline points at fractions (P,) of each axis.
    Writes seen, hits (N, C) int32, covered (N, C) float64, skin_pixels
    (N, C, P', 2), skin_depth (N, C, P'), edge_strength (N, C) float64 and
    edge_count (N, C) int32.
    """
    n_poses, cameras = poses.shape[0], R.shape[0]
    S, n_points = segments.shape[0], pattern.shape[0]
    dtype = poses.dtype
    const = np.empty(7, dtype)
    const[ZERO], const[HALF], const[ONE], const[TWO], const[PAD], const[TINY], const[EPS] = (
        0.0, 0.5, 1.0, 2.0, 1.5, 1e-12, 1e-6
    )  # fmt: skip
    along, across = pattern[:, 0].copy(), pattern[:, 1].copy()
    root = np.empty(n_points, dtype)  # the front surface sits r sqrt(1 - s^2) nearer
    for k in range(n_points):
        root[k] = math.sqrt(max(const[ONE] - across[k] * across[k], const[ZERO]))
    for block in numba.prange((n_poses + BLOCK - 1) // BLOCK):
        rotations = np.empty((rot_dofs.shape[0], 3, 3), dtype)
        origins = np.empty((rot_dofs.shape[0], 3), dtype)
        local, step, product = (
            np.empty((3, 3), dtype),
            np.empty((3, 3), dtype),
            np.empty((3, 3), dtype),
        )
        starts, ends = np.empty((S, 3), dtype), np.empty((S, 3), dtype)
        cones = np.empty((CONE_ROWS, S), dtype)
        points = np.empty((POINT_ROWS, S, n_points), dtype)
        hidden = np.empty((S, n_points), np.bool_)
        for j in range(S):
            cones[R_A, j] = radius_start[segments[j]]
            cones[DR, j] = radius_end[segments[j]] - radius_start[segments[j]]
        for n in range(block * BLOCK, min(n_poses, (block + 1) * BLOCK)):
            _frames(
                poses[n], order, parents, offsets, rot_dofs, rot_axes, trans_dofs,
                rotations, origins, local, step, product,
            )  # fmt: skip
            for j in range(S):  # BodyModel.cone_endpoints
                s = segments[j]
                for a in range(3):
                    direction = (
                        rotations[s, a, 0] * cone_axes[s, 0]
                        + rotations[s, a, 1] * cone_axes[s, 1]
                        + rotations[s, a, 2] * cone_axes[s, 2]
                    )
                    starts[j, a] = origins[s, a]
                    ends[j, a] = origins[s, a] + direction * cone_lengths[s]
            for i in range(skin_segments.shape[0]):  # the skin points, as BodyModel.forward
                s, lx, ly, lz = (
                    skin_segments[i],
                    skin_local[i, 0],
                    skin_local[i, 1],
                    skin_local[i, 2],
                )
                rot = rotations[s]
                p0 = origins[s, 0] + (rot[0, 0] * lx + rot[0, 1] * ly + rot[0, 2] * lz)
                p1 = origins[s, 1] + (rot[1, 0] * lx + rot[1, 1] * ly + rot[1, 2] * lz)
                p2 = origins[s, 2] + (rot[2, 0] * lx + rot[2, 1] * ly + rot[2, 2] * lz)
                for c in range(cameras):
                    u, v, z = _project(R, t, K, dist, c, p0, p1, p2)
                    skin_pixels[n, c, i, 0], skin_pixels[n, c, i, 1] = u, v
                    skin_depth[n, c, i] = z
            for c in range(cameras):
                seen[n, c], hits[n, c], covered[n, c] = 0, 0, 0.0
                edge_strength[n, c], edge_count[n, c] = 0.0, 0
                if not (samples or edge_reads):
                    continue
                _cone_table(c, starts, ends, R, t, K, dist, centres, const, cones)
                if samples:
                    if world_placement:
                        _place_in_world(
                            c, starts, ends, R, t, K, dist, centres, cones, along, across, root,
                            const, points,
                        )  # fmt: skip
                    else:
                        _place_in_image(cones, along, across, root, const, points)
                    hidden[:, :] = False
                    if hidden_parts and S > 1:
                        _hide(cones, points, margin, const, hidden)
                    seen[n, c], hits[n, c], covered[n, c] = _count(
                        points, hidden, masks, c, height, width, const
                    )
                if edge_reads:
                    total, count = _edge_sums(
                        cones, fractions, edges, c, edge_height, edge_width, const
                    )
                    # the integer sum divided once, as cues.edges.edge_sums
                    edge_strength[n, c], edge_count[n, c] = total / 255.0, count


def _array(x: torch.Tensor, dtype: torch.dtype | None = None) -> np.ndarray:
    return x.detach().to(dtype or x.dtype).contiguous().numpy()


class NumbaBackend:
    """The contract on CPU, one compiled loop over poses (float32 or float64)."""

    name = "numba"

    def serves(self, device: torch.device, dtype: torch.dtype, grad: bool) -> str | None:
        if numba is None:
            return "numba is not installed"
        if device.type != "cpu":
            return f"it runs on the CPU, the poses are on {device}"
        if dtype not in (torch.float32, torch.float64):
            return f"it computes in float32 or float64, the poses are {dtype}"
        if grad:
            return "it keeps no gradient, the poses need one"
        return None

    def counts(self, poses: torch.Tensor, scene: SampleScene) -> SampleCounts:
        model, rig = scene.model, scene.rig
        dtype = poses.dtype
        lead, C = poses.shape[:-1], rig.num_cameras
        flat = _array(poses.reshape(-1, poses.shape[-1]))
        n, P = flat.shape[0], scene.skin_points.shape[0]
        seen = np.empty((n, C), np.int32)
        hits = np.empty((n, C), np.int32)
        covered = np.empty((n, C), np.float64)
        skin_pixels = np.empty((n, C, P, 2), flat.dtype)
        skin_depth = np.empty((n, C, P), flat.dtype)
        edge_strength = np.empty((n, C), np.float64)
        edge_count = np.empty((n, C), np.int32)
        edges = scene.edges
        if edges is None:  # nothing read: a one-byte stand-in keeps the loop's types
            edge_buffer, edge_height, edge_width = np.zeros(1, np.uint8), 0, 0
        else:
            edge_buffer, edge_height, edge_width = _array(edges.flat), edges.height, edges.width
        fractions = _array(outline_fractions(scene.edge_points, dtype, "cpu"))
        if n:
            # as many threads as torch (joblib jobs with threads=1 stay on one core)
            numba.set_num_threads(
                max(1, min(torch.get_num_threads(), numba.config.NUMBA_NUM_THREADS))
            )
            skin = scene.skin_points.cpu()
            sample_counts_loop(
                flat,
                torch.cat(list(model.levels)).cpu().numpy(),
                _array(model.parents),
                _array(model.offsets, dtype),
                _array(model.rot_dofs),
                _array(model.rot_axes, dtype),
                _array(model.trans_dofs),
                _array(model.cone_axes, dtype),
                _array(model.cone_lengths, dtype),
                _array(model.radius_start, dtype),
                _array(model.radius_end, dtype),
                _array(scene.segments.to(torch.long)),
                _array(model.point_segments.cpu()[skin]),
                _array(model.point_local.cpu()[skin], dtype),
                _array(rig.R, dtype),
                _array(rig.t, dtype),
                _array(rig.K, dtype),
                _array(rig.dist, dtype),
                _array(rig.centres, dtype),
                _array(scene.pattern, dtype),
                _array(scene.masks.flat),
                scene.masks.height,
                scene.masks.width,
                flat.dtype.type(scene.margin),
                bool(scene.hidden_parts),
                scene.placement == "world",
                bool(scene.samples),
                edges is not None,
                edge_buffer,
                edge_height,
                edge_width,
                fractions,
                seen,
                hits,
                covered,
                skin_pixels,
                skin_depth,
                edge_strength,
                edge_count,
            )

        def back(a: np.ndarray, *tail: int) -> torch.Tensor:
            return torch.from_numpy(a).reshape(*lead, C, *tail)

        return SampleCounts(
            back(seen),
            back(hits),
            back(covered),
            back(skin_pixels, P, 2),
            back(skin_depth, P),
            back(edge_strength),
            back(edge_count),
        )
