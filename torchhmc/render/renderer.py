"""Render the synthetic person into every camera of a rig: images and ground-truth masks.

Exact and fast: the image of an ellipsoid is an ellipse, so each part is
rasterised only inside its projected bounding box (from the dual quadric,
``C* = P Q* P^T``), and each pixel there solves its ray's quadratic against
the ellipsoid for an exact front-surface depth (z-buffer occlusion between
parts) and normal (Lambert shading). Drawing happens in each camera's
undistorted canvas (see :mod:`torchhmc.render.scene`); one remap per camera
then applies the lens distortion, bilinear for the image and nearest for the
part labels, so the masks agree with the images and the projected joints of
:meth:`torchhmc.camera.rig.Rig.project` (which distorts) land on the person.

Order per camera and frame: the empty canvas, the person's soft floor
shadow, the parts, the remap, then the sensor (global gain drift, noise).
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import cv2
import numpy as np

from torchhmc.camera.rig import Rig
from torchhmc.render.person import JOINTS, Ellipsoids, PersonShape, place_parts
from torchhmc.render.scene import LIGHT, CameraPlate, Scene

__all__ = ["JOINTS", "RenderedFrame", "render_frame", "render_sequence"]

# Parts closer to a camera than this (metres, nearest surface point) are not drawn:
# their image is no longer an ellipse and such a view is useless anyway.
_NEAR = 0.05


@dataclass(frozen=True, eq=False)
class RenderedFrame:
    """One frame in every camera.

    images: (C, H, W, 3) uint8 BGR, what the cameras record (shadow, gain, noise).
    foreground: (C, H, W) bool, the person's pixels (ground truth).
    skin: (C, H, W) bool, the person's skin pixels: face and hands, never distractors.
    labels: (C, H, W) uint8, 0 for the scene, else 1 + the index of the part
    seen there in ``person.parts``.
    """

    images: np.ndarray
    foreground: np.ndarray
    skin: np.ndarray
    labels: np.ndarray


def _check(joints: np.ndarray, rig: Rig, scene: Scene) -> np.ndarray:
    joints = np.asarray(joints, dtype=np.float64)
    if joints.shape != (len(JOINTS), 3):
        raise ValueError(f"render: joints have shape {joints.shape}, expected ({len(JOINTS)}, 3)")
    if not np.isfinite(joints).all():
        raise ValueError("render: joints hold NaN or infinity, expected finite metres")
    if rig.names != scene.names or set(rig.image_sizes) != {scene.image_size}:
        raise ValueError(
            f"render: scene was made for cameras {scene.names} at {scene.image_size}, "
            f"got {rig.names} at {rig.image_sizes}"
        )
    R = rig.R.double().cpu().numpy()
    if not all(np.allclose(R[c], cam.R, atol=1e-5) for c, cam in enumerate(scene.cameras)):
        raise ValueError("render: the scene was made for another calibration of these cameras")
    return joints


Box = tuple[int, int, int, int]  # x0, y0, x1, y1: pixel columns x0..x1-1, rows y0..y1-1


def _union(a: Box | None, b: Box | None) -> Box | None:
    if a is None or b is None:
        return a if b is None else b
    return (min(a[0], b[0]), min(a[1], b[1]), max(a[2], b[2]), max(a[3], b[3]))


def _draw_shadow(
    cam: CameraPlate, joints: np.ndarray, scene: Scene, canvas: np.ndarray
) -> Box | None:
    """Darken the floor under the person in ``canvas`` (Hc, Wc, 3) uint8, in place.

    The shadow is a soft ellipse on the floor fitted to the joints' footprint
    (their spread in x, y, plus a margin), as under a light from above.
    Returns the canvas box it may have touched, or None.
    """
    k = scene.knobs
    if k.shadow_strength == 0.0:
        return None
    xy = joints[:, :2]
    centre = xy.mean(axis=0)
    values, vectors = np.linalg.eigh(np.cov(xy.T))
    semi = k.shadow_scale * (2.0 * np.sqrt(np.maximum(values, 0.0)) + 0.15)  # metres
    corners = np.array(
        [centre + vectors @ (semi * np.array([sx, sy])) for sx in (-1, 1) for sy in (-1, 1)]
    )
    world = np.concatenate([corners, np.zeros((4, 1))], axis=1)
    cam_pts = world @ cam.R.T + cam.t
    if (cam_pts[:, 2] <= _NEAR).any():
        return None
    pix = (cam_pts / cam_pts[:, 2:]) @ cam.K.T
    hc, wc = canvas.shape[:2]
    x0, y0 = np.maximum(np.floor(pix[:, :2].min(axis=0)).astype(int), 0)
    x1, y1 = np.minimum(np.ceil(pix[:, :2].max(axis=0)).astype(int) + 1, (wc, hc))
    if x1 <= x0 or y1 <= y0:
        return None
    d = cam.floor_xy[y0:y1, x0:x1] - centre.astype(np.float32)
    local = (d @ vectors.astype(np.float32)) / semi.astype(np.float32)
    rho = np.sqrt((local * local).sum(axis=-1))
    f = np.clip((1.0 - rho) / k.shadow_softness, 0.0, 1.0)
    f = np.nan_to_num(f * f * (3.0 - 2.0 * f), nan=0.0)  # NaN: no floor seen there
    roi = canvas[y0:y1, x0:x1]
    roi[:] = (roi * (1.0 - k.shadow_strength * f)[..., None]).astype(np.uint8)
    return (int(x0), int(y0), int(x1), int(y1))


def _part_boxes(
    cam: CameraPlate, parts: Ellipsoids, size: tuple[int, int]
) -> tuple[np.ndarray, np.ndarray]:
    """Each ellipsoid's canvas box (N, 4) int64 (x0, y0, x1, y1), clipped to ``size`` (wc, hc),
    from the dual conic of its image, and whether it is drawn (N,) bool: wholly in front of
    the near plane, finite, and a non-empty box."""
    wc, hc = size
    centres, axes, semi = parts
    n = len(centres)
    E = axes * semi[:, None, :]  # (N, 3, 3): columns the scaled semi-axes
    # Nearest point of each ellipsoid along the optical axis: its support function.
    depth_centre = centres @ cam.R[2] + cam.t[2]
    reach = np.linalg.norm(np.einsum("nij,i->nj", E, cam.R[2]), axis=1)
    P = cam.K @ np.concatenate([cam.R, cam.t[:, None]], axis=1)  # (3, 4) canvas projection
    Q = np.empty((n, 4, 4))
    Q[:, :3, :3] = E @ E.transpose(0, 2, 1) - centres[:, :, None] * centres[:, None, :]
    Q[:, :3, 3] = Q[:, 3, :3] = -centres
    Q[:, 3, 3] = -1.0
    C = P @ Q @ P.T  # (N, 3, 3) dual conics of the images
    with np.errstate(invalid="ignore", divide="ignore"):
        half_u = np.sqrt(C[:, 0, 2] ** 2 - C[:, 0, 0] * C[:, 2, 2]) / np.abs(C[:, 2, 2])
        half_v = np.sqrt(C[:, 1, 2] ** 2 - C[:, 1, 1] * C[:, 2, 2]) / np.abs(C[:, 2, 2])
        mid_u, mid_v = C[:, 0, 2] / C[:, 2, 2], C[:, 1, 2] / C[:, 2, 2]
        valid = (depth_centre - reach >= _NEAR) & np.isfinite(half_u + half_v + mid_u + mid_v)
    boxes = np.zeros((n, 4), np.int64)
    boxes[valid, 0] = np.maximum(np.floor(mid_u[valid] - half_u[valid]), 0)
    boxes[valid, 1] = np.maximum(np.floor(mid_v[valid] - half_v[valid]), 0)
    boxes[valid, 2] = np.minimum(np.ceil(mid_u[valid] + half_u[valid]) + 1, wc)
    boxes[valid, 3] = np.minimum(np.ceil(mid_v[valid] + half_v[valid]) + 1, hc)
    valid &= (boxes[:, 2] > boxes[:, 0]) & (boxes[:, 3] > boxes[:, 1])
    return boxes, valid


def _draw_parts(
    cam: CameraPlate,
    parts: Ellipsoids,
    colours: np.ndarray,
    ambient: float,
    canvas: np.ndarray,
    labels: np.ndarray,
) -> Box | None:
    """Z-buffer every ellipsoid into ``canvas`` (Hc, Wc, 3) uint8 and ``labels`` (Hc, Wc) uint8.

    colours: (N, 3) BGR floats. Labels get 1 + the part index where it is seen.
    Returns the canvas box holding every drawn part, or None.
    """
    hc, wc = labels.shape
    centres, axes, semi = parts
    boxes, valid = _part_boxes(cam, parts, (wc, hc))
    if not valid.any():
        return None
    union = (
        int(boxes[valid, 0].min()),
        int(boxes[valid, 1].min()),
        int(boxes[valid, 2].max()),
        int(boxes[valid, 3].max()),
    )
    # Per-pixel ray in each ellipsoid's unit-sphere frame: q = G [u, v, 1], from p.
    inv_semi = 1.0 / semi
    local = axes.transpose(0, 2, 1) * inv_semi[:, :, None]  # (N, 3, 3) world -> unit sphere
    G = (local @ (cam.R.T @ np.linalg.inv(cam.K))).astype(np.float32)  # (N, 3, 3)
    p = np.einsum("nij,nj->ni", local, cam.centre - centres)  # (N, 3)
    b_lin = np.einsum("ni,nij->nj", p, G).astype(np.float32)  # b = p . q is linear in (u, v, 1)
    c_const = ((p * p).sum(axis=1) - 1.0).astype(np.float32)
    light = (np.einsum("nij,j->ni", axes.transpose(0, 2, 1), LIGHT) * inv_semi).astype(np.float32)
    p = p.astype(np.float32)
    inv_semi = inv_semi.astype(np.float32)
    zbuf = np.full((union[3] - union[1], union[2] - union[0]), np.inf, np.float32)
    for i in np.flatnonzero(valid):
        x0, y0, x1, y1 = (int(v) for v in boxes[i])
        g = G[i]
        u = np.arange(x0, x1, dtype=np.float32)[None, :]
        v = np.arange(y0, y1, dtype=np.float32)[:, None]
        q = [g[k, 0] * u + (g[k, 1] * v + g[k, 2]) for k in range(3)]
        a = q[0] * q[0] + q[1] * q[1] + q[2] * q[2]
        bl = b_lin[i]
        b = bl[0] * u + (bl[1] * v + bl[2])
        disc = b * b - a * c_const[i]
        zb = zbuf[y0 - union[1] : y1 - union[1], x0 - union[0] : x1 - union[0]]
        s = (-b - np.sqrt(np.maximum(disc, 0.0))) / a  # depth along the optical axis, metres
        seen = (disc > 0.0) & (s < zb)
        if not seen.any():
            continue
        # Unit-sphere point -> world normal (A diag(1/semi) n, normalised), dotted with the light.
        pi, li, wi = p[i], light[i], inv_semi[i]
        n0, n1, n2 = (pi[k] + s * q[k] for k in range(3))
        dot = n0 * li[0] + n1 * li[1] + n2 * li[2]
        norm = np.sqrt((n0 * wi[0]) ** 2 + (n1 * wi[1]) ** 2 + (n2 * wi[2]) ** 2)
        shade = ambient + (1.0 - ambient) * np.clip(dot / norm, 0.0, 1.0)
        colour = (shade[..., None] * colours[i]).astype(np.uint8)
        np.copyto(zb, s, where=seen)
        np.copyto(canvas[y0:y1, x0:x1], colour, where=seen[..., None])
        np.copyto(labels[y0:y1, x0:x1], np.uint8(i + 1), where=seen)
    return union


def _image_box(cam: CameraPlate, box: Box, size: tuple[int, int]) -> Box | None:
    """The image pixels whose remap reads canvas pixels inside ``box``: its boundary,
    distorted, with a margin for bilinear's neighbours. size: (w, h)."""
    x0, y0, x1, y1 = box[0] - 2, box[1] - 2, box[2] + 2, box[3] + 2
    edge_u, edge_v = np.linspace(x0, x1, 12), np.linspace(y0, y1, 12)
    boundary = np.concatenate(
        [
            np.stack([edge_u, np.full(12, y0)], 1),
            np.stack([edge_u, np.full(12, y1)], 1),
            np.stack([np.full(12, x0), edge_v], 1),
            np.stack([np.full(12, x1), edge_v], 1),
        ]
    )
    rays = np.concatenate([boundary, np.ones((48, 1))], axis=1) @ np.linalg.inv(cam.K).T
    pix, _ = cv2.projectPoints(rays, np.zeros(3), np.zeros(3), cam.K_image, cam.dist)
    pix = pix.reshape(-1, 2)
    w, h = size
    u0, v0 = np.maximum(np.floor(pix.min(axis=0)).astype(int) - 2, 0)
    u1 = min(int(np.ceil(pix[:, 0].max())) + 3, w)
    v1 = min(int(np.ceil(pix[:, 1].max())) + 3, h)
    if u1 <= u0 or v1 <= v0:
        return None
    return (int(u0), int(v0), u1, v1)


