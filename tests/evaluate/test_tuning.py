"""The tuning rule: each filter's lowest-RMSE setting, ties to the smaller value."""

from __future__ import annotations

from typing import Any

from torchhmc.evaluate.tuning import best_per_filter, tuning_table


def _record(filter_name: str, scale: float, rmse: float) -> dict[str, Any]:
    return {
        "key": f"seq__{filter_name}__b500__s{scale}",
        "filter": filter_name,
        "settings": {"dynamics_scale": scale},
        "metrics": {"rmse_mm": rmse, "rmse_mm_lo": rmse - 1, "rmse_mm_hi": rmse + 1},
    }


RECORDS = [
    _record("qrs", 0.5, 120.0),
    _record("qrs", 1.0, 110.0),
    _record("qrs", 2.0, 130.0),
    _record("apf", 0.5, 90.0),
    _record("apf", 1.0, 90.0),  # a tie: the smaller scale wins
    _record("condensation", 2.0, 150.0),
]


def test_the_lowest_rmse_wins_per_filter() -> None:
    best = best_per_filter(RECORDS)
    assert {f: r["settings"]["dynamics_scale"] for f, r in best.items()} == {
        "qrs": 1.0,
        "apf": 0.5,
        "condensation": 2.0,
    }


def test_the_table_marks_the_choice_in_the_paper_order() -> None:
    table = tuning_table(RECORDS).splitlines()
    assert table[0].startswith("| filter | dynamics_scale 0.5 | dynamics_scale 1 |")
    assert [line.split("|")[1].strip() for line in table[2:]] == ["condensation", "qrs", "apf"]
    qrs = table[3]
    assert "**110.0 [109.0, 111.0]**" in qrs and "120.0 [119.0, 121.0]" in qrs
    assert qrs.rstrip().endswith("| 1 |")
