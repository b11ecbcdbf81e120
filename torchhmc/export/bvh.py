"""The body model's skeleton and motion as a Biovision hierarchy (.bvh).

One BVH joint per segment of the body spec (cones22: torso, head, upper arms,
forearms, thighs, shins), with the segment's origin as its OFFSET, so the
hierarchy is the subject's own skeleton; the MOTION block carries the pose's
DOFs as channels, in centimetres and degrees, Y up (the axes of
``torchhmc.export.axes.BVH_Y_UP``, Blender's default import and
:func:`torchhmc.motion.bvh.read_bvh` with ``up="y"``, ``scale=0.01``).

How a pose becomes channels: a segment turns by its rotation DOFs in order,
each about a signed axis of its own frame, composed intrinsically
(R = R1 R2 R3), which is how BVH composes a joint's rotation channels; the
file's axes are the world's turned by a fixed rotation C, under which a
rotation about axis a becomes a rotation about C a, one of the file's signed
axes. So DOF θ about ``-x`` is the channel ``Xrotation`` with value -θ.

Blender's importer needs exactly three rotation channels with three distinct
axes on every joint; a segment with fewer DOFs gets the missing axes as
channels that stay 0 (they change nothing). The root's translation DOFs are
its ``Xposition Yposition Zposition`` channels (origin plus translation,
turned into the file's axes).

Points that are not a joint (the head's top, the wrists, the ankles) are End
Sites, read back by torchhmc's reader as ``<joint>_end``; a point at a
segment's origin (the pelvis, shoulders, hips) or at a child's origin (the
thorax, elbows, knees) is that joint. :class:`BvhLayout` says which is which.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from torchhmc.atomic import atomic_write
from torchhmc.body.spec import BodySpec, Segment
from torchhmc.export.axes import BVH_Y_UP

#: BVH file units per metre: centimetres, the common unit of BVH files.
CENTIMETRES = 100.0

_AXIS_LETTERS = "XYZ"


@dataclass(frozen=True)
class BvhChannel:
    """One column of the MOTION block: value = sign * DOF + offset.

    joint: the BVH joint; channel: e.g. ``Zrotation``; dof: the model's DOF it
    carries, or None for a channel that stays at ``offset`` (0 for rotations);
    sign: ±1; the units are degrees (rotations) and centimetres (positions).
    """

    joint: str
    channel: str
    dof: str | None
    sign: float
    offset: float = 0.0


@dataclass(frozen=True)
class BvhLayout:
    """What a written BVH holds: its channels in file order, and for each
    exported point the name torchhmc's reader gives it (a joint or ``<joint>_end``)."""

    channels: tuple[BvhChannel, ...]
    points: dict[str, str]


def _file_axis(axis: Sequence[float]) -> tuple[int, float]:
    """A segment-frame unit axis (world-aligned basis) -> (file axis index, sign)."""
    vector = BVH_Y_UP @ np.asarray(axis, np.float64)
    k = int(np.argmax(np.abs(vector)))
    return k, float(np.sign(vector[k]))


def _fmt(values: np.ndarray) -> str:
    return " ".join(f"{v:.6f}" for v in values)


def bvh_layout(spec: BodySpec, points: Sequence[str] | None = None) -> tuple[BvhLayout, str]:
    """The channels, point names and HIERARCHY text of ``spec``'s skeleton.

    points: the named points to place (default: the evaluation joints).
    Returns the layout and the HIERARCHY block (file units, Y up).
    """
    wanted = list(spec.evaluation_joint_names if points is None else points)
    unknown = [p for p in wanted if p not in spec.point_names]
    if unknown:
        raise ValueError(f"unknown points {unknown}, expected names of {list(spec.point_names)}")
    children: dict[int, list[int]] = {i: [] for i in range(len(spec.segments))}
    for i, seg in enumerate(spec.segments):
        if seg.parent >= 0:
            children[seg.parent].append(i)
    placed, ends = _place_points(spec, wanted, children)
    channels: list[BvhChannel] = []
    lines = ["HIERARCHY"]

    def write(i: int, depth: int) -> None:
        seg = spec.segments[i]
        pad = "\t" * depth
        lines.append(f"{pad}{'ROOT' if seg.parent < 0 else 'JOINT'} {seg.name}")
        lines.append(f"{pad}{{")
        offset = BVH_Y_UP @ np.asarray(seg.origin) * CENTIMETRES
        lines.append(f"{pad}\tOFFSET {_fmt(offset)}")
        mine = _segment_channels(seg, offset, spec.dof_names)
        channels.extend(mine)
        lines.append(f"{pad}\tCHANNELS {len(mine)} {' '.join(c.channel for c in mine)}".rstrip())
        for child in children[i]:
            write(child, depth + 1)
        for local in ends[i]:
            lines.append(f"{pad}\tEnd Site")
            lines.append(f"{pad}\t{{")
            lines.append(f"{pad}\t\tOFFSET {_fmt(BVH_Y_UP @ local * CENTIMETRES)}")
            lines.append(f"{pad}\t}}")
        lines.append(f"{pad}}}")

    write(next(i for i, s in enumerate(spec.segments) if s.parent < 0), 0)
    return BvhLayout(tuple(channels), placed), "\n".join(lines) + "\n"


