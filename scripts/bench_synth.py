"""Time ``torchhmc-synth`` end to end (reading, fitting, rendering, encoding, writing).

Prints one JSON line per run: motion, preset, seconds of sequence, frames,
wall seconds of the whole command, and seconds of sequence per wall second.
Usage: python scripts/bench_synth.py [--seconds 20] [--out /tmp/torchhmc-bench-synth]
       [--motion walking ../shared/data/mocap/cmu/13_30.amc] [--preset clean hard]
       [--skeleton ../shared/data/mocap/cmu/01.asf]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--seconds", type=float, default=20.0)
    parser.add_argument("--fps", type=float, default=25.0)
    parser.add_argument("--out", default="/tmp/torchhmc-bench-synth")
    parser.add_argument("--motion", nargs="+", default=["walking"])
    parser.add_argument("--preset", nargs="+", default=["clean", "hard"])
    parser.add_argument("--skeleton", help="the .asf for .amc motions")
    args = parser.parse_args()
    out = Path(args.out)
    for motion in args.motion:
        for preset in args.preset:
            target = out / f"{Path(motion).stem}-{preset}"
            command = [
                sys.executable,
                "-m",
                "torchhmc.apps.synth",
                f"motion={motion}",
                f"out={target}",
                f"preset={preset}",
                f"seconds={args.seconds}",
                f"fps={args.fps}",
                "progress=false",
                "overwrite=true",  # replaces only a sequence torchhmc made there
            ]
            if motion.endswith(".amc") and args.skeleton:
                command.append(f"skeleton={args.skeleton}")
            started = time.perf_counter()
            done = subprocess.run(command, capture_output=True, text=True)
            wall = time.perf_counter() - started
            if done.returncode != 0:
                raise SystemExit(done.stderr)
            meta = json.loads((target / "metadata.json").read_text())
            print(
                json.dumps(
                    {
                        "motion": motion,
                        "preset": preset,
                        "seconds": meta["seconds"],
                        "frames": meta["num_frames"],
                        "cameras": len(meta["cameras"]),
                        "wall_s": round(wall, 2),
                        "realtime_factor": round(meta["seconds"] / wall, 2),
                    }
                ),
                flush=True,
            )


if __name__ == "__main__":
    main()
