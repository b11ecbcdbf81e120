"""Render presets: every knob of the synthetic person, scene and sensor, read from YAML.

A preset is conf/preset/NAME.yaml (shipped: ``clean``, ``hard``) or a user's
own file. Every knob must be given, unless the file names a ``base`` preset
whose knobs it then overrides (``base: clean`` plus the few keys that
differ). Units are in the knob's name or its comment: metres (``_m``),
seconds (``_s``), grey levels of an 8-bit image, or plain factors.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import yaml

from torchhmc.errors import InputError
from torchhmc.field_checks import Check, boolean, check, integer, number, pair
from torchhmc.resources import config_file

Range = tuple[float, float]


@dataclass(frozen=True)
class RenderKnobs:
    """All knobs of a render preset (see docs/render.md for what each one does).

    Person (drawn once per subject by :func:`torchhmc.render.person.make_person`):
    radii_variation: relative standard deviation of body girths across subjects.
    cross_section_aspect: (lo, hi) ratio of a limb's two cross-section radii.
    shirt_widening, trousers_widening: (lo, hi) factors on the radii of the
    clothed torso and arms, and of the pelvis and legs (1 = skin tight).
    hair: whether subjects have a hair cap; hair_volume: (lo, hi) its size
    relative to the head. skin_luma: (lo, hi) luma Y of the skin tone, 0..255.
    ambient: fraction of the light that does not depend on the surface normal.

    Scene (drawn once per scene by :func:`torchhmc.render.scene.make_scene`):
    room_margin_m: walls stand this far beyond the outermost camera, metres.
    wall_height_m: room height, metres. texture_contrast: relative amplitude of
    the floor and wall textures. texture_scale_m: size of the texture's
    coarsest blobs, metres. floor_tile_m: floor tile size, metres (0: no tiles).
    distractors: number of static skin-coloured objects (posters, boxes);
    distractor_size_m: (lo, hi) their edge lengths, metres.
    shadow_strength: darkening at the centre of the person's floor shadow, 0..1;
    shadow_softness: fraction of the shadow's radius over which it fades out;
    shadow_scale: the shadow's size relative to the person's footprint.

    Sensor (per frame): noise_sigma: standard deviation of the Gaussian pixel
    noise, grey levels. drift_amplitude: largest relative change of a camera's
    global gain; drift_period_s: period of its slow drift, seconds; fps: frame
    rate that turns frame indices into seconds.
    """

    name: str
    radii_variation: float
    cross_section_aspect: Range
    shirt_widening: Range
    trousers_widening: Range
    hair: bool
    hair_volume: Range
    skin_luma: Range
    ambient: float
    room_margin_m: float
    wall_height_m: float
    texture_contrast: float
    texture_scale_m: float
    floor_tile_m: float
    distractors: int
    distractor_size_m: Range
    shadow_strength: float
    shadow_softness: float
    shadow_scale: float
    noise_sigma: float
    drift_amplitude: float
    drift_period_s: float
    fps: float


#: Every knob's check (the ranges inclusive; a range knob is a [lo, hi] pair, lo <= hi).
RULES: dict[str, Check] = {
    "radii_variation": number(0.0, 0.3),
    "cross_section_aspect": pair(0.3, 1.0),
    "shirt_widening": pair(0.8, 2.0),
    "trousers_widening": pair(0.8, 2.0),
    "hair": boolean(),
    "hair_volume": pair(1.0, 1.4),
    "skin_luma": pair(70.0, 220.0),
    "ambient": number(0.0, 1.0),
    "room_margin_m": number(0.5, 50.0),
    "wall_height_m": number(2.0, 20.0),
    "texture_contrast": number(0.0, 1.0),
    "texture_scale_m": number(0.01, 10.0),
    "floor_tile_m": number(0.0, 10.0),
    "distractors": integer(0, 50, interval=True),
    "distractor_size_m": pair(0.05, 3.0),
    "shadow_strength": number(0.0, 1.0),
    "shadow_softness": number(0.01, 1.0),
    "shadow_scale": number(0.1, 5.0),
    "noise_sigma": number(0.0, 50.0),
    "drift_amplitude": number(0.0, 0.5),
    "drift_period_s": number(0.1, 1000000.0),
    "fps": number(0.1, 1000.0),
}
KNOBS: tuple[str, ...] = tuple(RULES)
_META = ("name", "description", "base")
_MAX_BASE_DEPTH = 8


def _read(path: Path, depth: int) -> dict[str, Any]:
    """Checked knob values of one preset file, its base's filled in underneath."""
    try:
        raw = yaml.safe_load(path.read_text())
    except OSError as error:
        raise InputError(
            path, None, f"cannot read ({error.strerror}), expected a YAML file"
        ) from None
    except yaml.YAMLError as error:
        raise InputError(path, None, f"not valid YAML ({error}), expected a mapping") from None
    return _checked(raw, path, depth)


def _checked(raw: Any, path: Path, depth: int) -> dict[str, Any]:
    """Checked knob values of a preset mapping read from ``path``, its base's underneath."""
    if not isinstance(raw, dict):
        raise InputError(path, None, f"got {type(raw).__name__}, expected a mapping of knobs")
    for key in raw:
        if key not in RULES and key not in _META:
            raise InputError(path, str(key), f"unknown key, expected one of {[*_META, *KNOBS]}")
    values: dict[str, Any] = {}
    if "base" in raw:
        if not isinstance(raw["base"], str):
            raise InputError(path, "base", f"got {raw['base']!r}, expected a preset name or path")
        if depth >= _MAX_BASE_DEPTH:
            raise InputError(path, "base", f"more than {_MAX_BASE_DEPTH} levels, expected no cycle")
        base = Path(raw["base"])
        if not base.is_absolute() and base.suffix in (".yaml", ".yml"):
            base = path.parent / base  # a relative path reads from beside the file naming it
        values = _read(config_file("preset", str(base)), depth + 1)
    values["name"] = str(raw.get("name", path.stem))
    for key, value in raw.items():
        if key in RULES:
            values[key] = check(RULES[key], RULES[key].coerce(value), path, key)
    return values


def load_preset(name_or_path: str | Path) -> RenderKnobs:
    """The knobs of a shipped preset (``"clean"``, ``"hard"``) or of a user's YAML file.

    Raises :class:`InputError` naming the file and the key for an unknown key,
    a missing knob (when there is no ``base``), a wrong type or a value out of range.
    """
    path = config_file("preset", str(name_or_path))
    return _knobs(_read(path, 0), path)


def knobs_from_mapping(raw: dict[str, Any], source: str | Path) -> RenderKnobs:
    """The knobs of a preset already parsed (e.g. a Hydra config group's node as a
    plain dict); ``source`` names it in errors and anchors a relative ``base``."""
    path = Path(source)
    return _knobs(_checked(raw, path, 0), path)


def _knobs(values: dict[str, Any], path: Path) -> RenderKnobs:
    missing = [k for k in KNOBS if k not in values]
    if missing:
        also = f" (also missing: {missing[1:]})" if len(missing) > 1 else ""
        raise InputError(path, missing[0], f"missing, expected every knob or a 'base' preset{also}")
    return RenderKnobs(**{f.name: values[f.name] for f in fields(RenderKnobs)})
