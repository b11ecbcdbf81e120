"""Picking each filter's setting from a tuning study: the lowest RMSE, the same rule for all."""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

from torchhmc.evaluate.ranking import PAPER_FILTERS


def best_per_filter(
    records: Iterable[Mapping[str, Any]], knob: str = "dynamics_scale", criterion: str = "rmse_mm"
) -> dict[str, dict[str, Any]]:
    """For each filter, the record whose ``criterion`` is lowest, over the values of the
    setting ``knob`` (a key of the record's ``settings``). Ties go to the smaller
    knob value."""
    best: dict[str, dict[str, Any]] = {}
    for record in records:
        score = (float(record["metrics"][criterion]), float(record["settings"][knob]))
        held = best.get(record["filter"])
        if held is None or score < (
            float(held["metrics"][criterion]),
            float(held["settings"][knob]),
        ):
            best[record["filter"]] = dict(record)
    return best


def tuning_table(
    records: Iterable[Mapping[str, Any]], knob: str = "dynamics_scale", criterion: str = "rmse_mm"
) -> str:
    """A Markdown table: one row per filter, one column per knob value, the criterion
    with its interval in each cell and the chosen value in bold."""
    records = list(records)
    chosen = best_per_filter(records, knob, criterion)
    values = sorted({float(r["settings"][knob]) for r in records})
    cells: dict[tuple[str, float], str] = {}
    for r in records:
        m = r["metrics"]
        text = f"{m[criterion]:.1f} [{m[criterion + '_lo']:.1f}, {m[criterion + '_hi']:.1f}]"
        if r["key"] == chosen[r["filter"]]["key"]:
            text = f"**{text}**"
        cells[(r["filter"], float(r["settings"][knob]))] = text
    lines = [
        "| filter | " + " | ".join(f"{knob} {v:g}" for v in values) + " | chosen |",
        "|---|" + "---|" * (len(values) + 1),
    ]
    for name in sorted(
        chosen, key=lambda f: (PAPER_FILTERS.index(f) if f in PAPER_FILTERS else 99, f)
    ):
        row = [cells.get((name, v), "") for v in values]
        lines.append(
            f"| {name} | " + " | ".join(row) + f" | {float(chosen[name]['settings'][knob]):g} |"
        )
    return "\n".join(lines)
