"""Joint maps inferred from names and hierarchy: one small file per layout, written here.

Each file places its joints on the points of a known body-model motion (the
built-in walk), so the right answer is known: the inferred map must pick the
joints that sit on the model's points, and the mapped points must be those
points. Every joint carries position channels (as Bandai-Namco's files do), so
any motion is written exactly with zero rotations.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from mocap_files import BANDAI, CMU, need

from torchhmc.body.spec import load_body_spec
from torchhmc.errors import InputError
from torchhmc.motion.asf_amc import read_amc
from torchhmc.motion.builtin import builtin_motion
from torchhmc.motion.bvh import read_bvh
from torchhmc.motion.layout import infer_skeleton_map, infer_units, joint_words
from torchhmc.motion.readers import read_motion
from torchhmc.motion.retarget import retarget
from torchhmc.motion.skeleton_map import (
    MAPPED_JOINTS,
    auto_skeleton_map,
    load_skeleton_map,
    map_joints,
)
from torchhmc.resources import config_file

Points = dict[str, np.ndarray]  # anatomical point -> (T, 3) metres, z up
Where = Callable[[Points], np.ndarray]


def _walk(frames: int = 6) -> Points:
    spec = load_body_spec(config_file("body", "cones22"))
    motion = builtin_motion(spec, "walking", seconds=(frames - 1) / 25.0, fps=25.0, seed=1)
    points = {n: motion.positions[:, k] for k, n in enumerate(motion.names)}
    up = np.array([0.0, 0.0, 1.0])
    # points a file has and the model lacks, fixed to the model's
    points["root"] = points["pelvis"] + 0.08 * up
    points["spine"] = 0.5 * (points["pelvis"] + points["thorax"])
    points["chest"] = points["thorax"] - 0.05 * up  # where the clavicles start
    for side in "lr":
        points[f"{side}_toe"] = points[f"{side}_ankle"] + np.array([0.1, 0.0, -0.06])
    # on the line from the neck's base to the head's top (the model's head axis)
    axis = points["head_top"] - points["thorax"]
    points["head_joint"] = points["thorax"] + 0.25 * axis
    return points


def _at(name: str) -> Where:
    return lambda p: p[name]


# (joint name, parent name or None, where it is); None: an End Site on the parent.
Layout = list[tuple[str | None, str | None, Where | None]]


def _limbs(fmt: Callable[[str, str], str], parts: dict[str, str], pelvis: str, chest: str):
    """Leg and arm chains of both sides: parts maps our point -> the file's word."""
    out: Layout = []
    for side, word in (("l", "Left"), ("r", "Right")):
        n = {k: fmt(word, v) for k, v in parts.items()}
        if "hipjoint" in parts:
            out.append((n["hipjoint"], pelvis, _at("root")))
            out.append((n["hip"], n["hipjoint"], _at(f"{side}_hip")))
        else:
            out.append((n["hip"], pelvis, _at(f"{side}_hip")))
        out += [
            (n["knee"], n["hip"], _at(f"{side}_knee")),
            (n["ankle"], n["knee"], _at(f"{side}_ankle")),
            (n["toe"], n["ankle"], _at(f"{side}_toe")),
            (None, n["toe"], None),
            (n["clavicle"], chest, _at("chest")),
            (n["shoulder"], n["clavicle"], _at(f"{side}_shoulder")),
            (n["elbow"], n["shoulder"], _at(f"{side}_elbow")),
            (n["wrist"], n["elbow"], _at(f"{side}_wrist")),
            (None, n["wrist"], None),
        ]
    return out


