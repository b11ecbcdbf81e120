"""Change a motion's frame rate by linear interpolation of joint positions in time."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from torchhmc.errors import InputError
from torchhmc.field_checks import number
from torchhmc.motion.types import Motion


def resampled_length(motion: Motion, fps: float) -> int:
    """How many frames :func:`resample` makes at ``fps``: floor(duration * fps) + 1."""
    if motion.num_frames < 2:
        return motion.num_frames
    # The small slack keeps a last frame that falls exactly on the end, up to rounding.
    return math.floor(motion.duration * fps + 1e-9) + 1


def resample(motion: Motion, fps: float, first: int = 0, count: int | None = None) -> Motion:
    """The same motion sampled at ``fps`` frames per second.

    New frame k is at time k / fps after the first frame (which is kept as
    it is) and lies inside the original duration: there are
    floor(duration * fps) + 1 frames. Positions (T', J, 3), metres, are
    interpolated linearly between the two nearest original frames; fps must
    be finite and > 0. ``first``, ``count``: only new frames first ..
    first + count - 1 are made (the clip, so memory follows the clip and not
    the recording's length); the same numbers as those rows of the whole.
    """
    # numpy scalars pass too; "30" (a string) and True do not
    if not number(above=0).accepts(fps):
        raise InputError(motion.source, "fps", f"{fps!r}, expected frames per second > 0")
    rate = float(fps)
    positions = motion.positions
    if motion.num_frames < 2:
        return replace(motion, positions=positions.copy(), fps=rate)
    total = resampled_length(motion, rate)
    first = min(max(first, 0), total)
    stop = total if count is None else min(total, first + max(count, 0))
    source_index = np.arange(first, stop) * (motion.fps / rate)  # fractional original frame
    lower = np.minimum(np.floor(source_index).astype(np.int64), motion.num_frames - 2)
    weight = (source_index - lower)[:, None, None]
    out = (1.0 - weight) * positions[lower] + weight * positions[lower + 1]
    return replace(motion, positions=out, fps=rate)
