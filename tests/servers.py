"""Servers a test starts on 127.0.0.1 and stops by their PID."""

import contextlib
import os
import signal
import socket
import subprocess
import sys
import time
import urllib.request

import pytest


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def mlflow_server_command(port: int, folder) -> list[str]:
    """`mlflow server` on 127.0.0.1:port with a SQLite store and artifacts in ``folder``."""
    mlflow = os.path.join(os.path.dirname(sys.executable), "mlflow")
    return [mlflow, "server", "--host", "127.0.0.1", "--port", str(port),
            "--backend-store-uri", f"sqlite:///{folder}/server.db",
            "--artifacts-destination", f"{folder}/server-artifacts", "--workers", "1"]


@contextlib.contextmanager
def serving(cmd: list[str], port: int, cwd=None):
    """Run a server command in its own process group until /health answers on 127.0.0.1:port
    (yields its URL and process); afterwards stop the group by the server's PID and check the
    port is closed."""
    proc = subprocess.Popen(cmd, cwd=cwd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    url = f"http://127.0.0.1:{port}"
    deadline = time.time() + 120
    while True:
        try:
            with urllib.request.urlopen(f"{url}/health", timeout=2) as r:
                if r.status == 200:
                    break
        except OSError:
            pass
        if proc.poll() is not None or time.time() > deadline:
            os.killpg(proc.pid, signal.SIGKILL)
            pytest.fail(f"server did not start: {cmd}")
        time.sleep(0.5)
    try:
        yield url, proc
    finally:
        with contextlib.suppress(ProcessLookupError):  # the test may have stopped it
            os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    with pytest.raises(OSError):  # stopped: the port no longer answers
        urllib.request.urlopen(f"{url}/health", timeout=2)
