"""A bare recording folder as a sequence: one video per camera and one calibration.

```
DIR/
  cam01.mp4 ...          one video per camera (.mp4 .avi .mkv .mov), or
  cam01/000001.png ...   one folder of images per camera (.png .jpg .jpeg .bmp .tif)
  Calib.toml             one calibration: Pose2Sim / anipose / FreeMoCap TOML, or
  intri.yml extri.yml    EasyMocap's pair, or
  *.cal | CALIB/*.cal    Bouguet files, one per camera (their image size: the videos')
  background/CAM.png     optional: the empty scene per camera
```

Videos are matched to the calibration's cameras by name (file stem = camera
name); else, when the counts agree, in sorted order (numbers compared as
numbers: cam2 before cam10), logged; else the folder is refused with both
lists. The frame rate is the videos'; videos of unequal length are cut to the
shortest, with a note. A recording has no ground truth and no masks.
"""

from __future__ import annotations

import logging
import re
from pathlib import Path
from typing import Any

import cv2

from torchhmc.camera.calibration import load_rig, read_bouguet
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
_NOT_CAMERAS = {fmt.BACKGROUND, "CALIB", "calibration"}


def natural_key(name: str) -> list[Any]:
    """Sort key comparing digit runs as numbers: cam2 < cam10."""
    return [int(part) if part.isdigit() else part.lower() for part in re.split(r"(\d+)", name)]


def _images_in(folder: Path) -> list[Path]:
    files = [p for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES]
    return sorted(files, key=lambda p: natural_key(p.name))


def looks_like_recording(path: Path) -> bool:
    """Whether ``path`` holds a video or a calibration a recording folder would."""
    return any(
        p.suffix.lower() in (*VIDEO_SUFFIXES, ".toml", ".cal") or p.name == "intri.yml"
        for p in path.iterdir()
    )


def _calibration(path: Path) -> tuple[Path, str]:
    """The folder's one calibration: (path to read, format)."""
    found: list[tuple[Path, str]] = []
    found += [(p, "toml") for p in sorted(path.glob("*.toml"))]
    if (path / "intri.yml").is_file() or (path / "extri.yml").is_file():
        found.append((path, "easymocap"))
    if any(path.glob("*.cal")):
        found.append((path, "bouguet"))
    elif (path / "CALIB").is_dir() and any((path / "CALIB").glob("*.cal")):
        found.append((path / "CALIB", "bouguet"))
    if len(found) != 1:
        what = [f"{p.name if p != path else 'intri.yml + extri.yml'} ({f})" for p, f in found]
        raise SequenceError(
            path,
            "calibration",
            f"{len(found)} calibrations {what}, expected one: a Pose2Sim/anipose .toml, "
            "EasyMocap intri.yml + extri.yml, or Bouguet .cal files",
        )
    return found[0]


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
    """Camera name -> its source: by name, else by sorted order when the counts agree."""
    if set(names) == set(sources):
        return {name: sources[name] for name in names}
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
    sources = _camera_sources(path)
    probes = {key: _probe(source) for key, source in sources.items()}
    first_size = probes[next(iter(probes))][1]
    rig = _read_rig(calibration, format, first_size)
    matched = _match(path, rig.names, sources)
    by_source = {source: key for key, source in sources.items()}
    counts, rates = {}, {}
    for name, size in zip(rig.names, rig.image_sizes, strict=True):
        source = matched[name]
        count, found, fps = probes[by_source[source]]
        if found != tuple(size):
            raise SequenceError(
                source,
                "size",
                f"{found[0]} x {found[1]} images, but the calibration's camera {name!r} is "
                f"{size[0]} x {size[1]}, expected the calibrated size",
            )
        counts[name] = count
        if fps is not None:
            rates[name] = fps
    if rates and max(rates.values()) - min(rates.values()) > 0.01 * max(rates.values()):
        raise SequenceError(
            path, "fps", f"the videos' frame rates differ: {rates}, expected one rate"
        )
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
