"""Make a synthetic multi-camera sequence from a recorded or built-in motion.

The one place that joins motion (readers, resampling, joint maps,
retargeting), render (person, scene, frames) and sequence (the folder
writer). Ground truth is the recording's own joints mapped to the evaluation
joints; the fitted model poses are stored beside it, marked as a fit, for
initialising trackers and for the residual report.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from torchhmc.body.spec import BodySpec
from torchhmc.camera.rig import Rig
from torchhmc.errors import InputError
from torchhmc.motion.builtin import BUILTIN_MOTIONS, builtin_motion
from torchhmc.motion.readers import read_motion
from torchhmc.motion.resample import resample, resampled_length
from torchhmc.motion.retarget import retarget
from torchhmc.motion.skeleton_map import (
    MAPPED_JOINTS,
    auto_skeleton_map,
    load_skeleton_map,
    map_joints,
)
from torchhmc.render.person import JOINTS, make_person
from torchhmc.render.presets import RenderKnobs
from torchhmc.render.renderer import render_sequence
from torchhmc.render.scene import make_scene
from torchhmc.sequence.format import GroundTruth
from torchhmc.sequence.writer import SequenceWriter

log = logging.getLogger("torchhmc")

DEFAULT_BUILTIN_SECONDS = 10.0
#: Longest sequence made (seconds) and highest frame rate: a typo such as
#: seconds=1e6 is refused at once instead of asking for gigabytes.
MAX_SECONDS = 3600.0
MAX_FPS = 1000.0


@dataclass(frozen=True)
class SynthesisResult:
    """Where the sequence went and what it holds."""

    path: Path
    num_frames: int
    fps: float
    residual_mm: float | None
    seconds_taken: float


def load_joints(
    motion: str,
    spec: BodySpec,
    fps: float,
    start_s: float,
    seconds: float | None,
    seed: int,
    skeleton: str | None = None,
    skeleton_map: str = "auto",
) -> tuple[np.ndarray, dict[str, Any]]:
    """The motion's 18 mapped joints (T, 18, 3), metres, in :data:`MAPPED_JOINTS` order,
    resampled to ``fps`` and cut to [start_s, start_s + seconds); plus provenance."""
    path = Path(motion)
    for key, value, limit in (("fps", fps, MAX_FPS), ("seconds", seconds, MAX_SECONDS)):
        if value is not None and not 0 < value <= limit:
            raise InputError(motion, key, f"got {value:g}, expected > 0 and <= {limit:g}")
    if not 0 <= start_s <= MAX_SECONDS:
        raise InputError(motion, "start", f"got {start_s:g} s, expected 0 to {MAX_SECONDS:g}")
    if not path.exists() and motion in BUILTIN_MOTIONS:
        length = DEFAULT_BUILTIN_SECONDS if seconds is None else seconds
        recorded = builtin_motion(spec, motion, start_s + length, fps, seed)
        names = {
            "source": f"builtin:{motion}",
            "licence": "made by torchhmc (no recording)",
            "skeleton_map": "builtin",
        }
        index = [recorded.names.index(n) for n in MAPPED_JOINTS]
        joints = recorded.positions[:, index]
        first = round(start_s * fps)
    else:
        if not path.exists():
            raise InputError(
                motion,
                "motion",
                f"no such file, and not a built-in motion ({sorted(BUILTIN_MOTIONS)})",
            )
        # A BVH's unit and up axis are its joint map's when one is named.
        if skeleton is None and path.suffix.lower() == ".bvh" and skeleton_map != "auto":
            skeleton = skeleton_map
        recorded = read_motion(path, skeleton=skeleton)
        joint_map = (
            auto_skeleton_map(recorded)
            if skeleton_map == "auto"
            else load_skeleton_map(skeleton_map)
        )
        # Only the clip is resampled: memory follows the clip, not the recording.
        total = resampled_length(recorded, fps)
        first, last = _clip_bounds(motion, total, fps, start_s, seconds)
        joints = map_joints(resample(recorded, fps, first, last - first), joint_map)
        names = {
            "source": str(path),
            "licence": joint_map.get("licence", "unknown: see where the recording came from"),
            "skeleton_map": str(joint_map.get("family", joint_map.get("source"))),
        }
        return joints, names
    first, last = _clip_bounds(motion, len(joints), fps, start_s, seconds)
    return joints[first:last], names


def _clip_bounds(
    motion: str, total: int, fps: float, start_s: float, seconds: float | None
) -> tuple[int, int]:
    """Frames [first, last) of a recording of ``total`` frames at ``fps`` that make the clip."""
    first = round(start_s * fps)
    last = total if seconds is None else min(total, first + round(seconds * fps))
    if seconds is not None and first + round(seconds * fps) > total:
        log.warning(
            "%s holds %.1f s from %.1f s on, not %.1f s: the sequence is shorter",
            motion,
            max(0, total - first) / fps,
            start_s,
            seconds,
        )
    if last - first < 2:
        count = max(0, last - first)
        if start_s > 0 and total - first < 2 and total >= 2:  # the start is past the end
            raise InputError(
                motion,
                "start",
                f"{start_s:g} s leaves {count} frames of the motion's {total / fps:.1f} s, "
                "expected at least 2",
            )
        # too few frames at this rate: the frame rate (with seconds) is the cause
        span = "" if seconds is None else f" in seconds={seconds:g}"
        raise InputError(
            motion,
            "fps",
            f"got {fps:g}, which gives {count} frame(s){span} from start={start_s:g} s, "
            "expected at least 2 frames (a higher fps or more seconds)",
        )
    if last - first > MAX_SECONDS * fps:
        raise InputError(
            motion,
            "seconds",
            f"the clip would last {(last - first) / fps:.0f} s, expected at most "
            f"{MAX_SECONDS:g} s: pass seconds=",
        )
    return first, last


LOOPS = ("none", "pingpong")
#: How a rendered sequence stores its frames: H.264 videos or PNG files.
VIDEOS = ("mp4", "png")


def play_back_and_forth(joints: np.ndarray, frames: int) -> np.ndarray:
    """``frames`` frames of a clip played forward, then backward, and so on: (T, K, 3) ->
    (frames, K, 3). Unlike a plain loop it never jumps, so a short recording can
    make a long sequence that a tracker can follow."""
    if len(joints) < 2:
        return np.repeat(joints[:1], frames, axis=0)
    period = 2 * (len(joints) - 1)
    phase = np.arange(frames) % period
    return joints[np.where(phase < len(joints), phase, period - phase)]


def load_clip(
    motion: str,
    spec: BodySpec,
    fps: float,
    start_s: float,
    seconds: float | None,
    seed: int,
    skeleton: str | None = None,
    skeleton_map: str = "auto",
    clip_s: float | None = None,
    loop: str = "none",
) -> tuple[np.ndarray, dict[str, Any]]:
    """:func:`load_joints`, then played back and forth to ``seconds`` with ``loop="pingpong"``.

    clip_s: how much of the recording from ``start_s`` is used (default: all that
    ``seconds`` needs, or the rest of the recording with a loop)."""
    if loop not in LOOPS:
        raise InputError("synth", "loop", f"got {loop!r}, expected one of {LOOPS}")
    looped = loop == "pingpong" and seconds is not None
    if clip_s is None:
        clip_s = None if looped else seconds
    joints, provenance = load_joints(
        motion, spec, fps, start_s, clip_s, seed, skeleton, skeleton_map
    )
    if looped:
        joints = play_back_and_forth(joints, round(seconds * fps))
        provenance = {**provenance, "loop": f"pingpong over {len(joints)} frames"}
    return joints, provenance


def centre_on_floor_area(joints: np.ndarray) -> np.ndarray:
    """Move the motion so its median pelvis stands over the floor area's centre (x = y = 0)."""
    pelvis = joints[:, MAPPED_JOINTS.index("pelvis"), :2]
    shift = np.zeros(3)
    shift[:2] = -np.median(pelvis, axis=0)
    return joints + shift


