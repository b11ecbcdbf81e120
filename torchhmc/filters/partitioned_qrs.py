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

import torch

from torchhmc.filters.base import Likelihood, gather_particles
from torchhmc.filters.dynamics import RandomWalk
from torchhmc.filters.partitioned import Partitioned, Weighting
from torchhmc.filters.rng import Generators
from torchhmc.filters.sobol import RandomisedSobol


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

    # Table 1, lines 2-13, run by Partitioned.step: line 3 takes tau_0 = w_{k-1} and
    # x^0 = x_{k-1}; lines 4-10 loop over the partitions (0-based m); per stage, line 5
    # is _draw_parents, lines 6-8 are _move, line 9 is the stage weighting (see
    # torchhmc.filters.partitioned); line 11 returns tau_M and x^M; line 12 is
    # FilterState.mmse().

    def _draw_parents(self, log_w: torch.Tensor, generators: Generators) -> torch.Tensor:
        """Line 5: s^(1..N) with P(s = j) = tau_{m-1}^(j), sorted so that the C_j
        children of parent j are contiguous (C_j = the length of j's run). (R, N)."""
        return self.resample(log_w, generators, self.n).sort(dim=-1).values

    def _move(
        self,
        x: torch.Tensor,
        parents: torch.Tensor,
        dofs: torch.Tensor,
        generators: Generators,
    ) -> torch.Tensor:
        """Lines 6-8: for every parent j at once, a randomised Sobol block of C_j points
        turned into children ~ p_m(x^m | x^{m-1,(j)}), partition ``dofs`` moved only.
        x: (R, N_prev, D), parents: (R, N) -> children (R, N, D)."""
        u = self.sobol.blocks(parents, generators, x.shape[1])[..., : dofs.numel()]
        return self.dynamics.from_uniform(gather_particles(x, parents), u.to(x.dtype), dofs)
