"""Ctrl-C and SIGTERM as exceptions that C code cannot swallow.

CasADi checks for signals while it solves; when the Python handler raises there, CasADi catches
the exception, prints a warning and returns a failed solve ("NonIpopt_Exception_Thrown"), so a
receding-horizon loop would go on planning. The handlers installed here record the signal before
they raise, and :func:`raise_if_interrupted`, called after every solve, raises it again.
"""

from __future__ import annotations

import signal
from typing import TYPE_CHECKING, NoReturn

if TYPE_CHECKING:
    from types import FrameType

__all__ = ["Terminated", "install_signal_handlers", "raise_if_interrupted", "was_interrupted"]


class Terminated(BaseException):
    """Raised in the main thread on SIGTERM, so cleanup runs as for Ctrl-C."""


_received: list[int] = []


def _exception(signum: int) -> BaseException:
    if signum == signal.SIGINT:
        return KeyboardInterrupt()
    return Terminated(f"terminated by signal {signum}")


def _record_and_raise(signum: int, frame: FrameType | None) -> NoReturn:
    _received.append(signum)
    raise _exception(signum)


def install_signal_handlers() -> None:
    """Make SIGINT raise KeyboardInterrupt and SIGTERM raise Terminated, both recorded."""
    signal.signal(signal.SIGINT, _record_and_raise)
    signal.signal(signal.SIGTERM, _record_and_raise)


def was_interrupted() -> bool:
    """Whether this process received SIGINT or SIGTERM (read by exit handlers that end runs)."""
    return bool(_received)


def raise_if_interrupted() -> None:
    """Raise again the last signal received, for calls into C code that swallow exceptions."""
    if _received:
        raise _exception(_received[-1])
