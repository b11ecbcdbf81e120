"""The particle filters, batched over runs: the paper's five (CONDENSATION, QRS,
PARTITIONED, PARTITIONED QRS of its Table 1, APF) and torchhmc's own,
PARTITIONED ANNEALED.

Each filter is built from plain pieces: a scheme (:class:`Condensation`,
:class:`Partitioned`, :class:`APF`, :class:`PartitionedAnnealed`: the order of
its stages), a noise source (:class:`GaussianNoise`, or :class:`SobolNoise` for
the QRS variants), a :class:`RandomWalk` (dynamics and joint limits), a
likelihood callable
``likelihood(particles (R, N, D), observation, partition) -> (R, N)`` log p(z | x),
DOF partitions, a resampler name, N and R; ``FILTERS`` names the compositions.
``init(prior_mean, prior_std, generators)`` gives the first :class:`FilterState`;
``step(state, observation, generators)`` one frame. All randomness comes from
one torch.Generator per run. This package never imports torchhmc.cues or
torchhmc.observe: the tracker hands the likelihood in.
"""

from torchhmc.filters.annealed import APF
from torchhmc.filters.annealing_moves import find_exponent, survival_rate, temper
from torchhmc.filters.base import LogLikelihoodFn, ParticleFilter
from torchhmc.filters.condensation import Condensation
from torchhmc.filters.dynamics import RandomWalk
from torchhmc.filters.noise import GaussianNoise, NoiseSource, SobolNoise
from torchhmc.filters.partitioned import Partitioned
from torchhmc.filters.partitioned_annealed import PartitionedAnnealed
from torchhmc.filters.registry import (
    FILTERS,
    PAPER_FILTERS,
    FilterRecipe,
    make_filter,
    particles_for_budget,
)
from torchhmc.filters.resampling import RESAMPLERS, get_resampler
from torchhmc.filters.rng import seeded_generators
from torchhmc.filters.sobol import RandomisedSobol
from torchhmc.filters.state import Diagnostics, FilterState

__all__ = [
    "APF",
    "FILTERS",
    "PAPER_FILTERS",
    "RESAMPLERS",
    "Condensation",
    "Diagnostics",
    "FilterRecipe",
    "FilterState",
    "GaussianNoise",
    "LogLikelihoodFn",
    "NoiseSource",
    "ParticleFilter",
    "Partitioned",
    "PartitionedAnnealed",
    "RandomWalk",
    "RandomisedSobol",
    "SobolNoise",
    "find_exponent",
    "get_resampler",
    "make_filter",
    "particles_for_budget",
    "seeded_generators",
    "survival_rate",
    "temper",
]
