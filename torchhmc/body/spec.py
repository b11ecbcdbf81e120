"""The body model as data: read and check a conf/body/*.yaml file.

A :class:`BodySpec` is plain Python (tuples, floats): it says what the model
is. :class:`torchhmc.body.model.BodyModel` turns it into tensors on a device.
Every check names the file and the field of the first problem it finds.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, NoReturn

import yaml

from torchhmc.errors import BodySpecError
from torchhmc.field_checks import is_number
from torchhmc.text_files import parse_text_file

#: The name of the body YAML's `partitions` (the paper's two) among its partition sets.
DEFAULT_PARTITION_SET = "paper"

_AXES = {
    "x": (1.0, 0.0, 0.0),
    "y": (0.0, 1.0, 0.0),
    "z": (0.0, 0.0, 1.0),
    "-x": (-1.0, 0.0, 0.0),
    "-y": (0.0, -1.0, 0.0),
    "-z": (0.0, 0.0, -1.0),
}


def axis_name(axis: tuple[float, float, float]) -> str:
    """The config spelling ("x", "-z", ...) of a unit axis vector."""
    return next(name for name, vector in _AXES.items() if vector == tuple(axis))


@dataclass(frozen=True)
class Dof:
    """One degree of freedom: radians for rotations, metres for translations."""

    name: str
    kind: str  # "rotation" or "translation"
    lower: float
    upper: float

    @property
    def unit(self) -> str:
        return "rad" if self.kind == "rotation" else "m"


@dataclass(frozen=True)
class Cone:
    """A truncated cone along ``axis`` (a unit vector of its segment's frame), metres."""

    axis: tuple[float, float, float]
    length: float
    radius_start: float
    radius_end: float


@dataclass(frozen=True)
class Segment:
    """A rigid segment: its frame sits at ``origin`` (metres, parent frame) and turns
    by the ``rotation`` DOFs in order, each about a signed axis of its own frame."""

    name: str
    parent: int  # index into BodySpec.segments, -1 for the root
    origin: tuple[float, float, float]
    translation: tuple[int, ...]  # DOF indices for x, y, z, or () when fixed
    rotation: tuple[tuple[int, tuple[float, float, float]], ...]  # (DOF index, axis)
    cone: Cone
    at_parent_end: bool = False  # origin was given as "end": it follows the parent's length


@dataclass(frozen=True)
class Point:
    """A named point fixed to a segment, in that segment's frame, metres:
    ``along`` metres along the cone axis plus ``offset``; ``at_end`` when the
    point was given as the cone's end (it follows the cone's length)."""

    name: str
    segment: int
    along: float
    offset: tuple[float, float, float]
    at_end: bool = False

    def local(self, cone: Cone) -> tuple[float, float, float]:
        """The point in its segment's frame, metres, on a cone of this segment."""
        along = cone.length if self.at_end else self.along
        return tuple(a * along + o for a, o in zip(cone.axis, self.offset, strict=True))  # type: ignore[return-value]


@dataclass(frozen=True)
class BodySpec:
    """A whole body model: DOFs, a segment tree in topological order, named points,
    evaluation joints, skin points, partitions and a neutral pose."""

    name: str
    source: str
    dofs: tuple[Dof, ...]
    segments: tuple[Segment, ...]
    points: tuple[Point, ...]
    evaluation_joints: tuple[int, ...]  # indices into points
    skin_points: tuple[int, ...]  # indices into points
    partitions: tuple[tuple[str, tuple[int, ...]], ...]  # (name, DOF indices) in filter order
    neutral_pose: tuple[float, ...]  # (D,) radians and metres
    # Every partition set by name, "paper" (the YAML's ``partitions``) first, and the
    # name of the set ``partitions`` holds now (see with_partition_set).
    partition_sets: tuple[tuple[str, tuple[tuple[str, tuple[int, ...]], ...]], ...] = ()
    partition_set: str = DEFAULT_PARTITION_SET

    @property
    def partition_set_names(self) -> tuple[str, ...]:
        return tuple(name for name, _ in self.partition_sets) or (DEFAULT_PARTITION_SET,)

    def with_partition_set(self, name: str) -> BodySpec:
        """The same body whose ``partitions`` are the set ``name`` (``partition_sets``
        in the YAML; "paper" is its ``partitions``), so that the likelihood's
        partition-aware scoring and a filter's stages follow that set."""
        if name == self.partition_set:
            return self
        for known, parts in self.partition_sets:
            if known == name:
                return replace(self, partitions=parts, partition_set=name)
        raise BodySpecError(
            self.source,
            "partition_sets",
            f"no partition set {name!r}, expected one of {list(self.partition_set_names)}",
        )

    @property
    def root_segment(self) -> Segment:
        """The segment without a parent (the torso)."""
        return next(s for s in self.segments if s.parent < 0)

    @property
    def root_heading_dof(self) -> int | None:
        """The root's first rotation about the world vertical (z), the heading; None if none."""
        rotations = self.root_segment.rotation
        return next((dof for dof, axis in rotations if axis == (0.0, 0.0, 1.0)), None)

    @property
    def root_dofs(self) -> tuple[int, ...]:
        """The DOFs of the root segment (its translation and rotation: the torso's pose)."""
        root = self.root_segment
        return (*root.translation, *(dof for dof, _ in root.rotation))

    @property
    def dof_names(self) -> tuple[str, ...]:
        return tuple(d.name for d in self.dofs)

    @property
    def segment_names(self) -> tuple[str, ...]:
        return tuple(s.name for s in self.segments)

    @property
    def point_names(self) -> tuple[str, ...]:
        return tuple(p.name for p in self.points)

    @property
    def evaluation_joint_names(self) -> tuple[str, ...]:
        return tuple(self.points[i].name for i in self.evaluation_joints)

    def dof_index(self, name: str) -> int:
        return self.dof_names.index(name)

    def segments_placed_by(self, partition: int) -> tuple[int, ...]:
        """Segments whose pose is fixed once partitions ``0..partition`` are drawn:
        every DOF on the path from the segment up to the root belongs to them."""
        owned = {i for _, dofs in self.partitions[: partition + 1] for i in dofs}
        placed = []
        for index in range(len(self.segments)):
            chain, ok = index, True
            while chain >= 0:
                seg = self.segments[chain]
                used = set(seg.translation) | {dof for dof, _ in seg.rotation}
                ok = ok and used <= owned
                chain = seg.parent
            if ok:
                placed.append(index)
        return tuple(placed)

    def point_local(self, index: int) -> tuple[float, float, float]:
        """Named point ``index`` in its segment's frame, metres."""
        point = self.points[index]
        return point.local(self.segments[point.segment].cone)

    def resized(
        self,
        lengths: Mapping[str, float] | None = None,
        origins: Mapping[str, tuple[float, float, float]] | None = None,
    ) -> BodySpec:
        """The same model with other cone lengths (metres, by segment name) and
        segment origins (metres in the parent frame). Children attached at a
        parent's end follow it; points given as a cone's end follow it, and
        other points along a resized cone keep their fraction of its length."""
        lengths, origins = dict(lengths or {}), dict(origins or {})
        for name in [*lengths, *origins]:
            if name not in self.segment_names:
                raise BodySpecError(self.source, f"segments.{name}", "unknown segment")
        segments: list[Segment] = []
        for seg in self.segments:
            cone = replace(seg.cone, length=float(lengths.get(seg.name, seg.cone.length)))
            origin = seg.origin
            if seg.name in origins:
                origin = tuple(float(v) for v in origins[seg.name])  # type: ignore[assignment]
            elif seg.at_parent_end:
                parent = segments[seg.parent].cone
                origin = tuple(a * parent.length for a in parent.axis)  # type: ignore[assignment]
            segments.append(replace(seg, cone=cone, origin=origin))
        points = []
        for point in self.points:
            old, new = self.segments[point.segment].cone.length, segments[point.segment].cone.length
            along = new if point.at_end else point.along * new / old
            points.append(replace(point, along=along))
        return replace(self, segments=tuple(segments), points=tuple(points))

    def scaled(self, factor: float) -> BodySpec:
        """The same model ``factor`` times as large: every cone's length and radii,
        every segment origin and point offset, and the neutral pose's root translation (so that it
        still stands on the floor). Angles and limits stay as they are."""
        if not math.isfinite(factor) or factor <= 0:
            raise BodySpecError(self.source, "scale", f"got {factor!r}, expected a number > 0")
        body = self.resized(
            lengths={s.name: s.cone.length * factor for s in self.segments},
            origins={
                s.name: tuple(v * factor for v in s.origin)  # type: ignore[misc]
                for s in self.segments
                if not s.at_parent_end
            },
        )
        segments = tuple(
            replace(
                s,
                cone=replace(
                    s.cone,
                    radius_start=s.cone.radius_start * factor,
                    radius_end=s.cone.radius_end * factor,
                ),
            )
            for s in body.segments
        )
        points = tuple(
            replace(p, offset=tuple(v * factor for v in p.offset))  # type: ignore[arg-type]
            for p in body.points
        )
        neutral = list(self.neutral_pose)
        for dof in self.root_segment.translation:
            neutral[dof] *= factor
        return replace(body, segments=segments, points=points, neutral_pose=tuple(neutral))

    def pose_from_dict(
        self,
        values: dict[str, float],
        degrees: bool = True,
        source: str | Path | None = None,
        prefix: str = "pose.",
    ) -> list[float]:
        """A full pose (D,) from the neutral pose with the named DOFs replaced.

        Rotation values are degrees when ``degrees`` (as in config files), else radians.
        An unknown DOF is refused naming ``source`` (the file the values came from; by
        default this body's file) and ``prefix + name``.
        """
        pose = list(self.neutral_pose)
        for name, value in values.items():
            if name not in self.dof_names:
                raise BodySpecError(
                    self.source if source is None else source,
                    f"{prefix}{name}",
                    f"unknown DOF of the body {self.name}, expected one of {list(self.dof_names)}",
                )
            dof = self.dofs[self.dof_index(name)]
            scale = math.pi / 180.0 if degrees and dof.kind == "rotation" else 1.0
            pose[self.dof_index(name)] = float(value) * scale
        return pose


def load_body_spec(path: str | Path) -> BodySpec:
    """Read and check a body model YAML file (see conf/body/cones22.yaml)."""
    path = Path(path)
    try:
        raw = parse_text_file(path, yaml.safe_load, "YAML", yaml.YAMLError, BodySpecError)
    except FileNotFoundError:
        raise BodySpecError(path, None, "file not found") from None
    if not isinstance(raw, dict):
        raise BodySpecError(path, None, "expected a mapping at the top level")
    return parse_body_spec(raw, str(path))


def _need(raw: dict[str, Any], key: str, source: str, where: str) -> Any:
    if key not in raw:
        raise BodySpecError(source, f"{where}{key}", "missing")
    return raw[key]


def _vector(value: Any, source: str, field: str) -> tuple[float, float, float]:
    if not (isinstance(value, list | tuple) and len(value) == 3):
        raise BodySpecError(source, field, f"got {value!r}, expected a list of 3 numbers")
    try:
        return (float(value[0]), float(value[1]), float(value[2]))
    except (TypeError, ValueError):
        raise BodySpecError(source, field, f"got {value!r}, expected numbers") from None


def _axis(value: Any, source: str, field: str) -> tuple[float, float, float]:
    if value not in _AXES:
        raise BodySpecError(source, field, f"got {value!r}, expected one of {sorted(_AXES)}")
    return _AXES[value]


def _parse_dofs(raw: list[Any], source: str) -> list[Dof]:
    dofs: list[Dof] = []
    for i, entry in enumerate(raw):
        where = f"dofs[{i}]."
        if not isinstance(entry, dict):
            raise BodySpecError(source, f"dofs[{i}]", "expected a mapping with name, kind, limits")
        name = str(_need(entry, "name", source, where))
        kind = _need(entry, "kind", source, where)
        if kind not in ("rotation", "translation"):
            raise BodySpecError(
                source, f"{where}kind", f"got {kind!r}, expected rotation or translation"
            )
        key, scale = ("limits_deg", math.pi / 180.0) if kind == "rotation" else ("limits_m", 1.0)
        limits = _need(entry, key, source, where)
        if not (isinstance(limits, list | tuple) and len(limits) == 2):
            raise BodySpecError(source, f"{where}{key}", "expected [lower, upper]")
        if not all(is_number(v) for v in limits):
            raise BodySpecError(source, f"{where}{key}", f"got {limits!r}, expected two numbers")
        lower, upper = float(limits[0]), float(limits[1])
        if lower > upper:
            raise BodySpecError(
                source, f"{where}{key}", f"lower {lower} > upper {upper}, expected lower <= upper"
            )
        if name in {d.name for d in dofs}:
            raise BodySpecError(source, f"{where}name", f"DOF {name!r} defined twice")
        dofs.append(Dof(name, kind, lower * scale, upper * scale))
    return dofs


def _topological_order(raw: list[dict[str, Any]], source: str) -> list[int]:
    """Order of the raw segments so that parents come first; rejects cycles."""
    names = [str(s.get("name")) for s in raw]
    parents: dict[str, str | None] = {}
    for i, seg in enumerate(raw):
        parent = seg.get("parent")
        if parent is not None and parent not in names:
            raise BodySpecError(
                source,
                f"segments[{i}].parent",
                f"unknown parent {parent!r}, expected null or one of {names}",
            )
        parents[names[i]] = parent
    for i, name in enumerate(names):
        seen = [name]
        node = parents[name]
        while node is not None:
            if node in seen:
                cycle = " -> ".join([*seen, node])
                raise BodySpecError(
                    source, f"segments[{i}].parent", f"cycle {cycle}, expected a tree"
                )
            seen.append(node)
            node = parents[node]
    roots = [n for n, p in parents.items() if p is None]
    if len(roots) != 1:
        raise BodySpecError(
            source,
            "segments",
            f"found {len(roots)} roots {roots}, expected exactly one parent: null",
        )
    order: list[int] = []
    placed: set[str | None] = {None}
    while len(order) < len(names):
        for i, name in enumerate(names):
            if i not in order and parents[name] in placed:
                order.append(i)
                placed.add(name)
    return order


def parse_body_spec(raw: dict[str, Any], source: str = "<body spec>") -> BodySpec:
    """Check a body model given as a mapping (the parsed YAML) and build its spec."""
    if not isinstance(raw, dict):
        raise BodySpecError(source, None, f"got {type(raw).__name__}, expected a mapping")
    try:
        return _parse_body_spec(raw, source)
    except BodySpecError:
        raise
    except (TypeError, ValueError, AttributeError) as exc:
        # a string or a list where a number or a mapping belongs, deep in the file
        raise BodySpecError(source, None, f"malformed: {exc}") from None


def _parse_body_spec(raw: dict[str, Any], source: str) -> BodySpec:
    reader = _SpecReader(source, tuple(_parse_dofs(_need(raw, "dofs", source, ""), source)))
    segments = reader.segments(_need(raw, "segments", source, ""))
    points = reader.points(_need(raw, "points", source, "") or {}, segments)
    point_names = [p.name for p in points]
    partitions = reader.partitions(_need(raw, "partitions", source, ""), "partitions")
    spec = BodySpec(
        name=str(raw.get("name", "body")),
        source=source,
        dofs=reader.dofs,
        segments=segments,
        points=points,
        evaluation_joints=reader.point_list(raw, "evaluation_joints", point_names),
        skin_points=reader.point_list(raw, "skin_points", point_names),
        partitions=partitions,
        neutral_pose=reader.neutral_pose(raw.get("neutral_pose") or {}),
        partition_sets=reader.partition_sets(raw.get("partition_sets") or {}, partitions),
    )
    reader.check_stages(spec)
    return spec


@dataclass(frozen=True)
class _SpecReader:
    """The checks of one body file's parts, each error naming ``source`` and the field."""

    source: str
    dofs: tuple[Dof, ...]

    @property
    def dof_names(self) -> list[str]:
        return [d.name for d in self.dofs]

    def fail(self, field: str | None, message: str) -> NoReturn:
        raise BodySpecError(self.source, field, message)

    def dof(self, name: Any, field: str) -> int:
        if name not in self.dof_names:
            self.fail(field, f"unknown DOF {name!r}, expected one of {self.dof_names}")
        return self.dof_names.index(name)

    def segments(self, raw_segments: Any) -> tuple[Segment, ...]:
        """The segments, parents first; every DOF moves exactly one of them."""
        if not isinstance(raw_segments, list) or not raw_segments:
            self.fail("segments", "expected a non-empty list")
        for i, seg in enumerate(raw_segments):
            if not isinstance(seg, dict):
                self.fail(f"segments[{i}]", "expected a mapping")
            _need(seg, "name", self.source, f"segments[{i}].")
        order = _topological_order(raw_segments, self.source)
        names = [str(raw_segments[i]["name"]) for i in order]
        used: dict[int, str] = {}
        segments: list[Segment] = []
        for i in order:
            segment = self.segment(raw_segments[i], f"segments[{i}].", names, segments)
            for index in [*segment.translation, *(d for d, _ in segment.rotation)]:
                if index in used:
                    self.fail(
                        f"segments[{i}]",
                        f"DOF {self.dof_names[index]!r} already used by {used[index]}",
                    )
                used[index] = segment.name
            segments.append(segment)
        unused = [n for i, n in enumerate(self.dof_names) if i not in used]
        if unused:
            self.fail("dofs", f"DOFs {unused} move no segment")
        return tuple(segments)

    def segment(
        self, seg: dict[str, Any], where: str, names: list[str], placed: list[Segment]
    ) -> Segment:
        """One segment; ``placed`` holds the segments before it (its parent among them)."""
        cone = self.cone(_need(seg, "cone", self.source, where), f"{where}cone.")
        parent = -1 if seg.get("parent") is None else names.index(seg["parent"])
        origin_raw = seg.get("origin", [0.0, 0.0, 0.0])
        if origin_raw == "end":
            if parent < 0:
                self.fail(f"{where}origin", "'end' needs a parent segment")
            parent_cone = placed[parent].cone
            origin = tuple(a * parent_cone.length for a in parent_cone.axis)
        else:
            origin = _vector(origin_raw, self.source, f"{where}origin")
        translation = tuple(
            self.dof(n, f"{where}translation[{k}]")
            for k, n in enumerate(seg.get("translation", []))
        )
        if translation and len(translation) != 3:
            self.fail(f"{where}translation", "expected 3 DOF names (x, y, z)")
        rotation = []
        for k, item in enumerate(seg.get("rotation", [])):
            if not (isinstance(item, list | tuple) and len(item) == 2):
                self.fail(f"{where}rotation[{k}]", "expected [dof_name, axis]")
            rotation.append(
                (
                    self.dof(item[0], f"{where}rotation[{k}]"),
                    _axis(item[1], self.source, f"{where}rotation[{k}]"),
                )
            )
        for index in translation:
            if self.dofs[index].kind != "translation":
                self.fail(f"{where}translation", f"{self.dof_names[index]} is a rotation")
        for index, _ in rotation:
            if self.dofs[index].kind != "rotation":
                self.fail(f"{where}rotation", f"{self.dof_names[index]} is a translation")
        return Segment(
            names[len(placed)],
            parent,
            origin,
            translation,
            tuple(rotation),
            cone,
            origin_raw == "end",
        )

    def cone(self, cone_raw: Any, where: str) -> Cone:
        cone = Cone(
            axis=_axis(_need(cone_raw, "axis", self.source, where), self.source, f"{where}axis"),
            length=float(_need(cone_raw, "length", self.source, where)),
            radius_start=float(_need(cone_raw, "radius_start", self.source, where)),
            radius_end=float(_need(cone_raw, "radius_end", self.source, where)),
        )
        for key in ("length", "radius_start", "radius_end"):
            if not getattr(cone, key) > 0:
                self.fail(f"{where}{key}", "expected a positive number")
        return cone

    def points(
        self, raw_points: dict[str, Any], segments: tuple[Segment, ...]
    ) -> tuple[Point, ...]:
        names = [s.name for s in segments]
        points: list[Point] = []
        for name, entry in raw_points.items():
            where = f"points.{name}."
            seg_name = _need(entry, "segment", self.source, where)
            if seg_name not in names:
                self.fail(
                    f"{where}segment", f"unknown segment {seg_name!r}, expected one of {names}"
                )
            segment = segments[names.index(seg_name)]
            along = entry.get("along", 0.0)
            at_end = along == "end"
            along = segment.cone.length if at_end else float(along)
            offset = _vector(entry.get("offset", [0.0, 0.0, 0.0]), self.source, f"{where}offset")
            points.append(Point(str(name), names.index(seg_name), along, offset, at_end))
        return tuple(points)

    def point_list(self, raw: dict[str, Any], key: str, point_names: list[str]) -> tuple[int, ...]:
        listed = _need(raw, key, self.source, "")
        for k, n in enumerate(listed):
            if n not in point_names:
                self.fail(f"{key}[{k}]", f"unknown point {n!r}, expected one of {point_names}")
        return tuple(point_names.index(n) for n in listed)

    def partitions(self, entry: Any, field: str) -> tuple[tuple[str, tuple[int, ...]], ...]:
        """A partition of the DOFs: named groups that hold every DOF exactly once."""
        if not isinstance(entry, dict) or not entry:
            self.fail(field, "expected a mapping of partition name to DOF names")
        parts = []
        seen_in_partitions: list[int] = []
        for name, members in entry.items():
            if not isinstance(members, list):
                self.fail(f"{field}.{name}", "expected a list of DOF names")
            indices = tuple(self.dof(n, f"{field}.{name}") for n in members)
            parts.append((str(name), indices))
            seen_in_partitions.extend(indices)
        if sorted(seen_in_partitions) != list(range(len(self.dofs))):
            missing = [n for i, n in enumerate(self.dof_names) if i not in seen_in_partitions]
            self.fail(field, f"must hold every DOF exactly once; missing {missing} or repeated")
        return tuple(parts)

    def partition_sets(
        self, sets_raw: Any, partitions: tuple[tuple[str, tuple[int, ...]], ...]
    ) -> tuple[tuple[str, tuple[tuple[str, tuple[int, ...]], ...]], ...]:
        if not isinstance(sets_raw, dict):
            self.fail("partition_sets", "expected a mapping of set name to partitions")
        if DEFAULT_PARTITION_SET in sets_raw:
            self.fail(
                f"partition_sets.{DEFAULT_PARTITION_SET}",
                "reserved: the name of `partitions`, expected another name",
            )
        return (
            (DEFAULT_PARTITION_SET, partitions),
            *(
                (str(name), self.partitions(entry, f"partition_sets.{name}"))
                for name, entry in sets_raw.items()
            ),
        )

    def neutral_pose(self, raw_neutral: dict[str, Any]) -> tuple[float, ...]:
        neutral = [0.0] * len(self.dofs)
        for name, value in raw_neutral.items():
            neutral[self.dof(name, f"neutral_pose.{name}")] = float(value)
        return tuple(neutral)

    def check_stages(self, spec: BodySpec) -> None:
        """Every partition set places a segment at stage 0; the neutral pose is within limits."""
        for name, parts in spec.partition_sets:
            # The partition-aware likelihood scores, at stage 0, the segments it places.
            if not replace(spec, partitions=parts).segments_placed_by(0):
                field = "partitions" if name == DEFAULT_PARTITION_SET else f"partition_sets.{name}"
                self.fail(
                    f"{field}.{parts[0][0]}",
                    "places no segment"
                    " (the root segment's DOFs must all be in the first partition)",
                )
        for i, (value, d) in enumerate(zip(spec.neutral_pose, spec.dofs, strict=True)):
            if not d.lower <= value <= d.upper:
                self.fail(f"neutral_pose.{self.dof_names[i]}", "outside the DOF's limits")
