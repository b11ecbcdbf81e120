"""What ``torchhmc-track`` and ``torchhmc-evaluate`` share: the Hydra config turned into
the library's :class:`torchhmc.pipeline.settings.TrackerSettings`.

The tracker itself is built by :func:`torchhmc.pipeline.tracker.build_tracker`
from those plain settings; only this module reads the config.
"""

from __future__ import annotations

from typing import Any

import torch
from omegaconf import DictConfig

from torchhmc.apps.common import device_name, flag, group_node, group_source, number
from torchhmc.body.spec import BodySpec
from torchhmc.pipeline.settings import TrackerSettings


def device_from_config(cfg: DictConfig, app: str) -> torch.device:
    """``device=cpu|cuda|cuda:N``, with a clear error when no such GPU is there."""
    return torch.device(device_name(cfg, app))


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
        init_noise=number(cfg, "init_noise", "config", minimum=0.0),
        dynamics_scale=(
            number(cfg, "dynamics_scale", "config", above=0.0) if "dynamics_scale" in cfg else 1.0
        ),
        device=str(device),
        compile=flag(cfg, "compile", "config"),
        origin="track",
    )
