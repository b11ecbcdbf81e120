"""Resampling: hand-computed values on a tiny motion, a real 120 -> 30 fps take, bad rates."""

from __future__ import annotations

import numpy as np
import pytest
from mocap_files import CMU, need

from torchhmc.errors import InputError
from torchhmc.motion.asf_amc import read_amc
from torchhmc.motion.resample import resample
from torchhmc.motion.types import Motion


def _tiny(frames: int = 9, fps: float = 120.0) -> Motion:
    """Two joints; joint 0's x is the frame index squared, so interpolation shows."""
    index = np.arange(frames, dtype=np.float64)
    positions = np.zeros((frames, 2, 3))
    positions[:, 0, 0] = index**2
    positions[:, 1, 2] = 1.0 + index
    return Motion(positions, ("a", "b"), (-1, 0), fps, "tiny")


def test_120_to_30_keeps_every_fourth_frame() -> None:
    out = resample(_tiny(), 30.0)
    assert out.fps == 30.0 and out.names == ("a", "b") and out.source == "tiny"
    # 8 frames at 120 fps last 1/15 s: frames at 0, 1/30, 2/30 s = indices 0, 4, 8
    np.testing.assert_allclose(out.positions[:, 0, 0], [0, 16, 64])
    np.testing.assert_allclose(out.positions[:, 1, 2], [1, 5, 9])
    assert out.duration == pytest.approx(_tiny().duration)


def test_120_to_50_interpolates_linearly() -> None:
    out = resample(_tiny(), 50.0)
    # 1/15 s at 50 fps: 4 frames at original indices 0, 2.4, 4.8, 7.2
    # x = index^2 between neighbours: 0, 4 + 0.4 * 5, 16 + 0.8 * 9, 49 + 0.2 * 15
    np.testing.assert_allclose(out.positions[:, 0, 0], [0, 6.0, 23.2, 52.0])
    np.testing.assert_allclose(out.positions[:, 1, 2], [1, 3.4, 5.8, 8.2])


def test_upsampling_and_one_frame() -> None:
    out = resample(_tiny(frames=2, fps=10.0), 40.0)
    np.testing.assert_allclose(out.positions[:, 1, 2], [1, 1.25, 1.5, 1.75, 2])
    single = resample(_tiny(frames=1), 30.0)
    assert single.num_frames == 1 and single.fps == 30.0


@pytest.mark.parametrize("fps", [0, -30, float("nan"), float("inf"), "30"])
def test_bad_rates(fps: object) -> None:
    with pytest.raises(InputError, match=r"^tiny: fps: .*expected frames per second > 0"):
        resample(_tiny(), fps)  # type: ignore[arg-type]
    assert issubclass(InputError, ValueError)


def test_cmu_take_to_30_fps() -> None:
    motion = read_amc(need(CMU / "11_01.amc"), need(CMU / "11.asf"))
    out = resample(motion, 30.0)
    assert out.num_frames == (motion.num_frames - 1) // 4 + 1 == 150
    np.testing.assert_allclose(out.positions, motion.positions[::4], atol=1e-12)
