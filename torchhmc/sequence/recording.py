"""A bare recording folder as a sequence: one video per camera and one calibration.

```
DIR/
  cam01.mp4 ...          one video per camera (.mp4 .avi .mkv .mov), or
  cam01/000001.png ...   one folder of images per camera (.png .jpg .jpeg .bmp .tif)
  Calib.toml             one calibration: Pose2Sim / anipose / FreeMoCap TOML, or
  intri.yml extri.yml    EasyMocap's pair, or
  *.cal | CALIB/*.cal    Bouguet files, one per camera (their image size: the videos'), or
  Calib.qca.txt          a Qualisys QTM export
  background/CAM.png     optional: the empty scene per camera
```

Pose2Sim's project layout is the same with the videos in ``videos/`` and the
calibration in ``calibration/``; a TOML with no camera table (Pose2Sim's
``Config.toml``) is not a calibration.

Videos are matched to the calibration's cameras by name (file stem = camera
name); else, when the counts agree, in sorted order (numbers compared as
numbers: cam2 before cam10), logged; else the folder is refused with both
lists. The frame rate is the videos'; videos of unequal length are cut to the
shortest, with a note. A recording has no ground truth and no masks.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import re
from pathlib import Path
from typing import Any

import cv2
import tomllib

from torchhmc.camera.calibration import QUALISYS_SUFFIXES, load_rig, read_bouguet
from torchhmc.camera.rig import Rig
from torchhmc.errors import SequenceError
from torchhmc.sequence import format as fmt
from torchhmc.sequence.loader import SequenceFolder, probe_video

log = logging.getLogger("torchhmc")

VIDEO_SUFFIXES = (".mp4", ".avi", ".mkv", ".mov")
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")
#: The rate of a recording made only of image folders (they carry none).
IMAGE_FOLDER_FPS = 25.0
#: Sub-folders that are not cameras.
_NOT_CAMERAS = {fmt.BACKGROUND, "CALIB", "calibration", "videos"}
#: Pose2Sim's project layout: the videos and the calibration in these sub-folders.
VIDEO_FOLDER, CALIBRATION_FOLDER = "videos", "calibration"


def natural_key(name: str) -> list[Any]:
    """Sort key comparing digit runs as numbers: cam2 < cam10."""
    return [int(part) if part.isdigit() else part.lower() for part in re.split(r"(\d+)", name)]


def _images_in(folder: Path) -> list[Path]:
    files = [p for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES]
    return sorted(files, key=lambda p: natural_key(p.name))


def _is_qualisys(path: Path) -> bool:
    return path.name.lower().endswith(QUALISYS_SUFFIXES)


def looks_like_recording(path: Path) -> bool:
    """Whether ``path`` holds a video or a calibration a recording folder would
    (itself, or in Pose2Sim's ``videos/`` and ``calibration/``)."""
    folders = [path, path / VIDEO_FOLDER, path / CALIBRATION_FOLDER]
    return any(
        p.suffix.lower() in (*VIDEO_SUFFIXES, ".toml", ".cal")
        or p.name == "intri.yml"
        or _is_qualisys(p)
        for folder in folders
        if folder.is_dir()
        for p in folder.iterdir()
    )


def _is_calibration_toml(path: Path) -> bool:
    """False for a TOML that parses and holds no camera table (a table with a
    ``matrix``), as Pose2Sim's Config.toml; a TOML that does not parse counts,
    so that its reader names what is wrong with it."""
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, tomllib.TOMLDecodeError):
        return True
    return any(isinstance(v, dict) and "matrix" in v for v in data.values())


def calibration_folder(path: Path) -> Path:
    """Where a recording's calibration lies: Pose2Sim's ``calibration/`` when it holds
    files, else the folder itself."""
    sub = path / CALIBRATION_FOLDER
    if sub.is_dir() and any(p.is_file() for p in sub.iterdir()):
        return sub
    return path


