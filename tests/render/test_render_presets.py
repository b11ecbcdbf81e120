"""Render presets: shipped ones hold every knob and differ as documented; bad files are named."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from torchhmc.errors import InputError
from torchhmc.render.presets import KNOBS, RenderKnobs, load_preset
from torchhmc.resources import config_file


@pytest.mark.parametrize("name", ["clean", "hard"])
def test_shipped_preset_loads_and_lists_every_knob(name: str) -> None:
    knobs = load_preset(name)
    assert isinstance(knobs, RenderKnobs)
    assert knobs.name == name
    written = yaml.safe_load(config_file("preset", name).read_text())
    assert set(KNOBS) <= set(written), "a shipped preset must spell out every knob"


def test_hard_is_harder_than_clean() -> None:
    clean, hard = load_preset("clean"), load_preset("hard")
    assert clean.drift_amplitude == 0.0 < hard.drift_amplitude
    assert clean.distractors == 1 < 3 <= hard.distractors
    assert clean.noise_sigma < hard.noise_sigma
    assert clean.shadow_strength < hard.shadow_strength
    assert clean.shirt_widening[1] < hard.shirt_widening[0]
    assert clean.trousers_widening[1] < hard.trousers_widening[0]
    assert clean.radii_variation < hard.radii_variation


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "mine.yaml"
    path.write_text(text)
    return path


def test_base_preset_is_overridden_by_the_file(tmp_path: Path) -> None:
    path = _write(tmp_path, "base: hard\nnoise_sigma: 0\ndistractors: 2\n")
    knobs = load_preset(path)
    hard = load_preset("hard")
    assert knobs.noise_sigma == 0.0 and knobs.distractors == 2
    assert knobs.shadow_strength == hard.shadow_strength
    assert knobs.name == "mine"


@pytest.mark.parametrize(
    ("text", "key", "expected"),
    [
        ("base: clean\nnoise_sigmaa: 1.0\n", "noise_sigmaa", "unknown key"),
        ("base: clean\nnoise_sigma: loud\n", "noise_sigma", "expected a number"),
        ("base: clean\nnoise_sigma: -1\n", "noise_sigma", "expected a number in"),
        ("base: clean\ndistractors: 2.5\n", "distractors", "expected an integer"),
        ("base: clean\ndistractors: true\n", "distractors", "expected an integer"),
        ("base: clean\nhair: 1\n", "hair", "expected true or false"),
        ("base: clean\nshirt_widening: [1.3, 1.1]\n", "shirt_widening", "lo <= hi"),
        ("base: clean\nskin_luma: 120\n", "skin_luma", "expected [lo, hi]"),
        ("base: 3\n", "base", "expected a preset name"),
        ("noise_sigma: 1.0\n", "radii_variation", "missing"),
    ],
)
def test_bad_preset_names_file_and_key(tmp_path: Path, text: str, key: str, expected: str) -> None:
    path = _write(tmp_path, text)
    with pytest.raises(InputError) as caught:
        load_preset(path)
    message = str(caught.value)
    assert caught.value.source == str(path) and caught.value.field == key
    assert str(path) in message and key in message and expected in message


def test_unknown_preset_and_non_mapping(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="no such file or shipped preset"):
        load_preset("no_such_preset")
    with pytest.raises(InputError, match="expected a mapping"):
        load_preset(_write(tmp_path, "- 1\n- 2\n"))


def test_base_cycle_is_refused(tmp_path: Path) -> None:
    path = _write(tmp_path, "base: mine.yaml\n")
    with pytest.raises(InputError, match="expected no cycle"):
        load_preset(path)
