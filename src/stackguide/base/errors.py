"""The errors a user can cause, each with a message that names the key or file at fault."""

from __future__ import annotations

import contextlib
import dataclasses
import math
import os
import re
from collections.abc import Iterator
from concurrent.futures.process import BrokenProcessPool
from typing import Any


class ConfigError(ValueError):
    """A configuration value is out of range or inconsistent; the message names the key."""


def require(ok: bool, key: str, value: Any, expected: str) -> None:
    """Raise ConfigError('key=value: expected ...') unless ok and ``value`` is finite.

    A non-finite number (in ``value`` or any list in it) is refused whatever ``ok`` says:
    ``inf`` passes every ``> 0`` check, and every comparison with NaN is false.
    """
    if ok and is_finite(value):
        return
    note = "" if not ok or "finite" in expected else " (finite)"
    raise ConfigError(f"{key}={value!r}: expected {expected}{note}")


def is_finite(value: Any) -> bool:
    """False if ``value`` is a non-finite float or a list/tuple holding one (at any depth)."""
    if isinstance(value, float):
        return math.isfinite(value)
    if isinstance(value, list | tuple):
        return all(is_finite(v) for v in value)
    return True


def non_finite_fields(obj: Any, prefix: str = "") -> Iterator[tuple[str, Any]]:
    """(full key, value) of every field of the dataclass tree ``obj`` that is not finite.

    A list of numbers is reported whole, under its own key (``start.leader``); lists of
    dataclasses name the item (``world.obstacles[0].radius``).
    """
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        for f in dataclasses.fields(obj):
            yield from non_finite_fields(getattr(obj, f.name), f"{prefix}{f.name}.")
        return
    key = prefix.rstrip(".")
    if isinstance(obj, list | tuple) and any(dataclasses.is_dataclass(v) for v in obj):
        for i, v in enumerate(obj):
            yield from non_finite_fields(v, f"{key}[{i}].")
    elif isinstance(obj, dict):
        for k, v in obj.items():
            yield from non_finite_fields(v, f"{prefix}{k}.")
    elif not is_finite(obj):
        yield key, obj


def require_finite(obj: Any) -> None:
    """ConfigError naming the first non-finite field of the dataclass tree ``obj``."""
    bad = next(non_finite_fields(obj), None)
    if bad is not None:
        key, value = bad
        many = isinstance(value, list | tuple)
        require(False, key, list(value) if many else value,
                "finite numbers" if many else "a finite number")


def first_line(err: BaseException) -> str:
    """The first line of an exception's message, or its type's name when it has none."""
    text = str(err).strip()
    return text.splitlines()[0] if text else type(err).__name__


def causes(err: BaseException) -> list[BaseException]:
    """``err``, then what it was raised from or while handling (``__cause__``, else
    ``__context__``), and so on, each exception once. A chain can loop back on itself:
    OmegaConf makes a nested key's error its own cause when OC_CAUSE=1 or a tracer (such as a
    debugger) is on."""
    chain: list[BaseException] = []
    node: BaseException | None = err
    while node is not None and all(node is not seen for seen in chain):
        chain.append(node)
        node = node.__cause__ or node.__context__
    return chain


class StageError(RuntimeError):
    """A stage cannot run on its inputs (missing or bad file, impossible request)."""


@contextlib.contextmanager
def worker_deaths(key: str, value: Any, consequence: str) -> Iterator[None]:
    """A worker process that died in the block (killed, out of memory, a crash in C code)
    makes joblib raise TerminatedWorkerError, a BrokenProcessPool with a paragraph and a
    traceback: StageError on one line naming the key that set the workers, the workers' exit
    codes when given, and what stays (``consequence``)."""
    try:
        yield
    except BrokenProcessPool as err:
        codes = re.search(r"exit codes of the workers are (\{[^}]*\})", str(err))
        how = f"exit codes {codes.group(1)}" if codes else first_line(err)
        raise StageError(f"{key}={value!r}: a worker process died ({how}); "
                         f"{consequence}") from None


class DataFileError(ValueError):
    """A data file is missing, unreadable or breaks the schema; the message names the file."""


class SplitError(ValueError):
    """A requested training size does not fit the data file."""


class ModelFileError(ValueError):
    """A saved model is missing, of the wrong kind, or its tensors have the wrong shape."""


def require_name(value: str, key: str) -> None:
    """ConfigError unless ``value`` is safe as one component of an output path: non-empty, not
    ``.`` or ``..``, at most 100 characters, without ``/``, ``\\``, NUL or control characters."""
    ok = (isinstance(value, str) and 0 < len(value) <= 100 and value not in (".", "..")
          and not any(c in "/\\" or not c.isprintable() for c in value))
    require(ok, key, value, "a name usable in a file path (1-100 printable characters, not "
            "'.' or '..', no '/' or '\\')")


def available_memory() -> int | None:
    """Bytes a new allocation may take: MemAvailable of /proc/meminfo, else the physical
    memory; None when neither is known."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (OSError, ValueError, AttributeError):
        return None


def require_memory(nbytes: float, key: str, value: Any, what: str) -> None:
    """ConfigError naming ``key`` when ``what`` (about ``nbytes`` bytes) exceeds the memory
    available now: checked before allocating, instead of a MemoryError or the OOM killer."""
    free = available_memory()
    require(free is None or nbytes <= free, key, value,
            f"a size that fits in memory ({what} need about {nbytes / 2**30:.3g} GiB, "
            f"{(free or 0) / 2**30:.3g} GiB available)")
