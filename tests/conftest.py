"""Shared fixtures: the shipped model and rig, and the shared data folder (skipped when absent)."""

from __future__ import annotations

from pathlib import Path

import pytest

from torchhmc.body.model import BodyModel
from torchhmc.camera.calibration import load_rig
from torchhmc.camera.rig import Rig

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
