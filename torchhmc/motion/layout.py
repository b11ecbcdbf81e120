"""Infer a joint map from a motion file's joint names and hierarchy.

Skeleton layouts differ in names (``LeftLeg``, ``LeftKnee``, ``lShin``,
``LowerLeg_L``, ``mixamorig:LeftLeg``, ``ltibia``) and in where a bone has a
joint (CMU's ``LHipJoint`` sits on the root; Mixamo's ``LeftShoulder`` is the
clavicle; the ASF's ``lfemur`` is the knee, since an AMC bone's position is
its end). Names alone are ambiguous ("shoulder" is a clavicle in one layout
and the shoulder joint in another), so only two words per limb are read from
the names, the ones no layout uses for anything else: the knee (``leg``,
``knee``, ``shin``, ``calf``, ...) and the elbow (``forearm``, ``elbow``,
...), plus the ``head``. Everything else comes from the hierarchy:

- hip = the knee's parent, ankle = the knee's child along the leg; shoulder =
  the elbow's parent, wrist = its child (twist and roll helpers skipped);
- thorax = the first joint on the way from the arms' branching point to the
  head that is not at the branching point (the neck's base);
- head = where the head's bone starts; head top = its end (an End Site or a
  ``HeadTop_End`` joint), or 19 cm beyond the head along the neck when the
  file's head has no length (Bandai-Namco's);
- hand = 8 cm past the wrist on the forearm's line (the body model's hand).

The same rules read every BVH family and ASF/AMC: for a motion whose
positions are bone ends (:attr:`Motion.bone_ends`) the joint "where the knee
bone starts" is the knee word's parent. The file's unit (BVH carries none) is
the one that gives the legs an adult's length, and its up axis the one the
head is above the ankles along.
"""

from __future__ import annotations

import logging
import math
import re
from dataclasses import dataclass
from typing import Any

import numpy as np

from torchhmc.errors import InputError
from torchhmc.motion.types import Motion

log = logging.getLogger("torchhmc")

#: Words (lower case, letters and digits only, side removed) naming the knee:
#: a joint at the knee or a bone that starts there.
KNEE_WORDS = frozenset({"leg", "lowerleg", "lowleg", "knee", "shin", "calf", "tibia"})
#: Words naming the elbow: a joint at the elbow or a bone that starts there.
ELBOW_WORDS = frozenset({"forearm", "lowerarm", "lowarm", "elbow", "radius", "ulna"})
#: Limb words a side letter may be glued to without a separator (``lfemur``, ``RHipJoint``).
_PART_WORDS = KNEE_WORDS | ELBOW_WORDS | {
    "hipjoint", "hip", "upleg", "upperleg", "thigh", "femur", "buttock", "foot", "ankle",
    "toe", "toes", "toebase", "clavicle", "collar", "shoulder", "shldr", "arm", "uparm",
    "upperarm", "humerus", "wrist", "hand", "fingers", "fingerbase", "thumb", "eye",
}  # fmt: skip
#: Helper joints inside a limb chain that are not anatomical joints.
_HELPER = re.compile(r"twist|roll", re.IGNORECASE)
_SIDE_PATTERNS = (
    re.compile(r"^(left|right)[_\-. ]*(.+)$", re.IGNORECASE),
    re.compile(r"^(.+?)[_\-. ]*(left|right)$", re.IGNORECASE),
    re.compile(r"^([lr])[_\-. ]+(.+)$", re.IGNORECASE),
    re.compile(r"^(.+?)[_\-. ]+([lr])$", re.IGNORECASE),
)

#: Metres per file unit a BVH may use, most common first (ties go to the first).
UNITS = {
    "centimetres": 0.01,
    "metres": 1.0,
    "millimetres": 0.001,
    "inches": 0.0254,
    "CMU ASF units (1/0.45 inch)": 0.0254 / 0.45,
}
#: An adult's leg, hip centre to ankle, metres: the unit whose legs come closest wins.
TYPICAL_LEG_M = 0.82