def _cmu_layout() -> Layout:
    """CMU's other common BVH conversion: LHipJoint, LeftHip, LeftKnee, ... metres."""
    parts = {
        "hipjoint": "{s}HipJoint",
        "hip": "{w}Hip",
        "knee": "{w}Knee",
        "ankle": "{w}Ankle",
        "toe": "{w}Toe",
        "clavicle": "{w}Collar",
        "shoulder": "{w}Shoulder",
        "elbow": "{w}Elbow",
        "wrist": "{w}Wrist",
    }
    layout: Layout = [
        ("Hips", None, _at("root")),
        ("lowerback", "Hips", _at("root")),
        ("Chest", "lowerback", _at("spine")),
        ("lowerneck", "Chest", _at("thorax")),
        ("Neck", "lowerneck", _at("head_joint")),
        ("Head", "Neck", _at("head")),
        ("HeadTop", "Head", _at("head_top")),
        (None, "HeadTop", None),
    ]
    return layout + _limbs(lambda w, v: v.format(w=w, s=w[0]), parts, pelvis="Hips", chest="Chest")


def _mixamo_layout() -> Layout:
    """Mixamo: mixamorig:LeftUpLeg, ..., LeftShoulder is the clavicle; centimetres."""
    parts = {
        "hip": "UpLeg",
        "knee": "Leg",
        "ankle": "Foot",
        "toe": "ToeBase",
        "clavicle": "Shoulder",
        "shoulder": "Arm",
        "elbow": "ForeArm",
        "wrist": "Hand",
    }
    m = "mixamorig:"
    layout: Layout = [
        (m + "Hips", None, _at("root")),
        (m + "Spine", m + "Hips", _at("root")),
        (m + "Spine1", m + "Spine", _at("spine")),
        (m + "Spine2", m + "Spine1", _at("chest")),
        (m + "Neck", m + "Spine2", _at("thorax")),
        (m + "Head", m + "Neck", _at("head")),
        (m + "HeadTop_End", m + "Head", _at("head_top")),
        (None, m + "HeadTop_End", None),
    ]
    return layout + _limbs(lambda w, v: m + w + v, parts, m + "Hips", m + "Spine2")


def _bandai_layout() -> Layout:
    """Bandai-Namco: UpperLeg_L, ...; the head's End Site sits on it (no length); cm."""
    parts = {
        "hip": "UpperLeg",
        "knee": "LowerLeg",
        "ankle": "Foot",
        "toe": "Toes",
        "clavicle": "Shoulder",
        "shoulder": "UpperArm",
        "elbow": "LowerArm",
        "wrist": "Hand",
    }
    layout: Layout = [
        ("joint_Root", None, lambda p: p["root"] * np.array([1.0, 1.0, 0.0])),
        ("Hips", "joint_Root", _at("root")),
        ("Spine", "Hips", _at("spine")),
        ("Chest", "Spine", _at("chest")),
        ("Neck", "Chest", _at("thorax")),
        ("Head", "Neck", _at("head_joint")),
        (None, "Head", None),
    ]
    return layout + _limbs(lambda w, v: f"{v}_{w[0]}", parts, "Hips", "Chest")


def _daz_layout() -> Layout:
    """The 'Daz-friendly' CMU conversion: lThigh, lShin, lShldr, lForeArm; inches."""
    parts = {
        "hipjoint": "{s}Buttock",
        "hip": "{s}Thigh",
        "knee": "{s}Shin",
        "ankle": "{s}Foot",
        "toe": "{s}Toe",
        "clavicle": "{s}Collar",
        "shoulder": "{s}Shldr",
        "elbow": "{s}ForeArm",
        "wrist": "{s}Hand",
    }
    layout: Layout = [
        ("hip", None, _at("root")),
        ("abdomen", "hip", _at("spine")),
        ("chest", "abdomen", _at("chest")),
        ("neck", "chest", _at("thorax")),
        ("head", "neck", _at("head")),
        ("headEnd", "head", _at("head_top")),
        (None, "headEnd", None),
    ]
    return layout + _limbs(
        lambda w, v: v.format(s=w[0].lower()), parts, pelvis="hip", chest="chest"
    )


def _positions(layout: Layout, points: Points) -> dict[str, np.ndarray]:
    return {name: where(points) for name, _, where in layout if name is not None}


