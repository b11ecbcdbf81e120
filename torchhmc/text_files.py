"""A user's structured text file (JSON, TOML, YAML) read whole and parsed, with the
one-line error that names the file where it is not text or does not parse."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from torchhmc.errors import InputError


def parse_text_file(
    path: Path,
    parse: Callable[[str], Any],
    kind: str,
    parse_errors: type[Exception] | tuple[type[Exception], ...],
    error: Callable[[Path, str | None, str], InputError] = InputError,
) -> Any:
    """``parse`` (json.loads, tomllib.loads, yaml.safe_load) of ``path``'s UTF-8 text.

    A file that is not UTF-8 text is ``error(path, None, "not a text file, expected
    KIND")``; one that ``parse`` refuses with one of ``parse_errors``, ``"not valid KIND
    (the parser's words)"`` (``kind``: "JSON", "TOML", "YAML"; ``error``: the
    InputError class of the caller's format). OSError (a missing file) passes through.
    """
    try:
        return parse(path.read_text(encoding="utf-8"))
    except UnicodeDecodeError:
        raise error(path, None, f"not a text file, expected {kind}") from None
    except parse_errors as exc:
        raise error(path, None, f"not valid {kind} ({exc})") from None
