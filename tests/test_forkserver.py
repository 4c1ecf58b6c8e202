"""The tests' fork server (tests/forkserver.py) runs a script as `python <script>` would: the
same exit status, output, folder, environment, argv and atexit handlers, in a process of its
own; a timeout kills it; a variable a library read at import gets a server of its own."""

import os
import subprocess
import sys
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
