"""The tests' fork server (tests/forkserver.py) runs a script as `python <script>` would: the
same exit status, output, folder, environment, argv and atexit handlers, in a process of its
own; a timeout kills it; a variable a library read at import gets a server of its own. Its
`python` shim, for commands a shell starts, ends as the real interpreter ends, passes signals
on, and leaves every other command to the real interpreter."""

import json
import os
import signal
import socket
import struct
import subprocess
import sys
import time
from pathlib import Path

import forkserver
import pytest

ROOT = Path(__file__).resolve().parents[1]

SCRIPT = '''
import atexit, os, sys
atexit.register(lambda: print("atexit ran", flush=True))
print("argv", sys.argv[1:], "cwd", os.getcwd(), "pid", os.getpid())
print("var", os.environ.get("FORKSERVER_TEST_VAR"), file=sys.stderr)
print("path0", sys.path[0])
if sys.argv[1:] == ["boom"]:
    raise RuntimeError("boom")
if sys.argv[1:] == ["sleep"]:
    import time
    time.sleep(60)
sys.exit(int(sys.argv[1]) if sys.argv[1:] else 0)
'''


@pytest.fixture
def script(tmp_path):
    path = tmp_path / "bin" / "probe.py"
    path.parent.mkdir()
    path.write_text(SCRIPT)
    return path


@pytest.mark.parametrize("args", [[], ["3"], ["boom"]])
def test_a_script_ends_as_it_ends_in_a_process_of_its_own(tmp_path, script, args):
    env = {**os.environ, "FORKSERVER_TEST_VAR": "seen"}
    cmd = [sys.executable, str(script), *args]
    real = subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True)
    forked = forkserver.run(cmd, cwd=tmp_path, env=env)
    assert forked.returncode == real.returncode
    assert forked.stdout.split("pid")[0] == real.stdout.split("pid")[0]  # argv, cwd
    assert forked.stdout.splitlines()[1:] == real.stdout.splitlines()[1:]  # sys.path[0], atexit
    assert f"pid {os.getpid()}" not in forked.stdout  # a process of its own
    if args == ["boom"]:
        assert forked.stderr.splitlines()[-1] == real.stderr.splitlines()[-1] == \
            "RuntimeError: boom"
    else:
        assert forked.stderr == real.stderr == "var seen\n"


def test_a_script_past_its_timeout_is_killed(tmp_path, script):
    with pytest.raises(subprocess.TimeoutExpired):
        forkserver.run([sys.executable, str(script), "sleep"], cwd=tmp_path, timeout=2)
    # the server answers the next command
    assert forkserver.run([sys.executable, str(script), "5"], cwd=tmp_path).returncode == 5


@pytest.mark.slow  # a server of its own
def test_a_variable_read_at_import_gets_a_server_started_with_it(tmp_path):
    """numpy's OpenBLAS is loaded in the server: a command asking for other BLAS kernels runs in
    a server started with that environment, and the next command in one with its own."""
    probe = tmp_path / "core.py"
    probe.write_text("import numpy, threadpoolctl\n"
                     "print(*[i['architecture'] for i in threadpoolctl.threadpool_info()\n"
                     "        if i['internal_api'] == 'openblas'])\n")
    cmd = [sys.executable, str(probe)]

    def cores(res: subprocess.CompletedProcess) -> set[str]:  # of each OpenBLAS loaded
        return set(res.stdout.split())

    asked = forkserver.run(cmd, cwd=tmp_path,
                           env={**os.environ, "OPENBLAS_CORETYPE": "Sandybridge"})
    real = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True)
    assert cores(asked) == {"Sandybridge"} != cores(real)
    assert cores(forkserver.run(cmd, cwd=tmp_path)) == cores(real)


@pytest.mark.slow  # a server of its own
def test_imports_resolve_as_in_a_process_of_its_own_whatever_the_server_started_with(tmp_path):
    """The package is installed (editable) and is on PYTHONPATH in most tests' commands: after
    a server started for a command with PYTHONPATH, a command without it still imports it,
    and a module only PYTHONPATH holds is found exactly when the command gives it."""
    (tmp_path / "lib").mkdir()
    (tmp_path / "lib" / "only_here.py").write_text("")
    probe = tmp_path / "imports.py"
    probe.write_text("import importlib.util, stackguide\n"
                     "print(importlib.util.find_spec('only_here') is not None)\n")
    cmd = [sys.executable, str(probe)]
    given = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT / "src"),
                                                          str(tmp_path / "lib")])}
    bare = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    for first, second in ((given, bare), (bare, given)):
        forkserver.stop()
        for env in (first, second):
            real = subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True)
            forked = forkserver.run(cmd, cwd=tmp_path, env=env)
            assert (forked.returncode, forked.stdout) == (real.returncode, real.stdout), \
                forked.stderr


@pytest.fixture(scope="module")
def shimmed():
    with forkserver.python_on_path(dict(os.environ)) as shimmed:
        yield shimmed


