"""Scale-out on existing engines: an MLflow tracking server, a DVC remote."""

import os
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def mlflow_server(tmp_path):
    """`mlflow server` on 127.0.0.1 with a SQLite backend; stopped by its PID afterwards."""
    port = free_port()
    proc = subprocess.Popen(
        [str(BIN / "mlflow"), "server", "--host", "127.0.0.1", "--port", str(port),
         "--backend-store-uri", f"sqlite:///{tmp_path / 'server.db'}",
         "--artifacts-destination", str(tmp_path / "server-artifacts"), "--workers", "1"],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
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
            proc.kill()
            pytest.fail("mlflow server did not start")
        time.sleep(0.5)
    yield url
    os.killpg(proc.pid, signal.SIGTERM)
    try:
        proc.wait(timeout=30)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()


@pytest.mark.slow
def test_a_stage_tracks_to_an_mlflow_server(tmp_path, mlflow_server, monkeypatch):
    monkeypatch.setenv("MLFLOW_TRACKING_URI", mlflow_server)
    out = tmp_path / "d.npz"
    res = subprocess.run([sys.executable, str(ROOT / "stages" / "generate.py"), "data.n=30",
                          "data.length=4", f"data.out={out}"], cwd=tmp_path,
                         capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    import mlflow

    client = mlflow.MlflowClient(tracking_uri=mlflow_server)
    exp = client.get_experiment_by_name("generate")
    (run,) = client.search_runs([exp.experiment_id])
    assert run.info.status == "FINISHED" and run.data.metrics["trajectories"] == 30
    from stackguide.io import md5

    assert run.data.tags["output_md5"] == md5(out)
    assert not (tmp_path / "mlflow.db").exists()  # nothing went to a local store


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
    """params.yaml of a clone at toy scale: 60 trajectories, one dmd cell of one seed."""
    import yaml

    p = yaml.safe_load(params.read_text())
    p["data"].update(n=60, length=10)
    p["train"].update(learners=["dmd"], sizes=[40], seeds="0")
    params.write_text(yaml.safe_dump(p, sort_keys=False))


@pytest.mark.slow
def test_a_second_clone_pulls_data_and_models_from_a_dvc_remote_instead_of_recomputing(
        tmp_path):
    # Only the top-level pipeline's generate and one train cell: quick/dvc.yaml's outputs (its
    # dvc.lock is committed) are in no remote, so a bare `dvc pull` would fail on them.
    a, b, remote = tmp_path / "a", tmp_path / "b", tmp_path / "remote"
    targets = "generate train@dmd-40"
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
