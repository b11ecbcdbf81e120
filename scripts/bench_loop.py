"""The tracking loop's likelihood evaluations per second against the bare likelihood's.

Usage (from the repository root):

    python scripts/bench_loop.py [--data default] [--budget 2000] [--frames 100]
        [--filter partitioned_annealed] [--cues all_edges] [--repeats 3]

Alternates, ``--repeats`` times, in one sitting:

1. ``torchhmc-track`` on ``--data`` (overlays, plot, TensorBoard and the search
   diagnostic off), a fresh process; from its metrics.json: the frames, the
   filter's stage size (``particles``) and ``loop_seconds`` (the frame loop's
   wall time: decoding, observing, filtering). The loop's rate is
   frames x budget / loop_seconds.
2. ``scripts/bench_likelihood.py --cameras 3 --particles P`` with P the stage
   size, the same cues (``--edge`` from the cue group), wall clock, in a fresh
   process: the bare likelihood's evaluations per second on a rendered frame
   of the built-in walk.

Both run with the same threads (the process default, or ``OMP_NUM_THREADS``).
Prints one JSON line per repeat and a summary with the median ratio
(loop / bare; target of issue 20: >= 0.85).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

from track_runs import ROOT, track_loop


def _track(args: argparse.Namespace, out: Path) -> dict:
    loop = track_loop(
        args.data,
        out,
        args.frames,
        f"filter={args.filter}",
        f"cues={args.cues}",
        f"budget={args.budget}",
    )
    return {
        "particles": loop["particles"],
        "frames": args.frames,
        "loop_seconds": loop["loop_seconds"],
        "loop_evals_per_s": args.frames * args.budget / loop["loop_seconds"],
        "fps_loop": loop["fps_loop"],
    }


def _bare(args: argparse.Namespace, particles: int, edge: float) -> dict:
    command = [
        sys.executable,
        str(ROOT / "scripts" / "bench_likelihood.py"),
        "--cameras",
        "3",
        "--particles",
        str(particles),
        "--edge",
        str(edge),
        "--repeats",
        "9",
    ]
    done = subprocess.run(command, check=True, cwd=ROOT, capture_output=True, text=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def _edge_weight(cues: str) -> float:
    import yaml

    return float(
        yaml.safe_load((ROOT / "conf" / "cues" / f"{cues}.yaml").read_text()).get("edge", 0)
    )


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--data", default="default")
    parser.add_argument("--budget", type=int, default=2000)
    parser.add_argument("--frames", type=int, default=100)
    parser.add_argument("--filter", default="partitioned_annealed")
    parser.add_argument("--cues", default="all_edges")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    edge = _edge_weight(args.cues)
    ratios = []
    with tempfile.TemporaryDirectory() as tmp:
        for repeat in range(args.repeats):
            loop = _track(args, Path(tmp) / f"run{repeat}")
            bare = _bare(args, loop["particles"], edge)
            ratio = loop["loop_evals_per_s"] / bare["evals_per_s"]
            ratios.append(ratio)
            row = {"repeat": repeat, **loop, "bare_evals_per_s": bare["evals_per_s"]}
            print(json.dumps({**row, "ratio": round(ratio, 3)}), flush=True)
    print(
        json.dumps(
            {
                "median_ratio": round(statistics.median(ratios), 3),
                "ratios": [round(r, 3) for r in ratios],
                "filter": args.filter,
                "cues": args.cues,
                "budget": args.budget,
                "threads": os.environ.get("OMP_NUM_THREADS", "default"),
                "load_average": os.getloadavg(),
            }
        )
    )


if __name__ == "__main__":
    main()