def write_bvh(path: Path, layout: Layout, points: Points, unit: float) -> Path:
    """A y-up BVH in ``unit`` metres per file unit, position channels on every joint."""
    world = _positions(layout, points)
    frames = len(points["pelvis"])

    def file_axes(v: np.ndarray) -> np.ndarray:  # z-up world metres -> y-up file units
        return np.stack([v[..., 0], v[..., 2], -v[..., 1]], axis=-1) / unit

    children: dict[str | None, list[tuple[str | None, Where | None]]] = {}
    for name, parent, where in layout:
        children.setdefault(parent, []).append((name, where))
    lines, columns = ["HIERARCHY"], []

    def emit(name: str, parent: str | None, depth: int) -> None:
        pad = "  " * depth
        rel = world[name] - (world[parent] if parent else 0.0)
        lines.append(f"{pad}{'ROOT' if parent is None else 'JOINT'} {name}")
        lines.append(pad + "{")
        lines.append(pad + "  OFFSET " + " ".join(f"{v:.6f}" for v in file_axes(rel[0])))
        lines.append(
            pad + "  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation"
        )
        columns.append(np.concatenate([file_axes(rel), np.zeros((frames, 3))], axis=-1))
        for child, where in children.get(name, []):
            if child is None:  # an End Site: fixed offset from frame 0 (zero rotations)
                end = file_axes(where(points)[0] - world[name][0]) if where else np.zeros(3)
                offset = " ".join(f"{v:.6f}" for v in end)
                lines.extend(
                    [pad + "  End Site", pad + "  {", f"{pad}    OFFSET {offset}", pad + "  }"]
                )
            else:
                emit(child, name, depth + 1)
        lines.append(pad + "}")

    emit(children[None][0][0], None, 0)
    table = np.concatenate(columns, axis=-1)
    lines += ["MOTION", f"Frames: {frames}", "Frame Time: 0.04"]
    lines += [" ".join(f"{v:.6f}" for v in row) for row in table]
    path.write_text("\n".join(lines) + "\n")
    return path


# layout, unit, the joints the map must pick (the rest of the 18 are checked by position)
LAYOUTS = {
    "cmu": (
        _cmu_layout,
        1.0,
        {"l_hip": "LeftHip", "l_knee": "LeftKnee", "l_ankle": "LeftAnkle",
         "l_shoulder": "LeftShoulder", "l_elbow": "LeftElbow", "l_wrist": "LeftWrist",
         "thorax": "lowerneck", "head": "Head", "head_top": "HeadTop"},
    ),
    "mixamo": (
        _mixamo_layout,
        0.01,
        {"l_hip": "mixamorig:LeftUpLeg", "r_knee": "mixamorig:RightLeg",
         "l_shoulder": "mixamorig:LeftArm", "r_wrist": "mixamorig:RightHand",
         "thorax": "mixamorig:Neck", "head_top": "mixamorig:HeadTop_End"},
    ),
    "bandai": (
        _bandai_layout,
        0.01,
        {"l_hip": "UpperLeg_L", "r_knee": "LowerLeg_R", "l_ankle": "Foot_L",
         "l_shoulder": "UpperArm_L", "r_elbow": "LowerArm_R", "thorax": "Neck"},
    ),
    "daz": (
        _daz_layout,
        0.0254,
        {"l_hip": "lThigh", "l_knee": "lShin", "r_ankle": "rFoot", "l_shoulder": "lShldr",
         "r_elbow": "rForeArm", "l_wrist": "lHand", "thorax": "neck", "head_top": "headEnd"},
    ),
}  # fmt: skip


