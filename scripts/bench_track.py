"""Frames per second of ``torchhmc-track``, everything included (decoding,
segmentation, filtering, writing), for each filter at one budget.

Usage: python scripts/bench_track.py [--budget 2000] [--runs 1] [--data default]
       [--filters condensation qrs partitioned partitioned_qrs apf] [--cues all_edges]
       [--device cpu] [--compile]
Prints one JSON line per filter (from each run's metrics.json).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--budget", type=int, default=2000)
    parser.add_argument("--runs", type=int, default=1)
    parser.add_argument("--data", default="default")
    parser.add_argument(
        "--filters",
        nargs="+",
        default=[
            "condensation",
            "qrs",
            "partitioned",
            "partitioned_qrs",
            "apf",
            "partitioned_annealed",
        ],
    )
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--compile", action="store_true")
    parser.add_argument(
        "--cues", default="all_edges", help="conf/cues group (all: the paper's three cues)"
    )
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.filters:
            out = Path(tmp) / name
            command = [
                sys.executable,
                "-m",
                "torchhmc.apps.track",
                f"data={args.data}",
                f"filter={name}",
                f"cues={args.cues}",
                f"budget={args.budget}",
                f"runs={args.runs}",
                f"out={out}",
                f"device={args.device}",
                f"compile={str(args.compile).lower()}",
                "progress=false",
            ]
            subprocess.run(command, check=True, capture_output=True, text=True)
            metrics = json.loads((out / "metrics.json").read_text())
            keep = (
                "filter",
                "budget",
                "particles",
                "runs",
                "frames",
                "fps",
                "likelihood_calls_per_frame",
                "mean_joint_error_mm",
                "device",
            )
            print(
                json.dumps(
                    {k: metrics.get(k) for k in keep}
                    | {"cues": args.cues, "compiled": args.compile}
                ),
                flush=True,
            )


if __name__ == "__main__":
    main()
