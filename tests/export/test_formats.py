"""Each export format written, then read back by a reader that is not the writer:
the TRC parsed by its specification, the C3D by the `c3d` package (the writer is
ezc3d) and by its header bytes, the BVH by torchhmc's BVH reader (its own forward
kinematics of the hierarchy), the JSON by json."""

from __future__ import annotations

import json
import struct
from pathlib import Path

import numpy as np
import pytest
import torch

from torchhmc.body.model import BodyModel
from torchhmc.body.spec import BodySpec
from torchhmc.export.bvh import write_bvh
from torchhmc.export.c3d import write_c3d
from torchhmc.export.joints_json import write_joints_json
from torchhmc.export.trc import write_trc
from torchhmc.motion.bvh import read_bvh

pytestmark = pytest.mark.filterwarnings("ignore:No analog data")

NAMES = ("pelvis", "thorax", "l_wrist")


@pytest.fixture(scope="module")
def subject() -> BodySpec:
    """cones22 resized as init=ground_truth does: longer shins, wider shoulders."""
    spec = BodyModel.load("cones22").spec
    return spec.resized(
        lengths={"l_shin": 0.47, "r_shin": 0.47, "torso": 0.55},
        origins={"l_upper_arm": (-0.21, 0.01, 0.5), "r_upper_arm": (0.21, 0.01, 0.5)},
    )


def _random_poses(spec: BodySpec, frames: int, seed: int = 0) -> np.ndarray:
    model = BodyModel.from_spec(spec, dtype=torch.float64)
    lower = np.maximum(model.lower.numpy(), -2.5)
    upper = np.minimum(model.upper.numpy(), 2.5)
    return np.random.default_rng(seed).uniform(lower, upper, size=(frames, len(spec.dofs)))


def test_trc_by_its_specification(tmp_path: Path) -> None:
    joints = np.random.default_rng(1).normal(size=(4, 3, 3))
    joints[0, 0] = (0.0, 0.0, 1.0)  # 1 m straight up
    joints[0, 1] = (0.0, 2.0, 0.0)  # 2 m ahead of a person at heading 0 (+y)
    joints[0, 2] = (3.0, 0.0, 0.0)  # 3 m to their right (+x)
    frames = np.arange(10, 14)
    path = write_trc(tmp_path / "j.trc", joints, NAMES, frames, 25.0)
    lines = path.read_text().split("\n")
    assert lines[0].split("\t") == ["PathFileType", "4", "(X/Y/Z)", "j.trc"]
    keys, values = lines[1].split("\t"), lines[2].split("\t")
    header = dict(zip(keys, values, strict=True))
    assert header["Units"] == "mm" and float(header["DataRate"]) == 25.0
    assert float(header["CameraRate"]) == 25.0 and int(header["NumFrames"]) == 4
    assert int(header["NumMarkers"]) == 3 and int(header["OrigDataStartFrame"]) == 11
    # marker names over their X column: Frame#, Time, then every third column
    columns = lines[3].split("\t")
    assert columns[:2] == ["Frame#", "Time"]
    assert [columns[2 + 3 * k] for k in range(3)] == list(NAMES)
    assert lines[4].split("\t")[2:5] == ["X1", "Y1", "Z1"] and lines[5] == ""
    # OpenSim's reader: N + 2 labels once blanks are dropped, rows of exactly 2 + 3N fields
    assert len([c for c in columns if c]) == 3 + 2
    assert all(len(row.split("\t")) == 2 + 9 and "" not in row.split("\t") for row in lines[6:10])
    assert lines[10:] == [""]
    data = np.loadtxt(path, skiprows=6, delimiter="\t")
    assert data.shape == (4, 2 + 9)
    np.testing.assert_array_equal(data[:, 0], frames + 1)  # Frame# counts from 1
    np.testing.assert_allclose(data[:, 1], frames / 25.0)  # seconds from the recording's start
    xyz = data[:, 2:].reshape(4, 3, 3)
    # OpenSim: Y up, X forward, Z right, in millimetres
    np.testing.assert_allclose(xyz[0, 0], (0.0, 1000.0, 0.0))
    np.testing.assert_allclose(xyz[0, 1], (2000.0, 0.0, 0.0))
    np.testing.assert_allclose(xyz[0, 2], (0.0, 0.0, 3000.0))
    np.testing.assert_allclose(xyz[1:], joints[1:, :, [1, 2, 0]] * 1000.0, atol=5e-4)