#: The body model's hand point lies this far past the wrist on the forearm's line, metres.
HAND_PAST_WRIST_M = 0.08
#: Head top and middle above a head joint that has no length, metres along the neck
#: (3 and 1.5 of Bandai-Namco's 6.3 cm necks: the shipped bandai map's choice).
HEAD_TOP_ABOVE_M = 0.19
HEAD_MIDDLE_ABOVE_M = 0.095
#: Joints closer than this are "at the same place" (CMU's Neck on Spine1), metres.
_SAME_PLACE_M = 0.01
#: A head End Site shorter than this is no head top (Bandai's sit on their joint), metres.
_MIN_HEAD_M = 0.05


def joint_words(name: str) -> tuple[str | None, str]:
    """The side ('l', 'r' or None) and the remaining word of a joint name.

    A namespace prefix (``mixamorig:``) is dropped; the word is lower case,
    letters and digits only: ``mixamorig:LeftForeArm`` -> ('l', 'forearm'),
    ``UpperLeg_L`` -> ('l', 'upperleg'), ``lfemur`` -> ('l', 'femur'),
    ``lowerneck`` -> (None, 'lowerneck').
    """
    bare = name.rsplit(":", 1)[-1]
    for k, pattern in enumerate(_SIDE_PATTERNS):
        match = pattern.match(bare)
        if match:
            side, rest = (match[1], match[2]) if k in (0, 2) else (match[2], match[1])
            return side[0].lower(), re.sub(r"[^a-z0-9]", "", rest.lower())
    word = re.sub(r"[^a-z0-9]", "", bare.lower())
    if len(word) > 1 and word[0] in "lr" and word[1:] in _PART_WORDS:
        return word[0], word[1:]
    return None, word


@dataclass(frozen=True)
class _Tree:
    """A motion's hierarchy with the lookups the rules need."""

    motion: Motion

    @property
    def names(self) -> tuple[str, ...]:
        return self.motion.names

    def parent(self, j: int) -> int:
        return self.motion.parents[j]

    def children(self, j: int) -> list[int]:
        return [k for k, p in enumerate(self.motion.parents) if p == j]

    def ancestors(self, j: int) -> list[int]:
        """j's ancestors, nearest first."""
        out = []
        while self.parent(j) >= 0:
            j = self.parent(j)
            out.append(j)
        return out

    def descendants(self, j: int) -> int:
        return sum(1 + self.descendants(k) for k in self.children(j))

    def start(self, j: int) -> int | None:
        """The joint at the place where j's bone starts."""
        return self.parent(j) if self.motion.bone_ends else j

    def distance(self, a: int, b: int) -> float:
        """Median distance over frames, file units."""
        p = self.motion.positions
        return float(np.median(np.linalg.norm(p[:, a] - p[:, b], axis=-1)))

    def link_up(self, j: int) -> int:
        """j's parent, past twist and roll helpers."""
        p = self.parent(j)
        while p >= 0 and _HELPER.search(self.names[p]):
            p = self.parent(p)
        return p

    def link_down(self, j: int) -> int | None:
        """j's child along the limb: not a helper, the one with most joints below it."""
        kids = self.children(j)
        while True:
            plain = [k for k in kids if not _HELPER.search(self.names[k])]
            helpers = [k for k in kids if _HELPER.search(self.names[k])]
            if plain:
                return max(plain, key=self.descendants)
            if not helpers:
                return None
            kids = [c for h in helpers for c in self.children(h)]


def _named(tree: _Tree, side: str | None, words: frozenset[str]) -> int | None:
    """The joint named by one of ``words`` on ``side``, the nearest the root if several."""
    found = []
    for j, name in enumerate(tree.names):
        got_side, word = joint_words(name)
        if got_side == side and word in words:
            found.append(j)
    return min(found, key=lambda j: len(tree.ancestors(j))) if found else None


def _fail(motion: Motion, problem: str) -> InputError:
    return InputError(
        motion.source,
        "skeleton_map",
        f"cannot infer a joint map from the joint names: {problem}; "
        "expected a human skeleton, or pass skeleton_map=PATH (see docs/motion.md)",
    )


def _limb(tree: _Tree, side: str, words: frozenset[str], what: str) -> tuple[int, int, int]:
    """(upper joint, middle joint, lower joint) of one limb: hip, knee, ankle or
    shoulder, elbow, wrist."""
    motion = tree.motion
    named = _named(tree, side, words)
    example = {"knee": "LeftLeg, LeftKnee, lShin, LowerLeg_L", "elbow": "LeftForeArm, lElbow"}
    if named is None:
        where = "left" if side == "l" else "right"
        raise _fail(motion, f"no {where} {what} (a joint named like {example[what]})")
    middle = tree.start(named)
    upper = tree.link_up(middle) if middle is not None and middle >= 0 else -1
    lower = tree.link_down(middle) if middle is not None and middle >= 0 else None
    if upper < 0 or lower is None:
        raise _fail(motion, f"{tree.names[named]!r} has no joint above or below it")
    return upper, middle, lower


