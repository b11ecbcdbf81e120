"""A seeded synthetic person made of ellipsoids, deliberately unlike the tracker's cones.

The tracker's model (conf/body/cones22.yaml) is ten truncated cones with
circular cross-sections. Rendering test sequences with that same model would
be an "inverse crime": the tracker would be judged on data its own model
explains exactly. So the rendered person is another shape: 20 ellipsoids
with elliptical cross-sections (two radii per part), a chest, belly and
pelvis instead of one torso cone, round shoulders, hands, shoes, a hair cap,
clothes that widen the torso and legs, all varied per subject by a seed.

Each part spans two anchors computed from the 18 joints of a frame
(:data:`JOINTS`); an anchor is a weighted sum of joints plus an offset in a
body frame (right, forward, up). The part's long semi-axis follows the
anchors' distance, so the person stretches with the recorded motion; its two
cross-section radii are the subject's, in metres.

Colours are BGR 0..255. Skin is drawn inside the YCrCb box of
:data:`SKIN_CR`, :data:`SKIN_CB` (the usual Chai and Ngan bounds) with a
margin that survives shading and illumination drift, so a skin detector finds
head and hands; clothes, hair, shoes, floor and walls are drawn outside the
box at every brightness the renderer can give them.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import NamedTuple

import cv2
import numpy as np

from torchhmc.render.presets import RenderKnobs

#: The renderer's input joints, in this order: arrays (T, 18, 3) or (18, 3), metres, z up.
JOINTS: tuple[str, ...] = (
    "pelvis",
    "thorax",
    "head_top",
    "head",
    "l_shoulder",
    "l_elbow",
    "l_wrist",
    "l_hand",
    "r_shoulder",
    "r_elbow",
    "r_wrist",
    "r_hand",
    "l_hip",
    "l_knee",
    "l_ankle",
    "r_hip",
    "r_knee",
    "r_ankle",
)
JOINT_INDEX: dict[str, int] = {name: i for i, name in enumerate(JOINTS)}

#: YCrCb skin box (8-bit OpenCV YCrCb), inclusive: Cr in SKIN_CR and Cb in SKIN_CB.
SKIN_CR: tuple[float, float] = (133.0, 173.0)
SKIN_CB: tuple[float, float] = (77.0, 127.0)

# Brightness factors a surface colour can meet in a rendered image: Lambert
# shading down to the ambient share (>= 0.3 in practice), times the gain drift
# (<= +-0.5), times texture. Non-skin colours are checked over all of them.
_SCALES = np.linspace(0.3, 1.6, 14)

Anchor = tuple[tuple[str, float], ...]  # weighted joints: ((name, weight), ...)


def ycrcb(bgr: np.ndarray) -> np.ndarray:
    """BGR colours (..., 3), 0..255 -> (..., 3) Y, Cr, Cb as float, OpenCV's 8-bit formula."""
    bgr = np.asarray(bgr, dtype=np.float64)
    b, g, r = bgr[..., 0], bgr[..., 1], bgr[..., 2]
    y = 0.299 * r + 0.587 * g + 0.114 * b
    return np.stack([y, (r - y) * 0.713 + 128.0, (b - y) * 0.564 + 128.0], axis=-1)


def skin_like(bgr: np.ndarray) -> np.ndarray:
    """BGR colours (..., 3), 0..255 -> (...) bool, True inside the YCrCb skin box."""
    _, cr, cb = np.moveaxis(ycrcb(bgr), -1, 0)
    return (cr >= SKIN_CR[0]) & (cr <= SKIN_CR[1]) & (cb >= SKIN_CB[0]) & (cb <= SKIN_CB[1])


def never_skin_like(bgr: tuple[float, float, float]) -> bool:
    """True when ``bgr`` stays outside the skin box at every brightness it can be rendered at."""
    scaled = np.clip(np.asarray(bgr, dtype=np.float64)[None, :] * _SCALES[:, None], 0.0, 255.0)
    return not bool(skin_like(scaled).any())


def colour_from_ycrcb(y: float, cr: float, cb: float) -> tuple[int, int, int]:
    """One BGR colour, 0..255, from 8-bit YCrCb."""
    pixel = np.array([[[y, cr, cb]]], dtype=np.float64).round().clip(0, 255).astype(np.uint8)
    b, g, r = cv2.cvtColor(pixel, cv2.COLOR_YCrCb2BGR)[0, 0]
    return (int(b), int(g), int(r))


