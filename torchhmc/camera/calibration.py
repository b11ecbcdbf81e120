"""Calibration files in and out: every format becomes a checked :class:`Rig` in metres.

Formats (``format=`` names; ``None`` guesses from the path):

- ``easymocap``: OpenCV FileStorage YAML, a folder with ``intri.yml`` (``names``,
  ``K_<name>``, ``dist_<name>``, and our ``W_<name>``/``H_<name>`` image size)
  and ``extri.yml`` (``R_<name>`` Rodrigues, ``Rot_<name>`` matrix, ``T_<name>``,
  metres). Read and write.
- ``toml``: anipose / Pose2Sim TOML, ``[cam_N]`` tables with ``name``, ``size``
  ``[w, h]``, ``matrix``, ``distortions`` (4 or 5), ``rotation`` (Rodrigues),
  ``translation``. Pose2Sim writes metres, anipose and FreeMoCap the board's
  unit (often mm) and neither says which: ``translation_unit="auto"`` (the
  default) takes the file's ``[metadata] translation_unit`` if it has one,
  else millimetres when the cameras stand 50 or more units apart (50 m
  would be no room) and metres otherwise, with a logged note; or pass the
  unit. ``fisheye = true`` cameras are refused (torchhmc projects OpenCV's
  pinhole model only). Read and write.
- ``bouguet``: the Bouguet toolbox ``.cal`` files of PARSEC bodytrack, 25 numbers
  each (fc, cc, alpha_c, kc(5), R row-major, T in millimetres, Rodrigues);
  a folder of ``*.cal`` or one file. Read only.
- ``qualisys``: Qualisys QTM's calibration export (``*.qca.txt``, XML): per
  camera the centre in millimetres and the rotation r11..r33 of Qualisys'
  camera frame, intrinsics in sensor units (1/64 pixel) of the full sensor,
  the video window ``fov_video``. Read only (:func:`read_qualisys`).
- ``rig``: torchhmc's own rig YAML (conf/rig/*.yaml): look-at cameras, or a
  pointer to a calibration in one of the formats above. Read only.

Millimetres are converted to metres here, at the edge; nothing inside torchhmc
uses another unit. Writers go through a temporary file and a rename, so an
error never leaves a half-written calibration in place of a good one.
"""

from __future__ import annotations

import logging
import math
import xml.etree.ElementTree as ElementTree
from collections.abc import Callable
from pathlib import Path
from typing import Any, NamedTuple

import cv2
import numpy as np
import tomli_w
import tomllib
import torch
import yaml

from torchhmc.atomic import atomic_write
from torchhmc.camera.rig import (
    Rig,
    look_at_rotation,
    make_rig,
    matrix_to_rodrigues,
    rodrigues_to_matrix,
)
from torchhmc.errors import CalibrationError
from torchhmc.resources import config_file
from torchhmc.text_files import parse_text_file

log = logging.getLogger("torchhmc")

UNITS = {"m": 1.0, "mm": 1e-3, "cm": 1e-2}
#: translation_unit values a reader takes: a unit, or "auto" (TOML: from the file).
READ_UNITS = (*UNITS, "auto")
FORMATS = ("easymocap", "toml", "bouguet", "qualisys", "rig")
#: How a Qualisys calibration export's name ends.
QUALISYS_SUFFIXES = (".qca.txt", ".qca")

#: Cameras this many file units apart or more are millimetres: 50 m is no capture room.
MM_SPREAD = 50.0
#: A rig whose cameras stand closer than this or further apart, metres, is no rig.
PLAUSIBLE_SPREAD_M = (0.02, 200.0)


def _unit_scale(unit: str, source: Path, allowed: tuple[str, ...] = tuple(UNITS)) -> float:
    if unit not in allowed:
        raise CalibrationError(
            source, "translation_unit", f"got {unit!r}, expected one of {list(allowed)}"
        )
    return UNITS.get(unit, math.nan)


