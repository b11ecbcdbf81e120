"""APF, the annealed particle filter (Deutscher & Reid, the paper's [4]).

Per frame, L layers (default 3), each: resample by the current weights (the
first layer by the previous frame's last layer), optionally cross over, diffuse,
evaluate the full likelihood, and weight by ``w ∝ exp(beta_l log l)`` with
beta_l chosen per run so that the survival rate ``(sum w)^2 / (N sum w^2)`` is
``survival`` (0.5). beta_l is found by a vectorised bisection on log beta
(fixed iteration count, all runs at once). N evaluations per layer, so
N = budget / L.

Two forms of the diffusion (``diffusion``):

- ``"fixed"`` (the class default, PARSEC bodytrack's form): the random walk's
  std scaled by ``noise_decay`` ^ l (sqrt(0.5)) in layer l = 0, 1, ...
- ``"adaptive"`` (Deutscher & Reid's adaptive diffusion, "soft partitioning"):
  layer 0 moves by the random walk (the motion between two frames); each later
  layer by Gaussian noise with ``diffusion_scale`` times the covariance of the
  layer's resampled particles (:mod:`torchhmc.filters.annealing_moves`), so
  the DOFs the images already fix shrink faster, with no partition given.

``crossover`` > 0 (a share of the children) lets a child take the DOFs of one
of ``crossover_parts`` (body subtrees; the filter's partitions when None) from
another resampled particle before the diffusion, in every layer. The noise of
either form comes from the filter's noise source, as the standard normals of
its moves (so ``noise=SobolNoise`` gives Sobol blocks per parent here too).

The final weights are the last layer's annealed ones (beta_L, not 1), as in
Deutscher's filter: APF is a search for the mode region, not a consistent
estimator of the posterior mean (the oracle test checks it against its own
exact large-N limit on a Gaussian model, not against the Kalman mean).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, Literal

import torch

from torchhmc.errors import InputError
from torchhmc.field_checks import check, integer, number, one_of
from torchhmc.filters.annealing_moves import (
    adaptive_diffusion,
    cross_over,
    part_membership,
    temper,
)
from torchhmc.filters.base import LogLikelihoodFn, ParticleFilter
from torchhmc.filters.dynamics import RandomWalk
from torchhmc.filters.noise import NoiseSource
from torchhmc.filters.resampling import gather_particles
from torchhmc.filters.rng import Generators, check_generators, per_run_rand
from torchhmc.filters.state import (
    Diagnostics,
    FilterState,
    effective_sample_size,
    normalise_log_weights,
)

Diffusion = Literal["fixed", "adaptive"]
DIFFUSIONS = ("fixed", "adaptive")


class APF(ParticleFilter):
    """Annealed particle filter; arguments as :class:`ParticleFilter` plus ``layers`` (L),
    ``survival`` (the target rate, 0.5), ``noise_decay`` (std factor per layer of the
    fixed diffusion, sqrt(0.5)), ``diffusion`` ("fixed" or "adaptive"),
    ``diffusion_scale`` (the adaptive noise's covariance over the particles'),
    ``crossover`` (the share of children that cross over, in [0, 1]) and
    ``crossover_parts`` (DOF index lists, the parts exchanged); see the module
    docstring. The defaults are bodytrack's form; conf/filter/apf.yaml holds [4]'s."""

    def __init__(
        self,
        dynamics: RandomWalk,
        likelihood: LogLikelihoodFn,
        partitions: Sequence[torch.Tensor] | None = None,
        resampler: str = "multinomial",
        n: int = 100,
        runs: int = 1,
        *,
        noise: NoiseSource | None = None,
        layers: int = 3,
        survival: float = 0.5,
        noise_decay: float = math.sqrt(0.5),
        diffusion: Diffusion = "fixed",
        diffusion_scale: float = 0.125,
        crossover: float = 0.0,
        crossover_parts: Sequence[Sequence[int] | torch.Tensor] | None = None,
    ) -> None:
        super().__init__(dynamics, likelihood, partitions, resampler, n, runs, noise=noise)
        for key, rule, value in (
            ("layers", integer(minimum=1), layers),
            ("survival", number(above=0, below=1), survival),
            ("noise_decay", number(above=0, maximum=1), noise_decay),
            ("diffusion_scale", number(above=0), diffusion_scale),
            ("crossover", number(0, 1), crossover),
            ("diffusion", one_of(DIFFUSIONS), diffusion),
        ):
            check(rule, value, "filter", key)
        self.layers = layers
        self.survival = float(survival)
        self.noise_decay = float(noise_decay)
        self.diffusion: Diffusion = diffusion
        self.diffusion_scale = float(diffusion_scale)
        self.crossover = float(crossover)
        self.crossover_parts = self._checked_parts(crossover_parts)
        self.membership = part_membership(self.crossover_parts, dynamics.dim)
        if self.crossover > 0 and len(self.crossover_parts) < 2:
            raise InputError(
                "filter", "crossover_parts", "expected at least 2 parts to cross over between"
            )
        std = dynamics.std
        # The noise source's standard normals: its move of zeros by a unit walk, unlimited.
        self._unit_walk = RandomWalk(
            torch.ones_like(std),
            torch.full_like(std, -math.inf),
            torch.full_like(std, math.inf),
        )

    def _checked_parts(
        self, parts: Sequence[Sequence[int] | torch.Tensor] | None
    ) -> list[torch.Tensor]:
        """crossover_parts as DOF index tensors: non-empty, disjoint, among the moved DOFs."""
        if parts is None:
            return self.partitions
        device = self.dynamics.std.device
        expected = "a list of disjoint, non-empty lists of the moved DOFs' indices"
        try:
            out = [torch.as_tensor(p, dtype=torch.long, device=device).reshape(-1) for p in parts]
        except (TypeError, ValueError, RuntimeError):
            raise InputError("filter", "crossover_parts", f"expected {expected}") from None
        flat = torch.cat(out) if out else torch.zeros(0, dtype=torch.long)
        if (
            not out
            or any(p.numel() == 0 for p in out)
            or flat.unique().numel() != flat.numel()
            or not bool(torch.isin(flat, self.moved).all())
        ):
            raise InputError("filter", "crossover_parts", f"expected {expected}")
        return out

    @classmethod
    def stages_per_frame(cls, partitions: int, layers: int, **options: Any) -> int:
        return layers

    def step(self, state: FilterState, observation: Any, generators: Generators) -> FilterState:
        """L annealing layers for one frame; diagnostics hold beta_l and the ESS per layer."""
        gens = check_generators(generators, self.runs)
        x, log_w = state.particles, state.log_weights
        ess, betas = [], []
        for layer in range(self.layers):
            parents = self._parents(log_w, gens)
            if self.diffusion == "fixed" and self.crossover == 0:
                x = self._children(x, parents, self.moved, gens, self.noise_decay**layer)
            else:
                x = self._searched_children(x, parents, layer, gens)
            log_l = self._evaluate(x, observation, None)
            beta, tempered = temper(log_l, self.survival)
            log_w = normalise_log_weights(tempered.to(log_l.dtype))
            ess.append(effective_sample_size(log_w))
            betas.append(beta.to(log_l.dtype))
        diag = Diagnostics(
            ess=torch.stack(ess, dim=-1),
            exponents=torch.stack(betas, dim=-1),
            likelihood_calls=self.n * self.layers,
        )
        return FilterState(x, log_w, diag)

    def _searched_children(
        self, particles: torch.Tensor, parents: torch.Tensor, layer: int, generators: Generators
    ) -> torch.Tensor:
        """Layer ``layer``'s children (R, N, D) of particles (R, N_prev, D) by parents
        (R, N): gathered, crossed over, diffused (adaptively from layer 1 on), limited."""
        zeros = torch.zeros_like(particles)
        normals = self.noise.move(self._unit_walk, zeros, parents, self.moved, generators)
        normals = normals[..., self.moved]  # (R, N, K) the source's standard normals
        x = gather_particles(particles, parents)
        if self.crossover > 0:
            uniforms = per_run_rand(generators, (self.n, 3), x.device)
            x = cross_over(x, self.membership, self.crossover, uniforms)
        if self.diffusion == "adaptive" and layer > 0:
            moved = adaptive_diffusion(x, normals, self.moved, self.diffusion_scale)
            return self.dynamics.limit(moved)
        return self.dynamics.move(x, normals, self.moved, self.noise_decay**layer)
