"""Filters by name, and the particle count a likelihood budget buys each of them.

``budget`` = likelihood evaluations per frame per run (the paper's
normalisation): N = budget // the filter's ``stages_per_frame``: 1 for
CONDENSATION and QRS; M partitions for PARTITIONED and PARTITIONED QRS; L
layers for APF; M L for PARTITIONED ANNEALED, plus 1 with its refine stage.
"""

from __future__ import annotations

import inspect
from collections.abc import Sequence
from typing import Any

import torch

from torchhmc.errors import InputError
from torchhmc.filters.annealed import APF
from torchhmc.filters.base import Likelihood, ParticleFilter
from torchhmc.filters.condensation import Condensation
from torchhmc.filters.dynamics import RandomWalk
from torchhmc.filters.partitioned import Partitioned
from torchhmc.filters.partitioned_annealed import PartitionedAnnealed
from torchhmc.filters.partitioned_qrs import PartitionedQRS
from torchhmc.filters.qrs import QRS

FILTERS: dict[str, type[ParticleFilter]] = {
    "condensation": Condensation,
    "qrs": QRS,
    "partitioned": Partitioned,
    "partitioned_qrs": PartitionedQRS,
    "apf": APF,
    "partitioned_annealed": PartitionedAnnealed,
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
    likelihood: Likelihood,
    partitions: Sequence[torch.Tensor] | None = None,
    runs: int = 1,
    resampler: str = "multinomial",
    layers: int = 3,
    **options: Any,
) -> ParticleFilter:
    """The filter ``name`` with N from ``budget``; ``options`` go to its constructor
    (``weighting`` and ``sobol_seed`` where the filter takes them).

    An unknown name raises InputError("filter", "filter", "... expected one of ...").
    """
    _check_name(name)
    m = 1 if partitions is None else len(partitions)
    n = particles_for_budget(name, budget, m, layers, **options)
    cls = FILTERS[name]
    if "layers" in inspect.signature(cls.__init__).parameters:  # the annealed filters
        options = {"layers": layers, **options}
    return cls(dynamics, likelihood, partitions, resampler, n, runs, **options)
