"""The study report: results.csv -> plots (the paper's Fig. 2), tables and the Table 2 ranking.

``write_report(results_dir)`` reads ``results_dir/results.csv`` (one row per
(sequence, filter, budget)) and, where the folder has them, the records' bootstrap
draws (``records/*.npz``: paired differences between filters, ranks that tie
within their intervals, torchhmc.evaluate.paired); draws PNG plots into
``results_dir/plots/`` and writes ``results_dir/report.md``.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import FuncFormatter, NullFormatter, NullLocator

from torchhmc.atomic import atomic_write
from torchhmc.errors import InputError
from torchhmc.evaluate.claims import TEXT_CLAIMS, ClaimCheck, check_claims, table2_claims
from torchhmc.evaluate.paired import Estimate, paired_difference, pool
from torchhmc.evaluate.ranking import (
    PAPER_FILTERS,
    PAPER_RANKS,
    RANKED_CRITERIA,
    CriterionRanking,
    Draws,
    Ranking,
    rank_filters,
)
from torchhmc.evaluate.records import ResultsStore

RESULTS_FILE = "results.csv"
REPORT_FILE = "report.md"
PLOTS_DIR = "plots"

#: Metrics with 95 % CI bounds in ``<name>_lo`` / ``<name>_hi``, shown in the tables.
INTERVAL_METRICS: tuple[str, ...] = (
    "rmse_mm",
    "dispersion_mm",
    "failure_rate",
    "lost_runs",
    "bias_mm",
)
TEXT_COLUMNS: tuple[str, ...] = ("sequence", "filter")
INT_COLUMNS: tuple[str, ...] = ("budget", "runs", "frames")
FLOAT_COLUMNS: tuple[str, ...] = (
    *(f"{m}{s}" for m in INTERVAL_METRICS for s in ("", "_lo", "_hi")),
    "fps",
    "seconds",
)
#: The columns the report reads; the runner writes more (mpjpe_mm, pck, seed, ...).
REQUIRED_COLUMNS: tuple[str, ...] = (*TEXT_COLUMNS, *INT_COLUMNS, *FLOAT_COLUMNS)


@dataclass(frozen=True)
class Metric:
    """How a metric is shown: its label with unit and the factor from the CSV's unit to it."""

    label: str
    scale: float


METRICS: dict[str, Metric] = {
    "rmse_mm": Metric("RMSE (mm)", 1.0),
    "dispersion_mm": Metric("dispersion (mm)", 1.0),
    # shares in [0, 1] in the CSV, percentages on the page
    "failure_rate": Metric("failure rate (%)", 100.0),
    "lost_runs": Metric("lost runs (%)", 100.0),
    "bias_mm": Metric("bias (mm)", 1.0),
    # the search diagnostic (torchhmc.pipeline.search): no intervals
    "search_gap_nats": Metric("search gap, truth - estimate (nats)", 1.0),
    "cue_fault_share": Metric("cue at fault (% of run-frames)", 100.0),
}
#: Plotted when results.csv has them (records made before the diagnostic do not).
SEARCH_METRICS: tuple[str, ...] = ("search_gap_nats", "cue_fault_share")

#: The paper's names, for legends.
FILTER_LABELS: dict[str, str] = {
    "condensation": "CONDENSATION",
    "qrs": "QRS",
    "partitioned": "PARTITIONED",
    "partitioned_qrs": "PARTITIONED QRS",
    "apf": "APF",
    "partitioned_annealed": "PARTITIONED ANNEALED (torchhmc)",
}
# Fixed per filter so that one filter has one colour and marker in every figure.
_COLOURS = ("tab:gray", "tab:orange", "tab:blue", "tab:red", "tab:green", "tab:purple")
_MARKERS = ("o", "s", "^", "D", "v", "P")


Results = dict[str, np.ndarray]
"""Columns of results.csv by name: ``sequence``/``filter`` as str arrays, the rest numeric."""


