"""Frame rate with four HD cameras against three VGA ones (issue 20, item 4).

Usage (from the repository root, after ``make demo`` made the demo's sequence):

    python scripts/bench_hd.py [--data outputs/sequences/default] [--frames 100]
        [--budget 2000] [--scale 3] [--repeats 2] [--work DIR]

Writes, once, an HD copy of the first ``--frames`` frames of ``--data``: every
camera's frames and background plate resized by ``--scale`` (640 x 480 -> 1920 x
1440, more pixels than a 1080 x 1920 camera) with OpenCV, the calibration scaled to
match (``Rig.scaled``), and a fourth camera that is the first one again (the cost
of a fourth view to decode, observe and score), with the same ground truth. Then
alternates ``torchhmc-track`` on the VGA sequence (3 cameras) and on the HD copy (4
cameras), each a fresh process with the default tracker at ``--budget``, overlays
and the diagnostic off, the default ``observe.max_pixels`` (HD observed at 640 x
480). Prints one JSON line per run (the loop's fps from metrics.json) and a
summary: the median VGA fps over the median HD fps (target: <= 1.5).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import statistics
import tempfile
from pathlib import Path

from track_runs import track_loop

ROOT = Path(__file__).resolve().parents[1]


def write_hd_copy(source: Path, out: Path, frames: int, scale: int) -> None:
    """The HD, four-camera copy of ``source``'s first ``frames`` frames into ``out``."""
    import cv2
    import numpy as np
    import torch

    from torchhmc.sequence.loader import open_sequence
    from torchhmc.sequence.writer import SequenceWriter

    seq = open_sequence(source)
    small = seq.rig.scaled(float(scale))

    def four(x: torch.Tensor) -> torch.Tensor:
        return torch.cat([x, x[:1]])

    rig = dataclasses.replace(
        small,
        names=(*small.names, f"{small.names[0]}_again"),
        K=four(small.K),
        dist=four(small.dist),
        R=four(small.R),
        t=four(small.t),
        image_sizes=(*small.image_sizes, small.image_sizes[0]),
    )
    width, height = rig.image_sizes[0]

    def grown(images: np.ndarray) -> np.ndarray:
        big = [
            cv2.resize(image, (width, height), interpolation=cv2.INTER_LINEAR) for image in images
        ]
        return np.stack([*big, big[0]])

    truth = seq.ground_truth
    with SequenceWriter(out, rig, seq.fps, "mp4", overwrite=False) as writer:
        plates = seq.background()
        if plates is not None:
            writer.write_background(grown(plates))
        count = 0
        for frame in seq.frames(0, frames, masks=False):
            writer.write_frame(grown(frame.images))
            count += 1
        kept = None
        if truth is not None:
            kept = dataclasses.replace(
                truth, joints=truth.joints[:count], frames=truth.frames[:count]
            )
        writer.finish(kept, {"hd_copy_of": str(source), "scale": scale})


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--data", type=Path, default=ROOT / "outputs" / "sequences" / "default")
    parser.add_argument("--frames", type=int, default=100)
    parser.add_argument("--budget", type=int, default=2000)
    parser.add_argument("--scale", type=int, default=3)
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--work", type=Path, default=None)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        work = args.work or Path(tmp)
        hd = work / f"hd_x{args.scale}_{args.frames}"
        if not hd.exists():
            write_hd_copy(args.data.resolve(), hd, args.frames, args.scale)
        fps: dict[str, list[float]] = {"vga": [], "hd": []}
        for repeat in range(args.repeats):
            for kind, data in (("vga", args.data.resolve()), ("hd", hd)):
                out = Path(tmp) / f"{kind}{repeat}"
                row = track_loop(data, out, args.frames, f"budget={args.budget}")
                fps[kind].append(row["fps_loop"])
                print(json.dumps({"kind": kind, "repeat": repeat, **row}), flush=True)
        vga, big = statistics.median(fps["vga"]), statistics.median(fps["hd"])
        print(
            json.dumps(
                {
                    "vga_fps": round(vga, 2),
                    "hd_fps": round(big, 2),
                    "slowdown": round(vga / big, 3),
                    "target": 1.5,
                    "load_average": os.getloadavg(),
                }
            )
        )


if __name__ == "__main__":
    main()
