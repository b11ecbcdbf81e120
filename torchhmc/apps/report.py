"""``torchhmc-report RESULTS_DIR [--archive ARCHIVE_DIR]``: plots, tables and ranking in
RESULTS_DIR/report.md; with --archive the records kept small too (torchhmc.evaluate.archive)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from torchhmc.errors import InputError
from torchhmc.evaluate.archive import archive_study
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
    parser.add_argument(
        "--archive",
        metavar="ARCHIVE_DIR",
        type=Path,
        help="also copy the records, without their estimates, into ARCHIVE_DIR/records/: a "
        "results folder small enough for version control, which this command reads and a "
        "study resumes from (docs/study.md, 'Keeping a long study')",
    )
    args = parser.parse_args(argv)
    try:
        if args.archive is not None:
            count = archive_study(args.results_dir, args.archive)
            added, there = count.added, count.already
            print(f"archived {added} records into {args.archive} ({there} already there)")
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
