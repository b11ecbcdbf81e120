"""PARTITIONED QRS (the paper's Table 1): partitioned sampling with randomised Sobol moves.

Resampling and propagation are fused: parent j, drawn C_j times, hands its
C_j children one randomised Sobol block (the first C_j points of the shared
base, shifted by a random vector for j; see :mod:`torchhmc.filters.sobol`)
mapped through partition m's dynamics p_m. The weighting of stage m follows
:mod:`torchhmc.filters.partitioned` ("incremental" by default: Table 1 line 9
with l_m the factor partition m adds; "cumulative": line 9 with l_m as the
likelihood returns it).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import torch

from torchhmc.filters.base import Likelihood, gather_particles
from torchhmc.filters.dynamics import RandomWalk
from torchhmc.filters.partitioned import Partitioned, Weighting
from torchhmc.filters.rng import Generators, check_generators
from torchhmc.filters.sobol import RandomisedSobol
from torchhmc.filters.state import (
    Diagnostics,
    FilterState,
    effective_sample_size,
    normalise_log_weights,
)


class PartitionedQRS(Partitioned):
    """PARTITIONED QRS; arguments as :class:`Partitioned` plus ``sobol_seed``."""

    name = "partitioned_qrs"

    def __init__(
        self,
        dynamics: RandomWalk,
        likelihood: Likelihood,
        partitions: Sequence[torch.Tensor] | None = None,
        resampler: str = "multinomial",
        n: int = 100,
        runs: int = 1,
        weighting: Weighting = "incremental",
        sobol_seed: int = 0,
    ) -> None:
        super().__init__(dynamics, likelihood, partitions, resampler, n, runs, weighting)
        width = max(int(p.numel()) for p in self.partitions)
        # One base of the widest partition; a partition uses its first |dofs| coordinates,
        # which are themselves a Sobol sequence of that dimension.
        self.sobol = RandomisedSobol(max(width, dynamics.dim), seed=sobol_seed)

    def _prior_normals(self, generators: Generators, device: torch.device) -> torch.Tensor:
        # Line 1: a uniform randomised Sobol sequence u^(1..N) turned into x_0 ~ p_0.
        u = self.sobol.sequence(self.n, generators, device)[..., : self.dynamics.dim]
        return torch.special.ndtri(u).to(self.dynamics.std.dtype)

    def step(self, state: FilterState, observation: Any, generators: Generators) -> FilterState:
        """Table 1 lines 2-13 for one frame k >= 1 (``init`` is line 1)."""
        gens = check_generators(generators, self.runs)
        # 3: tau_0 = w_{k-1}, x_k^0 = x_{k-1}.
        x, log_tau = state.particles, state.log_weights
        prev_log_l: torch.Tensor | None = None
        ess = []
        # 4: for m = 1..M (here 0-based: partition m, intermediate likelihood l_m).
        for m, dofs in enumerate(self.partitions):
            # 5: draw s^(1..N) with P(s = j) = tau_{m-1}^(j); sorted, so that the C_j
            #    children of parent j are contiguous (C_j = the length of j's run).
            parents = self.resample(log_tau, gens, self.n).sort(dim=-1).values
            # 6-8: for every parent j at once, a randomised Sobol block of C_j points
            #      turned into children ~ p_m(x^m | x^{m-1,(j)}) (moves partition m only).
            u = self.sobol.blocks(parents, gens, state.n)[..., : dofs.numel()]
            x = self.dynamics.from_uniform(gather_particles(x, parents), u.to(x.dtype), dofs)
            # 9: tau_m ∝ l_m(z_k | x^m), normalised.
            log_l = self._evaluate(x, observation, m)
            log_tau = normalise_log_weights(self._stage_weights(log_l, prev_log_l, parents))
            prev_log_l = log_l
            ess.append(effective_sample_size(log_tau))
        # 10: end for. 11: w_k = tau_M, x_k = x_k^M. 12: the MMSE is FilterState.mmse().
        diag = Diagnostics(
            ess=torch.stack(ess, dim=-1),
            exponents=torch.zeros(self.runs, 0, device=x.device),
            likelihood_calls=self.n * len(self.partitions),
        )
        return FilterState(x, log_tau, diag)
