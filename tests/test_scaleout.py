"""Scale-out on existing engines: parallel Hydra launchers (joblib, submitit) sharing one
SQLite MLflow store, an MLflow tracking server, a DVC remote."""

import json
import os
import re
import shutil
import signal
import subprocess
import sys
from pathlib import Path
from typing import NamedTuple

import forkserver
import pytest
from servers import free_port, serving

from stackguide.base.io import md5

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent


DB_ERRORS = ("database is locked", "OperationalError", "Traceback")


def train(cwd, *args, timeout=300):
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src")}
    return forkserver.run([sys.executable, str(ROOT / "stages" / "train.py"), *args], cwd=cwd,
                          capture_output=True, text=True, env=env, timeout=timeout)


def train_runs(uri=None):
    """(parents, children) of experiment `train` in the store at uri (the test's by default)."""
    import mlflow

    client = mlflow.MlflowClient(uri or os.environ["MLFLOW_TRACKING_URI"])
    exp = client.get_experiment_by_name("train")
    all_runs = client.search_runs([exp.experiment_id])
    children = [r for r in all_runs if "mlflow.parentRunId" in r.data.tags]
    return [r for r in all_runs if r not in children], children


def assert_run_matches_its_model(run, folder: Path):
    """The run is FINISHED and holds the metrics the saved model carries (an independent
    record written by the job itself), and the model names the run."""
    meta = json.loads((folder / "model.json").read_text())["meta"]
    assert run.info.status == "FINISHED", run.info
    assert meta["mlflow_run_id"] == run.info.run_id
    for key in ("err_pos_1", "err_pos_10", "err_head_30", "test_loss_final"):
        assert run.data.metrics[key] == pytest.approx(meta["metrics"][key]), key


def test_hydra_launcher_joblib_resolves_to_the_projects_config(tmp_path):
    # dvc.yaml's `hydra/launcher=joblib` is conf/hydra/launcher/joblib.yaml, not the plugin's
    # default (n_jobs=-1), and the schema-matching notice does not reach stderr
    res = train(tmp_path, "hydra/launcher=joblib", "--cfg", "hydra", "-p", "hydra.launcher")
    assert res.returncode == 0, res.stderr
    assert "n_jobs: 2\n" in res.stdout and "JoblibLauncher" in res.stdout, res.stdout
    assert res.stderr == ""


@pytest.mark.slow
def test_a_parallel_joblib_multirun_tracks_every_run_in_one_sqlite_store(tmp_path,
                                                                         interactions_file):
    # a linear learner and a torch one (one torch thread per job), in 2 parallel jobs
    res = train(tmp_path, "-m", "hydra/launcher=joblib", "learner=dmd,nn", "seed=0,1,2",
                "train.n=200", f"data.path={interactions_file}")
    assert res.returncode == 0, res.stderr
    for bad in DB_ERRORS:
        assert bad not in res.stderr, res.stderr
    (parent,), children = train_runs()
    assert parent.info.status == "FINISHED"
    assert len(children) == 6
    assert {r.data.tags["mlflow.parentRunId"] for r in children} == {parent.info.run_id}
    assert {(r.data.tags["learner"], r.data.tags["seed"]) for r in children} == {
        (learner, str(seed)) for learner in ("dmd", "nn") for seed in range(3)}
    for r in children:
        assert_run_matches_its_model(r, tmp_path / r.data.tags["out"])
        assert r.data.tags["torch_threads"] == "1"  # train.threads=2 shared by 2 jobs


@pytest.mark.slow
def test_the_slurm_code_path_runs_through_submitit_local(tmp_path, interactions_file):
    res = train(tmp_path, "-m", "hydra/launcher=slurm_local", "learner=dmd", "seed=0,1",
                "train.n=100", f"data.path={interactions_file}")
    assert res.returncode == 0, res.stderr
    for bad in DB_ERRORS:
        assert bad not in res.stderr, res.stderr
    (parent,), children = train_runs()
    assert parent.info.status == "FINISHED" and len(children) == 2
    assert {r.data.tags["seed"] for r in children} == {"0", "1"}
    for r in children:
        folder = tmp_path / "models" / "dmd" / "n100" / f"s{r.data.tags['seed']}"
        assert r.data.tags["out"] == str(folder.relative_to(tmp_path))
        assert_run_matches_its_model(r, folder)
        assert r.data.tags["torch_threads"] == "1"  # the job's cpus_per_task (slurm_local)
    # submitit ran the jobs: its job folders (under $TMPDIR, the test's tmp_path) hold them
    logs = list((tmp_path / "stackguide-submitit").glob("*/*_result.pkl"))
    assert len(logs) == 2, list((tmp_path / "stackguide-submitit").rglob("*"))