def _parse_number(text: str, source: Path, column: str, line: int, integer: bool) -> float:
    text = text.strip()
    if text == "" or text.lower() in ("nan", "na", "none"):
        if integer:
            raise InputError(source, column, f"line {line}: empty, expected an integer")
        return math.nan
    try:
        value = float(text)
    except ValueError:
        kind = "an integer" if integer else "a number"
        raise InputError(source, column, f"line {line}: got {text!r}, expected {kind}") from None
    if integer and value != int(value):
        raise InputError(source, column, f"line {line}: got {text!r}, expected an integer")
    return value


def read_results(results_dir: Path) -> Results:
    """Read ``results_dir/results.csv`` into columns; raises InputError naming file and column.

    Empty numeric cells and ``nan`` become NaN; ``budget``, ``runs`` and
    ``frames`` must be integers, budgets positive (they go on a log axis).
    One (sequence, filter, budget) may appear only once.
    """
    results_dir = Path(results_dir)
    if not results_dir.is_dir():
        raise InputError(
            results_dir, None, "no such folder, expected a study results folder holding results.csv"
        )
    path = results_dir / RESULTS_FILE
    if not path.is_file():
        raise InputError(path, None, "missing, expected the study runner's results table")
    with path.open(newline="", encoding="utf-8") as fh:
        reader = csv.DictReader(fh)
        header = [h.strip() for h in reader.fieldnames or []]
        if not header:
            raise InputError(path, None, "empty, expected a header line and one row per job")
        missing = [c for c in REQUIRED_COLUMNS if c not in header]
        if missing:
            also = f" (also missing: {', '.join(missing[1:])})" if missing[1:] else ""
            raise InputError(
                path, missing[0], f"column missing{also}, expected the study runner's columns"
            )
        reader.fieldnames = header
        rows: list[dict[str, Any]] = []
        lines: list[int] = []  # the file's line of each row, for messages
        for r in reader:
            if any((v or "").strip() for v in r.values() if isinstance(v, str)):
                rows.append(r)
                lines.append(reader.line_num)
    if not rows:
        raise InputError(path, None, "no rows, expected one row per (sequence, filter, budget)")

    columns: Results = {}
    for c in TEXT_COLUMNS:
        values = [(r[c] or "").strip() for r in rows]
        for line, v in zip(lines, values, strict=True):
            if not v:
                raise InputError(path, c, f"line {line}: empty, expected a name")
        columns[c] = np.array(values, dtype=str)
    for c in (*INT_COLUMNS, *FLOAT_COLUMNS):
        integer = c in INT_COLUMNS
        values = [
            _parse_number(r[c] or "", path, c, line, integer)
            for line, r in zip(lines, rows, strict=True)
        ]
        columns[c] = np.array(values, dtype=np.int64 if integer else float)
    for c in SEARCH_METRICS:  # optional: older tables lack them
        if c in header:
            values = [
                _parse_number(r[c] or "", path, c, line, False)
                for line, r in zip(lines, rows, strict=True)
            ]
            columns[c] = np.array(values, dtype=float)
    bad = np.flatnonzero(columns["budget"] <= 0)
    if bad.size:
        raise InputError(
            path, "budget", f"line {lines[bad[0]]}: got {columns['budget'][bad[0]]}, expected > 0"
        )
    seen: dict[tuple[str, str, int], int] = {}
    for i, key in enumerate(
        zip(
            columns["sequence"].tolist(),
            columns["filter"].tolist(),
            columns["budget"].tolist(),
            strict=True,
        )
    ):
        if key in seen:
            raise InputError(
                path,
                None,
                f"lines {lines[seen[key]]} and {lines[i]} are both sequence {key[0]!r}, filter "
                f"{key[1]!r}, budget {key[2]}, expected one row per job",
            )
        seen[key] = i
    return columns


def _rows(results: Results) -> list[dict[str, Any]]:
    keys = ("sequence", "filter", "budget", "runs", *RANKED_CRITERIA)
    n = len(results["sequence"])
    return [{k: results[k][i].item() for k in keys} for i in range(n)]


def _filters(results: Results) -> list[str]:
    present = set(results["filter"].tolist())
    return [f for f in PAPER_FILTERS if f in present] + sorted(present - set(PAPER_FILTERS))


