"""The sample-counts kernel on CPU as one compiled loop over poses (numba).

One pass over a block of poses does what the torch backend does in some
hundred tensor operations: forward kinematics, the cones' axes projected into
every camera (OpenCV distortion), the sample pattern placed on each cone,
hidden part removal, the mask lookup and the sums, the outline points placed
from the projected axes and the edge map read under them, and the skin
points' projection. The formulas are the torch backend's (counts_torch.py:
the tensor code of body/model.py, camera/rig.py, body/geometry.py,
cues/edges.py and cues/masks.py); tests/cues/test_counts_parity.py holds
every backend to the same counts.

Why the layout: the poses of one block are the SIMD lanes. Every scratch array
ends in a lane axis of :data:`LANES` poses, and every innermost loop runs over
it with the same control flow for each lane, so the compiler turns each into
vector instructions (16 float32 poses per AVX-512 instruction, 8 with AVX2).
Poses near each other (a particle cloud) mostly agree on what a branch would
decide (which occluders can hide a segment), so a test a whole block fails is
skipped for all of its lanes at once; where lanes disagree, the test is a
mask. Nothing of size (poses × cameras × segments × points) is stored: a
block keeps arrays of (segments × points × lanes) and writes its sums.

Arithmetic stays in the poses' float type (float32 poses: float32 throughout,
as the torch backend computes them). fastmath is on without ``nnan``/``ninf``:
reassociation and fused multiply-adds move the last bits (the parity test's
tolerance), while NaN pixels stay well-defined and clamp inside the buffers.
float32 and float64 each get a machine-code version (compiled on first use,
then cached on disk). Blocks are shared among numba's threads, as many as its pool
is sized for the calling thread (torchhmc.threads.set_threads sizes it once).
"""

from __future__ import annotations

import logging
import math
import subprocess
import sys
import weakref
from typing import Any

import numpy as np
import torch

from torchhmc.cues.counts import SampleCounts, SampleScene
from torchhmc.cues.edges import outline_fractions
from torchhmc.cues.masks import MaskLookup

try:
    import numba
except ImportError:  # the torch backend serves
    numba = None

log = logging.getLogger("torchhmc")

#: Fast-math flags: reassociation, contraction, reciprocals, no signed zeros; not
#: ``nnan``/``ninf``, under which a NaN pixel's clamps could be optimised away.
FASTMATH = {"nsz", "arcp", "contract", "afn", "reassoc"}


def _jit(**options: Any) -> Any:
    """numba.njit(cache=True, fastmath, error_model="numpy", **options) where numba is
    installed (numpy's error model: a division by 0 gives inf instead of a branch per
    division); else the plain function (never run: the registry offers this backend
    only with numba)."""

    def wrap(fn: Any) -> Any:
        if numba is None:
            return fn
        return numba.njit(cache=True, fastmath=FASTMATH, error_model="numpy", **options)(fn)

    return wrap


GROUP = 4  # points per culling group of hidden part removal (a tighter box)
LANES = 64  # poses per block: the SIMD lanes (a vector loop runs 8 or 16 wide, 4 interleaved)

# Rows of a camera's cone table (S, CONE_ROWS * LANES), a cone's rows one after the
# other (constant strides the compiler sees: its lane loops need no overlap checks):
# geometry.ConeImages' terms,
# then each cone's box in the image (with its radius and end discs) and nearest
# surface for the culling, whether it can hide anything
# (both ends in front of the camera), the end's projected radius and depth as
# project_axes gives them (the outline's validity and offsets,
# cues.edges.outline_points), the axis' length and unit normal in the image, and
# whether the cone has outlines (1) or not (0).
AX, AY, WX, WY, INV_LEN_SQ, RHO_A, DRHO, CAP_A, CAP_B, ZA, DZ = range(11)
X0, X1, Y0, Y1, NEAR, OCCLUDES, RHO_B, ZB, LENGTH, NX, NY, OUTLINED = range(11, 23)
CONE_ROWS = 23
# Rows of a segment's point table in a camera (POINT_ROWS, K, LANES): pixels, front-surface
# depth, the point's own depth (in front of the camera: > 0) and the image area
# it stands for.
QX, QY, FRONT, DEPTH, AREA = range(5)
POINT_ROWS = 5
# Rows of the typed constants (the poses' float type: float32 arithmetic stays float32)
ZERO, HALF, ONE, TWO, PAD, TINY, EPS, NEAR_Z, DEGENERATE, INV_POINTS = range(10)
CONSTANTS = 10


@_jit(inline="always")
def _project(
    R: np.ndarray,
    t: np.ndarray,
    K: np.ndarray,
    dist: np.ndarray,
    c: int,
    px: np.ndarray,
    py: np.ndarray,
    pz: np.ndarray,
    const: np.ndarray,
    u: np.ndarray,
    v: np.ndarray,
    z: np.ndarray,
) -> None:
    """Rig.project of world points (LANES,) each, metres, into camera c: writes pixels
    u, v and depth z (LANES,)."""
    one, two, near = const[ONE], const[TWO], const[NEAR_Z]
    r00, r01, r02, t0 = R[c, 0, 0], R[c, 0, 1], R[c, 0, 2], t[c, 0]
    r10, r11, r12, t1 = R[c, 1, 0], R[c, 1, 1], R[c, 1, 2], t[c, 1]
    r20, r21, r22, t2 = R[c, 2, 0], R[c, 2, 1], R[c, 2, 2], t[c, 2]
    k1, k2, p1, p2, k3 = dist[c, 0], dist[c, 1], dist[c, 2], dist[c, 3], dist[c, 4]
    fx, skew, cx, fy, cy = K[c, 0, 0], K[c, 0, 1], K[c, 0, 2], K[c, 1, 1], K[c, 1, 2]
    for lane in range(px.shape[0]):
        xw, yw, zw = px[lane], py[lane], pz[lane]
        xc = r00 * xw + r01 * yw + r02 * zw + t0
        yc = r10 * xw + r11 * yw + r12 * zw + t1
        zc = r20 * xw + r21 * yw + r22 * zw + t2
        inv = one / max(zc, near)
        x, y = xc * inv, yc * inv
        r2 = x * x + y * y
        radial = one + r2 * (k1 + r2 * (k2 + r2 * k3))
        xy = x * y
        xd = x * radial + two * p1 * xy + p2 * (r2 + two * x * x)
        yd = y * radial + p1 * (r2 + two * y * y) + two * p2 * xy
        u[lane] = fx * xd + skew * yd + cx
        v[lane] = fy * yd + cy
        z[lane] = zc


