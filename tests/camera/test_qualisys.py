"""Qualisys QTM calibrations (``.qca.txt``) read directly, checked against an
independent computation from the file's raw numbers (regular expressions and
``cv2.projectPoints`` here, nothing of the reader's), on the real file in
../shared/data/calibration (Pose2Sim's demo, BSD 3-Clause)."""

from __future__ import annotations

import re
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

from torchhmc.camera.calibration import load_rig
from torchhmc.errors import CalibrationError

QCA = Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "calibration"
QCA = QCA / "qualisys.qca.txt"


@pytest.fixture(scope="module")
def qca() -> Path:
    if not QCA.is_file():
        pytest.skip(f"shared calibration data absent: {QCA}")
    return QCA


def _raw_cameras(text: str) -> list[dict[str, dict[str, float]]]:
    """Per <camera>: each child tag's numeric attributes, parsed with regular expressions."""
    cameras = []
    for block in re.findall(r"<camera\b.*?</camera>", text, re.S):
        tags = {}
        for tag in ("fov_video", "intrinsic", "transform"):
            element = re.search(rf"<{tag}\b([^>]*)/>", block).group(1)
            tags[tag] = {k: float(v) for k, v in re.findall(r'(\w+)="([-+\d.eE]+)"', element)}
        tags["serial"] = re.search(r'serial="([^"]+)"', block).group(1)
        cameras.append(tags)
    return cameras


def _opencv_projection(camera: dict, points: np.ndarray) -> np.ndarray:
    """(P, 2) pixels of world points (P, 3) metres, from the raw numbers with cv2.projectPoints:
    rotation rows r1*, r2*, r3* turned a half turn about x, centre in mm, sensor units / 64."""
    tr, ins, fov = camera["transform"], camera["intrinsic"], camera["fov_video"]
    rows = np.array([[tr[f"r{i}{j}"] for j in "123"] for i in "123"])
    half_turn, _ = cv2.Rodrigues(np.array([np.pi, 0.0, 0.0]))
    rotation = half_turn @ rows
    centre = np.array([tr["x"], tr["y"], tr["z"]]) / 1000.0
    rvec, _ = cv2.Rodrigues(rotation)
    tvec = -rotation @ centre
    K = np.array(
        [
            [ins["focalLengthU"] / 64, 0.0, ins["centerPointU"] / 64 - fov["left"]],
            [0.0, ins["focalLengthV"] / 64, ins["centerPointV"] / 64 - fov["top"]],
            [0.0, 0.0, 1.0],
        ]
    )
    dist = np.array(
        [
            ins["radialDistortion1"],
            ins["radialDistortion2"],
            ins["tangentalDistortion1"],
            ins["tangentalDistortion2"],
            ins["radialDistortion3"],
        ]
    )
    pixels, _ = cv2.projectPoints(points.reshape(-1, 1, 3), rvec, tvec, K, dist)
    return pixels.reshape(-1, 2)


def _volume() -> np.ndarray:
    """(P, 3) points of a capture volume around the origin, metres (z up)."""
    axes = np.meshgrid(np.linspace(-1.5, 1.5, 7), np.linspace(-1.5, 1.5, 7), np.linspace(0, 2, 5))
    return np.stack([a.reshape(-1) for a in axes], axis=1)


@pytest.mark.parametrize("dtype", [torch.float64, torch.float32])
def test_projections_match_an_independent_computation(qca: Path, dtype: torch.dtype) -> None:
    rig = load_rig(qca, dtype=dtype)
    raw = _raw_cameras(qca.read_text())
    assert rig.names == tuple(c["serial"] for c in raw) == ("cam01", "cam02", "cam03", "cam04")
    points = _volume()
    pixels, depth = rig.project(torch.from_numpy(points).to(dtype))
    worst = 0.0
    for c, camera in enumerate(raw):
        expected = _opencv_projection(camera, points)
        w, h = rig.image_sizes[c]
        inside = (
            (depth[c].numpy() > 0)
            & (expected[:, 0] >= 0)
            & (expected[:, 0] < w)
            & (expected[:, 1] >= 0)
            & (expected[:, 1] < h)
        )
        assert inside.sum() > 50  # the volume is in view: the comparison means something
        error = np.linalg.norm(pixels[c].double().numpy() - expected, axis=1)[inside]
        worst = max(worst, float(error.max()))
    print(
        f"qualisys.qca.txt, {dtype}: largest projection error vs cv2.projectPoints {worst:.2e} px"
    )
    assert worst < 0.5