def _legs(tree: _Tree) -> dict[str, tuple[int, int, int]]:
    return {side: _limb(tree, side, KNEE_WORDS, "knee") for side in "lr"}


def leg_length(motion: Motion) -> float:
    """Median hip-to-ankle length along the bones, both legs averaged, file units."""
    tree = _Tree(motion)
    total = 0.0
    for hip, knee, ankle in _legs(tree).values():
        total += tree.distance(hip, knee) + tree.distance(knee, ankle)
    return total / 2


def infer_units(motion: Motion) -> tuple[float, str, str]:
    """(metres per file unit, up axis 'y' or 'z', a note saying why) for a motion
    read in its file's own units and axes (scale 1, no turn).

    The unit is the one of :data:`UNITS` that makes the legs closest to an
    adult's (0.82 m); the up axis is the axis the head lies furthest along
    from the ankles in most frames.
    """
    length = leg_length(motion)
    if not length > 0:
        raise _fail(motion, "its legs have no length")
    name = min(UNITS, key=lambda u: abs(math.log(length * UNITS[u] / TYPICAL_LEG_M)))
    scale = UNITS[name]
    tree = _Tree(motion)
    legs = _legs(tree)
    head = _named(tree, None, frozenset({"head"}))
    top = head if head is not None else legs["l"][0]
    rise = motion.positions[:, top] - 0.5 * (
        motion.positions[:, legs["l"][2]] + motion.positions[:, legs["r"][2]]
    )
    rise = np.median(rise, axis=0)
    axis = int(np.argmax(np.abs(rise)))
    up = {1: "y", 2: "z"}.get(axis) if rise[axis] > 0 else None
    note = f"legs {length:.4g} units = {length * scale:.2f} m"
    if up is None:
        up = "y"
        log.warning(
            "%s: the head is not above the ankles along +y or +z (along %s%s); read as y up",
            motion.source,
            "-" if rise[axis] < 0 else "+",
            "xyz"[axis],
        )
    return scale, up, f"read as {name}, {up} up ({note})"


def _on_path(tree: _Tree, top: int, bottom: int) -> list[int]:
    """Joints from ``top`` (excluded) down to ``bottom`` (included); empty if not below."""
    chain = [bottom, *tree.ancestors(bottom)]
    if top not in chain:
        return []
    return list(reversed(chain[: chain.index(top)]))


def _common_ancestor(tree: _Tree, a: int, b: int) -> int:
    above_a = [a, *tree.ancestors(a)]
    for j in [b, *tree.ancestors(b)]:
        if j in above_a:
            return j
    return -1


Terms = dict[str, float]


def _beyond(near: Terms, far: Terms, fraction: float) -> Terms:
    """The affine combination ``near + fraction * (near - far)``."""
    out: Terms = {}
    for name, w in near.items():
        out[name] = out.get(name, 0.0) + (1 + fraction) * w
    for name, w in far.items():
        out[name] = out.get(name, 0.0) - fraction * w
    return {n: round(w, 6) for n, w in out.items() if abs(w) > 1e-12}


def _entry(terms: Terms) -> Any:
    """A joint map entry: a name, or a mapping name -> weight."""
    if len(terms) == 1 and abs(next(iter(terms.values())) - 1.0) < 1e-12:
        return next(iter(terms))
    return terms


