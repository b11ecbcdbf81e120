"""The tracking pipeline as a library: a tracker built from plain settings, without
Hydra, and the search diagnostic that judges it.

    from torchhmc.pipeline import TrackerSettings, build_tracker

    settings = TrackerSettings(filter="partitioned_qrs", budget=500, runs=2)
    result = build_tracker(settings, sequence).track(sequence, seed=0)

settings.py (TrackerSettings), tracker.py (Tracker, build_tracker),
filter_config.py (conf/filter's options, random walk, refine stage),
initial_pose.py, config_files.py (plain YAML and shipped groups by name),
tracking.py (the frame loop), outputs.py (the run folder), writer.py (the
thread that writes the per-frame outputs beside the loop), truth_fit.py (the
fit of the ground truth, once per sequence, stored beside it), progress.py
(what the long start-up steps say), search.py (the search diagnostic). The
names below load on first use, so that torchhmc.pipeline.tracking can import
torchhmc.pipeline.search without a cycle.
"""

from __future__ import annotations

from importlib import import_module
from typing import Any

_EXPORTS = {
    "TrackerSettings": "torchhmc.pipeline.settings",
    "SearchKnobs": "torchhmc.pipeline.auto_init",
    "Tracker": "torchhmc.pipeline.tracker",
    "build_tracker": "torchhmc.pipeline.tracker",
    "TruthFits": "torchhmc.pipeline.truth_fit",
}

__all__ = list(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name not in _EXPORTS:
        raise AttributeError(f"module 'torchhmc.pipeline' has no attribute {name!r}")
    return getattr(import_module(_EXPORTS[name]), name)
