"""The errors a user can cause, each with a message that names the key or file at fault."""

from __future__ import annotations

from typing import Any


class ConfigError(ValueError):
    """A configuration value is out of range or inconsistent; the message names the key."""


def require(ok: bool, key: str, value: Any, expected: str) -> None:
    """Raise ConfigError('key=value: expected ...') unless ok."""
    if not ok:
        raise ConfigError(f"{key}={value!r}: expected {expected}")


def first_line(err: BaseException) -> str:
    """The first line of an exception's message, or its type's name when it has none."""
    text = str(err).strip()
    return text.splitlines()[0] if text else type(err).__name__


class StageError(RuntimeError):
    """A stage cannot run on its inputs (missing or bad file, impossible request)."""


class DataFileError(ValueError):
    """A data file is missing, unreadable or breaks the schema; the message names the file."""


class SplitError(ValueError):
    """A requested training size does not fit the data file."""


class ModelFileError(ValueError):
    """A saved model is missing, of the wrong kind, or its tensors have the wrong shape."""