def _calibration(path: Path) -> tuple[Path, str]:
    """The recording's one calibration: (path to read, format)."""
    folder = calibration_folder(path)
    found: list[tuple[Path, str]] = []
    found += [(p, "toml") for p in sorted(folder.glob("*.toml")) if _is_calibration_toml(p)]
    found += [(p, "qualisys") for p in sorted(folder.iterdir()) if _is_qualisys(p)]
    if (folder / "intri.yml").is_file() or (folder / "extri.yml").is_file():
        found.append((folder, "easymocap"))
    if any(folder.glob("*.cal")):
        found.append((folder, "bouguet"))
    elif (folder / "CALIB").is_dir() and any((folder / "CALIB").glob("*.cal")):
        found.append((folder / "CALIB", "bouguet"))
    if len(found) != 1:
        what = [f"{p.name if p != folder else 'intri.yml + extri.yml'} ({f})" for p, f in found]
        seen = sorted(
            p.name
            for p in folder.iterdir()
            if p.is_file() and p.suffix.lower() not in VIDEO_SUFFIXES and not p.name.startswith(".")
        )
        saw = f"; {folder} holds {seen}" if not found else ""
        raise SequenceError(
            folder,
            "calibration",
            f"{len(found)} calibrations {what}{saw}, expected one: a Pose2Sim/anipose .toml "
            "(with [cam_N] tables), EasyMocap intri.yml + extri.yml, Bouguet .cal files or a "
            "Qualisys .qca.txt",
        )
    return found[0]


def video_folder(path: Path) -> Path:
    """Where a recording's videos lie: Pose2Sim's ``videos/`` when it exists, else the folder."""
    sub = path / VIDEO_FOLDER
    return sub if sub.is_dir() else path


def _camera_sources(path: Path) -> dict[str, Path]:
    """Per source name (a video's stem or a folder's name): the video or the image folder."""
    sources: dict[str, Path] = {}
    for item in sorted(path.iterdir(), key=lambda p: natural_key(p.name)):
        if item.name.startswith("."):
            continue
        if item.is_file() and item.suffix.lower() in VIDEO_SUFFIXES:
            key = item.stem
        elif item.is_dir() and item.name not in _NOT_CAMERAS and _images_in(item):
            key = item.name
        else:
            continue
        if key in sources:
            raise SequenceError(
                path, "videos", f"two sources named {key!r}: {sources[key].name}, {item.name}"
            )
        sources[key] = item
    if not sources:
        raise SequenceError(
            path,
            "videos",
            f"none, expected one video ({', '.join(VIDEO_SUFFIXES)}) or image folder per camera",
        )
    return sources


def _match(path: Path, names: tuple[str, ...], sources: dict[str, Path]) -> dict[str, Path]:
    """Camera name -> its source: by name (cameras without a video left out, with a
    warning), else by sorted order when the counts agree."""
    if set(names) == set(sources):
        return {name: sources[name] for name in names}
    if set(sources) < set(names):  # every video named after a camera, some cameras without
        log.warning(
            "%s: the calibration's cameras %s have no video and are left out (a calibration "
            "of more cameras than were filmed, as Qualisys' marker cameras)",
            path,
            [name for name in names if name not in sources],
        )
        return {name: sources[name] for name in names if name in sources}
    if len(names) == len(sources):
        cameras = sorted(names, key=natural_key)
        stems = sorted(sources, key=natural_key)
        pairs = {camera: sources[stem] for camera, stem in zip(cameras, stems, strict=True)}
        log.info(
            "%s: video names are not the camera names; matched in sorted order: %s",
            path,
            ", ".join(f"{camera} <- {pairs[camera].name}" for camera in cameras),
        )
        return {name: pairs[name] for name in names}
    raise SequenceError(
        path,
        "videos",
        f"{len(sources)} videos {sorted(sources, key=natural_key)} for {len(names)} cameras "
        f"{list(names)}, expected one video per camera, named after it",
    )


def _probe(source: Path) -> tuple[int, tuple[int, int], float | None]:
    """(frame count, (width, height), fps or None) of a video or an image folder."""
    if source.is_dir():
        files = _images_in(source)
        first = cv2.imread(str(files[0]), cv2.IMREAD_UNCHANGED)
        if first is None:
            raise SequenceError(files[0], None, "unreadable image")
        return len(files), (int(first.shape[1]), int(first.shape[0])), None
    return probe_video(source)


#: A video at most this share of its calibrated size narrower and shorter may be the
#: calibrated image cropped at the right and bottom edges (a Qualisys 1088 x 1920
#: field of view recorded as 1080 x 1920 video).
CROP_SHARE = 0.02


