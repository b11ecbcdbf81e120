"""PARTITIONED sampling (MacCormick & Isard): resample-propagate-weight once per partition.

Per frame, for each partition m in order (torso first): resample by the
current weights, move only partition m's DOFs, weight by the intermediate
likelihood l_m (``partition=m``: the segments placed by partitions 0..m).
N evaluations per partition, so N = budget / M.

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
from torchhmc.filters.base import Likelihood, ParticleFilter, gather_particles
from torchhmc.filters.dynamics import RandomWalk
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
    """Partitioned filter; arguments as :class:`ParticleFilter` plus ``weighting``
    ("incremental" or "cumulative", see the module docstring)."""

    name = "partitioned"

    def __init__(
        self,
        dynamics: RandomWalk,
        likelihood: Likelihood,
        partitions: Sequence[torch.Tensor] | None = None,
        resampler: str = "multinomial",
        n: int = 100,
        runs: int = 1,
        weighting: Weighting = "incremental",
    ) -> None:
        super().__init__(dynamics, likelihood, partitions, resampler, n, runs)
        if weighting not in ("incremental", "cumulative"):
            raise InputError(
                "filter", "weighting", f"got {weighting!r}, expected 'incremental' or 'cumulative'"
            )
        self.weighting: Weighting = weighting

    @classmethod
    def stages_per_frame(cls, partitions: int, layers: int, **options: Any) -> int:
        return partitions

    def _draw_parents(self, log_w: torch.Tensor, generators: Generators) -> torch.Tensor:
        """Parent indices (R, N) drawn by the log-weights (R, N) of the previous stage."""
        return self.resample(log_w, generators, self.n)

    def _move(
        self,
        x: torch.Tensor,
        parents: torch.Tensor,
        dofs: torch.Tensor,
        generators: Generators,
    ) -> torch.Tensor:
        """Children (R, N, D) of parents (R, N) of x (R, N, D): partition ``dofs`` moved."""
        return self.dynamics.propagate(gather_particles(x, parents), generators, dofs)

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
            parents = self._draw_parents(log_w, gens)
            x = self._move(x, parents, dofs, gens)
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
