"""Soak benchmark: a long built-in clip tracked by the real ``torchhmc-track``, its memory sampled.

    python scripts/bench_soak.py [--frames 10000] [--budget 250] [--work outputs/soak] \
        [--motion walking] [--interval 2] [--track-arg KEY=VALUE ...]

Synthesises the built-in motion for ``frames`` frames at 25 fps (once, into
WORK/seq), then runs ``torchhmc-track`` on it (overlay videos and TensorBoard
on, as a user would) in a subprocess and reads the process's resident memory
(VmRSS in /proc/PID/status) every ``interval`` seconds. Prints one JSON line
and writes WORK/soak.json: the samples (seconds, MiB), the RSS after the
first tenth of the run (the warm-up: model, kernels, readers), the largest
RSS after it, and the growth between the two in per cent; the figure for
docs/benchmarks.md is "flat within 10 %" (growth < 10). Linux only (/proc).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

FPS = 25.0


def rss_mib(pid: int) -> float | None:
    """Resident memory of process ``pid`` in MiB, None once it has ended."""
    try:
        with open(f"/proc/{pid}/status") as status:
            for line in status:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024.0
    except (FileNotFoundError, ProcessLookupError):
        return None
    return None


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--frames", type=int, default=10_000)
    parser.add_argument("--budget", type=int, default=250)
    parser.add_argument("--motion", default="walking")
    parser.add_argument("--work", type=Path, default=Path("outputs/soak"))
    parser.add_argument("--interval", type=float, default=2.0, help="seconds between samples")
    parser.add_argument("--track-arg", action="append", default=[], help="a track.yaml override")
    args = parser.parse_args()
    if not Path("/proc/self/status").exists():
        sys.exit("error: bench_soak.py reads /proc/PID/status (Linux only)")
    env = {**os.environ, "OMP_NUM_THREADS": "1", "NUMBA_NUM_THREADS": "1"}
    seq = args.work / "seq"
    if not (seq / "metadata.json").is_file():
        started = time.time()
        synth = [sys.executable, "-m", "torchhmc.apps.synth", f"motion={args.motion}"]
        synth += [f"out={seq}", f"seconds={args.frames / FPS}", f"fps={FPS}", "fit_fps=0"]
        subprocess.run(
            [*synth, "progress=false"],
            check=True,
            env=env,
        )
        print(f"synthesised {args.frames} frames in {time.time() - started:.0f} s", file=sys.stderr)
    command = [sys.executable, "-m", "torchhmc.apps.track", f"data={seq}"]
    command += [f"out={args.work / 'run'}", "overwrite=true", f"budget={args.budget}"]
    command += ["progress=false", "search_diagnostic=false", *args.track_arg]
    started = time.time()
    track = subprocess.Popen(command, env=env)
    samples: list[tuple[float, float]] = []
    while track.poll() is None:
        value = rss_mib(track.pid)
        if value is not None:
            samples.append((round(time.time() - started, 1), round(value, 1)))
        time.sleep(args.interval)
    if track.returncode != 0:
        sys.exit(f"error: torchhmc-track exited with {track.returncode}")
    if len(samples) < 10:
        sys.exit(f"error: only {len(samples)} samples; use more --frames or a smaller --interval")
    warm = samples[len(samples) // 10][1]
    peak = max(v for _, v in samples[len(samples) // 10 :])
    metrics = json.loads((args.work / "run" / "metrics.json").read_text())
    report = {
        "frames": metrics["frames"],
        "budget": args.budget,
        "fps": metrics["fps"],
        "seconds": round(time.time() - started, 1),
        "rss_after_warmup_mib": warm,
        "rss_peak_after_warmup_mib": peak,
        "growth_percent": round(100.0 * (peak - warm) / warm, 2),
        "flat_within_10_percent": peak <= 1.10 * warm,
        "machine": f"{platform.machine()} {os.cpu_count()} cores, {platform.python_version()}",
        "date": time.strftime("%Y-%m-%d"),
        "samples": samples,
    }
    (args.work / "soak.json").write_text(json.dumps(report, indent=1) + "\n")
    print(json.dumps({k: v for k, v in report.items() if k != "samples"}))


if __name__ == "__main__":
    main()