def _place_points(
    spec: BodySpec, wanted: list[str], children: dict[int, list[int]]
) -> tuple[dict[str, str], dict[int, list[np.ndarray]]]:
    """Where each wanted point sits in the file: {point: joint or End Site name}, and each
    segment's End Site offsets (segment frame, metres; a leaf gets its cone's far end)."""
    placed: dict[str, str] = {}
    ends: dict[int, list[np.ndarray]] = {i: [] for i in range(len(spec.segments))}
    for name in wanted:
        index = spec.point_names.index(name)
        segment = spec.points[index].segment
        local = np.asarray(spec.point_local(index))
        if np.allclose(local, 0.0, atol=1e-9):
            placed[name] = spec.segments[segment].name
            continue
        child = next(
            (
                c
                for c in children[segment]
                if not spec.segments[c].translation
                and np.allclose(spec.segments[c].origin, local, atol=1e-9)
            ),
            None,
        )
        if child is not None:
            placed[name] = spec.segments[child].name
            continue
        ends[segment].append(local)
        count = len(ends[segment])
        placed[name] = f"{spec.segments[segment].name}_end" + ("" if count == 1 else str(count))
    for i, seg in enumerate(spec.segments):
        if not children[i] and not ends[i]:  # a leaf needs a tip: its cone's far end
            ends[i].append(np.asarray(seg.cone.axis) * seg.cone.length)
    return placed, ends


def _segment_channels(
    seg: Segment, offset: np.ndarray, dof_names: Sequence[str]
) -> list[BvhChannel]:
    """One joint's channels: its positions (file axes, centimetres over its OFFSET) if it
    translates, then its rotations, padded to three distinct axes for Blender."""
    channels: list[BvhChannel] = []
    if seg.translation:
        for k in range(3):
            j = int(np.argmax(np.abs(BVH_Y_UP[k])))
            sign = float(BVH_Y_UP[k, j])
            channels.append(
                BvhChannel(
                    seg.name,
                    f"{_AXIS_LETTERS[k]}position",
                    dof_names[seg.translation[j]],
                    sign * CENTIMETRES,
                    float(offset[k]),
                )
            )
    axes = [(_file_axis(axis), dof) for dof, axis in seg.rotation]
    used = [k for (k, _), _ in axes]
    rotations = [(k, sign, dof_names[dof]) for (k, sign), dof in axes]
    if len(set(used)) == len(used) <= 3:  # pad to three distinct axes for Blender
        rotations += [(k, 1.0, None) for k in range(3) if k not in used]
    for k, sign, dof in rotations:
        channels.append(BvhChannel(seg.name, f"{_AXIS_LETTERS[k]}rotation", dof, sign))
    return channels


def bvh_motion(spec: BodySpec, layout: BvhLayout, poses: np.ndarray) -> np.ndarray:
    """(T, channels) MOTION values of ``poses`` (T, D), radians and metres."""
    poses = np.asarray(poses, np.float64)
    values = np.zeros((poses.shape[0], len(layout.channels)))
    for column, channel in enumerate(layout.channels):
        values[:, column] = channel.offset
        if channel.dof is not None:
            dof = poses[:, spec.dof_index(channel.dof)]
            if channel.channel.endswith("rotation"):
                dof = np.degrees(dof)
            values[:, column] += channel.sign * dof
    return values


def write_bvh(
    path: str | Path,
    spec: BodySpec,
    poses: np.ndarray,
    fps: float,
    points: Sequence[str] | None = None,
) -> BvhLayout:
    """Write ``poses`` (T, D), radians and metres, of the body ``spec`` as a BVH
    file at ``fps`` frames per second; returns its layout. Written atomically."""
    if not fps > 0:
        raise ValueError(f"fps must be > 0, got {fps}")
    poses = np.asarray(poses, np.float64)
    if poses.ndim != 2 or poses.shape[1] != len(spec.dofs):
        raise ValueError(f"poses must be (T, {len(spec.dofs)}), got {poses.shape}")
    layout, hierarchy = bvh_layout(spec, points)
    values = bvh_motion(spec, layout, poses)
    frame_time = 1.0 / fps
    body = "\n".join(_fmt(row) for row in values)
    text = (
        f"{hierarchy}MOTION\nFrames: {len(values)}\n"
        f"Frame Time: {frame_time:.{max(8, math.ceil(-math.log10(frame_time)) + 6)}f}\n{body}\n"
    )
    atomic_write(path, lambda tmp: tmp.write_text(text))
    return layout
