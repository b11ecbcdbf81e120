"""Time Observer.observe on 3 cameras of 640x480, and compare the two background models.

Prints one JSON line per setting:
  {"bench": "observe", ...}  ms per frame: segmentation, skin, samples and the
                             whole observe() (median and best of --repeats),
                             for each background model and for given masks
  {"bench": "iou", ...}      with --compare: IoU of each model with the true
                             silhouette on generated scenes (tests/observe/
                             observe_scenes.py), per condition, mean and min
Usage: python scripts/bench_observe.py [--repeats 50] [--compare] [--seeds 12]
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "observe"))
from observe_scenes import iou, make_scene

from torchhmc.observe.background import BackgroundModel, SegmentKnobs
from torchhmc.observe.observation import Observer, observer_from_config
from torchhmc.observe.skin import SkinDetector
from torchhmc.sequence.loader import Frame

CONDITIONS = {
    "noise 3": {},
    "noise 6": {"noise": 6.0},
    "gain 1.1": {"gain": 1.1},
    "gain 0.9": {"gain": 0.9},
    "shadow 0.3": {"shadow_strength": 0.3},
}


def times_ms(fn: Callable[[], object], repeats: int) -> tuple[float, float]:
    """Median and fastest of ``repeats`` timed calls after two warm-up calls, milliseconds."""
    fn()
    fn()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(1e3 * (time.perf_counter() - start))
    return float(np.median(times)), float(np.min(times))


def bench_speed(repeats: int) -> None:
    scenes = [make_scene(seed) for seed in (0, 1, 2)]
    plates = np.stack([s.plate for s in scenes])
    images = np.stack([s.image for s in scenes])
    truth = np.stack([s.foreground for s in scenes])
    present = np.ones(3, bool)
    frame = Frame(0, images, present, truth, None)
    host = {"threads_cv2": cv2.getNumThreads(), "threads_torch": torch.get_num_threads()}
    host["machine"] = platform.processor() or platform.machine()
    for model in ("statistical", "mog2"):
        background = BackgroundModel.from_plates(plates, SegmentKnobs(model=model))
        masks = background.segment(images, present)
        skin = SkinDetector()
        observer = observer_from_config({"model": model}, plates, colour=True)
        seg = times_ms(lambda bg=background: bg.segment(images, present), repeats)
        blobs = times_ms(lambda s=skin, m=masks: s.detect(images, present, m), repeats)
        whole = times_ms(lambda o=observer: o.observe(frame), repeats)
        record = {"bench": "observe", "segmentation": model, "cameras": 3, "size": [640, 480]}
        record |= {"segment_ms": round(seg[0], 3), "skin_ms": round(blobs[0], 3)}
        record |= {"observe_ms": round(whole[0], 3), "observe_best_ms": round(whole[1], 3)}
        print(json.dumps(record | host))
    given = Observer(segmentation="given", colour=True)
    whole = times_ms(lambda: given.observe(frame), repeats)
    record = {"bench": "observe", "segmentation": "given", "cameras": 3, "size": [640, 480]}
    record |= {"observe_ms": round(whole[0], 3), "observe_best_ms": round(whole[1], 3)}
    print(json.dumps(record | host))


def bench_iou(seeds: int) -> None:
    for condition, kwargs in CONDITIONS.items():
        scenes = [make_scene(seed, **kwargs) for seed in range(seeds)]
        for model in ("statistical", "mog2"):
            scores, shadow = [], []
            for s in scenes:
                background = BackgroundModel.from_plates(s.plate[None], SegmentKnobs(model=model))
                mask = background.segment(s.image[None], np.array([True]))[0]
                scores.append(iou(mask, s.foreground))
                shadow.append(float(mask[s.shadow].mean()))
            record = {"bench": "iou", "condition": condition, "model": model, "scenes": seeds}
            record |= {"iou_mean": round(float(np.mean(scores)), 4)}
            record |= {"iou_min": round(float(np.min(scores)), 4)}
            record |= {"shadow_as_foreground_max": round(max(shadow), 4)}
            print(json.dumps(record))


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--repeats", type=int, default=50)
    parser.add_argument("--compare", action="store_true", help="also the IoU comparison")
    parser.add_argument("--seeds", type=int, default=12, help="scenes per condition")
    args = parser.parse_args()
    bench_speed(args.repeats)
    if args.compare:
        bench_iou(args.seeds)


if __name__ == "__main__":
    main()
