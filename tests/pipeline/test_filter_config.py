"""Dynamics in physical units: one setting (per second, or per sqrt(second) for the
diffusion) gives the same walk in time at any fps."""

from __future__ import annotations

import math
from typing import Any

import pytest
import torch
import yaml

from torchhmc.body.model import BodyModel
from torchhmc.errors import InputError
from torchhmc.filters import make_filter
from torchhmc.pipeline.filter_config import (
    CONVERTED_FILTER_KEYS,
    converted_filter_option,
    dynamics_from_config,
    filter_options,
    refine_std_from_config,
    time_power,
)
from torchhmc.resources import config_dir

RATES = {"translation_m_per_s": 0.75, "root_rotation_deg_per_s": 120.0, "rotation_deg_per_s": 240.0}


def test_per_frame_std_is_the_rate_over_the_frame_rate(model: BodyModel) -> None:
    at15 = dynamics_from_config(RATES, model, "conf/filter/x.yaml", fps=15.0).std
    at30 = dynamics_from_config(RATES, model, "conf/filter/x.yaml", fps=30.0).std
    torch.testing.assert_close(at30 * 2.0, at15)
    spec = model.spec
    assert at15[spec.dof_index("root_tx")].item() == pytest.approx(0.05)
    assert at15[spec.dof_index("root_rz")].item() == pytest.approx(math.radians(8.0))
    assert at15[spec.dof_index("l_knee_flex")].item() == pytest.approx(math.radians(16.0))
    scaled = dynamics_from_config(RATES, model, "conf/filter/x.yaml", fps=15.0, scale=0.5).std
    torch.testing.assert_close(scaled * 2.0, at15)


def test_per_frame_keys_and_bad_values_are_named(model: BodyModel) -> None:
    with pytest.raises(InputError, match="translation_m: per-frame settings were replaced"):
        dynamics_from_config({**RATES, "translation_m": 0.05}, model, "f.yaml", fps=25.0)
    with pytest.raises(InputError, match=r"rotation_deg_per_s: got -1\.0"):
        dynamics_from_config({**RATES, "rotation_deg_per_s": -1}, model, "f.yaml", fps=25.0)
    with pytest.raises(InputError, match=r"filter\.dynamics"):
        dynamics_from_config({"translation_m_per_s": 1.0}, model, "f.yaml", fps=25.0)
    with pytest.raises(InputError, match="fps"):
        dynamics_from_config(RATES, model, "f.yaml", fps=0.0)


def test_the_heading_can_have_its_own_rate(model: BodyModel) -> None:
    raw = {**RATES, "heading_deg_per_s": 60.0}
    std = dynamics_from_config(raw, model, "f.yaml", fps=15.0).std
    spec = model.spec
    assert std[spec.dof_index("root_rz")].item() == pytest.approx(math.radians(4.0))
    assert std[spec.dof_index("root_rx")].item() == pytest.approx(math.radians(8.0))
    with pytest.raises(InputError, match="heading_deg_per_s"):
        dynamics_from_config({**RATES, "heading_deg_per_s": "fast"}, model, "f.yaml", fps=15.0)


def test_filter_options_are_the_filters_own_and_unknown_keys_are_refused() -> None:
    raw = {"name": "partitioned_annealed", "layers": 1, "scales": [0.7, 2.0], "exponent": 2.5}
    assert filter_options(raw, "f.yaml") == {"scales": [0.7, 2.0], "exponent": 2.5}
    assert filter_options({"name": "partitioned", "weighting": "cumulative"}, "f.yaml") == {
        "weighting": "cumulative"
    }
    with pytest.raises(InputError, match=r"filter\.sobol_seed: unknown option of partitioned"):
        filter_options({"name": "partitioned", "sobol_seed": 3}, "f.yaml")
    with pytest.raises(InputError, match=r"filter\.name"):
        filter_options({"name": "kalman"}, "f.yaml")


