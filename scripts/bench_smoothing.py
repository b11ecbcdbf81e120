"""Offline smoothing against the filtered estimate: per clip, paired, one tracking per clip.

    python scripts/bench_smoothing.py SEQ_DIR [SEQ_DIR ...] [--budget 1000] [--runs 3] \
        [--smooth ffbs lag:5 passes:2 fit fit:30:1] [--inflation 0.5 1 2] [--frames N] [--seed 0] \
        [--draws 2000] [--save DIR]

Each sequence is tracked once as ``torchhmc-track`` would (the default tracker unless
``--override`` says otherwise, no outputs written), keeping the clouds; every method of
``--smooth`` then smooths the same clouds, so the smoothed and the filtered estimates
are paired run by run and frame by frame. One ``passes:K`` among them tracks the
frames K - 1 more times (backwards first, torchhmc.pipeline.passes) after that same
forward run, at the transition's own std (``--inflation`` is for the others); a
``fit`` fits the same forward run's filtered estimate (torchhmc.pipeline.fit_pass).
One JSON line per (sequence, method): filtered and smoothed mean joint error (mm),
their paired difference with a 95 % interval from a circular block bootstrap over
frames (blocks of one second; the runs' mean error per frame, the same resampled frames
for both, through torchhmc.evaluate.paired), the per-run paired differences, and the
smoother's time (with passes:K, the passes' too) and likelihood calls per frame.
Figures in docs/benchmarks.md ("Offline smoothing").
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

import numpy as np
import torch

from torchhmc.apps.pipeline import composed_settings
from torchhmc.evaluate.paired import Estimate, paired_difference
from torchhmc.filters.smoothing import parse_smoothing
from torchhmc.pipeline.smoothing import smooth_clouds
from torchhmc.pipeline.tracker import build_tracker
from torchhmc.sequence.loader import open_sequence


def block_draws(frames: int, block: int, draws: int, seed: int) -> np.ndarray:
    """Frame indices (draws, frames) of a circular block bootstrap with blocks of ``block``."""
    rng = np.random.default_rng(seed)
    blocks = -(-frames // block)
    starts = rng.integers(0, frames, size=(draws, blocks))
    index = (starts[:, :, None] + np.arange(block)[None, None]) % frames
    return index.reshape(draws, -1)[:, :frames]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("sequences", nargs="+", type=Path)
    parser.add_argument("--filter", default="partitioned_annealed")
    parser.add_argument("--budget", type=int, default=1000)
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--frames", type=int, default=None)
    parser.add_argument("--smooth", nargs="+", default=["ffbs", "lag:5"])
    parser.add_argument("--draws", type=int, default=2000)
    parser.add_argument(
        "--inflation", nargs="+", type=float, default=[1.0], help="the transition std's factors"
    )
    parser.add_argument("--override", action="append", default=[], help="a track.yaml override")
    parser.add_argument(
        "--save", type=Path, default=None, help="a folder for SEQ.npz: the joints and errors"
    )
    args = parser.parse_args()
    methods = [parse_smoothing(m, "--smooth") for m in args.smooth]
    passes = [m for m in methods if m.method == "passes"]
    if len(passes) > 1:
        parser.error("--smooth: at most one passes:K (each tracks the frames again)")
    for path in args.sequences:
        seq = open_sequence(path)
        overrides = [f"data={path}", f"filter={args.filter}", *args.override]
        settings = composed_settings(
            overrides, "script", budget=args.budget, runs=args.runs, start=0, device="cpu"
        )
        tracker = build_tracker(settings, seq)
        # the loop keeps the clouds (the smoothers below and the saved file read them)
        tracker.smoothing = passes[0] if passes else parse_smoothing("ffbs")
        began = time.perf_counter()

        def progress(
            frame: object, obs: object, record: object, name: str = path.name, t0: float = began
        ) -> None:
            index = getattr(record, "index", 0)
            if index % 25 == 0:
                print(f"{name}: frame {index}, {time.perf_counter() - t0:.0f} s", file=sys.stderr)

        result = tracker.track(
            seq, args.runs, args.seed, 0, args.frames, on_frame=progress, diagnose=False
        )
        track_s = time.perf_counter() - began  # the tracker's own smoothing pass too
        forward_s = track_s - (result.smoothed.seconds if result.smoothed else 0.0)
        assert result.error_mm is not None and result.clouds is not None
        filtered = result.error_mm  # (R, T)
        frames = np.arange(filtered.shape[1])
        block = max(1, round(seq.fps))  # one second
        index = block_draws(len(frames), block, args.draws, args.seed)
        blocks = -(-len(frames) // block)  # the resampled units: the interval is widened for them
        saved: dict[str, np.ndarray] = {
            "filtered_joints": result.joints,
            "filtered_mm": filtered,
            "cloud_particles": result.clouds[0].numpy(),
            "cloud_log_weights": result.clouds[1].numpy(),
        }
        runs_of = [
            (m, c)
            for m in methods
            if m.keeps_clouds and m.method != "passes"
            for c in args.inflation
        ]
        runs_of += [(m, 1.0) for m in methods if m.method == "fit"]
        for method, inflation in [*runs_of, *((m, 1.0) for m in passes)]:
            if method.method == "passes":
                smoothed = result.smoothed  # tracked again by the tracker itself
            elif method.method == "fit":
                smoothed = tracker.fit_smoothed(seq, result.poses, method, 0)
            else:
                smoothed = smooth_clouds(
                    *result.clouds,
                    tracker.particle_filter,
                    tracker.model,
                    method,
                    seq.ground_truth,
                    frames,
                    inflation,
                )
            assert smoothed is not None and smoothed.error_mm is not None
            f_frame, s_frame = filtered.mean(0), smoothed.error_mm.mean(0)  # (T,)
            a = Estimate(float(s_frame.mean()), s_frame[index].mean(1), blocks)
            b = Estimate(float(f_frame.mean()), f_frame[index].mean(1), blocks)
            diff = paired_difference(a, b)
            line = {
                "sequence": path.name,
                "filter": args.filter,
                "smooth": str(method),
                "inflation": inflation,
                "budget": args.budget,
                "runs": args.runs,
                "frames": len(frames),
                "particles": tracker.particle_filter.n,
                "filtered_mm": round(b.value, 1),
                "smoothed_mm": round(a.value, 1),
                "difference_mm": round(diff.value, 1),
                "difference_lo": round(diff.lo, 1),
                "difference_hi": round(diff.hi, 1),
                "relative": round(a.value / b.value - 1.0, 3),
                "per_run_difference_mm": np.round(
                    smoothed.error_mm.mean(1) - filtered.mean(1), 1
                ).tolist(),
                "smoothing_ms_per_frame": round(1e3 * smoothed.seconds / len(frames), 2),
                "smoothing_calls_per_frame": round(smoothed.likelihood_calls_per_frame, 1),
                "track_s": round(track_s, 1),
                "forward_s": round(forward_s, 1),
                "transition_std": np.round(smoothed.std, 4).tolist(),
                "machine": f"{platform.machine()}, {torch.get_num_threads()} threads",
            }
            print(json.dumps(line), flush=True)
            saved[f"{method}_x{inflation:g}_joints"] = smoothed.joints
            saved[f"{method}_x{inflation:g}_mm"] = smoothed.error_mm
        if args.save is not None:
            args.save.mkdir(parents=True, exist_ok=True)
            np.savez_compressed(args.save / f"{path.name}.npz", **saved)


if __name__ == "__main__":
    main()
