"""Render a clip once: the one path that makes a sequence folder on first use and reuses it.

A :class:`ClipRequest` names what a clip shows (the motion, where the clip
starts, how long it is, the frame rate, the rendering preset, the rig, the
seed, ...). :func:`render_clip` renders it into a folder the first time it is
asked for, under a lock so that processes asking at once render it once, and
stamps the folder's metadata.json with the request's fingerprint. Every later
call checks the stamp: the folder is reused when it was rendered from the same
request and refused (one line naming the folder) when it was rendered from
another, so that numbers never come from a sequence other than the one asked
for.

Three callers share it: ``torchhmc-track``'s built-in sequences
(outputs/sequences/NAME), the study's clips (torchhmc/evaluate/sequences.py)
and the tests' rendered scenes (tests/scenes.py).
"""

from __future__ import annotations

import fcntl
import json
import logging
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

from torchhmc.body.spec import BodySpec
from torchhmc.camera.calibration import load_rig
from torchhmc.errors import InputError
from torchhmc.field_checks import (
    SEED,
    boolean,
    check_fields,
    checked,
    number,
    one_of,
    optional,
    required,
    text,
)
from torchhmc.fingerprint import fingerprint
from torchhmc.render.presets import load_preset
from torchhmc.sequence.loader import SequenceFolder, open_sequence
from torchhmc.synth.synthesis import LOOPS, VIDEOS, centre_on_floor_area, load_clip, synthesize

log = logging.getLogger("torchhmc")

#: The metadata.json key that holds the request's fingerprint.
STAMP_KEY = "clip_stamp"
#: Where the study's clips held it before the path was shared; still read, so that
#: a study folder rendered then is reused instead of refused.
OLD_STAMP_KEY = "study_clip"
#: The request's fields that joined it after the study's clips had been stamped: at
#: their defaults they stay out of the stamp, so a study folder rendered then still
#: carries its request's stamp.
LATER_FIELDS = ("centre", "video", "fit_fps")


@dataclass(frozen=True)
class ClipRequest:
    """What a rendered clip shows; the first eleven fields are a study clip's entry
    (conf/study/*.yaml ``sequences:``, docs/study.md).

    motion: a built-in motion's name or a .bvh / .amc file; skeleton: the .asf of
    an .amc; skeleton_map: ``auto``, a conf/joint_map name or a path. start: seconds
    into the recording; clip: seconds of the recording used (None: what ``seconds``
    needs); seconds: the sequence's length; loop: ``none`` or ``pingpong``; fps:
    frames per second; preset: conf/preset/NAME.yaml or a path; rig: a shipped rig's
    name or a calibration file; seed: the person, the scene and the sensor noise.
    centre: move the clip's median pelvis over the floor area's centre; video:
    ``mp4`` or ``png``; fit_fps: the rate of the stored body-model fit (0: none).
    """

    motion: str = checked(required("motion", "a recording or a motion"))
    skeleton: str | None = checked(optional(text("a path")), None)
    skeleton_map: str = checked(text("auto, a conf/joint_map name or a path"), "auto")
    start: float = checked(number(minimum=0), 0.0)
    clip: float | None = checked(optional(number(above=0)), None)
    seconds: float = checked(number(above=0), 10.0)
    loop: str = checked(one_of(LOOPS), "none")
    fps: float = checked(number(above=0), 25.0)
    preset: str = checked(text("a preset name or a path"), "clean")
    rig: str = checked(text("a rig name or a calibration file"), "trinocular")
    seed: int = checked(SEED, 0)
    centre: bool = checked(boolean(), True)
    video: str = checked(one_of(VIDEOS), "mp4")
    fit_fps: float = checked(number(minimum=0), 5.0)

    def __post_init__(self) -> None:
        # checked, never changed: the stamp hashes the values as given
        check_fields(self, None)

    def stamp(self) -> str:
        """The request's fingerprint: the hash of its fields as given (an int stays an int);
        the :data:`LATER_FIELDS` at their defaults are left out."""
        values = asdict(self)
        for field in fields(self):
            if field.name in LATER_FIELDS and values[field.name] == field.default:
                del values[field.name]
        return fingerprint(values)


def render_clip(
    request: ClipRequest,
    folder: str | Path,
    spec: BodySpec,
    *,
    motion_file: str | None = None,
    skeleton_file: str | None = None,
    progress: bool = False,
) -> SequenceFolder:
    """The sequence folder ``folder`` holding ``request``, rendered now if it is not there.

    ``spec``: the tracker's body model, fitted to the motion for the stored poses.
    ``motion_file`` and ``skeleton_file``: where the request's recording is read
    (default: as the request names it), so that a study's entry is stamped as
    written while its files lie in the recordings' folder. Raises InputError
    naming the folder when it was rendered from another request, or holds no
    stamp; the folder is then left as it is."""
    folder = Path(folder)
    stamp = request.stamp()
    folder.parent.mkdir(parents=True, exist_ok=True)
    with (folder.parent / f".{folder.name}.lock").open("a") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # released when the file closes
        metadata = folder / "metadata.json"
        if metadata.is_file():
            _check_stamp(metadata, folder, stamp)
        else:
            log.info(
                "rendering %s (%g s from %g s) into %s, once: later runs reuse it",
                request.motion,
                request.seconds,
                request.start,
                folder,
            )
            joints, provenance = load_clip(
                request.motion if motion_file is None else motion_file,
                spec,
                float(request.fps),
                float(request.start),
                float(request.seconds),
                int(request.seed),
                request.skeleton if skeleton_file is None else skeleton_file,
                str(request.skeleton_map),
                clip_s=None if request.clip is None else float(request.clip),
                loop=str(request.loop),
            )
            synthesize(
                centre_on_floor_area(joints) if request.centre else joints,
                provenance,
                folder,
                load_rig(str(request.rig)),
                load_preset(str(request.preset)),
                spec,
                float(request.fps),
                int(request.seed),
                video=str(request.video),
                fit_fps=float(request.fit_fps),
                progress=progress,
                extra_metadata={
                    "motion": request.motion,
                    "preset": request.preset,
                    STAMP_KEY: stamp,
                    "clip": asdict(request),
                },
            )
    return open_sequence(folder)


def _check_stamp(metadata: Path, folder: Path, stamp: str) -> None:
    """Refuse (InputError naming ``folder``) a folder not rendered from the request ``stamp``."""
    try:
        written: Any = json.loads(metadata.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(metadata, STAMP_KEY, f"unreadable ({exc}); delete the folder") from exc
    made_from = None
    if isinstance(written, dict):
        made_from = written.get(STAMP_KEY, written.get(OLD_STAMP_KEY))
    if made_from is None:
        raise InputError(
            folder,
            STAMP_KEY,
            "this folder holds no clip stamp (rendered by an older torchhmc or another tool); "
            "delete it to render again",
        )
    if made_from != stamp:
        raise InputError(
            folder,
            STAMP_KEY,
            f"this folder was rendered from another entry ({made_from}, now {stamp}); "
            "delete it to render again, or use another folder",
        )
