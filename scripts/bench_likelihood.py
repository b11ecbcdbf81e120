"""Likelihood evaluations per second: the paper's three cues (and the edge cue with
``--edge W``), R × N particles, C cameras.

Prints one JSON line per setting with particles, cameras, ms_per_eval (one
call scoring all particles), evals_per_s (particles scored per second) and
peak_mb (the growth of the process's peak resident memory over the calls,
each setting in a fresh process, the observation already in memory).

3 cameras: a frame rendered from the built-in walking motion (the default
rig, observed with the default observer). 4 cameras: the real PARSEC
bodytrack frame with its foreground masks (grey: no skin cue).

``--backend`` picks the likelihood's sample-counts kernel (torchhmc/cues/backends.py):
auto (numba on CPU), numba, torch, torch-compile (the compile-friendly torch form
under torch.compile: its first call compiles, outside the timing). ``--cpu-time``
reports the process's CPU time per call instead of the wall clock (with one thread:
a figure less shaken by other processes on a busy machine).

Usage: python scripts/bench_likelihood.py [--particles 100 1000 ...] [--cameras 3|4]
       [--backend auto|numba|torch|torch-compile] [--no-hidden] [--dual area|samples]
       [--repeats 5] [--along 5 --across 4] [--placement image|world] [--cpu-time]
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import torch

BODYTRACK = (
    Path(__file__).resolve().parents[1]
    / ".."
    / "shared"
    / "data"
    / "multiview"
    / "parsec-bodytrack-sequenceB_1"
)


def _scene(cameras: int, folder: Path) -> tuple:
    from torchhmc.body.model import BodyModel
    from torchhmc.observe.observation import observer_for_sequence

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))  # tests/scenes.py
    from scenes import rendered_scene

    from torchhmc.sequence.loader import open_sequence

    model = BodyModel.load("cones22")
    if cameras == 4:
        seq = open_sequence(BODYTRACK)
        observer = observer_for_sequence({"segmentation": "given"}, seq)
        obs = observer.observe(next(seq.frames()))
        # a standing model at the point nearest all four optical axes, on the floor
        eye = torch.eye(3, dtype=torch.float64)
        rig64 = seq.rig.to(dtype=torch.float64)
        A = sum(eye - torch.outer(d, d) for d in rig64.optical_axes)
        b = sum(
            (eye - torch.outer(d, d)) @ c
            for d, c in zip(rig64.optical_axes, rig64.centres, strict=True)
        )
        centre = torch.linalg.solve(A, b)
        pose = model.neutral.clone()
        pose[0], pose[1] = float(centre[0]), float(centre[1])
        return model, seq.rig, obs, pose
    scene = rendered_scene(folder, "walking", 2.0, 0.12)
    return scene.model, scene.rig, scene.observations[0], scene.poses[0]


def run_one(args: argparse.Namespace, particles: int) -> dict:
    from torchhmc.cues import likelihood as lk

    with tempfile.TemporaryDirectory() as tmp:
        model, rig, obs, pose = _scene(args.cameras, Path(tmp))
    settings = lk.cue_settings(
        {
            "hidden_parts": not args.no_hidden,
            "dual_method": args.dual,
            "pattern_along": args.along,
            "pattern_across": args.across,
            "backend": args.backend,
            "edge": args.edge,
            "placement": args.placement,
        }
    )
    likelihood = lk.Likelihood(model, rig, settings)
    prepared = likelihood.prepare(obs)
    gen = torch.Generator().manual_seed(0)
    poses = pose + 0.05 * torch.randn(particles, model.num_dofs, generator=gen)
    clock = time.process_time if args.cpu_time else time.perf_counter
    with torch.inference_mode():
        likelihood(poses[:8], prepared)  # compiles (numba, torch.compile) outside the figures
        before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        likelihood(poses, prepared)  # warm-up
        times = []
        for _ in range(args.repeats):
            start = clock()
            likelihood(poses, prepared)
            times.append(clock() - start)
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    best = min(times)
    return {
        "particles": particles,
        "cameras": args.cameras,
        "ms_per_eval": round(best * 1e3, 3),
        "evals_per_s": round(particles / best),
        "peak_mb": round(max(peak - before, 0) / 1024, 1),
        "hidden_parts": settings.hidden_parts,
        "dual_method": settings["dual"].method,
        "backend": args.backend,
        "edge": args.edge,
        "placement": settings.placement,
        "clock": "cpu" if args.cpu_time else "wall",
        "points_per_cone": args.along * args.across,
        "skin": obs.skin_enabled,
        "threads": torch.get_num_threads(),
    }


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--particles", type=int, nargs="+", default=[100, 1000, 3000, 10000, 30000])
    parser.add_argument("--cameras", type=int, choices=(3, 4), default=3)
    parser.add_argument("--no-hidden", action="store_true")
    parser.add_argument("--dual", choices=("area", "samples"), default="area")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--along", type=int, default=5, help="sample points along each cone")
    parser.add_argument("--across", type=int, default=4, help="sample points across each cone")
    parser.add_argument(
        "--backend",
        choices=("auto", "numba", "torch", "torch-compile"),
        default="auto",
        help="the likelihood's sample-counts kernel (torchhmc/cues/backends.py)",
    )
    parser.add_argument(
        "--edge", type=float, default=0.0, help="the edge cue's weight (0: the paper's three cues)"
    )
    parser.add_argument(
        "--placement",
        choices=("image", "world"),
        default="image",
        help="the pattern placed from the projected axis (image) or projected point by point",
    )
    parser.add_argument(
        "--cpu-time", action="store_true", help="CPU time per call instead of the wall clock"
    )
    parser.add_argument("--single", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.single:
        print(json.dumps(run_one(args, args.particles[0])), flush=True)
        return
    for n in args.particles:  # a fresh process per setting: a clean peak memory figure
        command = [sys.executable, __file__, "--single", "--particles", str(n)]
        command += [
            "--cameras",
            str(args.cameras),
            "--dual",
            args.dual,
            "--repeats",
            str(args.repeats),
        ]
        command += ["--along", str(args.along), "--across", str(args.across)]
        command += ["--backend", args.backend, "--edge", str(args.edge)]
        command += ["--placement", args.placement]
        command += ["--cpu-time"] * args.cpu_time + ["--no-hidden"] * args.no_hidden
        subprocess.run(command, check=True)


if __name__ == "__main__":
    main()
