"""Dynamics in physical units: one per-second setting gives the same walk per second at any fps."""

from __future__ import annotations

import math

import pytest
import torch

from torchhmc.apps.pipeline import dynamics_from_config, filter_options
from torchhmc.body.model import BodyModel
from torchhmc.errors import InputError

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
