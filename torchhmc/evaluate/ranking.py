"""Rank the filters on each criterion as the paper's Table 2 does, and compare with its ranks.

A budget cell is one (sequence, budget) pair. Every criterion is "lower is better".

With the jobs' bootstrap draws (``draws``, from the records), ranks tie within
the intervals (:func:`torchhmc.evaluate.paired.interval_ranks`): in each cell a
filter's rank is 1 + the number of filters lower than it by a paired difference
whose 95 % interval excludes 0; its rank on a sequence is the same rule applied
to the mean over that sequence's budgets (figures and draws pooled draw by
draw), and its overall rank to the mean over all cells. Without draws (tables
made before them), the point values are ranked strictly: 1 = the lowest value,
equal values share the average rank, the sequence and overall ranks rank the
mean cell rank. ``CriterionRanking.method`` says which.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from torchhmc.evaluate.paired import Estimate, interval_ranks, pool
from torchhmc.filters.registry import PAPER_FILTERS

#: The criteria the paper's Table 2 ranks the filters on (a subset of the study's
#: evaluate.metrics.CRITERIA), all "lower is better": RMSE (mm), dispersion (mm),
#: failure rate (share of frames in [0, 1]), bias (mm). The filters are ranked in
#: the paper's order, filters.registry.PAPER_FILTERS.
RANKED_CRITERIA: tuple[str, ...] = ("rmse_mm", "dispersion_mm", "failure_rate", "bias_mm")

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
    ``method``: ``"intervals"`` (ranks tie within the paired intervals) or
    ``"strict"`` (point values; some counted cell had no draws).
    """

    criterion: str
    filters: tuple[str, ...]
    per_sequence: dict[str, dict[str, float]]
    per_sequence_mean: dict[str, dict[str, float]]
    overall: dict[str, float]
    overall_mean: dict[str, float]
    cells: dict[str, tuple[int, ...]]
    incomplete: dict[str, tuple[int, ...]]
    method: str = "strict"


#: (sequence, budget, filter) -> the bootstrap draws (B,) of one criterion in that job.
Draws = Mapping[tuple[str, int, str], np.ndarray]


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


def order_filters(names: Iterable[str]) -> tuple[str, ...]:
    """The distinct ``names``: the paper's five in its order, then any other, sorted."""
    present = set(names)
    return tuple(f for f in PAPER_FILTERS if f in present) + tuple(
        sorted(present - set(PAPER_FILTERS))
    )


def _criterion_table(
    rows: Sequence[Mapping[str, Any]], criterion: str, compared: Sequence[str]
) -> tuple[dict[tuple[str, int], np.ndarray], dict[tuple[str, int, str], int]]:
    """(sequence, budget) -> the compared filters' values of ``criterion`` (NaN where a row
    is absent or has none), and each (sequence, budget, filter)'s runs (for the intervals'
    expansion). Two rows for one (sequence, filter, budget) raise ValueError."""
    column = {f: i for i, f in enumerate(compared)}
    table: dict[tuple[str, int], np.ndarray] = {}
    seen: set[tuple[str, int, str]] = set()
    runs_of: dict[tuple[str, int, str], int] = {}
    for r in rows:
        f = r["filter"]
        if f not in column:
            continue
        key = (str(r["sequence"]), int(r["budget"]))
        if (*key, f) in seen:
            raise ValueError(f"two rows for sequence {key[0]!r}, filter {f!r}, budget {key[1]}")
        seen.add((*key, f))
        value = r[criterion]
        runs_of[(*key, f)] = int(r.get("runs") or 0)
        cell = table.setdefault(key, np.full(len(compared), np.nan))
        cell[column[f]] = np.nan if value is None else float(value)
    return table, runs_of


def _paired_draws(
    draws: Draws, compared: Sequence[str], counted: Mapping[str, Sequence[int]]
) -> bool:
    """Whether every counted (sequence, budget) of every compared filter has draws, all of
    one shape (paired: the same run indices in every job)."""
    jobs = [(s, b, f) for s, budgets in counted.items() for b in budgets for f in compared]
    return (
        bool(compared)
        and all(job in draws for job in jobs)
        and len({np.shape(draws[job]) for job in jobs}) == 1
    )


