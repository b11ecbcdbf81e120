"""The library-level tracker's settings: checked when made, groups read by name, and
no Hydra or OmegaConf anywhere under torchhmc.pipeline."""

from __future__ import annotations

import subprocess
import sys

import pytest
import yaml

from torchhmc.config_files import group_values
from torchhmc.errors import InputError
from torchhmc.pipeline import SearchKnobs, TrackerSettings
from torchhmc.pipeline.tracker import body_spec
from torchhmc.resources import config_dir


def test_the_library_never_imports_hydra_or_omegaconf() -> None:
    code = (
        "import sys\n"
        "import torchhmc.pipeline\n"
        "from torchhmc.pipeline import Tracker, TrackerSettings, build_tracker\n"
        "import torchhmc.pipeline.tracker, torchhmc.pipeline.filter_config\n"
        "TrackerSettings(filter='partitioned_qrs', budget=500, runs=2)\n"
        "print(sorted(m for m in sys.modules if m.split('.')[0] in ('hydra', 'omegaconf')))\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True
    )
    assert done.stdout.strip() == "[]"


@pytest.mark.parametrize(
    ("change", "field"),
    [
        ({"budget": 0}, "budget"),
        ({"budget": 12.5}, "budget"),
        ({"runs": True}, "runs"),
        ({"start": -1}, "start"),
        ({"init_noise": -0.1}, "init_noise"),
        ({"dynamics_scale": 0.0}, "dynamics_scale"),
        ({"dynamics_scale": float("nan")}, "dynamics_scale"),
        ({"init": "guess"}, "init"),
        ({"init": "file"}, "init_file"),
        ({"device": "gpu"}, "device"),
        ({"compile": "yes"}, "compile"),
        ({"auto_init": {"particles": 500}}, "auto_init"),
    ],
)
def test_bad_settings_are_refused_naming_the_field(change: dict, field: str) -> None:
    with pytest.raises(InputError) as caught:
        TrackerSettings(**change)
    assert caught.value.source == "settings" and caught.value.field == field


@pytest.mark.parametrize(
    ("knob", "value"),
    [
        ("particles", 0),
        ("layers", 2.5),
        ("twin_layers", True),
        ("follow_particles", "600"),
        ("position_m", 0.0),
        ("heading_deg", -20.0),
        ("limbs_deg", float("nan")),
        ("shrink", 1.5),
        ("shrink", 1.0),
        ("shrink", 0),
    ],
)
def test_bad_search_knobs_are_refused_naming_the_knob(knob: str, value: object) -> None:
    with pytest.raises(InputError) as caught:
        TrackerSettings(auto_init=SearchKnobs(**{knob: value}))
    assert caught.value.field == f"auto_init.{knob}" and "\n" not in str(caught.value)


def test_search_knobs_on_their_bounds_are_taken() -> None:
    knobs = SearchKnobs(particles=1, layers=1, tilt_deg=1e-3, shrink=0.999)
    assert TrackerSettings(auto_init=knobs).auto_init == knobs
    assert TrackerSettings().auto_init == SearchKnobs()


def test_a_group_by_name_is_its_shipped_file_and_a_mapping_keeps_its_source() -> None:
    path = config_dir() / "filter" / "partitioned_qrs.yaml"
    raw, source = group_values("filter", "partitioned_qrs")
    assert raw == yaml.safe_load(path.read_text()) and source == str(path)
    assert group_values("cues", {"skin": 0.0}, "mine.yaml") == ({"skin": 0.0}, "mine.yaml")
    with pytest.raises(InputError, match="no such file or shipped filter config"):
        group_values("filter", "kalman")
    assert (
        body_spec("cones22").dof_names
        == body_spec(yaml.safe_load((config_dir() / "body" / "cones22.yaml").read_text())).dof_names
    )
