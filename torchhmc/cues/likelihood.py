"""The likelihood p(z | x): the weighted sum of the registered cues' costs, batched.

``log p = -sharpness * sum_cue(weight_cue * cost_cue)`` over the active cues
(weight > 0) of torchhmc.cues.registry: the paper's three (silhouette, dual,
skin) and torchhmc's edge cue (off unless its weight is > 0), each cost in
[0, 1] (0: the cue is fully explained). One call scores a whole (R, N, D)
particle tensor against every camera; the only Python loops are over blocks
of poses (bounding memory), the cues, and the kernel calls their reads need
(one for the shipped cues). Nothing here names a cue: each one declares its
layers, its kernel reads and its cost (registry.py).

Partition-aware: ``partition=m`` scores only the segments that partitions
0..m place (the torso after the first, everything after the last), as the
partitioned filters' intermediate likelihoods need.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, fields
from itertools import zip_longest
from typing import Any

import torch

from torchhmc.body.geometry import (
    ProjectedAxes,
    cone_images,
    hidden_by_others,
    project_axes,
    stratified_pattern,
)
from torchhmc.body.model import BodyModel, Kinematics
from torchhmc.camera.rig import Rig
from torchhmc.cues.backends import BACKEND_NAMES, select_backend
from torchhmc.cues.counts import PLACEMENTS, SampleCounts, SampleScene
from torchhmc.cues.masks import MaskLookup
from torchhmc.cues.registry import (
    Block,
    Cue,
    check_value,
    cue_types,
    default_cues,
    parse_cue,
)
from torchhmc.errors import InputError
from torchhmc.field_checks import boolean, check_fields, checked, integer, number, one_of
from torchhmc.observe.observation import LAYERS, Observation


@dataclass(frozen=True)
class CueSettings:
    """The cues (every registered one, with its own settings: weight 0 turns one off;
    the edge cue is off by default) and what they share: the sharpness that scales
    their weighted sum into a log-likelihood, the sample pattern per segment (along
    × across), hidden part removal on or off, where the pattern is placed
    ("image": from the projected axis, or "world": every point projected; see
    torchhmc.body.geometry.project_cones), how many poses one block holds, and which
    backend of the sample-counts kernel runs ("auto", "numba", "torch" or
    "torch-compile": torchhmc/cues/backends.py). Made from conf/cues by
    :func:`cue_settings`, which checks every value."""

    cues: tuple[Cue, ...] = field(default_factory=default_cues)
    sharpness: float = checked(number(above=0), 30.0)
    pattern_along: int = checked(integer(minimum=1), 5)
    pattern_across: int = checked(integer(minimum=1), 4)
    hidden_parts: bool = checked(boolean(), True)
    placement: str = checked(one_of(PLACEMENTS), "image")
    block: int = checked(integer(minimum=1), 1024)
    backend: str = checked(one_of(BACKEND_NAMES), "auto")

    def __post_init__(self) -> None:
        check_fields(self, None, "cues.")

    def __getitem__(self, name: str) -> Cue:
        """The cue called ``name`` (a KeyError if these settings have none)."""
        for cue in self.cues:
            if cue.name == name:
                return cue
        raise KeyError(name)

    def with_cue(self, name: str, **knobs: Any) -> CueSettings:
        """These settings with the cue ``name``'s knobs changed (in code; conf/cues goes
        through :func:`cue_settings`, which checks them)."""
        self[name]  # a KeyError for a cue these settings lack
        cues = tuple(
            dataclasses.replace(cue, **knobs) if cue.name == name else cue for cue in self.cues
        )
        return dataclasses.replace(self, cues=cues)

    @property
    def active(self) -> tuple[Cue, ...]:
        """The cues that score (weight > 0), in the registry's order."""
        return tuple(cue for cue in self.cues if cue.active)

    @property
    def layers(self) -> frozenset[str]:
        """The observation layers the active cues need (what the observer must build)."""
        return frozenset().union(*(cue.layers() for cue in self.active))


#: The settings every cue shares (the keys of conf/cues that are no cue's).
SHARED = tuple(f.name for f in fields(CueSettings) if f.name != "cues")


