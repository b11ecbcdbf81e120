"""The study's sequences: a user's folder as it is, or a named clip rendered once on first use.

A study preset names its clips (conf/study/*.yaml, ``sequences:``): a motion
(a recording or a built-in motion), where the clip starts, how long it is,
the frame rate, the rendering preset and seed. :func:`study_sequence` renders
a clip into the study's sequence folder the first time a job needs it, and
checks on every later use that the folder was made from the same entry
(torchhmc.synth.clips.render_clip: under a lock, so that parallel jobs render
it once).

A clip's ``motion`` and ``skeleton`` given as relative paths are files in the
recordings folder, the option ``mocap`` (default :data:`SHARED_MOCAP`, the
shared data beside the repository), never the working directory: a study
runs the same from any folder.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import MISSING, fields
from pathlib import Path
from typing import Any

from torchhmc.body.spec import BodySpec
from torchhmc.errors import InputError
from torchhmc.sequence.loader import SequenceFolder, open_sequence
from torchhmc.synth.clips import LATER_FIELDS, ClipRequest, render_clip

#: The recordings' folder when ``mocap`` is not given: ../shared/data/mocap beside the repository.
SHARED_MOCAP = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "mocap"

#: What a clip entry may hold, with its default: the fields of :class:`ClipRequest` a study
#: names (all but the LATER_FIELDS), ``motion`` required (None here).
CLIP_FIELDS: dict[str, Any] = {
    f.name: None if f.default is MISSING else f.default
    for f in fields(ClipRequest)
    if f.name not in LATER_FIELDS
}


def clip_entry(name: str, raw: Mapping[str, Any], source: str) -> dict[str, Any]:
    """A clip entry with its defaults filled in, checked field by field."""
    if not isinstance(raw, Mapping):
        raise InputError(source, f"sequences.{name}", "expected a mapping of clip settings")
    unknown = sorted(set(raw) - set(CLIP_FIELDS))
    if unknown:
        raise InputError(
            source,
            f"sequences.{name}.{unknown[0]}",
            f"unknown; expected one of {list(CLIP_FIELDS)}",
        )
    entry = {**CLIP_FIELDS, **raw}
    try:
        ClipRequest(**entry)  # every field checked by the request's own schema
    except InputError as exc:
        raise InputError(source, f"sequences.{name}.{exc.field}", exc.problem) from None
    return entry


def clip_files(
    name: str, entry: Mapping[str, Any], mocap: Path | None, source: str
) -> dict[str, str | None]:
    """The clip's ``motion`` and ``skeleton`` as files to read: a built-in motion's
    name as it is, an absolute path as it is, a relative path inside ``mocap``
    (None: :data:`SHARED_MOCAP`). Raises InputError naming the clip's field and
    the ``mocap`` option when a file is not there."""
    from torchhmc.motion.builtin import BUILTIN_MOTIONS

    folder = SHARED_MOCAP if mocap is None else Path(mocap).expanduser()
    out: dict[str, str | None] = {}
    for key in ("motion", "skeleton"):
        value = entry.get(key)
        if value is None or (key == "motion" and str(value) in BUILTIN_MOTIONS):
            out[key] = None if value is None else str(value)
            continue
        path = Path(str(value)).expanduser()
        if not path.is_absolute():
            path = folder / path
            if not path.is_file():
                raise InputError(
                    source,
                    f"sequences.{name}.{key}",
                    f"{value} is not in mocap={folder}, expected the folder of the "
                    "recordings: pass mocap=DIR",
                )
        elif not path.is_file():
            raise InputError(source, f"sequences.{name}.{key}", f"no such file {path}")
        out[key] = str(path)
    return out


def job_inputs(
    data: str, clips: Mapping[str, Mapping[str, Any]], mocap: Path | None, source: str
) -> dict[str, Path | None]:
    """The files a job on ``data`` reads besides its settings: a clip's recording files
    (its rendering follows from its entry), or a sequence folder whole."""
    if data in clips:
        files = clip_files(data, clip_entry(data, clips[data], source), mocap, source)
        from torchhmc.motion.builtin import BUILTIN_MOTIONS

        return {
            key: None if value is None or value in BUILTIN_MOTIONS else Path(value)
            for key, value in files.items()
        }
    return {"sequence": Path(data)}


#: Rendering k > 0 of a clip draws its subject, scene and noise from the entry's seed
#: plus k times this (the study's clip seeds are small: renderings of two clips never share one).
RENDERING_SEED_STRIDE = 1000


def rendering_entry(name: str, entry: Mapping[str, Any], rendering: int) -> tuple[str, dict]:
    """The folder name and entry of rendering ``rendering`` of clip ``name``: rendering 0 is the
    entry itself in ``NAME`` (folders rendered before renderings existed stay valid); rendering
    k > 0 is ``NAME__rK`` with the seed ``entry seed + k * RENDERING_SEED_STRIDE``."""
    if rendering == 0:
        return name, dict(entry)
    seed = int(entry["seed"]) + rendering * RENDERING_SEED_STRIDE
    return f"{name}__r{rendering}", {**entry, "seed": seed}


def study_sequence(
    data: str,
    clips: Mapping[str, Mapping[str, Any]],
    folder: Path,
    spec: BodySpec,
    source: str,
    mocap: Path | None = None,
    rendering: int = 0,
) -> tuple[str, SequenceFolder, dict[str, Any]]:
    """The sequence a job tracks: ``data`` is a clip named in ``clips`` (its rendering
    ``rendering`` rendered into ``folder/NAME`` or ``folder/NAME__rK`` once, see
    :func:`rendering_entry`, its recordings read from ``mocap``: see :func:`clip_files`)
    or a sequence folder (one rendering only). Returns the clip's name, the opened
    sequence and what identifies it (the clip entry as written, or the folder's path
    and metadata)."""
    if data in clips:
        entry = clip_entry(data, clips[data], source)
        folder_name, rendered = rendering_entry(data, entry, rendering)
        files = clip_files(data, entry, mocap, source)
        seq = render_clip(
            ClipRequest(**rendered),
            folder / folder_name,
            spec,
            motion_file=files["motion"],
            skeleton_file=files["skeleton"],
        )
        return data, seq, {"clip": entry}
    path = Path(data)
    if path.is_dir() and rendering > 0:
        raise InputError(
            source, "renderings", f"{data} is a sequence folder, one rendering: expected 1"
        )
    if path.is_dir():
        seq = open_sequence(path)
        return path.name, seq, {"folder": str(path.resolve()), "metadata": seq.metadata}
    raise InputError(
        source,
        "data",
        f"{data!r} is neither a sequence folder nor a clip of this study ({sorted(clips)})",
    )