def _grid(
    results: Results, column: str, sequences: list[str], filters: list[str], budgets: list[int]
) -> np.ndarray:
    """``column`` as (filters, sequences, budgets), NaN where no row."""
    out = np.full((len(filters), len(sequences), len(budgets)), np.nan)
    fi = {f: i for i, f in enumerate(filters)}
    si = {s: i for i, s in enumerate(sequences)}
    bi = {b: i for i, b in enumerate(budgets)}
    f_idx = np.array([fi[f] for f in results["filter"].tolist()])
    s_idx = np.array([si[s] for s in results["sequence"].tolist()])
    b_idx = np.array([bi[b] for b in results["budget"].tolist()])
    out[f_idx, s_idx, b_idx] = results[column]
    return out


def _nanmean(a: np.ndarray, axis: int) -> np.ndarray:
    # np.nanmean warns on all-NaN slices, which are normal here (a filter absent at a budget)
    count = np.isfinite(a).sum(axis=axis)
    total = np.where(np.isfinite(a), a, 0.0).sum(axis=axis)
    return np.where(count > 0, total / np.maximum(count, 1), np.nan)


def _log_budget_axis(ax: Any, budgets: list[int]) -> None:
    ax.set_xscale("log")
    ax.set_xticks(budgets)
    ax.set_xticklabels([str(b) for b in budgets])
    # log axes add minor ticks with labels like 3x10^2 that crowd the budgets
    ax.xaxis.set_minor_locator(NullLocator())
    ax.xaxis.set_minor_formatter(NullFormatter())
    ax.set_xlabel("likelihood evaluations per frame")
    ax.grid(True, alpha=0.3)


def _save(fig: Figure, path: Path) -> Path:
    FigureCanvasAgg(fig)  # Agg explicitly: no display, no pyplot global state
    return atomic_write(path, lambda tmp: fig.savefig(tmp, format="png", dpi=110))


def _plot_criterion(
    path: Path,
    metric: str,
    mean: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    sequences: list[str],
    filters: list[str],
    budgets: list[int],
) -> Path:
    """One panel per sequence plus "all sequences"; arrays (filters, sequences, budgets)."""
    scale = METRICS[metric].scale
    # errors below/above the mean; a missing bound draws no bar on that side
    below = np.nan_to_num(np.clip(mean - lo, 0.0, None)) * scale
    above = np.nan_to_num(np.clip(hi - mean, 0.0, None)) * scale
    # Only budgets every sequence has: a mean over a varying set of sequences
    # would move with the sequences' difficulty, not the filter's accuracy.
    all_mean = mean.mean(axis=1) * scale
    all_half = _nanmean((hi - lo) / 2.0, axis=1) * scale
    n_panels = len(sequences) + 1
    ncols = min(3, n_panels)
    nrows = math.ceil(n_panels / ncols)
    fig = Figure(figsize=(4.6 * ncols, 3.6 * nrows), layout="constrained")
    axes = fig.subplots(nrows, ncols, squeeze=False).ravel()
    x = np.array(budgets, dtype=float)
    for p in range(n_panels):
        ax = axes[p]
        for i, f in enumerate(filters):
            if p < len(sequences):
                y, err = mean[i, p] * scale, np.stack([below[i, p], above[i, p]])
            else:
                y, err = all_mean[i], np.nan_to_num(all_half[i])
            keep = np.isfinite(y)
            if not keep.any():
                continue
            ax.errorbar(
                x[keep],
                y[keep],
                yerr=err[..., keep],
                label=FILTER_LABELS.get(f, f),
                color=_COLOURS[PAPER_FILTERS.index(f) if f in PAPER_FILTERS else -1],
                marker=_MARKERS[PAPER_FILTERS.index(f) if f in PAPER_FILTERS else -1],
                markersize=4,
                capsize=3,
                linewidth=1.2,
            )
        _log_budget_axis(ax, budgets)
        ax.set_ylabel(METRICS[metric].label)
        ax.set_title(
            sequences[p] if p < len(sequences) else f"all sequences (mean of {len(sequences)})"
        )
    for ax in axes[n_panels:]:
        ax.set_visible(False)
    # one legend below the panels, where it hides no data
    legend: dict[str, Any] = {}
    for ax in axes[:n_panels]:
        for handle, label in zip(*ax.get_legend_handles_labels(), strict=True):
            legend.setdefault(label, handle)
    fig.legend(
        list(legend.values()),
        list(legend),
        loc="outside lower center",
        ncols=len(filters),
        fontsize="small",
    )
    return _save(fig, path)