def cue_settings(raw: Mapping[str, Any], source: str = "conf/cues") -> CueSettings:
    """Checked settings from a plain mapping (a conf/cues/*.yaml group).

    A key is a shared setting (:data:`SHARED`), a registered cue's name (a number:
    its weight; a mapping: its knobs, ``{weight: 1.0, method: area}``), or one of a
    cue's flat keys (``dual_method``, ``skin_hidden``, ...: ``Cue.flat``). Anything
    else, or a bad value, is a one-line InputError naming the key as written.
    """
    types = cue_types()
    flat = {key: (cls, knob) for cls in types.values() for key, knob in cls.flat.items()}
    shared = {f.name: f for f in fields(CueSettings) if f.name != "cues"}
    given: dict[str, dict[str, tuple[Any, str]]] = {name: {} for name in types}
    values: dict[str, Any] = {}
    for key, value in raw.items():
        if key in shared:
            values[key] = check_value(shared[key], value, source, f"cues.{key}")
        elif key in types:
            if isinstance(value, Mapping):
                for knob, v in value.items():
                    given[key][str(knob)] = (v, f"cues.{key}.{knob}")
            else:
                given[key]["weight"] = (value, f"cues.{key}")
        elif key in flat:
            cls, knob = flat[key]
            given[cls.name][knob] = (value, f"cues.{key}")
        else:
            expected = [*shared, *types, *flat]
            raise InputError(
                source,
                f"cues.{key}",
                f"unknown key (no such setting or registered cue), expected one of {expected}",
            )
    cues = tuple(parse_cue(cls, given[name], source) for name, cls in types.items())
    settings = CueSettings(cues=cues, **values)
    # Every particle would score the same: a tracker that only diffuses.
    if not settings.active:
        names = list(types)
        listed = ", ".join(names[:-1]) + f" and {names[-1]}" if len(names) > 1 else names[0]
        raise InputError(
            source, "cues", f"the weights {listed} are all 0, expected at least one > 0"
        )
    return settings


def check_layers(
    settings: CueSettings, provides: frozenset[str], by: str, source: str = "cues"
) -> None:
    """An InputError naming the first active cue that needs a layer missing from
    ``provides`` (what an observer makes, or an observation holds; ``by`` says which
    in the message), and how to get that layer (torchhmc.observe.observation.LAYERS)."""
    for cue in settings.active:
        for layer in sorted(cue.layers() - provides):
            hint = LAYERS.get(layer, f"no observer makes it, expected one of {list(LAYERS)}")
            raise InputError(
                source,
                f"cues.{cue.name}",
                f"needs the observation layer {layer!r}, which {by} lacks ({hint})",
            )


@dataclass(frozen=True)
class PreparedObservation:
    """An observation in the form the cues read.

    layers: the image layers by name (MaskLookup, (C, H, W) uint8: "silhouette"
    the mask, "edges" the edge strength, torchhmc.observe.edges) that the kernel
    reads; provides: every layer this observation has (image or not, names of
    torchhmc.observe.observation.LAYERS); silhouette_area: (C,) pixel counts;
    foreground_samples: (C, M, 2) silhouette pixels and foreground_valid (C, M)
    (observe.Observation's, in the poses' dtype), or None where not made;
    blob_centres: (C, B, 2) pixels, blob_valid (C, B); present: (C,)
    cameras with an image; skin_enabled: whether skin blobs were looked for.
    interrupt: asked before each block of poses after the first (None: never);
    True raises :class:`ScoringInterrupted` (a caller's way to end a long frame,
    e.g. 100 000 runs, on Ctrl-C without waiting for all of it).
    """

    layers: Mapping[str, MaskLookup]
    provides: frozenset[str]
    silhouette_area: torch.Tensor
    foreground_samples: torch.Tensor | None
    foreground_valid: torch.Tensor | None
    blob_centres: torch.Tensor
    blob_valid: torch.Tensor
    present: torch.Tensor
    skin_enabled: bool
    interrupt: Callable[[], bool] | None = None

    @classmethod
    def from_observation(
        cls, obs: Observation, device: torch.device | str, dtype: torch.dtype
    ) -> PreparedObservation:
        obs = obs.to(device)
        present = obs.present
        silhouette = obs.silhouette & present[:, None, None]
        layers = {"silhouette": MaskLookup.from_masks(silhouette)}
        if obs.edges is not None:
            layers["edges"] = MaskLookup.from_masks(obs.edges)
        has_samples = obs.foreground_samples is not None and obs.foreground_valid is not None
        provides = {*layers, "skin_blobs"}  # blobs: none found is an answer too
        if has_samples:
            provides.add("foreground_samples")
        return cls(
            layers=layers,
            provides=frozenset(provides),
            silhouette_area=silhouette.flatten(1).sum(-1).to(dtype),
            foreground_samples=obs.foreground_samples.to(dtype) if has_samples else None,
            foreground_valid=obs.foreground_valid & present[:, None] if has_samples else None,
            blob_centres=obs.blob_centres.to(dtype),
            blob_valid=obs.blob_valid & present[:, None] & obs.skin_enabled,
            present=present,
            skin_enabled=obs.skin_enabled,
        )


