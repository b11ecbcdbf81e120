"""The settings checks (torchhmc/field_checks.py): their words, what passes, and the one
way a dataclass applies them."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from torchhmc.errors import InputError
from torchhmc.field_checks import (
    boolean,
    check,
    check_fields,
    check_mapping,
    checked,
    from_mapping,
    integer,
    number,
    one_of,
    optional,
    pair,
    required,
    schema,
)


@pytest.mark.parametrize(
    ("rule", "words"),
    [
        (integer(minimum=1), "an integer >= 1"),
        (integer(0, 4294967295), "an integer >= 0 and <= 4294967295"),
        (integer(0, 101, interval=True), "an integer in [0, 101]"),
        (number(minimum=0), "a number >= 0"),
        (number(above=0), "a number > 0"),
        (number(above=0, below=1), "a number in (0, 1)"),
        (number(above=0, maximum=1), "a number in (0, 1]"),
        (number(0, below=1), "a number in [0, 1)"),
        (number(above=0, below=1, interval=False), "a number > 0 and < 1"),
        (boolean(), "true or false"),
        (one_of(("a", "b")), "one of ['a', 'b']"),
        (optional(one_of(("a",))), "one of ['a'] or null"),
        (pair(0, 255, integers=True), "[lo, hi], integers, 0 <= lo <= hi <= 255"),
    ],
)
def test_the_words_of_each_check(rule: object, words: str) -> None:
    assert rule.expected == words  # type: ignore[attr-defined]


@pytest.mark.parametrize(
    ("rule", "good", "bad"),
    [
        (integer(minimum=1), [1, 7, np.int64(3)], [0, True, 1.5, 2.0, "3", None]),
        (number(above=0), [1, 0.5, np.float32(2.0)], [0, -1, True, np.bool_(True), "1", None]),
        (number(minimum=0), [0, 3.5], [float("nan"), float("inf"), -0.1]),
        (boolean(), [True, False], [1, 0, "yes", None]),
        (one_of(("x", "y")), ["x"], ["z", None]),
        (optional(integer(minimum=1)), [None, 3], [0, "a"]),
        (pair(0.3, 1.0), [[0.3, 0.5], (0.4, 0.4)], [[0.6, 0.5], [0.1, 0.5], [0.5], "ab"]),
        (required("data", "FOLDER"), ["x"], ["", "???", None, 3]),
    ],
)
def test_what_passes_and_what_does_not(rule: object, good: list, bad: list) -> None:
    assert all(rule.accepts(v) for v in good)  # type: ignore[attr-defined]
    assert not any(rule.accepts(v) for v in bad)  # type: ignore[attr-defined]


def test_a_failure_is_one_line_naming_origin_key_value_and_expectation() -> None:
    with pytest.raises(InputError) as info:
        check(integer(minimum=1), 0, "track", "budget")
    assert str(info.value) == "track: budget: got 0, expected an integer >= 1"
    with pytest.raises(InputError, match=r"^track: data: must be set: data=FOLDER$"):
        check(required("data", "FOLDER"), None, "track", "data")


def test_a_config_spelling_is_made_the_fields_type_and_a_bad_one_kept() -> None:
    assert integer(minimum=1).read(1e3) == 1000 and isinstance(integer().read(1e3), int)
    assert number().read(1) == 1.0 and isinstance(number().read(1), float)
    assert integer(minimum=1).read(1.5) == 1.5  # left as written, for the settings to refuse
    assert required("label", "a name").read(3) == "3"


@dataclass(frozen=True)
class Knobs:
    count: int = checked(integer(minimum=1), 2)
    rate: float = checked(number(above=0, below=1), 0.5)
    free: str = "not checked"

    def __post_init__(self) -> None:
        check_fields(self, None, "knobs.")


def test_a_dataclass_checks_its_declared_fields_in_post_init() -> None:
    assert list(schema(Knobs)) == ["count", "rate"]
    assert Knobs(count=3).count == 3
    with pytest.raises(InputError, match=r"^knobs\.rate: got 1, expected a number in \(0, 1\)$"):
        Knobs(rate=1)
    with pytest.raises(InputError, match=r"knobs\.count: got True"):
        Knobs(count=True)


def test_from_mapping_reads_a_block_and_names_its_origin() -> None:
    knobs = from_mapping(Knobs, {"count": 4.0, "rate": 0.25}, "conf/x.yaml", "knobs.")
    assert knobs == Knobs(count=4, rate=0.25) and isinstance(knobs.count, int)
    with pytest.raises(InputError, match=r"^conf/x\.yaml: knobs\.cuont: unknown option"):
        from_mapping(Knobs, {"cuont": 4}, "conf/x.yaml", "knobs.")
    with pytest.raises(InputError, match=r"^conf/x\.yaml: knobs\.count: got 0, expected"):
        from_mapping(Knobs, {"count": 0}, "conf/x.yaml", "knobs.")


def test_check_mapping_refuses_unknown_keys_and_converts() -> None:
    rules = {"n": integer(0, 9, interval=True), "on": boolean()}
    assert check_mapping(rules, {"n": 3.0, "on": True}, "f.yaml", "g.") == {"n": 3, "on": True}
    with pytest.raises(InputError, match=r"^f\.yaml: g\.m: unknown key, expected one of"):
        check_mapping(rules, {"m": 1}, "f.yaml", "g.")
