"""composed_settings: the tracker's settings conf/track.yaml composes with overrides, outside
an app (the benchmark scripts use it), compared with the shipped YAML files themselves."""

from __future__ import annotations

import yaml

from torchhmc.apps.pipeline import composed_settings
from torchhmc.initial_pose.auto_search import SearchKnobs
from torchhmc.resources import config_dir


def test_the_overrides_choose_the_groups_and_name_their_files() -> None:
    settings = composed_settings(
        ["cues=all", "filter=apf", "auto_init.particles=7", "init_noise=0.5"], "test", budget=300
    )
    conf = config_dir()
    for group, name in (("cues", "all"), ("filter", "apf"), ("observe", "default")):
        shipped = yaml.safe_load((conf / group / f"{name}.yaml").read_text())
        assert getattr(settings, group) == shipped, group
        assert settings.sources[group].endswith(f"{group}/{name}.yaml"), settings.sources
    assert settings.budget == 300 and settings.init_noise == 0.5 and settings.origin == "test"
    assert settings.auto_init == SearchKnobs(particles=7)