def camera_spread(R: np.ndarray, t: np.ndarray) -> float:
    """How far apart the cameras stand, in the translations' unit: the median
    distance between optical centres (one camera: its distance from the origin).

    R: (C, 3, 3) world-to-camera rotations; t: (C, 3) translations."""
    centres = -np.einsum("cji,cj->ci", R, t)
    if len(centres) == 1:
        return float(np.linalg.norm(centres[0]))
    pairs = [np.linalg.norm(a - b) for i, a in enumerate(centres) for b in centres[i + 1 :]]
    return float(np.median(pairs))


def _numbers(value: Any, source: Path | str, field: str) -> np.ndarray:
    """A flat array of finite numbers (strings and nested odd shapes are refused)."""
    items = value if isinstance(value, list | tuple) else [value]
    for item in items:
        if isinstance(item, str | bytes | bool | dict | None):
            raise CalibrationError(source, field, f"got {item!r}, expected numbers")
    try:
        array = np.asarray(value, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError, OverflowError):
        raise CalibrationError(source, field, "expected numbers") from None
    if not np.isfinite(array).all():
        raise CalibrationError(source, field, "non-finite number, expected finite numbers")
    return array


#: The largest image side a calibration may give, pixels (a sanity bound, not a camera's).
MAX_IMAGE_SIDE = 100_000


def _image_size(values: Any, source: Path | str, field: str) -> tuple[int, int]:
    """An image size (width, height) as whole pixels, each 1..:data:`MAX_IMAGE_SIDE`
    (``nan``, ``.inf``, ``"640"`` and ``640.5`` are refused, naming the field)."""
    if isinstance(values, str | bytes) or any(isinstance(v, str | bytes | bool) for v in values):
        raise CalibrationError(source, field, f"got {values!r}, expected whole numbers of pixels")
    size = np.asarray(values, dtype=np.float64)
    if not (np.isfinite(size).all() and (size == np.round(size)).all()) or not (
        (size >= 1).all() and (size <= MAX_IMAGE_SIDE).all()
    ):
        shown = [float(v) for v in size]
        raise CalibrationError(
            source, field, f"got {shown}, expected whole numbers of pixels 1..{MAX_IMAGE_SIDE}"
        )
    return int(size[0]), int(size[1])


def _matrix(value: Any, shape: tuple[int, ...], source: Path | str, field: str) -> np.ndarray:
    if isinstance(value, str | bytes):
        raise CalibrationError(source, field, f"got {value!r}, expected numbers of shape {shape}")
    try:
        array = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError, OverflowError):
        raise CalibrationError(source, field, f"expected numbers of shape {shape}") from None
    if (
        array.size == math.prod(shape)
        and array.shape != shape
        and array.ndim <= 2
        and 1 in array.shape
    ):
        array = array.reshape(shape)  # a column or row vector written either way
    if array.shape != shape:
        raise CalibrationError(source, field, f"shape {array.shape}, expected {shape}")
    return array


def guess_format(path: Path) -> str:
    """The calibration format of ``path`` from its name or, for a folder, its contents."""
    if path.is_dir():
        if (path / "intri.yml").exists() or (path / "extri.yml").exists():
            return "easymocap"
        if any(path.glob("*.cal")):
            return "bouguet"
        if (path / "CALIB").is_dir():
            return "bouguet"
        raise CalibrationError(path, None, "folder holds no intri.yml/extri.yml and no *.cal files")
    if path.name.lower().endswith(QUALISYS_SUFFIXES):
        return "qualisys"
    if path.suffix == ".toml":
        return "toml"
    if path.suffix == ".cal":
        return "bouguet"
    if path.name in ("intri.yml", "extri.yml"):
        return "easymocap"
    if path.suffix in (".yaml", ".yml"):
        return "rig"
    raise CalibrationError(
        path,
        "format",
        f"unknown calibration format {path.suffix!r}, expected one of {list(FORMATS)}",
    )


