"""Calibration formats: round trips, the bodytrack files, the default rig, and bad input."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import tomli_w
import torch

from torchhmc.body.model import BodyModel
from torchhmc.camera import calibration
from torchhmc.camera.calibration import load_rig, save_rig
from torchhmc.camera.rig import Rig
from torchhmc.errors import CalibrationError


def _same_rig(a: Rig, b: Rig) -> None:
    assert a.names == b.names
    assert a.image_sizes == b.image_sizes
    for key in ("K", "dist", "R", "t"):
        np.testing.assert_allclose(
            getattr(a, key).double().numpy(), getattr(b, key).double().numpy(), atol=1e-9
        )


@pytest.mark.parametrize(
    ("target", "fmt", "unit"),
    [("calib", "easymocap", "m"), ("calib.toml", "toml", "m"), ("calib.toml", "toml", "mm")],
)
def test_round_trip(tmp_path: Path, rig: Rig, target: str, fmt: str, unit: str) -> None:
    rig64 = load_rig("trinocular", dtype=torch.float64)
    path = save_rig(rig64, tmp_path / target, format=fmt, translation_unit=unit)
    again = load_rig(path, translation_unit=unit, dtype=torch.float64)
    _same_rig(rig64, again)


def test_toml_in_millimetres_scales_translation(tmp_path: Path) -> None:
    rig64 = load_rig("trinocular", dtype=torch.float64)
    path = save_rig(rig64, tmp_path / "mm.toml", translation_unit="mm")
    as_metres = load_rig(path, translation_unit="m", dtype=torch.float64)
    np.testing.assert_allclose(as_metres.t.numpy(), 1000.0 * rig64.t.numpy(), rtol=1e-12)


def test_easymocap_reads_rodrigues_when_no_matrix(tmp_path: Path) -> None:
    rig64 = load_rig("trinocular", dtype=torch.float64)
    save_rig(rig64, tmp_path, format="easymocap")
    text = (tmp_path / "extri.yml").read_text()
    kept = []
    skipping = False
    for line in text.splitlines():
        if line.startswith("Rot_"):
            skipping = True
            continue
        if skipping and line.startswith("   "):
            continue
        skipping = False
        kept.append(line)
    (tmp_path / "extri.yml").write_text("\n".join(kept) + "\n")
    _same_rig(rig64, load_rig(tmp_path, dtype=torch.float64))


def test_bodytrack_cameras_see_the_rig_centre(bodytrack: Path) -> None:
    rig = load_rig(bodytrack / "CALIB", dtype=torch.float64)
    assert rig.names == ("Camera1", "Camera2", "Camera3", "Camera4")
    assert rig.K[0, 0, 0].item() == pytest.approx(584.2422154909)
    assert rig.t[0, 2].item() == pytest.approx(4.5245364798878)  # millimetres -> metres
    # The rig centre: the point nearest to all four optical axes (least squares).
    eye = torch.eye(3, dtype=torch.float64)
    A = torch.zeros(3, 3, dtype=torch.float64)
    b = torch.zeros(3, dtype=torch.float64)
    for c, d in zip(rig.centres, rig.optical_axes, strict=True):
        P = eye - torch.outer(d, d)
        A += P
        b += P @ c
    centre = torch.linalg.solve(A, b)
    pixels, depth = rig.project(centre[None])
    assert (depth > 0.5).all()
    for (x, y), (w, h) in zip(pixels[:, 0].tolist(), rig.image_sizes, strict=True):
        assert 0 <= x < w and 0 <= y < h
    # The same rotation is stored twice in each file: as a matrix and as Rodrigues.
    numbers = [float(v) for v in (bodytrack / "CALIB" / "Camera1.cal").read_text().split()]
    from torchhmc.camera.rig import rodrigues_to_matrix

    np.testing.assert_allclose(
        rodrigues_to_matrix(torch.tensor(numbers[22:25], dtype=torch.float64)).numpy(),
        rig.R[0].numpy(),
        atol=1e-6,
    )


def test_folder_with_calib_subfolder_is_bouguet(bodytrack: Path) -> None:
    assert load_rig(bodytrack).num_cameras == 4


@pytest.mark.parametrize(
    "place", [(0.0, 0.0), (1.0, 0.75), (-1.0, -0.75), (1.0, -0.75), (-1.0, 0.75)]
)
def test_default_rig_sees_a_standing_person_whole(
    model: BodyModel, rig: Rig, place: tuple[float, float]
) -> None:
    pose = torch.tensor(model.spec.pose_from_dict({"root_tx": place[0], "root_ty": place[1]}))
    kin = model.forward(pose)
    # every named point plus the top of the head and the width of the shoulders
    pixels, depth = rig.project(kin.points)
    assert rig.num_cameras == 3 and all(size == (640, 480) for size in rig.image_sizes)
    assert (depth > 0).all()
    assert (pixels[..., 0] >= 0).all() and (pixels[..., 0] < 640).all()
    assert (pixels[..., 1] >= 0).all() and (pixels[..., 1] < 480).all()


# --- bad input --------------------------------------------------------------------------------


def _toml_table(rig: Rig) -> dict:
    return {
        "cam_0": {
            "name": "a",
            "size": [640, 480],
            "matrix": rig.K[0].double().tolist(),
            "distortions": [0.0, 0.0, 0.0, 0.0],
            "rotation": [0.0, 0.0, 0.0],
            "translation": [0.0, 0.0, 3.0],
        }
    }


@pytest.mark.parametrize(
    ("change", "field", "words"),
    [
        (lambda c: c.pop("matrix"), "cam_0.matrix", "missing"),
        (lambda c: c.update(matrix=[[1.0, 0.0], [0.0, 1.0]]), "cam_0.matrix", "expected (3, 3)"),
        (lambda c: c.update(distortions=[0.1, 0.2]), "cam_0.distortions", "expected 4 or 5"),
        (lambda c: c["matrix"][0].__setitem__(0, 0.0), "a.K", "focal length"),
        (lambda c: c["matrix"][1].__setitem__(1, -500.0), "a.K", "expected > 0"),
        (lambda c: c.update(translation=[0.0, 1.0]), "cam_0.translation", "expected (3,)"),
    ],
)
def test_bad_toml_names_file_and_field(
    tmp_path: Path, rig: Rig, change, field: str, words: str
) -> None:
    data = _toml_table(rig)
    change(data["cam_0"])
    path = tmp_path / "bad.toml"
    path.write_text(tomli_w.dumps(data))
    with pytest.raises(CalibrationError) as info:
        load_rig(path)
    assert str(path) in str(info.value) and field in str(info.value) and words in str(info.value)


def test_non_orthonormal_rotation_is_rejected(tmp_path: Path, rig: Rig) -> None:
    bent = rig.R.clone()
    bent[1, 0, 0] *= 1.5  # no longer a rotation
    save_rig(dataclasses.replace(rig, R=bent), tmp_path, format="easymocap")
    with pytest.raises(
        CalibrationError,
        match=r"extri.yml.*R_cam1 and Rot_cam1|cam1\.R: not a rotation .*expected orthonormal",
    ):
        load_rig(tmp_path)


def test_malformed_filestorage_is_reported(tmp_path: Path, rig: Rig) -> None:
    save_rig(rig, tmp_path, format="easymocap")
    (tmp_path / "extri.yml").write_text("%YAML:1.0\n---\nnames: [cam0\nR_cam0: !!opencv-matrix\n")
    with pytest.raises(CalibrationError, match=r"extri\.yml"):
        load_rig(tmp_path)


def test_missing_easymocap_key_names_it(tmp_path: Path, rig: Rig) -> None:
    save_rig(rig, tmp_path, format="easymocap")
    intri = tmp_path / "intri.yml"
    intri.write_text(intri.read_text().replace("K_cam2", "Kx_cam2"))
    with pytest.raises(CalibrationError, match=r"intri\.yml: K_cam2: missing"):
        load_rig(tmp_path)


def test_unknown_format_and_garbage(tmp_path: Path) -> None:
    odd = tmp_path / "rig.xyz"
    odd.write_text("1 2 3")
    with pytest.raises(CalibrationError, match=r"rig\.xyz: format: unknown calibration format"):
        load_rig(odd)
    with pytest.raises(CalibrationError, match="expected one of"):
        load_rig(odd, format="fbx")
    short = tmp_path / "cam.cal"
    short.write_text(" ".join(["1.0"] * 24))
    with pytest.raises(CalibrationError, match=r"cam\.cal: 24 numbers, expected 25"):
        load_rig(short)
    broken = tmp_path / "broken.toml"
    broken.write_text("[cam_0\nname = ")
    with pytest.raises(CalibrationError, match="not valid TOML"):
        load_rig(broken)
    with pytest.raises(CalibrationError, match="no such file"):
        load_rig(tmp_path / "absent.toml")
    with pytest.raises(CalibrationError, match="translation_unit"):
        load_rig(broken, translation_unit="furlong")


def test_failed_write_keeps_the_old_file(
    tmp_path: Path, rig: Rig, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = save_rig(rig, tmp_path / "calib.toml")
    before = path.read_bytes()

    def explode(_: object) -> str:
        raise RuntimeError("disk full")

    monkeypatch.setattr(calibration.tomli_w, "dumps", explode)
    with pytest.raises(RuntimeError, match="disk full"):
        save_rig(rig, path)
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["calib.toml"]
