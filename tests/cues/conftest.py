"""A short rendered sequence, its observations and the model fitted to its ground truth."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import torch

from torchhmc.body.model import BodyModel
from torchhmc.camera.calibration import load_rig
from torchhmc.cues.likelihood import CueSettings, Likelihood, PreparedObservation
from torchhmc.motion.retarget import retarget
from torchhmc.observe.observation import observer_for_sequence
from torchhmc.render.presets import load_preset
from torchhmc.sequence.loader import open_sequence
from torchhmc.synthesis import load_joints, synthesize


@dataclass
class Scene:
    model: BodyModel  # the subject's body fitted to the ground truth
    likelihood: Likelihood
    obs: PreparedObservation
    pose: torch.Tensor  # (D,) the fitted pose at the observed frame
    observations: list  # Observation per frame
    path: Path


@pytest.fixture(scope="session")
def scene(tmp_path_factory: pytest.TempPathFactory) -> Scene:
    base = BodyModel.load("cones22")
    out = tmp_path_factory.mktemp("cues") / "pointing"
    joints, provenance = load_joints("pointing", base.spec, 25.0, 1.0, 0.24, seed=1)
    rig = load_rig("trinocular")
    synthesize(
        joints,
        provenance,
        out,
        rig,
        load_preset("clean"),
        base.spec,
        25.0,
        seed=1,
        video="png",
        fit_fps=0,
        progress=False,
    )
    seq = open_sequence(out)
    observer = observer_for_sequence({"num_samples": 400}, seq)
    observations = [observer.observe(frame) for frame in seq.frames()]
    truth = seq.ground_truth
    assert truth is not None
    fit = retarget(base.spec, truth.joints.astype(np.float64), truth.names)
    model = BodyModel.from_spec(fit.spec)
    likelihood = Likelihood(model, seq.rig, CueSettings())
    frame = 3
    return Scene(
        model,
        likelihood,
        likelihood.prepare(observations[frame]),
        torch.from_numpy(fit.poses[frame]).float(),
        observations,
        out,
    )
