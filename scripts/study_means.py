"""A study's criterion per filter and budget, the mean over its sequences, with intervals.

    python scripts/study_means.py RESULTS_DIR [--criterion rmse_mm]

Each cell is the mean over the sequences (each weighs the same) of one filter's
figures at one budget, with the 95 % interval of the sequences' bootstrap draws
averaged draw by draw (torchhmc.evaluate.paired.pool: the sequences' jobs share run
indices), expanded for the run count as the study's intervals are. A cell is shown
only where every sequence has a paired record of that filter and budget. Prints a
Markdown table: a row per filter, a column per budget (failure rate in %).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from torchhmc.evaluate.metrics import CRITERIA, bootstrap_interval
from torchhmc.evaluate.paired import Estimate, pool
from torchhmc.evaluate.ranking import order_filters
from torchhmc.evaluate.records import ResultsStore


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("results", type=Path)
    parser.add_argument("--criterion", default="rmse_mm", choices=CRITERIA)
    args = parser.parse_args()
    store = ResultsStore(args.results)
    if not store.records_dir.is_dir():
        print(f"{store.records_dir}: no such folder, expected a study folder", file=sys.stderr)
        return 2
    try:
        draws = store.draws().get(args.criterion, {})
    except ValueError as exc:  # a folder of labelled jobs (a tuning sweep): one filter twice
        print(f"{store.records_dir}: {exc}, expected one job per filter", file=sys.stderr)
        return 2
    rows = {(r["sequence"], int(r["budget"]), r["filter"]): r for r in store.rows()}
    sequences = sorted({s for s, _, _ in rows})
    budgets = sorted({b for _, b, _ in rows})
    scale = 100.0 if args.criterion == "failure_rate" else 1.0
    print(f"| {args.criterion} | " + " | ".join(map(str, budgets)) + " |")
    print("|---|" + "---|" * len(budgets))
    for name in order_filters(f for _, _, f in rows):
        cells = []
        for budget in budgets:
            keys = [(s, budget, name) for s in sequences]
            if not all(k in draws for k in keys):
                cells.append("–")
                continue
            mean = pool(
                [
                    Estimate(float(rows[k][args.criterion]), draws[k], int(rows[k]["runs"]))
                    for k in keys
                ]
            )
            iv = bootstrap_interval(mean.value, mean.draws, 0.95, None, mean.runs)
            cells.append(f"{iv.value * scale:.1f} [{iv.lo * scale:.1f}, {iv.hi * scale:.1f}]")
        print(f"| {name} | " + " | ".join(cells) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