@pytest.mark.slow
# the jobs in the sweep's own process, and in worker processes (submitit's local jobs take
# the same path as joblib's workers: the environment; checked by hand, docs/reliability.md)
@pytest.mark.parametrize("launcher", ["basic", "joblib"])
def test_a_failed_job_does_not_stop_the_sweep_and_the_sweep_names_it(tmp_path, interactions_file,
                                                                     launcher):
    # job #1 diverges at run time (the pre-flight check cannot know it), jobs #0 and #2 do not
    res = train(tmp_path, "-m", f"hydra/launcher={launcher}", "learner=koopman_paper",
                "learner.optim.lr=0.0001,10,0.0002", "learner.optim.epochs=2", "train.n=100",
                "train.threads=1", "out=m/lr${learner.optim.lr}", f"data.path={interactions_file}")
    assert res.returncode == 2, res.stderr
    last = res.stderr.strip().splitlines()[-1]
    assert re.fullmatch(r"error: train: 1 of 3 jobs failed: #1 \(.*learner\.optim\.lr=10 .*\)",
                        last), last
    assert "Traceback" not in res.stderr
    assert sorted(p.name for p in (tmp_path / "m").iterdir()) == ["lr0.0001", "lr0.0002"]
    (parent,), children = train_runs()
    assert parent.info.status == "FAILED"
    assert sorted(r.info.status for r in children) == ["FAILED", "FINISHED", "FINISHED"]
    for r in children:
        if r.info.status == "FINISHED":
            assert_run_matches_its_model(r, tmp_path / r.data.tags["out"])


class Server(NamedTuple):
    url: str
    port: int
    store: Path  # the SQLite file it serves


@pytest.fixture(scope="module")
def mlflow_server(tmp_path_factory, mlflow_template) -> Server:
    """The project's own `make mlflow-server` on 127.0.0.1 with its SQLite store (a copy of the
    empty template) in a temporary folder; stopped by its PID afterwards. Shared by this
    module's tests, which track to different experiments."""
    tmp_path = tmp_path_factory.mktemp("server")
    port = free_port()
    venv = Path(sys.executable).parents[1]
    db = tmp_path / "store" / "mlflow.db"
    db.parent.mkdir()
    shutil.copyfile(mlflow_template, db)
    with serving(["make", "-C", str(ROOT), "-o", f"{venv}/.installed", "mlflow-server",
                  f"VENV={venv}", f"PORT={port}", f"MLFLOW_DB={db}",
                  f"MLFLOW_ARTIFACTS={tmp_path / 'artifacts'}"], port) as (url, _):
        yield Server(url, port, db)


def listening_addresses(port: int) -> set[str]:
    """IPv4/IPv6 addresses with a socket in LISTEN state on port, from /proc/net/tcp{,6}."""
    found = set()
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        for line in Path(table).read_text().splitlines()[1:]:
            local, state = line.split()[1], line.split()[3]
            address, hex_port = local.split(":")
            if state == "0A" and int(hex_port, 16) == port:
                found.add(address)
    return found


@pytest.mark.slow
def test_make_mlflow_server_serves_the_store_on_127_0_0_1_only(mlflow_server):
    assert listening_addresses(mlflow_server.port) == {"0100007F"}  # 127.0.0.1, no 0.0.0.0 or ::
    import mlflow

    client = mlflow.MlflowClient(mlflow_server.url)
    exp = client.create_experiment("probe")
    client.create_run(exp)
    # the server writes to the store the Makefile was given (read beside it, not through it)
    local = mlflow.MlflowClient(f"sqlite:///{mlflow_server.store}")
    assert len(local.search_runs([local.get_experiment_by_name("probe").experiment_id])) == 1


