"""The empty scene of a synthetic sequence, one background plate per camera, and the sensor.

The room is a box around the rig (walls ``room_margin_m`` beyond the
outermost camera) with a tiled, textured floor, textured walls with a
skirting board, and a ceiling. Static skin-coloured distractors stand in it:
posters on the walls and cardboard boxes against them, placed where at least
one camera sees them. They stand by the walls, beyond every camera, so they
are never between a camera and a person in the capture area. Everything is
drawn from the seed; textures are functions of world position, so the
cameras see one consistent room.

Each camera's plate is ray cast once, in an undistorted "canvas" a little
larger than the image (barrel distortion pulls the corners' sources outside
the image); the person is drawn into the same canvas each frame and one
:func:`cv2.remap` per camera applies the lens distortion (maps built once
from :func:`cv2.undistortPoints` on the pixel grid, so each distorted output
pixel reads its exact undistorted source).

The sensor: Gaussian noise (windows of a seeded noise bank at random offsets
per frame, so a frame costs no random numbers beyond two offsets) and a slow
global gain drift per camera (two sines of seeded phases).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import cv2
import numpy as np

from torchhmc.camera.rig import Rig
from torchhmc.render.person import colour_from_ycrcb, random_colour
from torchhmc.render.presets import RenderKnobs

#: Extra canvas pixels around the distorted image's undistorted sources.
CANVAS_PAD = 4
#: Largest offset of a frame's noise window in the noise bank, pixels.
NOISE_SLACK = 96
#: World direction towards the main light (up, a little to the side and front).
LIGHT = np.array([0.35, -0.45, 1.0]) / np.linalg.norm([0.35, -0.45, 1.0])

_FLOOR, _CEILING, _WALL_X, _WALL_Y, _POSTER, _BOX = range(6)


class Distractor(NamedTuple):
    """A static skin-coloured object. kind: ``"poster"`` (a rectangle on a wall) or
    ``"box"`` (on the floor). lo, hi: (3,) corners of its axis-aligned box, metres
    (a poster's is flat, 1 cm thick). colour: BGR 0..255."""

    kind: str
    lo: np.ndarray
    hi: np.ndarray
    colour: tuple[int, int, int]


@dataclass(frozen=True, eq=False)
class CameraPlate:
    """One camera's precomputed part of the scene.

    canvas: (Hc, Wc, 3) uint8 BGR, the empty scene undistorted, canvas pixels.
    floor_xy: (Hc, Wc, 2) float32 world floor point seen at each canvas pixel,
    metres, NaN where the floor is not what is seen. K: (3, 3) canvas
    intrinsics (the camera's K shifted by the canvas offset). R: (3, 3), t: (3,)
    world to camera, metres; centre: (3,) metres. K_image: (3, 3) the camera's
    own intrinsics and dist: (5,) its distortion (k1, k2, p1, p2, k3). map1 (H, W, 2) int16 and
    map2 (H, W) uint16: fixed-point bilinear remap from canvas to image;
    map_nearest: (H, W, 2) int16 nearest-pixel remap, for masks. plate:
    (H, W, 3) uint8 what the camera sees of the empty scene at gain 1 without
    noise. phases: (2,) radians of the gain drift's two sines.
    """

    canvas: np.ndarray
    floor_xy: np.ndarray
    K: np.ndarray
    R: np.ndarray
    t: np.ndarray
    centre: np.ndarray
    K_image: np.ndarray
    dist: np.ndarray
    map1: np.ndarray
    map2: np.ndarray
    map_nearest: np.ndarray
    plate: np.ndarray
    phases: np.ndarray


@dataclass(frozen=True, eq=False)
class Scene:
    """The empty scene for one rig: a room, its distractors, per-camera plates, the sensor.

    room: (half_x, half_y, height) metres, the room spans [-half_x, half_x] x
    [-half_y, half_y] x [0, height]. noise: (Hn, Wn, 3) int16 noise bank,
    grey levels, or None without noise. names, image_size (w, h): the rig's.
    """

    knobs: RenderKnobs
    seed: int
    names: tuple[str, ...]
    image_size: tuple[int, int]
    room: tuple[float, float, float]
    distractors: tuple[Distractor, ...]
    cameras: tuple[CameraPlate, ...]
    noise: np.ndarray | None

    @property
    def plates(self) -> np.ndarray:
        """(C, H, W, 3) uint8 BGR: the empty scene in every camera, gain 1, no noise."""
        return np.stack([c.plate for c in self.cameras])

    def gain(self, camera: int, frame_index: int) -> float:
        """Camera ``camera``'s global gain at ``frame_index``: 1 +- drift_amplitude, slowly."""
        k = self.knobs
        if k.drift_amplitude == 0.0:
            return 1.0
        phase = 2.0 * math.pi * frame_index / (k.fps * k.drift_period_s)
        a, b = self.cameras[camera].phases
        # A second, faster and weaker sine keeps the drift from looking periodic.
        return 1.0 + k.drift_amplitude * (
            0.75 * math.sin(phase + a) + 0.25 * math.sin(2.71 * phase + b)
        )

    def sensor(
        self, image: np.ndarray, camera: int, frame_index: int, rng: np.random.Generator
    ) -> np.ndarray:
        """Gain and noise applied to one camera's image (H, W, 3) uint8; returns a new image."""
        gain = self.gain(camera, frame_index)
        out = cv2.convertScaleAbs(image, alpha=gain) if gain != 1.0 else image.copy()
        if self.noise is not None:
            h, w = out.shape[:2]
            dy, dx = rng.integers(0, NOISE_SLACK, size=2)
            window = self.noise[dy : dy + h, dx : dx + w]
            out = cv2.add(out, window, dtype=cv2.CV_8U)  # saturating uint8 + int16
        return out

    def background(self, frame_index: int, rng: np.random.Generator) -> np.ndarray:
        """(C, H, W, 3) uint8: the empty scene as the cameras record it at ``frame_index``."""
        return np.stack(
            [self.sensor(c.plate, i, frame_index, rng) for i, c in enumerate(self.cameras)]
        )


def _texture(grids: list[np.ndarray], xy: np.ndarray, scale: float) -> np.ndarray:
    """Three octaves of smooth value noise at world points xy (N, 2), metres; about [-1, 1].

    Each octave samples a random float32 grid (wrapping) spaced ``scale / 2**k``
    metres, bicubically, through :func:`cv2.remap` (far faster than gathering).
    """
    n = len(xy)
    rows = -(-n // 1024)  # remap wants a 2-D map under 32767 a side: fold the points
    folded = np.zeros((rows * 1024, 2))
    folded[:n] = xy
    out = np.zeros(rows * 1024, np.float32)
    for k, weight in enumerate((0.55, 0.3, 0.15)):
        g = (folded / (scale / 2**k)).astype(np.float32).reshape(rows, 1024, 2)
        sample = cv2.remap(grids[k], g, None, cv2.INTER_CUBIC, borderMode=cv2.BORDER_WRAP)
        out += weight * sample.reshape(-1)
    return out[:n]


def _canvas_maps(
    K: np.ndarray, dist: np.ndarray, size: tuple[int, int]
) -> tuple[np.ndarray, tuple[int, int], np.ndarray]:
    """Undistorted sources of every distorted pixel, and the canvas that holds them.

    Returns the sources (H, W, 2) float32 in canvas pixels, the canvas size
    (Wc, Hc) and the canvas intrinsics K (3, 3).
    """
    w, h = size
    xs, ys = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    grid = np.stack([xs, ys], axis=-1).reshape(-1, 1, 2)
    criteria = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 40, 1e-10)
    ideal = cv2.undistortPoints(grid, K, dist, P=K, criteria=criteria).reshape(h, w, 2)
    lo = np.floor(ideal.reshape(-1, 2).min(axis=0)) - CANVAS_PAD
    hi = np.ceil(ideal.reshape(-1, 2).max(axis=0)) + CANVAS_PAD
    Kc = K.copy()
    Kc[0, 2] -= lo[0]
    Kc[1, 2] -= lo[1]
    canvas = (int(hi[0] - lo[0]) + 1, int(hi[1] - lo[1]) + 1)
    return (ideal - lo).astype(np.float32), canvas, Kc


def _box_window(
    lo: np.ndarray,
    hi: np.ndarray,
    K: np.ndarray,
    R: np.ndarray,
    t: np.ndarray,
    shape: tuple[int, int],
) -> tuple[slice, slice] | None:
    """Canvas rows and columns that can see the box [lo, hi] (3,) metres; None if none can."""
    corners = np.array([[(lo, hi)[(k >> a) & 1][a] for a in range(3)] for k in range(8)])
    cam = corners @ R.T + t
    if (cam[:, 2] <= 0).all():
        return None
    if (cam[:, 2] <= 1e-3).any():  # straddles the camera plane: no bounding box, test all
        return slice(0, shape[0]), slice(0, shape[1])
    pix = (cam / cam[:, 2:]) @ K.T
    x0, y0 = np.maximum(np.floor(pix[:, :2].min(axis=0)).astype(int) - 1, 0)
    x1 = min(int(np.ceil(pix[:, 0].max())) + 2, shape[1])
    y1 = min(int(np.ceil(pix[:, 1].max())) + 2, shape[0])
    if x1 <= x0 or y1 <= y0:
        return None
    return slice(y0, y1), slice(x0, x1)


def _ray_cast(
    origin: np.ndarray,
    rays: np.ndarray,
    room: tuple[float, float, float],
    distractors: tuple[Distractor, ...],
    K: np.ndarray,
    R: np.ndarray,
    t: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """What each canvas pixel's ray (Hc, Wc, 3) from ``origin`` (3,) hits first in the room.

    K, R, t: the canvas camera, to test each distractor only where it can be seen.
    Returns the hit points (Hc, Wc, 3) metres, the surface kind (Hc, Wc) (one
    of the module's _FLOOR.._BOX), the distractor index (Hc, Wc) (-1 for the
    room) and the hit face's axis (Hc, Wc) (0, 1, 2).
    """
    bounds = ((-room[0], room[0]), (-room[1], room[1]), (0.0, room[2]))
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = [1.0 / rays[..., a] for a in range(3)]
        exits = [
            np.where(rays[..., a] > 0, bounds[a][1] - origin[a], bounds[a][0] - origin[a]) * inv[a]
            for a in range(3)
        ]
    exits = [np.where(np.isfinite(e) & (e > 0), e, np.inf) for e in exits]
    depth = np.minimum(np.minimum(exits[0], exits[1]), exits[2])
    axis = np.where(exits[2] == depth, 2, np.where(exits[0] == depth, 0, 1))
    kind = np.where(
        axis == 2,
        np.where(rays[..., 2] < 0, _FLOOR, _CEILING),
        np.where(axis == 0, _WALL_X, _WALL_Y),
    )
    which = np.full(depth.shape, -1)
    for index, d in enumerate(distractors):
        window = _box_window(d.lo, d.hi, K, R, t, depth.shape)
        if window is None:
            continue
        near, far = [], []
        with np.errstate(invalid="ignore"):
            for a in range(3):
                t1 = (d.lo[a] - origin[a]) * inv[a][window]
                t2 = (d.hi[a] - origin[a]) * inv[a][window]
                # 0 * inf is NaN: a ray parallel to the slab, from inside it.
                near.append(np.where(np.isnan(t1), -np.inf, np.minimum(t1, t2)))
                far.append(np.where(np.isnan(t1), np.inf, np.maximum(t1, t2)))
        t_near = np.maximum(np.maximum(near[0], near[1]), near[2])
        t_far = np.minimum(np.minimum(far[0], far[1]), far[2])
        hit = (t_near <= t_far) & (t_near > 0) & (t_near < depth[window])
        depth[window] = np.where(hit, t_near, depth[window])
        face = np.where(near[2] == t_near, 2, np.where(near[0] == t_near, 0, 1))
        axis[window] = np.where(hit, face, axis[window])
        kind[window] = np.where(hit, _POSTER if d.kind == "poster" else _BOX, kind[window])
        which[window] = np.where(hit, index, which[window])
    return origin + depth[..., None] * rays, kind, which, axis


def _visible(point: np.ndarray, rig: Rig) -> bool:
    """True when the world point (3,) projects inside at least one camera's image."""
    R = rig.R.double().numpy()
    t = rig.t.double().numpy()
    K = rig.K.double().numpy()
    for c, (w, h) in enumerate(rig.image_sizes):
        cam = R[c] @ point + t[c]
        if cam[2] <= 0.5:
            continue
        u, v, _ = K[c] @ (cam / cam[2])
        if 0.1 * w < u < 0.9 * w and 0.1 * h < v < 0.9 * h:
            return True
    return False


def _place_distractors(
    rng: np.random.Generator, rig: Rig, room: tuple[float, float, float], knobs: RenderKnobs
) -> tuple[Distractor, ...]:
    """Posters on the walls and boxes against them, alternating, each seen by some camera."""
    hx, hy, hz = room
    out: list[Distractor] = []
    for index in range(knobs.distractors):
        kind = "poster" if index % 2 == 0 else "box"
        # Wood, cardboard, beige: inside the skin box at every shade they get.
        colour = colour_from_ycrcb(
            rng.uniform(120.0, 200.0), rng.uniform(146.0, 160.0), rng.uniform(100.0, 116.0)
        )
        for _ in range(200):
            a, b = rng.uniform(*knobs.distractor_size_m, size=2)
            wall = int(rng.integers(4))  # walls x = -hx, x = +hx, y = -hy, y = +hy
            normal_axis, sign = wall // 2, (1.0 if wall % 2 else -1.0)
            extent = (hx, hy)[normal_axis]
            along_axis = 1 - normal_axis
            along_half = (hy, hx)[normal_axis]
            centre_along = rng.uniform(-along_half + a, along_half - a)
            lo, hi = np.zeros(3), np.zeros(3)
            if kind == "poster":
                bottom = rng.uniform(0.4, max(0.45, min(2.0, hz - b - 0.2)))
                lo[along_axis], hi[along_axis] = centre_along - a / 2, centre_along + a / 2
                lo[2], hi[2] = bottom, bottom + b
                face = sign * extent
                lo[normal_axis], hi[normal_axis] = (
                    min(face, face - sign * 0.01),
                    max(face, face - sign * 0.01),
                )
            else:
                depth = min(rng.uniform(*knobs.distractor_size_m), knobs.room_margin_m - 0.2)
                height = rng.uniform(*knobs.distractor_size_m)
                gap = rng.uniform(0.0, 0.15)
                lo[along_axis], hi[along_axis] = centre_along - a / 2, centre_along + a / 2
                lo[2], hi[2] = 0.0, height
                outer = sign * (extent - gap)
                inner = outer - sign * depth
                lo[normal_axis], hi[normal_axis] = min(outer, inner), max(outer, inner)
            overlaps = any(np.all(lo < d.hi) and np.all(hi > d.lo) for d in out)
            if not overlaps and _visible(0.5 * (lo + hi), rig):
                out.append(Distractor(kind, lo, hi, colour))
                break
    return tuple(out)


def _shade_plate(
    hits: np.ndarray,
    kind: np.ndarray,
    which: np.ndarray,
    axis: np.ndarray,
    distractors: tuple[Distractor, ...],
    palette: dict[str, tuple[int, int, int]],
    grids: list[np.ndarray],
    knobs: RenderKnobs,
    room: tuple[float, float, float],
) -> np.ndarray:
    """BGR colours (N, 3) float of the ray hits: textures, tiles, skirting, soft lighting."""
    contrast = knobs.texture_contrast
    scale = knobs.texture_scale_m
    x, y, z = hits[:, 0], hits[:, 1], hits[:, 2]
    # Texture coordinates on each surface: floor (x, y), walls (along, height).
    uv = np.where(
        (kind == _FLOOR)[:, None] | (kind == _CEILING)[:, None],
        hits[:, :2],
        np.where((kind == _WALL_X)[:, None], np.stack([y, z], 1), np.stack([x, z], 1)),
    )
    # Shifted so that walls and floor do not show the same blobs.
    tex = _texture(grids, uv + 17.0 * (kind[:, None] != _FLOOR), scale)
    colour = np.empty((len(hits), 3))
    floor = kind == _FLOOR
    tile_term = np.zeros(len(hits))
    if knobs.floor_tile_m > 0:
        cell = np.floor(hits[:, :2] / knobs.floor_tile_m)
        checker = np.where((cell.sum(axis=1) % 2) == 0, 0.5, -0.5)
        frac = hits[:, :2] / knobs.floor_tile_m - cell
        grout = (np.minimum(frac, 1 - frac) * knobs.floor_tile_m < 0.006).any(axis=1)
        tile_term = np.where(grout, -2.0, checker)
    # A pool of light in the middle of the room, dimmer towards the walls.
    reach = math.hypot(room[0], room[1])
    light = 1.05 - 0.25 * (np.hypot(x, y) / reach) ** 2
    colour[:] = palette["wall"]
    colour[floor] = palette["floor"]
    colour[kind == _CEILING] = palette["ceiling"]
    skirting = ((kind == _WALL_X) | (kind == _WALL_Y)) & (z < 0.1)
    colour[skirting] = palette["skirting"]
    # Floors carry the most texture, ceilings almost none (they are rarely in view).
    variation = contrast * np.select(
        [floor, kind == _CEILING], [0.6 * tex + 0.4 * tile_term, 0.2 * tex], 0.7 * tex
    )
    light = light * np.select(
        [floor, kind == _CEILING, kind == _WALL_X, kind == _WALL_Y], [1.0, 0.85, 0.85, 0.75], 1.0
    )
    for index, d in enumerate(distractors):
        mine = which == index
        colour[mine] = d.colour
        if d.kind == "poster":  # wood grain: fine stripes along the poster, a little noise
            grain = np.sin(uv[mine, 1] * 90.0 + 3.0 * tex[mine])
            variation[mine] = 0.08 * grain
            light[mine] = 0.95
        else:  # cardboard: each face its own shade, lit from above
            variation[mine] = 0.04 * tex[mine]
            light[mine] = np.select([axis[mine] == 2, axis[mine] == 0], [1.0, 0.85], 0.75)
    return colour * (light * (1.0 + variation))[:, None]


def _camera_plate(
    view: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray],
    size: tuple[int, int],
    rng: np.random.Generator,
    room: tuple[float, float, float],
    distractors: tuple[Distractor, ...],
    palette: dict[str, tuple[float, float, float]],
    grids: list[np.ndarray],
    knobs: RenderKnobs,
) -> CameraPlate:
    """One camera's plate. ``view``: its centre (3,) m, K (3, 3), dist (5,), R (3, 3) and
    t (3,) m; ``size``: (w, h) pixels. The undistorted canvas ray-cast and shaded, its
    floor points (metres), the distortion maps and the distorted plate; two drift phases
    drawn from ``rng`` last (the order of the scene's draws is its data)."""
    centre, K, dist, R, t = view
    sources, (wc, hc), Kc = _canvas_maps(K, dist, size)
    us, vs = np.meshgrid(np.arange(wc, dtype=np.float64), np.arange(hc, dtype=np.float64))
    pixels = np.stack([us, vs, np.ones_like(us)], axis=-1)
    rays = pixels @ (R.T @ np.linalg.inv(Kc)).T  # world directions, camera z = 1
    hits, kind, which, axis = _ray_cast(centre, rays, room, distractors, Kc, R, t)
    colour = _shade_plate(
        hits.reshape(-1, 3),
        kind.ravel(),
        which.ravel(),
        axis.ravel(),
        distractors,
        palette,
        grids,
        knobs,
        room,
    )
    canvas = np.clip(colour, 0, 255).round().astype(np.uint8).reshape(hc, wc, 3)
    floor_xy = np.where((kind == _FLOOR)[..., None], hits[..., :2], np.nan)
    map1, map2 = cv2.convertMaps(sources[..., 0], sources[..., 1], cv2.CV_16SC2)
    nearest, _ = cv2.convertMaps(
        sources[..., 0], sources[..., 1], cv2.CV_16SC2, nninterpolation=True
    )
    plate = cv2.remap(canvas, map1, map2, cv2.INTER_LINEAR)
    arrays = [
        canvas,
        floor_xy.astype(np.float32).reshape(hc, wc, 2),
        Kc,
        R,
        t,
        centre,
        K,
        dist,
        map1,
        map2,
        nearest,
        plate,
        rng.uniform(0.0, 2.0 * math.pi, size=2),
    ]
    for array in arrays:
        array.setflags(write=False)  # shared by every frame: nobody may paint on it
    return CameraPlate(*arrays)


def make_scene(rig: Rig, knobs: RenderKnobs, seed: int) -> Scene:
    """The empty scene for ``rig`` drawn from ``seed``: room, distractors, plates, sensor.

    All cameras must share one image size (the renderer stacks their images).
    Takes about 0.1 s per 640x480 camera.
    """
    sizes = set(rig.image_sizes)
    if len(sizes) != 1:
        raise ValueError(f"render: cameras have image sizes {sorted(sizes)}, expected one size")
    rng = np.random.default_rng([int(seed), 0x5CE7E])
    centres = rig.centres.double().numpy()
    margin = knobs.room_margin_m
    room = (
        max(3.0, float(np.abs(centres[:, 0]).max()) + margin),
        max(3.0, float(np.abs(centres[:, 1]).max()) + margin),
        max(knobs.wall_height_m, float(centres[:, 2].max()) + 0.3),
    )
    palette = {
        "floor": random_colour(rng, (0.05, 0.35), (0.35, 0.6)),
        "wall": random_colour(rng, (0.03, 0.25), (0.6, 0.85)),
        "ceiling": random_colour(rng, (0.0, 0.08), (0.75, 0.9)),
        "skirting": random_colour(rng, (0.0, 0.3), (0.15, 0.35)),
    }
    grids = [rng.uniform(-1.0, 1.0, size=(97, 97)).astype(np.float32) for _ in range(3)]
    distractors = _place_distractors(rng, rig, room, knobs)
    size = rig.image_sizes[0]
    views = zip(
        centres,
        rig.K.double().numpy(),
        rig.dist.double().numpy(),
        rig.R.double().numpy(),
        rig.t.double().numpy(),
        strict=True,
    )
    cameras = [
        _camera_plate(view, size, rng, room, distractors, palette, grids, knobs) for view in views
    ]
    noise = None
    if knobs.noise_sigma > 0:
        w, h = size
        noise = np.round(
            knobs.noise_sigma * rng.standard_normal((h + NOISE_SLACK, w + NOISE_SLACK, 3))
        ).astype(np.int16)
        noise.setflags(write=False)
    return Scene(knobs, int(seed), rig.names, size, room, distractors, tuple(cameras), noise)
