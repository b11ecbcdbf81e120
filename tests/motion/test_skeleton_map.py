"""Joint maps: the shipped three cover the body model's points and work on their files."""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pytest
import yaml
from mocap_files import BANDAI, BANDAI_FRAMES, CMU, need

from torchhmc.errors import InputError
from torchhmc.motion.asf_amc import read_amc
from torchhmc.motion.bvh import read_bvh
from torchhmc.motion.skeleton_map import (
    EVALUATION_JOINTS,
    MAPPED_JOINTS,
    SKIN_POINTS,
    load_skeleton_map,
    map_joints,
)
from torchhmc.motion.types import Motion
from torchhmc.resources import config_file

FAMILIES = ("cmu_bvh", "cmu_asf", "bandai")


def test_names_match_the_body_model() -> None:
    body = yaml.safe_load(config_file("body", "cones22").read_text())
    assert list(EVALUATION_JOINTS) == body["evaluation_joints"]
    assert list(SKIN_POINTS) == body["skin_points"]
    assert len(MAPPED_JOINTS) == 18


@pytest.mark.parametrize("family", FAMILIES)
def test_shipped_maps_cover_every_point(family: str) -> None:
    joint_map = load_skeleton_map(family)
    assert joint_map["family"] == family
    assert set(joint_map["joints"]) == set(MAPPED_JOINTS)
    assert joint_map["up"] == "y"
    assert joint_map["source"].endswith(f"joint_map/{family}.yaml")


def _shared_motions() -> list[tuple[str, str, str | None]]:
    """(family, motion file, asf file or None) for every shared file."""
    cases: list[tuple[str, str, str | None]] = [
        ("bandai", str(BANDAI / name), None) for name in sorted(BANDAI_FRAMES)
    ]
    cases.append(("cmu_bvh", str(CMU / "01_01.bvh"), None))
    cases += [
        ("cmu_asf", str(CMU / amc), str(CMU / asf))
        for amc, asf in [("01_01.amc", "01.asf"), ("11_01.amc", "11.asf"), ("13_30.amc", "01.asf")]
    ]
    return cases


@pytest.mark.parametrize(("family", "path", "asf"), _shared_motions())
def test_maps_on_their_files(family: str, path: str, asf: str | None) -> None:
    joint_map = load_skeleton_map(family)
    if asf is None:
        motion = read_bvh(need(Path(path)), scale=joint_map["scale"], up=joint_map["up"])
    else:
        motion = read_amc(need(Path(path)), need(Path(asf)), up=joint_map["up"])
    points = map_joints(motion, joint_map, MAPPED_JOINTS)
    assert points.shape == (motion.num_frames, 18, 3) and np.isfinite(points).all()
    at = {name: points[:, k] for k, name in enumerate(MAPPED_JOINTS)}
    # upright: head top over the thorax over the pelvis over the knees over the ankles
    chain = ["head_top", "head", "thorax", "pelvis"]
    for upper, lower in itertools.pairwise(chain):
        assert np.median(at[upper][:, 2] - at[lower][:, 2]) > 0.05, (upper, lower)
    for side in "lr":
        assert np.median(at["pelvis"][:, 2] - at[f"{side}_knee"][:, 2]) > 0.2
        assert np.median(at[f"{side}_knee"][:, 2] - at[f"{side}_ankle"][:, 2]) > 0.2
    # "l_" is the subject's left: with z up and the person facing f, the left is
    # up x f; the feet (toes ahead of the ankles) say where the person faces.
    toes = {"bandai": "Toes_L", "cmu_bvh": "LeftToeBase_end", "cmu_asf": "ltoes"}[family]
    # The median over frames: a walking foot points down at toe-off.
    facing = (motion.joint(toes) - at["l_ankle"])[:, :2]
    across = ((at["l_hip"] - at["r_hip"]) + (at["l_shoulder"] - at["r_shoulder"]))[:, :2]
    left = np.stack([-facing[:, 1], facing[:, 0]], axis=-1)  # (0, 0, 1) x facing
    norms = np.linalg.norm(left, axis=-1) * np.linalg.norm(across, axis=-1)
    assert np.median(np.sum(left * across, axis=-1) / norms) > 0.5
    # the body model's hand is 8 cm past the wrist; the maps give 8 to 10 cm
    hand = np.linalg.norm(at["l_hand"] - at["l_wrist"], axis=-1)
    assert 0.07 < np.median(hand) < 0.11


def _motion() -> Motion:
    positions = np.arange(2 * 3 * 3, dtype=np.float64).reshape(2, 3, 3)
    return Motion(positions, ("A", "B", "C"), (-1, 0, 1), 30.0, "take.bvh")


def test_names_means_and_weights() -> None:
    motion = _motion()
    joints = {"one": "B", "mean": ["A", "C"], "weighted": {"C": 2.0, "B": -1.0}}
    out = map_joints(motion, joints, ["one", "mean", "weighted"])
    p = motion.positions
    np.testing.assert_allclose(out[:, 0], p[:, 1])
    np.testing.assert_allclose(out[:, 1], (p[:, 0] + p[:, 2]) / 2)
    np.testing.assert_allclose(out[:, 2], 2 * p[:, 2] - p[:, 1])


def _map_file(tmp_path: Path, joints: dict) -> Path:
    path = tmp_path / "mine.yaml"
    path.write_text(yaml.safe_dump({"family": "mine", "up": "y", "joints": joints}))
    return path


def test_a_joint_the_motion_lacks(tmp_path: Path) -> None:
    path = _map_file(tmp_path, {"l_wrist": ["B", "LeftHand"]})
    joint_map = load_skeleton_map(path)
    with pytest.raises(InputError) as info:
        map_joints(_motion(), joint_map, ["l_wrist"])
    message = str(info.value)
    assert message.startswith(f"{path}: joints.l_wrist: joint 'LeftHand' is not in take.bvh")
    assert "which has ['A', 'B', 'C']" in message


def test_a_point_the_map_lacks(tmp_path: Path) -> None:
    joint_map = load_skeleton_map(_map_file(tmp_path, {"pelvis": "A"}))
    with pytest.raises(InputError, match=r"joints\.l_knee: not in the map, which gives"):
        map_joints(_motion(), joint_map, ["pelvis", "l_knee"])


def test_shipped_map_on_the_wrong_family() -> None:
    with pytest.raises(InputError, match=r"cmu_asf\.yaml: joints\.pelvis: joint 'lhipjoint'"):
        map_joints(_motion(), load_skeleton_map("cmu_asf"))


@pytest.mark.parametrize(
    ("entry", "expected"),
    [
        ({"A": 0.5, "B": 0.6}, "joints.p: weights sum to 1.1, expected 1"),
        ({"A": "x"}, "joints.p.A: 'x', expected a finite number weight"),
        (3, "joints.p: 3, expected a joint name"),
        ([], "joints.p: [], expected a joint name"),
    ],
)
def test_bad_entries(tmp_path: Path, entry: object, expected: str) -> None:
    path = _map_file(tmp_path, {"p": entry})
    with pytest.raises(InputError) as info:
        load_skeleton_map(path)
    assert str(info.value).startswith(f"{path}: {expected}")


def test_unknown_map_name() -> None:
    with pytest.raises(InputError, match=r"no_such: joint_map: .*shipped: .*'bandai'"):
        load_skeleton_map("no_such")
