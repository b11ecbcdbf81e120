"""Where the shipped configuration lives, for a source tree and an installed wheel alike."""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path

#: Hydra search path of the shipped configs (pyproject maps conf/ to torchhmc.conf).
CONFIG_PACKAGE = "pkg://torchhmc.conf"


def config_dir() -> Path:
    """The folder holding the shipped conf/ tree (body/, rig/, app configs)."""
    return Path(str(files("torchhmc.conf")))


def config_file(group: str, name: str) -> Path:
    """Path of a shipped config, e.g. ``config_file("body", "cones22")``.

    A ``name`` that is an existing file path is returned unchanged, so every
    option that takes a shipped name also takes a user's own file.
    """
    candidate = Path(name)
    if candidate.suffix in {".yaml", ".yml"} and candidate.exists():
        return candidate
    path = config_dir() / group / f"{name}.yaml"
    if not path.exists():
        known = sorted(p.stem for p in (config_dir() / group).glob("*.yaml"))
        from torchhmc.errors import InputError

        raise InputError(name, group, f"no such file or shipped {group} config; shipped: {known}")
    return path