def _plot_fps(
    path: Path, fps: np.ndarray, sequences: list[str], filters: list[str], budgets: list[int]
) -> Path:
    """Speed (frames/s) by budget, mean over sequences; ``fps`` (filters, sequences, budgets)."""
    fig = Figure(figsize=(5.6, 4.0), layout="constrained")
    ax = fig.subplots()
    x = np.array(budgets, dtype=float)
    mean = _nanmean(fps, axis=1)
    for i, f in enumerate(filters):
        keep = np.isfinite(mean[i]) & (mean[i] > 0)
        if keep.any():
            ax.plot(
                x[keep],
                mean[i, keep],
                label=FILTER_LABELS.get(f, f),
                color=_COLOURS[PAPER_FILTERS.index(f) if f in PAPER_FILTERS else -1],
                marker=_MARKERS[PAPER_FILTERS.index(f) if f in PAPER_FILTERS else -1],
                markersize=4,
            )
    _log_budget_axis(ax, budgets)
    # fps falls roughly as 1 / budget: a log axis keeps every budget readable
    if np.isfinite(mean).any() and (mean[np.isfinite(mean)] > 0).any():
        ax.set_yscale("log")
        ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    ax.set_ylabel("frames per second")
    ax.set_title(f"speed, mean over {len(sequences)} sequences")
    ax.legend(fontsize="small")
    return _save(fig, path)


def _fmt(value: float, digits: int = 1) -> str:
    return "–" if not np.isfinite(value) else f"{value:.{digits}f}"


def _fmt_ci(value: float, lo: float, hi: float, scale: float, digits: int = 1) -> str:
    if not np.isfinite(value):
        return "–"
    if not (np.isfinite(lo) and np.isfinite(hi)):
        return _fmt(value * scale, digits)
    return f"{value * scale:.{digits}f} ± {(hi - lo) / 2.0 * scale:.{digits}f}"


def _fmt_rank(rank: float | None) -> str:
    if rank is None or not np.isfinite(rank):
        return "–"
    return str(int(rank)) if rank == int(rank) else f"{rank:g}"


def _fmt_span(values: np.ndarray) -> str:
    lo, hi = int(values.min()), int(values.max())
    return str(lo) if lo == hi else f"{lo}–{hi}"


def _fmt_seconds(seconds: float) -> str:
    if not np.isfinite(seconds):
        return "–"
    h, rest = divmod(round(seconds), 3600)
    m, s = divmod(rest, 60)
    return f"{seconds:.0f} s ({h}:{m:02d}:{s:02d})"