def load_rig(
    path: str | Path,
    format: str | None = None,
    translation_unit: str = "auto",
    dtype: torch.dtype = torch.float32,
) -> Rig:
    """Read a calibration in any supported format; ``path`` may also be a shipped rig name.

    translation_unit: the unit of a TOML file's translations (m, cm, mm), or
    "auto" (see :func:`read_toml`); the other formats state theirs."""
    _unit_scale(translation_unit, Path(path), READ_UNITS)
    path = Path(path)
    if not path.exists() and format in (None, "rig") and not path.suffix:
        path = config_file("rig", str(path))
    if not path.exists():
        raise CalibrationError(path, None, "no such file or folder")
    format = format or guess_format(path)
    readers: dict[str, Callable[[Path], Rig]] = {
        "easymocap": lambda p: read_easymocap(p, dtype),
        "toml": lambda p: read_toml(p, translation_unit, dtype),
        "bouguet": lambda p: read_bouguet(p, dtype),
        "qualisys": lambda p: read_qualisys(p, dtype),
        "rig": lambda p: read_rig_yaml(p, dtype),
    }
    if format not in readers:
        raise CalibrationError(path, "format", f"got {format!r}, expected one of {list(FORMATS)}")
    return readers[format](path)


def save_rig(
    rig: Rig, path: str | Path, format: str | None = None, translation_unit: str = "m"
) -> Path:
    """Write ``rig`` as ``easymocap`` (a folder) or ``toml`` (a file); returns what was written."""
    path = Path(path)
    format = format or ("toml" if path.suffix == ".toml" else "easymocap")
    if format == "toml":
        write_toml(rig, path, translation_unit)
    elif format == "easymocap":
        write_easymocap(rig, path)
    else:
        raise CalibrationError(
            path, "format", f"cannot write {format!r}, expected easymocap or toml"
        )
    return path


# --- EasyMocap / OpenCV FileStorage -------------------------------------------------------


def _open_storage(path: Path) -> cv2.FileStorage:
    if not path.exists():
        raise CalibrationError(path, None, "file not found")
    try:
        fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    except (cv2.error, SystemError) as exc:
        raise CalibrationError(path, None, f"not an OpenCV FileStorage file ({exc})") from None
    if not fs.isOpened():
        raise CalibrationError(path, None, "cannot be opened as OpenCV FileStorage")
    return fs


def _node_matrix(fs: cv2.FileStorage, key: str, shape: tuple[int, ...], source: Path) -> np.ndarray:
    node = fs.getNode(key)
    if node.empty():
        raise CalibrationError(source, key, "missing")
    value = node.mat()
    if value is None:
        raise CalibrationError(source, key, f"not an !!opencv-matrix, expected shape {shape}")
    return _matrix(value, shape, source, key)


def _names(fs: cv2.FileStorage, source: Path) -> list[str]:
    node = fs.getNode("names")
    if node.empty() or not node.isSeq():
        raise CalibrationError(source, "names", "missing, expected a list of camera names")
    return [node.at(i).string() for i in range(node.size())]


def read_easymocap(path: Path, dtype: torch.dtype = torch.float32) -> Rig:
    """An EasyMocap pair: ``path`` is the folder or either file of the pair."""
    try:
        return _read_easymocap(path, dtype)
    except (cv2.error, SystemError) as exc:  # OpenCV's parser on a malformed file
        raise CalibrationError(path, None, f"malformed OpenCV FileStorage YAML ({exc})") from None