@pytest.mark.parametrize("name", sorted(LAYOUTS))
def test_each_layout_maps_onto_the_known_points(
    tmp_path: Path, name: str, caplog: pytest.LogCaptureFixture
) -> None:
    layout, unit, expected = LAYOUTS[name]
    points = _walk()
    path = write_bvh(tmp_path / f"{name}.bvh", layout(), points, unit)
    with caplog.at_level(logging.INFO, logger="torchhmc"):
        motion = read_motion(path)  # no map, no scale: both inferred
        joint_map = auto_skeleton_map(motion)
    if name == "bandai":  # its names are the shipped map's, which overrides
        assert joint_map["family"] == "bandai" and "(shipped)" in caplog.text
        joint_map = infer_skeleton_map(motion)
    else:
        assert joint_map["family"] == "inferred"
        assert "joint map inferred" in caplog.text and "no unit in the file" in caplog.text
    for ours, theirs in expected.items():
        assert joint_map["joints"][ours] == theirs, ours
    mapped = map_joints(motion, joint_map)
    # unit and up axis right: every point where the model has it (the head's top
    # and middle of Bandai's lengthless head are estimates along the neck; the
    # seeded subject's hands are not exactly 8 cm past its wrists)
    tolerance = {"l_hand": 0.003, "r_hand": 0.003}
    if name == "bandai":
        tolerance |= {"head_top": 0.02, "head": 0.02}
    for k, point in enumerate(MAPPED_JOINTS):
        error = np.abs(mapped[:, k] - points[point]).max()
        assert error < tolerance.get(point, 1e-5), (point, error)


@pytest.mark.slow  # 4 s of L-BFGS; the fast tests check the mapped points to 1e-5 m
def test_retargeting_an_inferred_file_gives_the_known_joints(tmp_path: Path) -> None:
    points = _walk(frames=2)
    path = write_bvh(tmp_path / "take.bvh", _cmu_layout(), points, 1.0)
    motion = read_motion(path)
    mapped = map_joints(motion, auto_skeleton_map(motion))
    spec = load_body_spec(config_file("body", "cones22"))
    result = retarget(spec, mapped, MAPPED_JOINTS, iterations=100)
    truth = np.stack([points[n] for n in MAPPED_JOINTS], axis=1)
    error = np.linalg.norm(result.fitted - truth, axis=-1).mean()
    assert error < 0.005


def test_units_and_up_axis_are_inferred(tmp_path: Path) -> None:
    points = _walk(frames=3)
    for unit in (1.0, 0.01, 0.001, 0.0254, 0.0254 / 0.45):
        raw = read_bvh(write_bvh(tmp_path / "u.bvh", _cmu_layout(), points, unit), 1.0, "z")
        scale, up, note = infer_units(raw)
        assert scale == unit and up == "y", note
    # a z-up file: the same points without the turn to y up
    raw = read_bvh(write_bvh(tmp_path / "u.bvh", _cmu_layout(), points, 0.01), 1.0, "z")
    z_up = type(raw)(
        raw.positions[..., [0, 2, 1]] * [1, -1, 1], raw.names, raw.parents, raw.fps, raw.source
    )
    assert infer_units(z_up)[1] == "z"


def test_shipped_maps_override_inference(tmp_path: Path) -> None:
    """A file whose names fit a shipped map gets it, with its scale (CMU units)."""
    parts = {
        "hipjoint": "{s}HipJoint",
        "hip": "{w}UpLeg",
        "knee": "{w}Leg",
        "ankle": "{w}Foot",
        "toe": "{w}ToeBase",
        "clavicle": "{w}Shoulder",
        "shoulder": "{w}Arm",
        "elbow": "{w}ForeArm",
        "wrist": "{w}Hand",
    }
    layout: Layout = [
        ("Hips", None, _at("root")),
        ("LowerBack", "Hips", _at("root")),
        ("Spine", "LowerBack", _at("spine")),
        ("Spine1", "Spine", _at("chest")),
        ("Neck", "Spine1", _at("chest")),
        ("Neck1", "Neck", _at("thorax")),
        ("Head", "Neck1", _at("head")),
        (None, "Head", _at("head_top")),
        *_limbs(lambda w, v: v.format(w=w, s=w[0]), parts, "Hips", "Spine1"),
    ]
    points = _walk(frames=3)
    path = write_bvh(tmp_path / "cmu.bvh", layout, points, 0.0254 / 0.45)
    motion = read_motion(path)
    joint_map = auto_skeleton_map(motion)
    assert joint_map["family"] == "cmu_bvh"
    np.testing.assert_allclose(motion.joint("LeftLeg"), points["l_knee"], atol=1e-5)
    inferred = infer_skeleton_map(motion)["joints"]
    assert inferred["thorax"] == "Neck1"  # Neck sits on Spine1, at the arms' branching
    for point in ("l_hip", "l_knee", "l_ankle", "l_shoulder", "l_elbow", "l_wrist", "head"):
        assert inferred[point] == joint_map["joints"][point]


