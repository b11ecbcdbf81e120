"""Filters by name, each a scheme with a noise source, and the particle count a budget buys.

A name stands for a :class:`FilterRecipe`: the scheme (the stage loop, a
:class:`ParticleFilter` subclass) and the noise source its moves take
(:mod:`torchhmc.filters.noise`). CONDENSATION and QRS are one scheme with
Gaussian and Sobol noise, as are PARTITIONED and PARTITIONED QRS.

``budget`` = likelihood evaluations per frame per run (the paper's
normalisation): N = budget // the scheme's ``stages_per_frame``: 1 for
CONDENSATION and QRS; M partitions for PARTITIONED and PARTITIONED QRS; L
layers for APF; M L for PARTITIONED ANNEALED, plus 1 with its refine stage.
"""

from __future__ import annotations

import inspect
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import torch

from torchhmc.errors import InputError
from torchhmc.filters.annealed import APF
from torchhmc.filters.base import LogLikelihoodFn, ParticleFilter
from torchhmc.filters.condensation import Condensation
from torchhmc.filters.dynamics import RandomWalk
from torchhmc.filters.noise import GaussianNoise, NoiseSource, SobolNoise
from torchhmc.filters.partitioned import Partitioned
from torchhmc.filters.partitioned_annealed import PartitionedAnnealed


def _keywords(function: Any, leave: Sequence[str] = ()) -> list[str]:
    """The named parameters of ``function``, in order, less ``leave`` (and *args, **kw)."""
    kinds = (inspect.Parameter.POSITIONAL_OR_KEYWORD, inspect.Parameter.KEYWORD_ONLY)
    params = inspect.signature(function).parameters.values()
    return [p.name for p in params if p.kind in kinds and p.name not in leave]


#: The arguments every scheme takes (ParticleFilter's): not a filter's own options.
SHARED_ARGUMENTS = tuple(_keywords(ParticleFilter.__init__))


@dataclass(frozen=True)
class FilterRecipe:
    """A filter as parts: ``scheme`` (a ParticleFilter subclass) moving with ``noise``.

    Called like the scheme's constructor, ``recipe(dynamics, likelihood,
    partitions, resampler, n, runs, **options)``: the noise source's options
    (``sobol_seed``) build the noise source, the rest go to the scheme.
    """

    scheme: type[ParticleFilter]
    noise: type[NoiseSource] = GaussianNoise

    @property
    def options(self) -> tuple[str, ...]:
        """The filter's own options (beyond :data:`SHARED_ARGUMENTS`): the scheme's,
        then the noise source's, e.g. ``("weighting", "sobol_seed")``."""
        return (*_keywords(self.scheme.__init__, SHARED_ARGUMENTS), *self.noise_options)

    @property
    def noise_options(self) -> tuple[str, ...]:
        """The options the noise source takes (its ``from_options`` keywords)."""
        return tuple(_keywords(self.noise.from_options))

    def stages_per_frame(self, partitions: int, layers: int, **options: Any) -> int:
        """The scheme's likelihood evaluations per particle and frame (the budget rule)."""
        return self.scheme.stages_per_frame(partitions, layers, **options)

    def __call__(
        self, dynamics: RandomWalk, likelihood: LogLikelihoodFn, *arguments: Any, **options: Any
    ) -> ParticleFilter:
        """The scheme built with its noise source; ``arguments`` and ``options`` as the
        scheme's constructor takes them (partitions, resampler, n, runs, its own options)
        plus the noise source's options."""
        picked = {k: options.pop(k) for k in self.noise_options if k in options}
        noise = self.noise.from_options(**picked)
        return self.scheme(dynamics, likelihood, *arguments, noise=noise, **options)


FILTERS: dict[str, FilterRecipe] = {
    "condensation": FilterRecipe(Condensation),
    "qrs": FilterRecipe(Condensation, SobolNoise),
    "partitioned": FilterRecipe(Partitioned),
    "partitioned_qrs": FilterRecipe(Partitioned, SobolNoise),
    "apf": FilterRecipe(APF),
    "partitioned_annealed": FilterRecipe(PartitionedAnnealed),
}
#: The paper's five, the baselines of the study (section 4).
PAPER_FILTERS = ("condensation", "qrs", "partitioned", "partitioned_qrs", "apf")


def _check_name(name: str) -> None:
    if name not in FILTERS:
        raise InputError("filter", "filter", f"got {name!r}, expected one of {', '.join(FILTERS)}")


def particles_for_budget(
    name: str, budget: int, partitions: int = 1, layers: int = 3, **options: Any
) -> int:
    """N that spends ``budget`` likelihood evaluations per frame for filter ``name``.

    partitions: M (used by the partitioned filters); layers: L (APF's, and
    PARTITIONED ANNEALED's per partition); options: the filter's own options
    (PARTITIONED ANNEALED's ``refine_std`` adds a stage).
    """
    _check_name(name)
    n = budget // FILTERS[name].stages_per_frame(partitions, layers, **options)
    if n < 1:
        raise InputError(
            "filter", "budget", f"got {budget}, expected enough for 1 particle per stage ({name})"
        )
    return n


def make_filter(
    name: str,
    budget: int,
    dynamics: RandomWalk,
    likelihood: LogLikelihoodFn,
    partitions: Sequence[torch.Tensor] | None = None,
    runs: int = 1,
    resampler: str = "multinomial",
    layers: int = 3,
    **options: Any,
) -> ParticleFilter:
    """The filter ``name`` with N from ``budget``; ``options`` are its own
    (:attr:`FilterRecipe.options`: ``weighting``, ``sobol_seed``, ... where it takes them).

    An unknown name raises InputError("filter", "filter", "... expected one of ...").
    """
    _check_name(name)
    m = 1 if partitions is None else len(partitions)
    n = particles_for_budget(name, budget, m, layers, **options)
    recipe = FILTERS[name]
    if "layers" in recipe.options:  # the annealed filters
        options = {"layers": layers, **options}
    return recipe(dynamics, likelihood, partitions, resampler, n, runs, **options)
