"""The tracking pipeline as a library: a tracker built from plain settings, without
Hydra, and the search diagnostic that judges it.

    from torchhmc.pipeline import TrackerSettings, build_tracker

    settings = TrackerSettings(filter="partitioned_qrs", budget=500, runs=2)
    result = build_tracker(settings, sequence).track(sequence, seed=0)

settings.py (TrackerSettings), tracker.py (Tracker, build_tracker),
filter_config.py (conf/filter's options, random walk, refine stage),
tracking.py (the frame loop), outputs.py (the run folder), writer.py (the
thread that writes the per-frame outputs beside the loop), search.py (the
search diagnostic). The first pose (init: ground_truth, file, auto) and the
truth fit are the stage below, torchhmc.initial_pose; SearchKnobs and
TruthFits are re-exported here. The names below load on first use, so that
torchhmc.pipeline.tracking can import torchhmc.pipeline.search without a cycle.
"""

from __future__ import annotations

from importlib import import_module
from typing import Any

_EXPORTS = {
    "TrackerSettings": "torchhmc.pipeline.settings",
    "SearchKnobs": "torchhmc.initial_pose.auto_search",
    "Tracker": "torchhmc.pipeline.tracker",
    "build_tracker": "torchhmc.pipeline.tracker",
    "TruthFits": "torchhmc.initial_pose.truth_fit",
}

__all__ = list(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name not in _EXPORTS:
        raise AttributeError(f"module 'torchhmc.pipeline' has no attribute {name!r}")
    return getattr(import_module(_EXPORTS[name]), name)
