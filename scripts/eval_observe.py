"""Observation quality against the renderer's ground truth: silhouette IoU and
skin-blob recall / precision (head and hands), per preset.

A skin blob of the truth is a connected component of the ground-truth skin
mask of at least --min-area pixels; it is found when a detected blob's centre
lies within --radius pixels of it. A detected blob is right when its centre
lies within --radius pixels of the ground-truth skin mask.

Usage: python scripts/eval_observe.py [--motion walking] [--seconds 4] [--preset clean hard]
       [--out /tmp/torchhmc-eval-observe] [--skeleton ASF]
Prints one JSON line per preset.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import cv2
import numpy as np

from torchhmc.body.model import BodyModel
from torchhmc.camera.calibration import load_rig
from torchhmc.observe.observation import observer_for_sequence
from torchhmc.render.presets import load_preset
from torchhmc.sequence.loader import open_sequence
from torchhmc.synth.synthesis import centre_on_floor_area, load_joints, synthesize


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--motion", default="walking")
    parser.add_argument("--skeleton", default=None)
    parser.add_argument("--seconds", type=float, default=4.0)
    parser.add_argument("--preset", nargs="+", default=["clean", "hard"])
    parser.add_argument("--out", default="/tmp/torchhmc-eval-observe")
    parser.add_argument("--radius", type=float, default=6.0)
    parser.add_argument("--min-area", type=int, default=30)
    args = parser.parse_args()
    spec = BodyModel.load("cones22").spec
    joints, provenance = load_joints(args.motion, spec, 25.0, 0.0, args.seconds, 0, args.skeleton)
    joints = centre_on_floor_area(joints)
    for preset in args.preset:
        out = Path(args.out) / preset
        synthesize(
            joints,
            provenance,
            out,
            load_rig("trinocular"),
            load_preset(preset),
            spec,
            25.0,
            0,
            fit_fps=0,
            progress=False,
            overwrite=True,  # replaces only a sequence torchhmc made there
        )
        seq = open_sequence(out)
        observer = observer_for_sequence({}, seq)
        ious, found, truths, right, detected = [], 0, 0, 0, 0
        for frame in seq.frames():
            obs = observer.observe(frame)
            assert frame.masks is not None and frame.skin is not None
            sil = obs.silhouette.numpy()
            for c in range(seq.rig.num_cameras):
                union = (sil[c] | frame.masks[c]).sum()
                ious.append((sil[c] & frame.masks[c]).sum() / max(union, 1))
                skin = frame.skin[c].astype(np.uint8)
                count, labels, stats, _ = cv2.connectedComponentsWithStats(skin)
                near = cv2.distanceTransform(1 - skin, cv2.DIST_L2, 3)  # distance to the true skin
                centres = obs.blob_centres[c][obs.blob_valid[c]].numpy()
                for label in range(1, count):
                    if stats[label, cv2.CC_STAT_AREA] < args.min_area:
                        continue
                    truths += 1
                    component = (labels == label).astype(np.uint8)
                    dist = cv2.distanceTransform(1 - component, cv2.DIST_L2, 3)
                    xy = np.clip(
                        np.round(centres).astype(int), 0, [skin.shape[1] - 1, skin.shape[0] - 1]
                    )
                    found += bool(len(xy) and (dist[xy[:, 1], xy[:, 0]] <= args.radius).any())
                for x, y in np.clip(
                    np.round(centres).astype(int), 0, [skin.shape[1] - 1, skin.shape[0] - 1]
                ):
                    detected += 1
                    right += bool(near[y, x] <= args.radius)
        print(
            json.dumps(
                {
                    "preset": preset,
                    "motion": args.motion,
                    "frames": seq.num_frames,
                    "cameras": seq.rig.num_cameras,
                    "silhouette_iou_mean": round(float(np.mean(ious)), 4),
                    "silhouette_iou_min": round(float(np.min(ious)), 4),
                    "skin_recall": round(found / max(truths, 1), 4),
                    "skin_precision": round(right / max(detected, 1), 4),
                    "skin_blobs_true": truths,
                    "skin_blobs_detected": detected,
                }
            ),
            flush=True,
        )


if __name__ == "__main__":
    main()
