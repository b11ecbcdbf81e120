"""Open a sequence and stream its frames, camera-synchronised, one instant at a time.

Three layouts: torchhmc's own folder (torchhmc/sequence/format.py), PARSEC
bodytrack's (CAM1..CAMn/imageNNNN.bmp grey images, FG1..FGn foreground masks,
CALIB/CameraN.cal) and a bare recording folder (videos and one calibration:
torchhmc/sequence/recording.py). None is ever loaded whole: :meth:`SequenceFolder.frames`
decodes one instant of every camera at a time.
"""

from __future__ import annotations

import logging
import re
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from torchhmc.camera.calibration import load_rig
from torchhmc.camera.rig import Rig, canvas_size
from torchhmc.errors import SequenceError
from torchhmc.field_checks import number
from torchhmc.sequence import format as fmt

log = logging.getLogger("torchhmc")


@dataclass(frozen=True)
class Frame:
    """One instant of every camera.

    index: frame number from 0. images: (C, H, W, 3) uint8 BGR (grey sources
    repeat the grey value in the three channels); H, W the rig's canvas
    (:attr:`Rig.canvas_size`): cameras of different sizes each fill their own
    top-left corner of it, zeros elsewhere. present: (C,) bool, False
    where a camera has no image this instant (its image is then zeros).
    masks: (C, H, W) bool foreground masks shipped with the sequence, or None.
    skin: (C, H, W) bool ground-truth skin masks, or None.
    """

    index: int
    images: np.ndarray
    present: np.ndarray
    masks: np.ndarray | None
    skin: np.ndarray | None


#: metadata["format"] of a PARSEC bodytrack folder.
BODYTRACK_FORMAT = "parsec-bodytrack"

#: The images SequenceFolder.frames_backwards holds at once (decoded blocks): 512 MB is
#: 194 frames of three VGA cameras, 21 of four portrait HD ones. Each block's seek decodes
#: from the keyframe before it, so the larger the blocks, the less is decoded twice.
BACKWARD_BLOCK_BYTES = 512 * 2**20