def _read_easymocap(path: Path, dtype: torch.dtype) -> Rig:
    folder = path if path.is_dir() else path.parent
    intri_path, extri_path = folder / "intri.yml", folder / "extri.yml"
    intri, extri = _open_storage(intri_path), _open_storage(extri_path)
    names = _names(intri, intri_path)
    K, dist, R, t, sizes = [], [], [], [], []
    for name in names:
        K.append(_node_matrix(intri, f"K_{name}", (3, 3), intri_path))
        d = intri.getNode(f"dist_{name}")
        if d.empty():
            raise CalibrationError(intri_path, f"dist_{name}", "missing")
        coeffs = np.asarray(d.mat(), dtype=np.float64).reshape(-1)
        if coeffs.size not in (4, 5):
            raise CalibrationError(
                intri_path, f"dist_{name}", f"{coeffs.size} numbers, expected 4 or 5"
            )
        dist.append(np.pad(coeffs, (0, 5 - coeffs.size)))
        w, h = intri.getNode(f"W_{name}"), intri.getNode(f"H_{name}")
        if w.empty() or h.empty():
            # EasyMocap itself does not store the image size: assume a centred principal point.
            sizes.append((round(2 * K[-1][0, 2] + 1), round(2 * K[-1][1, 2] + 1)))
        else:
            for node, key in ((w, f"W_{name}"), (h, f"H_{name}")):
                if not (node.isInt() or node.isReal()):
                    shown = node.string() if node.isString() else "not a number"
                    raise CalibrationError(
                        intri_path, key, f"got {shown!r}, expected a whole number of pixels"
                    )
            sizes.append(_image_size([w.real(), h.real()], intri_path, f"W_{name}, H_{name}"))
        rot = extri.getNode(f"Rot_{name}")
        if not rot.empty():
            R.append(_matrix(rot.mat(), (3, 3), extri_path, f"Rot_{name}"))
        else:
            rvec = _node_matrix(extri, f"R_{name}", (3, 1), extri_path)
            R.append(rodrigues_to_matrix(torch.from_numpy(rvec.reshape(3))).numpy())
        t.append(_node_matrix(extri, f"T_{name}", (3, 1), extri_path).reshape(3))
    return make_rig(
        names, np.stack(K), np.stack(dist), np.stack(R), np.stack(t), sizes, str(folder), dtype
    )


def write_easymocap(rig: Rig, folder: Path) -> None:
    """Write ``folder``/intri.yml and extri.yml (EasyMocap layout, metres)."""
    rvecs = matrix_to_rodrigues(rig.R.double()).numpy()

    def intri(tmp: Path) -> None:
        fs = cv2.FileStorage(str(tmp), cv2.FILE_STORAGE_WRITE)
        fs.write("names", list(rig.names))
        for i, name in enumerate(rig.names):
            fs.write(f"K_{name}", rig.K[i].double().numpy())
            fs.write(f"dist_{name}", rig.dist[i].double().numpy().reshape(1, 5))
            fs.write(f"W_{name}", int(rig.image_sizes[i][0]))
            fs.write(f"H_{name}", int(rig.image_sizes[i][1]))
        fs.release()

    def extri(tmp: Path) -> None:
        fs = cv2.FileStorage(str(tmp), cv2.FILE_STORAGE_WRITE)
        fs.write("names", list(rig.names))
        for i, name in enumerate(rig.names):
            fs.write(f"R_{name}", rvecs[i].reshape(3, 1))
            fs.write(f"Rot_{name}", rig.R[i].double().numpy())
            fs.write(f"T_{name}", rig.t[i].double().numpy().reshape(3, 1))
        fs.release()

    atomic_write(folder / "intri.yml", intri)
    atomic_write(folder / "extri.yml", extri)


# --- anipose / Pose2Sim TOML ---------------------------------------------------------------


