"""torchhmc-track fit_move=S: the move's share in metrics.json and its checks in the
frame's likelihood calls; bad values refused in one line, nothing written."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from app_runner import run_app
from test_track import sequence  # noqa: F401  (the module's rendered walk)

from torchhmc.errors import InputError
from torchhmc.pipeline import TrackerSettings
from torchhmc.pipeline.fit_move import CHECK_CALLS

RUN = ("progress=false", "budget=60", "runs=2", "frames=4", "seed=1", "overlay=false")
QUIET = ("plot=false", "tensorboard=false", "search_diagnostic=false")


def _metrics(folder: Path, out: Path, steps: int, *more: str) -> dict:
    """metrics.json of a run of the rendered walk with fit_move=steps (and ``more``)."""
    done = run_app(
        "torchhmc.apps.track",
        f"data={folder}",
        *RUN,
        *QUIET,
        f"out={out}",
        f"fit_move={steps}",
        *more,
    )
    assert done.returncode == 0, done.stderr
    return json.loads((out / "metrics.json").read_text())


def test_fit_move_reports_its_share_and_counts_its_checks(
    sequence: Path,  # noqa: F811
    tmp_path: Path,
) -> None:
    still, moving = (_metrics(sequence, tmp_path / f"move{steps}", steps) for steps in (0, 3))
    assert still["fit_move"] == 0 and "fit_move_share_per_run" not in still
    assert moving["fit_move"] == 3 and moving["fit_move_every"] == 1
    shares = moving["fit_move_share_per_run"]
    assert len(shares) == 2 and all(0 <= s <= 1 for s in shares) and max(shares) > 0
    calls = still["likelihood_calls_per_frame"] + CHECK_CALLS
    assert moving["likelihood_calls_per_frame"] == calls


@pytest.mark.parametrize(
    "option",
    ["fit_move=-1", "fit_move=abc", "fit_move=2.5", "fit_move_every=0", "fit_move_every=x"],
)
def test_a_bad_fit_move_is_one_line_and_writes_nothing(
    sequence: Path,  # noqa: F811
    tmp_path: Path,
    option: str,
) -> None:
    out = tmp_path / "run"
    done = run_app("torchhmc.apps.track", f"data={sequence}", *RUN, f"out={out}", option)
    assert done.returncode == 2, done.stderr
    assert option.split("=")[0] in done.stderr and "Traceback" not in done.stderr
    assert len(done.stderr.strip().splitlines()) == 1, done.stderr
    assert not out.exists()


def test_tracker_settings_check_fit_move() -> None:
    assert TrackerSettings(fit_move=10).fit_move == 10
    with pytest.raises(InputError) as caught:
        TrackerSettings(fit_move=-2)
    assert caught.value.source == "settings" and caught.value.field == "fit_move"
    assert TrackerSettings(fit_move_every=5).fit_move_every == 5
    with pytest.raises(InputError) as caught:
        TrackerSettings(fit_move_every=0)
    assert caught.value.field == "fit_move_every"


@pytest.mark.parametrize(("every", "moved"), [(1, 3), (2, 2)])
def test_the_later_passes_of_smooth_passes_move_as_the_forward_run(
    sequence: Path,  # noqa: F811
    tmp_path: Path,
    every: int,
    moved: int,
) -> None:
    """smooth=passes:2's backward pass steps every frame but its first (4 frames: 3),
    each with the move's two checked poses when fit_move is on: every one, or with
    fit_move_every=2 the frames the forward run moved (0 and 2)."""
    calls = {
        steps: _metrics(
            sequence,
            tmp_path / f"passes{steps}",
            steps,
            "smooth=passes:2",
            f"fit_move_every={every}",
        )["smoothing_likelihood_calls_per_frame"]
        for steps in (0, 3)
    }
    assert calls[3] - calls[0] == pytest.approx(CHECK_CALLS * moved / 4, abs=0.06)
