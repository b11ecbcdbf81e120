"""init=auto's search knobs from conf/: the ``auto_init`` block of torchhmc-track and
torchhmc-evaluate reaches the search, and its shipped values are SearchKnobs' defaults.

The search itself is replaced by a recorder that stops the run (an InputError, so the
app ends with status 2 before tracking): what it was given is compared with the
command line's overrides. Bad values: tests/apps/test_bad_input.py; the library's
checks: tests/pipeline/test_tracker.py.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import yaml
from app_runner import Finished, run_app

from torchhmc.apps import evaluate
from torchhmc.body.model import BodyModel
from torchhmc.camera.calibration import load_rig
from torchhmc.errors import InputError
from torchhmc.fingerprint import fingerprint
from torchhmc.initial_pose import choice
from torchhmc.initial_pose.auto_search import SearchKnobs
from torchhmc.resources import config_dir
from torchhmc.sequence import format as fmt
from torchhmc.sequence.writer import SequenceWriter

FRAMES = 2
#: The overrides and the knobs they must give (every other knob its default).
OVERRIDES = ("auto_init.particles=7", "auto_init.shrink=0.5", "auto_init.heading_deg=33")
ASKED = SearchKnobs(particles=7, shrink=0.5, heading_deg=33.0)


@pytest.fixture(scope="module")
def sequence(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Two frames of a box-shaped person in the default rig, with its own masks and a truth
    (torchhmc-evaluate takes sequences with ground truth only)."""
    out = tmp_path_factory.mktemp("auto_knobs") / "seq"
    rig = load_rig("trinocular")
    names = BodyModel.load("cones22").spec.evaluation_joint_names
    w, h = rig.image_sizes[0]
    plates = np.zeros((rig.num_cameras, h, w, 3), np.uint8)
    with SequenceWriter(out, rig, 25.0, video="png") as writer:
        writer.write_background(plates)
        for _ in range(FRAMES):
            images, masks = plates.copy(), np.zeros((rig.num_cameras, h, w), bool)
            masks[:, 100:300, 200:300] = True
            images[masks] = 200
            writer.write_frame(images, masks)
        truth = fmt.GroundTruth(
            joints=np.zeros((FRAMES, len(names), 3), np.float32),
            names=names,
            fps=25.0,
            frames=np.arange(FRAMES),
        )
        writer.finish(truth, {"source": "test"})
    return out


@pytest.fixture
def received(monkeypatch: pytest.MonkeyPatch) -> list[SearchKnobs]:
    """The knobs the search is called with, each call; the call then stops the run."""
    calls: list[SearchKnobs] = []

    def record(*args: object, knobs: SearchKnobs | None = None, **kwargs: object) -> None:
        calls.append(knobs)
        raise InputError("recorder", "init", "stopped before the search")

    monkeypatch.setattr(choice, "auto_initial_pose", record)
    return calls


@pytest.mark.parametrize("app", ["track", "evaluate"])
def test_the_shipped_block_is_search_knobs_defaults(app: str) -> None:
    block = yaml.safe_load((config_dir() / f"{app}.yaml").read_text())["auto_init"]
    defaults = dataclasses.asdict(SearchKnobs())
    assert block == defaults
    assert {k: type(v) for k, v in block.items()} == {k: type(v) for k, v in defaults.items()}


def _track_auto(sequence: Path, out: Path, *more: str) -> Finished:
    """torchhmc-track with init=auto on ``sequence`` into ``out``, the overrides ``more``."""
    return run_app(
        "torchhmc.apps.track",
        f"data={sequence}",
        f"out={out}",
        "init=auto",
        "progress=false",
        *more,
    )


def test_track_overrides_reach_the_search(
    sequence: Path, tmp_path: Path, received: list[SearchKnobs]
) -> None:
    done = _track_auto(sequence, tmp_path / "run", *OVERRIDES)
    assert done.returncode == 2 and "recorder: init: stopped before the search" in done.stderr
    assert received == [ASKED]
    assert not (tmp_path / "run").exists()


def test_evaluate_overrides_reach_the_search_and_the_jobs_fingerprint(
    sequence: Path, tmp_path: Path, received: list[SearchKnobs], monkeypatch: pytest.MonkeyPatch
) -> None:
    printed: list[dict] = []

    def record(settings: dict) -> str:
        printed.append(settings)
        return fingerprint(settings)

    monkeypatch.setattr(evaluate, "fingerprint", record)
    done = run_app(
        "torchhmc.apps.evaluate",
        f"data={sequence}",
        f"out={tmp_path / 'study'}",
        "init=auto",
        "runs=1",
        "progress=false",
        "tensorboard=false",
        *OVERRIDES,
    )
    assert done.returncode == 2 and "recorder: init: stopped before the search" in done.stderr
    assert received == [ASKED]
    # a study's record is refused when resumed with other knobs (it names auto_init)
    assert printed[0]["init"] == "auto" and printed[0]["auto_init"] == dataclasses.asdict(ASKED)


@pytest.mark.slow  # 4 s of Hydra's multirun set-up; the fast representative: the test above
def test_evaluate_fingerprints_the_knobs_only_with_init_auto(
    sequence: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """With the study's init=ground_truth the knobs change nothing: the fingerprints of
    studies made before the block existed stay the same."""
    printed: list[dict] = []

    def record(settings: dict) -> str:
        printed.append(settings)
        raise InputError("recorder", "fingerprint", "stopped before the job")

    monkeypatch.setattr(evaluate, "fingerprint", record)
    done = run_app(
        "torchhmc.apps.evaluate",
        f"data={sequence}",
        f"out={tmp_path / 'study'}",
        "runs=1",
        "progress=false",
        *OVERRIDES,
    )
    assert done.returncode == 2 and "recorder: fingerprint: stopped" in done.stderr
    assert printed[0]["init"] == "ground_truth" and "auto_init" not in printed[0]


def test_track_without_overrides_searches_with_the_defaults(
    sequence: Path, tmp_path: Path, received: list[SearchKnobs]
) -> None:
    done = _track_auto(sequence, tmp_path / "run")
    assert done.returncode == 2, done.stderr
    assert received == [SearchKnobs()]