def read_toml(
    path: Path, translation_unit: str = "auto", dtype: torch.dtype = torch.float32
) -> Rig:
    """An anipose / Pose2Sim / FreeMoCap calibration; translations in
    ``translation_unit`` (m, cm, mm) or, with "auto", the file's
    ``[metadata] translation_unit``, else mm when the cameras stand
    :data:`MM_SPREAD` units apart or more and m otherwise (logged)."""
    scale = _unit_scale(translation_unit, path, READ_UNITS)
    data = parse_text_file(path, tomllib.loads, "TOML", tomllib.TOMLDecodeError, CalibrationError)
    tables = [(k, v) for k, v in data.items() if isinstance(v, dict) and k != "metadata"]
    if not tables:
        raise CalibrationError(path, None, "no [cam_N] table, expected one per camera")
    names, K, dist, R, t, sizes = [], [], [], [], [], []
    for key, cam in tables:
        for field in ("size", "matrix", "distortions", "rotation", "translation"):
            if field not in cam:
                raise CalibrationError(path, f"{key}.{field}", "missing")
        if cam.get("fisheye", False) is not False:
            raise CalibrationError(
                path,
                f"{key}.fisheye",
                f"{cam['fisheye']!r}: fisheye cameras are not supported, expected false "
                "(torchhmc projects OpenCV's pinhole model with k1 k2 p1 p2 k3; undistort "
                "the videos with cv2.fisheye and calibrate them as pinhole cameras)",
            )
        names.append(str(cam.get("name", key)))
        sizes.append(
            _image_size(_matrix(cam["size"], (2,), path, f"{key}.size"), path, f"{key}.size")
        )
        K.append(_matrix(cam["matrix"], (3, 3), path, f"{key}.matrix"))
        coeffs = _numbers(cam["distortions"], path, f"{key}.distortions")
        if coeffs.size not in (4, 5):
            raise CalibrationError(
                path, f"{key}.distortions", f"{coeffs.size} numbers, expected 4 or 5"
            )
        dist.append(np.pad(coeffs, (0, 5 - coeffs.size)))
        rvec = _matrix(cam["rotation"], (3,), path, f"{key}.rotation")
        R.append(rodrigues_to_matrix(torch.from_numpy(rvec)).numpy())
        t.append(_matrix(cam["translation"], (3,), path, f"{key}.translation"))
    R_all, t_all = np.stack(R), np.stack(t)
    spread = camera_spread(R_all, t_all)
    if translation_unit == "auto":
        translation_unit = _toml_unit(path, data, spread)
        scale = UNITS[translation_unit]
    low, high = PLAUSIBLE_SPREAD_M
    if not low <= spread * scale <= high:
        log.warning(
            "%s: with translation_unit=%s the cameras stand %.3g m apart, expected %g to %g m: "
            "is the unit right?",
            path,
            translation_unit,
            spread * scale,
            low,
            high,
        )
    return make_rig(
        names, np.stack(K), np.stack(dist), R_all, t_all * scale, sizes, str(path), dtype
    )


def _toml_unit(path: Path, data: dict[str, Any], spread: float) -> str:
    """The unit of a TOML file's translations: its metadata's, else guessed from ``spread``."""
    metadata = data.get("metadata")
    declared = metadata.get("translation_unit") if isinstance(metadata, dict) else None
    if declared is not None:
        _unit_scale(str(declared), path)
        return str(declared)
    unit = "mm" if spread >= MM_SPREAD else "m"
    log.info(
        "%s: translations read as %s (cameras %.4g units apart; no unit in the file, "
        "translation_unit=m|cm|mm overrides)",
        path,
        "millimetres" if unit == "mm" else "metres",
        spread,
    )
    return unit


def write_toml(rig: Rig, path: Path, translation_unit: str = "m") -> None:
    """Write an anipose / Pose2Sim calibration with translations in ``translation_unit``."""
    scale = _unit_scale(translation_unit, path)
    rvecs = matrix_to_rodrigues(rig.R.double())
    data: dict[str, Any] = {}
    for i, name in enumerate(rig.names):
        data[f"cam_{i}"] = {
            "name": name,
            "size": [int(v) for v in rig.image_sizes[i]],
            "matrix": rig.K[i].double().tolist(),
            "distortions": rig.dist[i].double().tolist(),
            "rotation": rvecs[i].tolist(),
            "translation": (rig.t[i].double() / scale).tolist(),
            "fisheye": False,
        }
    data["metadata"] = {"adjusted": False, "error": 0.0, "translation_unit": translation_unit}
    atomic_write(path, lambda tmp: tmp.write_text(tomli_w.dumps(data)))


# --- Bouguet toolbox (.cal) ----------------------------------------------------------------


