"""CONDENSATION (Isard & Blake): sampling importance resampling, every frame.

Per frame: resample by the previous weights, move every particle by the
random walk, weight by the full likelihood. N likelihood evaluations per frame.
"""

from __future__ import annotations

from typing import Any

import torch

from torchhmc.filters.base import ParticleFilter, gather_particles
from torchhmc.filters.rng import Generators, check_generators
from torchhmc.filters.state import (
    Diagnostics,
    FilterState,
    effective_sample_size,
    normalise_log_weights,
)


class Condensation(ParticleFilter):
    """SIR filter over R runs of N particles; see :class:`ParticleFilter` for the arguments."""

    name = "condensation"

    def _propagate(
        self, parents: torch.Tensor, state: FilterState, generators: Generators
    ) -> torch.Tensor:
        """Children (R, N, D) of the resampled parents (R, N): Gaussian random walk."""
        x = gather_particles(state.particles, parents)
        return self.dynamics.propagate(x, generators, self.moved)

    def step(self, state: FilterState, observation: Any, generators: Generators) -> FilterState:
        """Resample, propagate, weight by log p(z | x) (partition=None)."""
        gens = check_generators(generators, self.runs)
        parents = self.resample(state.log_weights, gens, self.n)
        x = self._propagate(parents, state, gens)
        log_w = normalise_log_weights(self._evaluate(x, observation, None))
        diag = Diagnostics(
            ess=effective_sample_size(log_w).unsqueeze(-1),
            exponents=torch.zeros(self.runs, 0, device=x.device),
            likelihood_calls=self.n,
        )
        return FilterState(x, log_w, diag)
