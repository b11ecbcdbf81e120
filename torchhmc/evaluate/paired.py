"""Paired differences between filters, and ranks that tie where the differences are not resolved.

Every job of a study seeds run r the same way and, with rendering blocks, gives it the
same rendering (torchhmc.evaluate.sequences), so run r of filter A and run r of
filter B on one (sequence, budget) cell face the same images from the same start:
their criteria are paired. Jobs with the same seed, run count and bootstrap count
also draw the same bootstrap resamples of run indices
(:func:`torchhmc.evaluate.metrics.bootstrap_weights`), so the difference of two
jobs' draws, draw by draw, is the paired bootstrap of the difference A - B, for the
across-run criteria (dispersion, bias) as for the means over runs.

- :func:`paired_difference`: A - B with its percentile interval (re-centred on the
  observed difference as the metrics' intervals are, unbounded).
- :func:`pool`: the mean over cells of figures and draws, draw by draw: the cells'
  draws share run indices, so any correlation between cells (the budgets of one
  sequence share renderings and seeds) is kept.
- :func:`interval_ranks`: rank = 1 + the number of filters that are lower by a
  resolved margin (the interval of their difference lies wholly below 0). Filters
  whose paired interval includes 0 are not ordered by it: two such filters share a
  rank unless a third filter separates one of them. No correction for the many
  pairs is made; the intervals are 95 % each.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from torchhmc.evaluate.metrics import Interval, bootstrap_interval


@dataclass(frozen=True)
class Estimate:
    """A criterion of one filter: its value and its bootstrap draws (B,), same unit, from
    ``runs`` resampled runs (the interval's expansion; 0: unknown, not expanded)."""

    value: float
    draws: np.ndarray
    runs: int = 0


def paired_difference(a: Estimate, b: Estimate, confidence: float = 0.95) -> Interval:
    """A - B and its paired bootstrap interval; A's and B's draws must share run indices."""
    if a.draws.shape != b.draws.shape:
        raise ValueError(
            f"unpaired draws: {a.draws.shape} and {b.draws.shape}, expected the same bootstrap"
        )
    runs = min(a.runs, b.runs)
    return bootstrap_interval(a.value - b.value, a.draws - b.draws, confidence, None, runs)


def pool(figures: Sequence[Estimate]) -> Estimate:
    """The mean over cells of the figures and of their draws, draw by draw (the cells share
    run indices: still ``runs`` resampled units, the fewest of the cells')."""
    if not figures:
        raise ValueError("nothing to pool")
    return Estimate(
        float(np.mean([f.value for f in figures])),
        np.mean(np.stack([f.draws for f in figures]), axis=0),
        min(f.runs for f in figures),
    )


def difference_matrix(
    figures: Sequence[Estimate], confidence: float = 0.95
) -> list[list[Interval]]:
    """out[i][j]: figure i - figure j with its paired interval (n x n; the diagonal is 0)."""
    return [[paired_difference(a, b, confidence) for b in figures] for a in figures]


def interval_ranks(figures: Sequence[Estimate], confidence: float = 0.95) -> np.ndarray:
    """Ranks (n,) of figures where lower is better: 1 + how many others are lower by a
    resolved margin (their paired interval of other - this lies wholly below 0)."""
    diff = difference_matrix(figures, confidence)
    n = len(figures)
    return np.array([1.0 + sum(diff[j][i].hi < 0.0 for j in range(n) if j != i) for i in range(n)])
