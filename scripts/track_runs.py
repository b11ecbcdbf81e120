"""One ``torchhmc-track`` run for the benchmark scripts: a fresh process, its outputs
off (overlays, plot, TensorBoard, the search diagnostic, the progress bar), and what
its metrics.json says of the frame loop."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: The outputs a benchmark of the loop leaves off (they are not the tracker's time).
OUTPUTS_OFF = (
    "overlay=false",
    "plot=false",
    "tensorboard=false",
    "search_diagnostic=false",
    "progress=false",
)


def track_loop(data: Path | str, out: Path, frames: int, *overrides: str) -> dict:
    """Track ``frames`` frames of ``data`` into ``out`` with ``overrides`` (Hydra); returns
    the loop's ``fps_loop`` (frames / metrics.json's loop_seconds), ``loop_seconds``,
    ``particles`` (the filter's stage size) and ``error_mm`` (with ground truth)."""
    command = [
        sys.executable,
        "-m",
        "torchhmc.apps.track",
        f"data={data}",
        f"frames={frames}",
        f"out={out}",
        *OUTPUTS_OFF,
        *overrides,
    ]
    subprocess.run(command, check=True, cwd=ROOT, capture_output=True, text=True)
    metrics = json.loads((out / "metrics.json").read_text())
    loop = float(metrics["loop_seconds"])
    return {
        "fps_loop": frames / loop,
        "loop_seconds": loop,
        "particles": int(metrics["particles"]),
        "error_mm": metrics.get("mean_joint_error_mm"),
    }
