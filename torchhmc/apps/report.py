"""``torchhmc-report RESULTS_DIR``: plots, tables and ranking in RESULTS_DIR/report.md."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from torchhmc.errors import InputError
from torchhmc.evaluate.records import ResultsStore
from torchhmc.evaluate.report import write_report


def main(argv: list[str] | None = None) -> int:
    """Write the report for the folder named in ``argv`` (default ``sys.argv[1:]``).

    Returns the exit status, which the console script hands to ``sys.exit``:
    0 on success, 2 on a user error (one ``error: ...`` line on stderr, the
    same status argparse uses for bad arguments).
    """
    parser = argparse.ArgumentParser(
        prog="torchhmc-report",
        description="Write RESULTS_DIR/report.md and RESULTS_DIR/plots/ from "
        "RESULTS_DIR/results.csv.",
    )
    parser.add_argument(
        "results_dir",
        metavar="RESULTS_DIR",
        type=Path,
        help="the study's results folder, holding results.csv",
    )
    args = parser.parse_args(argv)
    try:
        if (args.results_dir / "records").is_dir():
            # the table from every record, for jobs that ended without rewriting it
            ResultsStore(args.results_dir).aggregate()
        path = write_report(args.results_dir)
    except InputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