@dataclass(frozen=True)
class _CellRanks:
    """The ranks over a set of (sequence, budget) cells: by the paired intervals of the
    compared filters' pooled figures when ``paired``, else the mean cell rank strictly."""

    table: Mapping[tuple[str, int], np.ndarray]
    runs_of: Mapping[tuple[str, int, str], int]
    compared: tuple[str, ...]
    draws: Draws | None
    paired: bool
    confidence: float

    def figures(self, cells: Sequence[tuple[str, int]]) -> list[Estimate]:
        """Each compared filter's figure pooled over ``cells``."""
        assert self.draws is not None
        draws = self.draws
        return [
            pool(
                [
                    Estimate(
                        float(self.table[c][i]), np.asarray(draws[(*c, f)]), self.runs_of[(*c, f)]
                    )
                    for c in cells
                ]
            )
            for i, f in enumerate(self.compared)
        ]

    def ranks(self, cells: Sequence[tuple[str, int]], mean_rank: np.ndarray) -> np.ndarray:
        """The compared filters' ranks (F,) over ``cells``, ``mean_rank`` (F,) their mean
        cell rank there."""
        if self.paired:
            return interval_ranks(self.figures(cells), self.confidence)
        return average_ranks(mean_rank)

    def by_name(self, values: np.ndarray) -> dict[str, float]:
        """(F,) values by the compared filter's name."""
        return dict(zip(self.compared, values.tolist(), strict=True))


def rank_criterion(
    rows: Sequence[Mapping[str, Any]],
    criterion: str,
    filters: Sequence[str] | None = None,
    draws: Draws | None = None,
    confidence: float = 0.95,
) -> CriterionRanking:
    """Rank ``filters`` (default: all in ``rows``) on ``criterion``, lower is better.

    ``rows``: one mapping per (sequence, filter, budget) with keys ``sequence``,
    ``filter``, ``budget`` and ``criterion`` (a number; NaN or None = no value).
    Two rows for one (sequence, filter, budget) raise ValueError. ``draws``: the
    criterion's bootstrap draws per job (paired: the same run indices in every job);
    with draws for every counted job the ranks tie within the intervals (the module
    docstring), otherwise they are strict.
    """
    compared = order_filters(r["filter"] for r in rows) if filters is None else tuple(filters)
    sequences = sorted({str(r["sequence"]) for r in rows})
    table, runs_of = _criterion_table(rows, criterion, compared)
    budgets = {seq: sorted(b for s, b in table if s == seq) for seq in sequences}
    counted = {
        seq: [b for b in budgets[seq] if np.isfinite(table[seq, b]).all()] for seq in sequences
    }
    paired = draws is not None and _paired_draws(draws, compared, counted)
    ranker = _CellRanks(table, runs_of, compared, draws, paired, confidence)
    per_sequence: dict[str, dict[str, float]] = {}
    per_sequence_mean: dict[str, dict[str, float]] = {}
    all_ranks: list[np.ndarray] = []
    for seq in sequences:
        if not counted[seq] or not compared:
            continue
        seq_cells = [(seq, b) for b in counted[seq]]
        ranks = np.stack([ranker.ranks([c], average_ranks(table[c])) for c in seq_cells])
        all_ranks.append(ranks)  # (budgets, filters)
        mean = ranks.mean(axis=0)
        per_sequence_mean[seq] = ranker.by_name(mean)
        per_sequence[seq] = ranker.by_name(ranker.ranks(seq_cells, mean))
    overall: dict[str, float] = {}
    overall_mean: dict[str, float] = {}
    if all_ranks:
        all_cells = [(seq, b) for seq in sequences if compared for b in counted[seq]]
        mean = np.concatenate(all_ranks).mean(axis=0)
        overall_mean = ranker.by_name(mean)
        overall = ranker.by_name(ranker.ranks(all_cells, mean))
    return CriterionRanking(
        criterion,
        compared,
        per_sequence,
        per_sequence_mean,
        overall,
        overall_mean,
        {seq: tuple(counted[seq]) for seq in sequences},
        {seq: tuple(b for b in budgets[seq] if b not in counted[seq]) for seq in sequences},
        "intervals" if paired else "strict",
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


def rank_filters(
    rows: Sequence[Mapping[str, Any]],
    criteria: Sequence[str] = RANKED_CRITERIA,
    draws: Mapping[str, Draws] | None = None,
) -> Ranking:
    """Rank the filters in ``rows`` on each of ``criteria`` and compare with the paper.

    ``rows`` as for :func:`rank_criterion`, with a value for each criterion;
    ``draws``: criterion -> its draws per job (:data:`Draws`), where there are any.
    """
    compared = order_filters(r["filter"] for r in rows)
    missing = tuple(f for f in PAPER_FILTERS if f not in compared)
    by_criterion = {
        c: rank_criterion(rows, c, compared, None if draws is None else draws.get(c))
        for c in criteria
    }
    # Table 2 ranks the paper's five among themselves: a filter of ours in the results
    # would push theirs down a place, so the agreement ranks them without it.
    theirs = tuple(f for f in compared if f in PAPER_RANKS)
    agree = {
        c: agreement(
            by_criterion[c].overall
            if theirs == compared
            else rank_criterion(rows, c, theirs, None if draws is None else draws.get(c)).overall,
            c,
        )
        for c in criteria
    }
    sequences = tuple(sorted({str(r["sequence"]) for r in rows}))
    return Ranking(compared, missing, sequences, by_criterion, agree)
