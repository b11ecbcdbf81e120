"""Every interval of the study, simulated: nominal 95 % coverage within a binomial tolerance.

Runs of a known population are drawn R = 30 at a time, metres: truth + a fixed bias per
(frame, joint) + Gaussian noise per run, and a share of runs lost for good (+0.4 m on each
axis from frame 3 on). The population's criteria are exact where a closed form exists
(RMSE, dispersion, bias, lost runs: module helpers below) and from 20 000 runs otherwise
(MPJPE, PCK, failure rate). Each of ``STUDIES`` simulated studies gives one interval per
criterion; the share that holds the population's value must lie within 3 binomial standard
errors of 0.95 (with 200 studies: 0.904 to 0.996). The paired differences of two filters
whose runs share a component (the same rendering and seed) are checked the same way.
Where the bias is below its noise floor its interval is conservative (measured 1.00: the
bootstrap of a squared mean near 0 is too wide), so there only "not below" is asserted.

Measured (intervals expanded for 30 runs): 0.93-0.94 in both regimes, bias 0.94 above
the floor; paired 0.935-0.965. Mutants tried: the bias without its noise-floor correction
covers 0.00 below the floor (paired: 0.49); the dispersion with divisor R covers 0.66 there.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from torchhmc.evaluate.metrics import CRITERIA, MetricSettings, study_metrics
from torchhmc.evaluate.paired import Estimate, paired_difference

T, J, RUNS, STUDIES, LOST_FROM = 8, 4, 30, 200, 3
LOST = np.array([0.4, 0.4, 0.4])
SETTINGS = dict(lost_min_frames=T - LOST_FROM, bootstrap=300)
#: 3 binomial standard errors around the nominal coverage.
TOLERANCE = 3 * math.sqrt(0.95 * 0.05 / STUDIES)


class Population:
    """truth (T, J, 3) + bias (T, J, 3) + N(0, noise^2) per axis; a run is lost with ``p_lost``."""

    def __init__(self, bias_std: float, noise: float, p_lost: float, seed: int = 1) -> None:
        rng = np.random.default_rng(seed)
        self.truth = rng.normal(0.0, 0.5, (T, J, 3))
        self.bias = rng.normal(0.0, bias_std, (T, J, 3))
        self.noise, self.p_lost = noise, p_lost
        self.late = (np.arange(T) >= LOST_FROM)[:, None, None]  # (T, 1, 1) frames a loss shows

    def draw(self, n: int, rng: np.random.Generator, common: np.ndarray | None = None):
        """n runs (n, T, J, 3); ``common`` (n, T, J, 3) is added (a shared per-run part)."""
        x = self.truth + self.bias + rng.normal(0.0, self.noise, (n, T, J, 3))
        lost = rng.random(n) < self.p_lost
        x = x + lost[:, None, None, None] * self.late * LOST
        return x if common is None else x + common

    def exact(self, common_std: float = 0.0) -> dict[str, float]:
        """RMSE, dispersion, bias (mm) and the lost share in closed form: the mean offset
        m = bias + p L (late frames), the trace of the covariance 3 (noise^2 + common^2) +
        p (1 - p) |L|^2 (late frames); E|x - g|^2 = |m|^2 + trace."""
        p = self.p_lost
        mean = self.bias + p * self.late * LOST
        late = self.late[..., 0] * float(LOST @ LOST)  # (T, 1)
        trace = 3 * (self.noise**2 + common_std**2) + p * (1 - p) * late
        sq_bias = (mean**2).sum(-1)
        return {
            "rmse_mm": float(np.sqrt((sq_bias + trace).mean()) * 1e3),
            "dispersion_mm": float(np.sqrt(np.broadcast_to(trace, sq_bias.shape)).mean() * 1e3),
            "bias_mm": float(np.sqrt(sq_bias.mean()) * 1e3),
            "lost_runs": p,
        }

    def population(self, settings: MetricSettings, common_std: float = 0.0) -> dict[str, float]:
        """Every criterion of the population: exact ones, the rest from 20 000 runs."""
        rng = np.random.default_rng(2)
        common = rng.normal(0.0, common_std, (20_000, T, J, 3)) if common_std else None
        err = np.linalg.norm(self.draw(20_000, rng, common) - self.truth, axis=-1) * 1e3
        return {
            "mpjpe_mm": float(err.mean()),
            "pck": float((err <= settings.pck_mm).mean()),
            "failure_rate": float((err > settings.failure_mm).mean()),
            **self.exact(common_std),
        }


#: Where an interval may cover more than nominal: the bias below its noise floor (a squared
#: mean near 0, where the bootstrap's spread counts the floor's variance twice: 1.00).
CONSERVATIVE = {"bias above the floor": (), "bias below the floor": ("bias_mm",)}
REGIMES = {
    # bias well above the noise floor, lost runs; bias below the floor (19 mm), none lost
    "bias above the floor": Population(0.03, 0.04, 0.2),
    "bias below the floor": Population(0.005, 0.06, 0.0),
}


def _check(hits: dict[str, int], label: str, conservative: tuple[str, ...] = ()) -> None:
    """Coverage within the tolerance of 0.95; only not below it for ``conservative``."""
    coverage = {k: v / STUDIES for k, v in hits.items()}
    print(f"\n{label}: " + ", ".join(f"{k} {v:.3f}" for k, v in coverage.items()))
    for name, c in coverage.items():
        assert c >= 0.95 - TOLERANCE, f"{label}: {name} covers {c:.3f}"
        if name not in conservative:
            assert c <= 0.95 + TOLERANCE, f"{label}: {name} covers {c:.3f}, too wide"


@pytest.mark.parametrize(
    "regime",
    [pytest.param("bias above the floor", marks=pytest.mark.slow), "bias below the floor"],
)
def test_every_interval_covers_its_population_value(regime: str) -> None:
    """Fast: the regime that catches both mutants (module docstring); both with the slow tests."""
    pop = REGIMES[regime]
    truth_values = pop.population(MetricSettings(**SETTINGS))
    hits = dict.fromkeys(CRITERIA, 0)
    for m in range(STUDIES):
        runs = pop.draw(RUNS, np.random.default_rng(100 + m))
        metrics = study_metrics(runs, pop.truth, MetricSettings(**SETTINGS, seed=m))
        for name in CRITERIA:
            interval = metrics.scalars[name]
            hits[name] += interval.lo <= truth_values[name] <= interval.hi
    if pop.p_lost == 0.0:
        hits.pop("lost_runs")  # a share of exactly 0: every interval is [0, 0]
    _check(hits, regime, CONSERVATIVE[regime])


@pytest.mark.slow
def test_paired_difference_intervals_cover_the_population_difference() -> None:
    """Filters A and B share a per-run part (std 50 mm per axis: the rendering and seed both
    see); A has less bias and noise. Run r of A and B are paired, the bootstrap draws share
    run indices (the same settings seed), and A - B's interval must cover the population's
    difference for every criterion but lost runs (none are lost)."""
    a_pop, b_pop = Population(0.01, 0.03, 0.0, seed=1), Population(0.03, 0.04, 0.0, seed=1)
    b_pop.truth = a_pop.truth
    settings = MetricSettings(**SETTINGS)
    a_values, b_values = a_pop.population(settings, 0.05), b_pop.population(settings, 0.05)
    want = {k: a_values[k] - b_values[k] for k in CRITERIA}
    names = [c for c in CRITERIA if c != "lost_runs"]
    hits = dict.fromkeys(names, 0)
    widths = []
    for m in range(STUDIES):
        rng = np.random.default_rng(500 + m)
        common = rng.normal(0.0, 0.05, (RUNS, T, J, 3))
        a = study_metrics(
            a_pop.draw(RUNS, rng, common), a_pop.truth, MetricSettings(**SETTINGS, seed=m)
        )
        b = study_metrics(
            b_pop.draw(RUNS, rng, common), b_pop.truth, MetricSettings(**SETTINGS, seed=m)
        )
        for name in names:
            d = paired_difference(
                Estimate(a.scalars[name].value, a.draws[name], RUNS),
                Estimate(b.scalars[name].value, b.draws[name], RUNS),
            )
            hits[name] += d.lo <= want[name] <= d.hi
            if name == "rmse_mm":
                wa, wb = (m.scalars[name].hi - m.scalars[name].lo for m in (a, b))
                widths.append((d.hi - d.lo, math.hypot(wa, wb)))
    _check(hits, "paired A - B", ("bias_mm",))
    # Pairing pays: the paired interval is narrower than that of unpaired runs would be.
    paired_width, unpaired_width = np.mean(widths, axis=0)
    print(f"RMSE difference interval: paired {paired_width:.1f} mm, unpaired {unpaired_width:.1f}")
    assert paired_width < 0.9 * unpaired_width
