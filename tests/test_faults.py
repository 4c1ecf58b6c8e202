"""Faults: kills at any moment leave no output a later stage could take for a good one, MLflow
runs never stay RUNNING, and failed writes fail cleanly."""

import errno
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import casadi as ca
import forkserver
import mlflow
import numpy as np
import pytest

from stackguide.base import interrupts
from stackguide.base import io as sio
from stackguide.control.ocp import HorizonNLP, HorizonSolver, SolverSpec
from stages import stage_argv

ROOT = Path(__file__).resolve().parents[1]


def start_generate(tmp_path, out, n):
    return subprocess.Popen(
        [sys.executable, str(ROOT / "stages" / "generate.py"), f"data.n={n}", f"data.out={out}"],
        cwd=tmp_path, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True)


def wait_for(proc, marker, timeout=60.0):
    """Read the child's stderr until marker appears (the stage is past start-up)."""
    seen, start = "", time.time()
    while marker not in seen:
        ch = proc.stderr.read(1)
        if not ch or time.time() - start > timeout:
            raise AssertionError(f"{marker!r} never appeared: {seen[-500:]}")
        seen += ch


def runs(tmp_path):
    mlflow.set_tracking_uri(os.environ["MLFLOW_TRACKING_URI"])
    return mlflow.search_runs(experiment_names=["generate"], order_by=["start_time ASC"])


@pytest.mark.slow
@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_interrupted_generate_writes_nothing_and_ends_its_run_killed(tmp_path, sig, code):
    out = tmp_path / "data" / "d.npz"
    proc = start_generate(tmp_path, out, 300_000)
    wait_for(proc, "generate:")
    proc.send_signal(sig)
    rest = proc.communicate(timeout=60)[1]
    assert proc.returncode == code, rest
    assert "outputs not written" in rest.strip().splitlines()[-1]
    assert not (tmp_path / "data").exists()
    assert list(runs(tmp_path)["status"]) == ["KILLED"]


@pytest.mark.slow
def test_sigkill_leaves_no_output_and_the_next_run_marks_the_stale_run_killed(tmp_path,
                                                                             interactions_file):
    out = tmp_path / "d.npz"
    # a previous good output (generate replaces only those)
    out.write_bytes(interactions_file.read_bytes())
    previous = out.read_bytes()
    proc = start_generate(tmp_path, out, 300_000)
    wait_for(proc, "generate:")
    proc.kill()
    proc.wait(timeout=30)
    assert out.read_bytes() == previous
    assert list(runs(tmp_path)["status"]) == ["RUNNING"]
    again = start_generate(tmp_path, out, 30)
    assert again.wait(timeout=120) == 0, again.stderr.read()
    assert list(runs(tmp_path)["status"]) == ["KILLED", "FINISHED"]
    assert out.read_bytes() != previous


