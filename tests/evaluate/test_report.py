"""The study report: ranks against hand-computed ones, Spearman, the written report, its errors."""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from torchhmc.apps.report import main
from torchhmc.errors import InputError
from torchhmc.evaluate.ranking import (
    PAPER_FILTERS,
    PAPER_RANKS,
    RANKED_CRITERIA,
    agreement,
    average_ranks,
    rank_criterion,
    rank_filters,
    spearman,
)
from torchhmc.evaluate.report import REQUIRED_COLUMNS, read_results, write_report

METRICS = ("rmse_mm", "mpjpe_mm", "pck", "dispersion_mm", "failure_rate", "lost_runs", "bias_mm")
COLUMNS = [
    "sequence",
    "filter",
    "budget",
    "runs",
    "frames",
    "particles",
    *(f"{m}{s}" for m in METRICS for s in ("", "_lo", "_hi")),
    "fps",
    "seconds",
    "seed",
    "code_version",
]

# RMSE (mm) by sequence, budget and filter, chosen for hand-computed ranks (apf absent):
#   seq_a  100: 50 40 40 30 -> 4 2.5 2.5 1      1000: 30 25 20 10 -> 4 3 2 1
#          mean 4 2.75 2.25 1                    -> rank 4 3 2 1
#   seq_b  100: 10 20 30 40 -> 1 2 3 4          1000: 20 10 30 40 -> 2 1 3 4
#          mean 1.5 1.5 3 4                      -> rank 1.5 1.5 3 4 (a tie)
#          500: partitioned_qrs has no row, so the cell does not count
#   overall mean over 4 cells: 2.75 2.125 2.625 2.5 -> rank 4 1 3 2
HAND_RMSE = {
    ("seq_a", 100): (50, 40, 40, 30),
    ("seq_a", 1000): (30, 25, 20, 10),
    ("seq_b", 100): (10, 20, 30, 40),
    ("seq_b", 500): (1, 1, 1, None),
    ("seq_b", 1000): (20, 10, 30, 40),
}
FOUR = ("condensation", "qrs", "partitioned", "partitioned_qrs")


def _row(sequence: str, flt: str, budget: int, value: float, **over: Any) -> dict[str, Any]:
    """A complete results.csv row; every metric = ``value`` ± 10 %, shares scaled into [0, 1]."""
    row: dict[str, Any] = {
        "sequence": sequence,
        "filter": flt,
        "budget": budget,
        "runs": 10,
        "frames": 50,
        "particles": budget,
        "fps": 1000.0 / budget,
        "seconds": 12.5,
        "seed": 7,
        "code_version": "abc123",
    }
    for m in METRICS:
        v = value / 1000.0 if m in ("pck", "failure_rate", "lost_runs") else value
        row[m], row[f"{m}_lo"], row[f"{m}_hi"] = v, 0.9 * v, 1.1 * v
    row.update(over)
    return row


def _write_csv(folder: Path, rows: list[dict[str, Any]], columns: list[str] = COLUMNS) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    with (folder / "results.csv").open("w", newline="") as fh:
        writer = csv.DictWriter(fh, columns, extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)
    return folder


def _hand_rows() -> list[dict[str, Any]]:
    return [
        _row(seq, f, b, v)
        for (seq, b), values in HAND_RMSE.items()
        for f, v in zip(FOUR, values, strict=True)
        if v is not None
    ]


def _full_rows() -> list[dict[str, Any]]:
    """Two sequences, the five filters, three budgets; RMSE falls with budget, apf best."""
    offset = dict(zip(PAPER_FILTERS, (50.0, 40.0, 30.0, 20.0, 10.0), strict=True))
    return [
        _row(seq, f, b, offset[f] + 1000.0 / b + (3.0 if seq == "walk" else 0.0))
        for seq in ("jog", "walk")
        for f in PAPER_FILTERS
        for b in (100, 500, 2000)
    ]


def test_average_ranks_share_ties() -> None:
    got = average_ranks(np.array([[3.0, 1.0, 3.0, 2.0], [5.0, 5.0, 5.0, 0.0]]))
    np.testing.assert_array_equal(got, [[3.5, 1.0, 3.5, 2.0], [3.0, 3.0, 3.0, 1.0]])


def test_ranks_match_hand_computed_with_a_tie_and_an_incomplete_cell() -> None:
    got = rank_criterion(_hand_rows(), "rmse_mm")
    assert got.filters == FOUR
    assert got.per_sequence_mean["seq_a"] == dict(zip(FOUR, (4, 2.75, 2.25, 1), strict=True))
    assert got.per_sequence["seq_a"] == dict(zip(FOUR, (4, 3, 2, 1), strict=True))
    assert got.per_sequence["seq_b"] == dict(zip(FOUR, (1.5, 1.5, 3, 4), strict=True))
    assert got.cells == {"seq_a": (100, 1000), "seq_b": (100, 1000)}
    assert got.incomplete == {"seq_a": (), "seq_b": (500,)}
    assert got.overall_mean == dict(zip(FOUR, (2.75, 2.125, 2.625, 2.5), strict=True))
    assert got.overall == dict(zip(FOUR, (4, 1, 3, 2), strict=True))


