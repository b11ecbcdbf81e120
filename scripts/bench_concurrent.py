"""Frame rate of ``torchhmc-track`` alone and with others beside it (issue #12: graceful
under load; target: each of two concurrent runs at >= 40 % of the solo rate).

Runs one warm-up track (it synthesises the built-in sequence once into
``--work`` and fills numba's cache), then one run alone, then ``--processes``
runs started together, all with the same settings. Each run's fps is its
metrics.json ``fps``: frames over the tracker's own time per frame (decoding,
segmentation, filtering; outputs are not counted). Overlays, TensorBoard and
the search diagnostic are off unless passed back as overrides.

Usage: python scripts/bench_concurrent.py [--budget 2000] [--frames 100]
       [--filter partitioned_qrs] [--data default] [--processes 2] [--threads N]
       [--spin] [--work DIR] [OVERRIDE ...]
  --threads N   the app's threads= option (default: the app's own, every core)
  --spin        the A/B: the OpenMP workers spin after each parallel region as
                libgomp does when nothing asks otherwise (GOMP_SPINCOUNT=300000),
                to see what torchhmc's quiet waiting (torchhmc/threads.py) buys
  OVERRIDE      more Hydra overrides for torchhmc-track, e.g. overlay=true
Prints one JSON line per run, then a summary line with each concurrent run's
ratio to the solo rate and whether the 40 % target holds.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

TARGET = 0.40  # each concurrent run's share of the solo rate (issue #12)


def track_command(args: argparse.Namespace, out: Path, frames: int) -> list[str]:
    """The torchhmc-track command line for one run into ``out``."""
    command = [
        sys.executable,
        "-m",
        "torchhmc.apps.track",
        f"data={args.data}",
        f"filter={args.filter}",
        f"budget={args.budget}",
        f"frames={frames}",
        f"out={out}",
        "overlay=false",
        "tensorboard=false",
        "search_diagnostic=false",
        "progress=false",
    ]
    if args.threads is not None:
        command.append(f"threads={args.threads}")
    return command + list(args.overrides)


def child_env(spin: bool) -> dict[str, str]:
    """The runs' environment: the caller's, with libgomp's default spinning put back
    for ``--spin`` (an explicit GOMP_SPINCOUNT overrides OMP_WAIT_POLICY=PASSIVE)."""
    env = dict(os.environ)
    if spin:
        env |= {"GOMP_SPINCOUNT": "300000", "KMP_BLOCKTIME": "200"}
    return env


def start(command: list[str], work: Path, env: dict[str, str]) -> subprocess.Popen[str]:
    return subprocess.Popen(
        command, cwd=work, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )


def finish(job: subprocess.Popen[str], out: Path) -> float:
    """Wait for ``job`` and return its fps (exits with the run's stderr if it failed)."""
    _, stderr = job.communicate()
    if job.returncode != 0:
        sys.exit(f"torchhmc-track failed (status {job.returncode}):\n{stderr}")
    return float(json.loads((out / "metrics.json").read_text())["fps"])


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--budget", type=int, default=2000)
    parser.add_argument("--frames", type=int, default=100)
    parser.add_argument("--filter", default="partitioned_qrs")
    parser.add_argument("--data", default="default")
    parser.add_argument("--processes", type=int, default=2)
    parser.add_argument("--threads", type=int, default=None)
    parser.add_argument("--spin", action="store_true")
    parser.add_argument("--work", type=Path, default=None, help="keeps the built-in sequence")
    parser.add_argument("overrides", nargs="*")
    args = parser.parse_args()
    if Path(args.data).is_dir():  # the runs start in --work
        args.data = str(Path(args.data).resolve())
    env = child_env(args.spin)
    with tempfile.TemporaryDirectory() as tmp:
        work = (args.work or Path(tmp)).resolve()
        work.mkdir(parents=True, exist_ok=True)
        runs = Path(tmp) / "runs"
        warm = runs / "warm-up"
        finish(start(track_command(args, warm, 2), work, env), warm)

        setting = {
            "filter": args.filter,
            "budget": args.budget,
            "frames": args.frames,
            "threads": args.threads,
            "spin": args.spin,
            "cores": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None,
        }
        solo_out = runs / "solo"
        clock = time.perf_counter()
        solo = finish(start(track_command(args, solo_out, args.frames), work, env), solo_out)
        wall = time.perf_counter() - clock
        print(json.dumps(setting | {"mode": "solo", "fps": solo, "wall_s": round(wall, 2)}))

        outs = [runs / f"together-{i}" for i in range(args.processes)]
        clock = time.perf_counter()
        jobs = [start(track_command(args, out, args.frames), work, env) for out in outs]
        rates = [finish(job, out) for job, out in zip(jobs, outs, strict=True)]
        wall = time.perf_counter() - clock
        for i, fps in enumerate(rates):
            line = {"mode": "together", "process": i, "fps": fps, "ratio": round(fps / solo, 3)}
            print(json.dumps(setting | line))
        ratios = [fps / solo for fps in rates]
        summary = {
            "mode": "summary",
            "processes": args.processes,
            "solo_fps": solo,
            "together_fps": rates,
            "min_ratio": round(min(ratios), 3),
            "together_wall_s": round(wall, 2),
            "target": TARGET,
            "meets_target": min(ratios) >= TARGET,
        }
        print(json.dumps(setting | summary), flush=True)


if __name__ == "__main__":
    main()