def random_colour(
    rng: np.random.Generator,
    saturation: tuple[float, float],
    value: tuple[float, float],
    tries: int = 200,
) -> tuple[int, int, int]:
    """A random BGR colour (HSV hue uniform, saturation and value in the given ranges, 0..1)
    that is never skin-like (see :func:`never_skin_like`)."""
    for _ in range(tries):
        hsv = np.array(
            [[[rng.uniform(0, 180), 255 * rng.uniform(*saturation), 255 * rng.uniform(*value)]]]
        )
        b, g, r = cv2.cvtColor(hsv.round().astype(np.uint8), cv2.COLOR_HSV2BGR)[0, 0]
        colour = (int(b), int(g), int(r))
        if never_skin_like(colour):
            return colour
    raise RuntimeError(f"no non-skin colour in {tries} tries for saturation {saturation}")


def neutral_colour(rng: np.random.Generator, luma: tuple[float, float]) -> tuple[int, int, int]:
    """A nearly grey BGR colour (hair, shoes) with luma in ``luma``; never skin-like."""
    for _ in range(100):
        # Cr at most 131 even at 1.6x brightness: outside the skin box, so the first try holds.
        y = rng.uniform(*luma)
        colour = colour_from_ycrcb(
            y, 128.0 + rng.uniform(-2.0, 2.0), 128.0 + rng.uniform(-4.0, 4.0)
        )
        if never_skin_like(colour):
            return colour
    raise RuntimeError(f"no neutral non-skin colour of luma {luma} in 100 tries")


def skin_colour(rng: np.random.Generator, luma: tuple[float, float]) -> tuple[int, int, int]:
    """A natural skin tone, BGR, well inside the skin box so that shading keeps it there."""
    # Shading and drift pull Cr and Cb towards 128 in proportion to brightness:
    # at 0.35 of full brightness Cr 148 falls to 135, still inside [133, 173].
    return colour_from_ycrcb(
        rng.uniform(*luma), rng.uniform(148.0, 165.0), rng.uniform(96.0, 115.0)
    )


@dataclass(frozen=True)
class Part:
    """One ellipsoid of the person.

    start, end: anchors, each a weighted sum of joints; start_offset,
    end_offset: metres added to them in the part's frame (right, forward, up).
    frame: ``"body"`` (the torso's frame) or ``"ground"`` (the torso's heading
    made horizontal, world up), for feet. stretch, pad: the long semi-axis is
    ``stretch * |end - start| / 2 + pad`` metres, along end - start (the
    frame's up when the anchors coincide). radii: the two cross-section
    semi-axes, metres: along the frame's ``reference`` direction (``"forward"``
    or ``"up"``) made perpendicular to the long axis, then along the third
    axis. colour: BGR 0..255. skin: counted in the ground-truth skin mask.
    """

    name: str
    start: Anchor
    end: Anchor
    start_offset: tuple[float, float, float]
    end_offset: tuple[float, float, float]
    frame: str
    stretch: float
    pad: float
    radii: tuple[float, float]
    reference: str
    colour: tuple[int, int, int]
    skin: bool


@dataclass(frozen=True)
class PersonShape:
    """One synthetic subject: its parts (drawn in this order; depth decides who is seen)
    and its colours, BGR 0..255. ``seed`` made it (see :func:`make_person`)."""

    seed: int
    parts: tuple[Part, ...]
    skin_colour: tuple[int, int, int]
    shirt_colour: tuple[int, int, int]
    trousers_colour: tuple[int, int, int]
    shoe_colour: tuple[int, int, int]
    hair_colour: tuple[int, int, int] | None

    @property
    def part_names(self) -> tuple[str, ...]:
        return tuple(p.name for p in self.parts)

    def part_index(self, name: str) -> int:
        return self.part_names.index(name)


def _one(joint: str) -> Anchor:
    return ((joint, 1.0),)


def _lerp(a: str, b: str, f: float) -> Anchor:
    """The point a fraction ``f`` of the way from joint ``a`` to joint ``b``."""
    return ((a, 1.0 - f), (b, f))


_ZERO = (0.0, 0.0, 0.0)


def _part(
    name: str,
    start: Anchor,
    end: Anchor,
    radii: tuple[float, float],
    colour: tuple[int, int, int],
    stretch: float = 1.0,
    pad: float = 0.0,
    start_offset: tuple[float, float, float] = _ZERO,
    end_offset: tuple[float, float, float] = _ZERO,
    frame: str = "body",
    reference: str = "forward",
    skin_part: bool = False,
) -> Part:
    """A :class:`Part` with the defaults most parts take (radii as floats)."""
    return Part(
        name,
        start,
        end,
        start_offset,
        end_offset,
        frame,
        stretch,
        pad,
        (float(radii[0]), float(radii[1])),
        reference,
        colour,
        skin_part,
    )


