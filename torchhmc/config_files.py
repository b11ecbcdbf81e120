"""Plain YAML in: a user's file, DOF values by name, and a config group (conf/GROUP/)
given by its shipped name or as a mapping, for the library's settings.

The shipped conf/ files are plain YAML (no interpolation), so a group read here by
name is the same mapping the Hydra apps compose from it.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import yaml

from torchhmc.errors import InputError
from torchhmc.field_checks import is_number
from torchhmc.resources import config_file


def read_yaml(path: Path) -> Any:
    """A user's YAML file; undecodable bytes or a syntax error name the file."""
    try:
        return yaml.safe_load(path.read_text(encoding="utf-8"))
    except UnicodeDecodeError:
        raise InputError(path, None, "not a text file, expected YAML") from None
    except yaml.YAMLError as exc:
        where = getattr(exc, "problem_mark", None)
        line = f" at line {where.line + 1}" if where is not None else ""
        raise InputError(path, None, f"not valid YAML{line}") from None


def pose_values(values: Any, source: str | Path, field: str = "") -> dict[str, float]:
    """DOF values by name (degrees and metres) checked as finite numbers."""
    if values is None:
        return {}
    if not isinstance(values, dict):
        raise InputError(source, field or None, "expected a mapping of DOF name to value")
    for name, value in values.items():
        if not is_number(value):
            raise InputError(
                source,
                f"{field}.{name}" if field else str(name),
                f"got {value!r}, expected a number",
            )
    return values


def group_values(
    group: str, value: str | Path | Mapping[str, Any], source: str | None = None
) -> tuple[dict[str, Any], str]:
    """A config group's mapping and the name errors about it give: ``value`` is a
    shipped name (``"partitioned_qrs"`` reads conf/filter/partitioned_qrs.yaml), a
    path of a user's YAML file, or the mapping itself (named ``source``, else
    ``conf/GROUP``)."""
    if isinstance(value, Mapping):
        return dict(value), source or f"conf/{group}"
    if not isinstance(value, str | Path):
        raise InputError(
            source or "settings", group, f"got {value!r}, expected a name or a mapping"
        )
    path = config_file(group, str(value))
    raw = read_yaml(path)
    if not isinstance(raw, dict):
        raise InputError(path, None, "expected a mapping at the top level")
    return raw, source or str(path)


_DEVICE = re.compile(r"(cpu|cuda(:\d+)?)")


def check_device(value: Any, source: str, field: str = "device") -> str:
    """``cpu``, ``cuda`` or ``cuda:N``, checked against the GPUs that are visible."""
    if not isinstance(value, str) or not _DEVICE.fullmatch(value):
        raise InputError(source, field, f"got {value!r}, expected cpu, cuda or cuda:N")
    if value.startswith("cuda"):
        import torch  # only here: importing this module must not load torch (threads.py)

        if not torch.cuda.is_available():
            raise InputError(source, field, "cuda asked for but no GPU is visible; use device=cpu")
        index = int(value.partition(":")[2] or 0)
        if index >= torch.cuda.device_count():
            raise InputError(
                source, field, f"got {value}, but {torch.cuda.device_count()} GPU(s) are visible"
            )
    return value
