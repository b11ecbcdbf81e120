"""What the five filters share: the likelihood's signature and the base class.

Randomness goes through :mod:`torchhmc.filters.rng` (run r's numbers from generator r).
"""

from __future__ import annotations

import abc
import math
from collections.abc import Callable, Sequence
from typing import Any

import torch

from torchhmc.errors import InputError
from torchhmc.filters.dynamics import RandomWalk
from torchhmc.filters.resampling import get_resampler
from torchhmc.filters.rng import Generators, check_generators, per_run_randn
from torchhmc.filters.state import Diagnostics, FilterState

#: ``likelihood(particles (R, N, D), observation, partition) -> log p(z | x) (R, N)``;
#: ``partition=m`` is the intermediate likelihood after partitions 0..m, None the full one.
Likelihood = Callable[[torch.Tensor, Any, "int | None"], torch.Tensor]


def gather_particles(particles: torch.Tensor, indices: torch.Tensor) -> torch.Tensor:
    """particles (R, N, D) picked by indices (R, M) -> (R, M, D)."""
    return torch.gather(particles, 1, indices.unsqueeze(-1).expand(-1, -1, particles.shape[-1]))


class ParticleFilter(abc.ABC):
    """Base of the five filters: holds the shared pieces, checks inputs, draws the MC prior.

    dynamics: the random walk (per-DOF std and joint limits) all filters share.
    likelihood: see :data:`Likelihood`.
    partitions: DOF index tensors, one per partition, in the order they are
        filtered (torso first). The non-partitioned filters move the union of
        them; None means all D DOFs in one partition.
    resampler: a name of :data:`torchhmc.filters.resampling.RESAMPLERS`.
    n: particles per run; runs: R.
    """

    name = "base"

    def __init__(
        self,
        dynamics: RandomWalk,
        likelihood: Likelihood,
        partitions: Sequence[torch.Tensor] | None = None,
        resampler: str = "multinomial",
        n: int = 100,
        runs: int = 1,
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

    @classmethod
    def stages_per_frame(cls, partitions: int, layers: int, **options: Any) -> int:
        """Likelihood evaluations per particle and frame with M ``partitions`` and
        ``layers`` (the budget rule: N = budget // stages); ``options`` are the
        filter's own constructor options, for a rule that depends on them; 1 for
        CONDENSATION and QRS."""
        return 1

    def _prior_normals(self, generators: Generators, device: torch.device) -> torch.Tensor:
        """Standard normals (R, N, D) for the prior draw; QRS variants override it (Sobol)."""
        return per_run_randn(
            generators, (self.n, self.dynamics.dim), device, self.dynamics.std.dtype
        )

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
        x = mean + pstd * self._prior_normals(gens, std.device)
        x = self.dynamics.limit(x)
        log_w = torch.full((self.runs, self.n), -math.log(self.n), dtype=std.dtype)
        return FilterState(x, log_w.to(std.device), Diagnostics.empty(self.runs, std.device))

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
