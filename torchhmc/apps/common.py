"""What every Hydra entry point shares: plain values out of configs, clean exits on user errors."""

from __future__ import annotations

import sys
from collections.abc import Callable, Mapping
from functools import wraps
from typing import Any

from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import MissingMandatoryValue

from torchhmc.errors import InputError
from torchhmc.threads import default_threads, set_threads


def plain(node: Any, field: str = "config") -> dict[str, Any]:
    """A config node as a plain dict for the library (which never sees Hydra objects)."""
    if not isinstance(node, DictConfig):
        raise InputError("config", field, f"got {node!r}, expected a mapping")
    try:
        return OmegaConf.to_container(node, resolve=True, throw_on_missing=True)  # type: ignore[return-value]
    except MissingMandatoryValue as exc:
        raise InputError(
            "config", f"{field}.{exc.key}", "must be set on the command line"
        ) from None


def group_source(group: str, choices: Mapping[str, Any]) -> str:
    """How error messages name a config group's file, e.g. ``conf/rig/trinocular.yaml``."""
    return f"conf/{group}/{choices.get(group)}.yaml"


def user_errors_exit(task: Callable[..., Any]) -> Callable[..., Any]:
    """Turn an :class:`InputError` raised by ``task`` into one clear line and exit status 2."""

    @wraps(task)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return task(*args, **kwargs)
        except InputError as exc:
            print(f"error: {exc}", file=sys.stderr)
            sys.exit(2)

    return wrapper


def apply_threads(cfg: DictConfig, app: str) -> int:
    """Size the process's thread pools from the ``threads`` option (null: the cores
    this process may use, or ``OMP_NUM_THREADS`` where set) and return the count;
    see :mod:`torchhmc.threads`."""
    value = cfg.get("threads")
    if value is None:
        count = default_threads()
    elif isinstance(value, int) and not isinstance(value, bool) and value >= 1:
        count = value
    else:
        raise InputError(app, "threads", f"got {value!r}, expected a whole number >= 1 or null")
    set_threads(count)
    return count
