"""Rank the filters on each criterion as the paper's Table 2 does, and compare with its ranks.

A budget cell is one (sequence, budget) pair. In each cell the filters are
ranked on a criterion (1 = the lowest value, ties get the average rank); a
filter's rank on a sequence is the rank of its mean cell rank over that
sequence's budgets, and its overall rank is the rank of its mean over all
cells. Every criterion is "lower is better".
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from torchhmc.filters.registry import PAPER_FILTERS

#: The study's criteria, all "lower is better": RMSE (mm), dispersion (mm),
#: failure rate (share of frames in [0, 1]), bias (mm).
CRITERIA: tuple[str, ...] = ("rmse_mm", "dispersion_mm", "failure_rate", "bias_mm")

#: The five filters in the paper's order, as ``make_filter`` names them.
FILTERS: tuple[str, ...] = PAPER_FILTERS

#: The paper's Table 2: the rank (1 = best) of each filter on each criterion.
PAPER_RANKS: dict[str, dict[str, int]] = {
    "condensation": {"rmse_mm": 5, "dispersion_mm": 5, "failure_rate": 5, "bias_mm": 5},
    "qrs": {"rmse_mm": 4, "dispersion_mm": 4, "failure_rate": 4, "bias_mm": 4},
    "partitioned": {"rmse_mm": 3, "dispersion_mm": 2, "failure_rate": 3, "bias_mm": 3},
    "partitioned_qrs": {"rmse_mm": 1, "dispersion_mm": 1, "failure_rate": 1, "bias_mm": 2},
    "apf": {"rmse_mm": 2, "dispersion_mm": 3, "failure_rate": 2, "bias_mm": 1},
}


def average_ranks(values: np.ndarray) -> np.ndarray:
    """Ranks along the last axis, 1 = the lowest value, tied values share their average rank.

    ``values`` (..., n) of any unit; returns float ranks of the same shape.
    NaN compares unequal to everything, so callers drop NaN cells first.
    """
    v = np.asarray(values, dtype=float)
    # A value with k smaller values and e equal ones (itself included) takes the
    # ranks k+1 .. k+e, whose mean is k + (e + 1) / 2. O(n^2), n = a handful of filters.
    below = (v[..., None, :] < v[..., :, None]).sum(axis=-1)
    equal = (v[..., None, :] == v[..., :, None]).sum(axis=-1)
    return below + (equal + 1) / 2.0


def spearman(a: Sequence[float] | np.ndarray, b: Sequence[float] | np.ndarray) -> float:
    """Spearman's rank correlation of two paired samples, in [-1, 1].

    Both samples are ranked (ties averaged), then correlated by Pearson's
    formula, which is the exact coefficient with ties too (the textbook
    ``1 - 6 sum d^2 / (n (n^2 - 1))`` only holds without them). NaN when
    there are fewer than two pairs or one sample is constant.
    """
    x = np.asarray(a, dtype=float)
    y = np.asarray(b, dtype=float)
    if x.shape != y.shape or x.ndim != 1:
        raise ValueError(f"spearman needs two 1-D samples of one length, got {x.shape}, {y.shape}")
    if x.size < 2:
        return float("nan")
    rx = average_ranks(x) - (x.size + 1) / 2.0
    ry = average_ranks(y) - (y.size + 1) / 2.0
    denom = np.sqrt((rx * rx).sum() * (ry * ry).sum())
    if denom == 0.0:
        return float("nan")
    return float((rx * ry).sum() / denom)


@dataclass(frozen=True)
class CriterionRanking:
    """The filters' ranks on one criterion (ranks are floats: ties give halves).

    ``per_sequence[seq][filter]`` is the rank on that sequence and
    ``per_sequence_mean`` the mean cell rank it was ranked from; ``overall`` and
    ``overall_mean`` the same over all cells. ``cells[seq]`` lists the budgets
    that counted (those where every compared filter has a finite value) and
    ``incomplete[seq]`` those left out; a sequence with no counted budget is
    absent from ``per_sequence``. ``overall`` is empty when no cell counted.
    """

    criterion: str
    filters: tuple[str, ...]
    per_sequence: dict[str, dict[str, float]]
    per_sequence_mean: dict[str, dict[str, float]]
    overall: dict[str, float]
    overall_mean: dict[str, float]
    cells: dict[str, tuple[int, ...]]
    incomplete: dict[str, tuple[int, ...]]


@dataclass(frozen=True)
class Agreement:
    """How our ranks on one criterion agree with the paper's, over the filters in both.

    ``spearman`` in [-1, 1] (NaN with under two filters or constant ranks);
    ``same`` counts the filters whose rank equals the paper's after the paper's
    ranks are re-ranked among the filters compared (the same as the paper's
    own ranks when all five are present); ``n`` filters were compared.
    """

    criterion: str
    spearman: float
    same: int
    n: int


@dataclass(frozen=True)
class Ranking:
    """All criteria's rankings and their agreement with the paper.

    ``filters``: the compared filters (the paper's order, then any others by
    name); ``missing``: the paper's filters absent from the results.
    """

    filters: tuple[str, ...]
    missing: tuple[str, ...]
    sequences: tuple[str, ...]
    criteria: dict[str, CriterionRanking]
    agreement: dict[str, Agreement]


def _order_filters(names: Iterable[str]) -> tuple[str, ...]:
    present = set(names)
    return tuple(f for f in FILTERS if f in present) + tuple(sorted(present - set(FILTERS)))


def rank_criterion(
    rows: Sequence[Mapping[str, Any]],
    criterion: str,
    filters: Sequence[str] | None = None,
) -> CriterionRanking:
    """Rank ``filters`` (default: all in ``rows``) on ``criterion``, lower is better.

    ``rows``: one mapping per (sequence, filter, budget) with keys ``sequence``,
    ``filter``, ``budget`` and ``criterion`` (a number; NaN or None = no value).
    Two rows for one (sequence, filter, budget) raise ValueError.
    """
    compared = _order_filters(r["filter"] for r in rows) if filters is None else tuple(filters)
    column = {f: i for i, f in enumerate(compared)}
    sequences = sorted({str(r["sequence"]) for r in rows})
    # (sequence, budget) -> values of the compared filters, NaN where a row is absent
    table: dict[tuple[str, int], np.ndarray] = {}
    seen: set[tuple[str, int, str]] = set()
    for r in rows:
        f = r["filter"]
        if f not in column:
            continue
        key = (str(r["sequence"]), int(r["budget"]))
        if (*key, f) in seen:
            raise ValueError(f"two rows for sequence {key[0]!r}, filter {f!r}, budget {key[1]}")
        seen.add((*key, f))
        value = r[criterion]
        cell = table.setdefault(key, np.full(len(compared), np.nan))
        cell[column[f]] = np.nan if value is None else float(value)

    per_sequence: dict[str, dict[str, float]] = {}
    per_sequence_mean: dict[str, dict[str, float]] = {}
    cells: dict[str, tuple[int, ...]] = {}
    incomplete: dict[str, tuple[int, ...]] = {}
    all_ranks: list[np.ndarray] = []
    for seq in sequences:
        budgets = sorted(b for s, b in table if s == seq)
        full = [b for b in budgets if np.isfinite(table[seq, b]).all()]
        cells[seq] = tuple(full)
        incomplete[seq] = tuple(b for b in budgets if b not in full)
        if not full or not compared:
            continue
        ranks = average_ranks(np.stack([table[seq, b] for b in full]))  # (budgets, filters)
        all_ranks.append(ranks)
        mean = ranks.mean(axis=0)
        per_sequence_mean[seq] = dict(zip(compared, mean.tolist(), strict=True))
        per_sequence[seq] = dict(zip(compared, average_ranks(mean).tolist(), strict=True))

    overall: dict[str, float] = {}
    overall_mean: dict[str, float] = {}
    if all_ranks:
        mean = np.concatenate(all_ranks).mean(axis=0)
        overall_mean = dict(zip(compared, mean.tolist(), strict=True))
        overall = dict(zip(compared, average_ranks(mean).tolist(), strict=True))
    return CriterionRanking(
        criterion,
        compared,
        per_sequence,
        per_sequence_mean,
        overall,
        overall_mean,
        cells,
        incomplete,
    )


def agreement(ranks: Mapping[str, float], criterion: str) -> Agreement:
    """Compare ``ranks`` (filter -> our rank on ``criterion``) with the paper's Table 2.

    Only filters in both count; the paper's ranks are re-ranked among them so
    that, say, four filters are compared on ranks 1..4 on both sides.
    """
    common = [f for f in ranks if f in PAPER_RANKS]
    ours = np.array([ranks[f] for f in common], dtype=float)
    paper = np.array([PAPER_RANKS[f][criterion] for f in common], dtype=float)
    same = int((average_ranks(paper) == ours).sum()) if common else 0
    return Agreement(criterion, spearman(ours, paper), same, len(common))


def rank_filters(rows: Sequence[Mapping[str, Any]], criteria: Sequence[str] = CRITERIA) -> Ranking:
    """Rank the filters in ``rows`` on each of ``criteria`` and compare with the paper.

    ``rows`` as for :func:`rank_criterion`, with a value for each criterion.
    """
    compared = _order_filters(r["filter"] for r in rows)
    missing = tuple(f for f in FILTERS if f not in compared)
    by_criterion = {c: rank_criterion(rows, c, compared) for c in criteria}
    agree = {c: agreement(by_criterion[c].overall, c) for c in criteria}
    sequences = tuple(sorted({str(r["sequence"]) for r in rows}))
    return Ranking(compared, missing, sequences, by_criterion, agree)
