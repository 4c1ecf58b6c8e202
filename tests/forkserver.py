"""Stage processes forked from a warm interpreter, for the tests.

A stage process spends 3-5 s importing MLflow (2.1 s, with pandas), SQLAlchemy and MLflow's
store code (1.3 s), torch, casadi and Hydra before its work, and the tests start over a hundred
of them. ``run`` (a drop-in for ``subprocess.run`` of ``[sys.executable, <script>, *args]``
with its output captured) hands the command to a server process that imported those libraries
once, and forks it: the child is a process of its own (its own pid, exit status, signal
handlers, atexit handlers, stdout and stderr), which runs the script as ``__main__`` with the
test's arguments, working folder and environment, as ``python <script> ...`` would. The server
itself runs no stage code, and holds no thread of its own when it forks (it refuses to start if
an import left one).

What a fork cannot change: a variable that a library read when the server imported it
(numpy's and torch's kernel choice, ``stackguide.base.kernels``; the BLAS thread counts a Dask
cluster sets in the test process). So a command whose environment differs from the server's in
one of :data:`READ_AT_IMPORT` gets a new server, started with that environment. The tests that
signal a stage, limit its resources or check how a process starts use real processes.

One server per test process (per xdist worker), started on first use, stopped at exit.
"""

from __future__ import annotations

import atexit
import contextlib
import json
import os
import select
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
from collections.abc import Callable, Iterator
from pathlib import Path

# read by a library when it loads, so a forked child keeps the server's value
READ_AT_IMPORT = ("OPENBLAS_CORETYPE", "NPY_DISABLE_CPU_FEATURES", "MKL_CBWR",
                  "ATEN_CPU_CAPABILITY", "OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS",
                  "MKL_NUM_THREADS", "PYTHONHASHSEED")
WARM = ("mlflow", "mlflow.store.db.utils", "mlflow.store.tracking.sqlalchemy_store", "torch",
        "casadi", "hydra", "omegaconf", "pandas", "scipy.sparse.csgraph", "matplotlib",
        "safetensors.torch", "joblib", "tqdm", "numba")


# ------------------------------------------------------------------------------- the server
def _warm() -> None:
    """Import :data:`WARM` once, for every child to inherit; refuse if that left a thread."""
    import gc
    import importlib

    for name in WARM:
        importlib.import_module(name)
    import matplotlib

    matplotlib.use("Agg")
    extra = threading.enumerate()[1:]
    if extra:
        raise SystemExit(f"forkserver: imports left threads running: {extra}")
    gc.collect()
    gc.freeze()  # what the imports made stays out of every child's collections (and its pages)


def _serve() -> None:
    """Read one JSON request per line on stdin; fork a child for each; answer its pid, then
    its return code (negative: the signal that ended it), one JSON line each on stdout."""
    _warm()
    requests, answers = sys.stdin, sys.stdout
    for line in requests:
        request = json.loads(line)
        answers.flush()
        sys.stderr.flush()
        pid = os.fork()
        if pid == 0:
            _child(request)  # ends the process as the script would
        answers.write(json.dumps({"pid": pid}) + "\n")
        answers.flush()
        _, status = os.waitpid(pid, 0)
        answers.write(json.dumps({"returncode": os.waitstatus_to_exitcode(status)}) + "\n")
        answers.flush()


def _serve_socket(path: str) -> None:
    """Serve :data:`SHIM`'s requests on the Unix socket ``path``, any number at once: each
    connection sends the length of its JSON request with the shim's stdin, stdout and stderr
    (SCM_RIGHTS), then the request; it gets the child's pid, then its return code, one JSON
    line each (a null pid, and no child, for an environment that differs from the server's
    in a variable of :data:`READ_AT_IMPORT`). A shim that goes away takes its child with it
    (SIGKILL). Ends when stdin closes (the test process that started the server is gone)."""
    own = dict(os.environ)
    _warm()
    listener = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    listener.bind(path)
    listener.listen(16)
    print("ready", flush=True)
    children: dict[int, socket.socket] = {}
    while True:
        ready, _, _ = select.select([sys.stdin, listener, *children.values()], [], [], 0.05)
        for source in ready:
            if source is sys.stdin and not sys.stdin.readline():
                for pid in children:
                    os.kill(pid, signal.SIGKILL)
                return
            if source is listener:
                conn, _ = listener.accept()
                got = _read_request(conn)
                if got is None:  # the shim went away mid-request
                    conn.close()
                    continue
                request, fds = got
                if any(request["env"].get(k) != own.get(k) for k in READ_AT_IMPORT):
                    with contextlib.suppress(OSError):
                        conn.sendall(b'{"pid": null}\n')  # the shim runs the real interpreter
                    conn.close()
                    for fd in fds:
                        os.close(fd)
                    continue
                sys.stdout.flush()
                sys.stderr.flush()
                pid = os.fork()
                if pid == 0:
                    listener.close()
                    conn.close()
                    _child(request, fds)
                for fd in fds:
                    os.close(fd)
                children[pid] = conn
                try:
                    conn.sendall((json.dumps({"pid": pid}) + "\n").encode())
                except OSError:  # the shim went away as its child started
                    os.kill(pid, signal.SIGKILL)
            elif source in children.values():  # the shim went away before its child ended
                pid = next(p for p, c in children.items() if c is source)
                os.kill(pid, signal.SIGKILL)
        while children:
            pid, status = os.waitpid(-1, os.WNOHANG)
            if pid == 0:
                break
            conn = children.pop(pid)
            with contextlib.suppress(OSError):
                conn.sendall((json.dumps({"returncode": os.waitstatus_to_exitcode(status)})
                              + "\n").encode())
            conn.close()


