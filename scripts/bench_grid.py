"""Job time of the paper grid (``study=paper``) on a part of it, in one or two trees.

Usage (from the repository root):

    python scripts/bench_grid.py [--data walking] [--filters partitioned_qrs apf]
        [--budgets 1000] [--tree . --tree /path/to/older/checkout] [--repeats 1]

Runs ``torchhmc-evaluate study=paper`` restricted to the given clips, filters and
budgets (30 runs in 3 renderings each, as the grid), in a fresh study folder,
once per tree and repeat, alternating the trees; the clip is rendered before the
jobs by a warm-up job (CONDENSATION at budget 100, in a study folder of its own,
not counted: a study renders each clip once and fits its truth once). Prints one
JSON line per job (tree, filter, budget, the record's ``seconds``, the job's wall
time, and ``track_seconds``, its frames' time, and RMSE) and a summary: the summed
job seconds per tree and their ratio to the first tree's. A tree is a
checkout of torchhmc (its own conf/ and torchhmc/), run with this interpreter
and ``PYTHONPATH`` set to it.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path


def _run(
    tree: Path,
    out: Path,
    clips: Path,
    args: argparse.Namespace,
    filters: list[str],
    budgets: list[int],
) -> list[dict]:
    overrides = [
        "study=paper",
        f"out={out}",
        f"sequences_dir={clips}",
        f"mocap={args.mocap}",  # the same recordings for every tree, wherever it lies
        # quoted: a bare comma list on a hydra.* key reads as a sweep of Hydra's own config
        f'hydra.sweeper.params.data="{",".join(args.data)}"',
        f'hydra.sweeper.params.filter="{",".join(filters)}"',
        f'hydra.sweeper.params.budget="{",".join(str(b) for b in budgets)}"',
        "--multirun",
    ]
    env = dict(os.environ, PYTHONPATH=str(tree))
    command = [sys.executable, "-m", "torchhmc.apps.evaluate", *overrides]
    subprocess.run(command, check=True, cwd=tree, env=env, capture_output=True, text=True)
    rows = []
    for record in sorted(out.rglob("*.json")):
        data = json.loads(record.read_text())
        if "seconds" in data and "filter" in data:
            rows.append(data)
    return rows


def _rmse(record: dict) -> float | None:
    """The job's RMSE (mm) from its record (``metrics.rmse_mm``: a value or an interval)."""
    value = record.get("metrics", {}).get("rmse_mm")
    return value.get("value") if isinstance(value, dict) else value


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--data", nargs="+", default=["walking"])
    parser.add_argument("--filters", nargs="+", default=["partitioned_qrs", "apf"])
    parser.add_argument("--budgets", nargs="+", type=int, default=[1000])
    parser.add_argument("--tree", action="append", type=Path, default=None)
    parser.add_argument("--repeats", type=int, default=1)
    parser.add_argument(
        "--mocap",
        type=Path,
        default=Path(__file__).resolve().parents[1].parent / "shared" / "data" / "mocap",
        help="the recordings (default: ../shared/data/mocap beside this repository)",
    )
    args = parser.parse_args()
    trees = [t.resolve() for t in (args.tree or [Path(".")])]
    totals: dict[str, float] = {str(t): 0.0 for t in trees}
    with tempfile.TemporaryDirectory() as tmp:
        for repeat in range(args.repeats):
            for i, tree in enumerate(trees):
                clips = Path(tmp) / f"clips-{i}"
                warm = Path(tmp) / f"warm-{repeat}-{i}"
                _run(tree, warm, clips, args, ["condensation"], [100])  # renders, fits
                out = Path(tmp) / f"study-{repeat}-{i}"
                for row in _run(tree, out, clips, args, args.filters, args.budgets):
                    totals[str(tree)] += float(row["seconds"])
                    line = {
                        "tree": str(tree),
                        "repeat": repeat,
                        "data": row.get("data", row.get("sequence")),
                        "filter": row["filter"],
                        "budget": row["budget"],
                        "seconds": row["seconds"],
                        "track_seconds": row.get("track_seconds"),
                        "rmse_mm": _rmse(row),
                    }
                    print(json.dumps(line), flush=True)
    first = totals[str(trees[0])]
    summary = {
        t: {"job_seconds": round(s, 1), "ratio": round(s / first, 3)} for t, s in totals.items()
    }
    print(json.dumps({"summary": summary, "load_average": os.getloadavg()}))


if __name__ == "__main__":
    main()
