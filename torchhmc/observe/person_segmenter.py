"""Where the person is in one image, from a pretrained pose model: MediaPipe's BlazePose.

For a recording without background plates in which the person never leaves their
spot, a background learned from the clip keeps the person in it (each pixel's
median is the person). This segmenter says, per frame and camera, where the
person is, so that the background is learned from the rest of the image
(:func:`torchhmc.observe.clip_background.learn_outside_person`,
``observe.person_segmenter``), or so that its masks are the silhouettes of every
frame (:class:`FollowedMasks`, ``observe.segmentation: person``).

The models are the ``.tflite`` files the ``mediapipe`` 0.10.14 wheel ships
(Apache 2.0; docs/observe.md), read from its installed files without importing
mediapipe, and run with LiteRT (``ai-edge-litert``): the ``segment`` extra
(``pip install 'torchhmc[segment]'`` then ``pip install --no-deps
mediapipe==0.10.14``; mediapipe's own dependencies, a second OpenCV and JAX among
them, are for its Python API, which is not used). Two steps per image, as in
MediaPipe's pose graph (modules/pose_landmark, CPU):

1. ``pose_detection.tflite`` (224 x 224, the image letterboxed, RGB in [-1, 1]):
   the most confident of 2254 SSD anchors gives the hips' centre and a point
   above the head; its score (a sigmoid) below :data:`MIN_SCORE` means no person.
2. ``pose_landmark_full.tflite`` on a square crop (256 x 256, RGB in [0, 1])
   centred on the hips, 2.5 times the hips-to-head-point distance wide and
   turned so that this direction points up (a person lying, or seen by a camera
   on its side, is upright in the crop); where its presence flag is below
   :data:`MIN_PRESENCE` there is no person, else its segmentation logits
   (256 x 256), through a sigmoid, are warped back into the image.

:meth:`PoseSegmenter.masks` segments one camera's frames of a person who stays in
place: a frame whose detection is unsure (a side view, an arm raised), or whose
crop the presence flag finds empty, takes the crop of the camera's surest
detection, where the presence flag must find the person too (MediaPipe's video
mode likewise crops a frame where the last one's person was, and falls back to
the detector when the flag says they left).

Images are (H, W, 3) uint8 BGR (grey images with equal channels work); masks
are (H, W) float32 probabilities in [0, 1] or bool.
"""

from __future__ import annotations

import importlib.metadata
import importlib.util
import logging
import math
from pathlib import Path

import cv2
import numpy as np

from torchhmc.errors import InputError

log = logging.getLogger("torchhmc")

#: The choices of ``observe.person_segmenter``: "none", or "pose" (this module).
PERSON_SEGMENTERS = ("none", "pose")
#: The wheel the models come from, and its files.
MODEL_PACKAGE = "mediapipe"
MODEL_VERSION = "0.10.14"
DETECTOR_FILE = "mediapipe/modules/pose_detection/pose_detection.tflite"
LANDMARK_FILE = "mediapipe/modules/pose_landmark/pose_landmark_full.tflite"
INSTALL = (
    f"pip install 'torchhmc[segment]' && pip install --no-deps {MODEL_PACKAGE}=={MODEL_VERSION}"
)

#: The detector's input side, pixels, and the landmark model's.
DETECTOR_SIZE = 224
LANDMARK_SIZE = 256
#: A detection less sure than this is no person (MediaPipe's pose graph: 0.5).
MIN_SCORE = 0.5
#: The crop's side, in hips-to-head-point distances (MediaPipe: 2 x 1.25).
CROP_SCALE = 2.5
#: A pixel is the person where the probability exceeds this.
THRESHOLD = 0.5
#: The landmark model's presence flag (a probability) below this: no person in the
#: crop (MediaPipe's min_tracking_confidence default).
MIN_PRESENCE = 0.5


