"""Errors for bad user input: each names the file and the field, and says what was expected."""

from __future__ import annotations

from pathlib import Path


class InputError(ValueError):
    """A user's file or option is wrong.

    The message reads ``<file>: <field>: <what is wrong>, expected <what>``, so
    the user can find and mend the exact place without a traceback.
    """

    def __init__(self, source: str | Path | None, field: str | None, problem: str) -> None:
        self.source = str(source) if source is not None else None
        self.field = field
        # one line whatever the cause's text (a YAML parser's message spans several)
        self.problem = " ".join(problem.split()) if "\n" in problem else problem
        parts = [p for p in (self.source, field, self.problem) if p]
        super().__init__(": ".join(parts))


class CalibrationError(InputError):
    """A calibration file is missing, malformed or physically impossible."""


class BodySpecError(InputError):
    """A body model description is inconsistent."""


class MotionFormatError(InputError):
    """A motion capture file (BVH, ASF, AMC) is truncated or malformed."""


class SequenceError(InputError):
    """A sequence folder is incomplete, inconsistent or would be overwritten."""
