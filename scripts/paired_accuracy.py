"""Paired differences between two settings' bench_accuracy.py lines, clip by clip.

    python scripts/paired_accuracy.py A.jsonl B.jsonl [--draws 10000] [--seed 0]

Each file holds the JSON lines ``scripts/bench_accuracy.py`` printed for one setting (the
same clips, runs and seed: run r of both tracks the same images from the same start,
so the runs are paired). Prints a Markdown table: per clip the mean joint error of A and
of B, B - A with its 95 % paired bootstrap interval over runs (widened for the run count,
as the study's: torchhmc.evaluate.metrics) and p-value, and how many runs B is lower
in; then the mean over clips, pooled run by run.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from torchhmc.evaluate.metrics import bootstrap_interval, bootstrap_p_value


def per_run(path: Path) -> dict[str, np.ndarray]:
    """sequence -> its runs' mean joint errors (R,), mm, from one file of lines."""
    out = {}
    for line in path.read_text().splitlines():
        if line.strip():
            row = json.loads(line)
            out[row["sequence"]] = np.asarray(row["per_run_mm"], dtype=float)
    return out


def row(name: str, a: np.ndarray, b: np.ndarray, picks: np.ndarray) -> str:
    """One table row: the difference b - a of paired runs, resampled by ``picks`` (B, R)."""
    diff = b - a
    draws = diff[picks].mean(axis=1)
    interval = bootstrap_interval(float(diff.mean()), draws, 0.95, None, diff.size)
    p = bootstrap_p_value(float(diff.mean()), draws, diff.size)
    return (
        f"| {name} | {a.mean():.1f} | {b.mean():.1f} | {interval.value:+.1f} "
        f"[{interval.lo:+.1f}, {interval.hi:+.1f}] | {p} | {int((diff < 0).sum())}/{diff.size} |"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("a", type=Path)
    parser.add_argument("b", type=Path)
    parser.add_argument("--draws", type=int, default=10000)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    a, b = per_run(args.a), per_run(args.b)
    clips = [c for c in a if c in b]
    runs = {a[c].size for c in clips} | {b[c].size for c in clips}
    if not clips or len(runs) != 1:
        raise SystemExit(f"expected the same clips and run counts in both files, got {runs}")
    picks = np.random.default_rng(args.seed).integers(0, runs.pop(), (args.draws, a[clips[0]].size))
    print("| clip | A (mm) | B (mm) | B − A [95 %] | p | runs B lower |")
    print("|---|---|---|---|---|---|")
    for clip in clips:
        print(row(clip, a[clip], b[clip], picks))
    if len(clips) > 1:
        pooled_a = np.mean([a[c] for c in clips], axis=0)
        pooled_b = np.mean([b[c] for c in clips], axis=0)
        print(row(f"mean of {len(clips)} clips", pooled_a, pooled_b, picks))


if __name__ == "__main__":
    main()
