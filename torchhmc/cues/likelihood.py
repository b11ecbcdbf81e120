"""The likelihood p(z | x): the weighted sum of the cues' log terms, batched.

``log p = -sharpness * (w_sil * c_sil + w_dual * c_dual + w_skin * c_skin + w_edge * c_edge)``
(the paper's three cues, and torchhmc's edge cue, off unless its weight is > 0),
each cost ``c`` in [0, 1] (0: the cue is fully explained). One call scores a
whole (R, N, D) particle tensor against every camera; the only Python loops
are over blocks of poses (bounding memory), segments and rotation slots.

Partition-aware: ``partition=m`` scores only the segments that partitions
0..m place (the torso after the first, everything after the last), as the
partitioned filters' intermediate likelihoods need.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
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
from torchhmc.cues.counts import PLACEMENTS, SampleScene
from torchhmc.cues.dual import dual_area_cost_from_covered, dual_cost
from torchhmc.cues.edges import edge_cost_from_sums
from torchhmc.cues.masks import MaskLookup
from torchhmc.cues.silhouette import silhouette_cost_from_counts
from torchhmc.cues.skin import skin_cost
from torchhmc.errors import InputError
from torchhmc.observe.observation import Observation

CUES = ("silhouette", "dual", "skin", "edge")
DUAL_METHODS = ("area", "samples")
#: What the skin cue does with a head or hand that another part hides in a camera:
#: "score" it as if seen (the form the study ran), or "skip" it (docs/cues.md).
SKIN_HIDDEN = ("score", "skip")


@dataclass(frozen=True)
class CueSettings:
    """Weights of the cues (0 turns one off; the edge cue is off by default), the
    outline points per cone side of the edge cue, the sharpness that scales their
    sum into a log-likelihood, the skin distance (pixels) beyond which a point
    costs 1, the sample pattern per segment (along × across), hidden part
    removal on or off, where the pattern is placed ("image": from the
    projected axis, or "world": every point projected; see
    torchhmc.body.geometry.project_cones), how the dual cue measures coverage
    ("area" or "samples", see torchhmc.cues.dual), what the skin cue does with a
    skin point another part hides ("score" or "skip", :data:`SKIN_HIDDEN`), how
    many poses one block holds, and which backend of the sample-counts kernel runs
    ("auto", "numba", "torch" or "torch-compile": torchhmc/cues/backends.py)."""

    silhouette: float = 1.0
    dual: float = 1.0
    skin: float = 0.5
    edge: float = 0.0
    edge_points: int = 6
    sharpness: float = 30.0
    skin_max_distance_px: float = 40.0
    pattern_along: int = 5
    pattern_across: int = 4
    hidden_parts: bool = True
    placement: str = "image"
    dual_method: str = "area"
    skin_hidden: str = "score"
    block: int = 1024
    backend: str = "auto"


def cue_settings(raw: dict[str, Any], source: str = "conf/cues") -> CueSettings:
    """Checked settings from a plain mapping (a conf/cues/*.yaml group)."""
    known = {f.name: f for f in fields(CueSettings)}
    values: dict[str, Any] = {}
    for key, value in raw.items():
        if key not in known:
            raise InputError(source, f"cues.{key}", f"unknown key, expected one of {list(known)}")
        kind = type(known[key].default)
        if key == "placement":
            if value not in PLACEMENTS:
                raise InputError(
                    source, f"cues.{key}", f"got {value!r}, expected one of {list(PLACEMENTS)}"
                )
        elif key in ("dual_method", "skin_hidden"):
            choices = DUAL_METHODS if key == "dual_method" else SKIN_HIDDEN
            if value not in choices:
                raise InputError(
                    source, f"cues.{key}", f"got {value!r}, expected one of {list(choices)}"
                )
        elif key == "backend":
            if value not in BACKEND_NAMES:
                raise InputError(
                    source, f"cues.{key}", f"got {value!r}, expected one of {list(BACKEND_NAMES)}"
                )
        elif kind is bool:
            if not isinstance(value, bool):
                raise InputError(source, f"cues.{key}", f"got {value!r}, expected true or false")
        elif kind is int:
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise InputError(source, f"cues.{key}", f"got {value!r}, expected an integer >= 1")
        elif (
            isinstance(value, bool)
            or not isinstance(value, int | float)
            or not math.isfinite(value)
            or value < 0
        ):
            raise InputError(source, f"cues.{key}", f"got {value!r}, expected a number >= 0")
        values[key] = kind(value)
    settings = CueSettings(**values)
    if settings.skin_max_distance_px <= 0:
        raise InputError(source, "cues.skin_max_distance_px", "expected a number > 0")
    # Either would make every particle score the same: a tracker that only diffuses.
    if settings.sharpness <= 0:
        raise InputError(
            source, "cues.sharpness", f"got {settings.sharpness}, expected a number > 0"
        )
    if settings.silhouette == settings.dual == settings.skin == settings.edge == 0:
        raise InputError(
            source,
            "cues",
            "the weights silhouette, dual, skin and edge are all 0, expected at least one > 0",
        )
    return settings


@dataclass(frozen=True)
class PreparedObservation:
    """An observation in the form the cues read: a mask lookup and plain tensors."""

    masks: MaskLookup
    silhouette_area: torch.Tensor  # (C,) pixel counts
    samples: torch.Tensor  # (C, M, 2)
    samples_valid: torch.Tensor  # (C, M)
    blob_centres: torch.Tensor  # (C, B, 2)
    blob_valid: torch.Tensor  # (C, B)
    present: torch.Tensor  # (C,)
    skin_enabled: bool
    edges: MaskLookup | None = None  # edge strength, uint8 (torchhmc.observe.edges)

    @classmethod
    def from_observation(
        cls, obs: Observation, device: torch.device | str, dtype: torch.dtype
    ) -> PreparedObservation:
        obs = obs.to(device)
        present = obs.present
        silhouette = obs.silhouette & present[:, None, None]
        return cls(
            masks=MaskLookup.from_masks(silhouette),
            silhouette_area=silhouette.flatten(1).sum(-1).to(dtype),
            samples=obs.foreground_samples.to(dtype),
            samples_valid=obs.foreground_valid & present[:, None],
            blob_centres=obs.blob_centres.to(dtype),
            blob_valid=obs.blob_valid & present[:, None] & obs.skin_enabled,
            present=present,
            skin_enabled=obs.skin_enabled,
            edges=None if obs.edges is None else MaskLookup.from_masks(obs.edges),
        )


class Likelihood:
    """Scores poses against one frame's observation; see the module docstring."""

    def __init__(self, model: BodyModel, rig: Rig, settings: CueSettings | None = None) -> None:
        self.model, self.settings = model, settings or CueSettings()
        self.rig = rig.to(model.device, model.lower.dtype)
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

    def prepare(self, obs: Observation) -> PreparedObservation:
        return PreparedObservation.from_observation(obs, self.model.device, self.model.lower.dtype)

    def costs(
        self, poses: torch.Tensor, obs: PreparedObservation, partition: int | None = None
    ) -> dict[str, torch.Tensor]:
        """Each cue's cost (...,) in [0, 1] for poses (..., D), radians and metres."""
        m = self.num_partitions - 1 if partition is None else partition
        if not 0 <= m < self.num_partitions:
            raise ValueError(
                f"partition {partition}: expected 0..{self.num_partitions - 1} or None"
            )
        lead = poses.shape[:-1]
        flat = poses.reshape(-1, poses.shape[-1])
        blocks = [
            self._block_costs(flat[i : i + self.settings.block], obs, m)
            for i in range(0, flat.shape[0], self.settings.block)
        ]
        return {name: torch.cat([b[name] for b in blocks]).reshape(lead) for name in CUES}

    def __call__(
        self, poses: torch.Tensor, obs: PreparedObservation, partition: int | None = None
    ) -> torch.Tensor:
        """log p(z | x) (...,) of poses (..., D); ``partition`` as in the module docstring."""
        s = self.settings
        cost = self.costs(poses, obs, partition)
        total = s.silhouette * cost["silhouette"] + s.dual * cost["dual"] + s.skin * cost["skin"]
        if s.edge > 0:
            total = total + s.edge * cost["edge"]
        return -s.sharpness * total

    def _block_costs(
        self, poses: torch.Tensor, obs: PreparedObservation, m: int
    ) -> dict[str, torch.Tensor]:
        s = self.settings
        zero = poses.new_zeros(poses.shape[0])
        out = {name: zero for name in CUES}
        by_area = s.dual > 0 and s.dual_method == "area"
        skin = s.skin > 0 and obs.skin_enabled and len(self._skin_points[m]) > 0
        if s.edge > 0 and obs.edges is None:
            raise InputError("cues", "cues.edge", "needs edge maps, expected observe.edges: true")
        scene = SampleScene(
            self.model,
            self.rig,
            self.pattern,
            self._segments[m],
            self._skin_points[m] if skin else self._skin_points[m][:0],
            obs.masks,
            hidden_parts=s.hidden_parts,
            placement=s.placement,
            samples=s.silhouette > 0 or by_area,  # no sample points where no cue reads them
            edges=obs.edges if s.edge > 0 else None,
            edge_points=s.edge_points,
        )
        counts = select_backend(s.backend, poses).counts(poses, scene)
        if s.silhouette > 0:
            out["silhouette"] = silhouette_cost_from_counts(counts.seen, counts.hits, obs.present)
        if by_area:
            out["dual"] = dual_area_cost_from_covered(
                counts.covered, obs.silhouette_area, obs.present
            )
        if s.edge > 0:
            out["edge"] = edge_cost_from_sums(counts.edge_strength, counts.edge_count, obs.present)
        # The torch-side parts (the dual cue by samples, hidden skin points) share one
        # forward pass and one projection of the axes.
        kin: Kinematics | None = None
        axes: ProjectedAxes | None = None
        if (s.dual > 0 and not by_area) or (skin and s.skin_hidden == "skip"):
            kin = self.model.forward(poses)
            axes = project_axes(self.model, kin, self.rig, self._segments[m])
        if s.dual > 0 and not by_area:  # by silhouette samples: the cones' images, torch
            assert axes is not None
            images = cone_images(
                axes.axis_pixels, axes.axis_depth, axes.radius_pixels, axes.cap_pixels
            )
            out["dual"] = dual_cost(images, obs.samples, obs.samples_valid, obs.present)
        if skin:
            visible = None
            if s.skin_hidden == "skip":
                assert kin is not None
                visible = self.skin_points_visible(
                    kin, counts.skin_pixels, counts.skin_depth, m, axes
                )
            out["skin"] = skin_cost(
                counts.skin_pixels,
                counts.skin_depth,
                obs.blob_centres,
                obs.blob_valid,
                obs.present,
                s.skin_max_distance_px,
                visible,
            )
        return out
