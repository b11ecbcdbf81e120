"""A recorded motion: joint positions over time in torchhmc's world frame."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Motion:
    """Joint positions of one recording.

    positions: (T, J, 3) float64, metres, torchhmc's world frame (z up; a
    y-up file is turned by +90 degrees about x: (x, y, z) -> (x, -z, y)).
    names: J joint names as in the file (End Sites get "<parent>_end").
    parents: J parent indices, -1 for the root.
    fps: frames per second. source: the file it came from.
    bone_ends: False when a joint's position is where its bone starts (BVH),
    True when it is where its bone ends (ASF/AMC: "lfemur" is the knee).
    """

    positions: np.ndarray
    names: tuple[str, ...]
    parents: tuple[int, ...]
    fps: float
    source: str
    bone_ends: bool = False

    @property
    def num_frames(self) -> int:
        return int(self.positions.shape[0])

    @property
    def duration(self) -> float:
        """Seconds from the first to the last frame."""
        return (self.num_frames - 1) / self.fps

    def joint(self, name: str) -> np.ndarray:
        """(T, 3) positions of one joint, metres."""
        return self.positions[:, self.names.index(name)]