def test_atomic_write_failure_keeps_the_old_file(tmp_path, monkeypatch):
    target = tmp_path / "d.npz"
    target.write_bytes(b"old")

    def disk_full(*args, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(sio.zipfile.ZipFile, "writestr", disk_full)
    with pytest.raises(sio.OutputError, match=r"cannot write .*d\.npz: No space left on device"):
        sio.save_npz(target, {"a": np.zeros(3)})
    assert target.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["d.npz"]  # no temporary file left


# saves a model into argv[1] with every file write past argv[2] bytes refused by the kernel
# (RLIMIT_FSIZE: a real write failure, EFBIG, as a full disk gives ENOSPC); prints the error
SAVE_UNDER_A_SIZE_LIMIT = f"""
import resource, sys
sys.path.insert(0, {str(Path(__file__).parent)!r})
from planning_helpers import dmd_model
from stackguide.sim.world import World
model, limit = dmd_model(), int(sys.argv[2])
resource.setrlimit(resource.RLIMIT_FSIZE, (limit, resource.getrlimit(resource.RLIMIT_FSIZE)[1]))
try:
    model.save(sys.argv[1], world=World(), data_md5="0" * 32)
except Exception as err:
    print(type(err).__name__, err)
"""


def test_a_model_save_that_the_kernel_refuses_is_one_error_and_keeps_the_old_model(tmp_path):
    """A real write failure, not a faked one: safetensors' own writer raised SafetensorError
    there (a traceback); the weights are written by Python, so the failure is an OutputError
    naming the folder, and the earlier model stays as it was."""
    folder = tmp_path / "model"

    def save(limit: int) -> str:
        res = subprocess.run([sys.executable, "-c", SAVE_UNDER_A_SIZE_LIMIT, str(folder),
                              str(limit)], capture_output=True, text=True, timeout=120,
                             env=os.environ | {"PYTHONPATH": str(sio.Path(sio.__file__)
                                                                 .parents[2])})
        assert res.returncode == 0 and "Traceback" not in res.stderr, res.stderr
        return res.stdout.strip()

    assert save(1 << 30) == ""  # no limit to speak of: saved
    before = snapshot(folder)
    # above the output marker (83 bytes), below the weights (392 bytes), which come first
    assert save(256) == f"OutputError cannot write {folder}: File too large"
    assert snapshot(folder) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["model"]  # no temporary left


def test_exception_inside_an_atomic_block_leaves_no_trace(tmp_path):
    with pytest.raises(RuntimeError), sio.atomic_path(tmp_path / "x.json") as tmp:
        tmp.write_text("half")
        raise RuntimeError("boom")
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(KeyboardInterrupt), sio.atomic_dir(tmp_path / "model", stage="train") as tmp:
        (tmp / "w").write_text("half")
        raise KeyboardInterrupt
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("out, message", [
    ("/dev/full", "data.out='/dev/full': expected a writable output path (it exists and is "
                  "not a regular file)"),
    ("{tmp}/plain.txt/d.npz", "data.out='{tmp}/plain.txt/d.npz': expected a writable output "
                              "path ({tmp}/plain.txt is not a folder)"),
    ("{tmp}", "data.out='{tmp}': expected a writable output path (it exists and is not a "
              "regular file)"),
])
def test_generate_fails_cleanly_on_unwritable_outputs(tmp_path, out, message, store_untouched):
    (tmp_path / "plain.txt").write_text("a regular file, not a folder")
    out = out.format(tmp=tmp_path)
    res = forkserver.run([sys.executable, str(ROOT / "stages" / "generate.py"), "data.n=20",
                          "data.length=2", f"data.out={out}"], cwd=tmp_path,
                         capture_output=True, text=True)
    assert res.returncode == 2, res.stderr
    last = res.stderr.strip().splitlines()[-1]
    assert last.startswith("error: generate: ") and message.format(tmp=tmp_path) in last, last
    assert Path("/dev/full").is_char_device()
    assert (tmp_path / "plain.txt").read_text() == "a regular file, not a folder"
    assert store_untouched()  # rejected before any work or tracking


# ---------------------------------------------------------------- a training cell
def start_stage(name, tmp_path, *overrides):
    """A stage in its own process group (its joblib workers too), stderr piped."""
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src")}
    return subprocess.Popen([*stage_argv(name), *overrides],
                            cwd=tmp_path, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL,
                            text=True, env=env, start_new_session=True)


def group_gone(pgid, timeout=60.0) -> bool:
    """Wait until no process of the group is left (workers included)."""
    deadline = time.time() + timeout
    while time.time() < deadline:
        try:
            os.killpg(pgid, 0)
        except ProcessLookupError:
            return True
        time.sleep(0.2)
    os.killpg(pgid, signal.SIGKILL)
    return False


def train_runs():
    client = mlflow.MlflowClient(os.environ["MLFLOW_TRACKING_URI"])
    exp = client.get_experiment_by_name("train")
    every = client.search_runs([exp.experiment_id], order_by=["attributes.start_time ASC"])
    children = [r for r in every if "mlflow.parentRunId" in r.data.tags]
    return [r for r in every if r not in children], children


def snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file()}


