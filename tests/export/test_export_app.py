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
    assert sorted(p.name for p in export.iterdir()) == sorted(EXPORT_FILES)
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
