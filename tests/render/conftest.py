"""Fixtures of the render tests: standing people built from the cones22 model, quiet knobs."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from render_poses import joints_of, pose_of

from torchhmc.body.model import BodyModel
from torchhmc.render.presets import RenderKnobs, load_preset


@pytest.fixture(scope="session")
def standing(model: BodyModel) -> np.ndarray:
    """(18, 3) a person standing at the origin facing +y, arms out sideways."""
    return joints_of(model, pose_of(model, l_shoulder_abd=75.0, r_shoulder_abd=75.0))


@pytest.fixture(scope="session")
def quiet() -> RenderKnobs:
    """The clean preset without noise, drift or shadow: images equal plates off the person."""
    return dataclasses.replace(
        load_preset("clean"), noise_sigma=0.0, drift_amplitude=0.0, shadow_strength=0.0
    )
