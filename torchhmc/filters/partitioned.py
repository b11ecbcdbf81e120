"""PARTITIONED sampling (MacCormick & Isard) and PARTITIONED QRS (the paper's Table 1).

Per frame, for each partition m in order (torso first): resample by the
current weights, move only partition m's DOFs, weight by the intermediate
likelihood l_m (``partition=m``: the segments placed by partitions 0..m).
N evaluations per partition, so N = budget / M.

The two filters are this one scheme with two noise sources
(:mod:`torchhmc.filters.noise`). PARTITIONED moves with Gaussian noise.
PARTITIONED QRS takes :class:`~torchhmc.filters.noise.SobolNoise`, which fuses
resampling and propagation as Table 1 has it: line 1 is the prior's randomised
Sobol sequence (``init``); lines 2-13 are :meth:`Partitioned.step`: line 3 takes
tau_0 = w_{k-1} and x^0 = x_{k-1}; lines 4-10 loop over the partitions (0-based
m); per stage, line 5 is ``_parents`` (s^(1..N) with P(s = j) = tau_{m-1}^(j),
sorted so that the C_j children of parent j are contiguous), lines 6-8 are
``_children`` (for every parent j at once, a randomised Sobol block of C_j points
turned into children ~ p_m(x^m | x^{m-1,(j)}), partition m's DOFs moved only),
line 9 is the stage weighting below; line 11 returns tau_M and x^M; line 12 is
FilterState.mmse().

Weighting. The likelihood hands back the *cumulative* l_m (partitions 0..m).
With ``weighting="incremental"`` (the default) stage m >= 1 weights by
``l_m(x) / l_{m-1}(parent)``: the parent's l_{m-1} is already known and
partition m's move does not change it, so no call is spent. For a factorised
likelihood (l_m = f_0 ... f_m, f_m depending on partition m's DOFs) this is
exactly the new factor f_m, and the filter targets the true posterior
(MacCormick & Isard's weighted resampling). ``weighting="cumulative"``
weights stage m by l_m itself, Table 1 line 9 read literally with cumulative
l_m; it counts f_0 M times and so sharpens the early partitions (a bias the
oracle test shows); it is kept for comparison with the paper.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Literal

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

Weighting = Literal["incremental", "cumulative"]


def incremental_log_weights(log_l: torch.Tensor, parent_log_l: torch.Tensor) -> torch.Tensor:
    """log l_m(x) - log l_{m-1}(parent) (R, N): the factor partition m adds, from the
    stage's log l_m (R, N) and each particle's parent's log l_{m-1} (R, N), already
    gathered. A parent that was impossible (-inf) keeps its children impossible."""
    finite = torch.isfinite(parent_log_l)
    return torch.where(finite, log_l - parent_log_l, torch.full_like(log_l, -torch.inf))


class Partitioned(ParticleFilter):
    """Partitioned filter; arguments as :class:`ParticleFilter` (``noise``: Gaussian
    for PARTITIONED, SobolNoise for PARTITIONED QRS) plus ``weighting``
    ("incremental" or "cumulative", see the module docstring)."""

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
        weighting: Weighting = "incremental",
    ) -> None:
        super().__init__(dynamics, likelihood, partitions, resampler, n, runs, noise=noise)
        if weighting not in ("incremental", "cumulative"):
            raise InputError(
                "filter", "weighting", f"got {weighting!r}, expected 'incremental' or 'cumulative'"
            )
        self.weighting: Weighting = weighting

    @classmethod
    def stages_per_frame(cls, partitions: int, layers: int, **options: Any) -> int:
        return partitions

    def _stage_weights(
        self, log_l: torch.Tensor, prev_log_l: torch.Tensor | None, parents: torch.Tensor
    ) -> torch.Tensor:
        """Unnormalised log-weights (R, N) of stage m from its log l_m (R, N)."""
        if self.weighting == "cumulative" or prev_log_l is None:
            return log_l
        # l_m / l_{m-1}: the parent's l_{m-1} still holds, partition m moved nothing it reads.
        return incremental_log_weights(log_l, torch.gather(prev_log_l, 1, parents))

    def step(self, state: FilterState, observation: Any, generators: Generators) -> FilterState:
        """One frame through all partitions; see the module docstring."""
        gens = check_generators(generators, self.runs)
        x, log_w = state.particles, state.log_weights
        prev_log_l: torch.Tensor | None = None
        ess = []
        for m, dofs in enumerate(self.partitions):
            parents = self._parents(log_w, gens)
            x = self._children(x, parents, dofs, gens)
            log_l = self._evaluate(x, observation, m)
            log_w = normalise_log_weights(self._stage_weights(log_l, prev_log_l, parents))
            prev_log_l = log_l
            ess.append(effective_sample_size(log_w))
        diag = Diagnostics(
            ess=torch.stack(ess, dim=-1),
            exponents=torch.zeros(self.runs, 0, device=x.device),
            likelihood_calls=self.n * len(self.partitions),
        )
        return FilterState(x, log_w, diag)