@_jit(inline="always")
def _local_rotation(
    s: int,
    poses: np.ndarray,
    rot_dofs: np.ndarray,
    rot_axes: np.ndarray,
    const: np.ndarray,
    local: np.ndarray,
    sines: np.ndarray,
    cosines: np.ndarray,
) -> None:
    """Segment s's rotation in its parent's frame for a block of poses (D, LANES): the
    product of its DOFs' axis rotations, written to local (9 LANES,) (row-major 3 x 3,
    each entry's lanes together); sines and cosines (LANES,) scratch. Products in
    model._axis_rotations' order."""
    zero, one = const[ZERO], const[ONE]
    for a in range(3):
        for b in range(3):
            value = one if a == b else zero
            for lane in range(LANES):
                local[(3 * a + b) * LANES + lane] = value
    for k in range(rot_dofs.shape[1]):
        dof = rot_dofs[s, k]
        if dof < 0:
            continue  # an empty slot: the identity (multiplying by it changes no bit)
        for lane in range(LANES):  # libm calls: no SIMD sine here, kept apart
            sines[lane] = math.sin(poses[dof, lane])
            cosines[lane] = math.cos(poses[dof, lane])
        x, y, z = rot_axes[s, k, 0], rot_axes[s, k, 1], rot_axes[s, k, 2]
        xx, yy, zz, xy, xz, yz = x * x, y * y, z * z, x * y, x * z, y * z
        for lane in range(LANES):
            # Rodrigues: I + sin [a]x + (1 - cos) [a]x^2, as model._axis_rotations
            sin, one_c = sines[lane], one - cosines[lane]
            s00, s01, s02 = one - one_c * (yy + zz), -sin * z + one_c * xy, sin * y + one_c * xz
            s10, s11, s12 = sin * z + one_c * xy, one - one_c * (xx + zz), -sin * x + one_c * yz
            s20, s21, s22 = -sin * y + one_c * xz, sin * x + one_c * yz, one - one_c * (xx + yy)
            for a in range(3):  # local = local @ step, row by row
                l0, l1, l2 = (
                    local[(3 * a) * LANES + lane],
                    local[(3 * a + 1) * LANES + lane],
                    local[(3 * a + 2) * LANES + lane],
                )
                local[(3 * a) * LANES + lane] = l0 * s00 + l1 * s10 + l2 * s20
                local[(3 * a + 1) * LANES + lane] = l0 * s01 + l1 * s11 + l2 * s21
                local[(3 * a + 2) * LANES + lane] = l0 * s02 + l1 * s12 + l2 * s22


@_jit(inline="always")
def _frames(
    poses: np.ndarray,
    order: np.ndarray,
    parents: np.ndarray,
    offsets: np.ndarray,
    rot_dofs: np.ndarray,
    rot_axes: np.ndarray,
    trans_dofs: np.ndarray,
    const: np.ndarray,
    rotations: np.ndarray,
    origins: np.ndarray,
    local: np.ndarray,
    sines: np.ndarray,
    cosines: np.ndarray,
) -> None:
    """BodyModel.forward for a block of poses (D, LANES): writes rotations
    (S, 9 LANES) (row-major 3 x 3, each entry's lanes together) and origins
    (S, 3 LANES); local (9 LANES,), sines and cosines (LANES,) scratch
    (:func:`_local_rotation`). Flat rows: constant strides the compiler sees."""
    zero = const[ZERO]
    for s in order:
        _local_rotation(s, poses, rot_dofs, rot_axes, const, local, sines, cosines)
        p = parents[s]
        d0, d1, d2 = trans_dofs[s, 0], trans_dofs[s, 1], trans_dofs[s, 2]
        for lane in range(LANES):
            o0 = offsets[s, 0] + (poses[d0, lane] if d0 >= 0 else zero)
            o1 = offsets[s, 1] + (poses[d1, lane] if d1 >= 0 else zero)
            o2 = offsets[s, 2] + (poses[d2, lane] if d2 >= 0 else zero)
            if p < 0:
                for a in range(3):
                    for b in range(3):
                        rotations[s, (3 * a + b) * LANES + lane] = local[(3 * a + b) * LANES + lane]
                (
                    origins[s, 0 * LANES + lane],
                    origins[s, 1 * LANES + lane],
                    origins[s, 2 * LANES + lane],
                ) = o0, o1, o2
                continue
            for a in range(3):
                q0, q1, q2 = (
                    rotations[p, (3 * a) * LANES + lane],
                    rotations[p, (3 * a + 1) * LANES + lane],
                    rotations[p, (3 * a + 2) * LANES + lane],
                )
                for b in range(3):
                    rotations[s, (3 * a + b) * LANES + lane] = (
                        q0 * local[(3 * 0 + b) * LANES + lane]
                        + q1 * local[(3 * 1 + b) * LANES + lane]
                        + q2 * local[(3 * 2 + b) * LANES + lane]
                    )
                origins[s, a * LANES + lane] = origins[p, a * LANES + lane] + (
                    q0 * o0 + q1 * o1 + q2 * o2
                )


