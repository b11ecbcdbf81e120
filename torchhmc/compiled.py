"""Compiled CPU loops (numba) for the tracker's hot path, and the switch that picks them.

The hot path has a tensor version that runs anywhere (CPU, GPU, with
gradients) and, for CPU tensors, compiled loops that give the same numbers
without the temporaries: forward kinematics (kinematics_cpu.py), hidden part
removal (occlusion_cpu.py) and the silhouette cues' counts
(torchhmc/cues/samples_cpu.py). They run where numba is installed, on CPU
tensors, unless :func:`use_cpu_loops` turned them off (for comparisons).
"""

from __future__ import annotations

from typing import Any

import torch

try:
    import numba
except ImportError:  # the tensor versions serve
    numba = None

_state = {"enabled": True}


def jit(**options: Any) -> Any:
    """numba.njit(cache=True, **options) where numba is installed; else the plain
    function (never run: :func:`serves` is False)."""

    def wrap(fn: Any) -> Any:
        return numba.njit(cache=True, **options)(fn) if numba is not None else fn

    return wrap


def use_cpu_loops(enabled: bool = True) -> None:
    """Run the compiled CPU loops where they can serve (default), or never (``False``)."""
    _state["enabled"] = bool(enabled)


def serves(tensor: torch.Tensor) -> bool:
    """Whether the compiled loops serve ``tensor``: on CPU, numba installed, not turned off."""
    return _state["enabled"] and numba is not None and tensor.device.type == "cpu"


def serves_values(tensor: torch.Tensor) -> bool:
    """:func:`serves`, for float32 values that need no gradient (the loops compute
    in float32 and are not differentiable: retargeting keeps the tensor path)."""
    return (
        serves(tensor)
        and tensor.dtype == torch.float32
        and not (tensor.requires_grad and torch.is_grad_enabled())
    )


def set_threads() -> None:
    """Use as many threads as torch (joblib jobs with threads=1 stay on one core)."""
    numba.set_num_threads(max(1, min(torch.get_num_threads(), numba.config.NUMBA_NUM_THREADS)))
