"""torchhmc-synth end to end: a sequence folder that the loader reads back, and bad options."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from app_runner import Finished, run_app

from torchhmc.sequence.loader import open_sequence

MOCAP = Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "mocap"


def _synth(*args: str) -> Finished:
    """torchhmc-synth in this process (tests/apps/app_runner.py)."""
    return run_app("torchhmc.apps.synth", "progress=false", *args)


def _synth_process(*args: str) -> subprocess.CompletedProcess[str]:
    """torchhmc-synth as a process of its own: the entry point itself."""
    return subprocess.run(
        [sys.executable, "-m", "torchhmc.apps.synth", "progress=false", *args],
        capture_output=True,
        text=True,
        timeout=300,
    )


def test_builtin_motion_to_sequence_and_back(tmp_path: Path) -> None:
    out = tmp_path / "walk"
    done = _synth_process("motion=walking", f"out={out}", "seconds=1.2", "seed=4", "video=png")
    assert done.returncode == 0, done.stderr
    assert f"wrote {out}: 30 frames at 25 fps" in done.stdout
    seq = open_sequence(out)
    assert seq.num_frames == 30 and seq.rig.num_cameras == 3 and seq.has_masks
    meta = seq.metadata
    assert meta["source"] == "builtin:walking" and meta["preset"] == "clean" and meta["seed"] == 4
    assert meta["retarget"]["mean_residual_mm"] < 10.0
    truth = seq.ground_truth
    assert truth is not None and truth.joints.shape == (30, 15, 3)
    assert (
        truth.names[0] == "pelvis"
        and truth.fit_poses is not None
        and truth.fit_poses.shape[1] == 22
    )
    # the ground-truth joints project onto the rendered person in every camera
    inside = []
    for frame in seq.frames(stop=30, start=0):
        pixels, _ = seq.rig.project(torch.from_numpy(truth.joints[frame.index]))
        px = pixels.round().long().numpy()
        for c in range(3):
            x, y = np.clip(px[c, :, 0], 0, 639), np.clip(px[c, :, 1], 0, 479)
            inside.append(frame.masks[c][y, x].mean())
    assert np.mean(inside) > 0.9
    # the image differs from the background plate where the mask is, and matches elsewhere
    plates = seq.background()
    frame = next(seq.frames())
    diff = np.abs(frame.images.astype(int) - plates.astype(int)).max(-1)
    assert diff[frame.masks].mean() > 3 * diff[~frame.masks].mean()


def test_refuses_overwrite_and_bad_options(tmp_path: Path) -> None:
    out = tmp_path / "seq"
    assert _synth("motion=jumping_jacks", f"out={out}", "seconds=0.4", "fit_fps=0").returncode == 0
    before = (out / "metadata.json").read_text()
    again = _synth("motion=jumping_jacks", f"out={out}", "seconds=0.4", "fit_fps=0")
    assert again.returncode == 2 and "exists and is not empty; pass overwrite=true" in again.stderr
    assert (out / "metadata.json").read_text() == before
    replaced = _synth("motion=pointing", f"out={out}", "seconds=0.4", "fit_fps=0", "overwrite=true")
    assert replaced.returncode == 0
    assert json.loads((out / "metadata.json").read_text())["source"] == "builtin:pointing"
    unknown = _synth("motion=moonwalk", f"out={tmp_path / 'x'}")
    assert (
        unknown.returncode == 2
        and "moonwalk: motion: no such file, and not a built-in motion" in unknown.stderr
    )
    missing_out = _synth("motion=walking")
    assert missing_out.returncode == 2 and "out" in missing_out.stderr
    assert not (tmp_path / "x").exists()


def test_recorded_motion_with_its_licence(tmp_path: Path) -> None:
    path = MOCAP / "bandai-namco" / "dataset-2_wave-right-hand_normal_001.bvh"
    if not path.exists():
        pytest.skip(f"shared mocap data absent: {path}")
    out = tmp_path / "wave"
    done = _synth(f"motion={path}", f"out={out}", "seconds=0.6", "preset=hard")
    assert done.returncode == 0, done.stderr
    meta = open_sequence(out).metadata
    assert meta["skeleton_map"] == "bandai" and "CC BY-NC 4.0" in meta["licence"]
    assert meta["preset"] == "hard" and meta["num_frames"] == 15
    late = _synth(f"motion={path}", f"out={tmp_path / 'late'}", "seconds=1", "start=50")
    assert late.returncode == 2 and "start: 50 s leaves 0 frames" in late.stderr
    assert not (tmp_path / "late").exists()


def test_amc_without_its_skeleton_names_the_option(tmp_path: Path) -> None:
    amc = MOCAP / "cmu" / "13_30.amc"
    if not amc.exists():
        pytest.skip(f"shared mocap data absent: {amc}")
    done = _synth(f"motion={amc}", f"out={tmp_path / 'f'}", "seconds=0.5")
    assert done.returncode == 2 and "skeleton" in done.stderr and "13.asf" in done.stderr


def test_play_back_and_forth_never_jumps() -> None:
    from torchhmc.synth.synthesis import play_back_and_forth

    clip = np.arange(4, dtype=float)[:, None, None] * np.ones((1, 2, 3))
    played = play_back_and_forth(clip, 11)
    np.testing.assert_array_equal(played[:, 0, 0], [0, 1, 2, 3, 2, 1, 0, 1, 2, 3, 2])
    assert np.abs(np.diff(played, axis=0)).max() == 1.0


def test_pingpong_makes_a_long_sequence_of_a_short_clip(tmp_path: Path) -> None:
    out = tmp_path / "pp"
    done = _synth(
        "motion=pointing", f"out={out}", "seconds=0.8", "clip=0.4", "loop=pingpong", "fit_fps=0"
    )
    assert done.returncode == 0, done.stderr
    truth = open_sequence(out).ground_truth
    assert truth is not None and len(truth.joints) == 20
    # the clip's 10 frames turn at frame 9: frames 8 and 10 are the same pose
    np.testing.assert_allclose(truth.joints[10], truth.joints[8], atol=1e-6)
    assert not np.allclose(truth.joints[9], truth.joints[8])
    bad = _synth("motion=pointing", f"out={tmp_path / 'b'}", "seconds=1", "loop=circle")
    assert bad.returncode == 2 and "loop" in bad.stderr