@dataclass(frozen=True)
class _Subject:
    """One subject's draws: size factors about 1 per body region, cross-section aspects,
    clothing widening, hair volume, the toes' turn (metres) and BGR colours."""

    torso: float
    arms: float
    legs: float
    head: float
    hands: float
    belly: float
    aspect_arm: float
    aspect_fore: float
    aspect_leg: float
    shirt: float
    trousers: float
    hair_volume: float
    toe_out: float
    skin_c: tuple[int, int, int]
    shirt_c: tuple[int, int, int]
    trousers_c: tuple[int, int, int]
    shoe_c: tuple[int, int, int]
    hair_c: tuple[int, int, int] | None


def _draw_subject(rng: np.random.Generator, knobs: RenderKnobs) -> _Subject:
    """The subject's sizes and colours, drawn in a fixed order (the order is the data)."""
    sigma = knobs.radii_variation

    def factor(spread: float) -> float:
        """A size factor about 1 with relative std ``spread``, kept off absurd tails."""
        draw = 1.0 + spread * rng.standard_normal()
        return float(np.clip(draw, 1.0 - 2.5 * spread, 1.0 + 3.0 * spread))

    girth = factor(sigma)
    torso, arms, legs = (
        girth * factor(sigma / 2),
        girth * factor(sigma / 2),
        girth * factor(sigma / 2),
    )
    head, hands = factor(sigma / 3), factor(sigma / 3)
    belly = factor(sigma)  # front-to-back only: some subjects are rounder
    aspect_arm = rng.uniform(*knobs.cross_section_aspect)
    aspect_fore = rng.uniform(*knobs.cross_section_aspect)
    aspect_leg = rng.uniform(*knobs.cross_section_aspect)
    shirt = rng.uniform(*knobs.shirt_widening)
    trousers = rng.uniform(*knobs.trousers_widening)
    hair_volume = rng.uniform(*knobs.hair_volume)
    toe_out = rng.uniform(0.0, 0.04)
    skin = skin_colour(rng, knobs.skin_luma)
    shirt_c = random_colour(rng, (0.35, 0.9), (0.3, 0.85))
    trousers_c = random_colour(rng, (0.2, 0.8), (0.2, 0.6))
    shoe_c = neutral_colour(rng, (25.0, 70.0) if rng.uniform() < 0.7 else (180.0, 230.0))
    hair_c = neutral_colour(rng, (20.0, 60.0)) if knobs.hair else None
    return _Subject(
        torso, arms, legs, head, hands, belly, aspect_arm, aspect_fore, aspect_leg,
        shirt, trousers, hair_volume, toe_out, skin, shirt_c, trousers_c, shoe_c, hair_c,
    )  # fmt: skip


def _trunk_parts(s: _Subject) -> list[Part]:
    """Pelvis, belly, chest, neck, head and (with hair) the hair."""
    parts = [
        _part(
            "pelvis",
            _one("pelvis"),
            _one("pelvis"),
            (0.1 * s.torso * s.trousers**0.5 * s.belly**0.5, 0.14 * s.torso * s.trousers**0.5),
            s.trousers_c,
            start_offset=(0.0, 0.0, -0.1),
            end_offset=(0.0, 0.0, 0.12),
        ),
        _part(
            "belly",
            _lerp("pelvis", "thorax", 0.15),
            _lerp("pelvis", "thorax", 0.65),
            (0.10 * s.torso * s.shirt * s.belly, 0.145 * s.torso * s.shirt),
            s.shirt_c,
            stretch=1.1,
        ),
        _part(
            "chest",
            _lerp("pelvis", "thorax", 0.4),
            _one("thorax"),
            (0.11 * s.torso * s.shirt, 0.175 * s.torso * s.shirt),
            s.shirt_c,
            stretch=1.05,
            end_offset=(0.0, 0.0, 0.01),
        ),
        _part(
            "neck",
            _one("thorax"),
            _lerp("thorax", "head", 0.55),
            (0.052 * s.head, 0.058 * s.head),
            s.shirt_c,
            start_offset=(0.0, 0.0, -0.03),
        ),
        # The head's long axis runs from below the head centre up to head_top,
        # so the centre sits on the joint "head" and the crown on "head_top".
        _part(
            "head",
            (("head", 2.0), ("head_top", -1.0)),
            _one("head_top"),
            (0.098 * s.head, 0.078 * s.head),
            s.skin_c,
            stretch=1.04,
            skin_part=True,
        ),
    ]
    if s.hair_c is not None:
        # A slightly larger ellipsoid pushed back and up: it wraps the crown and
        # the back of the head while the face stays in front of it.
        parts.append(
            _part(
                "hair",
                (("head", 1.7), ("head_top", -0.7)),
                (("head_top", 1.12), ("head", -0.12)),
                (0.098 * s.head * s.hair_volume, 0.078 * s.head * s.hair_volume * 1.04),
                s.hair_c,
                stretch=1.04 * s.hair_volume / 0.91,
                start_offset=(0.0, -0.035 * s.head, 0.0),
                end_offset=(0.0, -0.035 * s.head, 0.0),
            )
        )
    return parts


