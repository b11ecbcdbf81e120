"""A picture for docs/cues.md: one rendered frame's silhouette with the projected
sample points of a good particle (the fitted truth) and a bad one (moved and
bent), each camera a panel, with each particle's cue costs and log-likelihood.

Usage: python scripts/cue_picture.py OUT.png [--motion walking] [--start 2.0]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import cv2
import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))  # tests/scenes.py
from scenes import rendered_scene

from torchhmc.body.geometry import project_cones
from torchhmc.cues.likelihood import CueSettings, Likelihood
from torchhmc.viz.draw import tile_views, write_png


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("out")
    parser.add_argument("--motion", default="walking")
    parser.add_argument("--start", type=float, default=2.0)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        scene = rendered_scene(Path(tmp), args.motion, args.start, 0.08)
    model, frame, obs = scene.model, scene.frames[0], scene.observations[0]
    likelihood = Likelihood(model, scene.rig, CueSettings())
    prepared = likelihood.prepare(obs)
    good = scene.poses[0]
    bad = good.clone()
    spec = model.spec
    bad[spec.dof_index("root_tx")] += 0.12
    bad[spec.dof_index("root_rz")] += 0.5
    bad[spec.dof_index("l_shoulder_abd")] += 0.9
    bad[spec.dof_index("r_knee_flex")] += 0.8
    poses = torch.stack([good, bad])
    costs = likelihood.costs(poses, prepared)
    values = likelihood(poses, prepared)
    cones = project_cones(model, model.forward(poses), likelihood.rig, likelihood.pattern)
    views = []
    for c in range(scene.rig.num_cameras):
        view = (0.35 * frame.images[c]).astype(np.uint8)
        view[obs.silhouette[c].numpy()] = (
            0.5 * view[obs.silhouette[c].numpy()] + [0, 90, 0]
        ).astype(np.uint8)
        for particle, colour in ((0, (255, 255, 255)), (1, (60, 60, 255))):
            pixels = cones.sample_pixels[particle, c].reshape(-1, 2).numpy()
            seen = cones.visible[particle, c].reshape(-1).numpy()
            for (x, y), vis in zip(pixels, seen, strict=True):
                if vis:
                    cv2.circle(view, (round(float(x)), round(float(y))), 2, colour, -1)
        for row, (name, colour) in enumerate((("good", (255, 255, 255)), ("bad", (60, 60, 255)))):
            parts = " ".join(
                f"{cue} {costs[cue][row]:.2f}" for cue in ("silhouette", "dual", "skin")
            )
            text = f"{name}: {parts} log p {values[row]:.1f}"
            cv2.putText(
                view,
                text,
                (8, 450 + 18 * row),
                cv2.FONT_HERSHEY_SIMPLEX,
                0.45,
                colour,
                1,
                cv2.LINE_AA,
            )
        views.append(view)
    picture = tile_views(views, [f"{n}: silhouette (green)" for n in scene.rig.names])
    print(
        write_png(
            args.out, cv2.resize(picture, None, fx=0.75, fy=0.75, interpolation=cv2.INTER_AREA)
        )
    )


if __name__ == "__main__":
    main()
