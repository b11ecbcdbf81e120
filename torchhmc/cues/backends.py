"""The backends of the sample-counts kernel (cues/counts.py) and the one rule that picks one.

``numba``: one compiled CPU loop over poses (counts_numba.py); ``torch``: the
tensor code, any device, gradients kept (counts_torch.py); ``torch-compile``:
that code in fixed blocks under torch.compile. The likelihood names its
backend in its settings (``CueSettings.backend``, conf/cues ``backend:``);
there is no process-wide switch. The rule, from the poses alone:

- a named backend serves where it can (device, dtype, gradient) and is an
  error where it cannot (the message says why);
- ``auto`` (the default) takes numba where it serves (CPU, float32 or
  float64, no gradient kept, numba installed), else torch.

Every backend gives the same counts (tests/cues/test_counts_parity.py).
"""

from __future__ import annotations

import torch

from torchhmc.cues.counts import CountsBackend
from torchhmc.cues.counts_numba import NumbaBackend
from torchhmc.cues.counts_torch import CompiledTorchBackend, TorchBackend

BACKENDS: dict[str, CountsBackend] = {
    "numba": NumbaBackend(),
    "torch": TorchBackend(),
    "torch-compile": CompiledTorchBackend(),
}
BACKEND_NAMES = ("auto", *BACKENDS)
AUTO_ORDER = ("numba", "torch")  # auto: the first that serves


def needs_grad(poses: torch.Tensor) -> bool:
    """Whether scoring ``poses`` must keep their gradient."""
    return poses.requires_grad and torch.is_grad_enabled()


def select_backend(name: str, poses: torch.Tensor) -> CountsBackend:
    """The backend called ``name`` (or ``auto``) for scoring ``poses``; see the module
    docstring. A backend that cannot serve them, or an unknown name, is a ValueError."""
    key = (poses.device, poses.dtype, needs_grad(poses))
    if name == "auto":
        for candidate in AUTO_ORDER:
            if BACKENDS[candidate].serves(*key) is None:
                return BACKENDS[candidate]
    if name not in BACKENDS:
        raise ValueError(f"backend {name!r}: expected one of {list(BACKEND_NAMES)}")
    backend = BACKENDS[name]
    reason = backend.serves(*key)
    if reason is not None:
        raise ValueError(f"backend {name!r} cannot score these poses: {reason}")
    return backend