def test_joint_words() -> None:
    assert joint_words("mixamorig:LeftForeArm") == ("l", "forearm")
    assert joint_words("UpperLeg_L") == ("l", "upperleg")
    assert joint_words("RHipJoint") == ("r", "hipjoint")
    assert joint_words("lfemur") == ("l", "femur")
    assert joint_words("lowerneck") == (None, "lowerneck")
    assert joint_words("rShin") == ("r", "shin")
    assert joint_words("Right_Knee") == ("r", "knee")
    assert joint_words("Head") == (None, "head")


def test_not_a_human_skeleton(tmp_path: Path) -> None:
    points = _walk(frames=2)
    layout = [(n, p, w) for n, p, w in _mixamo_layout() if n is None or "Right" not in n]
    layout = [(n, p, w) for n, p, w in layout if p is None or "Right" not in p]
    motion = read_motion(write_bvh(tmp_path / "half.bvh", layout, points, 0.01), scale=0.01)
    with pytest.raises(InputError) as info:
        auto_skeleton_map(motion)
    message = str(info.value)
    assert message.startswith(f"{tmp_path / 'half.bvh'}: skeleton_map: cannot infer a joint map")
    assert "no right knee" in message and "skeleton_map=PATH" in message
    assert "\n" not in message


# The shared recordings: the inference picks the hand-made maps' joints.
@pytest.mark.parametrize(
    ("family", "path", "asf"),
    [
        ("cmu_bvh", CMU / "01_01.bvh", None),
        ("bandai", BANDAI / "dataset-2_wave-right-hand_normal_001.bvh", None),
        ("cmu_asf", CMU / "11_01.amc", CMU / "11.asf"),
    ],
)
def test_inference_agrees_with_the_shipped_maps(family: str, path: Path, asf: Path | None) -> None:
    motion = read_motion(need(path)) if asf is None else read_amc(need(path), need(asf))
    shipped = load_skeleton_map(family)
    inferred = infer_skeleton_map(motion)
    hands = ("l_hand", "r_hand")  # ours: 8 cm past the wrist; CMU's maps: half a forearm
    extrapolated = ("head", "head_top") if family == "bandai" else ()
    for point in MAPPED_JOINTS:
        if point not in hands + extrapolated:
            assert inferred["joints"][point] == shipped["joints"][point], point
    a, b = map_joints(motion, inferred), map_joints(motion, shipped)
    distance = np.linalg.norm(a - b, axis=-1)
    assert distance.max() < 0.025


# ASF bones as (name, parent, start point, end point): an AMC bone's position is its end.
ASF_BONES = [
    ("lowerback", "root", "root", "spine"),
    ("upperback", "lowerback", "spine", "chest"),
    ("thorax", "upperback", "chest", "chest_top"),
    ("lowerneck", "thorax", "chest_top", "thorax"),
    ("upperneck", "lowerneck", "thorax", "head"),
    ("head", "upperneck", "head", "head_top"),
] + [
    bone
    for s in "lr"
    for bone in (
        (f"{s}hipjoint", "root", "root", f"{s}_hip"),
        (f"{s}femur", f"{s}hipjoint", f"{s}_hip", f"{s}_knee"),
        (f"{s}tibia", f"{s}femur", f"{s}_knee", f"{s}_ankle"),
        (f"{s}foot", f"{s}tibia", f"{s}_ankle", f"{s}_toe"),
        (f"{s}clavicle", "thorax", "chest_top", f"{s}_shoulder"),
        (f"{s}humerus", f"{s}clavicle", f"{s}_shoulder", f"{s}_elbow"),
        (f"{s}radius", f"{s}humerus", f"{s}_elbow", f"{s}_wrist"),
        (f"{s}wrist", f"{s}radius", f"{s}_wrist", f"{s}_hand"),
    )
]


