"""Rendered test scenes: a short synthetic sequence, its observations and the body
model fitted to its ground truth, in one call (for tests, benchmarks, pictures)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from torchhmc.body.model import BodyModel
from torchhmc.camera.rig import Rig
from torchhmc.motion.retarget import retarget
from torchhmc.observe.observation import Observation, observer_for_sequence
from torchhmc.sequence.loader import Frame
from torchhmc.synth.clips import ClipRequest, render_clip


@dataclass(frozen=True)
class RenderedScene:
    """model: the subject's body fitted to the ground truth; poses: (T, D) its
    fitted poses, radians and metres; rig; frames and observations per frame."""

    model: BodyModel
    poses: torch.Tensor
    rig: Rig
    frames: list[Frame]
    observations: list[Observation]
    path: Path


def rendered_scene(
    folder: Path,
    motion: str = "walking",
    start_s: float = 2.0,
    seconds: float = 0.12,
    preset: str = "clean",
    seed: int = 0,
    observe: dict | None = None,
) -> RenderedScene:
    """Render ``seconds`` of ``motion`` (a built-in name or a file) from ``start_s``
    into the default rig under ``folder`` (once: torchhmc.synth.clips.render_clip),
    observe every frame with the ``observe`` knobs (conf/observe), and fit the body
    model to the truth."""
    base = BodyModel.load("cones22")
    out = Path(folder) / f"{Path(motion).stem}-{preset}-{seed}"
    # where the motion is, uncentred, lossless, no stored fit: the scene the tests were written on
    request = ClipRequest(
        motion,
        start=start_s,
        seconds=seconds,
        preset=preset,
        seed=seed,
        centre=False,
        video="png",
        fit_fps=0.0,
    )
    seq = render_clip(request, out, base.spec)
    observer = observer_for_sequence(observe or {}, seq)
    frames = list(seq.frames())
    observations = [observer.observe(frame) for frame in frames]
    truth = seq.ground_truth
    assert truth is not None  # synthesize always writes it
    fit = retarget(base.spec, truth.joints.astype(np.float64), truth.names)
    model = BodyModel.from_spec(fit.spec)
    return RenderedScene(
        model, torch.from_numpy(fit.poses).float(), seq.rig, frames, observations, out
    )