@_jit(inline="always")
def _cone_table(
    c: int,
    starts: np.ndarray,
    ends: np.ndarray,
    R: np.ndarray,
    t: np.ndarray,
    K: np.ndarray,
    dist: np.ndarray,
    centres: np.ndarray,
    radii: np.ndarray,
    const: np.ndarray,
    ends_pixels: np.ndarray,
    cones: np.ndarray,
) -> None:
    """geometry.project_axes and cone_images in camera c for cones from starts to
    ends (S, 3, LANES), metres, of radii (2, S) (start, growth to the end), metres:
    fills cones (S, CONE_ROWS * LANES). ends_pixels (6, LANES) scratch: the ends'
    projections stand apart from the table, so the loop that reads them vectorises."""
    zero, half, one, tiny, near = const[ZERO], const[HALF], const[ONE], const[TINY], const[NEAR_Z]
    degenerate = const[DEGENERATE]
    focal = half * (K[c, 0, 0] + K[c, 1, 1])
    gx, gy, gz = centres[c, 0], centres[c, 1], centres[c, 2]
    for j in range(starts.shape[0]):
        _project(R, t, K, dist, c, starts[j, 0], starts[j, 1], starts[j, 2], const,
                 ends_pixels[0], ends_pixels[1], ends_pixels[2])  # fmt: skip
        _project(R, t, K, dist, c, ends[j, 0], ends[j, 1], ends[j, 2], const,
                 ends_pixels[3], ends_pixels[4], ends_pixels[5])  # fmt: skip
        r_a, dr = radii[0, j], radii[1, j]
        for lane in range(LANES):
            u0, v0, z0 = ends_pixels[0, lane], ends_pixels[1, lane], ends_pixels[2, lane]
            u1, v1, z1 = ends_pixels[3, lane], ends_pixels[4, lane], ends_pixels[5, lane]
            rp0 = focal * r_a / max(z0, near)
            rp1 = focal * (r_a + dr) / max(z1, near)
            s0, s1, s2 = starts[j, 0, lane], starts[j, 1, lane], starts[j, 2, lane]
            e0, e1, e2 = ends[j, 0, lane] - s0, ends[j, 1, lane] - s1, ends[j, 2, lane] - s2
            length = math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
            g0 = half * (s0 + ends[j, 0, lane]) - gx
            g1 = half * (s1 + ends[j, 1, lane]) - gy
            g2 = half * (s2 + ends[j, 2, lane]) - gz
            ray = math.sqrt(g0 * g0 + g1 * g1 + g2 * g2)
            cos_view = abs((e0 / length) * g0 + (e1 / length) * g1 + (e2 / length) * g2) / ray
            wx, wy = u1 - u0, v1 - v0
            cones[j, AX * LANES + lane], cones[j, AY * LANES + lane] = u0, v0
            cones[j, WX * LANES + lane], cones[j, WY * LANES + lane] = wx, wy
            cones[j, ZA * LANES + lane], cones[j, ZB * LANES + lane] = z0, z1
            length_sq = wx * wx + wy * wy
            cones[j, INV_LEN_SQ * LANES + lane] = one / max(length_sq, degenerate)
            cones[j, RHO_A * LANES + lane], cones[j, DRHO * LANES + lane] = rp0, rp1 - rp0
            cap_a, cap_b = rp0 * cos_view, rp1 * cos_view
            cones[j, CAP_A * LANES + lane], cones[j, CAP_B * LANES + lane] = cap_a, cap_b
            cones[j, DZ * LANES + lane] = z1 - z0
            # the culling's terms, as geometry.hidden_by_others_culled
            reach = max(max(rp0, rp1), max(cap_a, cap_b))
            bx, by = u0 + wx, v0 + wy
            cones[j, X0 * LANES + lane], cones[j, X1 * LANES + lane] = (
                min(u0, bx) - reach,
                max(u0, bx) + reach,
            )
            cones[j, Y0 * LANES + lane], cones[j, Y1 * LANES + lane] = (
                min(v0, by) - reach,
                max(v0, by) + reach,
            )
            cones[j, NEAR * LANES + lane] = min(z0, z1) - max(r_a, r_a + dr)
            cones[j, OCCLUDES * LANES + lane] = one if (z0 > zero) & (z1 > zero) else zero
            cones[j, RHO_B * LANES + lane] = rp1
            # the axis' length and normal in the image: (w_y, -w_x) / |w|, the side that
            # world placement's cross(axis, ray) lands on; (1, 0) for an axis seen end-on
            image_length = math.sqrt(length_sq)
            inv = one / max(image_length, tiny)
            long_enough = image_length > degenerate
            cones[j, LENGTH * LANES + lane] = image_length
            cones[j, NX * LANES + lane] = wy * inv if long_enough else one
            cones[j, NY * LANES + lane] = -wx * inv if long_enough else zero
            # outlines: both ends in front of the camera, longer than wide in the image
            outlined = (min(z0, z1) > zero) & (image_length > max(rp0, rp1))
            cones[j, OUTLINED * LANES + lane] = one if outlined else zero


@_jit(inline="always")
def _place_in_image(
    j: int,
    cones: np.ndarray,
    along: np.ndarray,
    across: np.ndarray,
    root: np.ndarray,
    radii: np.ndarray,
    const: np.ndarray,
    points: np.ndarray,
) -> None:
    """geometry._image_samples and dual.sample_areas: the pattern (along, across, and
    root = sqrt(1 - across^2), each (K,)) on cone j of the table, from its projected
    axis; fills points (POINT_ROWS, K, LANES)."""
    two = const[TWO]
    inv_points = const[INV_POINTS]
    r_a, dr = radii[0, j], radii[1, j]
    for k in range(along.shape[0]):
        f, s, r = along[k], across[k], root[k]
        for lane in range(LANES):
            rho = cones[j, RHO_A * LANES + lane] + f * cones[j, DRHO * LANES + lane]
            offset = s * rho
            points[QX, k, lane] = (
                cones[j, AX * LANES + lane]
                + f * cones[j, WX * LANES + lane]
                + offset * cones[j, NX * LANES + lane]
            )
            points[QY, k, lane] = (
                cones[j, AY * LANES + lane]
                + f * cones[j, WY * LANES + lane]
                + offset * cones[j, NY * LANES + lane]
            )
            z = cones[j, ZA * LANES + lane] + f * cones[j, DZ * LANES + lane]
            points[FRONT, k, lane] = z - (r_a + f * dr) * r
            points[DEPTH, k, lane] = z
            points[AREA, k, lane] = cones[j, LENGTH * LANES + lane] * two * rho * inv_points


@_jit(inline="always")
def _place_in_world(
    j: int,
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
    radii: np.ndarray,
    const: np.ndarray,
    world: np.ndarray,
    points: np.ndarray,
) -> None:
    """geometry.silhouette_points and _sample_projection: the pattern spread across each
    cone j in 3D, perpendicular to the axis and the ray to camera c, every point
    projected; fills points (POINT_ROWS, K, LANES) as :func:`_place_in_image`;
    world (6, LANES) scratch."""
    half, two, tiny, degenerate = const[HALF], const[TWO], const[TINY], const[DEGENERATE]
    inv_points = const[INV_POINTS]
    gx, gy, gz = centres[c, 0], centres[c, 1], centres[c, 2]
    lanes = starts.shape[2]
    r_a, dr = radii[0, j], radii[1, j]
    for lane in range(lanes):  # the unit perpendicular h, in world[3:6]
        s0, s1, s2 = starts[j, 0, lane], starts[j, 1, lane], starts[j, 2, lane]
        e0, e1, e2 = ends[j, 0, lane] - s0, ends[j, 1, lane] - s1, ends[j, 2, lane] - s2
        g0 = half * (s0 + ends[j, 0, lane]) - gx
        g1 = half * (s1 + ends[j, 1, lane]) - gy
        g2 = half * (s2 + ends[j, 2, lane]) - gz
        h0, h1, h2 = e1 * g2 - e2 * g1, e2 * g0 - e0 * g2, e0 * g1 - e1 * g0
        norm = math.sqrt(h0 * h0 + h1 * h1 + h2 * h2)
        if not norm > degenerate:  # the axis points at the camera: any perpendicular
            h0, h1, h2 = e1 - e2, e2 - e0, e0 - e1
            norm = math.sqrt(h0 * h0 + h1 * h1 + h2 * h2)
        inv = const[ONE] / max(norm, tiny)
        world[3, lane], world[4, lane], world[5, lane] = h0 * inv, h1 * inv, h2 * inv
    for k in range(along.shape[0]):
        f, s = along[k], across[k]
        for lane in range(lanes):
            r = r_a + f * dr
            offset = s * r
            for a in range(3):
                start = starts[j, a, lane]
                world[a, lane] = (
                    start + f * (ends[j, a, lane] - start) + offset * world[3 + a, lane]
                )
        _project(R, t, K, dist, c, world[0], world[1], world[2], const,
                 points[QX, k], points[QY, k], points[DEPTH, k])  # fmt: skip
        for lane in range(lanes):
            r = r_a + f * dr
            points[FRONT, k, lane] = points[DEPTH, k, lane] - r * root[k]
            rho = cones[j, RHO_A * LANES + lane] + f * cones[j, DRHO * LANES + lane]
            points[AREA, k, lane] = cones[j, LENGTH * LANES + lane] * two * rho * inv_points


