"""Calibration units and camera models: anipose / FreeMoCap millimetres found from
the camera distances, a declared unit honoured, fisheye refused in one line."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pytest
import tomli_w
import torch

from torchhmc.camera.calibration import camera_spread, load_rig, rig_from_config
from torchhmc.camera.rig import Rig, matrix_to_rodrigues
from torchhmc.errors import CalibrationError


def _anipose_file(path: Path, rig: Rig, per_metre: float, **extra: object) -> Path:
    """The rig as anipose writes it: [cam_N] tables, no unit anywhere, and its metadata."""
    rvecs = matrix_to_rodrigues(rig.R.double())
    data: dict = {
        f"cam_{i}": {
            "name": name,
            "size": list(rig.image_sizes[i]),
            "matrix": rig.K[i].double().tolist(),
            "distortions": rig.dist[i].double().tolist(),
            "rotation": rvecs[i].tolist(),
            "translation": (rig.t[i].double() * per_metre).tolist(),
            **extra,
        }
        for i, name in enumerate(rig.names)
    }
    data["metadata"] = {"adjusted": False, "error": 0.31}
    path.write_text(tomli_w.dumps(data))
    return path


@pytest.fixture
def rig64() -> Rig:
    return load_rig("trinocular", dtype=torch.float64)


@pytest.mark.parametrize(("per_metre", "said"), [(1000.0, "millimetres"), (1.0, "metres")])
def test_unit_found_from_the_camera_distances(
    tmp_path: Path, rig64: Rig, per_metre: float, said: str, caplog: pytest.LogCaptureFixture
) -> None:
    path = _anipose_file(tmp_path / "calibration.toml", rig64, per_metre)
    with caplog.at_level(logging.INFO, logger="torchhmc"):
        rig = load_rig(path, dtype=torch.float64)
    np.testing.assert_allclose(rig.t.numpy(), rig64.t.numpy(), atol=1e-12)
    assert f"translations read as {said}" in caplog.text
    assert "translation_unit=m|cm|mm overrides" in caplog.text


def test_spread_is_the_median_distance_between_optical_centres(rig64: Rig) -> None:
    centres = rig64.centres.numpy()
    by_hand = np.median(
        [np.linalg.norm(centres[i] - centres[j]) for i, j in ((0, 1), (0, 2), (1, 2))]
    )
    assert camera_spread(rig64.R.numpy(), rig64.t.numpy()) == pytest.approx(by_hand)
    assert 2.0 < by_hand < 10.0  # metres: the default rig is a room


def test_a_declared_unit_wins(tmp_path: Path, rig64: Rig, caplog: pytest.LogCaptureFixture) -> None:
    path = _anipose_file(tmp_path / "calib.toml", rig64, 1000.0)
    # the option: rig.translation_unit=mm, as the apps pass it
    rig = rig_from_config({"calibration": str(path), "translation_unit": "mm"}, dtype=torch.float64)
    np.testing.assert_allclose(rig.t.numpy(), rig64.t.numpy(), atol=1e-12)
    # the file's own metadata (torchhmc's writer records it)
    text = path.read_text().replace("error = 0.31", 'error = 0.31\ntranslation_unit = "cm"')
    path.write_text(text)
    np.testing.assert_allclose(load_rig(path, dtype=torch.float64).t.numpy(), 10 * rig64.t.numpy())
    # a wrong explicit unit is obeyed but named in a warning
    with caplog.at_level(logging.WARNING, logger="torchhmc"):
        metres = load_rig(path, translation_unit="m", dtype=torch.float64)
    np.testing.assert_allclose(metres.t.numpy(), 1000 * rig64.t.numpy())
    assert (
        "translation_unit=m the cameras stand" in caplog.text
        and "is the unit right?" in caplog.text
    )


def test_a_wrong_unit_draws_instead_of_crashing(tmp_path: Path, rig64: Rig) -> None:
    """rig.translation_unit=mm on a metres file put the cameras inside the body: cv2
    was handed pixels beyond its integers and raised; now the far parts are skipped."""
    from torchhmc.apps.draw import draw_pose
    from torchhmc.body.spec import load_body_spec
    from torchhmc.resources import config_file

    path = _anipose_file(tmp_path / "calib.toml", rig64, 1.0)
    rig = rig_from_config({"calibration": str(path), "translation_unit": "mm"})
    spec = load_body_spec(config_file("body", "cones22"))
    pose = {"root_tx": 0.0, "root_ty": 0.0, "root_tz": 0.93}
    assert draw_pose(spec, rig, pose, tmp_path, 4, 3, True).is_file()


def test_fisheye_is_refused_in_one_line(tmp_path: Path, rig64: Rig) -> None:
    path = _anipose_file(tmp_path / "fish.toml", rig64, 1000.0, fisheye=True)
    with pytest.raises(CalibrationError) as info:
        load_rig(path)
    message = str(info.value)
    assert message.startswith(f"{path}: cam_0.fisheye: True: fisheye cameras are not supported")
    assert "\n" not in message
    # fisheye = false (Pose2Sim writes it) is a pinhole camera
    plain = _anipose_file(tmp_path / "plain.toml", rig64, 1000.0, fisheye=False)
    assert load_rig(plain).num_cameras == 3


def test_unknown_unit_names_the_option(tmp_path: Path, rig64: Rig) -> None:
    path = _anipose_file(tmp_path / "calib.toml", rig64, 1.0)
    with pytest.raises(
        CalibrationError,
        match=r"translation_unit: got 'furlong', expected one of \['m', 'mm', 'cm', 'auto'\]",
    ):
        rig_from_config({"calibration": str(path), "translation_unit": "furlong"})
