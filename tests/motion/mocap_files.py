"""The shared motion capture recordings (skipped where the shared data folder is absent).

A module of its own, not conftest.py: tests import it by name, and tests/conftest.py
would shadow a second module called conftest."""

from __future__ import annotations

from pathlib import Path

import pytest

MOCAP = Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "mocap"
BANDAI = MOCAP / "bandai-namco"
CMU = MOCAP / "cmu"

#: Frames per Bandai-Namco file, as their 'Frames:' lines say.
BANDAI_FRAMES = {
    "dataset-1_walk_normal_001.bvh": 195,
    "dataset-1_guide_normal_001.bvh": 86,
    "dataset-2_wave-right-hand_normal_001.bvh": 187,
    "dataset-2_raise-up-right-hand_normal_001.bvh": 59,
}

#: CMU takes in ASF/AMC: (amc, asf, frames).
CMU_TAKES = [
    ("01_01.amc", "01.asf", 2751),
    ("11_01.amc", "11.asf", 597),
    ("13_30.amc", "01.asf", 2465),
]


def need(path: Path) -> Path:
    """The shared file, or a skip saying it is absent."""
    if not path.exists():
        pytest.skip(f"shared mocap data absent: {path} (only in the project's workplace)")
    return path
