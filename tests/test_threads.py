"""The thread pools: one count for every pool, the affinity as default, idle workers asleep."""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Iterator

import cv2
import numba
import pytest
import torch
from hydra import compose, initialize_config_module

from torchhmc.apps.common import apply_threads
from torchhmc.errors import InputError
from torchhmc.threads import (
    QUIET_WAITING,
    available_cores,
    default_threads,
    quiet_waiting,
    set_threads,
)


@pytest.fixture
def pools() -> Iterator[None]:
    """Restore the pools' sizes that a test changes."""
    before = torch.get_num_threads(), cv2.getNumThreads(), numba.get_num_threads()
    yield
    torch.set_num_threads(before[0])
    cv2.setNumThreads(before[1])
    numba.set_num_threads(before[2])


def test_one_count_sizes_every_pool(pools: None) -> None:
    set_threads(1)
    assert (torch.get_num_threads(), cv2.getNumThreads(), numba.get_num_threads()) == (1, 1, 1)
    # numba launched NUMBA_NUM_THREADS workers and cannot take more: capped, not refused
    set_threads(numba.config.NUMBA_NUM_THREADS + 1)
    assert torch.get_num_threads() == numba.config.NUMBA_NUM_THREADS + 1
    assert numba.get_num_threads() == numba.config.NUMBA_NUM_THREADS


@pytest.mark.parametrize("bad", [0, -1, 1.5, True, "2"])
def test_a_count_below_one_or_not_whole_is_refused(bad: object) -> None:
    with pytest.raises(ValueError, match="threads must be a whole number"):
        set_threads(bad)  # type: ignore[arg-type]


@pytest.mark.skipif(not hasattr(os, "sched_setaffinity"), reason="no CPU affinity on this OS")
def test_the_default_is_the_cores_this_process_may_use() -> None:
    mask = os.sched_getaffinity(0)
    if len(mask) < 2:
        pytest.skip("one core: an affinity mask cannot tell it from the machine's count")
    try:
        os.sched_setaffinity(0, {min(mask)})  # as under `taskset -c 0`
        assert available_cores() == 1
    finally:
        os.sched_setaffinity(0, mask)
    assert available_cores() == len(mask)


def test_the_default_honours_omp_num_threads(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("OMP_NUM_THREADS", "1")
    assert default_threads() == 1
    monkeypatch.setenv("OMP_NUM_THREADS", "4,2")  # nested levels: not one count
    assert default_threads() == available_cores()
    monkeypatch.delenv("OMP_NUM_THREADS")
    assert default_threads() == available_cores()


def test_quiet_waiting_keeps_a_users_choice(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("OMP_WAIT_POLICY", "ACTIVE")
    monkeypatch.delenv("KMP_BLOCKTIME", raising=False)
    quiet_waiting()
    assert os.environ["OMP_WAIT_POLICY"] == "ACTIVE"
    assert os.environ["KMP_BLOCKTIME"] == QUIET_WAITING["KMP_BLOCKTIME"]


# Records the OpenMP settings at the moment torch is first imported: the runtime
# reads them when it loads, so a value set later is too late.
_AT_TORCH_IMPORT = """
import os, sys
class Spy:
    def find_spec(self, name, path=None, target=None):
        if name == "torch" and "seen" not in globals():
            globals()["seen"] = {k: os.environ.get(k) for k in ("OMP_WAIT_POLICY", "KMP_BLOCKTIME")}
        return None
sys.meta_path.insert(0, Spy())
import torchhmc.apps.track
print(seen)
"""


def test_the_apps_quiet_the_workers_before_torch_loads() -> None:
    env = {k: v for k, v in os.environ.items() if k not in QUIET_WAITING}
    done = subprocess.run(
        [sys.executable, "-c", _AT_TORCH_IMPORT], capture_output=True, text=True, env=env
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == repr(QUIET_WAITING)


@pytest.mark.parametrize("app", ["track", "evaluate", "synth", "draw"])
def test_every_app_has_the_threads_option(
    app: str, pools: None, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.delenv("OMP_NUM_THREADS", raising=False)
    with initialize_config_module("torchhmc.conf", version_base="1.3"):
        default = compose(app)
        one = compose(app, overrides=["threads=1"])
        bad = compose(app, overrides=["threads=0"])
    assert apply_threads(default, app) == available_cores()
    assert apply_threads(one, app) == 1 and torch.get_num_threads() == 1
    with pytest.raises(InputError, match=f"^{app}: threads: got 0, expected"):
        apply_threads(bad, app)


def test_torch_may_take_fewer_threads_than_the_other_pools(pools: None) -> None:
    set_threads(2, torch_count=1)
    assert torch.get_num_threads() == 1 and cv2.getNumThreads() == 2
    assert numba.get_num_threads() == min(2, numba.config.NUMBA_NUM_THREADS)
    with pytest.raises(ValueError, match="threads must be a whole number"):
        set_threads(2, torch_count=0)


@pytest.mark.parametrize(
    ("app", "overrides", "torch_one"),
    [
        ("track", [], True),  # the numba kernel on the CPU: torch's small tensors, 1 thread
        ("evaluate", [], True),
        ("track", ["cues.backend=numba"], True),
        ("track", ["cues.backend=torch"], False),  # the torch backend: every thread
        ("track", ["compile=true"], False),
        ("track", ["device=cuda"], False),
        ("synth", [], False),
        ("draw", [], False),
    ],
)
def test_torch_gets_one_thread_only_beside_the_numba_kernel(
    app: str, overrides: list[str], torch_one: bool, pools: None, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.delenv("OMP_NUM_THREADS", raising=False)
    with initialize_config_module("torchhmc.conf", version_base="1.3"):
        cfg = compose(app, overrides=["threads=2", *overrides])
    assert apply_threads(cfg, app) == 2
    assert torch.get_num_threads() == (1 if torch_one else 2)
    assert cv2.getNumThreads() == 2
