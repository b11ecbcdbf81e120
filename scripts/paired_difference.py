"""Paired difference of two filters in a study folder: per (sequence, budget), run by run.

    python scripts/paired_difference.py RESULTS_DIR FILTER_A FILTER_B [--draws 10000]

Every job of a study seeds run r the same way, so run r of A and run r of B
track the same rendering from the same start: the per-run RMSE differences
(A - B, mm) are paired. Prints one JSON line per (sequence, budget) both
filters have: the mean difference, its 95 % percentile-bootstrap interval
over runs, and the share of runs where A is lower.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np


def per_run_rmse(records: Path, sequence: str, name: str, budget: int) -> np.ndarray | None:
    path = records / f"{sequence}__{name}__b{budget}.npz"
    if not path.is_file():
        return None
    with np.load(path) as data:
        return np.asarray(data["per_run_rmse_mm"], np.float64)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("results", type=Path)
    parser.add_argument("a")
    parser.add_argument("b")
    parser.add_argument("--draws", type=int, default=10_000)
    args = parser.parse_args()
    records = args.results / "records"
    rng = np.random.default_rng(0)
    jobs = sorted(
        {
            (json.loads(p.read_text())["sequence"], int(json.loads(p.read_text())["budget"]))
            for p in records.glob("*.json")
        }
    )
    for sequence, budget in jobs:
        a = per_run_rmse(records, sequence, args.a, budget)
        b = per_run_rmse(records, sequence, args.b, budget)
        if a is None or b is None or a.shape != b.shape:
            continue
        diff = a - b
        picks = rng.integers(0, len(diff), size=(args.draws, len(diff)))
        means = diff[picks].mean(axis=1)
        lo, hi = np.percentile(means, [2.5, 97.5])
        print(
            json.dumps(
                {
                    "sequence": sequence,
                    "budget": budget,
                    "runs": len(diff),
                    "a": args.a,
                    "b": args.b,
                    "mean_rmse_a_mm": round(float(a.mean()), 1),
                    "mean_rmse_b_mm": round(float(b.mean()), 1),
                    "difference_mm": round(float(diff.mean()), 1),
                    "ci95_mm": [round(float(lo), 1), round(float(hi), 1)],
                    "a_lower_share": round(float((diff < 0).mean()), 3),
                }
            )
        )


if __name__ == "__main__":
    main()