@dataclass(frozen=True)
class SequenceFolder:
    """A multi-camera sequence on disk.

    rig: the cameras; fps; num_frames; colour: False for grey sources (no
    skin cue); ground_truth: joints when the sequence has them; metadata:
    the metadata.json record (or what the layout implies).
    """

    path: Path
    rig: Rig
    fps: float
    num_frames: int
    colour: bool
    ground_truth: fmt.GroundTruth | None
    metadata: dict[str, Any]
    _images: tuple[list[Path] | Path, ...]  # per camera: image files, or one video file
    _masks: tuple[list[Path], ...] | None
    _skin: tuple[list[Path], ...] | None

    def __post_init__(self) -> None:
        truth = self.ground_truth
        if truth is not None:
            source = self.path / fmt.GROUND_TRUTH
            if len(truth.joints) > self.num_frames:
                raise SequenceError(
                    source,
                    "joints",
                    f"{len(truth.joints)} frames for {self.num_frames} video frames, "
                    "expected no more than the videos",
                )
            if not np.array_equal(truth.frames, np.arange(len(truth.joints))):
                raise SequenceError(
                    source, "frames", f"expected 0..{len(truth.joints) - 1} in order (row = frame)"
                )
            if not np.isfinite(truth.joints).all():
                raise SequenceError(source, "joints", "non-finite values, expected metres")

    def check_truth_covers(self, start: int, stop: int) -> None:
        """Refuse to track frames [start, stop) past the end of a shorter ground truth
        (found now, before any work, not after the last frame)."""
        truth = self.ground_truth
        if truth is not None and stop > len(truth.joints):
            raise SequenceError(
                self.path / fmt.GROUND_TRUTH,
                "joints",
                f"{len(truth.joints)} frames of ground truth for frames {start}..{stop - 1} "
                f"of {self.num_frames}; pass frames=N with start + N <= {len(truth.joints)}",
            )

    @property
    def has_masks(self) -> bool:
        return self._masks is not None

    @property
    def has_foreground_masks(self) -> bool:
        """Masks recorded with the sequence as its own segmentation (bodytrack's FG*),
        which a tracker may observe; a rendered sequence's masks/ are ground truth."""
        return self.has_masks and self.metadata.get("format") == BODYTRACK_FORMAT

    @property
    def has_background(self) -> bool:
        """Whether the sequence has background plates (``background/``)."""
        return (self.path / fmt.BACKGROUND).is_dir()

    def background(self) -> np.ndarray | None:
        """(C, H, W, 3) uint8 background plates on the rig's canvas, when the sequence has
        them: per camera ``background/CAM.png`` (or another image suffix), or a short clip
        of the empty scene ``background/CAM.mp4`` (or another video suffix), whose
        per-pixel median over :data:`PLATE_CLIP_FRAMES` frames spread over it is the plate.
        Every camera needs one; a missing, doubled, unreadable or mis-sized plate is a
        SequenceError naming the file."""
        folder = self.path / fmt.BACKGROUND
        if not folder.is_dir():
            return None
        width, height = self.rig.canvas_size
        plates = np.zeros((self.rig.num_cameras, height, width, 3), np.uint8)
        for c, (name, (w, h)) in enumerate(zip(self.rig.names, self.rig.image_sizes, strict=True)):
            path = _plate_file(folder, name)
            plate = _read_colour(path) if path.suffix.lower() in PLATE_IMAGES else _clip_plate(path)
            if plate.shape[:2] != (h, w):
                raise SequenceError(
                    path,
                    "size",
                    f"{plate.shape[1]} x {plate.shape[0]}, expected camera {name!r}: {w} x {h}",
                )
            plates[c, :h, :w] = plate
        return plates

    def frames(
        self, start: int = 0, stop: int | None = None, masks: bool = True
    ) -> Iterator[Frame]:
        """Frames ``start`` .. ``stop - 1``, decoded one instant at a time. ``masks``:
        read the shipped foreground and skin masks (False: Frame.masks and .skin are
        None, two image reads per camera and frame saved where nothing looks at them)."""
        return self._frames(start, stop, masks, set(), set())

    def _frames(
        self, start: int, stop: int | None, masks: bool, missing: set[int], warned: set[int]
    ) -> Iterator[Frame]:
        """:meth:`frames`, warning only about the cameras not yet in ``missing`` (no
        image) and ``warned`` (a flat image), which it adds to."""
        stop = self.num_frames if stop is None else min(stop, self.num_frames)
        sizes = self.rig.image_sizes
        width, height = self.rig.canvas_size
        captures = [
            _open_video(source, start) if isinstance(source, Path) else None
            for source in self._images
        ]
        try:
            for index in range(start, stop):
                images = np.zeros((len(sizes), height, width, 3), np.uint8)
                present = np.zeros(len(sizes), bool)
                for c, source in enumerate(self._images):
                    image = _next_image(captures[c], source, index)
                    if image is None and c not in missing:
                        missing.add(c)
                        log.warning(
                            "%s: camera %s, frame %d: no image could be read (a damaged or "
                            "short video); that camera is left out where it has none "
                            "(warned once per camera; counted in metrics.json: missing_images)",
                            self.path,
                            self.rig.names[c],
                            index,
                        )
                    if image is not None:
                        if image.shape[:2] != (sizes[c][1], sizes[c][0]):
                            raise SequenceError(
                                source if isinstance(source, Path) else source[index],
                                "size",
                                f"image {image.shape[1]}x{image.shape[0]} at frame {index}, "
                                f"calibration says {sizes[c][0]}x{sizes[c][1]}",
                            )
                        images[c, : image.shape[0], : image.shape[1]] = image
                        present[c] = True
                        if c not in warned and _blank(image):
                            warned.add(c)
                            log.warning(
                                "%s: camera %s, frame %d: the image is one flat colour "
                                "(white, black or empty); nothing can be tracked in it "
                                "(warned once per camera)",
                                self.path,
                                self.rig.names[c],
                                index,
                            )
                yield Frame(
                    index,
                    images,
                    present,
                    _read_masks(self._masks, index, sizes) if masks else None,
                    _read_masks(self._skin, index, sizes) if masks else None,
                )
        finally:
            for capture in captures:
                if capture is not None:
                    capture.release()

    def frames_backwards(
        self, start: int = 0, stop: int | None = None, masks: bool = True, block: int | None = None
    ) -> Iterator[Frame]:
        """Frames ``stop - 1`` down to ``start``: videos decode only forwards, so blocks
        of ``block`` frames are decoded with :meth:`frames` (a seek to each block's
        first frame), last block first, and handed out last frame first. ``block``
        None: as many frames as fit in BACKWARD_BLOCK_BYTES of images (at least 1)."""
        stop = self.num_frames if stop is None else min(stop, self.num_frames)
        if block is None:
            width, height = self.rig.canvas_size
            frame_bytes = len(self.rig.image_sizes) * width * height * 3
            block = max(1, BACKWARD_BLOCK_BYTES // max(1, frame_bytes))
        if block < 1:
            raise ValueError(f"block {block}, expected an integer >= 1")
        end, missing, warned = stop, set[int](), set[int]()  # each camera warned once
        while end > start:
            first = max(start, end - block)
            yield from reversed(list(self._frames(first, end, masks, missing, warned)))
            end = first

    def frames_at(self, indices: Sequence[int]) -> Iterator[Frame]:
        """The frames ``indices`` (ascending, unique, each in [0, num_frames)), decoded
        one instant at a time: a run of neighbours is read in one pass, a gap is
        jumped over by seeking (as :meth:`frames` does to reach its ``start``)."""
        wanted = [int(i) for i in indices]
        if wanted != sorted(set(wanted)) or any(not 0 <= i < self.num_frames for i in wanted):
            raise ValueError(
                f"frame indices {wanted}: expected ascending, unique, in [0, {self.num_frames})"
            )
        first = 0
        for k in range(1, len(wanted) + 1):
            if k == len(wanted) or wanted[k] != wanted[k - 1] + 1:
                yield from self.frames(wanted[first], wanted[k - 1] + 1)
                first = k


class MissingImages:
    """Per camera, how many frames had no image (``Frame.present`` False: a frame the
    video could not decode, a missing file): the count a run reports, in its log and
    its metrics, so that a camera dropped silently is never a normal-looking run."""

    def __init__(self, names: Sequence[str]) -> None:
        self.names = tuple(names)
        self.frames = 0
        self._counts = np.zeros(len(self.names), np.int64)

    def add(self, frame: Frame) -> None:
        """Count the cameras without an image in ``frame``."""
        self.frames += 1
        self._counts += ~np.asarray(frame.present, bool)

    @property
    def counts(self) -> dict[str, int]:
        """camera name -> frames without an image (every camera, zeros included)."""
        return {n: int(c) for n, c in zip(self.names, self._counts, strict=True)}

    def report(self, where: str | Path) -> None:
        """One warning naming each camera that missed images, if any did."""
        missed = {n: c for n, c in self.counts.items() if c}
        if missed:
            log.warning(
                "%s: frames without an image: %s of %d (tracked without those cameras there)",
                where,
                ", ".join(f"{n} {c}" for n, c in missed.items()),
                self.frames,
            )


def open_sequence(path: str | Path) -> SequenceFolder:
    """A torchhmc sequence folder, a bodytrack folder or a recording folder (videos
    and one calibration), checked for consistency."""
    path = Path(path)
    if not path.is_dir():
        raise SequenceError(path, "data", "no such folder" + fmt.unfinished_hint(path))
    if (path / "CALIB").is_dir() and any(path.glob("CAM*")):
        return _open_bodytrack(path)
    if not (path / fmt.METADATA).exists() and not fmt.unfinished_hint(path):
        from torchhmc.sequence.recording import looks_like_recording, open_recording

        if looks_like_recording(path):
            return open_recording(path)
    return _open_torchhmc(path)


def _open_torchhmc(path: Path) -> SequenceFolder:
    meta = fmt.read_metadata(path)
    rig = load_rig(path / fmt.CALIBRATION, format="easymocap")
    if list(rig.names) != list(meta["cameras"]):
        raise SequenceError(
            path / fmt.METADATA,
            "cameras",
            f"{meta['cameras']} but calibration has {list(rig.names)}",
        )
    try:
        count = int(meta["num_frames"])
    except (TypeError, ValueError):
        raise SequenceError(
            path / fmt.METADATA, "num_frames", f"got {meta['num_frames']!r}, expected an integer"
        ) from None
    if count < 1:
        raise SequenceError(path / fmt.METADATA, "num_frames", f"got {count}, expected >= 1")
    if meta["video"] not in ("mp4", "png"):
        raise SequenceError(
            path / fmt.METADATA, "video", f"got {meta['video']!r}, expected mp4 or png"
        )
    images: list[list[Path] | Path] = []
    for name in rig.names:
        if meta["video"] == "mp4":
            video = path / fmt.VIDEO / f"{name}.mp4"
            if not video.is_file():
                raise SequenceError(video, None, "missing video file")
            frames, size, _ = probe_video(video)
            if frames != count:
                raise SequenceError(video, "frames", f"{frames} frames, metadata says {count}")
            expected = rig.image_sizes[rig.names.index(name)]
            if size != tuple(expected):
                raise SequenceError(
                    video,
                    "size",
                    f"{size[0]}x{size[1]}, calibration says {expected[0]}x{expected[1]}",
                )
            images.append(video)
        else:
            files = sorted((path / fmt.FRAMES / name).glob("*.png"))
            if len(files) != count:
                raise SequenceError(
                    path / fmt.FRAMES / name,
                    "frames",
                    f"{len(files)} images, metadata says {count}",
                )
            first = cv2.imread(str(files[0]), cv2.IMREAD_UNCHANGED)
            expected = rig.image_sizes[rig.names.index(name)]
            if first is None:
                raise SequenceError(files[0], None, "unreadable image")
            if (first.shape[1], first.shape[0]) != tuple(expected):
                raise SequenceError(
                    files[0],
                    "size",
                    f"{first.shape[1]}x{first.shape[0]}, calibration says "
                    f"{expected[0]}x{expected[1]}",
                )
            images.append(files)
    truth = (
        fmt.read_ground_truth(path / fmt.GROUND_TRUTH)
        if (path / fmt.GROUND_TRUTH).is_file()
        else None
    )
    fps = meta["fps"]
    if not number(above=0, below=1e4).accepts(fps):
        raise SequenceError(path / fmt.METADATA, "fps", f"got {fps!r}, expected a number > 0")
    return SequenceFolder(
        path=path,
        rig=rig,
        fps=float(fps),
        num_frames=count,
        colour=bool(meta.get("colour", True)),
        ground_truth=truth,
        metadata=meta,
        _images=tuple(images),
        _masks=_mask_lists(path / fmt.MASKS, rig.names, count),
        _skin=_mask_lists(path / fmt.SKIN, rig.names, count),
    )


def _open_bodytrack(path: Path) -> SequenceFolder:
    rig = load_rig(path / "CALIB", format="bouguet")
    cameras = sorted((p for p in path.glob("CAM*") if p.is_dir()), key=lambda p: _number(p.name))
    if len(cameras) != rig.num_cameras:
        raise SequenceError(
            path, "CAM*", f"{len(cameras)} camera folders for {rig.num_cameras} .cal files"
        )
    images = [
        sorted(folder.glob("image*.bmp"), key=lambda p: _number(p.stem)) for folder in cameras
    ]
    counts = {folder.name: len(files) for folder, files in zip(cameras, images, strict=True)}
    if len(set(counts.values())) != 1:
        raise SequenceError(path, "CAM*", f"cameras with different frame counts: {counts}")
    count = next(iter(counts.values()))
    masks = []
    for folder in cameras:
        fg = path / folder.name.replace("CAM", "FG")
        masks.append(
            sorted(fg.glob("image*.bmp"), key=lambda p: _number(p.stem)) if fg.is_dir() else []
        )
    has_masks = all(len(m) == count for m in masks)
    return SequenceFolder(
        path=path,
        rig=rig,
        fps=25.0,
        num_frames=count,
        colour=False,
        ground_truth=None,
        metadata={"format": BODYTRACK_FORMAT, "cameras": list(rig.names), "num_frames": count},
        _images=tuple(images),
        _masks=tuple(masks) if has_masks else None,
        _skin=None,
    )


def _blank(image: np.ndarray) -> bool:
    """A flat image: every pixel of a coarse grid within 2 grey levels (white, black, empty)."""
    grid = image[::8, ::8]
    return int(grid.max()) - int(grid.min()) <= 2


def _number(name: str) -> int:
    digits = re.findall(r"\d+", name)
    return int(digits[-1]) if digits else -1


def _mask_lists(folder: Path, names: tuple[str, ...], count: int) -> tuple[list[Path], ...] | None:
    if not folder.is_dir():
        return None
    lists = tuple(sorted((folder / name).glob("*.png")) for name in names)
    for name, files in zip(names, lists, strict=True):
        if len(files) != count:
            raise SequenceError(folder / name, "frames", f"{len(files)} masks for {count} frames")
    return lists


def _open_video(path: Path, start: int) -> cv2.VideoCapture:
    capture = cv2.VideoCapture(str(path))
    if not capture.isOpened():
        raise SequenceError(path, None, "OpenCV cannot open this video")
    if start:
        capture.set(cv2.CAP_PROP_POS_FRAMES, start)
    return capture


#: What a background plate may be: an image of the empty scene, or a short clip of it.
PLATE_IMAGES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")
PLATE_CLIPS = (".mp4", ".avi", ".mkv", ".mov")
#: Frames of a plate clip, spread evenly over it, whose per-pixel median is the plate.
PLATE_CLIP_FRAMES = 25


def _plate_file(folder: Path, name: str) -> Path:
    """Camera ``name``'s one plate in ``folder``: NAME.png (an image) or NAME.mp4 (a clip)."""
    found = sorted(
        p
        for p in folder.iterdir()
        if p.stem == name and p.suffix.lower() in PLATE_IMAGES + PLATE_CLIPS and p.is_file()
    )
    if len(found) != 1:
        what = [p.name for p in found] if found else "none"
        raise SequenceError(
            folder,
            "plate",
            f"{what} for camera {name!r}, expected one: {name}.png (the empty scene) "
            f"or {name}.mp4 (a short clip of it), for every camera (or no "
            f"{fmt.BACKGROUND}/ folder: the background is then learned from the recording)",
        )
    return found[0]


def _clip_plate(path: Path, count: int = PLATE_CLIP_FRAMES) -> np.ndarray:
    """(H, W, 3) uint8 the per-pixel median of ``count`` frames spread evenly over the
    clip ``path`` (all of a shorter one): a passer-by or flicker in a few frames of the
    empty scene's clip is left out of the plate."""
    capture = _open_video(path, 0)
    try:
        total = int(capture.get(cv2.CAP_PROP_FRAME_COUNT))
        wanted = set(np.rint(np.linspace(0, max(total - 1, 0), count)).astype(int).tolist())
        frames: list[np.ndarray] = []
        index = 0
        while index <= max(wanted):
            ok, image = capture.read()
            if not ok:
                break
            if index in wanted:
                frames.append(image)
            index += 1
    finally:
        capture.release()
    if not frames:
        raise SequenceError(path, None, "no frame could be read from this plate clip")
    return np.median(np.stack(frames), axis=0).round().astype(np.uint8)


def _read_colour(path: Path) -> np.ndarray:
    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if image is None:
        raise SequenceError(path, None, "unreadable image")
    return cv2.cvtColor(image, cv2.COLOR_GRAY2BGR) if image.ndim == 2 else image[..., :3]


def _next_image(
    capture: cv2.VideoCapture | None, source: list[Path] | Path, index: int
) -> np.ndarray | None:
    if capture is not None:
        ok, image = capture.read()
        return image if ok else None
    assert isinstance(source, list)
    if index >= len(source) or not source[index].exists():
        return None
    return _read_colour(source[index])


def _read_masks(
    lists: tuple[list[Path], ...] | None, index: int, sizes: tuple[tuple[int, int], ...]
) -> np.ndarray | None:
    if lists is None:
        return None
    width, height = canvas_size(sizes)
    masks = np.zeros((len(lists), height, width), bool)
    for c, files in enumerate(lists):
        image = cv2.imread(str(files[index]), cv2.IMREAD_GRAYSCALE)
        if image is None:
            raise SequenceError(files[index], None, "unreadable mask")
        if image.shape != (sizes[c][1], sizes[c][0]):
            raise SequenceError(
                files[index],
                "size",
                f"{image.shape[1]}x{image.shape[0]}, expected {sizes[c][0]}x{sizes[c][1]}",
            )
        masks[c, : image.shape[0], : image.shape[1]] = image > 127
    return masks


def probe_video(video: Path) -> tuple[int, tuple[int, int], float | None]:
    """(frame count, (width, height) pixels, fps or None where the file has none) of
    a video file; a file OpenCV cannot open or that holds no frames is refused."""
    capture = cv2.VideoCapture(str(video))
    try:
        if not capture.isOpened():
            raise SequenceError(video, None, "OpenCV cannot open this video")
        count = int(capture.get(cv2.CAP_PROP_FRAME_COUNT))
        size = (
            int(capture.get(cv2.CAP_PROP_FRAME_WIDTH)),
            int(capture.get(cv2.CAP_PROP_FRAME_HEIGHT)),
        )
        fps = float(capture.get(cv2.CAP_PROP_FPS))
    finally:
        capture.release()
    if count <= 0 or min(size) <= 0:
        raise SequenceError(
            video, None, f"{count} frames of {size[0]} x {size[1]}, expected a video"
        )
    return count, size, fps if fps > 0 else None