def test_sizes_and_the_cameras_look_at_the_capture_volume(qca: Path) -> None:
    """fov_video's bounds are inclusive (0..1087 is 1088 pixels); every camera has the
    world origin (the capture volume's floor centre) in front of it and inside its image,
    which a transposed rotation or an unturned camera frame would not give."""
    rig = load_rig(qca, dtype=torch.float64)
    assert rig.image_sizes == ((1088, 1920),) * 4
    pixels, depth = rig.project(torch.zeros(1, 3, dtype=torch.float64))
    for c, (w, h) in enumerate(rig.image_sizes):
        assert depth[c, 0] > 2.0  # metres: the cameras stand 2.9-4.4 m from it
        assert 0 <= pixels[c, 0, 0] < w and 0 <= pixels[c, 0, 1] < h
    # millimetres converted: the centres are the file's x y z / 1000
    raw = _raw_cameras(qca.read_text())
    centres = np.array([[c["transform"][k] for k in "xyz"] for c in raw]) / 1000
    np.testing.assert_allclose(rig.centres.numpy(), centres, atol=1e-9)


def test_the_video_window_moves_the_principal_point(qca: Path, tmp_path: Path) -> None:
    """A window starting at (left, top) = (8, 4): an image 8 x 4 pixels smaller, every
    point 8 px left and 4 px up of where the full window puts it."""
    text = qca.read_text().replace(
        '<fov_video bottom="1919" left="0" right="1087" top="0"/>',
        '<fov_video bottom="1919" left="8" right="1087" top="4"/>',
    )
    assert text.count('left="8"') == 4
    cropped = tmp_path / "cropped.qca.txt"
    cropped.write_text(text)
    full, window = load_rig(qca, dtype=torch.float64), load_rig(cropped, dtype=torch.float64)
    assert window.image_sizes == ((1080, 1916),) * 4
    points = torch.from_numpy(_volume())
    shift = full.project(points)[0] - window.project(points)[0]
    np.testing.assert_allclose(shift[..., 0].numpy(), 8.0, atol=1e-9)
    np.testing.assert_allclose(shift[..., 1].numpy(), 4.0, atol=1e-9)


def test_a_video_resolution_below_1080p_scales_the_camera(qca: Path, tmp_path: Path) -> None:
    """cam02 recorded at 540p: half the calibrated 1088 x 1920, every point at
    0.5 (p + 0.5) - 0.5 of the full-size pixel; the other cameras as calibrated."""
    text = qca.read_text().replace(
        'serial="cam02" viewrotation="0"', 'serial="cam02" viewrotation="0" video_resolution="540p"'
    )
    half = tmp_path / "half.qca.txt"
    half.write_text(text)
    full, rig = load_rig(qca, dtype=torch.float64), load_rig(half, dtype=torch.float64)
    assert rig.image_sizes == ((1088, 1920), (544, 960), (1088, 1920), (1088, 1920))
    points = torch.from_numpy(_volume())
    expected = full.project(points)[0]
    expected[1] = 0.5 * (expected[1] + 0.5) - 0.5
    torch.testing.assert_close(rig.project(points)[0], expected, atol=1e-9, rtol=0)
    bad = tmp_path / "bad.qca.txt"
    bad.write_text(text.replace('"540p"', '"half"'))
    with pytest.raises(CalibrationError, match=r"camera\[cam02\]\.video_resolution: got 'half'"):
        load_rig(bad)


@pytest.mark.parametrize(
    ("old", "new", "field"),
    [
        (
            'focalLengthU="107599.671875"',
            'focalLengthU="abc"',
            "camera[cam01].intrinsic.focalLengthU",
        ),
        (' r11="0.5536380477336265"', "", "camera[cam01].transform.r11"),
        ('serial="cam01" viewrotation="0"', 'serial="cam01" viewrotation="90"', "viewrotation"),
        ("<cameras>", "<cameras", None),
    ],
)
def test_bad_files_name_the_file_and_field(
    qca: Path, tmp_path: Path, old: str, new: str, field: str | None
) -> None:
    text = qca.read_text()
    assert old in text
    bad = tmp_path / "bad.qca.txt"
    bad.write_text(text.replace(old, new, 1))
    with pytest.raises(CalibrationError) as info:
        load_rig(bad)
    message = str(info.value)
    assert message.startswith(str(bad))
    assert "\n" not in message
    if field is not None:
        assert field in message
