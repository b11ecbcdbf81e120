"""Paired difference of two filters in a study folder, per (sequence, budget) and pooled.

    python scripts/paired_difference.py RESULTS_DIR FILTER_A FILTER_B [--criterion rmse_mm]
        [--b-results OTHER_DIR] [--budgets 100,200]

Run r of A and run r of B track the same rendering from the same seed, and jobs with
the same seed, runs and bootstrap count resample the same run indices, so the
difference of the two jobs' bootstrap draws is the paired bootstrap of A - B
(torchhmc.evaluate.paired). Prints one JSON line per (sequence, budget) both filters
have, then one for the mean over those cells: A's and B's figures, the difference
and its 95 % interval (expanded for the run count, as the study's), whether the
interval excludes 0 and the two-sided p-value that inverts it. With ``--b-results`` B's
jobs come from another study folder run with the same seed, runs, renderings and clips
(the same filter with other cues, say); cells whose jobs differ there are not paired.
Records made before the draws were kept have none: run torchhmc-evaluate on the folder
again (same settings) to recompute their statistics.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from torchhmc.evaluate.metrics import CRITERIA, bootstrap_p_value
from torchhmc.evaluate.paired import Estimate, paired_difference, pool
from torchhmc.evaluate.records import ResultsStore, paired_draws


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("results", type=Path)
    parser.add_argument("a")
    parser.add_argument("b")
    parser.add_argument("--criterion", default="rmse_mm", choices=CRITERIA)
    parser.add_argument(
        "--b-results",
        type=Path,
        help="take B from this study folder (another cue set, say); its jobs must share the "
        "seed, runs, renderings and clips with RESULTS_DIR's to pair",
    )
    parser.add_argument(
        "--budgets",
        type=lambda text: {int(b) for b in text.split(",")},
        help="only these budgets, comma-separated (default: every budget both have)",
    )
    args = parser.parse_args()
    jobs = []
    for folder, name, label in (
        (args.results, args.a, "A"),
        (args.b_results or args.results, args.b, "B"),
    ):
        store = ResultsStore(folder)
        if not store.records_dir.is_dir():
            print(f"{store.records_dir}: no such folder, expected a study folder", file=sys.stderr)
            return 2
        # Relabelled A and B: the two may carry one filter name from two folders.
        jobs += [
            ({**record, "filter": label}, found)
            for record, found in store.jobs_with_draws()
            if record["filter"] == name
        ]
    try:
        draws = paired_draws(jobs).get(args.criterion, {})
    except ValueError as exc:  # a folder of labelled jobs (a tuning sweep): one filter twice
        print(f"{args.results}: {exc}, expected one job per filter", file=sys.stderr)
        return 2
    rows = {(r["sequence"], int(r["budget"]), r["filter"]): r for r, _ in jobs}
    cells = sorted(
        (s, b)
        for s, b, f in rows
        if f == "A" and (s, b, "B") in rows and (args.budgets is None or b in args.budgets)
    )
    pairs: list[tuple[Estimate, Estimate]] = []
    for sequence, budget in cells:
        if (sequence, budget, "A") not in draws or (sequence, budget, "B") not in draws:
            print(json.dumps({"sequence": sequence, "budget": budget, "paired": False}))
            continue
        a, b = (
            Estimate(
                float(rows[sequence, budget, k]["metrics"][args.criterion]),
                draws[sequence, budget, k],
                int(rows[sequence, budget, k]["runs"]),
            )
            for k in ("A", "B")
        )
        pairs.append((a, b))
        print(json.dumps({"sequence": sequence, "budget": budget, **_line(a, b)}))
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
        "p": str(bootstrap_p_value(d.value, a.draws - b.draws, min(a.runs, b.runs))),
    }


if __name__ == "__main__":
    sys.exit(main())
