"""Acclaim skeleton (ASF) and motion (AMC) reader, as used by the CMU motion capture database.

The ASF gives each bone a rest ``direction`` (a unit vector in the world
frame of the rest pose), a ``length``, a local frame ``axis a b c ORDER`` (Euler
angles, applied in ORDER's order) and its degrees of freedom ``dof`` (e.g.
``rx ry rz``); ``:hierarchy`` says which bone hangs on which. The AMC gives,
per frame, each moving bone's dof values in its dof order, and the root's in
the root's ``order`` (e.g. ``TX TY TZ RX RY RZ``).

A bone's rotation in the world is ``G = G_parent @ C @ M @ C^-1``, with C its
axis rotation and M its dof rotation; the bone starts where its parent ends
(the root's position for bones on the root) and ends at
``start + G @ (length * direction)``. Euler angles listed in the order
``X Y Z`` are applied X first, so their matrix is ``Rz @ Ry @ Rx``.

Units: ``:units length 0.45`` means one file unit is 1/0.45 inch, so a unit
is 0.0254 / 0.45 m; ``angle deg`` (or ``rad``) applies to the ASF's angles, and
an AMC's ``:DEGREES`` / ``:RADIANS`` line to its own values.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from torchhmc.errors import InputError, MotionFormatError
from torchhmc.motion.bvh import UP_AXES, axis_rotations, world_positions
from torchhmc.motion.types import Motion

METRES_PER_INCH = 0.0254

#: AMC frame rate of the CMU database, which the files themselves do not state.
CMU_FPS = 120.0

_AXIS = {"x": 0, "y": 1, "z": 2}
_ROTATION_DOFS = ("rx", "ry", "rz")
_TRANSLATION_DOFS = ("tx", "ty", "tz")
_DOFS = (*_ROTATION_DOFS, *_TRANSLATION_DOFS, "l")


@dataclass(frozen=True)
class Skeleton:
    """An ASF skeleton: the root (index 0) and its bones, parents before children.

    names: J names, "root" first. parents: J indices, -1 for the root.
    directions: (J, 3) unit rest directions in the file's world axes (zero for
    the root). lengths: (J,) file units (zero for the root). axes: (J, 3)
    radians, the Euler angles of each bone's local frame (the root's:
    its ``orientation``), applied in ``axis_orders[j]`` (e.g. "xyz").
    dofs: per joint, the AMC value names in file order ("rx", "ty", "l", ...;
    for the root from ``order``, lower-cased). root_position: (3,) file units.
    metres_per_unit: metres per file length unit. radians_per_angle: radians
    per ASF angle unit (the AMC may override it). source: the .asf path.
    """

    names: tuple[str, ...]
    parents: tuple[int, ...]
    directions: np.ndarray
    lengths: np.ndarray
    axes: np.ndarray
    axis_orders: tuple[str, ...]
    dofs: tuple[tuple[str, ...], ...]
    root_position: np.ndarray
    metres_per_unit: float
    radians_per_angle: float
    source: str

    def index(self, name: str) -> int:
        return self.names.index(name)


def _lines(path: Path) -> list[tuple[int, str]]:
    """(1-based line number, stripped text) of every non-empty, non-comment line."""
    try:
        text = path.read_text(encoding="utf-8", errors="replace")
    except OSError as err:
        raise MotionFormatError(path, None, f"cannot read the file ({err.strerror})") from None
    out = []
    for number, line in enumerate(text.splitlines(), start=1):
        line = line.split("#", 1)[0].strip()
        if line:
            out.append((number, line))
    return out


def _numbers(words: list[str], count: int, source: Path, number: int, what: str) -> list[float]:
    if len(words) != count:
        raise MotionFormatError(
            source, f"line {number}", f"{what}: {len(words)} values, expected {count}"
        )
    try:
        return [float(w) for w in words]
    except ValueError:
        raise MotionFormatError(
            source, f"line {number}", f"{what}: found {' '.join(words)!r}, expected numbers"
        ) from None


def _order(word: str, source: Path, number: int) -> str:
    order = word.lower()
    if len(order) != 3 or sorted(order) != ["x", "y", "z"]:
        raise MotionFormatError(
            source, f"line {number}", f"axis order {word!r}, expected a permutation of XYZ"
        )
    return order


def _sections(lines: list[tuple[int, str]]) -> Iterator[tuple[str, int, list[tuple[int, str]]]]:
    """Split an ASF into (keyword, line, lines) per ``:keyword`` section."""
    keyword, start, body = "", 0, []
    for number, line in lines:
        if line.startswith(":"):
            if keyword:
                yield keyword, start, body
            word, *rest = line.split(maxsplit=1)
            keyword, start, body = word[1:].lower(), number, []
            if rest:  # e.g. ":version 1.10" holds its value on the keyword line
                body.append((number, rest[0]))
        elif keyword:
            body.append((number, line))
    if keyword:
        yield keyword, start, body


@dataclass
class _Bone:
    name: str
    line: int
    direction: list[float] | None = None
    length: float | None = None
    axis: list[float] | None = None
    axis_order: str = "xyz"
    dofs: tuple[str, ...] = ()


def _read_bones(body: list[tuple[int, str]], source: Path) -> dict[str, _Bone]:
    bones: dict[str, _Bone] = {}
    bone: _Bone | None = None
    begin_line = 0
    for number, line in body:
        key, *words = line.split()
        if key == "begin":
            if bone is not None or begin_line:
                raise MotionFormatError(source, f"line {number}", "'begin' inside a bone")
            begin_line = number
            continue
        if key == "end":
            if not begin_line:
                raise MotionFormatError(source, f"line {number}", "'end' without 'begin'")
            if bone is None:
                raise MotionFormatError(source, f"line {begin_line}", "bone without a name")
            for what in ("direction", "length", "axis"):
                if getattr(bone, what) is None:
                    raise MotionFormatError(
                        source, f"line {bone.line}", f"bone {bone.name!r} has no {what}"
                    )
            bones[bone.name] = bone
            bone, begin_line = None, 0
            continue
        if not begin_line:
            raise MotionFormatError(source, f"line {number}", f"found {key!r}, expected 'begin'")
        if key == "name":
            if len(words) != 1:
                raise MotionFormatError(source, f"line {number}", "name: expected one word")
            if words[0] in bones or words[0] == "root":
                raise MotionFormatError(source, f"line {number}", f"bone {words[0]!r} twice")
            bone = _Bone(name=words[0], line=number)
        elif bone is None:
            if key != "id":  # the id may come before the name; nothing else may
                raise MotionFormatError(source, f"line {number}", f"{key!r} before the name")
        elif key == "direction":
            bone.direction = _numbers(words, 3, source, number, "direction")
        elif key == "length":
            bone.length = _numbers(words, 1, source, number, "length")[0]
        elif key == "axis":
            bone.axis = _numbers(words[:3], 3, source, number, "axis")
            if len(words) != 4:
                raise MotionFormatError(
                    source, f"line {number}", "axis: expected three angles and an order"
                )
            bone.axis_order = _order(words[3], source, number)
        elif key == "dof":
            dofs = tuple(w.lower() for w in words)
            unknown = [d for d in dofs if d not in _DOFS]
            if unknown or len(set(dofs)) != len(dofs):
                raise MotionFormatError(
                    source,
                    f"line {number}",
                    f"dof {' '.join(words)!r}, expected distinct names from {list(_DOFS)}",
                )
            bone.dofs = dofs
        # id, limits (and their continuation lines), bodymass, cofmass: not needed
    if begin_line:
        raise MotionFormatError(source, f"line {begin_line}", "bone 'begin' without 'end'")
    return bones


def read_asf(path: str | Path) -> Skeleton:
    """Read an ASF skeleton; see :class:`Skeleton` for what it holds."""
    path = Path(path)
    sections = {key: (line, body) for key, line, body in _sections(_lines(path))}
    for needed in ("root", "bonedata", "hierarchy"):
        if needed not in sections:
            raise MotionFormatError(path, f":{needed}", "missing, expected an ASF section")
    metres_per_unit, radians_per_angle = _asf_units(sections.get("units", (0, []))[1], path)
    root_order, root_axis, root_position, root_orientation = _asf_root(sections["root"][1], path)
    bones = _read_bones(sections["bonedata"][1], path)
    names, parents = _asf_hierarchy(*sections["hierarchy"], bones, path)

    directions = np.zeros((len(names), 3))
    lengths, axes = np.zeros(len(names)), np.zeros((len(names), 3))
    axes[0] = np.asarray(root_orientation) * radians_per_angle
    orders, dofs = [root_axis], [root_order]
    for j, name in enumerate(names[1:], start=1):
        bone = bones[name]
        direction = np.asarray(bone.direction, dtype=np.float64)
        norm = np.linalg.norm(direction)
        if not np.isfinite(norm) or (norm == 0 and bone.length != 0):
            raise MotionFormatError(path, f"line {bone.line}", f"bone {name!r}: zero direction")
        directions[j] = direction / norm if norm > 0 else direction
        lengths[j] = bone.length
        axes[j] = np.asarray(bone.axis) * radians_per_angle
        orders.append(bone.axis_order)
        dofs.append(bone.dofs)
    return Skeleton(
        names=tuple(names),
        parents=tuple(parents),
        directions=directions,
        lengths=lengths,
        axes=axes,
        axis_orders=tuple(orders),
        dofs=tuple(dofs),
        root_position=np.asarray(root_position, dtype=np.float64),
        metres_per_unit=metres_per_unit,
        radians_per_angle=radians_per_angle,
        source=str(path),
    )


def _asf_units(lines: list[tuple[int, str]], path: Path) -> tuple[float, float]:
    """(metres per length unit, radians per angle unit) from the :units section's lines.

    Without :units, a unit is an inch and angles are degrees, as in CMU's files.
    """
    metres_per_unit, radians_per_angle = METRES_PER_INCH, np.pi / 180.0
    for number, line in lines:
        key, *words = line.split()
        if key == "length":
            value = _numbers(words, 1, path, number, "length")[0]
            if value <= 0:
                raise MotionFormatError(path, f"line {number}", "length: expected > 0")
            metres_per_unit = METRES_PER_INCH / value
        elif key == "angle":
            unit = words[0].lower() if words else ""
            if unit not in ("deg", "rad"):
                raise MotionFormatError(
                    path, f"line {number}", f"angle {unit!r}, expected 'deg' or 'rad'"
                )
            radians_per_angle = np.pi / 180.0 if unit == "deg" else 1.0
    return metres_per_unit, radians_per_angle


def _asf_root(
    lines: list[tuple[int, str]], path: Path
) -> tuple[tuple[str, ...], str, list[float], list[float]]:
    """The :root section: its DOF order, axis order, position and orientation (file units)."""
    root_order: tuple[str, ...] = ("tx", "ty", "tz", "rx", "ry", "rz")
    root_axis, root_position, root_orientation = "xyz", [0.0] * 3, [0.0] * 3
    for number, line in lines:
        key, *words = line.split()
        if key == "order":
            root_order = tuple(w.lower() for w in words)
            if any(d not in _DOFS[:6] for d in root_order) or len(set(root_order)) != len(
                root_order
            ):
                raise MotionFormatError(
                    path, f"line {number}", f"order {' '.join(words)!r}, expected TX..RZ"
                )
        elif key == "axis":
            root_axis = _order(words[0] if words else "", path, number)
        elif key == "position":
            root_position = _numbers(words, 3, path, number, "position")
        elif key == "orientation":
            root_orientation = _numbers(words, 3, path, number, "orientation")
    return root_order, root_axis, root_position, root_orientation


def _asf_hierarchy(
    hierarchy_line: int, hierarchy: list[tuple[int, str]], bones: dict[str, _Bone], path: Path
) -> tuple[list[str], list[int]]:
    """The joints depth first from "root" (the file's order) and each one's parent index."""
    children: dict[str, list[str]] = {}
    for number, line in hierarchy:
        parent, *kids = line.split()
        if parent in ("begin", "end"):
            continue
        for name in (parent, *kids):
            if name != "root" and name not in bones:
                raise MotionFormatError(
                    path, f"line {number}", f"bone {name!r} is not in :bonedata"
                )
        children.setdefault(parent, []).extend(kids)

    names, parents, seen = ["root"], [-1], {"root"}
    stack = [(kid, 0) for kid in reversed(children.get("root", []))]
    while stack:  # depth first, so the joint order follows the file's hierarchy
        name, parent = stack.pop()
        if name in seen:
            raise MotionFormatError(
                path, f"line {hierarchy_line}", f"bone {name!r} has two parents or a cycle"
            )
        seen.add(name)
        names.append(name)
        parents.append(parent)
        stack.extend((kid, len(names) - 1) for kid in reversed(children.get(name, [])))
    orphans = sorted(set(bones) - seen)
    if orphans:
        raise MotionFormatError(
            path, f"line {hierarchy_line}", f"bones not reachable from the root: {orphans}"
        )
    return names, parents


def euler_matrices(angles: np.ndarray, order: str) -> np.ndarray:
    """Rotations from Euler angles applied in ``order``'s order about fixed axes.

    angles: (T, 3) radians, angles[:, k] about axis order[k]. order: e.g.
    "xyz". Returns (T, 3, 3); for "xyz" that is Rz @ Ry @ Rx (x acts first).
    """
    out = np.broadcast_to(np.eye(3), (*angles.shape[:-1], 3, 3))
    for k, axis in enumerate(order):
        out = axis_rotations(_AXIS[axis], angles[..., k]) @ out
    return out


def _check_frame(
    path: Path,
    values: dict[str, list[list[float]]],
    frame_lines: list[int],
    expected: dict[str, int],
) -> None:
    """Every moving bone must have one line in the frame that began at frame_lines[-1]."""
    for name, count in expected.items():
        if count and len(values[name]) != len(frame_lines):
            raise MotionFormatError(
                path, f"line {frame_lines[-1]}", f"bone {name!r} is missing from this frame"
            )


def _read_frames(path: Path, skeleton: Skeleton) -> tuple[dict[str, np.ndarray], float | None, int]:
    """Per joint name, (T, len(dofs)) raw AMC values, the file's angle unit if it says, T."""
    expected = {name: len(d) for name, d in zip(skeleton.names, skeleton.dofs, strict=True)}
    values: dict[str, list[list[float]]] = {name: [] for name in skeleton.names}
    frame_lines: list[int] = []
    first_frame = 0
    radians_per_angle: float | None = None
    last_line = 0
    for number, line in _lines(path):
        last_line = number
        if line.startswith(":"):
            keyword = line.split()[0].upper()
            if frame_lines:
                raise MotionFormatError(path, f"line {number}", f"{keyword} after the frames")
            if keyword == ":DEGREES":
                radians_per_angle = np.pi / 180.0
            elif keyword == ":RADIANS":
                radians_per_angle = 1.0
            continue  # :FULLY-SPECIFIED and the like change nothing here
        words = line.split()
        if len(words) == 1 and words[0].isdigit():
            if frame_lines:
                _check_frame(path, values, frame_lines, expected)
            else:
                first_frame = int(words[0])
            # a gap in the numbering would silently squeeze time
            if int(words[0]) != first_frame + len(frame_lines):
                raise MotionFormatError(
                    path,
                    f"line {number}",
                    f"frame number {words[0]}, expected {first_frame + len(frame_lines)}",
                )
            frame_lines.append(number)
            continue
        if not frame_lines:
            raise MotionFormatError(
                path, f"line {number}", f"found {line!r}, expected a frame number"
            )
        name = words[0]
        if name not in expected:
            raise MotionFormatError(
                path, f"line {number}", f"bone {name!r} is not in the skeleton {skeleton.source}"
            )
        row = values[name]
        if len(row) == len(frame_lines):
            raise MotionFormatError(path, f"line {number}", f"bone {name!r} twice in one frame")
        row.append(_numbers(words[1:], expected[name], path, number, f"bone {name}"))
    if not frame_lines:
        raise MotionFormatError(path, f"line {last_line}", "no frames, expected frame numbers")
    _check_frame(path, values, frame_lines, expected)
    arrays = {
        name: np.asarray(rows, dtype=np.float64).reshape(len(frame_lines), expected[name])
        for name, rows in values.items()
        if expected[name]
    }
    return arrays, radians_per_angle, len(frame_lines)


def read_amc(
    path: str | Path,
    skeleton: Skeleton | str | Path,
    up: str = "y",
    fps: float = CMU_FPS,
    scale: float | None = None,
) -> Motion:
    """Read an AMC motion of an ASF skeleton into joint positions.

    path: the .amc file. skeleton: a Skeleton or the .asf path. up: the
    files' up axis ("y" for CMU). fps: frames per second (an AMC does not say;
    CMU records at 120). scale: metres per file unit, None for the ASF's
    ``:units length``. Returns a Motion with positions (T, J, 3) in metres,
    z up: joint 0 "root" at the root position, then one joint per bone at the
    bone's end point, named as the bone, parents as in the hierarchy.
    """
    path = Path(path)
    if not isinstance(skeleton, Skeleton):
        skeleton = read_asf(skeleton)
    if up not in UP_AXES:
        raise InputError(path, "up", f"unknown up axis {up!r}, expected one of {list(UP_AXES)}")
    if not np.isfinite(fps) or fps <= 0:
        raise InputError(path, "fps", f"{fps!r}, expected frames per second > 0")
    metres = skeleton.metres_per_unit if scale is None else scale
    if not np.isfinite(metres) or metres <= 0:
        raise InputError(path, "scale", f"{scale!r}, expected metres per file unit > 0")
    frames, amc_angle, num_frames = _read_frames(path, skeleton)
    angle = skeleton.radians_per_angle if amc_angle is None else amc_angle

    rotations = np.empty((len(skeleton.names), num_frames, 3, 3))  # bone to world
    positions = np.empty((len(skeleton.names), num_frames, 3))  # file units, file axes
    for j, name in enumerate(skeleton.names):
        dofs = skeleton.dofs[j]
        raw = frames.get(name, np.zeros((num_frames, 0)))
        angles = np.zeros((num_frames, 3))
        shift = np.zeros((num_frames, 3))
        stretch = np.zeros(num_frames)
        for k, dof in enumerate(dofs):
            if dof in _ROTATION_DOFS:
                angles[:, _ROTATION_DOFS.index(dof)] = raw[:, k] * angle
            elif dof in _TRANSLATION_DOFS:
                shift[:, _TRANSLATION_DOFS.index(dof)] = raw[:, k]
            else:
                stretch = raw[:, k]
        # The dofs turn in the order the file lists them, so that order is the Euler order.
        rotation_order = "".join(d[1] for d in dofs if d in _ROTATION_DOFS)
        rotation_order += "".join(a for a in "xyz" if a not in rotation_order)
        angles = angles[:, [_AXIS[a] for a in rotation_order]]
        motion = euler_matrices(angles, rotation_order)
        frame = euler_matrices(skeleton.axes[j][None], skeleton.axis_orders[j])[0]
        local = frame @ motion @ frame.T  # the dof rotation expressed in world axes
        parent = skeleton.parents[j]
        if parent < 0:
            rotations[j] = local
            # the root's translation is given in world axes, added to its rest position
            positions[j] = skeleton.root_position + shift
            continue
        rotations[j] = rotations[parent] @ local
        # tx ty tz move the bone's end along its own (moving) axes; l lengthens it
        bone = (skeleton.lengths[j] + stretch)[:, None] * skeleton.directions[j]
        bone = bone + np.einsum("ij,tj->ti", frame, shift)
        positions[j] = positions[parent] + np.einsum("tij,tj->ti", rotations[j], bone)
    overflow = "values not finite or so large that the joint positions overflow"
    return Motion(
        positions=world_positions(positions, metres, up, path, overflow),
        names=skeleton.names,
        parents=skeleton.parents,
        fps=float(fps),
        source=str(path),
        bone_ends=True,
    )