def synthesize(
    joints: np.ndarray,
    provenance: dict[str, Any],
    out: Path,
    rig: Rig,
    knobs: RenderKnobs,
    spec: BodySpec,
    fps: float,
    seed: int,
    video: str = "mp4",
    overwrite: bool = False,
    fit_fps: float = 5.0,
    progress: bool = True,
    extra_metadata: dict[str, Any] | None = None,
) -> SynthesisResult:
    """Render ``joints`` (T, 18, 3), metres, :data:`MAPPED_JOINTS` order, into ``rig``
    and write the sequence folder ``out`` (see docs/sequences.md).

    ``fit_fps``: the rate at which the body model is fitted for the stored
    poses and the residual (every frame would cost more than the rendering)."""
    import time

    started = time.time()
    fitted = None
    stride = max(1, round(fps / fit_fps)) if fit_fps > 0 else 0
    if stride:
        fit_frames = np.arange(0, len(joints), stride)
        fitted = retarget(spec, joints[fit_frames], MAPPED_JOINTS)
    order = [MAPPED_JOINTS.index(n) for n in JOINTS]
    person = make_person(seed, knobs)
    scene = make_scene(rig, knobs, seed)
    evaluation = [MAPPED_JOINTS.index(n) for n in spec.evaluation_joint_names]
    truth = GroundTruth(
        joints=joints[:, evaluation].astype(np.float32),
        names=spec.evaluation_joint_names,
        fps=fps,
        frames=np.arange(len(joints)),
        fit_poses=None if fitted is None else fitted.poses,
        fit_frames=None if fitted is None else fit_frames,
        dof_names=spec.dof_names,
    )
    with SequenceWriter(out, rig, fps, video=video, overwrite=overwrite) as writer:
        writer.write_background(scene.plates)
        frames = render_sequence(joints[:, order], person, rig, scene, seed=seed)
        for frame in tqdm(
            frames, total=len(joints), desc=f"synth {out.name}", unit="frame", disable=not progress
        ):
            writer.write_frame(frame.images, frame.foreground, frame.skin)
        metadata = {
            **provenance,
            "seed": seed,
            "retarget": None
            if fitted is None
            else {
                "mean_residual_mm": round(fitted.mean_residual_mm, 2),
                "residual_mm": dict(
                    zip(fitted.names, np.round(fitted.residual_mm, 2).tolist(), strict=True)
                ),
                "frames": len(fit_frames),
            },
            **(extra_metadata or {}),
        }
        path = writer.finish(truth, metadata)
    residual = None if fitted is None else fitted.mean_residual_mm
    return SynthesisResult(path, len(joints), fps, residual, time.time() - started)
