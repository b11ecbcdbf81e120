"""Biovision hierarchy (BVH) reader: joint positions of every frame in torchhmc's world.

A BVH file is a HIERARCHY of joints (``ROOT``/``JOINT`` with an ``OFFSET`` from
the parent and a list of ``CHANNELS``, ``End Site`` leaves with only an offset)
followed by a MOTION block of one line of channel values per frame. The
conventions followed here are the common ones:

- rotation channels are in degrees and are composed in the order listed, as
  intrinsic rotations: ``Zrotation Xrotation Yrotation`` gives the
  joint's local-to-parent rotation ``R = Rz @ Rx @ Ry`` (column vectors);
- a position channel replaces that component of the joint's OFFSET for that
  frame (on the root it is the root's position). Bandai-Namco files carry
  position channels on every joint, equal to the OFFSET except on ``Hips``
  (the moving pelvis under a fixed ``joint_Root``): replacing gives bone
  lengths constant to 1e-9 mm and hips 0.9 m above the floor, while adding
  would double every bone;
- End Sites become joints named ``<parent>_end``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from torchhmc.errors import InputError, MotionFormatError
from torchhmc.motion.types import Motion

#: Channel names a BVH file may use, and the axis each acts along (0 x, 1 y, 2 z).
POSITION_CHANNELS = {"Xposition": 0, "Yposition": 1, "Zposition": 2}
ROTATION_CHANNELS = {"Xrotation": 0, "Yrotation": 1, "Zrotation": 2}

#: Up axes a file may use; "y" files are turned by +90 degrees about x.
UP_AXES = ("y", "z")


def axis_rotations(axis: int, angles: np.ndarray) -> np.ndarray:
    """Rotation matrices about one coordinate axis.

    axis: 0, 1, 2 for x, y, z. angles: (T,) radians, right-handed (counter-
    clockwise seen from the axis' tip). Returns (T, 3, 3) float64 matrices
    acting on column vectors.
    """
    angles = np.asarray(angles, dtype=np.float64)
    c, s = np.cos(angles), np.sin(angles)
    out = np.zeros((*angles.shape, 3, 3))
    i, j = (axis + 1) % 3, (axis + 2) % 3
    out[..., axis, axis] = 1.0
    out[..., i, i] = c
    out[..., i, j] = -s
    out[..., j, i] = s
    out[..., j, j] = c
    return out


def turn_to_z_up(positions: np.ndarray, up: str, source: str | Path) -> np.ndarray:
    """Express positions of a ``up``-up file in torchhmc's z-up world.

    positions: (..., 3). A y-up file is turned by +90 degrees about x, which
    maps (x, y, z) to (x, -z, y); a z-up file is returned unchanged.
    """
    if up == "z":
        return positions
    if up == "y":
        return np.stack([positions[..., 0], -positions[..., 2], positions[..., 1]], axis=-1)
    raise InputError(source, "up", f"unknown up axis {up!r}, expected one of {list(UP_AXES)}")


def world_positions(
    positions: np.ndarray, scale: float, up: str, path: Path, overflow: str
) -> np.ndarray:
    """Joint positions (J, T, 3) in a ``up``-up file's units as torchhmc's world,
    (T, J, 3) metres, C-contiguous (``scale``: metres per file unit); where they are not
    finite, a MotionFormatError naming ``path`` that says ``overflow``."""
    with np.errstate(all="ignore"):  # overflow is reported below, as the file's fault
        world = turn_to_z_up(positions.transpose(1, 0, 2) * scale, up, path)
    if not np.isfinite(world).all():
        raise MotionFormatError(path, None, overflow)
    return np.ascontiguousarray(world)


@dataclass
class _Joint:
    """One joint of the hierarchy while it is being read."""

    name: str
    parent: int
    offset: np.ndarray  # (3,) file units, in the parent's frame
    channels: list[str] = field(default_factory=list)
    first_channel: int = 0  # column of its first channel in a MOTION line


class _Tokens:
    """Whitespace-separated words of the HIERARCHY block, each with its 1-based line."""

    def __init__(self, lines: list[str], source: str) -> None:
        self.source = source
        self.words: list[tuple[str, int]] = []
        self.motion_line = 0  # index (0-based) of the MOTION line, 0 when absent
        for number, line in enumerate(lines, start=1):
            if line.strip() == "MOTION":
                self.motion_line = number - 1
                break
            self.words.extend((word, number) for word in line.split())
        self.last_line = self.motion_line if self.motion_line else len(lines)
        self.pos = 0

    def error(self, problem: str, line: int | None = None) -> MotionFormatError:
        if line is None:
            line = self.words[self.pos][1] if self.pos < len(self.words) else self.last_line
        return MotionFormatError(self.source, f"line {line}", problem)

    def next(self, what: str) -> tuple[str, int]:
        if self.pos >= len(self.words):
            raise self.error(f"the HIERARCHY ends early, expected {what}")
        word = self.words[self.pos]
        self.pos += 1
        return word

    def expect(self, word: str) -> int:
        got, line = self.next(repr(word))
        if got != word:
            raise self.error(f"found {got!r}, expected {word!r}", line)
        return line

    def number(self, what: str) -> float:
        got, line = self.next(what)
        try:
            return float(got)
        except ValueError:
            raise self.error(f"found {got!r}, expected {what} (a number)", line) from None

    def peek(self) -> str | None:
        return self.words[self.pos][0] if self.pos < len(self.words) else None


def _read_offset(tokens: _Tokens) -> np.ndarray:
    tokens.expect("OFFSET")
    return np.array([tokens.number(f"OFFSET {axis}") for axis in "xyz"])


def _read_joint(tokens: _Tokens, parent: int, joints: list[_Joint], columns: int) -> int:
    """Read one ROOT/JOINT block (its keyword already consumed); returns the channel count."""
    name, _ = tokens.next("a joint name")
    tokens.expect("{")
    joint = _Joint(name=name, parent=parent, offset=_read_offset(tokens), first_channel=columns)
    index = len(joints)
    joints.append(joint)
    if tokens.peek() == "CHANNELS":
        tokens.next("CHANNELS")
        count_word, line = tokens.next("the channel count")
        if not count_word.isdigit():
            raise tokens.error(f"found {count_word!r}, expected the channel count", line)
        for _ in range(int(count_word)):
            channel, line = tokens.next("a channel name")
            if channel not in POSITION_CHANNELS and channel not in ROTATION_CHANNELS:
                known = [*POSITION_CHANNELS, *ROTATION_CHANNELS]
                raise tokens.error(
                    f"unknown channel {channel!r} on joint {name!r}, expected one of {known}", line
                )
            joint.channels.append(channel)
    columns += len(joint.channels)
    while True:
        word, line = tokens.next("JOINT, End Site or '}'")
        if word == "}":
            return columns
        if word == "JOINT":
            columns = _read_joint(tokens, index, joints, columns)
        elif word == "End":
            tokens.expect("Site")
            tokens.expect("{")
            offset = _read_offset(tokens)
            tokens.expect("}")
            end_name = f"{name}_end"
            taken = {j.name for j in joints}
            suffix = 2
            while end_name in taken:  # a joint with several End Sites
                end_name, suffix = f"{name}_end{suffix}", suffix + 1
            joints.append(_Joint(name=end_name, parent=index, offset=offset, first_channel=columns))
        else:
            raise tokens.error(
                f"found {word!r} in joint {name!r}, expected JOINT, End Site or '}}'"
            )


def _read_header_value(line: str, key: str, number: int, source: str) -> str:
    if not line.startswith(key):
        raise MotionFormatError(source, f"line {number}", f"found {line!r}, expected '{key} ...'")
    return line[len(key) :].strip()


#: The frame times accepted, seconds (10 kHz to one frame in ten seconds).
MIN_FRAME_TIME, MAX_FRAME_TIME = 1e-4, 10.0


def _frame_rate(frame_time: float) -> float:
    """Frames per second from a Frame Time printed with a few digits.

    Files print e.g. 0.0083333 for 1/120 s; snapping to the nearest integer
    rate within the print precision keeps 120 from reading as 120.0005.
    """
    fps = 1.0 / frame_time
    nearest = round(fps)
    return float(nearest) if nearest > 0 and abs(fps - nearest) < 1e-4 * fps else fps


def _parse(path: Path) -> tuple[list[_Joint], np.ndarray, float]:
    """Joints, (T, channels) values and the frame time of a BVH file."""
    source = str(path)
    try:
        text = path.read_text(encoding="utf-8", errors="replace")
    except OSError as err:
        raise MotionFormatError(source, None, f"cannot read the file ({err.strerror})") from None
    lines = text.splitlines()
    tokens = _Tokens(lines, source)
    tokens.expect("HIERARCHY")
    tokens.expect("ROOT")
    joints: list[_Joint] = []
    columns = _read_joint(tokens, -1, joints, 0)
    if tokens.peek() is not None:
        raise tokens.error(f"found {tokens.peek()!r} after the root joint, expected MOTION")
    if not tokens.motion_line:
        raise MotionFormatError(source, f"line {len(lines)}", "the file ends before MOTION")
    num_frames, frame_time, time_line = _motion_header(lines, tokens.motion_line, source)
    values = _frame_values(lines, time_line, num_frames, columns, source)
    return joints, values, frame_time


def _motion_header(lines: list[str], motion_line: int, source: str) -> tuple[int, float, int]:
    """The frame count, the frame time (s) and the 1-based line of 'Frame Time:'."""
    header = [(n + 1, lines[n].strip()) for n in range(motion_line + 1, len(lines))]
    header = [(n, line) for n, line in header if line][:2]
    if len(header) < 2:
        raise MotionFormatError(
            source, f"line {len(lines)}", "the file ends before 'Frames:' and 'Frame Time:'"
        )
    (frames_line, frames_text), (time_line, time_text) = header
    frames_word = _read_header_value(frames_text, "Frames:", frames_line, source)
    time_word = _read_header_value(time_text, "Frame Time:", time_line, source)
    if not frames_word.isdigit():
        raise MotionFormatError(
            source, f"line {frames_line}", f"found {frames_word!r}, expected a frame count"
        )
    try:
        frame_time = float(time_word)
    except ValueError:
        frame_time = float("nan")
    if not np.isfinite(frame_time) or frame_time <= 0:
        raise MotionFormatError(
            source, f"line {time_line}", f"found {time_word!r}, expected a positive frame time"
        )
    if not MIN_FRAME_TIME <= frame_time <= MAX_FRAME_TIME:
        # a frame time of hours (or of nanoseconds) is a broken file; resampled, it
        # would ask for gigabytes
        raise MotionFormatError(
            source,
            f"line {time_line}",
            f"Frame Time {time_word} s, expected {MIN_FRAME_TIME:g} to {MAX_FRAME_TIME:g} s",
        )
    return int(frames_word), frame_time, time_line


def _frame_values(
    lines: list[str], time_line: int, num_frames: int, columns: int, source: str
) -> np.ndarray:
    """The (num_frames, columns) channel values on the lines after 'Frame Time:'."""
    data_lines = [(n, line) for n, line in enumerate(lines[time_line:], start=time_line + 1)]
    data_lines = [(n, line) for n, line in data_lines if line.strip()]
    if len(data_lines) < num_frames:
        raise MotionFormatError(
            source,
            f"line {len(lines)}",
            f"the file ends after {len(data_lines)} of the {num_frames} frames of 'Frames:'",
        )
    if len(data_lines) > num_frames:
        n = data_lines[num_frames][0]
        raise MotionFormatError(
            source, f"line {n}", f"more frame lines than the {num_frames} of 'Frames:'"
        )
    for n, line in data_lines:
        if len(line.split()) != columns:
            raise MotionFormatError(
                source,
                f"line {n}",
                f"{len(line.split())} values, expected {columns} (one per channel)",
            )
    try:
        values = np.array(" ".join(line for _, line in data_lines).split(), dtype=np.float64)
    except ValueError:
        for n, line in data_lines:  # find the bad word's line only when there is one
            for word in line.split():
                try:
                    float(word)
                except ValueError:
                    raise MotionFormatError(
                        source, f"line {n}", f"found {word!r}, expected a number"
                    ) from None
        raise
    values = values.reshape(num_frames, columns)
    if not np.isfinite(values).all():
        bad = int(np.nonzero(~np.isfinite(values).all(axis=1))[0][0])
        raise MotionFormatError(
            source, f"line {data_lines[bad][0]}", "a value is not finite, expected finite numbers"
        )
    return values


def read_bvh(path: str | Path, scale: float = 0.01, up: str = "y") -> Motion:
    """Read a BVH file into joint positions.

    path: the .bvh file. scale: metres per file unit (0.01 for centimetres,
    Bandai-Namco; 0.0254 / 0.45 for the CMU conversions, whose unit is the
    CMU ASF unit of 1/0.45 inch). up: the file's up axis, "y" (most files) or
    "z". Returns a Motion with positions (T, J, 3) in metres in torchhmc's
    z-up world, one joint per ROOT/JOINT and one ``<parent>_end`` per End
    Site, in file order, and fps = 1 / Frame Time.
    """
    path = Path(path)
    if not np.isfinite(scale) or scale <= 0:
        raise InputError(path, "scale", f"{scale!r}, expected metres per file unit > 0")
    if up not in UP_AXES:
        raise InputError(path, "up", f"unknown up axis {up!r}, expected one of {list(UP_AXES)}")
    joints, values, frame_time = _parse(path)
    num_frames = values.shape[0]
    rotations = np.empty((len(joints), num_frames, 3, 3))  # joint to world
    positions = np.empty((len(joints), num_frames, 3))  # file units, file axes
    for index, joint in enumerate(joints):
        local = np.broadcast_to(np.eye(3), (num_frames, 3, 3))
        translation = np.broadcast_to(joint.offset, (num_frames, 3)).copy()
        for k, channel in enumerate(joint.channels):
            column = values[:, joint.first_channel + k]
            if channel in POSITION_CHANNELS:
                translation[:, POSITION_CHANNELS[channel]] = column
            else:
                local = local @ axis_rotations(ROTATION_CHANNELS[channel], np.radians(column))
        if joint.parent < 0:
            rotations[index] = local
            positions[index] = translation
        else:
            parent_rotation = rotations[joint.parent]
            rotations[index] = parent_rotation @ local
            positions[index] = positions[joint.parent] + np.einsum(
                "tij,tj->ti", parent_rotation, translation
            )
    overflow = "values so large that the joint positions overflow, expected mocap values"
    return Motion(
        positions=world_positions(positions, scale, up, path, overflow),
        names=tuple(j.name for j in joints),
        parents=tuple(j.parent for j in joints),
        fps=_frame_rate(frame_time),
        source=str(path),
    )
