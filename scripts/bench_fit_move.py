"""What ``fit_move=S`` costs the frame loop: the same run with and without the move,
alternating, in one sitting.

Usage (from the repository root):

    python scripts/bench_fit_move.py [--data default] [--budget 1000] [--runs 1]
        [--frames 100] [--steps 10] [--every 1] [--pairs 3]

Each pair is two fresh ``torchhmc-track`` processes (outputs off: scripts/track_runs.py),
``fit_move=0`` then ``fit_move=STEPS fit_move_every=EVERY``, the order swapped every
other pair; from each run's metrics.json, the loop's seconds per frame
(``loop_seconds``: decoding, observing, filtering and the move) and the error with
ground truth. Prints one JSON line per pair and a summary: the per-pair ratio (with /
without) and its median. Run it alone on the
machine; figures in docs/benchmarks.md ("The fit as a move inside the filter").
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import tempfile
from pathlib import Path

from track_runs import track_loop


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--data", default="default")
    parser.add_argument("--budget", type=int, default=1000)
    parser.add_argument("--runs", type=int, default=1)
    parser.add_argument("--frames", type=int, default=100)
    parser.add_argument("--steps", type=int, default=10)
    parser.add_argument("--every", type=int, default=1)
    parser.add_argument("--pairs", type=int, default=3)
    args = parser.parse_args()
    ratios = []
    with tempfile.TemporaryDirectory() as tmp:
        for pair in range(args.pairs):
            order = (0, args.steps) if pair % 2 == 0 else (args.steps, 0)
            got = {}
            for steps in order:
                out = Path(tmp) / f"pair{pair}-move{steps}"
                got[steps] = track_loop(
                    args.data,
                    out,
                    args.frames,
                    f"budget={args.budget}",
                    f"runs={args.runs}",
                    f"fit_move={steps}",
                    f"fit_move_every={args.every}",
                    "fit_check=false",
                )
            without, with_move = got[0], got[args.steps]
            ratio = with_move["loop_seconds"] / without["loop_seconds"]
            ratios.append(ratio)
            print(
                json.dumps(
                    {
                        "pair": pair,
                        "ms_per_frame_without": round(
                            1e3 * without["loop_seconds"] / args.frames, 1
                        ),
                        "ms_per_frame_with": round(
                            1e3 * with_move["loop_seconds"] / args.frames, 1
                        ),
                        "ratio": round(ratio, 3),
                        "error_mm_without": without["error_mm"],
                        "error_mm_with": with_move["error_mm"],
                    }
                ),
                flush=True,
            )
    summary = {
        "data": str(args.data),
        "budget": args.budget,
        "runs": args.runs,
        "frames": args.frames,
        "steps": args.steps,
        "every": args.every,
        "median_ratio": round(statistics.median(ratios), 3),
        "machine": f"{platform.machine()}, {platform.node()}",
    }
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