@_jit(inline="always")
def _hide(
    j: int,
    cones: np.ndarray,
    points: np.ndarray,
    radii: np.ndarray,
    margin: float,
    const: np.ndarray,
    boxes: np.ndarray,
    test: np.ndarray,
    hidden: np.ndarray,
) -> None:
    """geometry.hidden_by_others_culled for segment j, whose points (POINT_ROWS, K,
    LANES) are placed: hidden (K, LANES) 1 where another cone's front surface is more
    than ``margin`` metres nearer over the point, else 0.

    The culling is exact (it skips only tests that cannot cover): a (segment,
    occluder) pair is tested in the lanes where the box of the segment's points
    meets the occluder's (its image lies inside) and the occluder's nearest surface
    is nearer than the segment's farthest point; then the same for each group of
    :data:`GROUP` points, whose boxes are tighter; a test no lane needs is skipped
    for the block; the rest point by point, lanes as masks. boxes (groups + 1, 5,
    LANES) (x0, x1, y0, y1, farthest front: each group's, the whole segment's last)
    and test (LANES,) scratch."""
    S, (n_points, lanes) = cones.shape[0], hidden.shape
    groups = boxes.shape[0] - 1
    for g in range(groups):  # the groups' boxes, then their union
        k0 = g * GROUP
        for lane in range(lanes):
            boxes[g, 0, lane] = boxes[g, 1, lane] = points[QX, k0, lane]
            boxes[g, 2, lane] = boxes[g, 3, lane] = points[QY, k0, lane]
            boxes[g, 4, lane] = points[FRONT, k0, lane]
        for k in range(k0 + 1, min(k0 + GROUP, n_points)):
            for lane in range(lanes):
                qx, qy = points[QX, k, lane], points[QY, k, lane]
                boxes[g, 0, lane] = min(boxes[g, 0, lane], qx)
                boxes[g, 1, lane] = max(boxes[g, 1, lane], qx)
                boxes[g, 2, lane] = min(boxes[g, 2, lane], qy)
                boxes[g, 3, lane] = max(boxes[g, 3, lane], qy)
                boxes[g, 4, lane] = max(boxes[g, 4, lane], points[FRONT, k, lane])
    boxes[groups] = boxes[0]
    for g in range(1, groups):
        for lane in range(lanes):
            for side in range(0, 4, 2):
                boxes[groups, side, lane] = min(boxes[groups, side, lane], boxes[g, side, lane])
            for side in range(1, 5, 2):
                boxes[groups, side, lane] = max(boxes[groups, side, lane], boxes[g, side, lane])
            boxes[groups, 4, lane] = max(boxes[groups, 4, lane], boxes[g, 4, lane])
    for o in range(S):
        if o == j or not _culled_test(cones, o, boxes[groups], margin, const, test):
            continue
        for g in range(groups):
            if not _culled_test(cones, o, boxes[g], margin, const, test):
                continue
            k0 = g * GROUP
            _cover(cones, points, radii, margin, const, test, hidden, o, k0,
                   min(k0 + GROUP, n_points))  # fmt: skip


@_jit(inline="always")
def _culled_test(
    cones: np.ndarray,
    o: int,
    box: np.ndarray,
    margin: float,
    const: np.ndarray,
    test: np.ndarray,
) -> bool:
    """test (LANES,) 1 where occluder o can cover a point of box (5, LANES) (it can
    hide, its image box meets the points' box, its nearest surface is nearer than the
    farthest point by the margin), else 0; whether any lane is 1."""
    zero, one = const[ZERO], const[ONE]
    needed = 0
    for lane in range(test.shape[0]):
        tested = (
            (cones[o, OCCLUDES * LANES + lane] != zero)
            & (box[0, lane] <= cones[o, X1 * LANES + lane])
            & (box[1, lane] >= cones[o, X0 * LANES + lane])
            & (box[2, lane] <= cones[o, Y1 * LANES + lane])
            & (box[3, lane] >= cones[o, Y0 * LANES + lane])
            & (cones[o, NEAR * LANES + lane] < box[4, lane] - margin)
        )
        test[lane] = one if tested else zero  # a 0/1 float: lanes of one width
        needed += tested
    return needed > 0


@_jit(inline="always")
def _cover(
    cones: np.ndarray,
    points: np.ndarray,
    radii: np.ndarray,
    margin: float,
    const: np.ndarray,
    test: np.ndarray,
    hidden: np.ndarray,
    o: int,
    k0: int,
    k1: int,
) -> None:
    """geometry.cover and the occluder's front surface: marks hidden (K, LANES) the
    points k0..k1 (POINT_ROWS, K, LANES) that occluder o covers nearer by the margin,
    in the lanes of test."""
    zero, half, one = const[ZERO], const[HALF], const[ONE]
    lanes = test.shape[0]
    r_a, dr = radii[0, o], radii[1, o]
    for k in range(k0, k1):
        for lane in range(lanes):
            dx = points[QX, k, lane] - cones[o, AX * LANES + lane]
            dy = points[QY, k, lane] - cones[o, AY * LANES + lane]
            wx, wy = cones[o, WX * LANES + lane], cones[o, WY * LANES + lane]
            tau_free = (dx * wx + dy * wy) * cones[o, INV_LEN_SQ * LANES + lane]
            tau = min(max(tau_free, zero), one)
            ex, ey = dx - tau * wx, dy - tau * wy
            dist_sq = ex * ex + ey * ey
            cap = (
                cones[o, CAP_A * LANES + lane]
                if tau_free < half
                else cones[o, CAP_B * LANES + lane]
            )
            inside = (tau_free >= zero) & (tau_free <= one)
            rho = (
                cones[o, RHO_A * LANES + lane] + tau * cones[o, DRHO * LANES + lane]
                if inside
                else cap
            )
            rho_sq = rho * rho
            # The occluder's front surface z(t) - r(t) sqrt(1 - d^2 / rho^2) nearer
            # than the point by the margin, squared so as to need no root and no
            # division: gap < r sqrt(...) <=> gap < 0 or gap^2 rho^2 < r^2 (rho^2 - d^2)
            gap = (
                cones[o, ZA * LANES + lane]
                + tau * cones[o, DZ * LANES + lane]
                - (points[FRONT, k, lane] - margin)
            )
            radius = r_a + tau * dr
            nearer = (gap < zero) | (gap * gap * rho_sq < radius * radius * (rho_sq - dist_sq))
            covered = (dist_sq < rho_sq) & nearer
            hidden[k, lane] = max(hidden[k, lane], test[lane] if covered else zero)


