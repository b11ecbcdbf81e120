"""CONDENSATION (Isard & Blake) and QRS (Philomin et al.; Guo & Wang): one stage per frame.

Per frame: resample by the previous weights, move every particle by the
random walk, weight by the full likelihood. N likelihood evaluations per frame.

The two filters are this one scheme with two noise sources
(:mod:`torchhmc.filters.noise`): CONDENSATION moves with Gaussian noise from
the per-run generators; QRS with :class:`~torchhmc.filters.noise.SobolNoise`,
so the children of each resampled parent j take their noise from a randomised
Sobol block of C_j points and spread evenly around their parent instead of in
gaps and clusters, and the prior draw is one randomised Sobol block of N points
per run.
"""

from __future__ import annotations

from typing import Any

import torch

from torchhmc.filters.base import ParticleFilter
from torchhmc.filters.rng import Generators, check_generators
from torchhmc.filters.state import (
    Diagnostics,
    FilterState,
    effective_sample_size,
    normalise_log_weights,
)


class Condensation(ParticleFilter):
    """SIR filter over R runs of N particles; see :class:`ParticleFilter` for the
    arguments (``noise``: Gaussian for CONDENSATION, SobolNoise for QRS)."""

    def step(self, state: FilterState, observation: Any, generators: Generators) -> FilterState:
        """Resample, propagate, weight by log p(z | x) (partition=None)."""
        gens = check_generators(generators, self.runs)
        parents = self._parents(state.log_weights, gens)
        x = self._children(state.particles, parents, self.moved, gens)
        log_w = normalise_log_weights(self._evaluate(x, observation, None))
        diag = Diagnostics(
            ess=effective_sample_size(log_w).unsqueeze(-1),
            exponents=torch.zeros(self.runs, 0, device=x.device),
            likelihood_calls=self.n,
        )
        return FilterState(x, log_w, diag)
