"""IoU of the person segmenter (observe.person_segmenter=pose) against real foreground masks.

On PARSEC bodytrack's real frames (../shared/data/multiview/parsec-bodytrack-sequenceB_1:
one frame per camera, CAM1-4 images, FG1-4 the dataset's own foreground masks) and,
with --sequence, on a rendered sequence's frames against its true masks. Prints one
JSON line per camera and one summary line per data set:

  {"bench": "segmenter", "data": ..., "camera": ..., "mask_iou": ..., "silhouette_iou": ...}

mask_iou: the segmenter's person mask against the reference mask (frame 0; with several
frames, frames_alone_*: each frame segmented alone, frames_masks_*: as one camera's
frames, PoseSegmenter.masks, the unsure ones cropped by the surest). silhouette_iou: the
observer's silhouette, its background learned from the frames outside the segmenter's
masks (torchhmc.observe.clip_background.learn_outside_person; bodytrack's single frame:
the person covers their pixels in every frame, which are filled from around them), with
conf/observe/default.yaml's clean-up. ms: the segmenter's time per image (not quiet
unless said).

Usage: python scripts/bench_segmenter.py [--data DIR] [--sequence SEQ --frames 5]
Needs the segment extra (docs/observe.md).
"""

from __future__ import annotations

import argparse
import datetime
import json
import platform
import sys
import time
from pathlib import Path

import cv2
import numpy as np

from torchhmc.observe.background import SegmentKnobs
from torchhmc.observe.clip_background import learn_outside_person
from torchhmc.observe.observation import check_config
from torchhmc.observe.person_segmenter import PoseSegmenter, missing
from torchhmc.sequence.loader import open_sequence

BODYTRACK = (
    Path(__file__).resolve().parents[2] / "shared/data/multiview/parsec-bodytrack-sequenceB_1"
)


def iou(a: np.ndarray, b: np.ndarray) -> float:
    union = np.logical_or(a, b).sum()
    return float(np.logical_and(a, b).sum() / union) if union else 1.0


def knobs() -> tuple[SegmentKnobs, int]:
    """The shipped defaults' background knobs and person_widen_px."""
    k = check_config({})
    return SegmentKnobs(**{f: k[f] for f in SegmentKnobs.__dataclass_fields__}), k[
        "person_widen_px"
    ]


def bench(name: str, images: np.ndarray, truth: np.ndarray, segmenter: PoseSegmenter) -> None:
    """images (N, C, H, W, 3) uint8 BGR, truth (N, C, H, W) bool; scores frame 0 of each camera
    (the background learned from all N frames)."""
    n, c = images.shape[:2]
    seg_knobs, widen = knobs()
    model = learn_outside_person(images, np.ones((n, c), bool), segmenter, seg_knobs, None, widen)
    silhouettes = model.segment(images[0], np.ones(c, bool))
    masks, sils = [], []
    for cam in range(c):
        begun = time.perf_counter()
        mask = segmenter.mask(images[0, cam])
        ms = 1000.0 * (time.perf_counter() - begun)
        masks.append(iou(mask, truth[0, cam]))
        sils.append(iou(silhouettes[cam], truth[0, cam]))
        row = {"bench": "segmenter", "data": name, "camera": cam, "mask_iou": round(masks[-1], 3)}
        row |= {"silhouette_iou": round(sils[-1], 3), "ms": round(ms, 1)}
        if n > 1:  # every frame: each alone, and as one camera's frames (masks' fallback crop)
            alone = [iou(segmenter.mask(images[i, cam]), truth[i, cam]) for i in range(n)]
            joint = segmenter.masks(images[:, cam])
            together = [iou(joint[i], truth[i, cam]) for i in range(n)]
            row |= {"frames_alone_mean": round(float(np.mean(alone)), 3)}
            row |= {"frames_alone_min": round(min(alone), 3)}
            row |= {"frames_masks_mean": round(float(np.mean(together)), 3)}
            row |= {"frames_masks_min": round(min(together), 3)}
        print(json.dumps(row))
    summary = {"bench": "segmenter", "data": name, "frames_learned": n}
    summary |= {
        "mask_iou_mean": round(float(np.mean(masks)), 3),
        "mask_iou_min": round(min(masks), 3),
    }
    summary |= {"silhouette_iou_mean": round(float(np.mean(sils)), 3)}
    summary |= {"silhouette_iou_min": round(min(sils), 3)}
    summary |= {"date": datetime.date.today().isoformat(), "machine": platform.machine()}
    print(json.dumps(summary))


def bodytrack(folder: Path) -> tuple[np.ndarray, np.ndarray]:
    """(1, 4, 480, 640, 3) images and (1, 4, 480, 640) FG masks of bodytrack's frame 0."""
    images = [cv2.imread(str(folder / f"CAM{c}" / "image0000.bmp")) for c in range(1, 5)]
    masks = [cv2.imread(str(folder / f"FG{c}" / "image0000.bmp"), 0) > 127 for c in range(1, 5)]
    return np.stack(images)[None], np.stack(masks)[None]


def rendered(folder: Path, frames: int) -> tuple[np.ndarray, np.ndarray]:
    """``frames`` frames spread over a rendered sequence, and its true masks."""
    seq = open_sequence(folder)
    picked = sorted({int(i) for i in np.linspace(0, seq.num_frames - 1, frames)})
    got = list(seq.frames_at(picked))
    if any(f.masks is None for f in got):
        sys.exit(f"{folder}: no true masks to score against")
    return np.stack([f.images for f in got]), np.stack([np.asarray(f.masks, bool) for f in got])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=BODYTRACK)
    parser.add_argument("--sequence", type=Path, default=None)
    parser.add_argument("--frames", type=int, default=5)
    args = parser.parse_args()
    why = missing()
    if why is not None:
        sys.exit(f"observe.person_segmenter: {why}")
    segmenter = PoseSegmenter()
    if args.data.is_dir():
        bench("bodytrack", *bodytrack(args.data), segmenter)
    else:
        print(f"no bodytrack folder at {args.data}", file=sys.stderr)
    if args.sequence is not None:
        bench(args.sequence.name, *rendered(args.sequence, args.frames), segmenter)


if __name__ == "__main__":
    main()
