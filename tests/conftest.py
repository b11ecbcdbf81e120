"""Shared fixtures: the shipped model and rig, and the shared data folder (skipped when absent)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import pytest
import torch

from torchhmc.body.model import BodyModel
from torchhmc.camera.calibration import load_rig
from torchhmc.camera.rig import Rig
from torchhmc.cues.likelihood import CueSettings, Likelihood, PreparedObservation
from torchhmc.scenes import rendered_scene

SHARED_DATA = Path(__file__).resolve().parents[1] / ".." / "shared" / "data"
BODYTRACK = SHARED_DATA / "multiview" / "parsec-bodytrack-sequenceB_1"


@pytest.fixture(scope="session")
def model() -> BodyModel:
    return BodyModel.load("cones22")


@pytest.fixture(scope="session")
def rig() -> Rig:
    return load_rig("trinocular")


@pytest.fixture(scope="session")
def bodytrack() -> Path:
    if not BODYTRACK.is_dir():
        pytest.skip(f"shared data folder absent: {BODYTRACK} (only in the project's workplace)")
    return BODYTRACK


# A short rendered "pointing" sequence, its observations and the model fitted to its
# ground truth (the cues' and the search diagnostic's tests).
FRAME = 3


@dataclass
class Scene:
    model: BodyModel  # the subject's body fitted to the ground truth
    likelihood: Likelihood
    obs: PreparedObservation  # frame FRAME
    pose: torch.Tensor  # (D,) the fitted pose at frame FRAME
    observations: list  # Observation per frame


@pytest.fixture(scope="session")
def scene(tmp_path_factory: pytest.TempPathFactory) -> Scene:
    rendered = rendered_scene(
        tmp_path_factory.mktemp("cues"), "pointing", 1.0, 0.24, seed=1, observe={"num_samples": 400}
    )
    likelihood = Likelihood(rendered.model, rendered.rig, CueSettings())
    obs = likelihood.prepare(rendered.observations[FRAME])
    return Scene(rendered.model, likelihood, obs, rendered.poses[FRAME], rendered.observations)
