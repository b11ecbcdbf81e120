"""Coverage of the study's 95 % intervals, simulated (issue 14: intervals checked).

Runs of a known population (truth + a fixed per-(frame, joint) bias + Gaussian
noise per run, a share of runs lost for good from frame 5 on) are drawn R at a
time; each simulated study's intervals (torchhmc.evaluate.metrics.study_metrics)
are checked against the population's values: in closed form for the dispersion
(the root of the covariance's trace, mean over frames and joints) and the bias
(the RMS distance of the expectation to the truth), from a very large sample of
runs for the rest. Prints one JSON line per regime: each criterion's coverage.
The pytest form, smaller and with a binomial tolerance: tests/evaluate/test_coverage.py.

Usage: python scripts/interval_coverage.py [--studies 200] [--runs 30]
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from torchhmc.evaluate.metrics import CRITERIA, MetricSettings, study_metrics

T, J = 20, 5
REGIMES = {
    # name: (bias std per axis m, noise std per axis m, share of runs lost)
    "bias above the noise floor": (0.03, 0.04, 0.2),
    "bias below the noise floor": (0.005, 0.06, 0.0),
}


def draw(
    n: int,
    gen: np.random.Generator,
    truth: np.ndarray,
    bias: np.ndarray,
    noise_std: float,
    p_lost: float,
) -> np.ndarray:
    """n runs (n, T, J, 3) metres: truth + bias + noise, a share lost from frame 5 on."""
    noise = gen.normal(0.0, noise_std, (n, T, J, 3))
    noise[gen.random(n) < p_lost, 5:] += 0.4
    return truth + bias + noise


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--studies", type=int, default=200)
    parser.add_argument("--runs", type=int, default=30)
    args = parser.parse_args()
    for regime, (bias_std, noise_std, p_lost) in REGIMES.items():
        rng = np.random.default_rng(1)
        truth = rng.normal(0.0, 0.5, (T, J, 3))
        bias = rng.normal(0.0, bias_std, (T, J, 3))

        settings = MetricSettings(lost_min_frames=5)
        big = draw(50_000, np.random.default_rng(2), truth, bias, noise_std, p_lost)
        err = np.linalg.norm(big - truth, axis=-1) * 1e3
        late = (np.arange(T) >= 5)[:, None]  # (T, 1) frames where a loss shows
        offset = bias + p_lost * 0.4 * late[..., None]  # (T, J, 3) expectation - truth
        trace = 3 * noise_std**2 + p_lost * (1 - p_lost) * 3 * 0.16 * late  # (T, 1)
        population = {
            "rmse_mm": float(np.sqrt((err**2).mean())),
            "mpjpe_mm": float(err.mean()),
            "pck": float((err <= settings.pck_mm).mean()),
            "failure_rate": float((err > settings.failure_mm).mean()),
            "lost_runs": p_lost,
            "dispersion_mm": float(np.sqrt(np.broadcast_to(trace, (T, J))).mean() * 1e3),
            "bias_mm": float(np.sqrt((offset**2).sum(-1).mean()) * 1e3),
        }
        hits = dict.fromkeys(CRITERIA, 0)
        for m in range(args.studies):
            runs = draw(args.runs, np.random.default_rng(100 + m), truth, bias, noise_std, p_lost)
            metrics = study_metrics(runs, truth, MetricSettings(lost_min_frames=5, seed=m))
            for name in CRITERIA:
                interval = metrics.scalars[name]
                hits[name] += interval.lo <= population[name] <= interval.hi
        print(
            json.dumps(
                {
                    "regime": regime,
                    "runs": args.runs,
                    "studies": args.studies,
                    "population": {k: round(v, 3) for k, v in population.items()},
                    "coverage": {k: hits[k] / args.studies for k in CRITERIA},
                }
            )
        )


if __name__ == "__main__":
    main()