def _side_parts(s: _Subject, side: str, sign: float) -> list[Part]:
    """One side's shoulder, arm, hand, leg and shoe; ``sign`` -1 left, +1 right."""
    return [
        _part(
            f"{side}_shoulder",
            _one(f"{side}_shoulder"),
            _one(f"{side}_shoulder"),
            (0.058 * s.arms * s.shirt, 0.062 * s.arms * s.shirt),
            s.shirt_c,
            pad=0.06 * s.arms * s.shirt,
            start_offset=(-0.01 * sign, 0.0, -0.005),
            end_offset=(-0.01 * sign, 0.0, -0.005),
        ),
        _part(
            f"{side}_upper_arm",
            _one(f"{side}_shoulder"),
            _one(f"{side}_elbow"),
            (0.05 * s.arms * s.shirt, 0.05 * s.arms * s.shirt * s.aspect_arm),
            s.shirt_c,
            stretch=1.12,
        ),
        _part(
            f"{side}_forearm",
            _one(f"{side}_elbow"),
            _one(f"{side}_wrist"),
            (0.04 * s.arms * s.shirt * s.aspect_fore, 0.042 * s.arms * s.shirt),
            s.shirt_c,
            stretch=1.1,
        ),
        # A flat hand hanging at the side: wide front to back, thin across.
        _part(
            f"{side}_hand",
            _one(f"{side}_wrist"),
            ((f"{side}_hand", 1.5), (f"{side}_wrist", -0.5)),
            (0.045 * s.hands, 0.024 * s.hands),
            s.skin_c,
            stretch=1.1,
            skin_part=True,
        ),
        _part(
            f"{side}_thigh",
            _one(f"{side}_hip"),
            _one(f"{side}_knee"),
            (0.075 * s.legs * s.trousers, 0.075 * s.legs * s.trousers * s.aspect_leg),
            s.trousers_c,
            stretch=1.1,
        ),
        _part(
            f"{side}_shin",
            _one(f"{side}_knee"),
            _one(f"{side}_ankle"),
            (0.055 * s.legs * s.trousers, 0.055 * s.legs * s.trousers * s.aspect_leg),
            s.trousers_c,
            stretch=1.12,
        ),
        # From the heel to the toes along the horizontal heading, the sole
        # about 9 cm below the ankle, toes turned a little outwards.
        _part(
            f"{side}_shoe",
            _one(f"{side}_ankle"),
            _one(f"{side}_ankle"),
            (0.045, 0.048),
            s.shoe_c,
            stretch=1.1,
            start_offset=(0.0, -0.06, -0.04),
            end_offset=(sign * s.toe_out, 0.16, -0.05),
            frame="ground",
            reference="up",
        ),
    ]


def make_person(seed: int, knobs: RenderKnobs) -> PersonShape:
    """A subject drawn from ``seed``: girths, cross-section shapes, clothes, hair and colours.

    Base sizes are an average adult's, in metres; ``knobs.radii_variation``
    scales them per subject (one overall girth, then per body region), the
    clothing widening ranges scale the clothed parts, and every colour is drawn
    from the seed. The same seed and knobs give the same (equal) shape.
    """
    s = _draw_subject(np.random.default_rng([int(seed), 0x9E50]), knobs)
    parts = _trunk_parts(s)
    for side, sign in (("l", -1.0), ("r", 1.0)):
        parts += _side_parts(s, side, sign)
    return PersonShape(
        int(seed), tuple(parts), s.skin_c, s.shirt_c, s.trousers_c, s.shoe_c, s.hair_c
    )


class Ellipsoids(NamedTuple):
    """The person's parts placed in the world for one frame.

    centres: (N, 3) metres. axes: (N, 3, 3), columns the unit semi-axis
    directions (long axis, reference axis, third axis). semi: (N, 3) the
    semi-axis lengths, metres, in that order.
    """

    centres: np.ndarray
    axes: np.ndarray
    semi: np.ndarray


