"""Every key of the shipped conf/ files maps to a settings field, and every field to a key.

The settings dataclasses (torchhmc.field_checks: each field declares its check) are the
one schema; conf/ holds the user's view of them. A key added to a YAML file without a
field (a silently ignored option), or a field added without a key (an option a user
cannot reach from conf/), fails here. The checked groups: conf/track.yaml
(TrackerSettings + TrackRun), conf/evaluate.yaml (TrackerSettings + StudyJob, its
``metrics`` block MetricSettings), both files' ``auto_init`` blocks (SearchKnobs, with
its defaults: the block mirrors them), conf/cues/*.yaml (CueSettings and the registered
cues' knobs) and conf/observe/*.yaml (the observe checks' table).
"""

from __future__ import annotations

from dataclasses import asdict, fields
from pathlib import Path
from typing import Any

import pytest
import yaml

from torchhmc.cues.likelihood import SHARED
from torchhmc.cues.registry import cue_types
from torchhmc.evaluate.job_settings import StudyJob
from torchhmc.evaluate.metrics import MetricSettings
from torchhmc.initial_pose.auto_search import SearchKnobs
from torchhmc.observe.observation import RULES as OBSERVE_RULES
from torchhmc.pipeline.settings import TrackerSettings, TrackRun

CONF = Path(__file__).resolve().parents[1] / "conf"
#: Groups of a defaults list that are presets of the other keys (conf/study/*.yaml sets
#: data, sequences, budget, ... in the global package), not settings of their own.
PRESET_GROUPS = {"study"}
#: Fields that are the library's alone, with no conf key on purpose:
LIBRARY_ONLY = {
    # where a group given as a mapping came from, and the settings' own name in errors:
    # the apps fill them in (the file Hydra read, the app's name)
    "sources",
    "origin",
    # the settings made from the rest of the file (the tracker's, the metrics block)
    "tracker",
}
#: Fields of TrackerSettings that conf/evaluate.yaml leaves out: the study scores the
#: filtered estimates, never a smoothed one, of the filters at equal budget, with no
#: move beyond their own (fit_move: two more likelihood calls a frame; docs/study.md).
STUDY_LEAVES_OUT = {"smooth", "fit_move", "fit_move_every"}
#: Keys of the cue files that no file needs: the edge cue (weight 0, off, by default)
#: appears only in the files that turn it on (all_edges.yaml).
OPTIONAL_CUE_KEYS = {"edge", "edge_points"}


def conf_keys(path: Path) -> set[str]:
    """The option keys of a conf file: its top-level keys (the hydra block aside) and the
    groups its defaults list picks (``- filter: apf``; overrides and presets aside)."""
    raw = yaml.safe_load(path.read_text())
    groups = {
        str(next(iter(entry)))
        for entry in raw.get("defaults", [])
        if isinstance(entry, dict) and not str(next(iter(entry))).startswith("override")
    }
    return ({str(k) for k in raw} | groups) - {"defaults", "hydra"} - PRESET_GROUPS


def field_names(*classes: Any) -> set[str]:
    return {f.name for cls in classes for f in fields(cls)}


def mismatch(keys: set[str], names: set[str]) -> dict[str, list[str]]:
    """What one side has that the other lacks (empty when they agree)."""
    out = {"conf key without a field": sorted(keys - names)}
    out["field without a conf key"] = sorted(names - keys)
    return {k: v for k, v in out.items() if v}


def test_track_yaml_is_tracker_settings_and_track_run() -> None:
    names = field_names(TrackerSettings, TrackRun) - LIBRARY_ONLY
    assert not mismatch(conf_keys(CONF / "track.yaml"), names)


def test_evaluate_yaml_is_tracker_settings_and_study_job() -> None:
    names = field_names(TrackerSettings, StudyJob) - LIBRARY_ONLY - STUDY_LEAVES_OUT
    assert not mismatch(conf_keys(CONF / "evaluate.yaml"), names)


def test_metrics_block_is_metric_settings_with_its_defaults() -> None:
    block = yaml.safe_load((CONF / "evaluate.yaml").read_text())["metrics"]
    defaults = asdict(MetricSettings())
    del defaults["seed"]  # the job's seed (StudyJob.seed), not a key of the block
    assert block == defaults


@pytest.mark.parametrize("app", ["track", "evaluate"])
def test_auto_init_block_is_search_knobs_with_its_defaults(app: str) -> None:
    block = yaml.safe_load((CONF / f"{app}.yaml").read_text())["auto_init"]
    assert block == asdict(SearchKnobs())  # keys, order aside, and values


@pytest.mark.parametrize("path", sorted((CONF / "cues").glob("*.yaml")), ids=lambda p: p.name)
def test_cue_file_keys_are_settings(path: Path) -> None:
    types = cue_types()
    flat = {key for cls in types.values() for key in cls.flat}
    keys = conf_keys(path)
    assert not sorted(keys - set(SHARED) - set(types) - flat), "keys no setting or cue takes"
    needed = set(SHARED) | ((set(types) | flat) - OPTIONAL_CUE_KEYS)
    assert not sorted(needed - keys), "settings the file does not set"


def test_every_cue_knob_is_reachable_from_a_cue_file() -> None:
    """Each registered cue's weight and knobs are set by some shipped file (a flat key,
    the cue's name for its weight, or a nested mapping)."""
    written: set[tuple[str, str]] = set()
    types = cue_types()
    flat = {key: (cls.name, knob) for cls in types.values() for key, knob in cls.flat.items()}
    for path in (CONF / "cues").glob("*.yaml"):
        for key, value in yaml.safe_load(path.read_text()).items():
            if key in flat:
                written.add(flat[key])
            elif key in types and isinstance(value, dict):
                written |= {(key, str(knob)) for knob in value}
            elif key in types:
                written.add((key, "weight"))
    knobs = {(name, f.name) for name, cls in types.items() for f in fields(cls)}
    assert not sorted(knobs - written)


@pytest.mark.parametrize("path", sorted((CONF / "observe").glob("*.yaml")), ids=lambda p: p.name)
def test_observe_file_keys_are_the_observe_checks(path: Path) -> None:
    assert not mismatch(conf_keys(path), set(OBSERVE_RULES))


def test_a_key_on_one_side_only_is_caught() -> None:
    """The comparison itself fails for a key added to either side (the mutants)."""
    keys = conf_keys(CONF / "track.yaml")
    names = field_names(TrackerSettings, TrackRun) - LIBRARY_ONLY
    assert mismatch(keys | {"budgte"}, names) == {"conf key without a field": ["budgte"]}
    assert mismatch(keys, names | {"new_field"}) == {"field without a conf key": ["new_field"]}