def read_bouguet(
    path: Path, dtype: torch.dtype = torch.float32, image_size: tuple[int, int] = (640, 480)
) -> Rig:
    """Bouguet ``.cal`` files: one file, a folder of ``*.cal``, or a folder with CALIB/.

    The files carry no image size; PARSEC bodytrack's cameras are 640 × 480.
    """
    if path.is_dir():
        folder = path / "CALIB" if (path / "CALIB").is_dir() else path
        files = sorted(folder.glob("*.cal"))
        if not files:
            raise CalibrationError(folder, None, "no *.cal files")
    else:
        files = [path]
    names, K, dist, R, t = [], [], [], [], []
    for file in files:
        try:
            numbers = [float(v) for v in file.read_text(encoding="utf-8").split()]
        except UnicodeDecodeError:
            raise CalibrationError(file, None, "not a text file, expected 25 numbers") from None
        except ValueError as exc:
            raise CalibrationError(file, None, f"not a list of numbers ({exc})") from None
        if len(numbers) != 25:
            raise CalibrationError(
                file, None, f"{len(numbers)} numbers, expected 25 (fc, cc, alpha_c, kc, R, T, om)"
            )
        fc, cc, alpha = numbers[0:2], numbers[2:4], numbers[4]
        names.append(file.stem)
        K.append(
            np.array(
                [[fc[0], alpha * fc[0], cc[0]], [0.0, fc[1], cc[1]], [0.0, 0.0, 1.0]],
                dtype=np.float64,
            )
        )
        dist.append(np.array(numbers[5:10], dtype=np.float64))
        R.append(np.array(numbers[10:19], dtype=np.float64).reshape(3, 3))
        t.append(np.array(numbers[19:22], dtype=np.float64) * 1e-3)  # millimetres -> metres
    sizes = [image_size] * len(files)
    return make_rig(
        names, np.stack(K), np.stack(dist), np.stack(R), np.stack(t), sizes, str(path), dtype
    )


# --- Qualisys QTM (.qca.txt) --------------------------------------------------------------

#: Qualisys stores focal lengths and the principal point in sensor units: 1/64 pixel.
QUALISYS_SUBPIXELS = 64.0
#: Qualisys' camera frame to OpenCV's: a half turn about the camera's x axis
#: (Qualisys' camera looks down its -z with y up; OpenCV's down +z with y down).
_QUALISYS_TO_OPENCV = np.diag([1.0, -1.0, -1.0])


def _attributes(
    element: ElementTree.Element, keys: tuple[str, ...], source: Path, where: str
) -> list[float]:
    """The named attributes of ``element`` as finite floats (a missing or bad one refused)."""
    values = []
    for key in keys:
        raw = element.get(key)
        if raw is None:
            raise CalibrationError(source, f"{where}.{key}", "missing")
        try:
            value = float(raw)
        except ValueError:
            raise CalibrationError(
                source, f"{where}.{key}", f"got {raw!r}, expected a number"
            ) from None
        if not math.isfinite(value):
            raise CalibrationError(source, f"{where}.{key}", f"got {raw!r}, expected finite")
        values.append(value)
    return values


def read_qualisys(path: Path, dtype: torch.dtype = torch.float32) -> Rig:
    """A Qualisys QTM calibration export (``*.qca.txt``, XML), one camera per ``<camera>``.

    Per camera (named by its ``serial``):

    - ``<transform x y z r11 .. r33>``: the camera centre in the world,
      millimetres, and the rotation whose rows are Qualisys' camera axes in
      world coordinates (world-to-camera); that camera looks down its -z
      with y up, so OpenCV's ``R = diag(1, -1, -1) @ [r_ij]`` and
      ``t = -R @ centre`` (metres).
    - ``<intrinsic>``: ``focalLengthU/V``, ``centerPointU/V`` and ``skew`` in
      sensor units, 1/64 pixel of the full sensor; the principal point is
      then moved into the video window by subtracting ``fov_video``'s
      ``left`` / ``top``. ``radialDistortion1..3`` (k1, k2, k3) and
      ``tangentalDistortion1..2`` (p1, p2) are OpenCV's coefficients on
      normalised coordinates, dimensionless, taken as they are.
    - ``<fov_video left top right bottom>``: the video window, inclusive
      pixel bounds: the image is ``right - left + 1`` x ``bottom - top + 1``.
    - ``video_resolution`` on ``<camera>`` (``"540p"``, ``"720p"``; absent or
      ``"1080p"``: as calibrated): the video recorded at that many lines of
      the calibrated 1080, the camera scaled by ``lines / 1080``
      (:meth:`Rig.scaled`, as Pose2Sim's reader divides by ``1080 / res``).

    A camera with ``viewrotation`` other than 0 (a view turned in QTM) is refused.
    """
    try:
        root = ElementTree.fromstring(path.read_bytes())
    except (ElementTree.ParseError, LookupError, ValueError) as exc:
        # LookupError: an XML declaration naming an encoding Python does not know
        raise CalibrationError(
            path, None, f"not valid XML ({exc}), expected a QTM export"
        ) from None
    elements = root.findall("cameras/camera")
    if root.tag != "calibration" or not elements:
        raise CalibrationError(
            path, "cameras", "no <calibration><cameras><camera>, expected a Qualisys .qca.txt"
        )
    read = [_qualisys_camera(camera, i, path) for i, camera in enumerate(elements)]
    rig = make_rig(
        [c.name for c in read],
        np.stack([c.K for c in read]),
        np.stack([c.dist for c in read]),
        np.stack([c.R for c in read]),
        np.stack([c.t for c in read]),
        [c.size for c in read],
        str(path),
        torch.float64,
    )
    # a video recorded below the calibrated 1080p: that camera scaled (factor 1: itself)
    cameras = [rig.subset([i]).scaled(c.factor) for i, c in enumerate(read)]
    return make_rig(
        rig.names,
        torch.cat([c.K for c in cameras]),
        rig.dist,
        rig.R,
        rig.t,
        [c.image_sizes[0] for c in cameras],
        str(path),
        dtype,
    )


