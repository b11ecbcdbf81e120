"""Paired differences and ranks that tie within their intervals, by hand and through a study folder.

Mutant tried: ``interval_ranks`` replaced by strict ranks of the values (the ranks before
issue 14) fails the tie tests here and the report test's shared rank.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from torchhmc.evaluate.metrics import CRITERIA, MetricSettings, study_metrics
from torchhmc.evaluate.paired import Estimate, interval_ranks, paired_difference, pool
from torchhmc.evaluate.ranking import rank_criterion
from torchhmc.evaluate.records import ResultsStore, paired_draws
from torchhmc.evaluate.report import write_report

B = 2000


def _draws(seed: int, scale: float) -> np.ndarray:
    return np.random.default_rng(seed).normal(0.0, scale, B)


def test_paired_difference_by_hand() -> None:
    """Draws A = 10 + e, B = 12 + e + f (e shared, sd 3; f own, sd 0.5): the difference's
    interval is 2 +/- 1.96 * 0.5 (the shared part cancels), not 2 +/- 1.96 * 3 * sqrt 2."""
    e, f = _draws(0, 3.0), _draws(1, 0.5)
    a, b = Estimate(10.0, 10.0 + e), Estimate(12.0, 12.0 + e + f)
    d = paired_difference(b, a)
    assert d.value == pytest.approx(2.0)
    assert d.lo == pytest.approx(2.0 - 1.96 * 0.5, abs=0.06)
    assert d.hi == pytest.approx(2.0 + 1.96 * 0.5, abs=0.06)
    with pytest.raises(ValueError, match="unpaired"):
        paired_difference(a, Estimate(1.0, np.zeros(3)))


def test_filters_the_runs_cannot_separate_share_a_rank() -> None:
    """A 10, B 10.5 (paired difference sd 2: unresolved), C 15 (5 above A with sd 0.5, 4.5
    above B): A and B share rank 1, C is third (two filters are lower by resolved margins)."""
    e = _draws(2, 3.0)
    a = Estimate(10.0, 10.0 + e)
    b = Estimate(10.5, 10.5 + e + _draws(3, 2.0))
    c = Estimate(15.0, 15.0 + e + _draws(4, 0.5))
    np.testing.assert_array_equal(interval_ranks([a, b, c]), [1.0, 1.0, 3.0])
    np.testing.assert_array_equal(interval_ranks([c, b, a]), [3.0, 1.0, 1.0])


def test_pairing_resolves_what_overlapping_intervals_would_not() -> None:
    """A 10, B 11, each with a marginal interval of +/- 6 (they overlap), but their draws
    move together (the same runs): B - A = 1 +/- 0.4, so A ranks 1 and B 2."""
    e = _draws(5, 3.0)
    a, b = Estimate(10.0, 10.0 + e), Estimate(11.0, 11.0 + e + _draws(6, 0.2))
    np.testing.assert_array_equal(interval_ranks([a, b]), [1.0, 2.0])
    unpaired = Estimate(11.0, 11.0 + _draws(7, 3.0))
    np.testing.assert_array_equal(interval_ranks([a, unpaired]), [1.0, 1.0])


def test_pool_averages_figures_and_draws_draw_by_draw() -> None:
    x, y = Estimate(1.0, np.array([0.0, 2.0]), 30), Estimate(3.0, np.array([4.0, 2.0]), 20)
    p = pool([x, y])
    assert p.value == 2.0 and p.runs == 20
    np.testing.assert_array_equal(p.draws, [2.0, 2.0])


def _simulated_cell(seed: int, offsets: dict[str, float], runs: int = 20) -> dict[str, object]:
    """Each filter's StudyMetrics on one cell: truth + offset (m, on x) + a per-run part shared
    by the filters (the same rendering and seed) + its own noise; the same bootstrap seed."""
    rng = np.random.default_rng(seed)
    truth = rng.normal(size=(6, 3, 3))
    shared = rng.normal(0.0, 0.05, (runs, 6, 3, 3))
    out = {}
    for name, offset in offsets.items():
        own = rng.normal(0.0, 0.01, (runs, 6, 3, 3))
        est = truth + shared + own + np.array([offset, 0.0, 0.0])
        out[name] = study_metrics(est, truth, MetricSettings(bootstrap=400, seed=11))
    return out


OFFSETS = {"condensation": 0.0, "qrs": 0.001, "partitioned": 0.2}


def test_rank_criterion_ties_with_draws_and_is_strict_without() -> None:
    rows, draws = [], {}
    for seq, seed in (("s1", 1), ("s2", 2)):
        for budget in (100, 200):
            for name, m in _simulated_cell(seed * 10 + budget, OFFSETS).items():
                rows.append(
                    {"sequence": seq, "filter": name, "budget": budget, "runs": 20}
                    | {c: m.scalars[c].value for c in CRITERIA}
                )
                draws[(seq, budget, name)] = m.draws["rmse_mm"]
    tied = rank_criterion(rows, "rmse_mm", draws=draws)
    assert tied.method == "intervals"
    assert tied.overall == {"condensation": 1.0, "qrs": 1.0, "partitioned": 3.0}
    assert tied.per_sequence["s1"] == tied.overall
    strict = rank_criterion(rows, "rmse_mm")
    assert strict.method == "strict"
    assert strict.overall["partitioned"] == 3.0
    # strict: every cell orders the two by their 1 mm gap (ranks 1 and 2, means adding to 3)
    assert strict.overall_mean["condensation"] + strict.overall_mean["qrs"] == 3.0
    assert tied.overall_mean["condensation"] == tied.overall_mean["qrs"] == 1.0


def _write_study(folder: Path, offsets: dict[str, float], seed: int = 0) -> ResultsStore:
    """Records with draws, as torchhmc-evaluate writes them, for walk at budgets 100, 200."""
    store = ResultsStore(folder)
    for budget in (100, 200):
        for name, m in _simulated_cell(budget, offsets).items():
            key = f"walk__{name}__b{budget}"
            record = {
                "key": key,
                "sequence": "walk",
                "filter": name,
                "budget": budget,
                "runs": 20,
                "frames": 6,
                "particles": budget,
                "metrics": m.flat(),
                "search": {},
                "fps": 10.0,
                "seconds": 1.0,
                "seed": seed,
                "label": None,
                "device": "cpu",
                "code_version": "test",
                "fingerprint": "f",
            }
            store.write(record, {f"draws_{k}": v for k, v in m.draws.items()})
    return store


def test_a_study_folders_report_ranks_by_paired_intervals(tmp_path: Path) -> None:
    """Records with draws (as torchhmc-evaluate writes them) -> results.csv -> report.md:
    the paired section, and CONDENSATION and QRS sharing rank 1 on RMSE."""
    store = _write_study(tmp_path, OFFSETS)
    store.aggregate()
    text = write_report(tmp_path).read_text()
    assert "## Paired differences" in text
    assert "filters the runs cannot separate share a rank" in text
    rmse = text.split("### RMSE (mm)")[1].split("###")[0]
    ranks = {
        line.split("|")[1].strip(): line.split("|")[-3].strip()
        for line in rmse.splitlines()
        if line.startswith("| ") and not line.startswith("| filter")
    }
    assert ranks == {"condensation": "1", "qrs": "1", "partitioned": "3"}
    claims = text.split("## The paper's claims, tested")[1]
    # Table 2 ranks PARTITIONED above QRS and CONDENSATION on RMSE; here it is 0.2 m worse
    row = next(x for x in claims.splitlines() if "| partitioned < qrs:" in x and "RMSE" in x)
    assert "**reversed**" in row
    row = next(x for x in claims.splitlines() if "| qrs < condensation:" in x and "RMSE" in x)
    assert "**within noise**" in row
    paired = text.split("## Paired differences")[1].split("## The paper")[0]
    line = next(x for x in paired.splitlines() if x.startswith("| condensation | partitioned"))
    assert "**" in line.split("|")[3]  # resolved: bold
    line = next(x for x in paired.splitlines() if x.startswith("| condensation | qrs"))
    assert "**" not in line.split("|")[3]


def test_two_folders_pair_when_their_jobs_share_seed_and_runs(tmp_path: Path) -> None:
    """scripts/paired_difference.py --b-results: B from another folder (the same filter
    name there) pairs run by run; a folder run with another seed does not pair."""
    _write_study(tmp_path / "a", {"condensation": 0.0})
    _write_study(tmp_path / "b", {"condensation": 0.05})
    _write_study(tmp_path / "c", {"condensation": 0.05}, seed=1)
    script = Path(__file__).parents[2] / "scripts" / "paired_difference.py"

    def run(other: str, *more: str) -> list[dict]:
        args = [str(tmp_path / "a"), "condensation", "condensation", *more, "--b-results"]
        done = subprocess.run(
            [sys.executable, str(script), *args, str(tmp_path / other)],
            capture_output=True,
            text=True,
            check=True,
        )
        return [json.loads(line) for line in done.stdout.splitlines()]

    *cells, pooled = run("b")
    assert [c["budget"] for c in cells] == [100, 200]
    assert pooled["resolved"] and pooled["ci95"][1] < 0  # A is 50 mm lower
    assert pooled["p"].endswith("(normal tail)")  # no draw beyond 0
    assert [c["paired"] for c in run("c")] == [False, False]
    only, pooled_100 = run("b", "--budgets", "100")
    assert only["budget"] == 100 and pooled_100["cells"] == 1
    jobs = ResultsStore(tmp_path / "a").jobs_with_draws()
    with pytest.raises(ValueError, match="two jobs of one filter"):
        paired_draws(jobs + jobs)


def test_study_means_prints_the_figure_and_its_interval(tmp_path: Path) -> None:
    """scripts/study_means.py: with one sequence the mean is the record's own figure and
    its interval the record's (the same draws, the same expansion)."""
    store = _write_study(tmp_path, OFFSETS)
    script = Path(__file__).parents[2] / "scripts" / "study_means.py"
    done = subprocess.run(
        [sys.executable, str(script), str(tmp_path)], capture_output=True, text=True, check=True
    )
    row = next(line for line in done.stdout.splitlines() if line.startswith("| partitioned |"))
    record = store.read("walk__partitioned__b100")
    assert record is not None
    m = record["metrics"]
    expected = f"{m['rmse_mm']:.1f} [{m['rmse_mm_lo']:.1f}, {m['rmse_mm_hi']:.1f}]"
    assert row.split("|")[2].strip() == expected


def test_a_folder_with_one_filter_twice_in_a_cell_is_one_line_and_status_2(
    tmp_path: Path,
) -> None:
    """A tuning sweep's folder (labelled jobs: one filter twice per cell) cannot be paired
    by filter name: the scripts say so in one line instead of a traceback."""
    store = _write_study(tmp_path, {"condensation": 0.0})
    record = store.read("walk__condensation__b100")
    assert record is not None
    arrays = dict(np.load(store.records_dir / "walk__condensation__b100.npz"))
    store.write({**record, "key": "walk__condensation__b100__x2", "label": "x2"}, arrays)
    scripts = Path(__file__).parents[2] / "scripts"
    for script, args in (
        ("study_means.py", [str(tmp_path)]),
        ("paired_difference.py", [str(tmp_path), "condensation", "condensation"]),
    ):
        done = subprocess.run(
            [sys.executable, str(scripts / script), *args], capture_output=True, text=True
        )
        assert done.returncode == 2, done.stderr
        assert len(done.stderr.strip().splitlines()) == 1
        assert "two jobs of one filter" in done.stderr