def test_c3d_read_by_another_library(tmp_path: Path) -> None:
    import c3d

    joints = np.random.default_rng(2).normal(size=(5, 3, 3))
    path = write_c3d(tmp_path / "j.c3d", joints, NAMES, np.arange(7, 12), 50.0)
    with path.open("rb") as handle:
        reader = c3d.Reader(handle)
        assert [str(n).strip() for n in reader.point_labels] == list(NAMES)
        assert reader.point_rate == 50.0
        assert reader.get("POINT:UNITS").string_value.strip() == "mm"
        read = [(number, points) for number, points, _ in reader.read_frames()]
    assert [number for number, _ in read] == [8, 9, 10, 11, 12]  # frame numbers from 1
    points = np.stack([p for _, p in read])  # (T, J, 5): x, y, z, residual, cameras
    np.testing.assert_allclose(points[..., :3], joints * 1000.0, rtol=1e-6, atol=1e-3)
    assert (points[..., 3] >= 0).all()  # a negative residual would mark a point missing
    # the header by the C3D specification: 512-byte blocks of 16-bit words
    header = path.read_bytes()[:512]
    assert header[1] == 0x50
    count, _, first, last = struct.unpack("<4H", header[2:10])
    assert (count, first, last) == (3, 8, 12)


def test_bvh_read_back_gives_the_model_joints(tmp_path: Path, subject: BodySpec) -> None:
    poses = _random_poses(subject, 12)
    layout = write_bvh(tmp_path / "m.bvh", subject, poses, 30.0, subject.point_names)
    motion = read_bvh(tmp_path / "m.bvh", scale=0.01, up="y")
    assert motion.fps == 30.0 and motion.num_frames == 12
    model = BodyModel.from_spec(subject, dtype=torch.float64)
    points = model.forward(torch.from_numpy(poses)).points.numpy()  # (T, P, 3)
    for name, joint in layout.points.items():
        expected = points[:, subject.point_names.index(name)]
        np.testing.assert_allclose(motion.joint(joint), expected, atol=1e-6, err_msg=name)
    # the hierarchy is the subject's: its rest lengths, in centimetres
    rest = read_bvh(tmp_path / "m.bvh", scale=0.01, up="y")
    shin = np.linalg.norm(rest.joint("l_shin_end") - rest.joint("l_shin"), axis=-1)
    np.testing.assert_allclose(shin, 0.47, atol=1e-6)


def test_bvh_channels_carry_the_dofs_blender_can_read(tmp_path: Path, subject: BodySpec) -> None:
    pose = np.asarray(subject.neutral_pose, np.float64)
    pose[subject.dof_index("l_elbow_flex")] = np.radians(90.0)  # about +x: Xrotation 90
    pose[subject.dof_index("r_knee_flex")] = np.radians(30.0)  # about -x: Xrotation -30
    pose[subject.dof_index("root_tx")] = 0.5  # world x: the file's X
    pose[subject.dof_index("root_ty")] = 0.25  # world y (ahead): the file's -Z
    write_bvh(tmp_path / "m.bvh", subject, pose[None], 25.0)
    text = (tmp_path / "m.bvh").read_text().splitlines()
    joints, channels = [], []
    for line in text:
        words = line.split()
        if words and words[0] in ("ROOT", "JOINT"):
            joints.append(words[1])
        if words and words[0] == "CHANNELS":
            channels.append(words[2:])
            assert int(words[1]) == len(words) - 2
    assert joints == list(subject.segment_names)
    for names in channels:  # Blender needs three distinct rotation axes on every joint
        rotations = [c for c in names if c.endswith("rotation")]
        assert sorted(rotations) == ["Xrotation", "Yrotation", "Zrotation"]
    values = [float(v) for v in text[-1].split()]
    by_joint, column = {}, 0
    for joint, names in zip(joints, channels, strict=True):
        by_joint[joint] = dict(zip(names, values[column : column + len(names)], strict=True))
        column += len(names)
    assert by_joint["l_forearm"]["Xrotation"] == pytest.approx(90.0)
    assert by_joint["r_shin"]["Xrotation"] == pytest.approx(-30.0)
    assert by_joint["torso"]["Xposition"] == pytest.approx(50.0)
    assert by_joint["torso"]["Zposition"] == pytest.approx(-25.0)
    assert by_joint["torso"]["Yposition"] == pytest.approx(95.0)  # root_tz, the file's Y (up)
    assert sum(len(v) for v in by_joint.values()) == len(values)


def test_joints_json(tmp_path: Path) -> None:
    joints = np.random.default_rng(3).normal(size=(3, 3, 3))
    poses = np.random.default_rng(4).normal(size=(3, 2))
    write_joints_json(
        tmp_path / "j.json", joints, NAMES, np.array([4, 5, 6]), 20.0, poses, ("a", "b"),
        ("m", "rad"), 0, {"pelvis": "torso"},
    )  # fmt: skip
    record = json.loads((tmp_path / "j.json").read_text())
    assert record["names"] == list(NAMES) and record["units"] == "m" and record["fps"] == 20.0
    assert record["frames"] == [4, 5, 6] and record["time_s"] == [0.2, 0.25, 0.3]
    np.testing.assert_allclose(record["joints"], joints, atol=5e-6)
    np.testing.assert_allclose(record["poses"], poses, atol=5e-7)
    assert record["dof_units"] == ["m", "rad"] and record["bvh_points"] == {"pelvis": "torso"}