def test_asf_amc_layout(tmp_path: Path) -> None:
    """A CMU-style ASF (rest pose from the walk's first frame) and an AMC moving its root."""
    points = {k: v[:1] for k, v in _walk(frames=2).items()}
    points["chest_top"] = points["chest"] + np.array([0.0, 0.0, 0.02])
    unit = 0.0254 / 0.45

    def file_axes(v: np.ndarray) -> np.ndarray:
        return np.array([v[0], v[2], -v[1]]) / unit

    bonedata = []
    for k, (name, _, start, end) in enumerate(ASF_BONES, start=1):
        vector = file_axes(points[end][0] - points[start][0])
        length = float(np.linalg.norm(vector))
        direction = " ".join(f"{v:.9f}" for v in vector / length)
        bonedata.append(
            f"  begin\n    id {k}\n    name {name}\n    direction {direction}\n"
            f"    length {length:.9f}\n    axis 0 0 0 XYZ\n  end"
        )
    kids: dict[str, list[str]] = {}
    for name, parent, _, _ in ASF_BONES:
        kids.setdefault(parent, []).append(name)
    root = " ".join(f"{v:.9f}" for v in file_axes(points["root"][0]))
    asf = (
        ":version 1.10\n:name walker\n:units\n  mass 1.0\n  length 0.45\n  angle deg\n"
        f":root\n  order TX TY TZ RX RY RZ\n  axis XYZ\n  position {root}\n"
        "  orientation 0 0 0\n:bonedata\n" + "\n".join(bonedata) + "\n:hierarchy\n  begin\n"
        + "\n".join(f"    {p} {' '.join(c)}" for p, c in kids.items())
        + "\n  end\n"
    )  # fmt: skip
    shifts = np.array([[0.0, 0.0, 0.0], [0.3, -0.1, 0.02]])  # metres, z up
    frames = [f"{k}\nroot {' '.join(f'{v:.9f}' for v in file_axes(s))} 0 0 0" for k, s in
              enumerate(shifts, start=1)]  # fmt: skip
    (tmp_path / "07.asf").write_text(asf)
    (tmp_path / "07_01.amc").write_text(":FULLY-SPECIFIED\n:DEGREES\n" + "\n".join(frames) + "\n")
    motion = read_motion(tmp_path / "07_01.amc")
    joint_map = auto_skeleton_map(motion)
    assert joint_map["family"] == "cmu_asf"  # the shipped map overrides
    inferred = infer_skeleton_map(motion)
    for point in MAPPED_JOINTS:
        if point not in ("l_hand", "r_hand"):  # the shipped map: the wrist bone's end
            assert inferred["joints"][point] == joint_map["joints"][point], point
    assert inferred["joints"]["l_knee"] == "lfemur" and inferred["joints"]["thorax"] == "lowerneck"
    mapped = map_joints(motion, inferred)
    for k, point in enumerate(MAPPED_JOINTS):
        expected = points[point][0] + shifts
        tolerance = 0.003 if point.endswith("_hand") else 1e-6
        assert np.abs(mapped[:, k] - expected).max() < tolerance, point


def test_synthesis_reads_a_layout_no_shipped_map_fits(tmp_path: Path) -> None:
    """torchhmc-synth's loader: the CMU conversion that had no joint map now loads."""
    from torchhmc.synth.synthesis import load_joints

    points = _walk(frames=6)
    path = write_bvh(tmp_path / "cmu.bvh", _cmu_layout(), points, 1.0)
    spec = load_body_spec(config_file("body", "cones22"))
    joints, provenance = load_joints(str(path), spec, 25.0, 0.0, None, seed=0)
    assert provenance["skeleton_map"] == "inferred"
    truth = np.stack([points[n] for n in MAPPED_JOINTS], axis=1)
    assert joints.shape == truth.shape
    np.testing.assert_allclose(joints, truth, atol=0.003)
