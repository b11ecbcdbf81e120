"""Gaussian random walk dynamics with joint limits, fed by normals or by uniforms.

``x_k = limits(x_{k-1} + scale * std * e)``, ``e ~ N(0, I)`` on the moved DOFs
only. The Gaussian noise source draws ``e`` from the per-run generators
(:meth:`RandomWalk.propagate`); the Sobol one (the QRS variants) feeds uniforms
``u`` from a randomised Sobol sequence through the inverse normal CDF
(:meth:`RandomWalk.from_uniform`), the same map with another noise source
(:mod:`torchhmc.filters.noise`).
"""

from __future__ import annotations

from collections.abc import Sequence

import torch

from torchhmc.body.limits import LimitMode, apply_limits
from torchhmc.errors import InputError
from torchhmc.filters.rng import per_run_randn


class RandomWalk:
    """Random walk with per-DOF std (D,) inside the box [lower, upper] (D,).

    limit_mode: "clamp" (pin at the limit) or "reflect" (mirror back inside),
    applied after every move.
    """

    def __init__(
        self,
        std: torch.Tensor,
        lower: torch.Tensor,
        upper: torch.Tensor,
        limit_mode: LimitMode = "clamp",
    ) -> None:
        std = torch.as_tensor(std)
        if not std.is_floating_point():
            std = std.float()
        lower = torch.as_tensor(lower, dtype=std.dtype, device=std.device)
        upper = torch.as_tensor(upper, dtype=std.dtype, device=std.device)
        if std.ndim != 1 or lower.shape != std.shape or upper.shape != std.shape:
            raise InputError(
                None, "dynamics", "expected std, lower and upper of the same shape (D,)"
            )
        if (std < 0).any() or (lower > upper).any():
            raise InputError(None, "dynamics", "expected std >= 0 and lower <= upper")
        if limit_mode not in ("clamp", "reflect"):
            raise InputError(
                None, "limit_mode", f"got {limit_mode!r}, expected 'clamp' or 'reflect'"
            )
        self.std = std
        self.lower = lower
        self.upper = upper
        self.limit_mode: LimitMode = limit_mode

    @property
    def dim(self) -> int:
        """D, the number of DOFs."""
        return self.std.shape[0]

    def limit(self, particles: torch.Tensor) -> torch.Tensor:
        """Particles (..., D) brought into the joint limits."""
        return apply_limits(particles, self.lower, self.upper, self.limit_mode)

    def move(
        self,
        particles: torch.Tensor,
        normals: torch.Tensor,
        dofs: torch.Tensor | None = None,
        scale: float | torch.Tensor = 1.0,
    ) -> torch.Tensor:
        """The random-walk move: particles (..., N, D) plus scale * std * normals on
        ``dofs`` (K,) (all if None), normals (..., N, K) standard normals from any
        source, then the limits; ``scale`` a number or a tensor that broadcasts
        against (N, K), e.g. (N, 1) per particle. The one move of every filter and
        of the automatic initialisation's search."""
        if dofs is None:
            moved = particles + scale * self.std * normals.to(particles.dtype)
        else:
            moved = particles.clone()
            moved[..., dofs] = particles[..., dofs] + scale * self.std[dofs] * normals.to(
                particles.dtype
            )
        return self.limit(moved)

    def propagate(
        self,
        particles: torch.Tensor,
        generators: Sequence[torch.Generator],
        dofs: torch.Tensor | None = None,
        scale: float | torch.Tensor = 1.0,
    ) -> torch.Tensor:
        """Particles (R, N, D) moved by Gaussian noise on ``dofs`` (K,) (all if None).

        Run r's noise comes from ``generators[r]``; ``scale`` multiplies the std
        (APF's per-layer shrinking; a tensor (N, 1) scales each particle's own).
        """
        k = self.dim if dofs is None else int(dofs.numel())
        normals = per_run_randn(
            generators, (particles.shape[1], k), particles.device, particles.dtype
        )
        return self.move(particles, normals, dofs, scale)

    def from_uniform(
        self,
        particles: torch.Tensor,
        u: torch.Tensor,
        dofs: torch.Tensor | None = None,
        scale: float | torch.Tensor = 1.0,
    ) -> torch.Tensor:
        """Particles (R, N, D) moved by ``ndtri(u)``, u (R, N, K) uniforms on ``dofs`` (K,);
        ``scale`` as in :meth:`propagate`.

        u is clamped into [eps, 1 - eps] first (eps = the dtype's machine epsilon),
        since ndtri(0) = -inf: a scrambled Sobol point can sit exactly at 0.
        """
        eps = torch.finfo(u.dtype).eps
        normals = torch.special.ndtri(u.clamp(eps, 1.0 - eps))
        return self.move(particles, normals, dofs, scale)
