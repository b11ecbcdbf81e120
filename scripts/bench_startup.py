"""Where a whole ``torchhmc-track`` run's wall time goes: in the frame loop, or around it.

Usage (from the repository root, as the demo is run):

    python scripts/bench_startup.py [--data default] [--budget 2000] [--frames N]
        [--repeats 1] [--work DIR] [--no-cold]

Runs the demo's job (``data=default``: 250 frames of the built-in walk; the
default filter) as a user does, each a fresh ``torchhmc-track`` process timed
from its start to its exit:

1. ``cold``: overlays, the error plot and TensorBoard off, the sequence's stored
   truth fit removed first (``.torchhmc-cache/``), so the fit runs: a first run;
2. ``off``: the same with the fit stored (every later run);
3. ``on``: overlays, error plot and TensorBoard on (the exports are written in
   every run).

``off`` and ``on`` alternate ``--repeats`` times; medians are reported. The
loop's own time is metrics.json's ``loop_seconds`` (the frames, the search
diagnostic's scoring and the per-frame outputs handed to the writer, less
the kernel's first call). Prints one JSON object:

- ``outside_share`` (and ``outside_share_cold``): 1 - loop / wall of ``off``
  (``cold``): the share spent on imports, reading, initialisation, the truth
  fit and writing the results. Target: <= 0.20.
- ``overlay_extra``: wall(on) / wall(off) - 1. Target: <= 0.15. ``overlay_extra_cpu``:
  the same of the processes' CPU time (user + system), which another load on the
  machine moves less.
- ``import_s``: ``import torchhmc.apps.track`` alone (``python -X importtime``).
- each run's wall, CPU, loop and warm-up seconds, fps and mean joint error (a
  sanity check: the outputs do not change the estimates), the load average before
  and after, the cores: the figures are a ratio of one sitting; a loaded
  machine moves them.

The sequence is rendered first when it is a built-in name and missing (not timed).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

#: What each kind of run switches on or off (the exports are always written).
OUTPUTS = {
    "cold": ("overlay=false", "plot=false", "tensorboard=false"),
    "off": ("overlay=false", "plot=false", "tensorboard=false"),
    "on": ("overlay=true", "plot=true", "tensorboard=true"),
}
TARGETS = {"outside_share": 0.20, "overlay_extra": 0.15}


def sequence_folder(data: str) -> Path:
    """The folder ``torchhmc-track data=DATA`` reads: DATA itself, or where a built-in
    name is rendered (outputs/sequences/NAME, from the working directory)."""
    path = Path(data)
    return path if path.is_dir() else Path("outputs") / "sequences" / data


def track(data: str, budget: int, frames: int | None, out: Path, kind: str) -> dict[str, Any]:
    """One ``torchhmc-track`` process of ``kind``; its wall time and metrics.json's figures."""
    command = [
        sys.executable,
        "-m",
        "torchhmc.apps.track",
        f"data={data}",
        f"budget={budget}",
        f"out={out}",
        "overwrite=true",
        "progress=false",
        *OUTPUTS[kind],
    ]
    if frames is not None:
        command.append(f"frames={frames}")
    begun, used = time.perf_counter(), _children_cpu()
    done = subprocess.run(command, capture_output=True, text=True)
    wall, cpu = time.perf_counter() - begun, _children_cpu() - used
    if done.returncode != 0:
        sys.exit(f"error: {' '.join(command)} failed ({done.returncode}):\n{done.stderr[-2000:]}")
    metrics = json.loads((out / "metrics.json").read_text())
    loop = float(metrics["loop_seconds"])
    return {
        "wall_s": round(wall, 2),
        "cpu_s": round(cpu, 2),
        "loop_s": round(loop, 2),
        "warmup_s": metrics.get("warmup_seconds"),
        "fps": metrics["fps"],
        "error_mm": metrics.get("mean_joint_error_mm"),
        "frames": metrics["frames"],
        "outside_share": round(1.0 - loop / wall, 3),
    }


def _children_cpu() -> float:
    """CPU seconds (user + system) of the finished child processes so far."""
    used = resource.getrusage(resource.RUSAGE_CHILDREN)
    return used.ru_utime + used.ru_stime


def import_seconds() -> float:
    """Seconds of ``import torchhmc.apps.track`` in a fresh process (``-X importtime``)."""
    done = subprocess.run(
        [sys.executable, "-X", "importtime", "-c", "import torchhmc.apps.track"],
        capture_output=True,
        text=True,
        check=True,
    )
    total = 0
    for line in done.stderr.splitlines():
        found = re.match(r"import time:\s+\d+\s+\|\s+(\d+)\s+\|\s(\S.*)$", line)
        if found and not found.group(2).startswith(" "):  # top level: not nested
            total += int(found.group(1))
    return total / 1e6


def median_run(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """The median of each figure over ``runs`` (one run: itself)."""
    kept = ("frames", "error_mm")  # the same in every run of one kind (the same seed)
    return {k: statistics.median(r[k] for r in runs) for k in runs[0] if k not in kept} | {
        k: runs[0][k] for k in kept
    }


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--data", default="default", help="a sequence folder or a built-in name")
    parser.add_argument("--budget", type=int, default=2000)
    parser.add_argument("--frames", type=int, default=None, help="default: the whole sequence")
    parser.add_argument("--repeats", type=int, default=1, help="alternating off/on pairs")
    parser.add_argument("--work", type=Path, default=None, help="run folders (default: a temp)")
    parser.add_argument(
        "--no-cold", action="store_true", help="skip the run that fits the truth anew"
    )
    args = parser.parse_args()
    load_before = os.getloadavg()
    work = args.work or Path(tempfile.mkdtemp(prefix="bench_startup."))
    seq = sequence_folder(args.data)
    if not seq.is_dir():  # render it (and fit its truth) once, untimed
        track(args.data, args.budget, 1, work / "render", "off")
    figures: dict[str, Any] = {"import_s": round(import_seconds(), 2)}
    runs: dict[str, list[dict[str, Any]]] = {"off": [], "on": []}
    if not args.no_cold:
        shutil.rmtree(seq / ".torchhmc-cache", ignore_errors=True)
        figures["cold"] = track(args.data, args.budget, args.frames, work / "cold", "cold")
    for _ in range(args.repeats):
        for kind in ("off", "on"):
            runs[kind].append(track(args.data, args.budget, args.frames, work / kind, kind))
    off, on = median_run(runs["off"]), median_run(runs["on"])
    figures |= {"off": off, "on": on, "runs": runs}
    result = {
        "data": args.data,
        "budget": args.budget,
        "frames": off["frames"],
        "outside_share": off["outside_share"],
        "outside_share_cold": figures.get("cold", {}).get("outside_share"),
        "overlay_extra": round(on["wall_s"] / off["wall_s"] - 1.0, 3),
        "overlay_extra_cpu": round(on["cpu_s"] / off["cpu_s"] - 1.0, 3),
        "targets": TARGETS,
        **figures,
        "cores": os.cpu_count(),
        "machine": platform.processor() or platform.machine(),
        "load_before": [round(x, 2) for x in load_before],
        "load_after": [round(x, 2) for x in os.getloadavg()],
        "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
    }
    print(json.dumps(result, indent=2))
    if args.work is None:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