def _sequence_table(results: Results, sequence: str, filters: list[str]) -> list[str]:
    sel = np.flatnonzero(results["sequence"] == sequence)
    heads = ["filter", "budget", *(METRICS[m].label for m in INTERVAL_METRICS), "fps"]
    lines = ["| " + " | ".join(heads) + " |", "|" + "---|" * len(heads)]
    # rows by filter in the paper's order, then by budget
    order = sorted(
        sel.tolist(), key=lambda i: (filters.index(results["filter"][i]), results["budget"][i])
    )
    for i in order:
        cells = [str(results["filter"][i]), str(results["budget"][i])]
        for m in INTERVAL_METRICS:
            cells.append(
                _fmt_ci(
                    results[m][i],
                    results[f"{m}_lo"][i],
                    results[f"{m}_hi"][i],
                    METRICS[m].scale,
                )
            )
        cells.append(_fmt(results["fps"][i], 2))
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def _paired_section(results: Results, ranking: Ranking, draws: Mapping[str, Draws]) -> list[str]:
    """Every pair of filters' difference pooled over the counted cells, with its interval."""
    lines = [
        "## Paired differences",
        "",
        "Filter A minus filter B, the mean over the (sequence, budget) cells counted in "
        "the ranking, run r of A paired with run r of B (same seed and rendering); the "
        "95 % interval is the paired bootstrap over runs (the same resampled run indices "
        "in every job and cell). **Bold**: the interval excludes 0, so the order of A and B "
        "is resolved. Per cell: `scripts/paired_difference.py`.",
        "",
    ]
    value = {
        (str(s), int(b), str(f)): {
            "runs": int(results["runs"][i]),
            **{c: float(results[c][i]) for c in RANKED_CRITERIA},
        }
        for i, (s, f, b) in enumerate(
            zip(results["sequence"], results["filter"], results["budget"], strict=True)
        )
    }
    heads = ["A", "B", *(METRICS[c].label for c in RANKED_CRITERIA)]
    rows: list[str] = []
    filters = ranking.filters
    for i, a in enumerate(filters):
        for b in filters[i + 1 :]:
            cells_out = [a, b]
            for c in RANKED_CRITERIA:
                cr: CriterionRanking = ranking.criteria[c]
                if cr.method != "intervals":
                    cells_out.append("–")
                    continue
                cells = [(s, bud) for s, buds in cr.cells.items() for bud in buds]

                def figure(f: str, c: str = c, cells: list = cells) -> Estimate:
                    return pool(
                        [
                            Estimate(value[(*k, f)][c], draws[c][(*k, f)], value[(*k, f)]["runs"])
                            for k in cells
                        ]
                    )

                d = paired_difference(figure(a), figure(b))
                scale, unit = METRICS[c].scale, METRICS[c].label.split("(")[-1].rstrip(")")
                text = f"{d.value * scale:+.1f} [{d.lo * scale:+.1f}, {d.hi * scale:+.1f}] {unit}"
                cells_out.append(f"**{text}**" if d.lo > 0 or d.hi < 0 else text)
            rows.append("| " + " | ".join(cells_out) + " |")
    return [*lines, "| " + " | ".join(heads) + " |", "|" + "---|" * len(heads), *rows, ""]


#: Table 2's pairs, then section 4.2's statements (torchhmc.evaluate.claims).
PAPER_CLAIMS = (*table2_claims(), *TEXT_CLAIMS)


def _claims_section(checks: list[ClaimCheck]) -> list[str]:
    """The paper's statements, one paired test each, and a count of the verdicts."""
    heads = ["source", "criterion", "claim", "budgets", "cells", "A − B [95 %]", "p", "Holm p"]
    rows = []
    for c in checks:
        m = METRICS[c.claim.criterion]
        unit = m.label.split("(")[-1].rstrip(")")
        budgets = "all" if c.claim.budgets is None else "–".join(map(str, c.claim.budgets))
        if c.difference is None or c.p is None or c.p_holm is None:
            diff, p, p_holm = "–", "–", "–"
        else:
            d = c.difference
            diff = f"{d.value * m.scale:+.1f} [{d.lo * m.scale:+.1f}, {d.hi * m.scale:+.1f}] {unit}"
            p, p_holm = str(c.p).removeprefix("p = ").removeprefix("p "), f"{c.p_holm:.2g}"
        claim = f"{c.claim.lower} < {c.claim.higher}: **{c.verdict}**"
        rows.append(
            "| "
            + " | ".join([c.claim.source, m.label, claim, budgets, str(c.cells), diff, p, p_holm])
            + " |"
        )
    count = {v: sum(c.verdict == v for c in checks) for v in ("reproduced", "reversed")}
    noise = sum(c.verdict == "within noise" for c in checks)
    held = sum(c.verdict != "within noise" and (c.p_holm or 1.0) < 0.05 for c in checks)
    return [
        "## The paper's claims, tested",
        "",
        "Each of the paper's statements about the filters' order, as \"A is lower than B\": "
        "Table 2's pairs (every two filters it ranks apart, over all cells) and section "
        '4.2\'s sentences read literally ("few particles": budgets up to 500; "many", '
        '"N > 1000": 2000). A − B is pooled over the cells both filters have, paired by run, '
        'with its 95 % bootstrap interval and the two-sided p-value that inverts it ("normal '
        'tail": fewer than 5 draws beyond 0, the tail from a normal fit to the draws). '
        "**reproduced**: the interval lies below 0; **reversed**: "
        "above; **within noise**: the runs do not order the two (not evidence that they are "
        "equal). Holm p: adjusted over every claim of the table (family-wise 5 %).",
        "",
        f"{count['reproduced']} reproduced, {count['reversed']} reversed, {noise} within noise "
        f"of {len(checks)}; {held} of the resolved ones hold after Holm's adjustment.",
        "",
        "| " + " | ".join(heads) + " |",
        "|" + "---|" * len(heads),
        *rows,
        "",
    ]


