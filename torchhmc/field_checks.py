"""Checks declared once per settings field, applied in one way.

A settings dataclass declares each field's check where it declares the field::

    budget: int = checked(integer(minimum=1), default=1000)

and calls :func:`check_fields` in ``__post_init__``; a value that fails is one
:class:`torchhmc.errors.InputError` line, ``<origin>: <key>: got X, expected Y``.
A settings mapping (a YAML block read as a dict) is checked against a table of
the same checks by :func:`check_mapping`, and a single value by :func:`check`.

A check is a :class:`Check`: what it expects (the words of the message), whether
a value passes (:meth:`Check.accepts`) and the value in the field's type
(:meth:`Check.convert`: an int for an integer, a float for a number). A bool is
never a number here: ``true`` for a count is a typo worth reporting. A config
value read from Hydra may spell an integer as a whole float (``particles=1e3``):
:meth:`Check.coerce` takes it; a value that passes is then made the field's type
(:meth:`Check.read`), and one that fails is reported as the user wrote it.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import MISSING, Field, field, fields
from numbers import Integral, Real
from typing import Any

from torchhmc.errors import InputError

#: The key of a field's metadata that holds its :class:`Check`.
CHECK = "check"
#: The largest ``seed`` a user may give: the run generators are seeded from it times a
#: million and more (torchhmc.filters.rng), which must stay inside 64 bits.
MAX_SEED = 2**32 - 1


class Check:
    """One field's rule: ``expected`` (the message's words), ``test`` (the value passes)
    and ``to`` (the value in the field's type, applied by :meth:`convert`)."""

    def __init__(
        self,
        expected: str,
        test: Callable[[Any], bool],
        to: Callable[[Any], Any] | None = None,
        coerce: Callable[[Any], Any] | None = None,
        missing: str | None = None,
    ) -> None:
        self.expected = expected
        self._test = test
        self._to = to
        self._coerce = coerce
        self._missing = missing

    def __repr__(self) -> str:
        return f"Check({self.expected!r})"

    def accepts(self, value: Any) -> bool:
        """Whether ``value`` passes (never raises)."""
        try:
            return bool(self._test(value))
        except (TypeError, ValueError, OverflowError):
            return False

    def convert(self, value: Any) -> Any:
        """``value`` (already accepted) in the field's type."""
        return value if self._to is None else self._to(value)

    def coerce(self, value: Any) -> Any:
        """A config's spelling of a value made the field's (a whole float for an integer);
        anything else unchanged, for :meth:`accepts` to judge."""
        return value if self._coerce is None else self._coerce(value)

    def read(self, value: Any) -> Any:
        """A config's ``value`` for the field: coerced, and in the field's type when it
        passes; as the user wrote it when it does not (the settings then refuse it)."""
        value = self.coerce(value)
        return self.convert(value) if self.accepts(value) else value

    def problem(self, value: Any) -> str | None:
        """None when ``value`` passes, else ``got X, expected Y`` (``must be set: ...`` for
        an empty value of a :func:`required` option)."""
        if self.accepts(value):
            return None
        if self._missing is not None and (value is None or str(value).strip() in ("", "???")):
            return self._missing
        return f"got {value!r}, expected {self.expected}"


def _is_int(value: Any) -> bool:
    """An integer (numpy's too; never a bool)."""
    return isinstance(value, Integral) and not isinstance(value, bool)


def is_number(value: Any) -> bool:
    """A finite real number (an int or a float, numpy's too; never a bool)."""
    return (
        isinstance(value, Real)
        and not isinstance(value, bool)
        and type(value).__name__ != "bool_"
        and math.isfinite(value)
    )


def _whole(value: Any) -> Any:
    return int(value) if isinstance(value, float) and value.is_integer() else value


def _bounds(
    low: Any, low_open: bool, high: Any, high_open: bool, interval: bool
) -> tuple[str, Callable[[Any], bool]]:
    """The words and the test of a range ([low, high], either end open or absent)."""

    def inside(v: Any) -> bool:
        if low is not None and (v <= low if low_open else v < low):
            return False
        return high is None or (v < high if high_open else v <= high)

    if low is not None and high is not None and interval:
        words = f" in {'(' if low_open else '['}{low}, {high}{')' if high_open else ']'}"
    else:
        parts = []
        if low is not None:
            parts.append(f"{'>' if low_open else '>='} {low}")
        if high is not None:
            parts.append(f"{'<' if high_open else '<='} {high}")
        words = (" " + " and ".join(parts)) if parts else ""
    return words, inside


def integer(
    minimum: int | None = None,
    maximum: int | None = None,
    *,
    interval: bool = False,
    expected: str | None = None,
) -> Check:
    """An int (not a bool), ``>= minimum`` and ``<= maximum`` where given; the words
    read ``an integer in [lo, hi]`` with ``interval``, else ``an integer >= lo and <= hi``."""
    words, inside = _bounds(minimum, False, maximum, False, interval)
    return Check(
        expected or f"an integer{words}",
        lambda v: _is_int(v) and inside(v),
        int,
        _whole,
    )


def number(
    minimum: float | None = None,
    maximum: float | None = None,
    *,
    above: float | None = None,
    below: float | None = None,
    interval: bool = True,
    expected: str | None = None,
) -> Check:
    """A finite number (an int or a float, not a bool): ``>= minimum`` or ``> above``,
    ``<= maximum`` or ``< below``, where given. With both ends the words read
    ``a number in [lo, hi)`` (``interval``, the default) or ``a number > lo and < hi``."""
    low, low_open = (above, True) if above is not None else (minimum, False)
    high, high_open = (below, True) if below is not None else (maximum, False)
    words, inside = _bounds(low, low_open, high, high_open, interval)
    return Check(expected or f"a number{words}", lambda v: is_number(v) and inside(v), float)


def boolean(expected: str = "true or false") -> Check:
    """``True`` or ``False`` (``1``, ``"yes"`` are refused)."""
    return Check(expected, lambda v: isinstance(v, bool))


def one_of(choices: Any, expected: str | None = None) -> Check:
    """One of ``choices`` (compared by equality)."""
    allowed = tuple(choices)
    return Check(expected or f"one of {list(allowed)}", lambda v: v in allowed)


def text(expected: str = "a string") -> Check:
    """A non-empty string."""
    return Check(expected, lambda v: isinstance(v, str) and v.strip() != "")


def required(key: str, what: str, unset: str | None = None) -> Check:
    """A non-empty string naming something (``what``: ``FOLDER``); a number given on the
    command line (``label=3``) is read as its text. Unset reads ``unset``, by default
    ``must be set: key=what``."""

    def spelled(v: Any) -> Any:
        return str(v) if is_number(v) else v

    return Check(
        what,
        lambda v: isinstance(v, str) and v.strip() not in ("", "???"),
        coerce=spelled,
        missing=unset or f"must be set: {key}={what}",
    )


def instance_of(cls: type | tuple[type, ...], expected: str) -> Check:
    """An instance of ``cls``."""
    return Check(expected, lambda v: isinstance(v, cls))


def numbers(count: int | None = None, *, positive: bool = False, expected: str = "") -> Check:
    """A list or tuple of finite numbers (``count`` of them where given, each > 0 with
    ``positive``), converted to a tuple of floats."""

    def test(v: Any) -> bool:
        return (
            isinstance(v, list | tuple)
            and (count is None or len(v) == count)
            and (count is not None or len(v) > 0)
            and all(is_number(x) and (not positive or x > 0) for x in v)
        )

    words = expected or (f"{count} numbers" if count is not None else "a list of numbers") + (
        " > 0" if positive else ""
    )
    return Check(words, test, lambda v: tuple(float(x) for x in v))


def pair(lo: float, hi: float, *, integers: bool = False) -> Check:
    """A range ``[low, high]``: two numbers (integers with ``integers``), lo <= low <= high
    <= hi; converted to a tuple of ints or floats."""
    each = integer() if integers else number()
    kind = int if integers else float
    return Check(
        f"[lo, hi], integers, {lo} <= lo <= hi <= {hi}"
        if integers
        else f"[lo, hi] with {lo} <= lo <= hi <= {hi}",
        lambda v: (
            isinstance(v, list | tuple)
            and len(v) == 2
            and all(each.accepts(x) for x in v)
            and lo <= v[0] <= v[1] <= hi
        ),
        lambda v: (kind(v[0]), kind(v[1])),
    )


def satisfies(
    test: Callable[[Any], bool], expected: str, to: Callable[[Any], Any] | None = None
) -> Check:
    """A rule of its own (a range pair, 0 or an interval): ``test`` and its words."""
    return Check(expected, test, to)


def optional(inner: Check) -> Check:
    """None (``null`` in YAML) or what ``inner`` takes."""
    return Check(
        f"{inner.expected} or null",
        lambda v: v is None or inner.accepts(v),
        lambda v: None if v is None else inner.convert(v),
        lambda v: None if v is None else inner.coerce(v),
    )


def check(rule: Check, value: Any, origin: Any, key: str | None) -> Any:
    """``value`` in the field's type, or an InputError ``origin: key: got X, expected Y``."""
    problem = rule.problem(value)
    if problem is not None:
        raise InputError(origin, key, problem)
    return rule.convert(value)


def checked(rule: Check, default: Any = MISSING, **kwargs: Any) -> Any:
    """A dataclass field whose value :func:`check_fields` checks with ``rule``."""
    return field(default=default, metadata={CHECK: rule}, **kwargs)


def rule_of(f: Field[Any]) -> Check | None:
    """The :class:`Check` a dataclass field declares (None: the field has none)."""
    return f.metadata.get(CHECK)


def schema(cls: Any) -> dict[str, Check]:
    """A settings dataclass's checked fields by name, in declaration order."""
    return {f.name: rule for f in fields(cls) if (rule := rule_of(f)) is not None}


def check_fields(obj: Any, origin: Any, prefix: str = "") -> None:
    """Every checked field of the dataclass ``obj``; a failure names ``prefix + name``.
    Values are checked, never changed (a frozen dataclass keeps what it was given)."""
    for name, rule in schema(type(obj)).items():
        value = getattr(obj, name)
        problem = rule.problem(value)
        if problem is not None:
            raise InputError(origin, f"{prefix}{name}", problem)


def check_mapping(
    rules: Mapping[str, Check], raw: Mapping[str, Any], origin: Any, prefix: str = ""
) -> dict[str, Any]:
    """``raw``'s values checked and converted by ``rules`` (key -> Check); an unknown key,
    a value that is no mapping or a bad value is an InputError naming ``prefix + key``."""
    if not isinstance(raw, Mapping):
        where = prefix.rstrip(".") or None
        raise InputError(origin, where, f"got {raw!r}, expected a mapping")
    out = {}
    for key, value in raw.items():
        if key not in rules:
            raise InputError(
                origin, f"{prefix}{key}", f"unknown key, expected one of {list(rules)}"
            )
        out[key] = check(rules[key], rules[key].coerce(value), origin, f"{prefix}{key}")
    return out


def from_mapping(
    cls: Any, raw: Mapping[str, Any], origin: Any, prefix: str = "", **given: Any
) -> Any:
    """The settings dataclass ``cls`` from a config block ``raw`` (keys: its checked
    fields; a config's whole float for an integer taken), plus ``given`` as they are.
    Errors name ``origin: prefix + key``."""
    rules = schema(cls)
    if not isinstance(raw, Mapping):
        where = prefix.rstrip(".") or None
        raise InputError(origin, where, f"got {raw!r}, expected a mapping of {list(rules)}")
    for key in raw:
        if key not in rules:
            raise InputError(
                origin, f"{prefix}{key}", f"unknown option, expected one of {list(rules)}"
            )
    values = {key: rules[key].read(value) for key, value in raw.items()}
    try:
        return cls(**values, **given)
    except InputError as exc:  # named by the config's origin, as the other options
        raise InputError(origin, exc.field, exc.problem) from None


#: A seed a user gives (the runs' streams, a clip's person and scene): 0 .. MAX_SEED.
SEED = integer(minimum=0, maximum=MAX_SEED)