def train_args(interactions_file, epochs, sweep=True):
    """A DVC train cell at toy size: two seeds of the slow koopman_paper in 2 joblib jobs
    (or one seed as a single run)."""
    head = ["-m", "hydra/launcher=joblib", "seed=0,1"] if sweep else ["seed=0"]
    return [*head, "learner=koopman_paper", "train.n=50", f"learner.optim.epochs={epochs}",
            f"data.path={interactions_file}"]


@pytest.fixture()
def good_model(tmp_path):
    """An earlier good model at the cell's seed-0 folder (a stand-in: only its bytes count),
    written as the train stage writes its model folders."""
    folder = tmp_path / "models" / "koopman_paper" / "n50" / "s0"
    with sio.atomic_dir(folder, stage="train") as tmp:
        (tmp / "model.json").write_text('{"from": "an earlier good run"}\n')
    return folder


@pytest.mark.slow
@pytest.mark.parametrize("sig, code, sweep", [(signal.SIGTERM, 143, True),
                                              (signal.SIGINT, 130, False)])
def test_an_interrupted_training_cell_saves_nothing_and_ends_every_run_killed(
        tmp_path, interactions_file, good_model, sig, code, sweep):
    before = snapshot(tmp_path / "models")
    proc = start_stage("train", tmp_path, *train_args(interactions_file, 100_000, sweep))
    wait_for(proc, "trajectories, seed")  # a training loop is running
    proc.send_signal(sig)
    rest = proc.communicate(timeout=60)[1]
    assert proc.returncode == code, rest
    assert "error: train: " in rest and "outputs not written" in rest
    assert group_gone(proc.pid)  # no worker is left training
    assert snapshot(tmp_path / "models") == before  # no temporary folder beside it either
    parents, children = train_runs()
    if sweep:
        assert [r.info.status for r in parents] == ["KILLED"]
        assert len(children) >= 1 and {r.info.status for r in children} == {"KILLED"}
    else:
        assert [r.info.status for r in parents] == ["KILLED"] and children == []


@pytest.mark.slow
def test_a_sigkilled_training_sweep_leaves_no_output_and_the_rerun_cleans_up(
        tmp_path, interactions_file, good_model):
    before = snapshot(tmp_path / "models")
    args = train_args(interactions_file, 60)  # killed as its first job starts training
    proc = start_stage("train", tmp_path, *args)
    wait_for(proc, "trajectories, seed")
    os.killpg(proc.pid, signal.SIGKILL)  # the whole cell at once: main process and workers
    proc.wait(timeout=30)
    assert group_gone(proc.pid)
    assert snapshot(tmp_path / "models") == before
    (parent,), children = train_runs()
    assert {parent.info.status} | {r.info.status for r in children} == {"RUNNING"}
    # the next run of the same cell (as `dvc repro` reruns it) ends every stale run
    again = start_stage("train", tmp_path, *args)
    assert again.wait(timeout=300) == 0, again.stderr.read()
    (old, new), children = train_runs()
    assert (old.info.status, new.info.status) == ("KILLED", "FINISHED")
    assert "RUNNING" not in {r.info.status for r in children}
    new_children = [r for r in children if r.data.tags["mlflow.parentRunId"] == new.info.run_id]
    assert sorted(r.info.status for r in new_children) == ["FINISHED", "FINISHED"]
    from stackguide import models

    for seed in (0, 1):
        assert models.load(good_model.parent / f"s{seed}").meta["mlflow_run_id"] in {
            r.info.run_id for r in new_children}


# ---------------------------------------------------------------- guide
def guide_args(out, steps=10_000):
    # the model-based planner needs no model; a tiny reach radius and the most steps allowed
    # keep the loop going
    return ["planner=model_based", "start=C", "planner.solver.jit=false",
            f"guidance.max_steps={steps}", "guidance.reach_radius=1e-9", f"out={out}"]


def guide_runs():
    client = mlflow.MlflowClient(os.environ["MLFLOW_TRACKING_URI"])
    exp = client.get_experiment_by_name("guide")
    return client.search_runs([exp.experiment_id], order_by=["attributes.start_time ASC"])


