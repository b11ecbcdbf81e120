"""A short rendered sequence, its observations and the model fitted to its ground truth."""

from __future__ import annotations

from dataclasses import dataclass

import pytest
import torch

from torchhmc.body.model import BodyModel
from torchhmc.cues.likelihood import CueSettings, Likelihood, PreparedObservation
from torchhmc.scenes import rendered_scene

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