class ScoringInterrupted(Exception):
    """Scoring stopped between two blocks of poses: the observation's ``interrupt``
    said so (the scores of that call are not made)."""


class Likelihood:
    """Scores poses against one frame's observation; see the module docstring."""

    def __init__(self, model: BodyModel, rig: Rig, settings: CueSettings | None = None) -> None:
        self.model, self.settings = model, settings or CueSettings()
        self.rig = rig.to(model.device, model.lower.dtype)
        # the kernel calls the settings ask for, derived once (the settings are frozen)
        self._kernel_calls = self._calls()
        s = self.settings
        self.pattern = stratified_pattern(
            s.pattern_along, s.pattern_across, model.lower.dtype, model.device
        )
        spec = model.spec
        self._segments = [
            torch.tensor(spec.segments_placed_by(m), device=model.device)
            for m in range(len(spec.partitions))
        ]
        self._skin_points = [
            torch.tensor(
                [
                    p
                    for p in spec.skin_points
                    if spec.points[p].segment in spec.segments_placed_by(m)
                ],
                dtype=torch.long,
                device=model.device,
            )
            for m in range(len(spec.partitions))
        ]
        # Where each skin point sits among its partition's segments: (slot, row) of the
        # per-segment point grid the occlusion test takes (at most one point per row here).
        self._skin_slots = [
            self._slots(self._segments[m], points) for m, points in enumerate(self._skin_points)
        ]

    def _slots(self, segments: torch.Tensor, points: torch.Tensor) -> tuple[torch.Tensor, int]:
        """For skin points (P,) on ``segments`` (S',): each point's flat index into an
        (S', K') grid of points per segment, and K'."""
        spec = self.model.spec
        rows = [segments.tolist().index(spec.points[p].segment) for p in points.tolist()]
        slot, used = [], {}
        for row in rows:
            slot.append(used.get(row, 0))
            used[row] = slot[-1] + 1
        width = max(used.values(), default=1)
        flat = torch.tensor([r * width + k for r, k in zip(rows, slot, strict=True)])
        return flat.to(device=self.model.device, dtype=torch.long), width

    def skin_points_visible(
        self,
        kin: Kinematics,
        pixels: torch.Tensor,
        depth: torch.Tensor,
        m: int,
        axes: ProjectedAxes | None = None,
    ) -> torch.Tensor:
        """(..., C, P) bool: each skin point of partition ``m`` (pixels (..., C, P, 2), depth
        (..., C, P) metres) in front of the camera and not behind another segment's surface
        (closed-form hidden part removal, torchhmc.body.geometry.hidden_by_others, with
        the segments partitions 0..m place as occluders; a point's own segment never hides
        it). ``axes``: the segments' projected axes when the caller has them already."""
        flat, width = self._skin_slots[m]
        if axes is None:
            axes = project_axes(self.model, kin, self.rig, self._segments[m])
        images = cone_images(axes.axis_pixels, axes.axis_depth, axes.radius_pixels, axes.cap_pixels)
        lead, segments = pixels.shape[:-2], self._segments[m].numel()
        # Empty slots sit far outside every image, so they are never inside a cone.
        grid = pixels.new_full((*lead, segments * width, 2), -1e9)
        grid[..., flat, :] = pixels
        grid_depth = depth.new_zeros((*lead, segments * width))
        grid_depth[..., flat] = depth
        hidden = hidden_by_others(
            grid.reshape(*lead, segments, width, 2),
            grid_depth.reshape(*lead, segments, width),
            images,
            axes.radius_metres,
        )
        return ~hidden.reshape(*lead, segments * width)[..., flat] & (depth > 0)

    @property
    def num_partitions(self) -> int:
        return len(self._segments)

    @property
    def layers(self) -> frozenset[str]:
        """The observation layers its active cues need (the tracker asks the observer
        for these)."""
        return self.settings.layers

    def segments(self, m: int) -> torch.Tensor:
        """(S',) long, the segments partitions 0..m place (the ones scored)."""
        return self._segments[m]

    def prepare(self, obs: Observation) -> PreparedObservation:
        return PreparedObservation.from_observation(obs, self.model.device, self.model.lower.dtype)

    def costs(
        self, poses: torch.Tensor, obs: PreparedObservation, partition: int | None = None
    ) -> dict[str, torch.Tensor]:
        """Each cue's cost (...,) in [0, 1] for poses (..., D), radians and metres (0
        for the cues that are off)."""
        m = self.num_partitions - 1 if partition is None else partition
        if not 0 <= m < self.num_partitions:
            raise ValueError(
                f"partition {partition}: expected 0..{self.num_partitions - 1} or None"
            )
        check_layers(self.settings, obs.provides, "this observation")
        lead = poses.shape[:-1]
        flat = poses.reshape(-1, poses.shape[-1])
        blocks = []
        for i in range(0, flat.shape[0], self.settings.block):
            if i and obs.interrupt is not None and obs.interrupt():
                raise ScoringInterrupted(f"after {i} of {flat.shape[0]} poses")
            blocks.append(self._block_costs(flat[i : i + self.settings.block], obs, m))
        return {
            cue.name: torch.cat([b[cue.name] for b in blocks]).reshape(lead)
            for cue in self.settings.cues
        }

    def __call__(
        self, poses: torch.Tensor, obs: PreparedObservation, partition: int | None = None
    ) -> torch.Tensor:
        """log p(z | x) (...,) of poses (..., D); ``partition`` as in the module docstring."""
        s = self.settings
        cost = self.costs(poses, obs, partition)
        total: torch.Tensor | None = None
        for cue in s.active:  # in the registry's order: the same sum, term by term
            term = cue.weight * cost[cue.name]
            total = term if total is None else total + term
        if total is None:  # no cue on (cue_settings refuses that; settings made in code may)
            total = poses.new_zeros(poses.shape[:-1])
        return -s.sharpness * total

    def _calls(self) -> list[tuple[str | None, tuple[str, int] | None, bool]]:
        """The kernel calls the active cues' reads need: each an interior layer, an
        outline (layer, points per side) and whether it projects the skin points.
        Distinct interior layers need a call each (and so do outlines); a call reads
        one of each, so the shipped cues share one, and none is made where no cue
        reads the kernel."""
        reads = [cue.reads() for cue in self.settings.active]
        interiors = list(dict.fromkeys(r.interior for r in reads if r.interior is not None))
        outlines = list(
            dict.fromkeys((r.outline, r.outline_points) for r in reads if r.outline is not None)
        )
        skin = any(r.skin for r in reads)
        pairs = list(zip_longest(interiors, outlines)) or ([(None, None)] if skin else [])
        return [(inner, outer, skin and i == 0) for i, (inner, outer) in enumerate(pairs)]

    def _block_costs(
        self, poses: torch.Tensor, obs: PreparedObservation, m: int
    ) -> dict[str, torch.Tensor]:
        s = self.settings
        backend = select_backend(s.backend, poses)
        calls: dict[tuple[str, Any], SampleCounts] = {}
        for interior, outline, skin in self._kernel_calls:
            scene = SampleScene(
                self.model,
                self.rig,
                self.pattern,
                self._segments[m],
                self._skin_points[m] if skin else self._skin_points[m][:0],
                obs.layers,
                interior_layer=interior,
                outline_layer=None if outline is None else outline[0],
                hidden_parts=s.hidden_parts,
                placement=s.placement,
                **({} if outline is None else {"edge_points": outline[1]}),
            )
            counts = backend.counts(poses, scene)
            if interior is not None:
                calls[("interior", interior)] = counts
            if outline is not None:
                calls[("outline", outline)] = counts
            if skin:
                calls[("skin", None)] = counts
        block = Block(self, poses, obs, m, calls)
        zero = poses.new_zeros(poses.shape[0])
        return {cue.name: cue.cost(block) if cue.active else zero for cue in s.cues}
