"""torchhmc-export on run folders made by hand: an older one (no frame rate, no
body in estimates.npz), a current one, and bad input (one line, exit 2)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from torchhmc.apps.export import main
from torchhmc.body.model import BodyModel
from torchhmc.body.spec import BodySpec
from torchhmc.export.run_folder import EXPORT_FILES, body_arrays
from torchhmc.motion.bvh import read_bvh

pytestmark = pytest.mark.filterwarnings("ignore:No analog data")


def _subject() -> BodySpec:
    return BodyModel.load("cones22").spec.resized(
        lengths={"l_thigh": 0.47, "r_thigh": 0.47, "head": 0.23},
        origins={"l_thigh": (-0.1, 0.02, 0.0), "r_thigh": (0.1, 0.02, 0.0)},
    )


def _run_folder(path: Path, current: bool) -> Path:
    """A run folder as torchhmc-track writes it: 2 runs, 6 frames from frame 3."""
    spec = _subject()
    model = BodyModel.from_spec(spec)
    rng = np.random.default_rng(5)
    lower, upper = np.maximum(model.lower.numpy(), -2), np.minimum(model.upper.numpy(), 2)
    poses = rng.uniform(lower, upper, size=(2, 6, len(spec.dofs))).astype(np.float32)
    joints = model.joints(torch.from_numpy(poses)).numpy()
    arrays = {
        "joints": joints,
        "poses": poses,
        "names": np.array(spec.evaluation_joint_names),
        "dof_names": np.array(spec.dof_names),
        "frames": np.arange(3, 9),
    }
    if current:
        arrays |= {"fps": np.float64(50.0), **body_arrays(spec)}
    path.mkdir(parents=True)
    np.savez_compressed(path / "estimates.npz", **arrays)
    return path


def _bvh_joints(folder: Path, names: list[str]) -> np.ndarray:
    points = json.loads((folder / "joints.json").read_text())["bvh_points"]
    motion = read_bvh(folder / "motion.bvh", scale=0.01, up="y")
    return np.stack([motion.joint(points[n]) for n in names], axis=1)


def test_an_older_run_folder_is_exported(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    run = _run_folder(tmp_path / "old", current=False)
    assert main([str(run), "--fps", "25"]) == 0
    assert "joints.trc" in capsys.readouterr().out
    export = run / "export"
    # a run folder torchhmc did not mark: its export/ is a marked folder of its own
    assert sorted(p.name for p in export.iterdir()) == sorted([".torchhmc", *EXPORT_FILES])
    estimates = np.load(run / "estimates.npz")
    names = [str(n) for n in estimates["names"]]
    # the subject's body measured again on the joints: its BVH gives them back
    np.testing.assert_allclose(_bvh_joints(export, names), estimates["joints"][0], atol=2e-5)
    record = json.loads((export / "joints.json").read_text())
    assert record["fps"] == 25.0 and record["frames"] == list(range(3, 9)) and record["run"] == 0
    trc = np.loadtxt(export / "joints.trc", skiprows=6, delimiter="\t")
    np.testing.assert_allclose(trc[:, 0], np.arange(4, 10))
    np.testing.assert_allclose(trc[:, 1], np.arange(3, 9) / 25.0)


def test_a_current_run_folder_and_another_run(tmp_path: Path) -> None:
    run = _run_folder(tmp_path / "new", current=True)
    assert main([str(run), "--run", "1", "--out", str(tmp_path / "elsewhere")]) == 0
    record = json.loads((tmp_path / "elsewhere" / "joints.json").read_text())
    assert record["fps"] == 50.0 and record["run"] == 1  # the frame rate kept by the run
    estimates = np.load(run / "estimates.npz")
    np.testing.assert_allclose(record["joints"], estimates["joints"][1], atol=1e-5)
    names = record["names"]
    np.testing.assert_allclose(
        _bvh_joints(tmp_path / "elsewhere", names), estimates["joints"][1], atol=2e-5
    )


def _refused(argv: list[str], capsys: pytest.CaptureFixture, says: str) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1 and says in err, err


def test_bad_input_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    _refused([str(tmp_path / "nowhere")], capsys, "no such folder")
    (tmp_path / "empty").mkdir()
    _refused([str(tmp_path / "empty")], capsys, "estimates.npz: missing")
    old = _run_folder(tmp_path / "old", current=False)
    _refused([str(old)], capsys, "fps: missing")  # no frame rate and no sequence to read it
    _refused([str(old), "--fps", "25", "--run", "2"], capsys, "--run: got 2")
    broken = _run_folder(tmp_path / "broken", current=True)
    arrays = dict(np.load(broken / "estimates.npz"))
    arrays["joints"] = arrays["joints"] + np.float32(0.05)  # not what the poses give
    np.savez_compressed(broken / "estimates.npz", **arrays)
    _refused([str(broken)], capsys, "miss the joints by")
    for folder in (old, broken):
        assert not (folder / "export").exists()  # nothing written on a refusal


def test_exports_never_replace_a_users_files(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    """--out DIR: new, empty, or written by torchhmc-export before (replaced whole); a folder
    of the user's (their joints.trc) is refused; a marked run's export/ is rewritten in
    place (issue #25)."""
    from torchhmc.atomic import mark

    run = _run_folder(tmp_path / "run", current=True)
    out = tmp_path / "out"
    assert main([str(run), "--out", str(out)]) == 0
    (out / "joints.json").write_text("stale")
    assert main([str(run), "--out", str(out), "--run", "1"]) == 0  # its own: replaced whole
    assert json.loads((out / "joints.json").read_text())["run"] == 1
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "joints.trc").write_text("my markers")
    _refused([str(run), "--out", str(mine)], capsys, "--out: holds files it did not write")
    assert (mine / "joints.trc").read_text() == "my markers"
    mark(run, "track")
    (run / "export").mkdir()
    (run / "export" / "joints.trc").write_text("track's own")
    assert main([str(run)]) == 0
    assert (run / "export" / "joints.trc").read_text().startswith("PathFileType")
    assert main([str(run), "--out", str(run / "export")]) == 0  # named: the same folder
    assert not (run / "export" / ".torchhmc").exists()


