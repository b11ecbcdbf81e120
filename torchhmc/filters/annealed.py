"""APF, the annealed particle filter (Deutscher & Reid), as in PARSEC bodytrack.

Per frame, L layers (default 3), each: resample by the current weights (the
first layer by the previous frame's last layer), diffuse with the random
walk's std scaled by sqrt(0.5)^l (layer l = 0, 1, ...), evaluate the full
likelihood, and weight by ``w ∝ exp(beta_l log l)`` with beta_l chosen per run
so that the survival rate ``(sum w)^2 / (N sum w^2)`` is 0.5. beta_l is found
by a vectorised bisection on log beta (fixed iteration count, all runs at
once). N evaluations per layer, so N = budget / L.

The final weights are the last layer's annealed ones (beta_L, not 1), as in
Deutscher's filter: APF is a search for the mode region, not a consistent
estimator of the posterior mean (the oracle test checks it against its own
exact large-N limit on a Gaussian model, not against the Kalman mean).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import torch

from torchhmc.errors import InputError
from torchhmc.filters.base import LogLikelihoodFn, ParticleFilter
from torchhmc.filters.dynamics import RandomWalk
from torchhmc.filters.noise import NoiseSource
from torchhmc.filters.rng import Generators, check_generators
from torchhmc.filters.state import (
    Diagnostics,
    FilterState,
    effective_sample_size,
    normalise_log_weights,
)


def survival_rate(log_weights: torch.Tensor) -> torch.Tensor:
    """(sum w)^2 / (N sum w^2) (...,) of unnormalised log-weights (..., N), in (0, 1]."""
    n = log_weights.shape[-1]
    return torch.exp(
        2.0 * torch.logsumexp(log_weights, dim=-1)
        - torch.logsumexp(2.0 * log_weights, dim=-1)
        - math.log(n)
    )


def find_exponent(
    log_l: torch.Tensor,
    target: float = 0.5,
    log_beta_range: tuple[float, float] = (-25.0, 10.0),
    iterations: int = 50,
) -> torch.Tensor:
    """beta (R,) with survival_rate(beta * log_l) = target, log_l (R, N), by bisection.

    The survival rate falls as beta grows (from 1 at beta = 0), so bisection on
    log beta in ``log_beta_range`` (about 1e-11 .. 2e4) converges; a run whose
    rate stays above target at the top (a flat likelihood) gets the top value.
    The bracket is 35 wide in log, so 50 halvings leave a relative error in
    beta of about 3e-14.
    """
    ll = log_l.double()
    finite = torch.isfinite(ll)
    # Shift by the max so exp never overflows; impossible particles keep weight 0.
    top = torch.where(finite, ll, torch.full_like(ll, -torch.inf)).amax(dim=-1, keepdim=True)
    ll = torch.where(finite, ll - top.clamp_min(-1e300), torch.full_like(ll, -torch.inf))
    lo = torch.full(ll.shape[:-1], log_beta_range[0], dtype=torch.float64, device=ll.device)
    hi = torch.full_like(lo, log_beta_range[1])
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        above = survival_rate(torch.exp(mid).unsqueeze(-1) * ll) > target
        lo = torch.where(above, mid, lo)
        hi = torch.where(above, hi, mid)
    return torch.exp(0.5 * (lo + hi))


class APF(ParticleFilter):
    """Annealed particle filter; arguments as :class:`ParticleFilter` plus ``layers`` (L),
    ``survival`` (the target rate, 0.5) and ``noise_decay`` (std factor per layer, sqrt(0.5))."""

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
    ) -> None:
        super().__init__(dynamics, likelihood, partitions, resampler, n, runs, noise=noise)
        if layers < 1:
            raise InputError("filter", "layers", f"got {layers}, expected at least 1")
        if not 0.0 < survival < 1.0:
            raise InputError("filter", "survival", f"got {survival}, expected in (0, 1)")
        self.layers = layers
        self.survival = survival
        self.noise_decay = noise_decay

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
            x = self._children(x, parents, self.moved, gens, self.noise_decay**layer)
            log_l = self._evaluate(x, observation, None)
            beta = find_exponent(log_l, self.survival)
            log_w = normalise_log_weights((beta.unsqueeze(-1) * log_l.double()).to(log_l.dtype))
            ess.append(effective_sample_size(log_w))
            betas.append(beta.to(log_l.dtype))
        diag = Diagnostics(
            ess=torch.stack(ess, dim=-1),
            exponents=torch.stack(betas, dim=-1),
            likelihood_calls=self.n * self.layers,
        )
        return FilterState(x, log_w, diag)
