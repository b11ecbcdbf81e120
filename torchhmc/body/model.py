"""A body spec as tensors on a device, and batched forward kinematics.

Conventions: world metres, z up; poses ``(..., D)`` in the spec's DOF order,
radians and metres. Any leading dims (runs × particles) broadcast; the only
Python loops are over the tree's depth (3 for cones22) and over the at most
three rotation slots of a joint.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import torch

from torchhmc.body.spec import BodySpec, load_body_spec
from torchhmc.resources import config_file


class Kinematics(NamedTuple):
    """Forward kinematics of a batch of poses.

    rotations: (..., S, 3, 3) segment frames' orientation in the world.
    origins:   (..., S, 3) segment frames' origin in the world, metres.
    points:    (..., P, 3) the spec's named points in the world, metres.
    """

    rotations: torch.Tensor
    origins: torch.Tensor
    points: torch.Tensor


def _axis_rotations(angles: torch.Tensor, axes: torch.Tensor) -> torch.Tensor:
    """Rodrigues' formula. angles: (..., J) radians; axes: (J, 3) unit. Returns (..., J, 3, 3)."""
    x, y, z = axes.unbind(-1)
    zero = torch.zeros_like(x)
    cross = torch.stack([zero, -z, y, z, zero, -x, -y, x, zero], dim=-1).reshape(
        -1, 3, 3
    )  # (J, 3, 3) the matrix [a]x
    cross_sq = cross @ cross
    s = torch.sin(angles)[..., None, None]
    c = torch.cos(angles)[..., None, None]
    eye = torch.eye(3, dtype=angles.dtype, device=angles.device)
    return eye + s * cross + (1.0 - c) * cross_sq


