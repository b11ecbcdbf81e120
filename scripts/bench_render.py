"""Time the synthetic renderer: render_frame over a 3-camera 640x480 rig, per preset.

Prints one JSON line per preset:
  scene_s               make_scene (room ray cast, maps, noise bank), seconds
  ms_per_frame          render_frame for all cameras, mean over the frames of one pass
  ms_per_camera_frame   the same divided by the number of cameras
Each of ``--repeats`` passes renders ``--frames`` frames of a moving person
(cones22 poses swinging arms and legs about the neutral pose); the best pass counts.
Usage: python scripts/bench_render.py [--presets clean hard] [--frames 50] [--repeats 5]
"""

from __future__ import annotations

import argparse
import json
import platform
import time

import numpy as np
import torch

from torchhmc.body.model import BodyModel
from torchhmc.camera.calibration import load_rig
from torchhmc.render.person import JOINTS, make_person
from torchhmc.render.presets import load_preset
from torchhmc.render.renderer import render_frame
from torchhmc.render.scene import make_scene


def swinging_joints(frames: int) -> np.ndarray:
    """(T, 18, 3) joints, metres: the cones22 model walking on the spot and turning."""
    model = BodyModel.load("cones22")
    spec = model.spec
    phase = torch.linspace(0.0, 2.0 * np.pi, frames)
    poses = model.neutral.repeat(frames, 1)
    # Arms and legs swing in opposition; elbows stay bent forward (their limit is >= 0).
    swing = {"l_shoulder_flex": 0.6, "r_shoulder_flex": -0.6, "l_hip_flex": -0.4, "r_hip_flex": 0.4}
    for name, amplitude in swing.items():
        poses[:, spec.dof_index(name)] = amplitude * torch.sin(phase)
    for name in ("l_elbow_flex", "r_elbow_flex"):
        poses[:, spec.dof_index(name)] = 0.3 + 0.3 * torch.sin(phase) ** 2
    poses[:, spec.dof_index("root_rz")] = 0.5 * phase
    points = model.forward(poses).points.double().numpy()
    return points[:, [spec.point_names.index(j) for j in JOINTS]]


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--presets", nargs="+", default=["clean", "hard"])
    parser.add_argument("--frames", type=int, default=50)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--rig", default="trinocular")
    args = parser.parse_args()
    rig = load_rig(args.rig)
    joints = swinging_joints(args.frames)
    for name in args.presets:
        knobs = load_preset(name)
        start = time.perf_counter()
        scene = make_scene(rig, knobs, seed=0)
        scene_s = time.perf_counter() - start
        person = make_person(0, knobs)
        rng = np.random.default_rng(0)
        render_frame(joints[0], person, rig, scene, 0, rng)  # warm-up
        passes = []
        for _ in range(args.repeats):
            start = time.perf_counter()
            for k, frame in enumerate(joints):
                render_frame(frame, person, rig, scene, k, rng)
            passes.append(1e3 * (time.perf_counter() - start) / len(joints))
        best = min(passes)
        print(
            json.dumps(
                {
                    "preset": name,
                    "cameras": rig.num_cameras,
                    "image_size": list(rig.image_sizes[0]),
                    "frames": args.frames,
                    "scene_s": round(scene_s, 3),
                    "ms_per_frame": round(best, 2),
                    "ms_per_camera_frame": round(best / rig.num_cameras, 2),
                    "machine": platform.machine(),
                    "threads": torch.get_num_threads(),
                }
            )
        )


if __name__ == "__main__":
    main()
