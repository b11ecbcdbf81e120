from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from torchhmc.body.model import BodyModel
from torchhmc.body.spec import load_body_spec
from torchhmc.errors import BodySpecError
from torchhmc.resources import config_file


def test_shipped_model_has_the_papers_shape(model: BodyModel) -> None:
    spec = model.spec
    assert len(spec.dofs) == 22
    assert len(spec.segments) == 10
    assert [name for name, _ in spec.partitions] == ["torso", "members"]
    assert len(spec.partitions[0][1]) == 6
    assert len(spec.evaluation_joints) == 15
    assert spec.evaluation_joint_names[:3] == ("pelvis", "thorax", "head_top")
    assert {d.unit for d in spec.dofs} == {"m", "rad"}


def test_partition_places_segments(model: BodyModel) -> None:
    spec = model.spec
    assert spec.segments_placed_by(0) == (spec.segment_names.index("torso"),)
    assert spec.segments_placed_by(1) == tuple(range(len(spec.segments)))


def test_partition_sets_switch_the_partitions_and_back(model: BodyModel) -> None:
    spec = model.spec
    assert spec.partition_set_names == ("paper", "limbs", "subtrees")
    limbs = spec.with_partition_set("limbs")
    assert [name for name, _ in limbs.partitions] == ["torso", "legs", "l_arm", "r_arm"]
    # the torso stage places torso and head; the legs stage adds both thighs and shins
    names = limbs.segment_names
    assert {names[i] for i in limbs.segments_placed_by(0)} == {"torso", "head"}
    assert len(limbs.segments_placed_by(1)) == 6
    assert limbs.with_partition_set("paper") == spec
    assert spec.root_dofs == tuple(range(6))
    with pytest.raises(BodySpecError, match="no partition set 'arms'"):
        spec.with_partition_set("arms")


def _write(tmp_path: Path, mutate) -> Path:
    raw = yaml.safe_load(config_file("body", "cones22").read_text())
    mutate(raw)
    path = tmp_path / "body.yaml"
    path.write_text(yaml.safe_dump(raw, sort_keys=False))  # partitions keep their order
    return path


def _segment(raw: dict, name: str) -> dict:
    return next(s for s in raw["segments"] if s["name"] == name)


@pytest.mark.parametrize(
    ("mutate", "field", "words"),
    [
        (lambda r: _segment(r, "torso").update(parent="l_shin"), "parent", "cycle"),
        (
            lambda r: _segment(r, "head").update(parent="tail"),
            "segments[1].parent",
            "unknown parent",
        ),
        (
            lambda r: r["dofs"][8].update(limits_deg=[90, 10]),
            "dofs[8].limits_deg",
            "lower 90.0 > upper 10.0",
        ),
        (
            lambda r: _segment(r, "head").update(rotation=[["neck_tilt", "x"]]),
            "segments[1].rotation[0]",
            "unknown DOF",
        ),
        (lambda r: _segment(r, "head")["cone"].pop("length"), "segments[1].cone.length", "missing"),
        (
            lambda r: _segment(r, "head")["cone"].update(axis="w"),
            "segments[1].cone.axis",
            "expected one of",
        ),
        (
            lambda r: _segment(r, "head")["cone"].update(radius_end=-0.1),
            "cone.radius_end",
            "positive",
        ),
        (lambda r: r["partitions"]["members"].pop(), "partitions", "every DOF exactly once"),
        (lambda r: r["evaluation_joints"].append("nose"), "evaluation_joints[15]", "unknown point"),
        (
            lambda r: r["partition_sets"]["limbs"]["legs"].pop(),
            "partition_sets.limbs",
            "every DOF exactly once",
        ),
        (
            lambda r: (
                r["partition_sets"]["limbs"]["torso"].remove("root_rz"),
                r["partition_sets"]["limbs"]["legs"].append("root_rz"),
            ),
            "partition_sets.limbs.torso",
            "places no segment",
        ),
        (
            lambda r: r["partition_sets"].update(paper={"all": []}),
            "partition_sets.paper",
            "reserved",
        ),
    ],
)
def test_bad_body_files_name_file_and_field(tmp_path: Path, mutate, field: str, words: str) -> None:
    path = _write(tmp_path, mutate)
    with pytest.raises(BodySpecError) as info:
        load_body_spec(path)
    message = str(info.value)
    assert str(path) in message
    assert field in message
    assert words in message


def test_missing_and_invalid_body_files(tmp_path: Path) -> None:
    with pytest.raises(BodySpecError, match="file not found"):
        load_body_spec(tmp_path / "nope.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("dofs: [unclosed")
    with pytest.raises(BodySpecError, match="not valid YAML"):
        load_body_spec(bad)
    binary = tmp_path / "binary.yaml"
    binary.write_bytes(b"dofs: \xff\xfe\x00")  # not UTF-8: one line, not a traceback
    with pytest.raises(BodySpecError, match=r"binary\.yaml: not a text file, expected YAML"):
        load_body_spec(binary)


def test_pose_from_dict_converts_degrees_and_rejects_unknown(model: BodyModel) -> None:
    pose = model.spec.pose_from_dict({"l_elbow_flex": 90.0, "root_tx": 0.5})
    assert pose[model.spec.dof_index("l_elbow_flex")] == pytest.approx(1.5707963)
    assert pose[model.spec.dof_index("root_tx")] == 0.5
    assert pose[model.spec.dof_index("root_tz")] == pytest.approx(0.95)
    with pytest.raises(BodySpecError, match=r"pose\.l_wing"):
        model.spec.pose_from_dict({"l_wing": 1.0})
