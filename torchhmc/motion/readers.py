"""One entry point for every motion capture format, chosen by the file's suffix."""

from __future__ import annotations

import logging
from dataclasses import replace
from pathlib import Path

from torchhmc.errors import InputError
from torchhmc.field_checks import number
from torchhmc.motion.asf_amc import read_amc
from torchhmc.motion.bvh import read_bvh, turn_to_z_up
from torchhmc.motion.layout import infer_units
from torchhmc.motion.skeleton_map import load_skeleton_map, shipped_map_for
from torchhmc.motion.types import Motion

log = logging.getLogger("torchhmc")

#: Metres per BVH unit when nothing says and the skeleton is not a human's: centimetres.
FALLBACK_BVH_SCALE = 0.01

#: Suffixes read_motion accepts, and what each needs.
SUFFIXES = {".bvh": "BVH", ".amc": "AMC (with its .asf skeleton)"}


def _default_asf(path: Path) -> Path:
    """The CMU naming: 01_01.amc is a take of subject 01, whose skeleton is 01.asf."""
    asf = path.with_name(path.stem.split("_", 1)[0] + ".asf")
    if not asf.is_file():
        raise InputError(
            path,
            "skeleton",
            f"no skeleton given and {asf.name} is not beside the file, "
            "expected skeleton=PATH of the take's .asf",
        )
    return asf


def read_motion(
    path: str | Path, skeleton: str | Path | None = None, scale: float | None = None
) -> Motion:
    """Read a motion capture file into a Motion (positions (T, J, 3), metres, z up).

    path: a ``.bvh`` or ``.amc`` file. skeleton: for an AMC, its ``.asf``
    (default: ``<subject>.asf`` beside it, the subject being the name's part
    before ``_``); for a BVH, optionally a joint map (a shipped name such as
    ``cmu_bvh`` or a YAML path) whose ``scale`` and ``up`` describe the file.
    scale: metres per file unit; overrides the map's (BVH) or the ASF's
    units (AMC). A BVH with neither takes the scale and up axis of the
    shipped map that fits its joint names, else the unit that gives its legs
    an adult's length and the up axis its head is above the ankles along
    (:func:`torchhmc.motion.layout.infer_units`, logged).
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in SUFFIXES:
        raise InputError(
            path,
            "suffix",
            f"unknown motion format {path.suffix!r}, expected one of {list(SUFFIXES)}",
        )
    if not path.is_file():
        raise InputError(path, None, "no such file")
    if suffix == ".bvh":
        return _read_bvh_in_metres(path, skeleton, scale)
    asf = Path(skeleton) if skeleton is not None else _default_asf(path)
    if not asf.is_file():
        raise InputError(asf, "skeleton", "no such file, expected the take's .asf")
    return read_amc(path, asf, scale=scale)


def _read_bvh_in_metres(path: Path, skeleton: str | Path | None, scale: float | None) -> Motion:
    """A BVH in metres, z up: the scale and up axis from ``scale``, the named joint
    map, a shipped map that fits the names, or the file itself (in that order)."""
    raw = read_bvh(path, scale=1.0, up="z")  # file units, file axes
    joint_map = load_skeleton_map(skeleton) if skeleton is not None else shipped_map_for(raw.names)
    unit = scale if scale is not None else (joint_map or {}).get("scale")
    up = (joint_map or {}).get("up")
    if unit is None or up is None:
        try:
            guessed_unit, guessed_up, note = infer_units(raw)
        except InputError as err:
            guessed_unit, guessed_up, note = FALLBACK_BVH_SCALE, "y", ""
            if unit is None:
                log.warning(
                    "%s: %s; read as centimetres, y up (scale=... overrides)", path, err.problem
                )
        if unit is None and note:
            log.info("%s: no unit in the file: %s (scale=... overrides)", path, note)
        unit = guessed_unit if unit is None else unit
        up = guessed_up if up is None else up
    if not number(above=0).accepts(unit):
        raise InputError(path, "scale", f"{unit!r}, expected metres per file unit > 0")
    return replace(raw, positions=turn_to_z_up(raw.positions * float(unit), up, path))
