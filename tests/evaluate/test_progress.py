"""The progress line of a long study: its counts and estimate, checked by hand on a fake
ledger, the sitting's grid size as Hydra's basic sweeper makes it, and the sitting's
TensorBoard run."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from torchhmc.evaluate.progress import (
    LEDGER,
    PROGRESS_LOG,
    Finished,
    duration,
    estimate,
    job_ended,
    log_finished,
    progress_line,
    read_ledger,
    sweep_size,
)
from torchhmc.evaluate.records import ResultsStore

# A sitting of 10 jobs that began at t = 1000 s: a tracked, b skipped (a record
# existed), c tracked, then a again (run once more after its worker was killed).
LEDGER_ENTRIES = [
    Finished("a", "tracked", 90.0, 1100.0),
    Finished("b", "skipped", 0.5, 1101.0),
    Finished("c", "tracked", 190.0, 1300.0),
    Finished("a", "tracked", 95.0, 1400.0),
]
BASIC = "hydra._internal.core_plugins.basic_sweeper.BasicSweeper"


def test_counts_and_estimate_by_hand() -> None:
    progress = estimate(LEDGER_ENTRIES, total=10, started=1000.0, now=1400.0)
    # a, b, c done once each; a and c tracked; 400 s elapsed
    assert (progress.done, progress.tracked, progress.remaining) == (3, 2, 7)
    assert progress.elapsed_s == 400.0
    assert progress.eta_s == pytest.approx(400.0 / 2 * 7)  # 1400 s
    line = progress_line(LEDGER_ENTRIES[-1], progress)
    assert line == "[3/10] a: tracked in 95.0 s; 7 remain, about 23 min 20 s left"


def test_the_ends_of_a_sitting() -> None:
    # only skipped jobs so far: no pace to go by
    skipped = estimate(LEDGER_ENTRIES[1:2], total=10, started=1000.0, now=1101.0)
    assert skipped.eta_s is None
    assert progress_line(LEDGER_ENTRIES[1], skipped) == "[1/10] b: done before in 0.5 s; 9 remain"
    whole = estimate(LEDGER_ENTRIES, total=3, started=1000.0, now=1400.0)
    assert whole.remaining == 0 and whole.eta_s == 0.0
    assert progress_line(LEDGER_ENTRIES[-1], whole).endswith(
        "none remain, the sitting took 6 min 40 s"
    )
    unknown = estimate(LEDGER_ENTRIES, total=None, started=1000.0, now=1400.0)
    assert unknown.remaining is None and unknown.eta_s is None
    assert (
        progress_line(LEDGER_ENTRIES[0], unknown)
        == "[3] a: tracked in 90.0 s; of a grid of unknown size"
    )
    assert [duration(s) for s in (42.4, 185, 7800)] == ["42 s", "3 min 5 s", "2 h 10 min"]


def test_the_grid_size_is_the_basic_sweepers() -> None:
    sweeper = {
        "_target_": BASIC,
        "params": {"data": "walk", "filter": "a,b,c,d,e", "budget": "100,200"},
    }
    assert sweep_size(sweeper, ["study=quick", "out=x"]) == 10
    # a key on the command line replaces the preset's sweep of it
    assert sweep_size(sweeper, ["filter=qrs", "budget=20,40,60", "runs=2"]) == 3
    assert sweep_size({"_target_": BASIC, "params": None}, ["data=s1,s2", "budget=1,2"]) == 4
    assert sweep_size({"_target_": "hydra_plugins.optuna.OptunaSweeper"}, ["budget=1,2"]) is None
    assert sweep_size({"_target_": BASIC}, ["budget=range(100,500,100)", "runs=2"]) == 4
    assert sweep_size({"_target_": BASIC}, ["dynamics_scale=interval(0.5,2)"]) is None


def _record(store: ResultsStore, key: str, budget: int, rmse: float) -> None:
    metrics = {
        f"{m}{s}": rmse + {"": 0.0, "_lo": -5.0, "_hi": 5.0}[s]
        for m in ("rmse_mm", "dispersion_mm", "failure_rate", "bias_mm")
        for s in ("", "_lo", "_hi")
    }
    record = {"key": key, "sequence": "walk", "filter": "qrs", "budget": budget, "metrics": metrics}
    store.records_dir.mkdir(parents=True, exist_ok=True)
    store.record_path(key).write_text(json.dumps(record))


def test_jobs_of_a_sitting_count_in_turn(tmp_path: Path) -> None:
    store = ResultsStore(tmp_path / "study")
    sweep = store.root / "hydra" / "2026-12-18_10-00-00"
    sweep.mkdir(parents=True)
    multirun = {
        "hydra": {
            "sweeper": {"_target_": BASIC, "params": {"filter": "qrs", "budget": "100,200,500"}},
            "overrides": {"task": ["study=quick", f"out={store.root}"]},
        }
    }
    (sweep / "multirun.yaml").write_text(json.dumps(multirun))  # YAML reads JSON
    lines = []
    for key, status in (("walk__qrs__b100", "skipped"), ("walk__qrs__b200", "tracked")):
        _record(store, key, int(key.rsplit("b", 1)[1]), 100.0)
        lines.append(job_ended(store, sweep, key, status, 2.0, tensorboard=False))
    assert lines[0].startswith("[1/3] walk__qrs__b100: done before in 2.0 s; 2 remain")
    assert lines[1].startswith("[2/3] walk__qrs__b200: tracked in 2.0 s; 1 remain, about ")
    assert [e.key for e in read_ledger(sweep / LEDGER)] == ["walk__qrs__b100", "walk__qrs__b200"]
    log = (store.root / PROGRESS_LOG).read_text().splitlines()
    assert [line.split(" ", 3)[3] for line in log] == lines
    assert all(line.split()[2] == sweep.name for line in log)
    # a line a killed writer left half-written is passed over
    with (sweep / LEDGER).open("a") as fh:
        fh.write('{"key": "walk__qrs__b5')
    assert len(read_ledger(sweep / LEDGER)) == 2


def test_the_sittings_tensorboard_run_fills_in(tmp_path: Path) -> None:
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    folder = tmp_path / "sittings" / "2026-12-18_10-00-00"
    store = ResultsStore(tmp_path / "study")
    done = []
    # finished out of budget order, as parallel jobs do; each job writes its own file
    for budget, rmse in ((200, 80.0), (100, 120.0)):
        key = f"walk__qrs__b{budget}"
        _record(store, key, budget, rmse)
        done.append(Finished(key, "tracked", 3.0, 1000.0 + budget))
        progress = estimate(done, total=2, started=1000.0, now=1000.0 + budget)
        log_finished(folder, done[-1], progress, store.read(key) or {})
    log = EventAccumulator(str(folder))
    log.Reload()
    rmse = sorted((e.step, e.value) for e in log.Scalars("rmse_mm/walk/qrs"))
    assert rmse == [(100, 120.0), (200, 80.0)]
    assert sorted((e.step, e.value) for e in log.Scalars("progress/remaining")) == [(1, 1), (2, 0)]
    texts = sorted(log.Tensors("cells/text_summary"), key=lambda e: e.step)
    first = texts[0].tensor_proto.string_val[0].decode()
    assert first.startswith("walk__qrs__b200: tracked in 3.0 s; RMSE 80.0 mm [75.0, 85.0]")
