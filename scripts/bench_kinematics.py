"""Time forward kinematics and projection for R runs × N particles.

Prints one JSON line per setting:
  fk_ms         poses (R, N, 22) -> frames and named points
  project_ms    the 15 evaluation joints into every camera (the fast path)
  cones_ms      every cone's K sample points into every camera, with hidden part removal
Usage: python scripts/bench_kinematics.py [--runs 30] [--particles 100 500 1000 2000]
       [--device cpu] [--repeats 5] [--along 5 --across 4]
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from collections.abc import Callable

import torch

from torchhmc.body.geometry import project_cones, stratified_pattern
from torchhmc.body.model import BodyModel
from torchhmc.camera.calibration import load_rig


def best_ms(fn: Callable[[], object], repeats: int, device: torch.device) -> float:
    """The fastest of ``repeats`` timed calls, after one warm-up call, in milliseconds."""
    fn()
    times = []
    for _ in range(repeats):
        if device.type == "cuda":
            torch.cuda.synchronize()
        start = time.perf_counter()
        fn()
        if device.type == "cuda":
            torch.cuda.synchronize()
        times.append(1e3 * (time.perf_counter() - start))
    return min(times)


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--runs", type=int, default=30)
    parser.add_argument("--particles", type=int, nargs="+", default=[100, 500, 1000, 2000])
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--along", type=int, default=5)
    parser.add_argument("--across", type=int, default=4)
    args = parser.parse_args()
    device = torch.device(args.device)
    model = BodyModel.load("cones22", device=device)
    rig = load_rig("trinocular").to(device)
    pattern = stratified_pattern(args.along, args.across, device=device)
    gen = torch.Generator(device=device).manual_seed(0)
    for n in args.particles:
        poses = model.neutral + 0.2 * torch.randn(
            args.runs, n, model.num_dofs, generator=gen, device=device
        )
        with torch.inference_mode():
            kin = model.forward(poses)
            fk = best_ms(lambda p=poses: model.forward(p), args.repeats, device)
            joints = model.joints(poses)
            proj = best_ms(lambda j=joints: rig.project(j), args.repeats, device)
            cones = best_ms(
                lambda k=kin: project_cones(model, k, rig, pattern), args.repeats, device
            )
        record = {
            "runs": args.runs,
            "particles": n,
            "poses": args.runs * n,
            "cameras": rig.num_cameras,
            "samples_per_segment": pattern.shape[0],
            "fk_ms": round(fk, 3),
            "project_ms": round(proj, 3),
            "fk_project_ms": round(fk + proj, 3),
            "cones_ms": round(cones, 3),
            "device": str(device),
            "threads": torch.get_num_threads(),
            "torch": torch.__version__,
            "machine": platform.processor() or platform.machine(),
        }
        print(json.dumps(record), flush=True)


if __name__ == "__main__":
    main()
