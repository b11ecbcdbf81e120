"""Fixtures for the motion tests; the data paths live in mocap_files.py."""

from __future__ import annotations

import pytest


def _check_body(motion, moving_links: tuple[str, ...] = (), upright: tuple[str, str] = ("", "")):
    """Finite positions, rigid bones (within 1 mm) and a head above the ankles in every frame.

    moving_links: joints whose link to the parent is a translation, not a bone
    (Bandai's Hips under a fixed joint_Root). upright: (head joint, ankle joint).
    """
    import numpy as np

    positions = motion.positions
    assert positions.shape == (motion.num_frames, len(motion.names), 3)
    assert np.isfinite(positions).all()
    children = [
        j for j, p in enumerate(motion.parents) if p >= 0 and motion.names[j] not in moving_links
    ]
    parents = [motion.parents[j] for j in children]
    lengths = np.linalg.norm(positions[:, children] - positions[:, parents], axis=-1)
    spread = lengths.max(axis=0) - lengths.min(axis=0)
    worst = int(np.argmax(spread))
    assert spread.max() < 1e-3, f"bone {motion.names[children[worst]]}: {spread.max() * 1e3} mm"
    head, ankle = upright
    if head:
        assert (motion.joint(head)[:, 2] > motion.joint(ankle)[:, 2] + 0.5).all()


@pytest.fixture
def check_body():
    """The body checks every reader's output must pass: see _check_body."""
    return _check_body