def test_refine_stage_rates_become_per_frame_stds(model: BodyModel) -> None:
    """conf/filter's refine_stage: deg/s for a rotation, m/s for a translation, over the
    fps and times dynamics_scale; 0 for every other DOF; only where the filter takes it."""
    spec = model.spec
    std = refine_std_from_config({"root_rz": 240.0, "root_tx": 0.5}, model, "f.yaml", fps=25.0)
    expected = torch.zeros(len(spec.dofs))
    expected[spec.dof_index("root_rz")] = math.radians(240.0) / 25.0
    expected[spec.dof_index("root_tx")] = 0.02
    torch.testing.assert_close(std, expected)
    half = refine_std_from_config({"root_rz": 240.0}, model, "f.yaml", fps=25.0, scale=0.5)
    assert half[spec.dof_index("root_rz")].item() == pytest.approx(math.radians(4.8))
    with pytest.raises(InputError, match=r"refine_stage\.root_yaw: no such DOF"):
        refine_std_from_config({"root_yaw": 240.0}, model, "f.yaml", fps=25.0)
    with pytest.raises(InputError, match=r"refine_stage\.root_rz: got -1"):
        refine_std_from_config({"root_rz": -1}, model, "f.yaml", fps=25.0)
    with pytest.raises(InputError, match="expected a mapping"):
        refine_std_from_config([240.0], model, "f.yaml", fps=25.0)
    raw = {"name": "partitioned_annealed", "refine_stage": {"root_rz": 240.0}}
    assert filter_options(raw, "f.yaml") == {}  # converted by build_tracker, not passed raw
    with pytest.raises(InputError, match=r"filter\.refine_stage: unknown option of partitioned"):
        filter_options({"name": "partitioned", "refine_stage": {"root_rz": 1.0}}, "f.yaml")
    with pytest.raises(InputError, match=r"filter\.refine_std: unknown option"):
        filter_options({"name": "partitioned_annealed", "refine_std": [0.1]}, "f.yaml")


DIFFUSION = {
    "translation_m_per_sqrt_s": 0.15,
    "root_rotation_deg_per_sqrt_s": 3.0,
    "rotation_deg_per_sqrt_s": 48.0,
}


def test_diffusion_rates_scale_with_the_square_root_of_the_interval(model: BodyModel) -> None:
    """*_per_sqrt_s: std per frame = rate x sqrt(1 / fps), by hand at 25 and 15 fps;
    a quarter of the frame rate doubles the step (a speed would quadruple it)."""
    spec = model.spec
    at25 = dynamics_from_config(DIFFUSION, model, "f.yaml", fps=25.0).std
    assert at25[spec.dof_index("root_tx")].item() == pytest.approx(0.15 / 5.0)
    assert at25[spec.dof_index("root_rz")].item() == pytest.approx(math.radians(3.0 / 5.0))
    assert at25[spec.dof_index("l_knee_flex")].item() == pytest.approx(math.radians(48.0 / 5.0))
    at15 = dynamics_from_config(DIFFUSION, model, "f.yaml", fps=15.0).std
    torch.testing.assert_close(at15, at25 * math.sqrt(25.0 / 15.0))
    at100 = dynamics_from_config(DIFFUSION, model, "f.yaml", fps=100.0).std
    torch.testing.assert_close(at25, at100 * 2.0)
    heading = dynamics_from_config(
        {**DIFFUSION, "heading_deg_per_sqrt_s": 10.0}, model, "f.yaml", fps=25.0
    ).std
    assert heading[spec.dof_index("root_rz")].item() == pytest.approx(math.radians(2.0))
    with pytest.raises(InputError, match=r"heading_deg_per_sqrt_s: mixes time scalings"):
        dynamics_from_config({**RATES, "heading_deg_per_sqrt_s": 1.0}, model, "f.yaml", fps=25.0)
    with pytest.raises(InputError, match=r"rotation_deg_per_sqrt_s: got -2\.0"):
        dynamics_from_config({**DIFFUSION, "rotation_deg_per_sqrt_s": -2}, model, "f", fps=25.0)


def test_the_refine_stage_follows_the_dynamics_time_scaling(model: BodyModel) -> None:
    i = model.spec.dof_index("root_rz")
    std = refine_std_from_config({"root_rz": 48.0}, model, "f.yaml", fps=16.0, power=0.5)
    assert std[i].item() == pytest.approx(math.radians(48.0) / 4.0)
    assert time_power(DIFFUSION, "f.yaml") == 0.5
    assert time_power(RATES, "f.yaml") == 1.0


def test_the_default_filter_is_the_tuned_walk_at_25_fps(model: BodyModel) -> None:
    """The shipped diffusion rates give 25 fps the per-frame walk the speed rates were
    tuned with (0.75 m/s, 15 deg/s, 240 deg/s over 1/25 s)."""
    from torchhmc.resources import config_file

    raw = yaml.safe_load(config_file("filter", "partitioned_annealed").read_text())
    std = dynamics_from_config(raw["dynamics"], model, "f.yaml", fps=25.0).std
    speed = dynamics_from_config(
        {"translation_m_per_s": 0.75, "root_rotation_deg_per_s": 15.0, "rotation_deg_per_s": 240.0},
        model,
        "f.yaml",
        fps=25.0,
    ).std
    torch.testing.assert_close(std, speed)


