"""The full-data grid's archive in results/full (docs/study.md, "Keeping a long study"):
whole, paired, and resumable by the current code: each archived job's settings groups
are what conf/ composes for that job today, so a later sitting's study skips it rather
than refusing it (a changed default that enters the fingerprint fails here first)."""

from __future__ import annotations

from pathlib import Path

import pytest
from hydra import compose, initialize_config_module

from torchhmc.apps.common import group_node
from torchhmc.evaluate.archive import DROPPED
from torchhmc.evaluate.job_settings import _without_later_keys
from torchhmc.evaluate.metrics import CRITERIA
from torchhmc.evaluate.records import ResultsStore
from torchhmc.fingerprint import fingerprint

ARCHIVE = Path(__file__).resolve().parents[2] / "results" / "full"
GROUPS = ("filter", "cues", "observe", "body")


@pytest.fixture(scope="module")
def jobs() -> list:
    if not (ARCHIVE / "records").is_dir():
        pytest.skip(f"{ARCHIVE}: no archive in this checkout")
    return ResultsStore(ARCHIVE).jobs_with_draws()


def test_the_archive_is_whole_and_slim(jobs) -> None:
    cells = {(r["sequence"], r["filter"], int(r["budget"])) for r, _ in jobs}
    assert len(cells) == len(jobs) == 13 * 6 * 5  # every clip, filter and budget once
    assert {b for _, _, b in cells} == {100, 200, 500, 1000, 2000}
    for record, draws in jobs:
        assert set(draws) == set(CRITERIA), record["key"]
        assert all(len(d) == 1000 for d in draws.values()), record["key"]
        assert record["study"] == "full" and record["runs"] == 30 and record["renderings"] == 3
        assert fingerprint(record["settings"]) == record["fingerprint"], record["key"]
    for npz in (ARCHIVE / "records").glob("*.npz"):
        import numpy as np

        with np.load(npz) as data:
            assert not set(DROPPED) & set(data.files), npz.name


def test_the_archived_jobs_resume_under_todays_config(jobs) -> None:
    """One job per (filter, cues) pair of the archive: its recorded groups against
    today's composition of conf/evaluate.yaml with study=full and that job's choices."""
    seen: dict[tuple[str, str], dict] = {}
    for record, _ in jobs:
        cues = "all_edges" if record["filter"] == "partitioned_annealed" else "all"
        seen.setdefault((record["filter"], cues), record)
    assert len(seen) == 6
    for (filter_name, cues), record in seen.items():
        with initialize_config_module("torchhmc.conf", version_base="1.3"):
            cfg = compose(
                "evaluate",
                overrides=["study=full", "out=/study", f"cues={cues}", f"filter={filter_name}"],
            )
        today = _without_later_keys({g: group_node(cfg, g) for g in GROUPS})
        for group in GROUPS:
            assert record["settings"][group] == today[group], (record["key"], group)