@_jit(inline="always")
def _pixel(x: float, y: float, height: int, width: int, const: np.ndarray) -> np.int32:
    """MaskLookup.read's index into one camera's padded image: floor(x + 1.5) clamped
    to the padded image; the int clamp too, so a NaN pixel never reads outside."""
    zero, pad = const[ZERO], const[PAD]
    x_max, y_max = const[ONE] * (width + 1), const[ONE] * (height + 1)
    low, right, bottom = np.int32(0), np.int32(width + 1), np.int32(height + 1)
    col = min(max(np.int32(min(max(x + pad, zero), x_max)), low), right)
    row = min(max(np.int32(min(max(y + pad, zero), y_max)), low), bottom)
    return row * np.int32(width + 2) + col


@_jit(inline="always")
def _gather(buffer: np.ndarray, index: np.ndarray, values: np.ndarray) -> None:
    """values[i] = buffer[index[i]] for the flat (n,) index, as floats: the one scalar
    loop of a read (a data-dependent address keeps the compiler from vectorising the
    loops around it, so the reads stand apart)."""
    for i in range(index.shape[0]):
        values[i] = buffer[index[i]]


@_jit(inline="always")
def _count(
    points: np.ndarray,
    hidden: np.ndarray,
    masks: np.ndarray,
    c: int,
    height: int,
    width: int,
    const: np.ndarray,
    index: np.ndarray,
    values: np.ndarray,
    seen: np.ndarray,
    hits: np.ndarray,
    area: np.ndarray,
    framed: np.ndarray,
) -> None:
    """Per lane: the visible points (POINT_ROWS, K, LANES) of a segment (in front of
    camera c, not hidden), those on its silhouette (MaskLookup.lookup) and the image
    area they stand for, added to seen, hits and area (LANES,), and the visible points
    inside the image (the pixel MaskLookup reads is not its border) added to framed,
    in the poses' float type (whole numbers stay exact far beyond a pattern's points).
    index (K, LANES) int32 and values (K, LANES) float scratch; hidden (K, LANES) 0 or 1."""
    zero, one, pad = const[ZERO], const[ONE], const[PAD]
    x_end, y_end = one * (width + 1), one * (height + 1)
    base = np.int32(c * (height + 2) * (width + 2))
    n_points, lanes = hidden.shape
    for k in range(n_points):
        for lane in range(lanes):
            index[k, lane] = base + _pixel(
                points[QX, k, lane], points[QY, k, lane], height, width, const
            )
    _gather(masks, index.reshape(-1), values.reshape(-1))
    for k in range(n_points):
        for lane in range(lanes):  # floats and selects, no branch: SIMD lanes
            visible = one - hidden[k, lane] if points[DEPTH, k, lane] > zero else zero
            on = visible if values[k, lane] != zero else zero
            # floor(x + pad) in [1, width]: the reads' own test (NaN is outside)
            x, y = points[QX, k, lane] + pad, points[QY, k, lane] + pad
            inside = (x >= one) & (x < x_end) & (y >= one) & (y < y_end)
            seen[lane] += visible
            hits[lane] += on
            framed[lane] += visible if inside else zero
            # a select, not a product: an area can overflow to inf
            area[lane] += points[AREA, k, lane] if on != zero else zero


@_jit(inline="always")
def _edge_sums(
    cones: np.ndarray,
    fractions: np.ndarray,
    edges: np.ndarray,
    c: int,
    height: int,
    width: int,
    const: np.ndarray,
    index: np.ndarray,
    values: np.ndarray,
    total: np.ndarray,
    count: np.ndarray,
) -> None:
    """cues.edges.outline_points and edge_sums in camera c, per lane: the edge map's
    values (MaskLookup.read: 0 outside the image) summed over the outline points of
    every cone with outlines (both ends in front of the camera, the projected axis
    longer than the larger projected radius), and their count; written to total and
    count (LANES,) in the poses' float type (whole numbers, exact). fractions (P,):
    the points' places along the axis (edges.outline_fractions). index (S, 2 P,
    LANES) int32 and values (S, 2 P, LANES) float scratch."""
    zero, one, eps = const[ZERO], const[ONE], const[EPS]
    base = np.int32(c * (height + 2) * (width + 2))
    n_fractions, lanes = fractions.shape[0], LANES
    for j in range(cones.shape[0]):
        for k in range(n_fractions):
            f = fractions[k]
            for lane in range(lanes):
                inv = one / max(cones[j, LENGTH * LANES + lane], eps)
                wx, wy = cones[j, WX * LANES + lane], cones[j, WY * LANES + lane]
                cx, cy = cones[j, AX * LANES + lane] + f * wx, cones[j, AY * LANES + lane] + f * wy
                r = (one - f) * cones[j, RHO_A * LANES + lane] + f * cones[j, RHO_B * LANES + lane]
                ox, oy = -wy * inv * r, wx * inv * r
                # the normal's side, then the other
                index[j, k, lane] = base + _pixel(cx + ox, cy + oy, height, width, const)
                index[j, n_fractions + k, lane] = base + _pixel(
                    cx - ox, cy - oy, height, width, const
                )
    _gather(edges, index.reshape(-1), values.reshape(-1))
    points = one * (2 * n_fractions)
    for lane in range(lanes):
        total[lane], count[lane] = zero, zero
    for j in range(cones.shape[0]):
        for k in range(2 * n_fractions):
            for lane in range(lanes):
                total[lane] += (
                    values[j, k, lane] if cones[j, OUTLINED * LANES + lane] != zero else zero
                )
        for lane in range(lanes):
            count[lane] += points if cones[j, OUTLINED * LANES + lane] != zero else zero


