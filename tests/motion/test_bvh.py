"""BVH reader: hand-checked tiny files, the shared Bandai-Namco and CMU files, bad files."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from mocap_files import BANDAI, BANDAI_FRAMES, CMU, need

from torchhmc.errors import InputError, MotionFormatError
from torchhmc.motion.bvh import read_bvh

CMU_SCALE = 0.0254 / 0.45  # metres per CMU unit (1/0.45 inch)


def _write(tmp_path: Path, text: str, name: str = "tiny.bvh") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


# A 2-joint chain: a root with position and rotation channels, a 1-unit bone along
# x to "tip", and an End Site 1 unit further along y in tip's frame.
CHAIN = """HIERARCHY
ROOT base
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT tip
  {
    OFFSET 1 0 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 0 1 0
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.04
0 0 0 0 0 0 0 0 0
10 20 30 90 0 0 0 90 0
"""


def test_chain_rotated_about_z_gives_the_hand_computed_positions(tmp_path: Path) -> None:
    motion = read_bvh(_write(tmp_path, CHAIN), scale=1.0, up="z")
    assert motion.names == ("base", "tip", "tip_end")
    assert motion.parents == (-1, 0, 1)
    assert motion.fps == 25.0
    assert motion.positions.shape == (2, 3, 3)
    np.testing.assert_allclose(motion.positions[0], [[0, 0, 0], [1, 0, 0], [1, 1, 0]], atol=1e-12)
    # frame 2: root at (10, 20, 30) turned 90 deg about z, so tip's offset (1, 0, 0)
    # points along +y; tip turns 90 deg more about x, which carries (0, 1, 0) to
    # (0, 0, 1) in tip's frame, and the root's z turn leaves that on +z.
    np.testing.assert_allclose(
        motion.positions[1], [[10, 20, 30], [10, 21, 30], [10, 21, 31]], atol=1e-12
    )


def test_y_up_files_are_turned_into_z_up_metres(tmp_path: Path) -> None:
    motion = read_bvh(_write(tmp_path, CHAIN), scale=0.01, up="y")
    # (x, y, z) -> (x, -z, y), in metres
    np.testing.assert_allclose(motion.positions[1, 2], [0.10, -0.31, 0.21], atol=1e-12)


def test_rotation_channels_compose_in_the_listed_order(tmp_path: Path) -> None:
    def end(order: str) -> np.ndarray:
        text = f"""HIERARCHY
ROOT a
{{
  OFFSET 0 0 0
  CHANNELS 2 {order}
  End Site
  {{
    OFFSET 0 1 0
  }}
}}
MOTION
Frames: 1
Frame Time: 0.01
90 90
"""
        return read_bvh(_write(tmp_path, text), scale=1.0, up="z").positions[0, 1]

    # Rz(90) @ Rx(90) @ (0, 1, 0): x first carries it to (0, 0, 1), which z leaves.
    np.testing.assert_allclose(end("Zrotation Xrotation"), [0, 0, 1], atol=1e-12)
    # Rx(90) @ Rz(90) @ (0, 1, 0): z first carries it to (-1, 0, 0), which x leaves.
    np.testing.assert_allclose(end("Xrotation Zrotation"), [-1, 0, 0], atol=1e-12)


def test_position_channels_replace_the_offset(tmp_path: Path) -> None:
    text = """HIERARCHY
ROOT a
{
  OFFSET 100 100 100
  CHANNELS 3 Xposition Yposition Zposition
  JOINT b
  {
    OFFSET 5 6 7
    CHANNELS 1 Xposition
  }
}
MOTION
Frames: 1
Frame Time: 0.01
1 2 3 2
"""
    motion = read_bvh(_write(tmp_path, text), scale=1.0, up="z")
    # the root sits at its channels; b's x comes from its channel, y and z from its OFFSET
    np.testing.assert_allclose(motion.positions[0], [[1, 2, 3], [3, 8, 10]], atol=1e-12)


def test_several_end_sites_get_distinct_names(tmp_path: Path) -> None:
    text = """HIERARCHY
ROOT a
{
  OFFSET 0 0 0
  CHANNELS 1 Xrotation
  End Site
  {
    OFFSET 1 0 0
  }
  End Site
  {
    OFFSET 0 1 0
  }
}
MOTION
Frames: 1
Frame Time: 0.01
0
"""
    assert read_bvh(_write(tmp_path, text), scale=1.0).names == ("a", "a_end", "a_end2")


@pytest.mark.parametrize("name", sorted(BANDAI_FRAMES))
def test_bandai_files(name: str, check_body) -> None:
    motion = read_bvh(need(BANDAI / name), scale=0.01, up="y")
    assert motion.num_frames == BANDAI_FRAMES[name]
    assert motion.fps == 30.0
    assert len(motion.names) == 27 and motion.names[:2] == ("joint_Root", "Hips")
    # joint_Root stays on the floor and Hips' position channels carry the walk.
    check_body(motion, moving_links=("Hips",), upright=("Head", "Foot_L"))
    check_body(motion, moving_links=("Hips",), upright=("Head", "Foot_R"))
    # centimetres read as metres: hips about 0.9 m above the floor, head about 1.4 m
    assert 0.8 < np.median(motion.joint("Hips")[:, 2]) < 1.0
    assert 1.3 < np.median(motion.joint("Head")[:, 2]) < 1.5
    assert abs(motion.joint("joint_Root")).max() < 1e-9


def test_cmu_bvh(check_body) -> None:
    motion = read_bvh(need(CMU / "01_01.bvh"), scale=CMU_SCALE, up="y")
    assert motion.num_frames == 2752
    assert motion.fps == 120.0
    assert len(motion.names) == 38
    assert {"Head_end", "LFingers_end", "LThumb_end", "RightToeBase_end"} <= set(motion.names)
    check_body(motion, upright=("Head_end", "LeftFoot"))
    check_body(motion, upright=("Head_end", "RightFoot"))
    # the thigh of subject 01 is 7.1578 units in the ASF: 0.404 m
    thigh = np.linalg.norm(motion.joint("LeftLeg") - motion.joint("LeftUpLeg"), axis=-1)
    np.testing.assert_allclose(thigh, 7.1578 * CMU_SCALE, atol=2e-5)


# Bad files: each names the file and the line.


def _error(tmp_path: Path, text: str) -> str:
    path = _write(tmp_path, text, "bad.bvh")
    with pytest.raises(MotionFormatError) as info:
        read_bvh(path)
    message = str(info.value)
    assert message.startswith(str(path) + ": line ")
    return message


def test_truncated_in_the_hierarchy(tmp_path: Path) -> None:
    cut = CHAIN[: CHAIN.index("End Site")]
    message = _error(tmp_path, cut)
    # the last line of the file, where a reader stops
    assert f"line {len(cut.splitlines())}: the HIERARCHY ends early" in message


def test_truncated_in_the_motion(tmp_path: Path) -> None:
    cut = CHAIN[: CHAIN.rindex(" 90 0 0 0 90 0")]  # the last frame line cut after 3 values
    message = _error(tmp_path, cut)
    assert "line 20: 3 values, expected 9" in message


def test_missing_frames(tmp_path: Path) -> None:
    message = _error(tmp_path, CHAIN.replace("Frames: 2", "Frames: 5"))
    assert "ends after 2 of the 5 frames" in message


def test_unknown_channel(tmp_path: Path) -> None:
    message = _error(
        tmp_path, CHAIN.replace("Zrotation Xrotation Yrotation\n    End", "Zrot X Y\n")
    )
    assert "line 9: unknown channel 'Zrot' on joint 'tip'" in message


def test_not_a_number(tmp_path: Path) -> None:
    message = _error(tmp_path, CHAIN.replace("10 20 30", "10 abc 30"))
    assert "line 20: found 'abc', expected a number" in message


def test_bad_frame_time(tmp_path: Path) -> None:
    message = _error(tmp_path, CHAIN.replace("0.04", "0"))
    assert "line 18: found '0', expected a positive frame time" in message


def test_bad_options(tmp_path: Path) -> None:
    path = _write(tmp_path, CHAIN)
    with pytest.raises(InputError, match="up: unknown up axis 'x'"):
        read_bvh(path, up="x")
    with pytest.raises(InputError, match="scale: -1"):
        read_bvh(path, scale=-1)
