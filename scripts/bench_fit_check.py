"""The fit check and background plates, measured: a synthesised sequence tracked as a bare
recording (videos + calibration, with or without its plates, no truth) or as itself.

    python scripts/bench_fit_check.py SEQ --label NAME [--plates | --no-plates]
        [--as-sequence] [--budget 1000] [--frames N] [--work outputs/bench_fit_check]
        [OVERRIDE ...]

1. ``--as-sequence``: ``torchhmc-track data=SEQ`` (the truth's first pose); else builds
   ``WORK/NAME/rec``: links to SEQ's three mp4 files and its EasyMocap calibration, and
   with ``--plates`` to its ``background/`` (nothing else: no truth, no masks), tracked
   with no init option (init=auto).
2. OVERRIDEs (``observe.learn_from=start``, ``init=file``, ...) go to torchhmc-track.
3. Scores ``estimates.npz`` against SEQ's withheld truth afterwards (mean joint error
   over every run and frame, mm).

Prints one JSON line: the exit status, the last line of stderr, the mean joint error,
metrics.json's fit_check (None where the run stopped before tracking).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from torchhmc.pipeline.tracking import joint_error_mm  # noqa: E402
from torchhmc.sequence.format import GROUND_TRUTH, read_ground_truth  # noqa: E402


def recording(seq: Path, rec: Path, plates: bool) -> Path:
    """``rec``: links to ``seq``'s videos and calibration (and plates)."""
    if rec.exists():
        shutil.rmtree(rec)
    rec.mkdir(parents=True)
    for video in sorted((seq / "video").glob("*.mp4")):
        (rec / video.name).symlink_to(video.resolve())
    for name in ("intri.yml", "extri.yml"):
        (rec / name).symlink_to((seq / "calibration" / name).resolve())
    if plates:
        (rec / "background").symlink_to((seq / "background").resolve())
    return rec


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("seq", type=Path)
    parser.add_argument("--label", required=True)
    parser.add_argument("--plates", action=argparse.BooleanOptionalAction, default=True)
    parser.add_argument("--as-sequence", action="store_true")
    parser.add_argument("--budget", type=int, default=1000)
    parser.add_argument("--frames", type=int, default=None)
    parser.add_argument("--work", type=Path, default=ROOT / "outputs" / "bench_fit_check")
    parser.add_argument("overrides", nargs="*")
    args = parser.parse_intermixed_args()
    work = args.work / args.label
    work.mkdir(parents=True, exist_ok=True)
    data = args.seq if args.as_sequence else recording(args.seq, work / "rec", args.plates)
    command = [
        sys.executable, "-m", "torchhmc.apps.track", f"data={data}", f"out={work / 'run'}",
        f"budget={args.budget}", "overwrite=true", "overlay=false", "tensorboard=false",
        "progress=false", *([f"frames={args.frames}"] if args.frames else []), *args.overrides,
    ]  # fmt: skip
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    done = subprocess.run(command, cwd=ROOT, env=env, capture_output=True, text=True)
    (work / "track.log").write_text(done.stdout + done.stderr)
    last = (done.stderr.strip().splitlines() or [""])[-1]
    row: dict[str, object] = {"label": args.label, "exit": done.returncode, "stderr": last}
    run = work / "run"
    if (run / "metrics.json").is_file() and done.returncode in (0, 2):
        metrics = json.loads((run / "metrics.json").read_text())
        estimates = np.load(run / "estimates.npz")
        truth = read_ground_truth(args.seq / GROUND_TRUTH)
        frames = estimates["frames"]
        error = joint_error_mm(
            estimates["joints"], truth.joints[frames], tuple(estimates["names"]), truth.names
        )
        row["error_mm"] = round(float(error.mean()), 1)
        row["fit_check"] = metrics.get("fit_check")
    print(json.dumps(row))


if __name__ == "__main__":
    main()