@pytest.fixture()
def old_guide_run(tmp_path):
    """An earlier output of the guide stage (a stand-in, written as the stage writes)."""
    out = tmp_path / "runs" / "model_based" / "C"
    with sio.atomic_dir(out, stage="guide") as tmp:
        (tmp / "summary.json").write_text('{"from": "an earlier good run"}\n')
    return out


@pytest.mark.slow
@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143),
                                       (signal.SIGKILL, -9)])
def test_a_killed_guide_run_keeps_the_old_output_and_its_run_never_stays_running(
        tmp_path, old_guide_run, sig, code):
    before = snapshot(tmp_path / "runs")
    proc = start_stage("guide", tmp_path, *guide_args(old_guide_run))
    wait_for(proc, "guide: ")  # the receding-horizon loop has started
    proc.send_signal(sig)
    rest = proc.communicate(timeout=60)[1]
    assert proc.returncode == code, rest
    assert snapshot(tmp_path / "runs") == before  # no temporary folder beside it either
    (run,) = guide_runs()
    if sig == signal.SIGKILL:
        assert run.info.status == "RUNNING"
        again = start_stage("guide", tmp_path, *guide_args(old_guide_run, steps=3))
        assert again.wait(timeout=120) == 0, again.stderr.read()
        assert [r.info.status for r in guide_runs()] == ["KILLED", "FINISHED"]
        assert json.loads((old_guide_run / "summary.json").read_text())["steps"] == 3
    else:
        assert "outputs not written" in rest.strip().splitlines()[-1]
        assert run.info.status == "KILLED"


@pytest.mark.parametrize("sig, raised", [(signal.SIGINT, KeyboardInterrupt),
                                         (signal.SIGTERM, interrupts.Terminated)])
def test_a_signal_during_a_solve_stops_the_caller_though_casadi_swallows_it(
        monkeypatch, sig, raised):
    """CasADi catches what a signal handler raises inside its solve and returns a failed solve
    (the CI run that lost a Ctrl-C in the guide loop); the solve call raises it all the same."""
    monkeypatch.setattr(interrupts, "_received", [])
    n = 6000  # an NLP whose IPOPT solve takes about 2.4 s (200 iterations)
    x = ca.SX.sym("x", n)
    nlp = HorizonNLP(x, ca.SX.sym("p", 0), ca.vertcat(ca.sin(x) * x, ca.cos(x) ** 2 * x ** 2),
                     ca.SX(0, 1), np.full(n, -np.inf), np.full(n, np.inf), np.zeros(0),
                     np.zeros(0), 1, (n,), 0)
    solve = HorizonSolver(nlp, SolverSpec("ipopt", False, 10**6, 1e-30), "slow")
    saved = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    timer = threading.Timer(0.2, os.kill, (os.getpid(), sig))
    try:
        interrupts.install_signal_handlers()
        timer.start()
        start = time.perf_counter()
        with pytest.raises(raised):
            solve(np.zeros(0), np.arange(n, dtype=float), np.zeros(n), np.zeros(0))
        assert time.perf_counter() - start < 1.0  # the solve ended at the signal
    finally:
        timer.cancel()
        for s, handler in saved.items():
            signal.signal(s, handler)


# ---------------------------------------------------------------- failed writes
@pytest.mark.parametrize("out, message", [
    ("/dev/full", "out='/dev/full': expected a writable output folder (it exists and is not "
                  "a folder)"),
    ("{tmp}/plain.txt/run", "out='{tmp}/plain.txt/run': expected a writable output folder "
                            "({tmp}/plain.txt is not a folder)"),
])
def test_guide_refuses_an_output_it_could_not_write_before_planning(tmp_path, out, message):
    (tmp_path / "plain.txt").write_text("a regular file, not a folder")
    out = out.format(tmp=tmp_path)
    proc = start_stage("guide", tmp_path, *guide_args(out, steps=3))
    err = proc.communicate(timeout=120)[1]
    assert proc.returncode == 2, err
    assert err.strip() == f"error: guide: {message.format(tmp=tmp_path)}"
    assert (tmp_path / "plain.txt").read_text() == "a regular file, not a folder"
    assert Path("/dev/full").is_char_device()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["plain.txt"]  # no run, no store


