"""Rendering blocks (runs split over renderings) and the statistics upgrade of old records."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from torchhmc.evaluate.blocks import block_seed, block_sizes, join_results, join_search
from torchhmc.evaluate.cell import upgrade_statistics
from torchhmc.evaluate.metrics import STATISTICS_VERSION, MetricSettings, study_metrics
from torchhmc.evaluate.records import ResultsStore
from torchhmc.evaluate.sequences import RENDERING_SEED_STRIDE, rendering_entry
from torchhmc.pipeline.tracking import TrackResult


def test_block_sizes_split_the_runs_evenly() -> None:
    assert block_sizes(30, 3) == [10, 10, 10]
    assert block_sizes(7, 3) == [3, 2, 2]
    assert block_sizes(5, 1) == [5]
    with pytest.raises(ValueError, match="renderings"):
        block_sizes(2, 3)


def test_block_seeds_are_the_plain_seed_alone_and_never_shared() -> None:
    assert block_seed(7, 1, 0) == 7
    seeds = [block_seed(s, 3, k) for s in range(20) for k in range(3)]
    assert len(set(seeds)) == len(seeds)


def test_rendering_entries() -> None:
    entry = {"motion": "m.bvh", "seed": 4}
    assert rendering_entry("walk", entry, 0) == ("walk", entry)
    name, second = rendering_entry("walk", entry, 2)
    assert name == "walk__r2" and second == {
        "motion": "m.bvh",
        "seed": 4 + 2 * RENDERING_SEED_STRIDE,
    }


def _result(runs: int, value: float, seconds: float) -> TrackResult:
    t, j = 4, 2
    return TrackResult(
        poses=np.full((runs, t, 3), value),
        joints=np.full((runs, t, j, 3), value),
        names=("a", "b"),
        ess=np.full((t, runs, 1), value),
        calls=np.full(t, 100.0 * value),
        seconds=np.full(t, seconds),
        error_mm=np.full((runs, t), value),
        estimate_log_l=np.full((runs, t), -value),
        truth_log_l=np.full(t, -10.0 * value),
    )


def test_join_results_concatenates_runs_in_block_order() -> None:
    joined = join_results([_result(2, 1.0, 0.5), _result(1, 2.0, 0.25)])
    assert joined.joints.shape == (3, 4, 2, 3) and joined.ess.shape == (4, 3, 1)
    np.testing.assert_array_equal(joined.joints[:, 0, 0, 0], [1.0, 1.0, 2.0])
    np.testing.assert_allclose(joined.calls, (2 * 100 + 200) / 3)  # per run, weighted
    np.testing.assert_allclose(joined.seconds, 0.75)  # the job's wall time
    np.testing.assert_array_equal(joined.truth_log_l, -10.0)  # block 0's
    np.testing.assert_array_equal(joined.estimate_log_l[:, 0], [-1.0, -1.0, -2.0])
    other = _result(1, 1.0, 0.1)
    other.names = ("a", "c")
    with pytest.raises(ValueError, match="same frames and joints"):
        join_results([_result(1, 1.0, 0.1), other])


def test_join_search_weights_by_runs() -> None:
    joined = join_search([{"gap": 1.0}, {"gap": 4.0}], [2, 1])
    assert joined == {"gap": pytest.approx(2.0)}
    assert join_search([{"gap": 1.0}, {}], [1, 1]) == {}


def test_old_records_get_their_statistics_recomputed(tmp_path: Path) -> None:
    """A record without ``statistics`` (the bias with its floor, no draws): upgraded in place
    from its float32 estimates to what evaluate gives now, the rest of the record kept."""
    rng = np.random.default_rng(0)
    truth = rng.normal(size=(6, 3, 3))  # (F, J, 3): frames 1..4 tracked
    frames = np.arange(1, 5)
    estimates = (truth[frames][None] + rng.normal(0, 0.05, (5, 4, 3, 3))).astype(np.float32)
    store = ResultsStore(tmp_path)
    record = {
        "key": "s__qrs__b10",
        "sequence": "s",
        "filter": "qrs",
        "budget": 10,
        "joint_names": ["c", "a", "b"],
        "metrics": {"bias_mm": -1.0},
        "fps": 3.0,
    }
    names = ["a", "b", "c"]
    store.write(record, {"estimates": estimates, "frames": frames})
    settings = MetricSettings(bootstrap=50)
    upgrade_statistics(store, "s__qrs__b10", truth, names, settings)
    got = json.loads(store.record_path("s__qrs__b10").read_text())
    want = study_metrics(estimates.astype(np.float64), truth[frames][:, [2, 0, 1]], settings)
    assert got["statistics"] == STATISTICS_VERSION and got["fps"] == 3.0
    assert got["metrics"] == pytest.approx(want.flat())
    with np.load(tmp_path / "records" / "s__qrs__b10.npz") as data:
        np.testing.assert_array_equal(data["estimates"], estimates)
        np.testing.assert_allclose(data["draws_bias_mm"], want.draws["bias_mm"])