def test_rank_filters_reports_the_missing_filter_and_compares_on_the_present_ones() -> None:
    ranking = rank_filters(_hand_rows())
    assert ranking.filters == FOUR
    assert ranking.missing == ("apf",)
    assert set(ranking.criteria) == set(RANKED_CRITERIA)
    # our rmse ranks 4 1 3 2; the paper's 5 4 3 1 re-ranked among the four: 4 3 2 1
    # d = 0 -2 1 1, sum d^2 = 6, rho = 1 - 6 * 6 / (4 * 15) = 0.4; only condensation agrees
    a = ranking.agreement["rmse_mm"]
    assert a.n == 4 and a.same == 1
    assert a.spearman == pytest.approx(0.4)
    # dispersion: the paper's 5 4 2 1 re-ranked 4 3 2 1; no raw rank matches ours, one re-ranked
    a = ranking.agreement["dispersion_mm"]
    assert (a.same, a.spearman) == (1, pytest.approx(0.4))


def test_a_filter_beyond_the_papers_leaves_the_agreement_as_it_was() -> None:
    """A filter of ours, best everywhere, is ranked but the paper's are compared among
    themselves: without that rule the same-rank count would drop (every rank one lower)."""
    rows = _hand_rows()
    ours = [
        dict(r, filter="partitioned_annealed", rmse_mm=1.0) for r in rows if r["filter"] == "qrs"
    ]
    with_ours = rank_filters(rows + ours)
    assert with_ours.criteria["rmse_mm"].overall["partitioned_annealed"] == 1
    assert with_ours.agreement == rank_filters(rows).agreement


def test_a_nan_value_drops_the_cell_for_every_filter() -> None:
    rows = _hand_rows()
    for r in rows:
        if (r["sequence"], r["budget"], r["filter"]) == ("seq_a", 1000, "qrs"):
            r["rmse_mm"] = math.nan
    got = rank_criterion(rows, "rmse_mm")
    assert got.cells["seq_a"] == (100,)
    assert got.per_sequence["seq_a"] == dict(zip(FOUR, (4, 2.5, 2.5, 1), strict=True))


def test_duplicate_rows_are_refused() -> None:
    rows = _hand_rows()
    with pytest.raises(ValueError, match="two rows"):
        rank_criterion([*rows, rows[0]], "rmse_mm")


def test_spearman_against_hand_values() -> None:
    assert spearman([1, 2, 3, 4, 5], [1, 2, 3, 4, 5]) == pytest.approx(1.0)
    assert spearman([1, 2, 3, 4, 5], [5, 4, 3, 2, 1]) == pytest.approx(-1.0)
    # one swap: sum d^2 = 2, rho = 1 - 6 * 2 / (5 * 24) = 0.9
    assert spearman([1, 2, 3, 4, 5], [2, 1, 3, 4, 5]) == pytest.approx(0.9)
    # a tie: Pearson on ranks (1 2.5 2.5 4) and (1 2 3 4): 4.5 / sqrt(4.5 * 5) = sqrt(0.9)
    assert spearman([10, 20, 20, 30], [1, 2, 3, 4]) == pytest.approx(math.sqrt(0.9))
    # ranks, not values: a monotone transform changes nothing
    assert spearman([1, 2, 3, 4], [1, 10, 100, 1000]) == pytest.approx(1.0)
    assert math.isnan(spearman([1, 1, 1], [1, 2, 3]))


def test_the_paper_ranks_agree_with_themselves() -> None:
    for c in RANKED_CRITERIA:
        a = agreement({f: float(PAPER_RANKS[f][c]) for f in PAPER_FILTERS}, c)
        assert (a.spearman, a.same, a.n) == (pytest.approx(1.0), 5, 5)
    # Table 2 as in the paper (RMSE, dispersion, failure, bias)
    assert [PAPER_RANKS["partitioned"][c] for c in RANKED_CRITERIA] == [3, 2, 3, 3]
    assert [PAPER_RANKS["apf"][c] for c in RANKED_CRITERIA] == [2, 3, 2, 1]


def _table_row(text: str, heading: str, first_cell: str) -> list[str]:
    """The cells of the row starting ``first_cell`` in the first table after ``heading``."""
    section = text.split(heading, 1)[1]
    for line in section.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if line.startswith("|") and cells[0] == first_cell:
            return cells
    raise AssertionError(f"no row {first_cell!r} after {heading!r}")