class _PartArrays(NamedTuple):
    start_w: np.ndarray  # (N, 18) joint weights of the start anchors
    end_w: np.ndarray
    start_off: np.ndarray  # (N, 3) offsets, metres, in the part's frame
    end_off: np.ndarray
    ground: np.ndarray  # (N,) bool, the part uses the ground frame
    ref_up: np.ndarray  # (N,) bool, the reference is up (else forward)
    stretch: np.ndarray  # (N,)
    pad: np.ndarray  # (N,)
    radii: np.ndarray  # (N, 2)


@lru_cache(maxsize=32)
def _arrays(person: PersonShape) -> _PartArrays:
    n = len(person.parts)
    start_w, end_w = np.zeros((n, len(JOINTS))), np.zeros((n, len(JOINTS)))
    for i, p in enumerate(person.parts):
        for name, w in p.start:
            start_w[i, JOINT_INDEX[name]] += w
        for name, w in p.end:
            end_w[i, JOINT_INDEX[name]] += w
    return _PartArrays(
        start_w,
        end_w,
        np.array([p.start_offset for p in person.parts]),
        np.array([p.end_offset for p in person.parts]),
        np.array([p.frame == "ground" for p in person.parts]),
        np.array([p.reference == "up" for p in person.parts]),
        np.array([p.stretch for p in person.parts]),
        np.array([p.pad for p in person.parts]),
        np.array([p.radii for p in person.parts]),
    )


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)


def body_frames(joints: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The torso's frame and the ground frame of one frame's joints (18, 3), metres.

    Each is (3, 3) with rows right, forward, up (unit vectors, world). Body:
    up from pelvis to thorax, right along the shoulders' and hips' lines made
    perpendicular to it, forward = up x right (the chest normal). Ground: the
    heading made horizontal and world z up, for the feet.
    """
    j = JOINT_INDEX
    up = _unit(joints[j["thorax"]] - joints[j["pelvis"]])
    across = (joints[j["r_shoulder"]] - joints[j["l_shoulder"]]) + (
        joints[j["r_hip"]] - joints[j["l_hip"]]
    )
    right = _unit(across - (across @ up) * up)
    forward = np.cross(up, right)
    z = np.array([0.0, 0.0, 1.0])
    heading = np.cross(z, across)
    if np.linalg.norm(heading) < 1e-3:  # lying on the side: the hips' line is vertical
        heading = forward - (forward @ z) * z
    heading = _unit(heading)
    return np.stack([right, forward, up]), np.stack([np.cross(heading, z), heading, z])


def place_parts(person: PersonShape, joints: np.ndarray) -> Ellipsoids:
    """Every part of ``person`` as an ellipsoid in the world for joints (18, 3), metres."""
    arrays = _arrays(person)
    body, ground = body_frames(joints)
    frames = np.where(arrays.ground[:, None, None], ground[None], body[None])  # (N, 3, 3)
    start = arrays.start_w @ joints + np.einsum("nk,nkd->nd", arrays.start_off, frames)
    end = arrays.end_w @ joints + np.einsum("nk,nkd->nd", arrays.end_off, frames)
    span = end - start
    length = np.linalg.norm(span, axis=-1)
    along = np.where(
        (length > 1e-6)[:, None], span / np.maximum(length, 1e-6)[:, None], frames[:, 2]
    )
    # Reference across the long axis: the frame's forward (or up), with a
    # smooth hand-over to the other one as the limb turns parallel to it, so
    # the cross-section never spins suddenly.
    first = np.where(arrays.ref_up[:, None], frames[:, 2], frames[:, 1])
    second = np.where(arrays.ref_up[:, None], frames[:, 1], frames[:, 2])

    def perpendicular(v: np.ndarray) -> np.ndarray:
        return v - np.sum(v * along, axis=-1, keepdims=True) * along

    p1, p2 = perpendicular(first), perpendicular(second)
    n1 = np.linalg.norm(p1, axis=-1, keepdims=True)
    w = np.clip((n1 - 0.15) / 0.25, 0.0, 1.0)
    ref = _unit(perpendicular(w * _unit(p1) + (1.0 - w) * _unit(p2)))
    third = np.cross(along, ref)
    semi = np.concatenate(
        [(arrays.stretch * 0.5 * length + arrays.pad)[:, None], arrays.radii], axis=-1
    )
    return Ellipsoids(0.5 * (start + end), np.stack([along, ref, third], axis=-1), semi)
