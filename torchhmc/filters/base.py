"""What the filter schemes share: the likelihood's signature and the base class.

A filter is a scheme (a subclass of :class:`ParticleFilter`: the order of its
resample, move and weight stages) with a noise source
(:mod:`torchhmc.filters.noise`: how the moves and the prior draw get their
randomness), a resampler and the random-walk dynamics. Randomness goes through
:mod:`torchhmc.filters.rng` (run r's numbers from generator r).
"""

from __future__ import annotations

import abc
import math
from collections.abc import Callable, Sequence
from typing import Any

import torch

from torchhmc.errors import InputError
from torchhmc.filters.dynamics import RandomWalk
from torchhmc.filters.noise import GaussianNoise, NoiseSource
from torchhmc.filters.resampling import get_resampler
from torchhmc.filters.rng import Generators, check_generators
from torchhmc.filters.state import Diagnostics, FilterState

#: ``likelihood(particles (R, N, D), observation, partition) -> log p(z | x) (R, N)``;
#: ``partition=m`` is the intermediate likelihood after partitions 0..m, None the full one.
LogLikelihoodFn = Callable[[torch.Tensor, Any, "int | None"], torch.Tensor]


class ParticleFilter(abc.ABC):
    """Base of the filter schemes: holds the shared parts, checks inputs, draws the prior.

    dynamics: the random walk (per-DOF std and joint limits) all filters share.
    likelihood: see :data:`LogLikelihoodFn`.
    partitions: DOF index tensors, one per partition, in the order they are
        filtered (torso first). The non-partitioned filters move the union of
        them; None means all D DOFs in one partition.
    resampler: a name of :data:`torchhmc.filters.resampling.RESAMPLERS`.
    n: particles per run; runs: R.
    noise: where the moves and the prior draw take their randomness
        (:class:`~torchhmc.filters.noise.GaussianNoise` when None; QRS variants:
        :class:`~torchhmc.filters.noise.SobolNoise`).
    """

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
    ) -> None:
        if n < 1:
            raise InputError(None, "n", f"got {n}, expected at least 1 particle per run")
        if runs < 1:
            raise InputError(None, "runs", f"got {runs}, expected at least 1 run")
        self.dynamics = dynamics
        self.likelihood = likelihood
        dim = dynamics.dim
        device = dynamics.std.device
        if partitions is None:
            parts = [torch.arange(dim, device=device)]
        else:
            parts = [
                torch.as_tensor(p, dtype=torch.long, device=device).reshape(-1) for p in partitions
            ]
            if not parts or any(p.numel() == 0 for p in parts):
                raise InputError(None, "partitions", "expected a list of non-empty DOF index lists")
            flat = torch.cat(parts)
            if flat.min() < 0 or flat.max() >= dim or flat.unique().numel() != flat.numel():
                raise InputError(
                    None, "partitions", f"expected disjoint DOF indices in 0..{dim - 1}"
                )
        self.partitions = parts
        self.moved = torch.cat(parts).sort().values
        self.resampler_name = resampler
        self.resample = get_resampler(resampler)
        self.n = n
        self.runs = runs
        self.noise = GaussianNoise() if noise is None else noise

    @classmethod
    def stages_per_frame(cls, partitions: int, layers: int, **options: Any) -> int:
        """Likelihood evaluations per particle and frame with M ``partitions`` and
        ``layers`` (the budget rule: N = budget // stages); ``options`` are the
        filter's own constructor options, for a rule that depends on them; 1 for
        CONDENSATION and QRS."""
        return 1

    def init(
        self, prior_mean: torch.Tensor, prior_std: torch.Tensor, generators: Generators
    ) -> FilterState:
        """N particles per run from N(prior_mean, diag(prior_std^2)), limits applied, equal weights.

        prior_mean: (D,) or (R, D); prior_std: (D,) or (R, D).
        """
        gens = check_generators(generators, self.runs)
        std = self.dynamics.std
        mean = torch.as_tensor(prior_mean, dtype=std.dtype, device=std.device)
        pstd = torch.as_tensor(prior_std, dtype=std.dtype, device=std.device)
        mean = mean.expand(self.runs, self.dynamics.dim).unsqueeze(1)
        pstd = pstd.expand(self.runs, self.dynamics.dim).unsqueeze(1)
        normals = self.noise.prior_normals(gens, self.n, self.dynamics.dim, std.device, std.dtype)
        x = mean + pstd * normals
        x = self.dynamics.limit(x)
        log_w = torch.full((self.runs, self.n), -math.log(self.n), dtype=std.dtype)
        return FilterState(x, log_w.to(std.device), Diagnostics.empty(self.runs, std.device))

    def _parents(self, log_weights: torch.Tensor, generators: Generators) -> torch.Tensor:
        """N parent indices (R, N) resampled by the log-weights (R, N_prev), in the
        order the noise source draws their children (sorted for Sobol blocks)."""
        return self.noise.arrange(self.resample(log_weights, generators, self.n))

    def _children(
        self,
        particles: torch.Tensor,
        parents: torch.Tensor,
        dofs: torch.Tensor | None,
        generators: Generators,
        scale: float | torch.Tensor = 1.0,
        dynamics: RandomWalk | None = None,
    ) -> torch.Tensor:
        """Children (R, N, D) of particles (R, N_prev, D) by parents (R, N) from
        :meth:`_parents`: ``dofs`` moved by ``dynamics`` (the filter's walk when None),
        std times ``scale``, noise from the filter's noise source."""
        walk = self.dynamics if dynamics is None else dynamics
        return self.noise.move(walk, particles, parents, dofs, generators, scale)

    @abc.abstractmethod
    def step(self, state: FilterState, observation: Any, generators: Generators) -> FilterState:
        """One frame: the previous state and observation z_k -> the new weighted set."""

    def _evaluate(
        self, particles: torch.Tensor, observation: Any, partition: int | None
    ) -> torch.Tensor:
        """Log-likelihoods (R, N) in float, checked for shape."""
        log_l = self.likelihood(particles, observation, partition)
        if log_l.shape != particles.shape[:2]:
            got, want = tuple(log_l.shape), tuple(particles.shape[:2])
            raise ValueError(f"likelihood returned shape {got}, expected {want}")
        # NaN (a degenerate pose) counts as impossible; -inf stays -inf.
        return torch.where(torch.isnan(log_l), torch.full_like(log_l, -torch.inf), log_l)