def _anchors() -> np.ndarray:
    """(2254, 2) float32 anchor centres (x, y) in [0, 1] of the detector's SSD head:
    feature maps of strides 8, 16 and 32 (28, 14, 7 cells a side) with 2, 2 and 6
    anchors per cell (MediaPipe's SsdAnchorsCalculator for pose detection: 5 layers,
    strides 8, 16, 32, 32, 32, two anchors a layer, fixed anchor size)."""
    centres = []
    for stride, per_cell in ((8, 2), (16, 2), (32, 6)):
        cells = DETECTOR_SIZE // stride
        ys, xs = np.meshgrid(
            (np.arange(cells) + 0.5) / cells, (np.arange(cells) + 0.5) / cells, indexing="ij"
        )
        grid = np.stack([xs.ravel(), ys.ravel()], axis=1)
        centres.append(np.repeat(grid, per_cell, axis=0))
    return np.concatenate(centres).astype(np.float32)


def model_files() -> tuple[Path, Path] | None:
    """The detector's and the landmark model's files in the installed ``mediapipe``
    distribution, or None where it (or a file) is absent. Nothing is imported."""
    try:
        dist = importlib.metadata.distribution(MODEL_PACKAGE)
    except importlib.metadata.PackageNotFoundError:
        return None
    paths = tuple(Path(str(dist.locate_file(name))) for name in (DETECTOR_FILE, LANDMARK_FILE))
    if not all(p.is_file() for p in paths):
        return None
    return paths[0], paths[1]


def missing(option: str = "observe.person_segmenter", name: str = "pose") -> str | None:
    """Why the segmenter cannot run here (one line naming the extra), or None when it can."""
    lacking = []
    if importlib.util.find_spec("ai_edge_litert") is None:
        lacking.append("ai-edge-litert")
    if model_files() is None:
        lacking.append(f"{MODEL_PACKAGE} {MODEL_VERSION}'s model files")
    if not lacking:
        return None
    return (
        f"{name!r} needs the segment extra ({' and '.join(lacking)} not installed), "
        f"expected it installed: {INSTALL}"
    )


