"""Local worker processes that die with the stage that started them.

joblib's loky workers outlive a parent killed by SIGKILL (it has no chance to stop them), and
a worker whose parent dies before its first task arrives waits for work that never comes. So
each worker watches its parent from its start (loky's initializer): a daemon thread exits the
worker as soon as the parent is gone.
"""

from __future__ import annotations

import contextlib
import os
import threading
import time
from collections.abc import Iterator

PARENT_POLL_S = 0.5  # how often a worker checks that its parent still lives

_watching = False


def watch_parent(parent: int) -> None:
    """In a worker process: exit as soon as the process ``parent`` is gone, by a daemon thread
    started once; nothing in ``parent`` itself (a stage that runs its loops in its own
    process)."""
    global _watching
    if _watching or os.getpid() == parent:
        return
    _watching = True

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(PARENT_POLL_S)
        os._exit(1)

    threading.Thread(target=watch, name="stackguide-parent-watch", daemon=True).start()


@contextlib.contextmanager
def local_workers() -> Iterator[None]:
    """joblib's loky backend for the block, each worker watching this process from its start
    (``watch_parent``)."""
    import joblib

    with joblib.parallel_config(backend="loky", initializer=watch_parent,
                                initargs=(os.getpid(),)):
        yield
