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


@pytest.mark.slow
def test_a_second_clone_pulls_data_from_a_dvc_remote_instead_of_recomputing(tmp_path):
    a, b, remote = tmp_path / "a", tmp_path / "b", tmp_path / "remote"
    sh(f"git clone -q {ROOT} {a}", tmp_path)
    sh("git config user.email t@t && git config user.name t", a)
    params = (a / "params.yaml").read_text().replace("n: 10000", "n: 60")
    (a / "params.yaml").write_text(params)
    sh("dvc repro generate", a)
    sh(f"dvc remote add -d shared {remote} && dvc push", a)
    sh("git add -A && git commit -qm 'small data, shared remote'", a)
    sh(f"git clone -q {a} {b}", tmp_path)
    out = sh("dvc pull", b)
    assert (b / "data" / "interactions.npz").read_bytes() == (
        a / "data" / "interactions.npz").read_bytes()
    status = sh("dvc status", b)
    assert "up to date" in status, status
    rerun = sh("dvc repro generate", b)
    assert "Running stage" not in rerun, rerun
    assert "interactions.npz" in out or "added" in out.lower()