@_jit(inline="always")
def _constants(poses: np.ndarray, n_points: int) -> np.ndarray:
    """The typed constants (CONSTANTS,) in the poses' float type (float32 arithmetic
    stays float32); INV_POINTS: each of a cone's ``n_points`` stands for 1/K of it."""
    const = np.empty(CONSTANTS, poses.dtype)
    const[ZERO], const[HALF], const[ONE], const[TWO], const[PAD] = 0.0, 0.5, 1.0, 2.0, 1.5
    const[TINY], const[EPS], const[NEAR_Z], const[DEGENERATE] = 1e-12, 1e-6, 1e-6, 1e-9
    const[INV_POINTS] = 1.0 / n_points
    return const


@_jit(inline="always")
def _pattern_rows(
    pattern: np.ndarray, const: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The pattern (K, 2) as along, across and root = sqrt(1 - across^2), each (K,):
    the front surface sits r root nearer than the axis."""
    along, across = pattern[:, 0].copy(), pattern[:, 1].copy()
    root = np.empty(pattern.shape[0], const.dtype)
    for k in range(pattern.shape[0]):
        root[k] = math.sqrt(max(const[ONE] - across[k] * across[k], const[ZERO]))
    return along, across, root


@_jit(inline="always")
def _scored_radii(
    radius_start: np.ndarray, radius_end: np.ndarray, segments: np.ndarray, const: np.ndarray
) -> np.ndarray:
    """Each scored cone's radius at its start and its growth to the end, (2, S'), metres."""
    radii = np.empty((2, segments.shape[0]), const.dtype)
    for j in range(segments.shape[0]):
        radii[0, j] = radius_start[segments[j]]
        radii[1, j] = radius_end[segments[j]] - radius_start[segments[j]]
    return radii


@_jit(inline="always")
def _block_frames(
    poses: np.ndarray,
    first: int,
    used: int,
    order: np.ndarray,
    parents: np.ndarray,
    offsets: np.ndarray,
    rot_dofs: np.ndarray,
    rot_axes: np.ndarray,
    trans_dofs: np.ndarray,
    const: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`_frames` of the block of ``used`` poses from column ``first`` of poses
    (D, N) (a short last block repeats its last pose in the other lanes): rotations
    (S, 9 LANES) and origins (S, 3 LANES)."""
    dtype = poses.dtype
    lane_poses = np.empty((poses.shape[0], LANES), dtype)
    for d in range(poses.shape[0]):
        for lane in range(LANES):
            lane_poses[d, lane] = poses[d, first + min(lane, used - 1)]
    rotations = np.empty((rot_dofs.shape[0], 9 * LANES), dtype)
    origins = np.empty((rot_dofs.shape[0], 3 * LANES), dtype)
    local = np.empty(9 * LANES, dtype)
    sines, cosines = np.empty(LANES, dtype), np.empty(LANES, dtype)
    _frames(lane_poses, order, parents, offsets, rot_dofs, rot_axes, trans_dofs, const,
            rotations, origins, local, sines, cosines)  # fmt: skip
    return rotations, origins


@_jit(inline="always")
def _rotated(
    rotations: np.ndarray, s: int, a: int, lane: int, x: float, y: float, z: float
) -> float:
    """World axis a of the vector (x, y, z) in segment s's frame, for one lane of the
    block's rotations (S, 9 LANES): row a of the rotation times the vector."""
    return (
        rotations[s, (3 * a) * LANES + lane] * x
        + rotations[s, (3 * a + 1) * LANES + lane] * y
        + rotations[s, (3 * a + 2) * LANES + lane] * z
    )


