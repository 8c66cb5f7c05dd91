"""Errors that reach the user as one clear message (no traceback)."""

from __future__ import annotations


class CombvizError(Exception):
    """Base class of errors reported to the user as a single message."""


class InputError(CombvizError):
    """Bad input: names the file, the key path, the bad value and what was expected."""

    def __init__(
        self,
        message: str,
        *,
        file: str | None = None,
        key: str | None = None,
        value: object = None,
        expected: str | None = None,
        line: int | None = None,
    ) -> None:
        self.file = file
        self.key = key
        self.value = value
        self.expected = expected
        self.line = line
        self.detail = message
        parts = []
        # an option's value (key "--from") comes from the command line, not from a file
        where = str(file) if file else (
            "command line" if key and str(key).startswith("-") else "<input>")
        if line is not None:
            where += f":{line}"
        parts.append(where)
        if key:
            parts.append(f"key '{key}'")
        text = ": ".join(parts) + ": " + message
        if value is not None:
            text += f" (got {value!r})"
        if expected:
            text += f"; expected {expected}"
        super().__init__(text)


class SimulationError(CombvizError):
    """The simulation could not continue (divergence, bad state)."""