class PoseSegmenter:
    """The person's mask in one image at a time, from MediaPipe's pose models.

    threads: LiteRT's CPU threads per model. Raises :class:`InputError` naming
    ``option`` (the setting that asked for it, its value ``name``) and the extra where
    the models or the runtime are not installed. One segmenter serves one thread.
    """

    def __init__(
        self,
        threads: int = 1,
        source: str = "conf/observe/default.yaml",
        option: str = "observe.person_segmenter",
        name: str = "pose",
    ) -> None:
        why = missing(option, name)
        if why is not None:
            raise InputError(source, option, why)
        from ai_edge_litert.interpreter import Interpreter

        files = model_files()
        assert files is not None
        self._detector = Interpreter(model_path=str(files[0]), num_threads=threads)
        self._landmarks = Interpreter(model_path=str(files[1]), num_threads=threads)
        self._detector.allocate_tensors()
        self._landmarks.allocate_tensors()
        self._anchors = _anchors()
        outputs = self._detector.get_output_details()
        self._boxes, self._scores = (outputs[0]["index"], outputs[1]["index"])
        by_name = {d["name"]: d for d in self._landmarks.get_output_details()}
        # pose_landmark_full's outputs: Identity_1 the (1, 1) presence flag, a
        # probability; Identity_2 the (1, 256, 256, 1) segmentation logits.
        self._presence = by_name["Identity_1"]["index"]
        self._segmentation = by_name["Identity_2"]["index"]
        if len(self._anchors) != self._detector.get_output_details()[0]["shape"][1]:
            raise RuntimeError("pose_detection.tflite: anchors do not match its outputs")

    def detect(self, rgb: np.ndarray) -> tuple[float, np.ndarray]:
        """The most confident detection in ``rgb`` (H, W, 3) uint8 RGB: its score in
        [0, 1] and its 4 keypoints (4, 2) in image pixels (x, y): hips' centre, a
        point above the head (the body's circle), the shoulders' centre, a point
        above the head (the upper body's circle)."""
        h, w = rgb.shape[:2]
        scale = DETECTOR_SIZE / max(h, w)
        nw, nh = max(1, round(w * scale)), max(1, round(h * scale))
        ox, oy = (DETECTOR_SIZE - nw) // 2, (DETECTOR_SIZE - nh) // 2
        board = np.zeros((DETECTOR_SIZE, DETECTOR_SIZE, 3), np.float32)
        shrunk = cv2.resize(rgb, (nw, nh), interpolation=cv2.INTER_AREA)
        board[oy : oy + nh, ox : ox + nw] = shrunk.astype(np.float32) / 127.5 - 1.0
        self._detector.set_tensor(self._detector.get_input_details()[0]["index"], board[None])
        self._detector.invoke()
        raw = self._detector.get_tensor(self._boxes)[0]  # (2254, 12): box, 4 keypoints
        logits = self._detector.get_tensor(self._scores)[0, :, 0]  # (2254,)
        best = int(np.argmax(logits))
        score = 1.0 / (1.0 + math.exp(-float(np.clip(logits[best], -100.0, 100.0))))
        keypoints = raw[best, 4:12].reshape(4, 2) / DETECTOR_SIZE + self._anchors[best]
        pixels = (keypoints * DETECTOR_SIZE - np.array([ox, oy], np.float32)) / scale
        return score, pixels

    def probability(self, image: np.ndarray, hint: np.ndarray | None = None) -> np.ndarray:
        """(H, W) float32 in [0, 1]: how sure the model is that each pixel of ``image``
        (H, W, 3) uint8 BGR is the person; all 0 where none is found. ``hint``: the
        keypoints (4, 2) to crop by where the detector is unsure (:meth:`masks`)."""
        return self.followed(image, hint)[0]

    def followed(
        self, image: np.ndarray, hint: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """:meth:`probability`, and the keypoints (4, 2) of the crop the person was found
        in (None where nobody was): the next frame's ``hint`` (:class:`FollowedMasks`)."""
        rgb = np.ascontiguousarray(image[..., ::-1])
        score, keypoints = self.detect(rgb)
        crops = [keypoints] if score >= MIN_SCORE else []
        return self._first_present(rgb, crops if hint is None else [*crops, hint])

    def mask(self, image: np.ndarray) -> np.ndarray:
        """(H, W) bool: the person in ``image`` (H, W, 3) uint8 BGR."""
        return self.probability(image) > THRESHOLD

    def masks(self, images: np.ndarray) -> np.ndarray:
        """(N, H, W) bool: the person in each of one camera's frames (N, H, W, 3) uint8
        BGR, a person who stays in place: a frame whose own detection is unsure, or
        whose crop the presence flag finds empty, is cropped where the surest
        detection among them puts the person."""
        rgbs = [np.ascontiguousarray(image[..., ::-1]) for image in images]
        found = [self.detect(rgb) for rgb in rgbs]
        surest, hint = _surest(found)
        out = np.zeros(np.shape(images)[:3], bool)
        for i, (rgb, (score, keypoints)) in enumerate(zip(rgbs, found, strict=True)):
            crops = [keypoints] if score >= MIN_SCORE else []
            if hint is not None and i != surest:
                crops.append(hint)
            out[i] = self._first_present(rgb, crops)[0] > THRESHOLD
        return out

    def surest(self, images: np.ndarray) -> np.ndarray | None:
        """The keypoints (4, 2) of the surest detection in one camera's frames (N, H, W, 3)
        uint8 BGR, None where none is sure (a person who stays in place is found there)."""
        return _surest([self.detect(np.ascontiguousarray(im[..., ::-1])) for im in images])[1]

    def _first_present(
        self, rgb: np.ndarray, crops: list[np.ndarray]
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """(H, W) float32: the person probability from the first of ``crops`` (keypoints
        (4, 2), pixels) in which the presence flag finds the person, and those keypoints;
        all 0 and None if none."""
        for keypoints in crops:
            probability = self._segment(rgb, keypoints)
            if probability is not None:
                return probability, keypoints
        return np.zeros(rgb.shape[:2], np.float32), None

    def _segment(self, rgb: np.ndarray, keypoints: np.ndarray) -> np.ndarray | None:
        """(H, W) float32: the landmark model's person probability in ``rgb`` (H, W, 3)
        uint8 RGB, cropped by ``keypoints`` (4, 2) pixels; None where its presence
        flag says nobody is in the crop."""
        h, w = rgb.shape[:2]
        crop_to_image = _crop_transform(keypoints[0], keypoints[1])
        crop = cv2.warpAffine(
            rgb,
            crop_to_image,
            (LANDMARK_SIZE, LANDMARK_SIZE),
            flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
            borderMode=cv2.BORDER_CONSTANT,
        )
        tensor = (crop.astype(np.float32) / 255.0)[None]
        self._landmarks.set_tensor(self._landmarks.get_input_details()[0]["index"], tensor)
        self._landmarks.invoke()
        if float(self._landmarks.get_tensor(self._presence).ravel()[0]) < MIN_PRESENCE:
            return None
        logits = self._landmarks.get_tensor(self._segmentation)[0, ..., 0]
        inside = (1.0 / (1.0 + np.exp(-np.clip(logits, -30.0, 30.0)))).astype(np.float32)
        image_to_crop = cv2.invertAffineTransform(crop_to_image)
        return cv2.warpAffine(
            inside,
            image_to_crop,
            (w, h),
            flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
            borderMode=cv2.BORDER_CONSTANT,
            borderValue=0.0,
        )


def _surest(found: list[tuple[float, np.ndarray]]) -> tuple[int, np.ndarray | None]:
    """The index of the surest of detections ``found`` (score, keypoints) and its keypoints,
    None where it is under :data:`MIN_SCORE` or there is none."""
    if not found:
        return 0, None
    best = int(np.argmax([score for score, _ in found]))
    return best, (found[best][1] if found[best][0] >= MIN_SCORE else None)


class FollowedMasks:
    """Silhouettes from the person segmenter on every frame (``observe.segmentation:
    person``): per camera, the person's mask in each frame, cropped where the detector
    puts them or, where it is unsure or its crop is empty, where this camera last found
    them (MediaPipe's video mode follows the person the same way).

    segmenter: a :class:`PoseSegmenter` (or anything with its ``followed`` and ``surest``);
    sizes: each camera's (width, height) at the top-left of the canvas; frames (N, C, H,
    W, 3) uint8 BGR with present (N, C): frames spread over the clip whose surest
    detection per camera is the first crop to fall back on (a camera whose first frame
    the detector is unsure of). Frames must come in order for the following to help;
    any order gives masks.
    """

    def __init__(
        self,
        segmenter: PoseSegmenter,
        sizes: list[tuple[int, int]],
        frames: np.ndarray | None = None,
        present: np.ndarray | None = None,
    ) -> None:
        self.segmenter = segmenter
        self.sizes = list(sizes)
        self._last: list[np.ndarray | None] = [None] * len(self.sizes)
        if frames is not None:
            seen = np.ones(frames.shape[:2], bool) if present is None else np.asarray(present)
            for cam, (w, h) in enumerate(self.sizes):
                stack = frames[seen[:, cam], cam, :h, :w]
                if len(stack):
                    self._last[cam] = segmenter.surest(stack)

    def segment(self, images: np.ndarray, present: np.ndarray) -> np.ndarray:
        """(C, H, W) bool: the person in each camera's image of ``images`` (C, H, W, 3)
        uint8 BGR where ``present`` (C,) is True; False elsewhere and off each camera's
        own size."""
        out = np.zeros(images.shape[:3], bool)
        # One camera at a time: the models take one image per call (batch 1), and each
        # camera follows its own crop.
        for cam, (w, h) in enumerate(self.sizes):
            if not present[cam]:
                continue
            image = np.ascontiguousarray(images[cam, :h, :w])
            probability, found = self.segmenter.followed(image, self._last[cam])
            if found is not None:
                self._last[cam] = found
            out[cam, :h, :w] = probability > THRESHOLD
        return out


def _crop_transform(hips: np.ndarray, above_head: np.ndarray) -> np.ndarray:
    """(2, 3) float64 affine map from the landmark crop's pixels (u, v) to the image's
    (x, y): centred on ``hips`` (2,), side :data:`CROP_SCALE` x |above_head - hips|
    pixels, turned so that the crop's up (-v) is the image's hips-to-head direction."""
    up = np.asarray(above_head, np.float64) - np.asarray(hips, np.float64)
    length = max(float(np.linalg.norm(up)), 1.0)
    down = -up / length
    side = CROP_SCALE * length
    # Columns: the crop's u axis (down turned a quarter), its v axis (down), per crop pixel.
    rotation = np.array([[down[1], down[0]], [-down[0], down[1]]]) * side / LANDMARK_SIZE
    centre = (LANDMARK_SIZE - 1) / 2.0
    shift = np.asarray(hips, np.float64) - rotation @ np.array([centre, centre])
    return np.hstack([rotation, shift[:, None]])