@dataclass(frozen=True)
class BodyModel:
    """Tensors of a :class:`BodySpec` on one device and dtype.

    lower, upper: (D,) joint limits; parents: (S,) segment parent, -1 root;
    offsets: (S, 3) origin in the parent frame; cone_axes: (S, 3);
    cone_lengths, radius_start, radius_end: (S,) metres;
    rot_dofs: (S, 3) DOF index per rotation slot, -1 for an empty slot;
    rot_axes: (S, 3, 3) the slot's axis; trans_dofs: (S, 3), -1 where fixed;
    point_segments: (P,), point_local: (P, 3); neutral: (D,).
    """

    spec: BodySpec
    lower: torch.Tensor
    upper: torch.Tensor
    neutral: torch.Tensor
    parents: torch.Tensor
    offsets: torch.Tensor
    cone_axes: torch.Tensor
    cone_lengths: torch.Tensor
    radius_start: torch.Tensor
    radius_end: torch.Tensor
    rot_dofs: torch.Tensor
    rot_axes: torch.Tensor
    trans_dofs: torch.Tensor
    point_segments: torch.Tensor
    point_local: torch.Tensor
    levels: tuple[torch.Tensor, ...]  # segment indices by tree depth, roots first

    @classmethod
    def from_spec(
        cls,
        spec: BodySpec,
        device: torch.device | str = "cpu",
        dtype: torch.dtype = torch.float32,
    ) -> BodyModel:
        def t(values: object, kind: torch.dtype = dtype) -> torch.Tensor:
            return torch.tensor(values, dtype=kind, device=device)

        segs = spec.segments
        slots = max(1, max(len(s.rotation) for s in segs))
        rot_dofs = [[-1] * slots for _ in segs]
        rot_axes = [[(1.0, 0.0, 0.0)] * slots for _ in segs]
        for i, seg in enumerate(segs):
            for k, (dof, axis) in enumerate(seg.rotation):
                rot_dofs[i][k] = dof
                rot_axes[i][k] = axis
        depth = []
        for seg in segs:
            depth.append(0 if seg.parent < 0 else depth[seg.parent] + 1)
        levels = tuple(
            t([i for i, d in enumerate(depth) if d == level], torch.long)
            for level in range(max(depth) + 1)
        )
        return cls(
            spec=spec,
            lower=t([d.lower for d in spec.dofs]),
            upper=t([d.upper for d in spec.dofs]),
            neutral=t(spec.neutral_pose),
            parents=t([s.parent for s in segs], torch.long),
            offsets=t([s.origin for s in segs]),
            cone_axes=t([s.cone.axis for s in segs]),
            cone_lengths=t([s.cone.length for s in segs]),
            radius_start=t([s.cone.radius_start for s in segs]),
            radius_end=t([s.cone.radius_end for s in segs]),
            rot_dofs=t(rot_dofs, torch.long),
            rot_axes=t(rot_axes),
            trans_dofs=t([list(s.translation) or [-1, -1, -1] for s in segs], torch.long),
            point_segments=t([p.segment for p in spec.points], torch.long),
            point_local=t([spec.point_local(i) for i in range(len(spec.points))]),
            levels=levels,
        )

    @classmethod
    def load(
        cls,
        name_or_path: str | Path = "cones22",
        device: torch.device | str = "cpu",
        dtype: torch.dtype = torch.float32,
    ) -> BodyModel:
        """A shipped model by name (conf/body/NAME.yaml) or a user's YAML file."""
        return cls.from_spec(load_body_spec(config_file("body", str(name_or_path))), device, dtype)

    @property
    def device(self) -> torch.device:
        return self.lower.device

    @property
    def num_dofs(self) -> int:
        return len(self.spec.dofs)

    @property
    def num_segments(self) -> int:
        return len(self.spec.segments)

    @property
    def evaluation_index(self) -> torch.Tensor:
        """(J,) indices of the evaluation joints among the named points."""
        return torch.tensor(self.spec.evaluation_joints, device=self.device)

    def _gather_dofs(self, poses: torch.Tensor, index: torch.Tensor) -> torch.Tensor:
        """poses (..., D), index (I...) with -1 for none -> values (..., I...), 0 where -1."""
        flat = index.reshape(-1)
        values = poses[..., flat.clamp(min=0)] * (flat >= 0).to(poses.dtype)
        return values.reshape(*poses.shape[:-1], *index.shape)

    def forward(self, poses: torch.Tensor) -> Kinematics:
        """Frames and named points of ``poses`` (..., D), radians and metres."""
        angles = self._gather_dofs(poses, self.rot_dofs)  # (..., S, slots)
        local = None
        for k in range(self.rot_dofs.shape[1]):
            rot = _axis_rotations(angles[..., k], self.rot_axes[:, k])
            local = rot if local is None else local @ rot  # (..., S, 3, 3)
        assert local is not None
        translation = self._gather_dofs(poses, self.trans_dofs)  # (..., S, 3)
        batch = poses.shape[:-1]
        rotations = torch.empty(
            *batch, self.num_segments, 3, 3, dtype=poses.dtype, device=poses.device
        )
        origins = torch.empty(*batch, self.num_segments, 3, dtype=poses.dtype, device=poses.device)
        for depth, index in enumerate(self.levels):
            offset = self.offsets[index] + translation[..., index, :]
            if depth == 0:
                rotations[..., index, :, :] = local[..., index, :, :]
                origins[..., index, :] = offset
                continue
            parent = self.parents[index]
            parent_rot = rotations[..., parent, :, :]
            rotations[..., index, :, :] = parent_rot @ local[..., index, :, :]
            origins[..., index, :] = origins[..., parent, :] + (
                parent_rot @ offset.unsqueeze(-1)
            ).squeeze(-1)
        point_rot = rotations[..., self.point_segments, :, :]
        points = origins[..., self.point_segments, :] + (
            point_rot @ self.point_local.unsqueeze(-1)
        ).squeeze(-1)
        return Kinematics(rotations, origins, points)

    def joints(self, poses: torch.Tensor) -> torch.Tensor:
        """Evaluation joint positions (..., J, 3), metres, of poses (..., D)."""
        return self.forward(poses).points[..., self.evaluation_index, :]

    def cone_endpoints(self, kin: Kinematics) -> tuple[torch.Tensor, torch.Tensor]:
        """World start and end points of every cone's axis, each (..., S, 3), metres."""
        direction = (kin.rotations @ self.cone_axes.unsqueeze(-1)).squeeze(-1)
        return kin.origins, kin.origins + direction * self.cone_lengths[:, None]