def _ranking_section(ranking: Ranking) -> list[str]:
    tied = all(cr.method == "intervals" for cr in ranking.criteria.values())
    rule = (
        "In each (sequence, budget) cell a filter's rank is 1 + the number of filters lower "
        "than it by a paired difference whose 95 % interval excludes 0: filters the runs "
        "cannot separate share a rank. Its rank on a sequence applies the same rule to the "
        "mean over that sequence's budgets, its overall rank to the mean over all cells "
        "(figures and bootstrap draws pooled draw by draw); the mean rank column is the "
        "mean cell rank."
        if tied
        else "In each (sequence, budget) cell the filters are ranked on the criterion's point "
        "value, ties sharing the average rank; a filter's rank on a sequence ranks its mean "
        "cell rank over the budgets, and its overall rank ranks its mean over all cells. "
        "These ranks are strict: the records hold no bootstrap draws (made before they "
        "were kept), so differences inside the intervals order the filters too."
    )
    lines = [
        "## Ranking (the paper's Table 2)",
        "",
        f"Ranks are 1 = best (lowest value). {rule} Only cells where every filter compared "
        "has a value count. The last column is the paper's rank.",
        "",
    ]
    if ranking.missing:
        lines += [
            f"Not in the results, so left out of the ranking: {', '.join(ranking.missing)}. "
            "For the agreement the paper's ranks are re-ranked among the filters present.",
            "",
        ]
    seqs = list(ranking.sequences)
    for c in RANKED_CRITERIA:
        cr = ranking.criteria[c]
        label = METRICS[c].label
        heads = ["filter", *seqs, "mean rank", "overall", "paper"]
        lines += [
            f"### {label}",
            "",
            "| " + " | ".join(heads) + " |",
            "|" + "---|" * len(heads),
        ]
        for f in ranking.filters:
            paper = PAPER_RANKS.get(f, {}).get(c)
            cells = [
                f,
                *(_fmt_rank(cr.per_sequence.get(s, {}).get(f)) for s in seqs),
                _fmt(cr.overall_mean.get(f, math.nan), 2),
                _fmt_rank(cr.overall.get(f)),
                "–" if paper is None else str(paper),
            ]
            lines.append("| " + " | ".join(cells) + " |")
        used = sum(len(v) for v in cr.cells.values())
        left = [f"{s} at {b}" for s in seqs for b in cr.incomplete.get(s, ())]
        note = f"{used} of {used + len(left)} (sequence, budget) cells counted"
        note += f"; left out, a filter has no value: {', '.join(left)}." if left else "."
        lines += ["", note, ""]
    lines += [
        "### Agreement with the paper",
        "",
        "Spearman's rank correlation between our overall ranks and the paper's "
        "(1 = the same order, -1 = reversed), and how many filters hold the paper's rank.",
        "",
        "| criterion | Spearman ρ | same rank | filters compared |",
        "|---|---|---|---|",
    ]
    for c in RANKED_CRITERIA:
        a = ranking.agreement[c]
        lines.append(f"| {METRICS[c].label} | {_fmt(a.spearman, 2)} | {a.same} | {a.n} |")
    return lines


