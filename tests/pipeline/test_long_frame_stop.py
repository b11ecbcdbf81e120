"""A stop request ends a long frame between blocks of likelihood evaluations (issue 25:
Ctrl-C during ``runs=100000`` waited for the whole frame), and a normal frame is finished."""

from __future__ import annotations

from pathlib import Path

import pytest
from scenes import rendered_scene

from torchhmc.pipeline import TrackerSettings, build_tracker
from torchhmc.sequence.loader import open_sequence


@pytest.fixture(scope="module")
def walk(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return rendered_scene(tmp_path_factory.mktemp("stop"), "walking", 2.0, 0.2).path


def _tracker(walk: Path):
    seq = open_sequence(walk)
    # 12 runs x 500 particles: every partition stage scores several blocks of 1024 poses
    settings = TrackerSettings(filter="partitioned_qrs", budget=1000, runs=12, cues="all")
    tracker = build_tracker(settings, seq)
    return seq, tracker


def _counting(tracker) -> list[int]:
    """Counts the likelihood's blocks (a list of one int, updated in place)."""
    blocks = [0]
    score = tracker.likelihood._block_costs

    def counted(*args, **kwargs):
        blocks[0] += 1
        return score(*args, **kwargs)

    tracker.likelihood._block_costs = counted
    return blocks


def test_a_stop_drops_a_long_frame_between_blocks(walk: Path) -> None:
    seq, tracker = _tracker(walk)
    blocks = _counting(tracker)
    tracker.track(seq, seed=0, stop=1, diagnose=False)
    per_frame = blocks[0] - 1  # less the kernel's warm-up call before the first frame
    blocks[0] = 0
    mark: list[int] = []  # the blocks scored when the second frame was done

    def on_frame(frame, obs, record) -> None:
        if frame.index == 1:
            mark.append(blocks[0])

    result = tracker.track(
        seq,
        seed=0,
        stop=4,
        diagnose=False,
        on_frame=on_frame,
        # asked for once the third frame has begun scoring (not by the check after a frame)
        should_stop=lambda: bool(mark) and blocks[0] > mark[0],
        long_frame_s=0.0,  # every frame counts as long
    )
    assert result.joints.shape[1] == 2  # the third frame was dropped, not finished
    assert blocks[0] < 1 + 3 * per_frame  # ... after part of its blocks


def test_a_stop_inside_the_first_long_frame_is_an_interrupt(walk: Path) -> None:
    seq, tracker = _tracker(walk)
    with pytest.raises(KeyboardInterrupt):
        tracker.track(
            seq, seed=0, stop=2, diagnose=False, should_stop=lambda: True, long_frame_s=0.0
        )


def test_a_normal_frame_is_finished_before_the_stop(walk: Path) -> None:
    seq, tracker = _tracker(walk)
    result = tracker.track(seq, seed=0, stop=3, diagnose=False, should_stop=lambda: True)
    assert result.joints.shape[1] == 1  # the frame in progress finished, then the stop
