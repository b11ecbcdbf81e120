"""PARTITIONED ANNEALED: torchhmc's own filter, beyond the paper.

Partitioned sampling along the kinematic tree, with annealing inside each
partition. The partitions are the body's ``limbs`` set by default (torso and
head, then the legs, then each arm: see conf/body/cones22.yaml), so a limb is
resampled by its own fit, not by the fit of the whole body, and a leg that
fits well is not thrown away because an arm of the same particle does not.

Per frame, for each partition m in order and each layer l = 0 .. L-1:

1. resample by the current weights (the first layer of partition 0 by the
   previous frame's final weights);
2. move partition m's DOFs by the random walk, its std scaled by
   ``noise_decay ** l`` (the search narrows layer by layer, as in an APF);
3. evaluate the intermediate likelihood l_m (the segments partitions 0..m
   place) and take its increment over the parent's l_{m-1}, the factor that
   partition m adds (MacCormick & Isard's weighting, as PARTITIONED's
   ``incremental`` mode; no extra call, partition m's move leaves l_{m-1} as it was);
4. weight by that increment raised to beta_l, where beta_l is found by
   bisection so that the survival rate ``(sum w)^2 / (N sum w^2)`` is
   ``survival`` (Deutscher & Reid), except in the last layer of a partition,
   which weights by the increment itself (beta = 1) so that the stage ends
   with the partition's own likelihood factor.

N evaluations per layer and partition, so N = budget / (M L). The estimate is
the weighted mean of the final set (FilterState.mmse), as for the paper's filters.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import torch

from torchhmc.errors import InputError
from torchhmc.filters.annealed import find_exponent
from torchhmc.filters.base import Likelihood, ParticleFilter, gather_particles
from torchhmc.filters.dynamics import RandomWalk
from torchhmc.filters.partitioned import incremental_log_weights
from torchhmc.filters.rng import Generators, check_generators
from torchhmc.filters.state import (
    Diagnostics,
    FilterState,
    effective_sample_size,
    normalise_log_weights,
)


class PartitionedAnnealed(ParticleFilter):
    """Partitioned annealed filter; arguments as :class:`ParticleFilter` plus
    ``layers`` (L per partition), ``survival`` (the target rate of the tempered
    layers) and ``noise_decay`` (std factor per layer); see the module docstring."""

    name = "partitioned_annealed"

    def __init__(
        self,
        dynamics: RandomWalk,
        likelihood: Likelihood,
        partitions: Sequence[torch.Tensor] | None = None,
        resampler: str = "systematic",
        n: int = 100,
        runs: int = 1,
        layers: int = 2,
        survival: float = 0.5,
        noise_decay: float = math.sqrt(0.5),
    ) -> None:
        super().__init__(dynamics, likelihood, partitions, resampler, n, runs)
        if layers < 1:
            raise InputError("filter", "layers", f"got {layers}, expected at least 1")
        if not 0.0 < survival < 1.0:
            raise InputError("filter", "survival", f"got {survival}, expected in (0, 1)")
        if not 0.0 < noise_decay <= 1.0:
            raise InputError("filter", "noise_decay", f"got {noise_decay}, expected in (0, 1]")
        self.layers = layers
        self.survival = survival
        self.noise_decay = noise_decay

    @classmethod
    def stages_per_frame(cls, partitions: int, layers: int) -> int:
        return partitions * layers

    def step(self, state: FilterState, observation: Any, generators: Generators) -> FilterState:
        """One frame: L layers in each partition; diagnostics hold the ESS of every
        layer (R, M L) and the tempered layers' exponents (R, M (L - 1))."""
        gens = check_generators(generators, self.runs)
        x, log_w = state.particles, state.log_weights
        base: torch.Tensor | None = None  # (R, N) log l_{m-1} of each particle
        ess, betas = [], []
        for m, dofs in enumerate(self.partitions):
            for layer in range(self.layers):
                parents = self.resample(log_w, gens, self.n)
                x = gather_particles(x, parents)
                x = self.dynamics.propagate(x, gens, dofs, self.noise_decay**layer)
                if base is not None:
                    base = torch.gather(base, 1, parents)
                log_l = self._evaluate(x, observation, m)
                increment = log_l if base is None else incremental_log_weights(log_l, base)
                if layer < self.layers - 1:
                    beta = find_exponent(increment, self.survival)
                    increment = (beta.unsqueeze(-1) * increment.double()).to(log_l.dtype)
                    betas.append(beta.to(log_l.dtype))
                log_w = normalise_log_weights(increment)
                ess.append(effective_sample_size(log_w))
            base = log_l
        diag = Diagnostics(
            ess=torch.stack(ess, dim=-1),
            exponents=(
                torch.stack(betas, dim=-1) if betas else torch.zeros(self.runs, 0, device=x.device)
            ),
            likelihood_calls=self.n * len(self.partitions) * self.layers,
        )
        return FilterState(x, log_w, diag)