class _QualisysCamera(NamedTuple):
    """One ``<camera>`` in OpenCV's terms: K (3, 3) pixels of the video window, dist
    (k1, k2, p1, p2, k3), R (3, 3) world-to-camera, t (3,) metres, the video window's
    (width, height) and the video resolution's factor on the calibrated 1080p."""

    name: str
    K: np.ndarray
    dist: np.ndarray
    R: np.ndarray
    t: np.ndarray
    size: tuple[int, int]
    factor: float


def _qualisys_camera(camera: ElementTree.Element, index: int, path: Path) -> _QualisysCamera:
    """One ``<camera>`` of a QTM export, as :func:`read_qualisys` describes it."""
    name = camera.get("serial") or f"cam{index}"
    where = f"camera[{name}]"
    if camera.get("viewrotation", "0") not in ("0", "0.0"):
        raise CalibrationError(
            path,
            f"{where}.viewrotation",
            f"{camera.get('viewrotation')}: a rotated view is not supported, expected 0",
        )
    parts = {}
    for tag in ("fov_video", "intrinsic", "transform"):
        element = camera.find(tag)
        if element is None:
            raise CalibrationError(path, f"{where}.{tag}", "missing")
        parts[tag] = element
    left, top, right, bottom = _attributes(
        parts["fov_video"], ("left", "top", "right", "bottom"), path, f"{where}.fov_video"
    )
    fu, fv, cu, cv, skew = (
        v / QUALISYS_SUBPIXELS
        for v in _attributes(
            parts["intrinsic"],
            ("focalLengthU", "focalLengthV", "centerPointU", "centerPointV", "skew"),
            path,
            f"{where}.intrinsic",
        )
    )
    k1, k2, k3, p1, p2 = _attributes(
        parts["intrinsic"],
        (
            "radialDistortion1",
            "radialDistortion2",
            "radialDistortion3",
            "tangentalDistortion1",
            "tangentalDistortion2",
        ),
        path,
        f"{where}.intrinsic",
    )
    rows = _attributes(
        parts["transform"],
        (*(f"r{a}{b}" for a in "123" for b in "123"), "x", "y", "z"),
        path,
        f"{where}.transform",
    )
    rotation = _QUALISYS_TO_OPENCV @ np.asarray(rows[:9]).reshape(3, 3)
    centre = np.asarray(rows[9:]) * UNITS["mm"]
    return _QualisysCamera(
        name,
        np.array([[fu, skew, cu - left], [0.0, fv, cv - top], [0.0, 0.0, 1.0]]),
        np.array([k1, k2, p1, p2, k3]),
        rotation,
        -rotation @ centre,
        (round(right - left + 1), round(bottom - top + 1)),
        _video_resolution(camera, path, where),
    )


#: The video resolution QTM's intrinsics are calibrated at (Miqus Video: 1080p).
QUALISYS_CALIBRATED_P = 1080


