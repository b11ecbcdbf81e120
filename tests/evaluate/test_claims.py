"""The paper's claims as paired tests: the p-value against Student's t by numerical
integration, against the interval it inverts, Holm by hand, verdicts on simulated cells.

Mutants tried: the p-value without the run-count expansion (2 x the tail share) fails
the Student's t comparisons (mean log ratio -0.23 against 0.03); a verdict from the point
value alone fails the within-noise case; a claim's budget range ignored fails the cell count.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from torchhmc.evaluate.claims import Claim, check_claims, holm, table2_claims
from torchhmc.evaluate.metrics import bootstrap_interval, bootstrap_p_value
from torchhmc.evaluate.ranking import PAPER_RANKS, RANKED_CRITERIA


def _student_t_two_sided(t: float, dof: int) -> float:
    """P(|T| > |t|) by the trapezoid rule on the density (independent of the code's
    Cornish-Fisher quantile)."""
    x = np.linspace(abs(t), abs(t) + 200.0, 400_001)
    log_c = math.lgamma((dof + 1) / 2) - math.lgamma(dof / 2) - 0.5 * math.log(dof * math.pi)
    pdf = np.exp(log_c - (dof + 1) / 2 * np.log1p(x**2 / dof))
    return float(2.0 * np.sum((pdf[1:] + pdf[:-1]) / 2 * np.diff(x)))


def _bootstrap_means(x: np.ndarray, draws: int, seed: int) -> np.ndarray:
    n = x.size
    weights = np.random.default_rng(seed).multinomial(n, np.full(n, 1.0 / n), size=draws) / n
    return weights @ x


def test_student_t_oracle_by_hand() -> None:
    # t_29(0.975) = 2.045 (tables): two-sided p 0.05
    assert _student_t_two_sided(2.045, 29) == pytest.approx(0.05, abs=2e-4)


def test_p_value_matches_the_paired_t_test_on_normal_runs() -> None:
    """30 paired runs with a normal difference: the bootstrap p of the mean is the paired
    t-test's p (the expansion widens the percentile interval to the t interval's width)."""
    ratios = []
    for seed in range(24):
        rng = np.random.default_rng(seed)
        x = rng.normal(0.0, 1.0, 30)
        x += 2.0 * x.std(ddof=1) / math.sqrt(30) - x.mean()  # t = 2: p 0.055
        t = x.mean() / (x.std(ddof=1) / math.sqrt(30))
        p = bootstrap_p_value(float(x.mean()), _bootstrap_means(x, 4000, seed), runs=30)
        ratios.append(math.log(p.value / _student_t_two_sided(t, 29)))
    assert abs(np.mean(ratios)) < 0.1


@pytest.mark.parametrize("seed", range(6))
def test_p_value_inverts_the_interval(seed: int) -> None:
    """The 95 % interval excludes 0 exactly when p < 0.05, at every confidence too."""
    rng = np.random.default_rng(seed)
    draws = rng.gamma(2.0, 1.0, 2000) - 2.0  # skewed
    for value in np.linspace(-3.0, 3.0, 61):
        p = bootstrap_p_value(float(value), draws, runs=30).value
        for confidence in (0.8, 0.95):
            iv = bootstrap_interval(float(value), draws, confidence, None, 30)
            excluded = iv.lo > 0 or iv.hi < 0
            if abs(p - (1 - confidence)) > 0.005:  # away from the one-draw boundary
                assert excluded == (p < 1 - confidence), (value, p, iv)


def test_far_tails_come_from_a_normal_fit_and_match_the_t_test() -> None:
    """t = 6 on 30 runs (p 1.2e-6): no draw of 4000 lies beyond 0, the normal fit's tail with
    the expansion gives the t-test's p; a value at 0 gives p = 1."""
    ratios = []
    for seed in range(10):
        x = np.random.default_rng(seed).normal(0.0, 1.0, 30)
        x += 6.0 * x.std(ddof=1) / math.sqrt(30) - x.mean()
        p = bootstrap_p_value(float(x.mean()), _bootstrap_means(x, 4000, seed), runs=30)
        assert p.normal_tail and str(p).endswith("(normal tail)")
        ratios.append(math.log(p.value / _student_t_two_sided(6.0, 29)))
    assert abs(np.mean(ratios)) < 0.3
    draws = np.random.default_rng(0).normal(0.0, 1.0, 1000)
    assert bootstrap_p_value(0.0, draws, runs=30).value == 1.0


def test_holm_by_hand() -> None:
    # sorted 0.01, 0.03, 0.04, 0.5 -> 4 x 0.01, 3 x 0.03, max(0.09, 2 x 0.04), 0.5
    assert holm([0.01, 0.04, 0.03, 0.5]) == pytest.approx([0.04, 0.09, 0.09, 0.5])


def test_table2_gives_every_pair_it_ranks_apart() -> None:
    claims = table2_claims()
    assert len(claims) == 10 * len(RANKED_CRITERIA)
    for c in claims:
        assert PAPER_RANKS[c.lower][c.criterion] < PAPER_RANKS[c.higher][c.criterion]
    assert Claim("bias_mm", "apf", "partitioned_qrs") in claims
    assert Claim("rmse_mm", "partitioned_qrs", "apf") in claims


def _cells(gaps: dict[int, float], noise: float) -> tuple[list[dict], dict]:
    """Filters a and b on two sequences at the budgets of ``gaps``; run r of a and b share
    a part (paired) and b is ``gaps[budget]`` mm higher on average."""
    rows, draws = [], {"rmse_mm": {}}
    for s, seq in enumerate(("s1", "s2")):
        for budget, gap in gaps.items():
            rng = np.random.default_rng(100 * s + budget)
            shared = rng.normal(100.0, 20.0, 30)
            runs = {"a": shared + rng.normal(0, noise, 30)}
            runs["b"] = shared + gap + rng.normal(0, noise, 30)
            for name, x in runs.items():
                rows.append(
                    {"sequence": seq, "filter": name, "budget": budget, "runs": 30}
                    | {"rmse_mm": float(x.mean())}
                )
                draws["rmse_mm"][(seq, budget, name)] = _bootstrap_means(x, 2000, budget)
    return rows, draws


def test_verdicts_on_simulated_cells() -> None:
    """b is 5 mm above a at 100 and 0 mm at 2000 (noise 2 mm per run, 20 mm shared)."""
    rows, draws = _cells({100: 5.0, 2000: 0.0}, noise=2.0)
    low, high, rev, everywhere, missing = check_claims(
        rows,
        draws,
        [
            Claim("rmse_mm", "a", "b", (0, 500)),
            Claim("rmse_mm", "a", "b", (2000, 2000)),
            Claim("rmse_mm", "b", "a", (0, 500)),
            Claim("rmse_mm", "a", "b"),
            Claim("rmse_mm", "a", "c"),
        ],
    )
    assert (low.verdict, low.cells) == ("reproduced", 2)
    assert low.difference is not None and low.difference.value == pytest.approx(-5.0, abs=1.0)
    assert low.p is not None and low.p.value < 0.01
    assert (high.verdict, high.cells) == ("within noise", 2)
    assert high.p is not None and high.p.value > 0.05
    assert rev.verdict == "reversed"
    assert (everywhere.verdict, everywhere.cells) == ("reproduced", 4)
    assert (missing.verdict, missing.cells, missing.p_holm) == ("not tested", 0, None)
    # Holm over the four tested claims: never below the raw p
    for c in (low, high, rev, everywhere):
        assert c.p is not None and c.p_holm is not None and c.p_holm >= c.p.value
