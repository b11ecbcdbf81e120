"""The sample-counts kernel in torch: the tensor code of the body, the rig, the
cone geometry and the edge cue's outlines (cues/edges.py), on any device, in any
float dtype, with gradients.

``torch``: eager, the occlusion test culled to the (segment, occluder) pairs
that can overlap (body.geometry.hidden_by_others_culled: fastest eager).
``torch-compile``: the same formulas in a compile-friendly form under
torch.compile: blocks of a fixed number of poses (the last one padded), the
dense occlusion test (body.geometry.hidden_by_others: fixed shapes, no
data-dependent gather), so one graph serves every call of a frame size.
"""

from __future__ import annotations

from dataclasses import fields
from typing import Any

import torch

from torchhmc.body.geometry import ProjectedAxes, ProjectedCones, project_axes, project_cones
from torchhmc.cues.counts import SampleCounts, SampleScene
from torchhmc.cues.dual import sample_areas
from torchhmc.cues.edges import edge_sums, outline_points


def tensor_counts(poses: torch.Tensor, scene: SampleScene, dense: bool = False) -> SampleCounts:
    """The contract (cues/counts.py) with tensors; ``dense``: the occlusion test over
    every (segment, occluder) pair instead of the culled pairs (same result)."""
    kin = scene.model.forward(poses)
    lead, C = poses.shape[:-1], scene.rig.num_cameras
    axes: ProjectedCones | ProjectedAxes | None = None
    interior, outline = scene.interior, scene.outline
    if interior is not None:
        axes = project_cones(
            scene.model,
            kin,
            scene.rig,
            scene.pattern,
            margin=scene.margin,
            segments=scene.segments,
            hidden_parts=scene.hidden_parts,
            placement=scene.placement,
            dense=dense,
        )
        pixels = axes.sample_pixels.flatten(-3, -2)
        inside = interior.lookup(pixels).reshape(axes.visible.shape)
        on = inside & axes.visible
        in_image = interior.inside(pixels).reshape(axes.visible.shape)
        areas = sample_areas(axes.axis_pixels, axes.radius_pixels, scene.pattern)
        # where, not a product: points far behind a camera can have overflowing areas
        covered = torch.where(on, areas, torch.zeros_like(areas)).flatten(-2).sum(-1)
        seen = axes.visible.flatten(-2).sum(-1).to(torch.int32)
        hits = on.flatten(-2).sum(-1).to(torch.int32)
        framed = (axes.visible & in_image).flatten(-2).sum(-1).to(torch.int32)
    else:
        seen = hits = framed = torch.zeros(*lead, C, dtype=torch.int32, device=poses.device)
        covered = torch.zeros(*lead, C, dtype=torch.float64, device=poses.device)
    if outline is not None:
        if axes is None:
            axes = project_axes(scene.model, kin, scene.rig, scene.segments)
        pixels, valid = outline_points(axes, scene.edge_points)
        strength = outline.read(pixels.flatten(-3, -2)).reshape(pixels.shape[:-1])
        edge_strength, edge_count = edge_sums(strength, valid)
    else:
        edge_strength = torch.zeros(*lead, C, dtype=torch.float64, device=poses.device)
        edge_count = torch.zeros(*lead, C, dtype=torch.int32, device=poses.device)
    skin_pixels, skin_depth = scene.rig.project(kin.points[..., scene.skin_points, :])
    return SampleCounts(
        seen=seen,
        hits=hits,
        covered=covered.to(torch.float64),
        skin_pixels=skin_pixels,
        skin_depth=skin_depth,
        edge_strength=edge_strength,
        edge_count=edge_count,
        framed=framed,
    )


class TorchBackend:
    """The contract in eager torch: any device and dtype, gradients kept."""

    name = "torch"

    def serves(self, device: torch.device, dtype: torch.dtype, grad: bool) -> str | None:
        return None if dtype.is_floating_point else f"poses must be floating point, got {dtype}"

    def counts(self, poses: torch.Tensor, scene: SampleScene) -> SampleCounts:
        return tensor_counts(poses, scene)


class CompiledTorchBackend:
    """The contract under torch.compile, in blocks of ``block`` poses (the first
    call of a new scene shape compiles, 10-60 s on CPU)."""

    name = "torch-compile"

    def __init__(self, block: int = 1024) -> None:
        self.block = block
        self._compiled: Any = None

    def serves(self, device: torch.device, dtype: torch.dtype, grad: bool) -> str | None:
        return None if dtype.is_floating_point else f"poses must be floating point, got {dtype}"

    def counts(self, poses: torch.Tensor, scene: SampleScene) -> SampleCounts:
        if self._compiled is None:
            self._compiled = torch.compile(_dense_counts, dynamic=False)
        lead, D = poses.shape[:-1], poses.shape[-1]
        flat = poses.reshape(-1, D)
        if flat.shape[0] == 0:
            return tensor_counts(poses, scene)
        parts = []
        for i in range(0, flat.shape[0], self.block):
            chunk = flat[i : i + self.block]
            size = chunk.shape[0]
            if size < self.block:  # padded with copies of its first pose: one graph for all
                chunk = torch.cat([chunk, chunk[:1].expand(self.block - size, D)])
            parts.append(self._compiled(chunk, scene))
        joined = {}
        for field in fields(SampleCounts):
            values = torch.cat([getattr(part, field.name) for part in parts])[: flat.shape[0]]
            joined[field.name] = values.reshape(*lead, *values.shape[1:])
        return SampleCounts(**joined)


def _dense_counts(poses: torch.Tensor, scene: SampleScene) -> SampleCounts:
    return tensor_counts(poses, scene, dense=True)