def infer_skeleton_map(motion: Motion, metres_per_unit: float = 1.0) -> dict[str, Any]:
    """A joint map for ``motion`` from its joint names and hierarchy (module docstring).

    motion: positions in file units (``metres_per_unit`` metres each; 1 for a
    motion already in metres). Returns a map like
    :func:`~torchhmc.motion.skeleton_map.load_skeleton_map`'s: ``family``
    "inferred", ``layout`` (which words and rules were used), ``joints``
    (every point of MAPPED_JOINTS) and ``source`` (the motion file). Raises
    InputError naming the file when a limb or the head is not found.
    """
    tree = _Tree(motion)
    names = motion.names
    m = metres_per_unit
    joints: dict[str, Any] = {}
    legs = _legs(tree)
    arms = {side: _limb(tree, side, ELBOW_WORDS, "elbow") for side in "lr"}
    for side in "lr":
        hip, knee, ankle = legs[side]
        shoulder, elbow, wrist = arms[side]
        for point, j in (
            ("hip", hip),
            ("knee", knee),
            ("ankle", ankle),
            ("shoulder", shoulder),
            ("elbow", elbow),
            ("wrist", wrist),
        ):
            joints[f"{side}_{point}"] = names[j]
        forearm = tree.distance(elbow, wrist) * m
        if not forearm > 0:
            raise _fail(motion, f"the forearm {names[elbow]} -> {names[wrist]} has no length")
        joints[f"{side}_hand"] = _entry(
            _beyond({names[wrist]: 1.0}, {names[elbow]: 1.0}, HAND_PAST_WRIST_M / forearm)
        )
    joints["pelvis"] = [names[legs["l"][0]], names[legs["r"][0]]]

    head_named = _named(tree, None, frozenset({"head"}))
    if head_named is None:
        raise _fail(motion, "no joint named 'Head'")
    head = tree.start(head_named)
    if head is None or head < 0:
        raise _fail(motion, f"{names[head_named]!r} has no joint above it")
    shoulders = (arms["l"][0], arms["r"][0])
    branch = _common_ancestor(tree, *shoulders)
    neck = [
        j for j in _on_path(tree, branch, head)[:-1] if tree.distance(j, branch) * m > _SAME_PLACE_M
    ]
    if neck:
        thorax: Terms = {names[neck[0]]: 1.0}
        joints["thorax"] = names[neck[0]]
    else:  # no neck joint: the shoulder line's middle
        thorax = {names[shoulders[0]]: 0.5, names[shoulders[1]]: 0.5}
        joints["thorax"] = [names[shoulders[0]], names[shoulders[1]]]
    p = motion.positions
    centre = sum(w * p[:, names.index(n)] for n, w in thorax.items())
    neck_m = float(np.median(np.linalg.norm(p[:, head] - centre, axis=-1))) * m
    if not neck_m > 0:
        raise _fail(motion, f"the head {names[head]} sits on the neck's base")
    joints["head"] = names[head]
    top = _head_top(tree, head_named, head, p[:, head] - centre, m)
    if top is not None:
        joints["head_top"] = names[top]
        rule = "head top at the head's end"
    else:
        joints["head_top"] = _entry(_beyond({names[head]: 1.0}, thorax, HEAD_TOP_ABOVE_M / neck_m))
        joints["head"] = _entry(_beyond({names[head]: 1.0}, thorax, HEAD_MIDDLE_ABOVE_M / neck_m))
        rule = "head top extrapolated along the neck"
    positions = "bone ends" if motion.bone_ends else "bone starts"
    layout = (
        f"knees {names[_named(tree, 'l', KNEE_WORDS)]}/{names[_named(tree, 'r', KNEE_WORDS)]}, "
        f"elbows {names[_named(tree, 'l', ELBOW_WORDS)]}/{names[_named(tree, 'r', ELBOW_WORDS)]}, "
        f"head {names[head_named]}; joints at {positions}; {rule}"
    )
    return {
        "family": "inferred",
        "layout": layout,
        "licence": "unknown: see where the recording came from",
        "joints": joints,
        "source": f"{motion.source} (joint map inferred from its names)",
    }


def _head_top(tree: _Tree, named: int, head: int, up: np.ndarray, m: float) -> int | None:
    """The joint at the head's top (the head's end furthest along the neck ``up``,
    (T, 3)), or None when the file's head has no length (its end sits on it)."""
    candidates = [named] if tree.motion.bone_ends else tree.children(named)
    if not candidates:
        return None
    p = tree.motion.positions
    unit = up / np.maximum(np.linalg.norm(up, axis=-1, keepdims=True), 1e-12)

    def rise(j: int) -> float:
        return float(np.median(((p[:, j] - p[:, head]) * unit).sum(-1)))

    best = max(candidates, key=rise)
    return best if rise(best) * m > _MIN_HEAD_M else None