def render_frame(
    joints: np.ndarray,
    person: PersonShape,
    rig: Rig,
    scene: Scene,
    frame_index: int,
    rng: np.random.Generator,
) -> RenderedFrame:
    """Render one frame of ``person`` at ``joints`` (18, 3), metres, world z up, in
    :data:`JOINTS` order, into every camera of ``rig`` over ``scene`` (made for this rig).

    ``frame_index`` sets the illumination drift; ``rng`` draws the sensor noise,
    so one seed gives the same frames. See :class:`RenderedFrame` for the outputs.
    """
    joints = _check(joints, rig, scene)
    parts = place_parts(person, joints)
    colours = np.array([p.colour for p in person.parts], dtype=np.float32)
    skin_lut = np.zeros(256, bool)
    skin_lut[1 + np.flatnonzero([p.skin for p in person.parts])] = True
    w, h = scene.image_size
    count = len(scene.cameras)
    images = np.empty((count, h, w, 3), np.uint8)
    labels = np.empty((count, h, w), np.uint8)
    for c, cam in enumerate(scene.cameras):
        canvas = cam.canvas.copy()
        canvas_labels = np.zeros(canvas.shape[:2], np.uint8)
        box = _draw_shadow(cam, joints, scene, canvas)
        box = _union(
            box, _draw_parts(cam, parts, colours, scene.knobs.ambient, canvas, canvas_labels)
        )
        # Outside the touched box the canvas is the empty scene, whose remap is the
        # plate: remap only the image pixels that read from inside it.
        image = cam.plate.copy()
        labels[c] = 0
        out = None if box is None else _image_box(cam, box, scene.image_size)
        if out is not None:
            rows, cols = slice(out[1], out[3]), slice(out[0], out[2])
            image[rows, cols] = cv2.remap(
                canvas, cam.map1[rows, cols], cam.map2[rows, cols], cv2.INTER_LINEAR
            )
            labels[c, rows, cols] = cv2.remap(
                canvas_labels, cam.map_nearest[rows, cols], None, cv2.INTER_NEAREST
            )
        images[c] = scene.sensor(image, c, frame_index, rng)
    return RenderedFrame(images, labels > 0, skin_lut[labels], labels)


def render_sequence(
    joints: np.ndarray,
    person: PersonShape,
    rig: Rig,
    scene: Scene,
    seed: int = 0,
    start: int = 0,
) -> Iterator[RenderedFrame]:
    """Frames of a motion, joints (T, 18, 3) metres, one :class:`RenderedFrame` at a time.

    Frame ``k`` gets frame index ``start + k``; ``seed`` seeds the sensor noise.
    """
    joints = np.asarray(joints, dtype=np.float64)
    if joints.ndim != 3 or joints.shape[1:] != (len(JOINTS), 3):
        raise ValueError(
            f"render: joints have shape {joints.shape}, expected (T, {len(JOINTS)}, 3)"
        )
    rng = np.random.default_rng([int(seed), 0x0015E])
    for k, frame in enumerate(joints):
        yield render_frame(frame, person, rig, scene, start + k, rng)
