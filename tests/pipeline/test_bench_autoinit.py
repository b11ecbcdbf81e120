"""scripts/bench_autoinit.py's small case runs end to end: render, the mp4 + Calib.toml
folder, init=auto by default in torchhmc-track, the exports opened, one JSON line."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.slow  # a render and a track run in fresh processes: a minute or more
def test_bench_autoinit_small_case(tmp_path: Path) -> None:
    env = {**os.environ, "OMP_NUM_THREADS": "1", "NUMBA_NUM_THREADS": "1"}
    script = str(ROOT / "scripts" / "bench_autoinit.py")
    done = subprocess.run(
        [sys.executable, script, "--small", "--work", str(tmp_path)],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert done.returncode == 0, done.stderr[-2000:]
    line = json.loads(done.stdout.strip().splitlines()[-1])
    assert line["folder"] == ["Calib.toml", "cam0.mp4", "cam1.mp4", "cam2.mp4"]
    assert line["auto_by_default"] is True
    assert line["exports_open"] == {"json": True, "trc": True, "c3d": True, "bvh": True}
    assert line["frames"] == 15
    for key in ("init_root_error_mm", "first_second_joint_error_mm", "clip_joint_error_mm"):
        assert line[key] > 0
