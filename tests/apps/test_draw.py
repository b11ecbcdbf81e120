"""The demo picture, the command line's handling of bad options, and a non-editable install."""

from __future__ import annotations

import os
import subprocess
import sys
import zipfile
from pathlib import Path

import cv2
import numpy as np
import pytest
from app_runner import Finished, run_app

from torchhmc.apps.draw import draw_pose
from torchhmc.body.spec import load_body_spec
from torchhmc.camera.calibration import load_rig, save_rig
from torchhmc.resources import config_file

REPO = Path(__file__).resolve().parents[2]


def test_draw_pose_paints_a_person_in_every_panel(tmp_path: Path) -> None:
    spec = load_body_spec(config_file("body", "cones22"))
    path = draw_pose(
        spec, load_rig("trinocular"), {"l_shoulder_flex": 60, "root_rz": 30}, tmp_path, 5, 4, True
    )
    image = cv2.imread(str(path))
    assert image.shape == (480, 3 * 640, 3)
    for c in range(3):
        panel = image[40:, c * 640 : (c + 1) * 640].astype(int)
        # painted cones are saturated colours; the canvas and grid are grey
        coloured = (panel.max(axis=2) - panel.min(axis=2)) > 60
        ys, _ = np.nonzero(coloured)
        assert coloured.sum() > 3000, f"panel {c} has too few body pixels"
        assert ys.max() - ys.min() > 150, f"panel {c}: the figure should stand over 150 px tall"


def _draw(args: list[str], cwd: Path) -> Finished:
    """torchhmc-draw in this process (tests/apps/app_runner.py)."""
    return run_app("torchhmc.apps.draw", *args, cwd=cwd)


def _run(
    args: list[str], cwd: Path, env: dict[str, str] | None = None
) -> subprocess.CompletedProcess[str]:
    """torchhmc-draw as a process of its own: the entry point itself."""
    return subprocess.run(
        [sys.executable, "-m", "torchhmc.apps.draw", *args],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )


def test_cli_writes_the_picture_and_rejects_bad_options(tmp_path: Path) -> None:
    done = _run([f"out={tmp_path / 'ok'}"], cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "ok" / "model.png").exists()
    bad_dof = _draw([f"out={tmp_path / 'bad'}", "+pose.l_wing=10"], cwd=tmp_path)
    assert bad_dof.returncode == 2
    assert "pose.l_wing: unknown DOF" in bad_dof.stderr and "Traceback" not in bad_dof.stderr
    bad_rig = _draw([f"out={tmp_path / 'bad'}", "rig=pentagon"], cwd=tmp_path)
    assert bad_rig.returncode != 0
    assert (
        "rig/pentagon" in bad_rig.stderr and "trinocular" in bad_rig.stderr
    )  # Hydra lists the choices
    no_path = _draw([f"out={tmp_path / 'bad'}", "rig=calibration"], cwd=tmp_path)
    assert no_path.returncode == 2
    assert "rig.calibration: must be set" in no_path.stderr
    assert not (tmp_path / "bad" / "model.png").exists()


def test_cli_reads_a_users_calibration_file(tmp_path: Path) -> None:
    calib = save_rig(load_rig("trinocular"), tmp_path / "mine.toml")
    done = _draw(
        [f"out={tmp_path / 'pic'}", "rig=calibration", f"rig.calibration={calib}"], cwd=tmp_path
    )
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "pic" / "model.png").exists()
    broken = tmp_path / "broken.toml"
    broken.write_text("[cam_0]\nname = 'a'\n")
    failed = _draw(
        [f"out={tmp_path / 'pic2'}", "rig=calibration", f"rig.calibration={broken}"], cwd=tmp_path
    )
    assert failed.returncode == 2
    assert f"{broken}: cam_0.size: missing" in failed.stderr


def test_wheel_ships_the_configs_and_runs_from_elsewhere(tmp_path: Path) -> None:
    """``pip install .`` (not editable): the wheel has conf/ and the app runs outside the repo."""
    build = subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            "--no-deps",
            "--no-build-isolation",
            "-w",
            str(tmp_path / "dist"),
            str(REPO),
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    if build.returncode != 0 and "No module named 'setuptools'" in build.stderr:
        pytest.skip("setuptools missing from this environment")
    assert build.returncode == 0, build.stderr
    wheel = next((tmp_path / "dist").glob("torchhmc-*.whl"))
    names = zipfile.ZipFile(wheel).namelist()
    assert "torchhmc/conf/body/cones22.yaml" in names
    assert "torchhmc/conf/rig/trinocular.yaml" in names
    assert "torchhmc/conf/draw.yaml" in names
    for init in sorted((REPO / "torchhmc").glob("*/__init__.py")):  # every subpackage ships
        assert f"torchhmc/{init.parent.name}/__init__.py" in names, (
            f"add torchhmc.{init.parent.name} to pyproject"
        )
    for config in sorted((REPO / "conf").rglob("*.yaml")):
        assert f"torchhmc/conf/{config.relative_to(REPO / 'conf')}" in names
    site = tmp_path / "site"
    install = subprocess.run(
        [sys.executable, "-m", "pip", "install", "--no-deps", "--target", str(site), str(wheel)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert install.returncode == 0, install.stderr
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    env = {**os.environ, "PYTHONPATH": str(site)}
    done = subprocess.run(
        [
            sys.executable,
            "-c",
            "import sys, torchhmc; print(torchhmc.__file__); "
            "from torchhmc.apps.draw import main; sys.argv = ['torchhmc-draw', 'out=pic']; main()",
        ],
        cwd=elsewhere,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr
    assert str(site) in done.stdout  # the installed copy ran, not the source tree
    assert (elsewhere / "pic" / "model.png").exists()
