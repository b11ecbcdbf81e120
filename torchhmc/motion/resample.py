"""Change a motion's frame rate by linear interpolation of joint positions in time."""

from __future__ import annotations

import math
import numbers
from dataclasses import replace

import numpy as np

from torchhmc.errors import InputError
from torchhmc.motion.types import Motion


def resample(motion: Motion, fps: float) -> Motion:
    """The same motion sampled at ``fps`` frames per second.

    New frame k is at time k / fps after the first frame (which is kept as
    it is) and lies inside the original duration: there are
    floor(duration * fps) + 1 frames. Positions (T', J, 3), metres, are
    interpolated linearly between the two nearest original frames; fps must
    be finite and > 0.
    """
    # numbers.Real takes numpy scalars too, and keeps "30" (a string) out
    rate = float(fps) if isinstance(fps, numbers.Real) else math.nan
    if isinstance(fps, bool) or not math.isfinite(rate) or rate <= 0:
        raise InputError(motion.source, "fps", f"{fps!r}, expected frames per second > 0")
    positions = motion.positions
    if motion.num_frames < 2:
        return replace(motion, positions=positions.copy(), fps=rate)
    # The small slack keeps a last frame that falls exactly on the end, up to rounding.
    count = math.floor(motion.duration * rate + 1e-9) + 1
    source_index = np.arange(count) * (motion.fps / rate)  # fractional original frame
    lower = np.minimum(np.floor(source_index).astype(np.int64), motion.num_frames - 2)
    weight = (source_index - lower)[:, None, None]
    out = (1.0 - weight) * positions[lower] + weight * positions[lower + 1]
    return replace(motion, positions=out, fps=rate)