def _video_resolution(camera: ElementTree.Element, source: Path, where: str) -> float:
    """The factor a camera's ``video_resolution`` (``"540p"``, ``"720p"``, ``"1080p"``,
    absent: 1080p) scales its calibrated 1080p image by."""
    raw = camera.get("video_resolution")
    if raw is None:
        return 1.0
    lines = raw[:-1] if raw.endswith("p") else ""
    if not lines.isdigit() or not 0 < int(lines) <= 4 * QUALISYS_CALIBRATED_P:
        raise CalibrationError(
            source, f"{where}.video_resolution", f"got {raw!r}, expected e.g. '1080p' or '540p'"
        )
    return int(lines) / QUALISYS_CALIBRATED_P


# --- torchhmc rig YAML (look-at) -----------------------------------------------------------


def read_rig_yaml(path: Path, dtype: torch.dtype = torch.float32) -> Rig:
    """A rig YAML file (conf/rig/*.yaml): look-at cameras or a pointer to a calibration."""
    raw = parse_text_file(path, yaml.safe_load, "YAML", yaml.YAMLError, CalibrationError)
    return rig_from_config(raw, str(path), dtype, base=path.parent)


def rig_from_config(
    raw: Any, source: str = "<rig>", dtype: torch.dtype = torch.float32, base: Path | None = None
) -> Rig:
    """A rig from a parsed rig config (a plain mapping), one of two kinds:

    - ``calibration: PATH`` (with optional ``format`` and ``translation_unit``):
      read that calibration file or folder (relative paths from ``base``);
    - ``cameras: [...]``: each with ``position`` and ``look_at`` (metres),
      ``focal_px``, optional ``principal_point``, ``distortion`` (5) and
      ``image_size`` (default: the top-level ``image_size``, else 640 × 480).
    """
    if isinstance(raw, dict) and raw.get("calibration") is not None:
        path = Path(str(raw["calibration"]))
        if base is not None and not path.is_absolute():
            path = base / path
        unit = str(raw.get("translation_unit", "auto"))
        return load_rig(path, raw.get("format"), unit, dtype)
    if not isinstance(raw, dict) or not isinstance(raw.get("cameras"), list):
        raise CalibrationError(
            source, "cameras", "missing, expected a list of cameras or a calibration path"
        )
    default_size = raw.get("image_size", [640, 480])
    names, K, dist, R, t, sizes = [], [], [], [], [], []
    for i, cam in enumerate(raw["cameras"]):
        where = f"cameras[{i}]"
        if not isinstance(cam, dict):
            raise CalibrationError(source, where, f"got {cam!r}, expected a mapping")
        for field in ("position", "look_at", "focal_px"):
            if field not in cam:
                raise CalibrationError(source, f"{where}.{field}", "missing")
        size = _matrix(cam.get("image_size", default_size), (2,), source, f"{where}.image_size")
        position = torch.from_numpy(_matrix(cam["position"], (3,), source, f"{where}.position"))
        target = torch.from_numpy(_matrix(cam["look_at"], (3,), source, f"{where}.look_at"))
        focal = _numbers(cam["focal_px"], source, f"{where}.focal_px")
        if focal.size not in (1, 2):
            raise CalibrationError(
                source, f"{where}.focal_px", f"{focal.size} numbers, expected 1 or 2"
            )
        focal = np.broadcast_to(focal, (2,))
        centre = cam.get("principal_point", [(size[0] - 1) / 2, (size[1] - 1) / 2])
        cx, cy = _matrix(centre, (2,), source, f"{where}.principal_point")
        try:
            rotation = look_at_rotation(position, target)
        except ValueError as exc:
            raise CalibrationError(source, f"{where}.look_at", str(exc)) from None
        names.append(str(cam.get("name", f"cam{i}")))
        K.append(np.array([[focal[0], 0.0, cx], [0.0, focal[1], cy], [0.0, 0.0, 1.0]]))
        dist.append(_matrix(cam.get("distortion", [0.0] * 5), (5,), source, f"{where}.distortion"))
        R.append(rotation.numpy())
        t.append((-rotation @ position).numpy())
        sizes.append((int(size[0]), int(size[1])))
    return make_rig(
        names, np.stack(K), np.stack(dist), np.stack(R), np.stack(t), sizes, source, dtype
    )
