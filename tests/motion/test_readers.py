"""read_motion: the suffix picks the reader; the AMC finds its skeleton or says how."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
from mocap_files import BANDAI, CMU, need

from torchhmc.errors import InputError
from torchhmc.motion.readers import read_motion


def test_bvh_with_and_without_a_map() -> None:
    path = need(CMU / "01_01.bvh")
    cmu = read_motion(path, skeleton="cmu_bvh")
    assert cmu.num_frames == 2752 and cmu.fps == 120.0
    # without a map the shipped map that fits its names gives the unit (CMU's, not cm)
    raw = read_motion(path)
    np.testing.assert_allclose(raw.positions, cmu.positions, atol=1e-9)
    centimetres = read_motion(path, scale=0.01)
    np.testing.assert_allclose(centimetres.positions * (0.0254 / 0.45 / 0.01), cmu.positions)
    scaled = read_motion(path, skeleton="cmu_bvh", scale=1.0)
    np.testing.assert_allclose(scaled.positions * (0.0254 / 0.45), cmu.positions, atol=1e-9)
    bandai = read_motion(need(BANDAI / "dataset-1_walk_normal_001.bvh"), skeleton="bandai")
    assert bandai.names[0] == "joint_Root"


def test_amc_finds_its_asf() -> None:
    motion = read_motion(need(CMU / "11_01.amc"))
    assert motion.source.endswith("11_01.amc") and motion.num_frames == 597
    # subject 13's take with subject 01's skeleton, named explicitly
    other = read_motion(need(CMU / "13_30.amc"), skeleton=need(CMU / "01.asf"))
    assert other.num_frames == 2465


def test_amc_without_its_asf(tmp_path: Path) -> None:
    amc = tmp_path / "13_30.amc"
    shutil.copyfile(need(CMU / "11_01.amc"), amc)
    with pytest.raises(InputError) as info:
        read_motion(amc)
    message = str(info.value)
    assert message.startswith(f"{amc}: skeleton: no skeleton given and 13.asf is not beside")
    assert "skeleton=PATH" in message
    with pytest.raises(InputError, match="skeleton: no such file"):
        read_motion(amc, skeleton=tmp_path / "none.asf")


def test_unknown_suffix(tmp_path: Path) -> None:
    path = tmp_path / "take.c3d"
    path.write_bytes(b"")
    with pytest.raises(InputError) as info:
        read_motion(path)
    message = str(info.value)
    assert message.startswith(f"{path}: suffix: unknown motion format '.c3d'")
    assert "['.bvh', '.amc']" in message


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(InputError, match=r"none\.bvh: no such file"):
        read_motion(tmp_path / "none.bvh")
