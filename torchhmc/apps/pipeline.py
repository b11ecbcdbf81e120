"""What ``torchhmc-track`` and ``torchhmc-evaluate`` share: the Hydra config turned into
the library's :class:`torchhmc.pipeline.settings.TrackerSettings`.

The tracker itself is built by :func:`torchhmc.pipeline.tracker.build_tracker`
from those plain settings; only this module reads the config.
"""

from __future__ import annotations

from dataclasses import asdict, fields
from typing import Any

import torch
from omegaconf import DictConfig

from torchhmc.apps.common import device_name, flag, group_node, group_source, integer, number
from torchhmc.body.spec import BodySpec
from torchhmc.errors import InputError
from torchhmc.pipeline.auto_init import KNOBS_NAME, SearchKnobs
from torchhmc.pipeline.settings import TrackerSettings


def device_from_config(cfg: DictConfig, app: str) -> torch.device:
    """``device=cpu|cuda|cuda:N``, with a clear error when no such GPU is there."""
    return torch.device(device_name(cfg, app))


def search_knobs(cfg: DictConfig, source: str) -> SearchKnobs:
    """The ``auto_init`` block (the search of ``init=auto``) as SearchKnobs.

    Each knob is read as an integer or a number (``particles=1e3`` is 1000,
    ``particles=abc`` is refused) and checked by SearchKnobs itself (its ranges
    are defined once, there); a knob left out of the block takes SearchKnobs'
    default, as does a config without the block. An unknown knob, a block that
    is not a mapping or a bad value is an InputError naming ``auto_init.<knob>``.
    """
    if KNOBS_NAME not in cfg:
        return SearchKnobs()
    node = cfg[KNOBS_NAME]
    known = [knob.name for knob in fields(SearchKnobs)]
    if not isinstance(node, DictConfig):
        raise InputError(
            source, KNOBS_NAME, f"got {node!r}, expected a mapping of the knobs {known}"
        )
    for key in node:
        if key not in known:
            raise InputError(
                source, f"{KNOBS_NAME}.{key}", f"unknown option, expected one of {known}"
            )
    defaults = asdict(SearchKnobs())
    values = {
        key: (integer if isinstance(defaults[key], int) else number)(
            cfg, f"{KNOBS_NAME}.{key}", source
        )
        for key in node
    }
    try:
        return SearchKnobs(**values)
    except InputError as exc:  # named by the config's source, as the other options
        raise InputError(source, exc.field, exc.problem) from None


def settings_from_config(
    cfg: DictConfig,
    choices: Any,
    spec: BodySpec,
    budget: int,
    runs: int,
    start: int,
    device: torch.device,
) -> TrackerSettings:
    """The tracker's settings from the body, filter, cues and observe groups of ``cfg``
    (each a plain dict, named by the file Hydra read it from) and its options."""
    groups = ("filter", "cues", "observe")
    return TrackerSettings(
        **{group: group_node(cfg, group) for group in groups},
        sources={group: group_source(group, choices) for group in groups},
        body=spec,
        budget=budget,
        runs=runs,
        start=start,
        init=cfg.init,
        init_file=None if cfg.init_file is None else str(cfg.init_file),
        auto_init=search_knobs(cfg, "config"),
        init_noise=number(cfg, "init_noise", "config", minimum=0.0),
        dynamics_scale=(
            number(cfg, "dynamics_scale", "config", above=0.0) if "dynamics_scale" in cfg else 1.0
        ),
        device=str(device),
        compile=flag(cfg, "compile", "config"),
        smooth=cfg.smooth if "smooth" in cfg else "none",
        origin="track",
    )