def _video_size(
    source: Path,
    name: str,
    calibrated: tuple[int, int],
    found: tuple[int, int],
    principal: tuple[float, float],
) -> tuple[int, int]:
    """The image size of camera ``name`` whose video ``source`` is ``found`` (w, h) pixels.

    The calibrated size, or one a few pixels smaller (at most :data:`CROP_SHARE`
    of each side) read as the calibrated image cropped at the right and bottom
    edges, which keeps pixel coordinates and so the intrinsics, when the
    principal point (cx, cy) lies in the central half of the video's image
    (logged). Anything else is refused in one line."""
    if found == calibrated:
        return calibrated
    (w, h), (fw, fh), (cx, cy) = calibrated, found, principal
    most = (math.floor(CROP_SHARE * w), math.floor(CROP_SHARE * h))
    cropped = 0 <= w - fw <= most[0] and 0 <= h - fh <= most[1]
    central = fw / 4 <= cx <= 3 * fw / 4 and fh / 4 <= cy <= 3 * fh / 4
    if not (cropped and central):
        raise SequenceError(
            source,
            "size",
            f"{fw} x {fh} images, but the calibration's camera {name!r} is {w} x {h}, expected "
            f"the calibrated size, or one cropped by at most {most[0]} x {most[1]} px at the "
            f"right and bottom edges with the principal point ({cx:.1f}, {cy:.1f}) in the "
            "central half of the video's image",
        )
    log.info(
        "%s: %d x %d images for the calibration's %d x %d (camera %r): read as the calibrated "
        "image cropped by %d px at the right edge and %d px at the bottom (pixel coordinates and "
        "the principal point (%.1f, %.1f) kept)",
        source, fw, fh, w, h, name, w - fw, h - fh, cx, cy,
    )  # fmt: skip
    return found


def _read_rig(calibration: Path, format: str, size: tuple[int, int]) -> Rig:
    if format == "bouguet":  # the .cal files carry no image size: the videos'
        return read_bouguet(calibration, image_size=size)
    return load_rig(calibration, format=format)


def open_recording(path: str | Path) -> SequenceFolder:
    """A recording folder (module docstring) as a :class:`SequenceFolder` without ground truth.

    Raises SequenceError (or CalibrationError) naming the folder or file and
    what was expected: no or several calibrations, videos that match no
    camera, a video whose size is not its camera's, unequal frame rates.
    """
    path = Path(path)
    calibration, format = _calibration(path)
    sources = _camera_sources(video_folder(path))
    probes = {key: _probe(source) for key, source in sources.items()}
    first_size = probes[next(iter(probes))][1]
    rig = _read_rig(calibration, format, first_size)
    matched = _match(path, rig.names, sources)
    if len(matched) < rig.num_cameras:
        rig = rig.subset([rig.names.index(name) for name in matched])
    by_source = {source: key for key, source in sources.items()}
    counts, rates, sizes = {}, {}, []
    for c, (name, size) in enumerate(zip(rig.names, rig.image_sizes, strict=True)):
        source = matched[name]
        count, found, fps = probes[by_source[source]]
        principal = (float(rig.K[c, 0, 2]), float(rig.K[c, 1, 2]))
        sizes.append(_video_size(source, name, tuple(size), found, principal))
        counts[name] = count
        if fps is not None:
            rates[name] = fps
    if rates and max(rates.values()) - min(rates.values()) > 0.01 * max(rates.values()):
        raise SequenceError(
            path, "fps", f"the videos' frame rates differ: {rates}, expected one rate"
        )
    rig = dataclasses.replace(rig, image_sizes=tuple(sizes))
    fps = max(rates.values()) if rates else IMAGE_FOLDER_FPS
    if not rates:
        log.info("%s: image folders carry no frame rate; %g fps assumed", path, fps)
    shortest = min(counts.values())
    if len(set(counts.values())) > 1:
        log.warning(
            "%s: the videos' lengths differ (%s frames): cut to the shortest, %d",
            path,
            ", ".join(f"{name} {n}" for name, n in counts.items()),
            shortest,
        )
    images: list[list[Path] | Path] = [
        _images_in(matched[name]) if matched[name].is_dir() else matched[name] for name in rig.names
    ]
    metadata = {
        "format": "recording",
        "cameras": list(rig.names),
        "num_frames": shortest,
        "fps": fps,
        "calibration": str(calibration),
        "sources": {name: matched[name].name for name in rig.names},
        "frame_counts": counts,
    }
    return SequenceFolder(
        path=path,
        rig=rig,
        fps=fps,
        num_frames=shortest,
        colour=True,
        ground_truth=None,
        metadata=metadata,
        _images=tuple(images),
        _masks=None,
        _skin=None,
    )