def _figures(
    results: Results,
    plots: Path,
    sequences: list[str],
    filters: list[str],
    budgets: list[int],
) -> list[tuple[str, Path, str]]:
    """The report's plots, drawn into ``plots``: (title, path, caption) each; every
    criterion, the search diagnostic where results hold it, and the frame rate."""

    def grid(column: str) -> np.ndarray:
        return _grid(results, column, sequences, filters, budgets)

    figures: list[tuple[str, Path, str]] = []
    for m in RANKED_CRITERIA:
        path = _plot_criterion(
            plots / f"{m}.png",
            m,
            grid(m),
            grid(f"{m}_lo"),
            grid(f"{m}_hi"),
            sequences,
            filters,
            budgets,
        )
        figures.append(
            (
                METRICS[m].label,
                path,
                f"{METRICS[m].label} against the budget (lower is better).",
            )
        )
    for m in SEARCH_METRICS:
        if m not in results or not np.isfinite(results[m]).any():
            continue
        path = _plot_criterion(
            plots / f"{m}.png", m, grid(m), grid(m), grid(m), sequences, filters, budgets
        )
        figures.append(
            (
                METRICS[m].label,
                path,
                f"{METRICS[m].label} against the budget: a large error with a low cue-at-fault "
                "share is the search's fault, with a high one the cue's.",
            )
        )
    fps_path = _plot_fps(plots / "fps.png", grid("fps"), sequences, filters, budgets)
    figures.append(
        (
            "speed",
            fps_path,
            "Frames per second against the budget (log-log), mean over the sequences.",
        )
    )
    return figures


def _header(
    results: Results,
    results_dir: Path,
    sequences: list[str],
    filters: list[str],
    budgets: list[int],
) -> list[str]:
    """The report's title, the grid's size and the plots' legend."""
    return [
        "# Study report",
        "",
        f"From `{RESULTS_FILE}` in `{results_dir.name or results_dir}`.",
        "",
        "| sequences | filters | budgets | runs per job | frames per sequence | jobs | job time |",
        "|---|---|---|---|---|---|---|",
        f"| {len(sequences)} | {len(filters)} | {', '.join(str(b) for b in budgets)} "
        f"| {_fmt_span(results['runs'])} | {_fmt_span(results['frames'])} "
        f"| {len(results['sequence'])} | {_fmt_seconds(float(np.nansum(results['seconds'])))} |",
        "",
        f"Filters: {', '.join(filters)}.",
        "",
        "## Plots",
        "",
        "As the paper's Fig. 2: one panel per sequence, x = likelihood evaluations per frame "
        "(log scale), one line per filter, error bars the 95 % confidence intervals from "
        "results.csv. The last panel, all sequences, is the mean over the sequences of their "
        "values, drawn only at budgets every sequence has; its error bars are the mean of "
        "the sequences' CI half-widths, a guide to the spread, not a CI of the mean.",
        "",
    ]


def write_report(results_dir: Path) -> Path:
    """Write ``results_dir/report.md`` and PNG plots in ``results_dir/plots/``; returns its path.

    Raises :class:`InputError` when the folder or results.csv is missing,
    empty, or lacks a column the report needs.
    """
    results_dir = Path(results_dir)
    results = read_results(results_dir)
    sequences = sorted(set(results["sequence"].tolist()))
    filters = _filters(results)
    budgets = sorted(set(results["budget"].tolist()))
    draws = ResultsStore(results_dir).draws()
    ranking = rank_filters(_rows(results), draws=draws)
    figures = _figures(results, results_dir / PLOTS_DIR, sequences, filters, budgets)
    lines = _header(results, results_dir, sequences, filters, budgets)
    for title, path, caption in figures:
        rel = path.relative_to(results_dir).as_posix()
        lines += [f"![{title}]({rel})", "", f"*{caption}*", ""]
    lines += [
        "## Results per sequence",
        "",
        "Each cell is the mean over the runs ± half the width of its 95 % confidence "
        "interval. Failure rate and lost runs (the share of runs that lose track for good) "
        "are in %.",
        "",
    ]
    for s in sequences:
        frames = results["frames"][results["sequence"] == s]
        lines += [
            f"### {s}",
            "",
            f"{_fmt_span(frames)} frames, {_fmt_span(results['runs'][results['sequence'] == s])}"
            " runs per job.",
            "",
            *_sequence_table(results, s, filters),
            "",
        ]
    lines += _ranking_section(ranking)
    if any(cr.method == "intervals" for cr in ranking.criteria.values()):
        lines += ["", *_paired_section(results, ranking, draws)]
        lines += ["", *_claims_section(check_claims(_rows(results), draws, PAPER_CLAIMS))]
    text = "\n".join(lines).rstrip("\n") + "\n"

    def write(tmp: Path) -> None:
        tmp.write_text(text, encoding="utf-8")

    return atomic_write(results_dir / REPORT_FILE, write)
