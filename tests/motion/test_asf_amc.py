"""ASF/AMC reader: a hand-checked tiny skeleton, the shared CMU takes, the cross-format check."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from mocap_files import CMU, CMU_TAKES, need
from tiny_mocap import AMC, ASF

from torchhmc.errors import InputError, MotionFormatError
from torchhmc.motion.asf_amc import read_amc, read_asf
from torchhmc.motion.bvh import read_bvh
from torchhmc.motion.skeleton_map import MAPPED_JOINTS, load_skeleton_map, map_joints

UNIT = 0.0254 / 0.45  # metres per CMU unit


def _line(text: str, start: str) -> int:
    """1-based number of the first line of text that starts (after indent) with start."""
    return next(n for n, line in enumerate(text.splitlines(), 1) if line.strip().startswith(start))


def _write(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def test_tiny_skeleton_by_hand(tmp_path: Path) -> None:
    skeleton = read_asf(_write(tmp_path, "tiny.asf", ASF))
    assert skeleton.names == ("root", "arm", "hand")
    assert skeleton.parents == (-1, 0, 1)
    assert skeleton.dofs == (("tx", "ty", "tz", "rx", "ry", "rz"), ("rx",), ("rz", "l"))
    assert skeleton.metres_per_unit == pytest.approx(UNIT)
    motion = read_amc(_write(tmp_path, "tiny.amc", AMC), skeleton, up="z", fps=60)
    assert motion.fps == 60.0 and motion.num_frames == 3
    units = motion.positions / UNIT
    np.testing.assert_allclose(units[0], [[0, 0, 0], [2, 0, 0], [3, 0, 0]], atol=1e-12)
    # frame 2: arm's rx = 90 about its local x, which its axis (z 90) puts on the
    # world's +y: Ry(90) carries (2, 0, 0) to (0, 0, -2); hand (length 1 + l 0.5) follows.
    np.testing.assert_allclose(units[1], [[1, 2, 3], [1, 2, 1], [1, 2, -0.5]], atol=1e-12)
    # frame 3: the root turns 90 about z, then hand turns 90 about z on its own
    np.testing.assert_allclose(units[2], [[0, 0, 0], [0, 2, 0], [-1, 2, 0]], atol=1e-12)


def test_y_up_is_turned_to_z_up(tmp_path: Path) -> None:
    asf = _write(tmp_path, "tiny.asf", ASF)
    motion = read_amc(_write(tmp_path, "tiny.amc", AMC), asf)  # up="y" by default
    # (x, y, z) -> (x, -z, y)
    np.testing.assert_allclose(motion.positions[1, 2] / UNIT, [1, 0.5, 2], atol=1e-12)


@pytest.mark.parametrize(("amc", "asf", "frames"), CMU_TAKES)
def test_cmu_takes(amc: str, asf: str, frames: int, check_body) -> None:
    motion = read_amc(need(CMU / amc), need(CMU / asf))
    assert motion.num_frames == frames
    assert motion.fps == 120.0
    assert len(motion.names) == 31 and motion.names[0] == "root"
    check_body(motion, upright=("head", "ltibia"))
    check_body(motion, upright=("head", "rtibia"))


def test_cmu_units() -> None:
    skeleton = read_asf(need(CMU / "01.asf"))
    assert skeleton.metres_per_unit == pytest.approx(0.0254 / 0.45)
    assert skeleton.radians_per_angle == pytest.approx(np.pi / 180)
    femur = skeleton.lengths[skeleton.index("lfemur")] * skeleton.metres_per_unit
    assert femur == pytest.approx(0.404, abs=1e-3)


def test_cross_format_one_take_two_files() -> None:
    """01_01.bvh against 01.asf + 01_01.amc: the same take, the BVH one frame longer at the start.

    Measured: legs and pelvis agree to 0.005 mm (the BVH prints 5 decimals).
    The BVH conversion has no bone for the ASF's "thorax" (2.065 units,
    116.55 mm): everything above it (neck, head, arms) sits lower by that bone,
    which turns with the chest. Adding the ASF's thorax bone vector to the
    BVH's upper body brings those points to 0.005 mm as well; unshifted they
    are 116.55 mm apart in every frame.
    """
    bvh = read_bvh(need(CMU / "01_01.bvh"), scale=UNIT)
    amc = read_amc(need(CMU / "01_01.amc"), need(CMU / "01.asf"))
    assert bvh.num_frames == amc.num_frames + 1
    from_bvh = map_joints(bvh, load_skeleton_map("cmu_bvh"))[1:]
    from_amc = map_joints(amc, load_skeleton_map("cmu_asf"))
    legs = [
        n in {"pelvis", "l_hip", "l_knee", "l_ankle", "r_hip", "r_knee", "r_ankle"}
        for n in MAPPED_JOINTS
    ]
    upper = np.logical_not(legs)
    gap = np.linalg.norm(from_amc - from_bvh, axis=-1)  # (T, 18) metres
    assert gap[:, legs].max() < 1e-5
    thorax_bone = amc.joint("thorax") - amc.joint("upperback")
    np.testing.assert_allclose(gap[:, upper], 2.06488 * UNIT, atol=1e-5)
    shifted = from_bvh.copy()
    shifted[:, upper] += thorax_bone[:, None]
    assert np.linalg.norm(from_amc - shifted, axis=-1).max() < 1e-5
    # without dropping the BVH's first frame they would not agree
    unaligned = map_joints(bvh, load_skeleton_map("cmu_bvh"))[:-1]
    assert np.linalg.norm(from_amc - unaligned, axis=-1)[:, legs].max() > 0.01


# Bad files: each names the file and the line or section.


def test_asf_without_bonedata(tmp_path: Path) -> None:
    text = ASF[: ASF.index(":bonedata")] + ASF[ASF.index(":hierarchy") :]
    path = _write(tmp_path, "bad.asf", text)
    with pytest.raises(MotionFormatError, match=f"^{path}: :bonedata: missing"):
        read_asf(path)


def test_asf_hierarchy_naming_an_unknown_bone(tmp_path: Path) -> None:
    text = ASF.replace("arm hand\n", "arm hand finger\n")
    path = _write(tmp_path, "bad.asf", text)
    line = _line(text, "arm hand finger")
    with pytest.raises(MotionFormatError, match=f"^{path}: line {line}: bone 'finger' is not in"):
        read_asf(path)


def test_asf_bone_without_direction(tmp_path: Path) -> None:
    text = ASF.replace("     direction 1 0 0\n     length 1", "     length 1")
    path = _write(tmp_path, "bad.asf", text)
    line = _line(text, "name hand")  # the bone is named by the line of its name
    with pytest.raises(MotionFormatError, match=f"^{path}: line {line}: bone 'hand' has no direc"):
        read_asf(path)


@pytest.mark.parametrize(
    ("old", "new", "expected"),
    [
        ("arm 90", "arm 90 4", "line 9: bone arm: 2 values, expected 1"),
        ("arm 90", "arm ninety", "line 9: bone arm: found 'ninety', expected numbers"),
        ("arm 90", "leg 90", "line 9: bone 'leg' is not in the skeleton"),
        ("arm 90\n", "", "line 7: bone 'arm' is missing from this frame"),
        ("\n3\n", "\n4\n", "line 11: frame number 4, expected 3"),
    ],
)
def test_malformed_amc_frames(tmp_path: Path, old: str, new: str, expected: str) -> None:
    asf = _write(tmp_path, "tiny.asf", ASF)
    path = _write(tmp_path, "bad.amc", AMC.replace(old, new, 1))
    with pytest.raises(MotionFormatError) as info:
        read_amc(path, asf)
    assert str(info.value).startswith(f"{path}: {expected}")


def test_truncated_amc(tmp_path: Path) -> None:
    asf = _write(tmp_path, "tiny.asf", ASF)
    path = _write(tmp_path, "bad.amc", AMC[: AMC.rindex("hand 90 0")])
    with pytest.raises(MotionFormatError, match=f"^{path}: line 11: bone 'hand' is missing"):
        read_amc(path, asf)


def test_bad_amc_options(tmp_path: Path) -> None:
    asf = _write(tmp_path, "tiny.asf", ASF)
    path = _write(tmp_path, "tiny.amc", AMC)
    with pytest.raises(InputError, match="fps: 0"):
        read_amc(path, asf, fps=0)
    with pytest.raises(InputError, match="up: unknown up axis"):
        read_amc(path, asf, up="w")