def _filter_from_conf(name: str, model: BodyModel, **changes: Any) -> Any:
    """The filter conf/filter/NAME.yaml (with ``changes``) builds, as build_tracker does."""
    path = config_dir() / "filter" / f"{name}.yaml"
    raw = {**yaml.safe_load(path.read_text()), **changes}
    options = filter_options(raw, str(path))
    for key, option in CONVERTED_FILTER_KEYS.items():
        if key in raw:
            options[option] = converted_filter_option(key, raw[key], model, str(path), fps=15.0)
    walk = dynamics_from_config(raw["dynamics"], model, str(path), fps=15.0)
    parts = [torch.tensor(dofs) for _, dofs in model.spec.partitions]
    return make_filter(raw["name"], 300, walk, lambda x, z, m: x[..., 0], parts, **options)


def test_apf_yaml_is_deutscher_and_reids_form_and_bodytracks_is_kept(model: BodyModel) -> None:
    """filter=apf: adaptive diffusion and crossover of the body's subtrees (torso, head,
    each leg, each arm); filter=apf_bodytrack: the fixed sqrt(0.5) decay, no crossover."""
    apf = _filter_from_conf("apf", model)
    assert (apf.diffusion, apf.diffusion_scale, apf.crossover, apf.survival) == (
        "adaptive",
        0.125,
        0.1,
        0.5,
    )
    names = model.spec.dof_names
    parts = [[names[i] for i in p.tolist()] for p in apf.crossover_parts]
    assert parts[1] == ["neck_flex", "neck_yaw"] and len(parts) == 6
    assert parts[2] == ["l_hip_flex", "l_hip_abd", "l_knee_flex"]
    assert sorted(i for p in apf.crossover_parts for i in p.tolist()) == list(range(len(names)))
    fixed = _filter_from_conf("apf_bodytrack", model)
    assert (fixed.diffusion, fixed.crossover) == ("fixed", 0.0)
    # sqrt(0.5) to the last bit: filter=apf_bodytrack gives the earlier filter=apf's numbers.
    assert fixed.noise_decay == math.sqrt(0.5) == apf.noise_decay
    with pytest.raises(InputError, match=r"apf\.yaml: filter\.crossover_parts: got 'arms'"):
        _filter_from_conf("apf", model, crossover_parts="arms")
    with pytest.raises(InputError, match=r"filter\.crossover_parts: unknown option of partitioned"):
        filter_options({"name": "partitioned", "crossover_parts": "subtrees"}, "f.yaml")
    with pytest.raises(InputError, match="diffusion"):
        _filter_from_conf("apf", model, diffusion="soft")


@pytest.mark.parametrize("name", ["partitioned", "partitioned_qrs"])
def test_the_partitioned_weighting_is_a_conf_key(name: str, model: BodyModel) -> None:
    assert _filter_from_conf(name, model).weighting == "incremental"
    assert _filter_from_conf(name, model, weighting="cumulative").weighting == "cumulative"
    with pytest.raises(InputError, match="weighting: got 'literal'"):
        _filter_from_conf(name, model, weighting="literal")


def test_every_shipped_filter_yaml_names_its_noise_sources_options() -> None:
    """conf/filter/NAME.yaml holds its noise source's options (the QRS variants'
    ``sobol_seed``) with the defaults of the source's ``from_options``, so that every
    option is reachable from, and shown in, conf/."""
    import inspect

    from torchhmc.filters import FILTERS

    checked = 0
    for path in sorted((config_dir() / "filter").glob("*.yaml")):
        raw = yaml.safe_load(path.read_text())
        recipe = FILTERS[raw["name"]]
        defaults = inspect.signature(recipe.noise.from_options).parameters
        for option in recipe.noise_options:
            assert raw.get(option) == defaults[option].default, (path.name, option)
            checked += 1
    assert checked == 2  # qrs and partitioned_qrs: sobol_seed


def test_reseed_from_names_the_reseed_source(model: BodyModel) -> None:
    """conf/filter's reseed_from: `limits` is the uniform draw (no poses), `standard_poses`
    init=auto's standard poses of the body (K, D) in the model's dtype; anything else one
    line naming the key."""
    from torchhmc.initial_pose.auto_search import STANDARD_POSES, standard_poses

    assert converted_filter_option("reseed_from", "limits", model, "f.yaml", fps=25.0) is None
    poses = converted_filter_option("reseed_from", "standard_poses", model, "f.yaml", fps=25.0)
    assert poses.shape == (len(STANDARD_POSES), model.num_dofs) and poses.dtype == model.lower.dtype
    torch.testing.assert_close(poses, standard_poses(model.spec))
    with pytest.raises(InputError, match=r"filter\.reseed_from: got 'hull', expected one of"):
        converted_filter_option("reseed_from", "hull", model, "f.yaml", fps=25.0)
