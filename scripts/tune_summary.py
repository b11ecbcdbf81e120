"""Each filter's best setting in a tuning study (conf/study/tune.yaml), as a Markdown table.

Usage: python scripts/tune_summary.py RESULTS_DIR [--knob dynamics_scale] [--criterion rmse_mm]
"""

from __future__ import annotations

import argparse
from pathlib import Path

from torchhmc.evaluate.records import ResultsStore
from torchhmc.evaluate.tuning import tuning_table


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("results", type=Path)
    parser.add_argument("--knob", default="dynamics_scale")
    parser.add_argument("--criterion", default="rmse_mm")
    args = parser.parse_args()
    records = list(ResultsStore(args.results).records())
    if not records:
        raise SystemExit(f"error: {args.results}/records: no finished jobs")
    print(tuning_table(records, args.knob, args.criterion))


if __name__ == "__main__":
    main()
