"""Joint limits: bring samples into the box [lower, upper] and tell which were outside."""

from __future__ import annotations

from typing import Literal

import torch

LimitMode = Literal["clamp", "reflect"]


def within_limits(poses: torch.Tensor, lower: torch.Tensor, upper: torch.Tensor) -> torch.Tensor:
    """Validity mask (...,) bool: every DOF of poses (..., D) inside [lower, upper] (D,)."""
    return ((poses >= lower) & (poses <= upper)).all(dim=-1)


def reflect_into(poses: torch.Tensor, lower: torch.Tensor, upper: torch.Tensor) -> torch.Tensor:
    """Fold poses (..., D) back into [lower, upper] as a mirror would, however far out.

    A value ``d`` beyond a limit lands ``d`` inside it; the fold repeats with
    period ``2 (upper - lower)``, so every input maps into the box; values
    inside are returned unchanged. DOFs with
    lower == upper are pinned there.
    """
    width = upper - lower
    safe = torch.where(width > 0, width, torch.ones_like(width))
    phase = torch.remainder(poses - lower, 2.0 * safe)
    folded = lower + safe - torch.abs(phase - safe)
    folded = torch.where(width > 0, folded, lower.expand_as(poses))
    # Values already inside stay bit-for-bit as they were.
    return torch.where((poses >= lower) & (poses <= upper), poses, folded)


def apply_limits(
    poses: torch.Tensor, lower: torch.Tensor, upper: torch.Tensor, mode: LimitMode = "clamp"
) -> torch.Tensor:
    """Poses (..., D) moved into the limits (D,) by ``mode``: "clamp" or "reflect"."""
    if mode == "clamp":
        return torch.clamp(poses, lower, upper)
    if mode == "reflect":
        return reflect_into(poses, lower, upper)
    raise ValueError(f"limits mode: got {mode!r}, expected 'clamp' or 'reflect'")
