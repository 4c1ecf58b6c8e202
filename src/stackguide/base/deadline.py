"""A deadline for a whole blocking call, by SIGALRM: a socket's timeout bounds each read, so a
peer that sends one byte every few seconds never trips it; the alarm bounds the call.

Only the main thread receives signals, so elsewhere the call runs unbounded. A timer already
armed (pytest-timeout's, say) keeps its handler and its time: the alarm rings at the earlier of
the two, and on leaving the outer timer is armed again with what is left of it.
"""

from __future__ import annotations

import contextlib
import signal
import threading
import time
from collections.abc import Callable, Iterator


@contextlib.contextmanager
def deadline(seconds: float, error: Callable[[], BaseException]) -> Iterator[None]:
    """Raise ``error()`` inside the block if it runs longer than ``seconds`` (> 0)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    start = time.monotonic()
    outer_delay, outer_interval = signal.getitimer(signal.ITIMER_REAL)
    outer_due = start + outer_delay if outer_delay else None  # None once it has rung

    def ring(signum: int, frame: object) -> None:
        nonlocal outer_due
        now = time.monotonic()
        if outer_due is not None and now >= outer_due - 1e-3:  # the outer timer's turn
            outer_due = None
            if callable(outer_handler):
                outer_handler(signum, frame)
            if now < start + seconds:
                signal.setitimer(signal.ITIMER_REAL, start + seconds - now)
                return
        raise error()

    outer_handler = signal.signal(signal.SIGALRM, ring)
    signal.setitimer(signal.ITIMER_REAL, min(seconds, outer_delay) if outer_delay else seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, outer_handler)
        if outer_due is not None:
            signal.setitimer(signal.ITIMER_REAL, max(outer_due - time.monotonic(), 1e-3),
                             outer_interval)