def test_report_has_plots_tables_and_the_paper_ranks(tmp_path: Path) -> None:
    folder = _write_csv(tmp_path / "study", _full_rows())
    report = write_report(folder)
    assert report == folder / "report.md"
    text = report.read_text()
    for name in ("rmse_mm", "dispersion_mm", "failure_rate", "bias_mm", "fps"):
        png = folder / "plots" / f"{name}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name
        assert png.stat().st_size > 5000, name
        assert f"](plots/{name}.png)" in text
    # header: 2 sequences, 5 filters, 3 budgets, 30 jobs of 12.5 s
    assert "| 2 | 5 | 100, 500, 2000 | 10 | 50 | 30 | 375 s (0:06:15) |" in text
    # walk, apf, budget 100: rmse 10 + 10 + 3 = 23 ± 2.3; failure 2.3 % ± 0.23; fps 10
    cells = _table_row(text, "### walk", "apf")
    assert cells[:3] == ["apf", "100", "23.0 ± 2.3"]
    assert cells[4] == "2.3 ± 0.2" and cells[-1] == "10.00"
    # ranks follow the offsets (apf best ... condensation worst); the paper's next to ours
    for c, heading in (("rmse_mm", "### RMSE (mm)"), ("bias_mm", "### bias (mm)")):
        for i, f in enumerate(PAPER_FILTERS):
            row = _table_row(text.split("## Ranking", 1)[1], heading, f)
            assert row[1:3] == [str(5 - i)] * 2  # jog, walk
            assert row[-2:] == [str(5 - i), str(PAPER_RANKS[f][c])]
    # our order reverses the paper's on condensation..apf except where Table 2 disagrees
    expected = spearman([5, 4, 3, 2, 1], [PAPER_RANKS[f]["rmse_mm"] for f in PAPER_FILTERS])
    assert f"| RMSE (mm) | {expected:.2f} | " in text


def test_report_names_a_filter_left_out(tmp_path: Path) -> None:
    folder = _write_csv(tmp_path, [r for r in _full_rows() if r["filter"] != "qrs"])
    text = write_report(folder).read_text()
    assert "left out of the ranking: qrs" in text


def test_a_missing_column_names_the_column_and_the_file(tmp_path: Path) -> None:
    columns = [c for c in COLUMNS if c != "dispersion_mm_hi"]
    folder = _write_csv(tmp_path, _full_rows(), columns)
    with pytest.raises(InputError) as err:
        write_report(folder)
    assert err.value.field == "dispersion_mm_hi"
    assert "results.csv" in str(err.value) and "dispersion_mm_hi" in str(err.value)
    assert not (folder / "report.md").exists()


@pytest.mark.parametrize(
    ("content", "words"),
    [("", "empty"), (",".join(REQUIRED_COLUMNS) + "\n", "no rows")],
)
def test_an_empty_table_is_refused(tmp_path: Path, content: str, words: str) -> None:
    (tmp_path / "results.csv").write_text(content)
    with pytest.raises(InputError, match=words) as err:
        read_results(tmp_path)
    assert "results.csv" in str(err.value)


def test_a_bad_number_names_line_and_column(tmp_path: Path) -> None:
    rows = _full_rows()
    rows[2]["budget"] = "lots"
    folder = _write_csv(tmp_path, rows)
    with pytest.raises(InputError, match="line 4") as err:
        read_results(folder)
    assert err.value.field == "budget"
    # a blank line before it moves it down one line
    text = (folder / "results.csv").read_text().splitlines(keepends=True)
    (folder / "results.csv").write_text("".join([text[0], "\n", *text[1:]]))
    with pytest.raises(InputError, match="line 5"):
        read_results(folder)


def test_two_rows_for_one_job_are_refused(tmp_path: Path) -> None:
    rows = _full_rows()
    with pytest.raises(InputError, match="lines 2 and 32 are both sequence 'jog'"):
        read_results(_write_csv(tmp_path, [*rows, rows[0]]))


def test_missing_folder_and_missing_csv(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="no such folder") as err:
        write_report(tmp_path / "nowhere")
    assert "nowhere" in str(err.value)
    with pytest.raises(InputError, match="missing") as err:
        write_report(tmp_path)
    assert str(tmp_path / "results.csv") in str(err.value)


def test_cli_writes_and_reports_where(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    folder = _write_csv(tmp_path, _hand_rows())
    assert main([str(folder)]) == 0
    assert str(folder / "report.md") in capsys.readouterr().out


def test_cli_missing_folder_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main([str(tmp_path / "nowhere")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and "nowhere" in err and "no such folder" in err
    assert len(err.strip().splitlines()) == 1
