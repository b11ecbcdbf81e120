"""Side by side runs of scripts/bench_likelihood.py in several source trees, alternating,
and their per-round ratios with an exact paired test.

    python scripts/ab_likelihood.py run --rounds 4 --trees BEFORE AFTER [...] \\
        -- --particles 1000 --backend torch --cpu-time --repeats 5 > runs.jsonl
    python scripts/ab_likelihood.py summary runs.jsonl [more.jsonl ...] [--base NAME]

``run``: each round runs every tree once, in the order given, one process each
(``PYTHONPATH=TREE python TREE/scripts/bench_likelihood.py ARGS``, the caller's
environment otherwise: set OMP_NUM_THREADS and take the bench lock outside); prints
one JSON line per run: the tree, the round and bench_likelihood's line. Every tree
needs the options passed (copy this tree's bench_likelihood.py into an older one).

``summary``: per file, each tree's ms per call per round and the median and range of
its per-round ratio to the base tree (the first, or ``--base``, by folder name); then,
every file's rounds pooled, per tree: the median ratio, how many rounds are above 1
and the two-sided exact Wilcoxon signed-rank p-value of the log ratios (no ties
expected of float timings; equal ratios of 1 dropped).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
from collections import defaultdict
from pathlib import Path


def run(trees: list[Path], rounds: int, bench_args: list[str]) -> None:
    for r in range(1, rounds + 1):
        for tree in trees:
            command = [sys.executable, str(tree / "scripts" / "bench_likelihood.py"), *bench_args]
            env = {**os.environ, "PYTHONPATH": str(tree)}
            out = subprocess.run(command, cwd=tree, env=env, check=True, capture_output=True)
            for line in out.stdout.decode().splitlines():
                record = {"tree": str(tree), "round": r, "result": json.loads(line)}
                print(json.dumps(record), flush=True)


def wilcoxon_p(ratios: list[float]) -> float:
    """Two-sided exact Wilcoxon signed-rank p-value of log(ratios) against 0."""
    d = [math.log(v) for v in ratios if v != 1.0]
    n = len(d)
    if n == 0:
        return 1.0
    order = sorted(range(n), key=lambda i: abs(d[i]))
    w_plus = sum(rank for rank, i in enumerate(order, 1) if d[i] > 0)
    total = n * (n + 1) // 2
    ways = [1] + [0] * total  # ways[s]: subsets of ranks 1..n summing to s
    for k in range(1, n + 1):
        for s in range(total, k - 1, -1):
            ways[s] += ways[s - k]
    tail = min(w_plus, total - w_plus)
    return min(1.0, 2 * sum(ways[: tail + 1]) / 2**n)


def summary(files: list[Path], base: str | None) -> None:
    pooled: dict[str, list[float]] = defaultdict(list)
    for path in files:
        by_round: dict[int, dict[str, float]] = defaultdict(dict)
        for line in path.read_text().splitlines():
            record = json.loads(line)
            by_round[record["round"]][Path(record["tree"]).name] = record["result"]["ms_per_eval"]
        names = list(dict.fromkeys(name for runs in by_round.values() for name in runs))
        ref = base or names[0]
        print(f"{path}: {len(by_round)} rounds")
        for name in names:
            times = [runs[name] for runs in by_round.values() if name in runs]
            line = f"  {name}: ms {times}"
            if name != ref:
                ratios = [runs[name] / runs[ref] for runs in by_round.values() if name in runs]
                pooled[name] += ratios
                line += (
                    f"  /{ref} median {statistics.median(ratios):.3f}"
                    f" ({min(ratios):.3f}-{max(ratios):.3f})"
                )
            print(line)
    for name, ratios in pooled.items():
        above = sum(v > 1 for v in ratios)
        print(
            f"pooled {name}: {len(ratios)} rounds, median {statistics.median(ratios):.3f},"
            f" {above} above 1, Wilcoxon two-sided p = {wilcoxon_p(ratios):.4f}"
        )


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    verbs = parser.add_subparsers(dest="verb", required=True)
    runs = verbs.add_parser("run")
    runs.add_argument("--rounds", type=int, default=4)
    runs.add_argument("--trees", type=Path, nargs="+", required=True)
    runs.add_argument("bench_args", nargs=argparse.REMAINDER)
    sums = verbs.add_parser("summary")
    sums.add_argument("files", type=Path, nargs="+")
    sums.add_argument("--base", default=None)
    args = parser.parse_args()
    if args.verb == "run":
        bench_args = args.bench_args[1:] if args.bench_args[:1] == ["--"] else args.bench_args
        run([tree.resolve() for tree in args.trees], args.rounds, bench_args)
    else:
        summary(args.files, args.base)


if __name__ == "__main__":
    main()
