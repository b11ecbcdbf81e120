"""QRS (Philomin et al.; Guo & Wang): CONDENSATION with quasi-random propagation noise.

The same loop as CONDENSATION, but the children of each resampled parent j
take their noise from a randomised Sobol block of C_j points (the first C_j
points of the shared base sequence shifted by a random vector drawn for that
parent, see :mod:`torchhmc.filters.sobol`), mapped through ``ndtri``. Siblings
then spread evenly around their parent instead of in gaps and clusters. The
prior draw is one randomised Sobol block of N points per run.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch

from torchhmc.filters.base import Likelihood, gather_particles
from torchhmc.filters.condensation import Condensation
from torchhmc.filters.dynamics import RandomWalk
from torchhmc.filters.rng import Generators
from torchhmc.filters.sobol import RandomisedSobol
from torchhmc.filters.state import FilterState


class QRS(Condensation):
    """Quasi-random sampling filter; arguments as :class:`Condensation`, plus
    ``sobol_seed``: the scramble of the shared base sequence."""

    name = "qrs"

    def __init__(
        self,
        dynamics: RandomWalk,
        likelihood: Likelihood,
        partitions: Sequence[torch.Tensor] | None = None,
        resampler: str = "multinomial",
        n: int = 100,
        runs: int = 1,
        sobol_seed: int = 0,
    ) -> None:
        super().__init__(dynamics, likelihood, partitions, resampler, n, runs)
        self.sobol = RandomisedSobol(dynamics.dim, seed=sobol_seed)

    def _prior_normals(self, generators: Generators, device: torch.device) -> torch.Tensor:
        u = self.sobol.sequence(self.n, generators, device)
        return torch.special.ndtri(u).to(self.dynamics.std.dtype)

    def _propagate(
        self, parents: torch.Tensor, state: FilterState, generators: Generators
    ) -> torch.Tensor:
        # Sorting makes each parent's children contiguous: a block each.
        parents = parents.sort(dim=-1).values
        x = gather_particles(state.particles, parents)
        u = self.sobol.blocks(parents, generators, state.n)[..., : self.moved.numel()]
        return self.dynamics.from_uniform(x, u.to(x.dtype), self.moved)