def _read_request(conn: socket.socket) -> tuple[dict, tuple[int, int, int]] | None:
    """One shim's request on ``conn`` and the stdin, stdout and stderr it sent; None (and no
    descriptor left open) if the shim went away before its request was whole."""
    fds: list[int] = []
    try:
        head, fds, _, _ = socket.recv_fds(conn, 8, 3)
        if len(head) == 8 and len(fds) == 3:
            size, body = int.from_bytes(head, "big"), b""
            while len(body) < size and (chunk := conn.recv(size - len(body))):
                body += chunk
            if len(body) == size:
                return json.loads(body), (fds[0], fds[1], fds[2])
    except OSError:
        pass
    for fd in fds:
        os.close(fd)
    return None


def _child(request: dict, stdio: tuple[int, int, int] | None = None) -> None:
    """In the forked child: the request's stdio (the descriptors ``stdio``, else devnull and
    the files it names), folder, environment and argv, then the script as ``__main__``; its
    SystemExit (or exception) ends the process as it would end ``python <script>``."""
    import runpy

    signal.signal(signal.SIGINT, signal.default_int_handler)
    if stdio is None:
        stdio = tuple(os.open(path, flags) for path, flags in (
            (os.devnull, os.O_RDONLY), (request["stdout"], os.O_WRONLY | os.O_TRUNC),
            (request["stderr"], os.O_WRONLY | os.O_TRUNC)))
    for fd, target in enumerate(stdio):
        os.dup2(target, fd)
    for target in set(stdio) - {0, 1, 2}:
        os.close(target)
    sys.stdin = open(0, closefd=False)
    os.chdir(request["cwd"])
    os.environ.clear()
    os.environ.update(request["env"])
    script = request["argv"][0]
    sys.argv = list(request["argv"])
    # as `python <script>` builds it: the script's folder, the command's PYTHONPATH, then the
    # interpreter's own (the server runs without PYTHONPATH)
    given = [p for p in request["env"].get("PYTHONPATH", "").split(os.pathsep) if p]
    sys.path[:] = [str(Path(script).resolve().parent), *given, *sys.path[1:]]
    runpy.run_path(script, run_name="__main__")
    sys.exit(0)


# ------------------------------------------------------------------------------- the client
_server: subprocess.Popen | None = None
_server_env: dict[str, str] = {}  # the environment the server started with


def _start(env: dict[str, str]) -> subprocess.Popen:
    """The server for a command with environment ``env``: the running one, or a new one if
    none runs or ``env`` differs from its own in a variable of :data:`READ_AT_IMPORT`."""
    global _server, _server_env
    if _server is not None and any(env.get(k) != _server_env.get(k) for k in READ_AT_IMPORT):
        stop()
    if _server is None or _server.poll() is not None:
        _server_env = dict(env)
        _server = subprocess.Popen([sys.executable, __file__], stdin=subprocess.PIPE,
                                   stdout=subprocess.PIPE, text=True, bufsize=1,
                                   env={k: v for k, v in env.items() if k != "PYTHONPATH"})
    return _server


@atexit.register
def stop() -> None:
    """Stop the server, if one runs (the next ``run`` starts another)."""
    global _server
    server, _server = _server, None
    if server is not None and server.poll() is None:
        _close(server)


def _close(server: subprocess.Popen) -> None:
    """End a server by closing its stdin (it exits when stdin closes); killed if it has not
    exited 10 s later."""
    server.stdin.close()
    try:
        server.wait(timeout=10)
    except subprocess.TimeoutExpired:
        server.kill()
        server.wait()


def _answer(server: subprocess.Popen, timeout: float | None) -> dict | None:
    """The server's next JSON line, or None if none comes within ``timeout`` seconds."""
    ready, _, _ = select.select([server.stdout], [], [], timeout)
    if not ready:
        return None
    line = server.stdout.readline()
    if not line:
        raise RuntimeError("forkserver: the server died")
    return json.loads(line)