@pytest.mark.slow  # a server of its own
@pytest.mark.parametrize("args", [[], ["3"], ["boom"]])
def test_the_shim_ends_a_shell_command_as_the_real_interpreter_does(tmp_path, script, shimmed,
                                                                     args):
    cmd = f"python {script} {' '.join(args)}; echo status $?"
    env = {**os.environ, "FORKSERVER_TEST_VAR": "seen",
           "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}"}
    real = subprocess.run(cmd, shell=True, cwd=tmp_path, env=env, capture_output=True,
                          text=True)
    forked = subprocess.run(cmd, shell=True, cwd=tmp_path, env=shimmed(env),
                            capture_output=True, text=True)
    assert forked.stdout.split("pid")[0] == real.stdout.split("pid")[0]
    assert forked.stdout.splitlines()[1:] == real.stdout.splitlines()[1:]  # ..., status
    assert forked.stderr.splitlines()[-1] == real.stderr.splitlines()[-1]


@pytest.mark.slow  # a server of its own
def test_the_shim_hands_other_commands_and_other_kernels_to_the_real_interpreter(tmp_path,
                                                                                 shimmed):
    env = shimmed(dict(os.environ))
    assert subprocess.run(["python", "-c", "import sys; print(sys.flags.isolated)"], env=env,
                          capture_output=True, text=True).stdout == "0\n"  # not the shim's -I
    probe = tmp_path / "same_pid.py"
    probe.write_text("import os, sys; print(os.getpid() == int(sys.argv[1]))")
    for extra, forked in (({}, True), ({"OPENBLAS_CORETYPE": "Sandybridge"}, False)):
        # the shell execs the shim, which execs the real interpreter in the same process, or
        # has the script forked from the server: another process
        shell = subprocess.run(["bash", "-c", f'exec python {probe} "$$"'], env=env | extra,
                               capture_output=True, text=True)
        assert shell.stdout == f"{not forked}\n", shell.stderr


@pytest.mark.slow  # a server of its own
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_to_the_shim_reaches_the_script_and_its_status_comes_back(tmp_path, shimmed,
                                                                           sig):
    probe = tmp_path / "wait.py"
    probe.write_text("import signal, sys, time\n"
                     "signal.signal(signal.SIGTERM, lambda *a: sys.exit(7))\n"
                     "print('up', flush=True)\n"
                     "time.sleep(60)\n")
    real = dict(os.environ, PATH=f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}")
    ends = []
    for env in (real, shimmed(real)):
        proc = subprocess.Popen(["python", str(probe)], env=env, stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True)
        assert proc.stdout.readline() == "up\n"
        proc.send_signal(sig)
        ends.append((proc.wait(timeout=30), proc.stderr.read().splitlines()[-1:]))
    # SIGTERM: the script's handler exits 7; SIGINT: KeyboardInterrupt, then the signal again
    assert ends[1] == ends[0] == {signal.SIGTERM: (7, []),
                                  signal.SIGINT: (-2, ["KeyboardInterrupt"])}[sig]


@pytest.mark.slow  # a server of its own
def test_a_script_whose_shim_is_killed_goes_with_it(tmp_path, shimmed):
    probe = tmp_path / "wait.py"
    probe.write_text("import os, time\nprint(os.getpid(), flush=True)\ntime.sleep(60)\n")
    proc = subprocess.Popen(["python", str(probe)], env=shimmed(dict(os.environ)),
                            stdout=subprocess.PIPE, text=True)
    child = int(proc.stdout.readline())
    assert child != proc.pid  # forked from the server
    proc.kill()
    proc.wait(timeout=30)
    for _ in range(100):
        try:
            os.kill(child, 0)
        except ProcessLookupError:
            return
        time.sleep(0.1)
    raise AssertionError(f"the script {child} outlived its shim")


def server_children(server: int) -> list[int]:
    """The pids of the live (or not yet reaped) children of the single-threaded ``server``."""
    return [int(pid) for pid in
            Path(f"/proc/{server}/task/{server}/children").read_text().split()]


@pytest.mark.slow  # a server of its own
@pytest.mark.parametrize("leaves", ["before_its_request", "mid_request", "before_its_pid"])
def test_a_shim_that_goes_away_leaves_no_child_and_the_server_serving(tmp_path, shimmed,
                                                                      leaves):
    env = shimmed(dict(os.environ))
    probe = tmp_path / "wait.py"
    probe.write_text("import time\ntime.sleep(60)\n")
    body = json.dumps({"argv": [str(probe)], "env": env, "cwd": str(tmp_path)}).encode()
    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as shim:  # SHIM's protocol, cut
        shim.connect(env["FORKSERVER_SOCKET"])
        server, _, _ = struct.unpack("3i", shim.getsockopt(socket.SOL_SOCKET, socket.SO_PEERCRED,
                                                           struct.calcsize("3i")))
        if leaves != "before_its_request":
            socket.send_fds(shim, [len(body).to_bytes(8, "big")], [0, 1, 2])
            shim.sendall(body if leaves == "before_its_pid" else body[:len(body) // 2])
    deadline = time.monotonic() + 10  # a child it started is killed and reaped
    while server_children(server) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert server_children(server) == []
    ok = tmp_path / "ok.py"
    ok.write_text("print('served')\n")
    after = subprocess.run(["python", str(ok)], env=env, capture_output=True, text=True,
                           timeout=60)
    assert (after.returncode, after.stdout) == (0, "served\n"), after.stderr
