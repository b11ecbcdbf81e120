"""What ``torchhmc-track`` and ``torchhmc-evaluate`` share: the Hydra config turned into
the library's :class:`torchhmc.pipeline.settings.TrackerSettings`.

The tracker itself is built by :func:`torchhmc.pipeline.tracker.build_tracker`
from those plain settings; only this module reads the config.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from hydra import compose, initialize_config_module
from omegaconf import DictConfig

from torchhmc.apps.common import config_options, group_node, group_source, plain
from torchhmc.body.spec import BodySpec, parse_body_spec
from torchhmc.field_checks import from_mapping
from torchhmc.initial_pose.auto_search import KNOBS_NAME, SearchKnobs
from torchhmc.pipeline.settings import TrackerSettings


def search_knobs(cfg: DictConfig, source: str) -> SearchKnobs:
    """The ``auto_init`` block (the search of ``init=auto``) as SearchKnobs, checked by
    SearchKnobs' own field checks (``particles=1e3`` is 1000, ``particles=abc`` is
    refused); a knob left out takes SearchKnobs' default, as does a config without
    the block. An unknown knob, a block that is not a mapping or a bad value is an
    InputError naming ``auto_init.<knob>``."""
    if KNOBS_NAME not in cfg:
        return SearchKnobs()
    node = cfg[KNOBS_NAME]
    raw = plain(node, KNOBS_NAME) if isinstance(node, DictConfig) else node
    return from_mapping(SearchKnobs, raw, source, f"{KNOBS_NAME}.")


#: The options of conf/track.yaml and conf/evaluate.yaml that TrackerSettings takes by
#: the same name (its groups, auto_init and body are read apart).
TRACKER_OPTIONS = (
    "budget",
    "runs",
    "start",
    "init",
    "init_file",
    "init_noise",
    "dynamics_scale",
    "device",
    "compile",
    "smooth",
    "fit_move",
    "fit_move_every",
)


def settings_from_config(
    cfg: DictConfig, choices: Any, spec: BodySpec, origin: str, **given: Any
) -> TrackerSettings:
    """The tracker's settings from the body, filter, cues and observe groups of ``cfg``
    (each a plain dict, named by the file Hydra read it from) and its options, checked
    by TrackerSettings itself (errors name ``origin``); ``given`` replaces options."""
    groups = ("filter", "cues", "observe")
    return TrackerSettings(
        **{group: group_node(cfg, group) for group in groups},
        sources={group: group_source(group, choices) for group in groups},
        body=spec,
        auto_init=search_knobs(cfg, origin),
        **{**config_options(cfg, TrackerSettings, TRACKER_OPTIONS), **given},
        origin=origin,
    )


def composed_settings(overrides: Sequence[str], origin: str, **given: Any) -> TrackerSettings:
    """The tracker's settings that ``torchhmc-track OVERRIDES...`` would read, composed
    outside an app (Hydra's compose API: scripts, notebooks); ``given`` replaces options.
    The groups are named by the choices the composition made (``cues=all``,
    ``observe=...``), as in a Hydra run."""
    with initialize_config_module("torchhmc.conf", version_base="1.3"):
        cfg = compose("track", overrides=list(overrides), return_hydra_config=True)
    choices = dict(cfg.hydra.runtime.choices)
    spec = parse_body_spec(group_node(cfg, "body"), group_source("body", choices))
    return settings_from_config(cfg, choices, spec, origin, **given)
