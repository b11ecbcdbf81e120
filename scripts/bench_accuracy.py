"""Accuracy benchmark: mean joint error and the search diagnostic, per sequence and filter.

    python scripts/bench_accuracy.py SEQ_DIR [SEQ_DIR ...] \
        --filters partitioned_annealed,partitioned_qrs [--budget 1000] [--runs 1] \
        [--frames N] [--override KEY=VALUE ...]

Each (sequence, filter) is tracked as ``torchhmc-track`` would (the same config,
observation included, no outputs written) and prints one JSON line: mean joint
error (mm), failure rate (share of (run, frame, joint) above 100 mm), the
search diagnostic (cue_fault_share, search_gap_nats; docs/tracking.md) and the
frame rate (everything but the diagnostic). Figures in docs/benchmarks.md.
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import numpy as np
import torch

from torchhmc.apps.pipeline import composed_settings
from torchhmc.pipeline.tracker import build_tracker
from torchhmc.sequence.loader import open_sequence


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("sequences", nargs="+", type=Path)
    parser.add_argument("--filters", default="partitioned_annealed")
    parser.add_argument("--budget", type=int, default=1000)
    parser.add_argument("--runs", type=int, default=1)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--frames", type=int, default=None)
    parser.add_argument("--override", action="append", default=[], help="a track.yaml override")
    args = parser.parse_args()
    for path in args.sequences:
        seq = open_sequence(path)
        for name in args.filters.split(","):
            overrides = [f"data={path}", f"filter={name}", *args.override]
            settings = composed_settings(
                overrides, "script", budget=args.budget, runs=args.runs, start=0
            )
            tracker = build_tracker(settings, seq)
            stop = None if args.frames is None else args.frames
            began = time.perf_counter()
            result = tracker.track(seq, args.runs, args.seed, 0, stop)
            search = result.search_diagnostic(tracker.likelihood.settings.sharpness)
            assert result.error_mm is not None and search is not None
            truth = seq.ground_truth
            index = [truth.names.index(n) for n in result.names]
            frames = np.arange(result.joints.shape[1])
            per_joint = np.linalg.norm(result.joints - truth.joints[frames][:, index], axis=-1)
            line = {
                "sequence": path.name,
                "filter": name,
                "budget": args.budget,
                "runs": args.runs,
                "frames": len(frames),
                "particles": tracker.particle_filter.n,
                "overrides": args.override,
                "mean_joint_error_mm": round(float(result.error_mm.mean()), 1),
                # each run's mean over frames and joints, for paired intervals between settings
                "per_run_mm": [round(float(v), 2) for v in per_joint.mean(axis=(1, 2)) * 1000.0],
                # the mean error of each quarter of the frames (drift: the last over the first)
                "quarters_mm": [
                    round(float(q.mean()) * 1000.0, 1) for q in np.array_split(per_joint, 4, axis=1)
                ],
                "failure_rate": round(float((per_joint > 0.1).mean()), 3),
                **search.as_dict(),
                "fps": round(result.fps, 1),
                "wall_s": round(time.perf_counter() - began, 1),
                "machine": f"{platform.machine()}, {torch.get_num_threads()} threads",
            }
            print(json.dumps(line), flush=True)


if __name__ == "__main__":
    main()