@pytest.mark.parametrize("target", ["{tmp}/plain.txt/run", "/dev/full"])
def test_a_folder_that_cannot_be_created_fails_the_write_cleanly(tmp_path, target):
    """The write itself, for outputs that got past the checks (e.g. made a file meanwhile)."""
    (tmp_path / "plain.txt").write_text("a regular file, not a folder")
    target = target.format(tmp=tmp_path)
    reason = ("it exists and is not a folder" if target == "/dev/full"
              else f"{tmp_path}/plain.txt is not a folder")
    with pytest.raises(sio.OutputError) as err, sio.atomic_dir(target, stage="guide") as tmp:
        (tmp / "x").write_text("never")
    assert str(err.value) == f"cannot write {target}: {reason}"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["plain.txt"]


# a writer killed inside an atomic block: argv = kind (file | dir), target; it also leaves the
# set-aside name of an earlier output, as a kill between the two renames of atomic_dir would
KILLED_WRITER = """
import os, signal, sys
from pathlib import Path
from stackguide.base import io
kind, target = sys.argv[1], Path(sys.argv[2])
(target.parent / f".{target.name}.old-{os.getpid()}").mkdir()
block = io.atomic_path(target) if kind == "file" else io.atomic_dir(target, stage="guide")
with block as tmp:
    if kind == "file":
        tmp.write_bytes(b"half a file")
    else:
        (tmp / "half.txt").write_text("half a folder")
    os.kill(os.getpid(), signal.SIGKILL)
"""


@pytest.mark.parametrize("kind", ["file", "dir"])
def test_what_a_killed_writer_left_is_cleared_by_the_next_write_and_nothing_else(tmp_path,
                                                                                  kind):
    target = tmp_path / ("d.npz" if kind == "file" else "run")
    src = str(sio.Path(sio.__file__).parents[2])
    res = subprocess.run([sys.executable, "-c", KILLED_WRITER, kind, str(target)], timeout=120,
                         env=os.environ | {"PYTHONPATH": src}, capture_output=True, text=True)
    assert res.returncode == -signal.SIGKILL, res.stderr
    left = sorted(p.name for p in tmp_path.iterdir())
    assert len(left) == 2 and not target.exists(), left  # its temporary and its set-aside name
    # not ours to remove: a live writer's temporary (this process's) and another name
    live = tmp_path / f".{target.name}.{os.getpid()}-keepme.tmp"
    other = tmp_path / f".{target.name}.notes.tmp"
    live.write_text("a live writer's")
    other.write_text("someone's")
    block = (sio.atomic_path(target) if kind == "file"
             else sio.atomic_dir(target, stage="guide"))
    with block as tmp:
        if kind == "file":
            tmp.write_bytes(b"whole")
        else:
            (tmp / "whole.txt").write_text("whole")
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        [target.name, live.name, other.name])


def test_an_earlier_output_that_cannot_be_removed_is_not_replaced(tmp_path, monkeypatch):
    """As a user without write permission on a folder inside the earlier output would see it
    (os.access says no there): replacing it would leave its copy beside the new output, so
    the write stops on one line and the earlier output stays whole."""
    run = tmp_path / "run"
    with sio.atomic_dir(run, stage="guide") as tmp:
        (tmp / "sub").mkdir()
        (tmp / "sub" / "old.txt").write_text("earlier")
    before = snapshot(run)
    real = os.access
    monkeypatch.setattr(sio.os, "access",
                        lambda p, mode, **kw: Path(p) != run / "sub" and real(p, mode, **kw))
    with pytest.raises(sio.OutputError) as err, sio.atomic_dir(run, stage="guide") as tmp:
        (tmp / "new.txt").write_text("new")
    assert str(err.value) == (f"cannot write {run}: {run / 'sub'} is not writable by this "
                              "user, so the earlier output cannot be removed")
    assert snapshot(run) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]
