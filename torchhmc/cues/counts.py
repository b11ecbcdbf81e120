"""The hot path's kernel contract: what a sample-counts kernel takes and returns.

A kernel scores a batch of poses against one frame: forward kinematics, each
scored cone projected into every camera (with distortion), the stratified
sample pattern placed on it, hidden part removal, the silhouette mask looked
up under every visible point (the scene's interior layer), the edge map read
under every cone's outline points (its outline layer), and the head's and
hands' projections. The layers are named, so a cue that reads another image
layer under the same points needs no change here nor in any backend. It returns only sums per
(pose, camera) and the few skin points, from which the cues compute their
costs (silhouette.py, dual.py, edges.py, skin.py). Every backend
(torchhmc/cues/backends.py: torch, torch-compile, numba) keeps this contract
and gives the same counts; tests/cues/test_counts_parity.py checks it.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Protocol

import torch

from torchhmc.body.model import BodyModel
from torchhmc.camera.rig import Rig
from torchhmc.cues.masks import MaskLookup

PLACEMENTS = ("image", "world")


@dataclass(frozen=True)
class SampleScene:
    """What the poses are scored against: one frame, one set of scored segments.

    model, rig: on one device and dtype (the poses'). pattern: (K, 2) strata
    centres (body.geometry.stratified_pattern). segments: (S',) long, the scored
    segments (only they hide each other; their outlines are read). skin_points:
    (P',) long, indices of the model's named points to project for the skin
    cue. layers: the frame's image layers by name (torchhmc.cues.registry's
    LAYERS: "silhouette", "edges", ...), each (C, H, W) uint8 as a MaskLookup.
    interior_layer: the layer read under the cones' interior sample points
    (a point whose read is non-zero is a hit: seen, hits and covered), or None
    to place no sample points (seen, hits and covered are 0: no cue reads
    them, while the outlines are still read). outline_layer: the layer read
    under the segments' outline points (cues.edges.outline_points,
    ``edge_points`` per side of each cone; summed into edge_strength and
    edge_count), or None to read none (the sums are 0). hidden_parts: hidden
    part removal on; margin: metres an occluder must be nearer to hide a
    point. placement: "image" (the pattern placed from the projected axis) or
    "world" (every point projected), as body.geometry.project_cones.
    """

    model: BodyModel
    rig: Rig
    pattern: torch.Tensor
    segments: torch.Tensor
    skin_points: torch.Tensor
    layers: Mapping[str, MaskLookup]
    interior_layer: str | None = None
    outline_layer: str | None = None
    hidden_parts: bool = True
    placement: str = "image"
    margin: float = 0.02
    edge_points: int = 6

    def __post_init__(self) -> None:
        if self.placement not in PLACEMENTS:
            raise ValueError(f"placement: got {self.placement!r}, expected 'world' or 'image'")
        if self.edge_points < 1:
            raise ValueError(f"edge_points: got {self.edge_points}, expected an integer >= 1")
        for name in (self.interior_layer, self.outline_layer):
            if name is not None and name not in self.layers:
                raise ValueError(f"layer {name!r}: not among the scene's {sorted(self.layers)}")

    @property
    def interior(self) -> MaskLookup | None:
        """The layer under the interior sample points, or None (no sample points)."""
        return None if self.interior_layer is None else self.layers[self.interior_layer]

    @property
    def outline(self) -> MaskLookup | None:
        """The layer under the outline points, or None (no outline reads)."""
        return None if self.outline_layer is None else self.layers[self.outline_layer]


@dataclass(frozen=True)
class SampleCounts:
    """A kernel's result for poses (..., D).

    seen: (..., C) int32, visible sample points (in front of the camera, not
    hidden). hits: (..., C) int32, those on the silhouette. covered: (..., C)
    float64, the image area (square pixels) those stand for
    (cues.dual.sample_areas). skin_pixels: (..., C, P', 2) pixels and
    skin_depth: (..., C, P') metres, the skin points in every camera.
    edge_strength: (..., C) float64, the edge map's values under the outline
    points of the cones that have outlines (cues.edges.outline_points' valid),
    summed as integers and divided by 255 (so in [0, 1] units per point);
    edge_count: (..., C) int32, how many points those are (2 ``edge_points``
    per such cone). Both 0 where the scene has no edge maps. framed: (..., C)
    int32, the visible sample points that fall inside the image (seen less those
    beyond its border, which no pixel observes).
    """

    seen: torch.Tensor
    hits: torch.Tensor
    covered: torch.Tensor
    skin_pixels: torch.Tensor
    skin_depth: torch.Tensor
    edge_strength: torch.Tensor
    edge_count: torch.Tensor
    framed: torch.Tensor


class CountsBackend(Protocol):
    """One implementation of the contract. ``serves`` says whether it can score
    poses on ``device`` in ``dtype`` (``grad``: the poses need a gradient kept)."""

    name: str

    def serves(self, device: torch.device, dtype: torch.dtype, grad: bool) -> str | None:
        """None where it serves, else the reason it does not (one line)."""
        ...

    def counts(self, poses: torch.Tensor, scene: SampleScene) -> SampleCounts:
        """The counts of poses (..., D), radians and metres."""
        ...