def test_a_missing_value_is_the_formats_own(tmp_path: Path) -> None:
    """A NaN in an estimate: blank in the TRC (a missing marker), null in joints.json
    (valid JSON), never the word nan."""
    from torchhmc.export.joints_json import write_joints_json
    from torchhmc.export.trc import write_trc

    joints = np.ones((3, 2, 3))
    joints[1, 0, 2] = np.nan
    poses = np.zeros((3, 2))
    poses[2, 1] = np.inf
    write_trc(tmp_path / "j.trc", joints, ["a", "b"], np.arange(3), 25.0)
    text = (tmp_path / "j.trc").read_text()
    assert "nan" not in text.lower()
    assert text.splitlines()[7].split("\t")[5:8] == ["1000.000"] * 3  # marker b is there
    assert text.splitlines()[7].split("\t")[2:5] == ["", "", ""]
    write_joints_json(
        tmp_path / "j.json", joints, ["a", "b"], np.arange(3), 25.0, poses, ["x", "y"], ["m", "m"]
    )
    record = json.loads((tmp_path / "j.json").read_text(), parse_constant=_no_constant)
    assert record["joints"][1][0] == [1.0, 1.0, None] and record["poses"][2] == [0.0, None]
    # C3D's own gap, read back by another library: a negative residual for that point
    import c3d

    from torchhmc.export.c3d import write_c3d

    write_c3d(tmp_path / "j.c3d", joints, ["a", "b"], np.arange(3), 25.0)
    with open(tmp_path / "j.c3d", "rb") as handle:
        residuals = [points[:, 3].tolist() for _, points, _ in c3d.Reader(handle).read_frames()]
    assert residuals[1][0] < 0 and residuals[1][1] >= 0 and min(residuals[0]) >= 0


def test_a_run_with_a_nan_pose_writes_no_bvh(tmp_path: Path, caplog) -> None:
    """BVH has no missing-value convention: the run's export/ leaves motion.bvh out,
    saying why, and writes the other three."""
    import logging

    from torchhmc.export.run_folder import RunMotion, write_exports

    spec = BodyModel.load("cones22").spec
    model = BodyModel.from_spec(spec, dtype=torch.float64)
    poses = model.neutral.expand(3, -1).clone()
    joints = model.joints(poses).numpy()
    poses[1, 5] = float("nan")
    names = spec.evaluation_joint_names
    motion = RunMotion(spec, poses.numpy(), joints, names, np.arange(3), 25.0, 0)
    with caplog.at_level(logging.WARNING):
        written = write_exports(tmp_path, motion)
    assert not (tmp_path / "motion.bvh").exists() and tmp_path / "motion.bvh" not in written
    assert {p.name for p in written} == {"joints.trc", "joints.c3d", "joints.json"}
    assert "motion.bvh not written" in caplog.text and "frame 1" in caplog.text


def _no_constant(name: str) -> None:
    raise AssertionError(f"{name} is not JSON")
