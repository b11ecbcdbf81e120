"""Noise sources: where a filter's random-walk moves and prior draw take their randomness.

A filter scheme (CONDENSATION's single stage, PARTITIONED's stage per
partition, APF's layers) decides *when* to resample, move and weight; its noise
source decides *how* the children of the resampled parents are drawn:

- :class:`GaussianNoise`: Monte Carlo, standard normals from the per-run
  generators (:meth:`RandomWalk.propagate`). CONDENSATION, PARTITIONED, APF,
  PARTITIONED ANNEALED.
- :class:`SobolNoise`: randomised quasi-Monte Carlo. The parents are sorted so
  that the C_j children of parent j are contiguous, and they take their noise
  from a randomised Sobol block of C_j points (:mod:`torchhmc.filters.sobol`)
  mapped through ``ndtri`` (:meth:`RandomWalk.from_uniform`); the prior is the
  first N points of a Sobol sequence Owen-scrambled afresh for each run, the
  blocks that run's scrambled points shifted per parent. QRS and PARTITIONED QRS.

A scheme calls, per stage, ``parents = noise.arrange(resampled)`` and then
``children = noise.move(dynamics, particles, parents, dofs, generators)``;
``noise.prior_normals`` gives the first frame's draw. A new noise source is a
subclass with ``prior_normals`` and ``move`` (``arrange`` where it needs the
children in an order) and ``from_options`` (its conf/filter keys).
"""

from __future__ import annotations

import abc

import torch

from torchhmc.field_checks import check, integer
from torchhmc.filters.dynamics import RandomWalk
from torchhmc.filters.resampling import gather_particles
from torchhmc.filters.rng import Generators, per_run_randn
from torchhmc.filters.sobol import RandomisedSobol


class NoiseSource(abc.ABC):
    """How children and the prior draw get their noise; see the module docstring."""

    @classmethod
    def from_options(cls) -> NoiseSource:
        """The source from its filter options (conf/filter keys, e.g. SobolNoise's
        ``sobol_seed``): the keyword parameters of this method, none here."""
        return cls()

    @abc.abstractmethod
    def prior_normals(
        self, generators: Generators, n: int, dim: int, device: torch.device, dtype: torch.dtype
    ) -> torch.Tensor:
        """Standard normals (R, n, dim) for the prior draw, run r's from generators[r]."""

    def arrange(self, parents: torch.Tensor) -> torch.Tensor:
        """The resampled parent indices (R, N) in the order the children are drawn
        (the scheme keeps this order: the children's parents, for their weights)."""
        return parents

    @abc.abstractmethod
    def move(
        self,
        dynamics: RandomWalk,
        particles: torch.Tensor,
        parents: torch.Tensor,
        dofs: torch.Tensor | None,
        generators: Generators,
        scale: float | torch.Tensor = 1.0,
    ) -> torch.Tensor:
        """Children (R, N, D) of ``particles`` (R, N_prev, D) picked by ``parents`` (R, N)
        (from :meth:`arrange`), the DOFs ``dofs`` (K,) (all if None) moved by ``dynamics``
        with its std times ``scale`` (a number, or (N, 1) per child); limits applied."""


class GaussianNoise(NoiseSource):
    """Monte Carlo moves: standard normals from the per-run generators."""

    def prior_normals(
        self, generators: Generators, n: int, dim: int, device: torch.device, dtype: torch.dtype
    ) -> torch.Tensor:
        return per_run_randn(generators, (n, dim), device, dtype)

    def move(
        self,
        dynamics: RandomWalk,
        particles: torch.Tensor,
        parents: torch.Tensor,
        dofs: torch.Tensor | None,
        generators: Generators,
        scale: float | torch.Tensor = 1.0,
    ) -> torch.Tensor:
        return dynamics.propagate(gather_particles(particles, parents), generators, dofs, scale)


class SobolNoise(NoiseSource):
    """Randomised quasi-Monte Carlo moves: one randomised Sobol block per parent.

    seed: a salt mixed into every run's scramble seed (``sobol_seed`` in conf/filter).
    Each run's Owen scramble is seeded by a draw from that run's generator at the
    prior draw, so runs are independent randomised QMC replicates; each parent's
    block adds a Cranley-Patterson shift from the run's generator
    (:mod:`torchhmc.filters.sobol` says why). The sequence has the walk's D
    coordinates (a partition of K DOFs uses the first K, themselves a Sobol sequence
    of dimension K), built on first use.
    """

    def __init__(self, seed: int = 0) -> None:
        check(integer(minimum=0), seed, "filter", "sobol_seed")
        self.seed = seed
        self._sequences: dict[int, RandomisedSobol] = {}

    @classmethod
    def from_options(cls, sobol_seed: int = 0) -> SobolNoise:
        return cls(seed=sobol_seed)

    def sequence(self, dim: int) -> RandomisedSobol:
        """The randomised Sobol points of ``dim`` coordinates this source draws from."""
        if dim not in self._sequences:
            self._sequences[dim] = RandomisedSobol(dim, seed=self.seed)
        return self._sequences[dim]

    def prior_normals(
        self, generators: Generators, n: int, dim: int, device: torch.device, dtype: torch.dtype
    ) -> torch.Tensor:
        # Table 1 line 1: a uniform randomised Sobol sequence u^(1..N) turned into x_0 ~ p_0.
        u = self.sequence(dim).sequence(n, generators, device)
        return torch.special.ndtri(u).to(dtype)

    def arrange(self, parents: torch.Tensor) -> torch.Tensor:
        # Sorting makes each parent's children contiguous: a block each (Table 1 line 5).
        return parents.sort(dim=-1).values

    def move(
        self,
        dynamics: RandomWalk,
        particles: torch.Tensor,
        parents: torch.Tensor,
        dofs: torch.Tensor | None,
        generators: Generators,
        scale: float | torch.Tensor = 1.0,
    ) -> torch.Tensor:
        # Table 1 lines 6-8: for every parent j at once, a randomised Sobol block of C_j
        # points turned into children ~ p_m(x^m | x^{m-1,(j)}), partition ``dofs`` moved.
        k = dynamics.dim if dofs is None else int(dofs.numel())
        u = self.sequence(dynamics.dim).blocks(parents, generators, particles.shape[1])[..., :k]
        x = gather_particles(particles, parents)
        return dynamics.from_uniform(x, u.to(x.dtype), dofs, scale)
