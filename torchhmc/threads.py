"""The process's thread pools, sized once and told to sleep rather than spin when idle.

A torchhmc process runs four pools of worker threads: torch's intra-op pool
(OpenMP, with MKL and oneDNN under it), torch's inter-op pool, numba's pool
for the likelihood's compiled CPU loop (its ``omp`` threading layer: a second OpenMP
runtime, the system's libgomp beside torch's own) and OpenCV's (background
subtraction, skin detection). By default every OpenMP worker spins for a
while after each parallel region (libgomp: 300 000 turns) waiting for the
next one. Alone on a machine that only wastes the idle pool's cores; beside
another busy process it is a collapse: a spinning worker holds the core that
a worker of the same parallel region needs to finish, so every region waits
for the scheduler's time slice. Two ``torchhmc-track`` runs at once fell from
31 to 1.7 frames/s each that way (issue #12).

:func:`quiet_waiting` makes idle workers sleep at once (``OMP_WAIT_POLICY=
PASSIVE`` for libgomp and ``KMP_BLOCKTIME=0`` for Intel's OpenMP). The
runtimes read these variables when they are loaded, so it must run before
torch or numba are imported: ``torchhmc.apps`` calls it when it is imported,
before any app module imports torch. :func:`set_threads` then sizes every
pool to one count; the compiled loop follows torch's count at each launch
(torchhmc/cues/counts_numba.py), so torch's is the one to read.

The library takes the count as a plain setting; the apps turn their
``threads=`` option into it (default: :func:`default_threads`, the cores this
process may use unless ``OMP_NUM_THREADS`` says otherwise).
"""

from __future__ import annotations

import contextlib
import os

from torchhmc.field_checks import integer, optional

#: What each OpenMP runtime reads at load to put idle workers to sleep at once.
#: libgomp (torch's and numba's): no spinning after a parallel region; Intel's
#: libiomp5 (MKL builds that use it): sleep after 0 ms.
QUIET_WAITING = {"OMP_WAIT_POLICY": "PASSIVE", "KMP_BLOCKTIME": "0"}
#: The ``threads`` option's check: every pool's size, or null (the cores this process may use).
THREADS = optional(integer(minimum=1))


def available_cores() -> int:
    """How many cores this process may run on (its CPU affinity, e.g. under
    ``taskset`` or a batch scheduler's allocation), not how many the machine has."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # no affinity masks (macOS, Windows)
        return max(1, os.cpu_count() or 1)


def default_threads() -> int:
    """The count an app uses when its ``threads`` option is null: ``OMP_NUM_THREADS``
    where the user set it to a whole number (the usual way to cap every pool from the
    shell), else :func:`available_cores`."""
    try:
        asked = int(os.environ.get("OMP_NUM_THREADS", ""))
    except ValueError:  # unset, or a list such as "4,2" (nested levels)
        asked = 0
    return asked if asked >= 1 else available_cores()


def quiet_waiting() -> None:
    """Ask every OpenMP runtime loaded after this call to put idle workers to sleep.

    A variable the user already set is kept (``OMP_WAIT_POLICY=ACTIVE`` for a
    machine of one's own is a valid choice). Has no effect on a runtime already
    loaded: call it before importing torch or numba.
    """
    for name, value in QUIET_WAITING.items():
        os.environ.setdefault(name, value)


def set_threads(count: int, torch_count: int | None = None) -> None:
    """Size every thread pool of the process: ``count`` threads, torch's ``torch_count``.

    numba's pool (the likelihood's kernel) takes ``count`` capped at the pool it
    launched (``NUMBA_NUM_THREADS``, by default the available cores); OpenCV's
    takes ``count``; torch's intra-op pool (and MKL's under it) takes
    ``torch_count``, by default ``count``. torch's inter-op pool takes it only
    before its first task (torch refuses a change later; torchhmc launches no
    inter-op work, so the pool stays idle). Why torch may get fewer: where the
    kernel runs in numba, torch computes only small tensors (the filters, the
    cues' costs), and a sleeping pool (:func:`quiet_waiting`) wakes for every one
    of them for longer than the work takes (tracking 20-30 % faster with one
    torch thread, docs/benchmarks.md).
    """
    torch_count = count if torch_count is None else torch_count
    for value in (count, torch_count):
        if not integer(minimum=1).accepts(value):
            raise ValueError(f"threads must be a whole number >= 1, got {value!r}")
    import cv2
    import torch

    try:
        import numba
    except ImportError:  # the likelihood's torch backend serves
        numba = None

    torch.set_num_threads(torch_count)
    if torch.get_num_interop_threads() != torch_count:
        # refused once inter-op work started or the count was set before
        with contextlib.suppress(RuntimeError):
            torch.set_num_interop_threads(torch_count)
    cv2.setNumThreads(count)
    if numba is not None:
        numba.set_num_threads(min(count, numba.config.NUMBA_NUM_THREADS))
