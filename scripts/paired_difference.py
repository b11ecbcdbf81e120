"""Paired difference of two filters in a study folder, per (sequence, budget) and pooled.

    python scripts/paired_difference.py RESULTS_DIR FILTER_A FILTER_B [--criterion rmse_mm]

Run r of A and run r of B track the same rendering from the same seed, and jobs with
the same seed, runs and bootstrap count resample the same run indices, so the
difference of the two jobs' bootstrap draws is the paired bootstrap of A - B
(torchhmc.evaluate.paired). Prints one JSON line per (sequence, budget) both filters
have, then one for the mean over those cells: A's and B's figures, the difference
and its 95 % interval (expanded for the run count, as the study's), and whether the
interval excludes 0. Records made before the draws were kept have none: run
torchhmc-evaluate on the folder again (same settings) to recompute their statistics.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from torchhmc.evaluate.metrics import CRITERIA
from torchhmc.evaluate.paired import Estimate, paired_difference, pool
from torchhmc.evaluate.records import ResultsStore


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("results", type=Path)
    parser.add_argument("a")
    parser.add_argument("b")
    parser.add_argument("--criterion", default="rmse_mm", choices=CRITERIA)
    args = parser.parse_args()
    store = ResultsStore(args.results)
    if not store.records_dir.is_dir():
        print(f"{store.records_dir}: no such folder, expected a study folder", file=sys.stderr)
        return 2
    draws = store.draws().get(args.criterion, {})
    rows = {(r["sequence"], int(r["budget"]), r["filter"]): r for r in store.rows()}
    cells = sorted({(s, b) for s, b, f in rows if f == args.a and (s, b, args.b) in rows})
    pairs: list[tuple[Estimate, Estimate]] = []
    for sequence, budget in cells:
        ends = []
        for name in (args.a, args.b):
            key = (sequence, budget, name)
            if key not in draws:
                break
            row = rows[key]
            ends.append(Estimate(float(row[args.criterion]), draws[key], int(row["runs"])))
        if len(ends) < 2:
            print(json.dumps({"sequence": sequence, "budget": budget, "paired": False}))
            continue
        pairs.append((ends[0], ends[1]))
        print(json.dumps({"sequence": sequence, "budget": budget, **_line(*ends)}))
    if pairs:
        pooled = pool([a for a, _ in pairs]), pool([b for _, b in pairs])
        print(json.dumps({"cells": len(pairs), **_line(*pooled)}))
    return 0


def _line(a: Estimate, b: Estimate) -> dict[str, object]:
    d = paired_difference(a, b)
    return {
        "runs": min(a.runs, b.runs),
        "a": round(a.value, 3),
        "b": round(b.value, 3),
        "difference": round(d.value, 3),
        "ci95": [round(d.lo, 3), round(d.hi, 3)],
        "resolved": bool(d.lo > 0 or d.hi < 0),
    }


if __name__ == "__main__":
    sys.exit(main())
