"""One entry point for every motion capture format, chosen by the file's suffix."""

from __future__ import annotations

from pathlib import Path

from torchhmc.errors import InputError
from torchhmc.motion.asf_amc import read_amc
from torchhmc.motion.bvh import read_bvh
from torchhmc.motion.skeleton_map import load_skeleton_map
from torchhmc.motion.types import Motion

#: Suffixes read_motion accepts, and what each needs.
SUFFIXES = {".bvh": "BVH", ".amc": "AMC (with its .asf skeleton)"}

#: Metres per BVH unit when neither scale nor a joint map says: centimetres.
DEFAULT_BVH_SCALE = 0.01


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
    units (AMC). A BVH with neither is read as centimetres, y up.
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
        up = "y"
        if skeleton is not None:
            joint_map = load_skeleton_map(skeleton)
            up = joint_map.get("up", up)
            if scale is None:
                scale = joint_map.get("scale")
        return read_bvh(path, scale=DEFAULT_BVH_SCALE if scale is None else scale, up=up)
    asf = Path(skeleton) if skeleton is not None else _default_asf(path)
    if not asf.is_file():
        raise InputError(asf, "skeleton", "no such file, expected the take's .asf")
    return read_amc(path, asf, scale=scale)