@pytest.mark.slow
def test_a_stage_tracks_to_an_mlflow_server(tmp_path, mlflow_server, monkeypatch, store_untouched):
    monkeypatch.setenv("MLFLOW_TRACKING_URI", mlflow_server.url)
    out = tmp_path / "d.npz"
    res = forkserver.run([sys.executable, str(ROOT / "stages" / "generate.py"), "data.n=30",
                          "data.length=4", f"data.out={out}"], cwd=tmp_path,
                         capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    import mlflow

    client = mlflow.MlflowClient(tracking_uri=mlflow_server.url)
    exp = client.get_experiment_by_name("generate")
    (run,) = client.search_runs([exp.experiment_id])
    assert run.info.status == "FINISHED" and run.data.metrics["trajectories"] == 30
    from stackguide.base.io import md5

    assert run.data.tags["output_md5"] == md5(out)
    assert store_untouched()  # nothing went to a local store


@pytest.mark.slow
def test_a_training_run_tracks_to_an_mlflow_server(tmp_path, mlflow_server, monkeypatch,
                                                   interactions_file, store_untouched):
    monkeypatch.setenv("MLFLOW_TRACKING_URI", mlflow_server.url)
    res = train(tmp_path, "learner=dmd", "train.n=150", "seed=2", f"data.path={interactions_file}")
    assert res.returncode == 0, res.stderr
    import mlflow

    client = mlflow.MlflowClient(tracking_uri=mlflow_server.url)
    ((run,), children) = train_runs(mlflow_server.url)
    assert children == []
    folder = tmp_path / "models" / "dmd" / "n150" / "s2"
    assert_run_matches_its_model(run, folder)
    assert (run.data.params["learner.name"], run.data.params["train.n"]) == ("dmd", "150")
    assert run.data.params["seed"] == "2"
    assert run.data.tags["data_md5"] == md5(interactions_file)
    # the model artifact went through the server's artifact proxy, byte for byte
    got = Path(client.download_artifacts(run.info.run_id, "model", str(tmp_path / "dl")))
    for name in ("model.safetensors", "model.json"):
        assert md5(got / name) == md5(folder / name), name
    assert store_untouched() and not (tmp_path / "mlartifacts").exists()


def sh(cmd, cwd, **env):
    full = {**os.environ, "PATH": f"{BIN}:{os.environ['PATH']}", "PYTHONPATH": str(cwd / "src"),
            **env}
    res = subprocess.run(cmd, cwd=cwd, shell=True, capture_output=True, text=True, env=full)
    assert res.returncode == 0, f"{cmd}\n{res.stdout}\n{res.stderr}"
    return res.stdout + res.stderr


def tracked_runs() -> dict[str, int]:
    """Runs per experiment in the test's MLflow store (the autouse fixture's, which the
    stages run by dvc inherit through MLFLOW_TRACKING_URI)."""
    import mlflow

    client = mlflow.MlflowClient(os.environ["MLFLOW_TRACKING_URI"])
    return {e.name: len(client.search_runs([e.experiment_id]))
            for e in client.search_experiments() if e.name != "Default"}


def shrink_study(params: Path) -> None:
    """params.yaml of a clone at toy scale: 60 trajectories, cells of one seed at N = 40, run
    in the cell's process (the joblib launcher has its own test above)."""
    import yaml

    p = yaml.safe_load(params.read_text())
    p["data"].update(n=60, length=10)
    p["train"].update(sizes="40", seeds="0", launcher="basic", threads=1)
    params.write_text(yaml.safe_dump(p, sort_keys=False))


@pytest.mark.slow
def test_a_second_clone_pulls_data_and_models_from_a_dvc_remote_instead_of_recomputing(
        tmp_path):
    # Only the top-level pipeline's generate and one train cell: quick/dvc.yaml's outputs (its
    # dvc.lock is committed) are in no remote, so a bare `dvc pull` would fail on them.
    a, b, remote = tmp_path / "a", tmp_path / "b", tmp_path / "remote"
    targets = "generate train@dmd"
    sh(f"git clone -q {ROOT} {a}", tmp_path)
    sh("git config user.email t@t && git config user.name t", a)
    shrink_study(a / "params.yaml")
    built = sh(f"dvc repro {targets}", a)
    assert built.count("Running stage") == 2, built
    model = Path("models/dmd/n40/s0")
    assert (a / model / "model.safetensors").is_file()
    before = tracked_runs()
    assert before == {"generate": 1, "train": 2}, before  # a train cell: the sweep + its run
    sh(f"dvc remote add -d shared {remote} && dvc push {targets}", a)
    sh("git add -A && git commit -qm 'toy study, shared remote'", a)

    sh(f"git clone -q {a} {b}", tmp_path)
    assert not (b / "data" / "interactions.npz").exists() and not (b / model).exists()
    sh(f"dvc pull {targets}", b)
    for f in ("data/interactions.npz", model / "model.safetensors", model / "model.json"):
        assert (b / f).read_bytes() == (a / f).read_bytes(), f
    status = sh(f"dvc status {targets}", b)
    assert "up to date" in status, status
    rerun = sh(f"dvc repro {targets}", b)
    assert "Running stage" not in rerun, rerun
    assert tracked_runs() == before  # nothing was generated or trained in the clone


@pytest.mark.slow
def test_a_killed_repro_resumes_without_redoing_finished_cells(tmp_path):
    a = tmp_path / "a"
    sh(f"git clone -q {ROOT} {a}", tmp_path)
    shrink_study(a / "params.yaml")
    targets = "generate train@dmd train@edmdc"
    env = {**os.environ, "PATH": f"{BIN}:{os.environ['PATH']}", "PYTHONPATH": str(a / "src"),
           "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen([str(BIN / "dvc"), "repro", *targets.split()], cwd=a, env=env,
                            text=True, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            start_new_session=True)
    seen, started = "", []
    while len(started) < 2:  # kill as the second cell starts: the first is done and locked
        line = proc.stdout.readline()
        assert line, seen
        seen += line
        started += re.findall(r"Running stage '(train@\w+)'", line)
    os.killpg(proc.pid, signal.SIGKILL)  # dvc and the stage it runs, at once
    proc.wait(timeout=30)  # reaped: dvc's lock names a PID that no longer exists
    done, killed = (s.split("@")[1] for s in started)
    model = a / "models" / done / "n40" / "s0" / "model.safetensors"
    first = model.read_bytes()
    assert not (a / "models" / killed / "n40" / "s0").exists()
    rerun = sh(f"dvc repro {targets}", a)
    assert "Stage 'generate' didn't change, skipping" in rerun, rerun
    assert f"Stage '{started[0]}' didn't change, skipping" in rerun, rerun
    assert rerun.count("Running stage") == 1 and f"Running stage '{started[1]}'" in rerun
    assert model.read_bytes() == first
    assert "up to date" in sh(f"dvc status {targets}", a)