@_jit(inline="always")
def _cone_ends(
    rotations: np.ndarray,
    origins: np.ndarray,
    segments: np.ndarray,
    cone_axes: np.ndarray,
    cone_lengths: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """BodyModel.cone_endpoints of the scored segments (S',) from the block's frames:
    starts and ends (S', 3, LANES), metres."""
    S = segments.shape[0]
    starts = np.empty((S, 3, LANES), rotations.dtype)
    ends = np.empty((S, 3, LANES), rotations.dtype)
    for j in range(S):
        s = segments[j]
        for a in range(3):
            for lane in range(LANES):
                direction = _rotated(
                    rotations, s, a, lane, cone_axes[s, 0], cone_axes[s, 1], cone_axes[s, 2]
                )
                starts[j, a, lane] = origins[s, a * LANES + lane]
                ends[j, a, lane] = origins[s, a * LANES + lane] + direction * cone_lengths[s]
    return starts, ends


@_jit(inline="always")
def _skin_points(
    first: int,
    used: int,
    rotations: np.ndarray,
    origins: np.ndarray,
    skin_segments: np.ndarray,
    skin_local: np.ndarray,
    R: np.ndarray,
    t: np.ndarray,
    K: np.ndarray,
    dist: np.ndarray,
    const: np.ndarray,
    skin_pixels: np.ndarray,
    skin_depth: np.ndarray,
) -> None:
    """The skin points (P',) of segments skin_segments at skin_local (P', 3), placed as
    BodyModel.forward from the block's frames and projected into every camera: writes
    the block's rows of skin_pixels (N, C, P', 2) and skin_depth (N, C, P')."""
    dtype = rotations.dtype
    skin_world = np.empty((3, LANES), dtype)
    skin_u, skin_v, skin_z = np.empty(LANES, dtype), np.empty(LANES, dtype), np.empty(LANES, dtype)
    for i in range(skin_segments.shape[0]):
        s, lx, ly, lz = skin_segments[i], skin_local[i, 0], skin_local[i, 1], skin_local[i, 2]
        for a in range(3):
            for lane in range(LANES):
                skin_world[a, lane] = origins[s, a * LANES + lane] + _rotated(
                    rotations, s, a, lane, lx, ly, lz
                )
        for c in range(R.shape[0]):
            _project(R, t, K, dist, c, skin_world[0], skin_world[1], skin_world[2], const,
                     skin_u, skin_v, skin_z)  # fmt: skip
            for lane in range(used):
                skin_pixels[first + lane, c, i, 0] = skin_u[lane]
                skin_pixels[first + lane, c, i, 1] = skin_v[lane]
                skin_depth[first + lane, c, i] = skin_z[lane]


@_jit(inline="always")
def _camera_scratch(S: int, n_points: int, n_fractions: int, const: np.ndarray) -> tuple:
    """A block's scratch for :func:`_camera_counts`, reused from camera to camera: the
    cone table, one segment's points, hidden flags, world points, culling boxes and
    test, the sums (seen, hits, area, edge total, edge count, framed; in the float type too:
    one lane width through every loop), the ends' pixels, and the reads' indices and
    values (sample points, then outline points)."""
    dtype = const.dtype
    return (
        np.empty((S, CONE_ROWS * LANES), dtype),
        np.empty((POINT_ROWS, n_points, LANES), dtype),
        np.empty((n_points, LANES), dtype),
        np.empty((6, LANES), dtype),
        np.empty(((n_points + GROUP - 1) // GROUP + 1, 5, LANES), dtype),
        np.empty(LANES, dtype),
        np.empty((6, LANES), dtype),
        np.empty((6, LANES), dtype),
        np.empty((n_points, LANES), np.int32),
        np.empty((n_points, LANES), dtype),
        np.empty((S, 2 * n_fractions, LANES), np.int32),
        np.empty((S, 2 * n_fractions, LANES), dtype),
    )


@_jit(inline="always")
def _camera_counts(
    c: int,
    first: int,
    used: int,
    starts: np.ndarray,
    ends: np.ndarray,
    R: np.ndarray,
    t: np.ndarray,
    K: np.ndarray,
    dist: np.ndarray,
    centres: np.ndarray,
    radii: np.ndarray,
    along: np.ndarray,
    across: np.ndarray,
    root: np.ndarray,
    const: np.ndarray,
    masks: np.ndarray,
    height: int,
    width: int,
    margin: float,
    flags: tuple[bool, bool, bool, bool],
    edges: np.ndarray,
    edge_height: int,
    edge_width: int,
    fractions: np.ndarray,
    scratch: tuple,
    outputs: tuple,
) -> None:
    """Camera c's counts for the block of ``used`` poses from ``first``, cones from
    starts to ends (S', 3, LANES): the cone table, each segment's points placed (in the
    image or the world), hidden and counted, the outlines' edge sums; written to the
    block's rows of outputs (seen, hits, covered, edge_strength, edge_count, framed: (N, C)).
    flags: (hidden_parts, world_placement, interior_reads, edge_reads);
    scratch: :func:`_camera_scratch`'s."""
    hidden_parts, world_placement, interior_reads, edge_reads = flags
    cones, points, hidden, world, boxes, test = scratch[:6]
    sums, ends_pixels, point_index, point_values, edge_index, edge_values = scratch[6:]
    seen, hits, covered, edge_strength, edge_count, framed = outputs
    S = starts.shape[0]
    sums[:, :] = const[ZERO]
    if interior_reads or edge_reads:
        _cone_table(c, starts, ends, R, t, K, dist, centres, radii, const, ends_pixels, cones)
    for j in range(S * interior_reads):  # a segment at a time: its points stay in L1
        if world_placement:
            _place_in_world(j, c, starts, ends, R, t, K, dist, centres, cones, along,
                            across, root, radii, const, world, points)  # fmt: skip
        else:
            _place_in_image(j, cones, along, across, root, radii, const, points)
        hidden[:, :] = const[ZERO]
        if hidden_parts and S > 1:
            _hide(j, cones, points, radii, margin, const, boxes, test, hidden)
        _count(points, hidden, masks, c, height, width, const, point_index, point_values,
               sums[0], sums[1], sums[2], sums[5])  # fmt: skip
    if edge_reads:
        _edge_sums(cones, fractions, edges, c, edge_height, edge_width, const,
                   edge_index, edge_values, sums[3], sums[4])  # fmt: skip
    for lane in range(used):
        n = first + lane
        seen[n, c], hits[n, c] = np.int32(sums[0, lane]), np.int32(sums[1, lane])
        covered[n, c] = sums[2, lane]
        # the integer sum divided once, as cues.edges.edge_sums
        edge_strength[n, c] = np.float64(sums[3, lane]) / 255.0
        edge_count[n, c] = np.int32(sums[4, lane])
        framed[n, c] = np.int32(sums[5, lane])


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
    interior_reads: bool,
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
    framed: np.ndarray,
) -> None:
    """Every pose's counts per camera.

    poses (D, N) (a pose per column: the lanes' axis last); the BodyModel's
    tables (order: segments parents first); segments (S',) the scored segments;
    skin_segments (P',), skin_local (P', 3) the skin points; the Rig's R, t, K,
    dist and centres (C, ...); pattern (K, 2); masks the MaskLookup buffer of
    (C, height + 2, width + 2); margin in the poses' dtype. interior_reads: place
    and count the sample points (else seen, hits, covered are 0). edge_reads: read
    edges, the edge maps' MaskLookup buffer of (C, edge_height + 2, edge_width +
    2), under the outline points at fractions (P,) of each axis. Writes seen,
    hits (N, C) int32, covered (N, C) float64, skin_pixels (N, C, P', 2),
    skin_depth (N, C, P'), edge_strength (N, C) float64, edge_count (N, C)
    int32 and framed (N, C) int32. A block of LANES poses at a time, shared among numba's threads.
    """
    n_poses, S = poses.shape[1], segments.shape[0]
    const = _constants(poses, pattern.shape[0])
    along, across, root = _pattern_rows(pattern, const)
    radii = _scored_radii(radius_start, radius_end, segments, const)
    flags = (hidden_parts, world_placement, interior_reads, edge_reads)
    outputs = (seen, hits, covered, edge_strength, edge_count, framed)
    for block in numba.prange((n_poses + LANES - 1) // LANES):
        first = block * LANES
        used = min(n_poses, first + LANES) - first
        rotations, origins = _block_frames(poses, first, used, order, parents, offsets,
                                           rot_dofs, rot_axes, trans_dofs, const)  # fmt: skip
        starts, ends = _cone_ends(rotations, origins, segments, cone_axes, cone_lengths)
        _skin_points(first, used, rotations, origins, skin_segments, skin_local, R, t, K, dist,
                     const, skin_pixels, skin_depth)  # fmt: skip
        scratch = _camera_scratch(S, pattern.shape[0], fractions.shape[0], const)
        for c in range(R.shape[0]):
            _camera_counts(c, first, used, starts, ends, R, t, K, dist, centres, radii, along,
                           across, root, const, masks, height, width, margin, flags, edges,
                           edge_height, edge_width, fractions, scratch, outputs)  # fmt: skip


def _array(x: torch.Tensor, dtype: torch.dtype | None = None) -> np.ndarray:
    return x.detach().to(dtype or x.dtype).contiguous().numpy()


def _buffer(layer: MaskLookup | None) -> tuple[np.ndarray, int, int]:
    """A layer's flat buffer, height and width for the loop; None: a one-byte stand-in
    (the loop reads it only where the flag that goes with it is on)."""
    if layer is None:
        return np.zeros(1, np.uint8), 0, 0
    return _array(layer.flat), layer.height, layer.width


class _Tables:
    """The loop's numpy tables of a BodyModel or Rig per float type, made on first use
    and kept while the object lives (a model's tables are its own: it is frozen), so
    a call converts only what changes from call to call (poses, scene)."""

    def __init__(self) -> None:
        self._kept: dict[int, tuple[weakref.ref, dict[torch.dtype, tuple[np.ndarray, ...]]]] = {}

    def get(self, owner: Any, dtype: torch.dtype, make: Any) -> tuple[np.ndarray, ...]:
        key = id(owner)
        entry = self._kept.get(key)
        if entry is None or entry[0]() is not owner:  # new, or an id reused after a free
            entry = (weakref.ref(owner, lambda _, key=key: self._kept.pop(key, None)), {})
            self._kept[key] = entry
        by_dtype = entry[1]
        if dtype not in by_dtype:
            by_dtype[dtype] = make(owner, dtype)
        return by_dtype[dtype]


def _model_tables(model: Any, dtype: torch.dtype) -> tuple[np.ndarray, ...]:
    return (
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
        _array(model.point_segments.cpu()),
        _array(model.point_local.cpu(), dtype),
    )


def _rig_tables(rig: Any, dtype: torch.dtype) -> tuple[np.ndarray, ...]:
    return tuple(_array(x, dtype) for x in (rig.R, rig.t, rig.K, rig.dist, rig.centres))


class NumbaBackend:
    """The contract on CPU, one compiled loop over poses (float32 or float64)."""

    name = "numba"

    def __init__(self) -> None:
        self._tables = _Tables()
        self._noted: set[torch.dtype] = set()  # the pose dtypes whose compile was looked at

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
        if dtype not in self._noted:  # once per dtype: a minute of silence otherwise
            self._noted.add(dtype)
            loaded = {str(sig[0].dtype) for sig in sample_counts_loop.signatures}
            note = compile_note(str(dtype).split(".")[-1], loaded, _cached_dtypes())
            if note:
                log.info(note)
        lead, C = poses.shape[:-1], rig.num_cameras
        # a pose per column: the loop's lanes are poses
        columns = _array(poses.reshape(-1, poses.shape[-1]).T)
        n, P = columns.shape[1], scene.skin_points.shape[0]
        seen = np.empty((n, C), np.int32)
        hits = np.empty((n, C), np.int32)
        covered = np.empty((n, C), np.float64)
        skin_pixels = np.empty((n, C, P, 2), columns.dtype)
        skin_depth = np.empty((n, C, P), columns.dtype)
        edge_strength = np.empty((n, C), np.float64)
        edge_count = np.empty((n, C), np.int32)
        framed = np.empty((n, C), np.int32)
        # the scene's named layers: the interior one under the sample points, the outline
        # one under the outline points; a layer not read is a one-byte stand-in that
        # keeps the loop's types
        interior, outline = scene.interior, scene.outline
        mask_buffer, mask_height, mask_width = _buffer(interior)
        edge_buffer, edge_height, edge_width = _buffer(outline)
        fractions = _array(outline_fractions(scene.edge_points, dtype, "cpu"))
        if n:
            *body, point_segments, point_local = self._tables.get(model, dtype, _model_tables)
            skin = scene.skin_points.cpu().numpy()
            sample_counts_loop(
                columns,
                *body,
                _array(scene.segments.to(torch.long)),
                point_segments[skin],
                point_local[skin],
                *self._tables.get(rig, dtype, _rig_tables),
                _array(scene.pattern, dtype),
                mask_buffer,
                mask_height,
                mask_width,
                columns.dtype.type(scene.margin),
                bool(scene.hidden_parts),
                scene.placement == "world",
                interior is not None,
                outline is not None,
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
                framed,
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
            back(framed),
        )


def compile_ahead(dtype: torch.dtype = torch.float32) -> None:
    """Compile the loop's machine code for poses of ``dtype`` (float32 or float64), or
    load it from numba's disk cache, by one call on a blank scene (the shipped body,
    the trinocular rig, empty layers). The first call in a process pays this: about a
    minute per dtype on one core when nothing is cached; the code is the same for
    every scene of that dtype, so ``make test`` compiles it once (:func:`main`) before
    its test workers start, rather than once in each of them."""
    from torchhmc.body.geometry import stratified_pattern
    from torchhmc.body.model import BodyModel
    from torchhmc.camera.calibration import load_rig

    if numba is None:
        return
    model = BodyModel.load("cones22", dtype=dtype)
    rig = load_rig("trinocular").to("cpu", dtype)
    width, height = rig.canvas_size
    blank = MaskLookup.from_masks(torch.zeros(rig.num_cameras, height, width, dtype=torch.uint8))
    scene = SampleScene(
        model,
        rig,
        stratified_pattern(4, 3, dtype),
        torch.arange(model.num_segments),
        torch.tensor(model.spec.skin_points, dtype=torch.long),
        {"silhouette": blank, "edges": blank},
        interior_layer="silhouette",
        outline_layer="edges",
    )
    NumbaBackend().counts(model.neutral[None], scene)


def compile_note(name: str, loaded: set[str], cached: set[str] | None) -> str | None:
    """The line said before the loop's first call for poses of dtype ``name`` when numba
    will compile it (neither ``loaded`` in this process nor ``cached`` on disk; None:
    the cache cannot be read, so nothing is said), else None."""
    if name in loaded or cached is None or name in cached:
        return None
    return (
        f"likelihood: compiling the numba kernel for {name} poses, once (about a minute on "
        "one core; numba's cache keeps it for later runs)"
    )


def _cached_dtypes() -> set[str] | None:
    """The pose dtypes ("float32", "float64") whose machine code numba's disk cache holds
    for this source (a stale index reads as empty), or None where it cannot tell
    (numba's cache layout is not the one read here)."""
    try:
        index = sample_counts_loop._cache._cache_file._load_index()
        return {str(key[0][0].dtype) for key in index}  # key[0]: the argument types
    except Exception:  # numba's internals: a reading that fails tells nothing
        return None


def main(names: list[str]) -> int:
    """``python -m torchhmc.cues.counts_numba [float32] [float64]``: compile each dtype's
    version (default float32), each in a process of its own at the same time; then any
    version a concurrent write of numba's cache index lost is compiled here. Nothing is
    compiled where the cache already holds every version asked for this source."""
    names = names or ["float32"]
    dtypes = [getattr(torch, name, None) for name in names]
    if any(d not in (torch.float32, torch.float64) for d in dtypes):
        print(f"counts_numba: got {names}, expected float32 and/or float64", file=sys.stderr)
        return 2
    if numba is None:
        return 0
    cached = _cached_dtypes()
    if cached is not None and set(names) <= cached:
        return 0
    if len(dtypes) == 1:
        compile_ahead(dtypes[0])
        return 0
    command = [sys.executable, "-m", "torchhmc.cues.counts_numba"]
    children = [subprocess.Popen([*command, name]) for name in names]
    if any(child.wait() for child in children):
        return 1
    cached = _cached_dtypes()
    for name, dtype in zip(names, dtypes, strict=True):
        if cached and name not in cached:  # none cached at all: numba cannot cache here
            compile_ahead(dtype)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