def run(cmd: list[str], *, cwd: str | Path | None = None, env: dict[str, str] | None = None,
        timeout: float | None = None, capture_output: bool = True, text: bool = True,
        check: bool = False) -> subprocess.CompletedProcess[str]:
    """``subprocess.run(cmd, cwd=cwd, env=env, timeout=timeout, capture_output=True,
    text=True, check=check)`` for ``cmd = [sys.executable, <script>, *args]``, the script run
    in a child forked from the warm server. As there, a command still running after
    ``timeout`` seconds is killed and raises ``subprocess.TimeoutExpired``."""
    if not (capture_output and text and len(cmd) >= 2 and cmd[0] == sys.executable
            and cmd[1].endswith(".py")):
        raise ValueError(f"forkserver.run runs `python <script> ...` with its output captured "
                         f"as text, not {cmd}")
    env = dict(os.environ if env is None else env)
    server = _start(env)
    with tempfile.TemporaryDirectory(prefix="forkserver-") as tmp:
        out, err = Path(tmp) / "stdout", Path(tmp) / "stderr"
        out.touch()
        err.touch()
        server.stdin.write(json.dumps({"argv": [str(c) for c in cmd[1:]], "env": env,
                                       "cwd": str(Path(cwd or os.getcwd()).resolve()),
                                       "stdout": str(out), "stderr": str(err)}) + "\n")
        server.stdin.flush()
        pid = _answer(server, None)["pid"]
        done = _answer(server, timeout)
        if done is None:
            os.kill(pid, signal.SIGKILL)
            _answer(server, None)
            raise subprocess.TimeoutExpired(cmd, timeout, out.read_text(), err.read_text())
        result = subprocess.CompletedProcess(cmd, done["returncode"], out.read_text(),
                                             err.read_text())
    if check:
        result.check_returncode()
    return result


# -------------------------------------------------------------------- `python` on the PATH
SHIM = """#!{python} -IS
# `python` for a test's commands that start stages by name (dvc repro, a shell): the command
# `python <script>.py ...` runs in a child forked from the warm server at $FORKSERVER_SOCKET
# (tests/forkserver.py), with this process's stdio, folder and environment; it ends as the
# child ends (its status; its signal, sent again to this process) and passes on the signals
# this process gets. Anything else, or a server that declines, runs the real interpreter.
import json, os, signal, socket, sys
REAL = {python!r}
args = sys.argv[1:]
if not (args and args[0].endswith(".py") and not args[0].startswith("-")):
    os.execv(REAL, [REAL, *args])
sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
sock.connect(os.environ["FORKSERVER_SOCKET"])
body = json.dumps({{"argv": args, "env": dict(os.environ), "cwd": os.getcwd()}}).encode()
socket.send_fds(sock, [len(body).to_bytes(8, "big")], [0, 1, 2])
sock.sendall(body)
answers = sock.makefile("r")
pid = json.loads(answers.readline())["pid"]
if pid is None:
    os.execv(REAL, [REAL, *args])
for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP, signal.SIGQUIT, signal.SIGUSR1):
    signal.signal(sig, lambda sig, _: os.kill(pid, sig))
code = json.loads(answers.readline())["returncode"]
if code < 0:
    signal.signal(-code, signal.SIG_DFL)
    os.kill(os.getpid(), -code)
sys.exit(code)
"""


@contextlib.contextmanager
def python_on_path(env: dict[str, str]) -> Iterator[Callable[[dict[str, str]], dict[str, str]]]:
    """A warm server started with ``env`` (the kernel pins and thread counts its children
    inherit), for as long as the block runs. Yields ``shimmed``: ``shimmed(e)`` is the
    environment ``e`` with a ``python`` first on its PATH (:data:`SHIM`) whose script commands
    fork from that server."""
    folder = Path(tempfile.mkdtemp(prefix="fs-", dir="/tmp"))  # a socket's path: < 108 bytes
    socket_path = str(folder / "socket")
    server = subprocess.Popen([sys.executable, __file__, "--socket", socket_path],
                              stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
                              env={k: v for k, v in env.items() if k != "PYTHONPATH"})

    def shimmed(e: dict[str, str]) -> dict[str, str]:
        return {**e, "PATH": f"{folder / 'bin'}{os.pathsep}{e.get('PATH', '')}",
                "FORKSERVER_SOCKET": socket_path}

    try:
        if server.stdout.readline() != "ready\n":
            raise RuntimeError("forkserver: the socket server did not start")
        (folder / "bin").mkdir()
        for name in ("python", "python3"):
            shim = folder / "bin" / name
            shim.write_text(SHIM.format(python=sys.executable))
            shim.chmod(0o755)
        yield shimmed
    finally:
        _close(server)
        shutil.rmtree(folder, ignore_errors=True)


if __name__ == "__main__":
    _serve_socket(sys.argv[2]) if sys.argv[1:2] == ["--socket"] else _serve()
