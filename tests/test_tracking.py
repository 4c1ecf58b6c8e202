"""MLflow tracking as the stages use it: a bad tracking URI or a silent server stops a stage on
one line, parallel stages share a fresh SQLite store, and runs carry what people look for in
MLflow (the experiment's kind, the git commit). The runs of a whole pipeline (a run for every
stage, the data as the train runs' dataset input) are checked on the e2e test's quick profile."""

import contextlib
import http.server
import os
import resource
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
import urllib.parse
from pathlib import Path

import forkserver
import pytest
from servers import free_port, mlflow_server_command, serving

from stackguide.base.errors import ConfigError
from stackguide.data import trajectories as datamod
from stackguide.pipeline import tracking

ROOT = Path(__file__).resolve().parents[1]


def stage(name, cwd, *args, env=None, timeout=600, preexec_fn=None):
    """Run stages/<name>.py in cwd; returns (completed process, wall seconds)."""
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src"), **(env or {})}
    start = time.monotonic()
    cmd = [sys.executable, str(ROOT / "stages" / f"{name}.py"), *args]
    if preexec_fn is None:
        res = forkserver.run(cmd, cwd=cwd, env=env, timeout=timeout)
    else:  # a limit set in the child before exec: a real process
        res = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, env=env,
                             timeout=timeout, preexec_fn=preexec_fn)
    return res, time.monotonic() - start


def client():
    import mlflow

    return mlflow.MlflowClient(os.environ["MLFLOW_TRACKING_URI"])


def runs_of(experiment):
    exp = client().get_experiment_by_name(experiment)
    return [] if exp is None else client().search_runs([exp.experiment_id])


def head_commit() -> str:
    return subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True,
                          text=True, check=True).stdout.strip()


@contextlib.contextmanager
def silent_server():
    """A port on 127.0.0.1 that accepts connections (the kernel completes them from the
    listen backlog) and never answers a byte."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen(64)
        yield f"http://127.0.0.1:{s.getsockname()[1]}"


def closed_port() -> str:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    return f"http://127.0.0.1:{port}"


def one_line_error(res, *parts):
    lines = res.stderr.strip().splitlines()
    assert res.returncode == 2 and len(lines) == 1, res.stderr
    assert lines[0].startswith("error: generate: ") and "Traceback" not in res.stderr
    for part in parts:
        assert part in lines[0], lines[0]
    return lines[0]


# ---------------------------------------------------------------------------- bad URIs, servers
def test_a_server_that_never_answers_stops_the_stage_within_15_s_on_one_line(tmp_path):
    with silent_server() as uri:
        res, seconds = stage("generate", tmp_path, "data.n=5", "data.out=d.npz",
                             env={"MLFLOW_TRACKING_URI": uri})
    one_line_error(res, f"MLFLOW_TRACKING_URI='{uri}'", "does not answer",
                   f"within {tracking.PROBE_SECONDS:g} s")
    assert seconds < 15, seconds  # process start and imports included
    assert sorted(os.listdir(tmp_path)) == []  # no data file, no local store


def test_a_closed_port_stops_the_stage_on_one_line(tmp_path):
    uri = closed_port()
    res, _ = stage("generate", tmp_path, "data.n=5", "data.out=d.npz",
                   env={"MLFLOW_TRACKING_URI": uri})
    one_line_error(res, f"MLFLOW_TRACKING_URI='{uri}'", "Connection refused")
    assert sorted(os.listdir(tmp_path)) == []


def test_the_probe_gives_up_after_its_timeout(monkeypatch):
    with silent_server() as uri:
        monkeypatch.setenv("MLFLOW_TRACKING_URI", uri)
        start = time.monotonic()
        with pytest.raises(ConfigError, match="does not answer"):
            tracking.check_tracking()
        assert time.monotonic() - start < tracking.PROBE_SECONDS + 2


def generate_against(handler: type, cwd: Path, limits: dict[str, str]):
    """Run ``generate data.n=5`` tracking to an in-thread server of ``handler`` (a class with a
    ``stop`` Event, set to release its waiting requests) under the HTTP ``limits``; returns the
    stage's result, its seconds and the server's URI."""
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    server.daemon_threads = True
    threading.Thread(target=server.serve_forever, daemon=True).start()
    uri = f"http://127.0.0.1:{server.server_port}"
    try:
        res, seconds = stage("generate", cwd, "data.n=5", "data.out=d.npz",
                             env={"MLFLOW_TRACKING_URI": uri, **limits}, timeout=300)
    finally:
        handler.stop.set()
        server.shutdown()
        server.server_close()
    return res, seconds, uri


class _HealthOnly(http.server.BaseHTTPRequestHandler):
    """Answers /health; every other request waits until the server stops."""

    stop = threading.Event()

    def do_GET(self):
        if self.path == "/health":
            self.send_response(200)
            self.end_headers()
            self.wfile.write(b"OK")
        else:
            self.stop.wait()

    do_POST = do_GET

    def log_message(self, *args):
        pass


@pytest.mark.slow
def test_a_server_that_stalls_after_its_health_check_is_bounded_by_the_http_limits(tmp_path):
    """MLflow's own limits (120 s x 8 tries) would hold the stage over 16 minutes; the stage
    runs under the limits of its environment (ours by default, 10 s x 3 tries: checked by
    test_http_limits_are_defaults_an_exported_value_wins), here exported smaller (3 s x 2)
    to keep the wait short."""
    limits = {"MLFLOW_HTTP_REQUEST_TIMEOUT": "3", "MLFLOW_HTTP_REQUEST_MAX_RETRIES": "1"}
    res, seconds, uri = generate_against(_HealthOnly, tmp_path, limits)
    one_line_error(res, f"MLFLOW_TRACKING_URI='{uri}'", "cannot open the tracking store")
    wait = float(limits["MLFLOW_HTTP_REQUEST_TIMEOUT"])
    tries = 1 + int(limits["MLFLOW_HTTP_REQUEST_MAX_RETRIES"])
    # the waits, a second of backoff, and the process's start
    assert wait * tries <= seconds < wait * tries + 20, seconds
    assert not (tmp_path / "d.npz").exists()


class _Trickle(http.server.BaseHTTPRequestHandler):
    """Answers /health at once and every other request a byte a second: each read comes well
    inside the read timeout, the whole answer takes a minute."""

    stop = threading.Event()
    protocol_version = "HTTP/1.1"

    def do_GET(self):
        if self.path == "/health":
            self.send_response(200)
            self.send_header("Content-Length", "2")
            self.end_headers()
            self.wfile.write(b"OK")
            return
        body = b'{"experiments": []}'.ljust(60)
        self.send_response(200)
        self.send_header("Content-Type", "application/json")
        self.send_header("Content-Length", str(len(body)))
        self.end_headers()
        for byte in body:
            if self.stop.wait(1.0):
                return
            self.wfile.write(bytes([byte]))
            self.wfile.flush()

    do_POST = do_GET

    def log_message(self, *args):
        pass


@pytest.mark.slow
def test_a_server_that_trickles_its_answers_is_bounded_per_whole_request(tmp_path):
    """The read timeout (2 s) never trips on a byte a second; the deadline for the whole call
    (2 s x 1 try + 5 s) ends the stage on one line."""
    limits = {"MLFLOW_HTTP_REQUEST_TIMEOUT": "2", "MLFLOW_HTTP_REQUEST_MAX_RETRIES": "0"}
    res, seconds, uri = generate_against(_Trickle, tmp_path, limits)
    one_line_error(res, f"MLFLOW_TRACKING_URI='{uri}'", "cannot open the tracking store")
    assert "no whole answer within 7 s" in res.stderr, res.stderr
    assert seconds < 7 + 20, seconds  # the deadline and the process's start; the answer: 60 s
    assert not (tmp_path / "d.npz").exists()


@pytest.mark.slow
def test_a_server_that_dies_during_a_run_ends_the_stage_on_one_line(tmp_path, mlflow_template):
    """The server is killed while the stage's run is RUNNING: the stage's next call to it
    fails (after the bounded retries) and the stage ends with one line and exit 2, not a
    traceback; the output it had already written stays. The server's store is a copy of the
    empty template (no migrations at its start)."""
    port = free_port()
    shutil.copyfile(mlflow_template, tmp_path / "server.db")
    with serving(mlflow_server_command(port, tmp_path), port) as (url, server):
        env = {**os.environ, "PYTHONPATH": str(ROOT / "src"), "MLFLOW_TRACKING_URI": url,
               "MLFLOW_HTTP_REQUEST_MAX_RETRIES": "1"}  # one retry of the dead server
        proc = subprocess.Popen([sys.executable, str(ROOT / "stages" / "generate.py"),
                                 "data.n=20000", "data.out=d.npz"], cwd=tmp_path, env=env,
                                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        import mlflow

        watcher = mlflow.MlflowClient(url)
        deadline = time.monotonic() + 120
        chunks: list[str] = []  # the stage's stderr, read as it comes
        reader = threading.Thread(target=lambda: chunks.extend(iter(
            lambda: proc.stderr.read(1), "")), daemon=True)
        reader.start()
        # RUNNING with its parameters logged, and its progress bar on stderr: the call logging
        # them has returned (the server commits them before it answers), the stage is
        # generating, and its next call to the server comes after the data file is written
        while not (any(r.info.status == "RUNNING" and r.data.params
                       for e in watcher.search_experiments()
                       for r in watcher.search_runs([e.experiment_id]))
                   and "generate:" in "".join(chunks)):
            assert proc.poll() is None and time.monotonic() < deadline, "".join(chunks)
            time.sleep(0.1)
        os.killpg(server.pid, signal.SIGKILL)
        server.wait()
        assert proc.poll() is None  # the stage was still generating when its server died
        proc.wait(timeout=300)
        reader.join(timeout=60)
        stderr = "".join(chunks)
    lines = stderr.strip().splitlines()
    assert proc.returncode == 2 and "Traceback" not in stderr, stderr
    assert lines[-1].startswith(f"error: generate: MLFLOW_TRACKING_URI='{url}': the tracking "
                                "server stopped answering"), stderr
    assert all(not line.startswith("error:") for line in lines[:-1])
    assert datamod.load(tmp_path / "d.npz").n == 20000


def test_http_limits_are_defaults_an_exported_value_wins(monkeypatch):
    for key in tracking.HTTP_BOUNDS:
        monkeypatch.delenv(key, raising=False)
    monkeypatch.setenv("MLFLOW_HTTP_REQUEST_TIMEOUT", "33")
    monkeypatch.setenv("MLFLOW_TRACKING_URI", closed_port())
    with pytest.raises(ConfigError):
        tracking.check_tracking()
    from mlflow import environment_variables as env

    assert env.MLFLOW_HTTP_REQUEST_TIMEOUT.get() == 33
    for key in set(tracking.HTTP_BOUNDS) - {"MLFLOW_HTTP_REQUEST_TIMEOUT"}:
        # MLflow itself must read every bound we set (it parses them with its own types)
        assert getattr(env, key).get() == int(tracking.HTTP_BOUNDS[key]), key


@pytest.mark.parametrize(("uri", "message"), [
    ("foo://bar", "unknown scheme 'foo', expected one of "),
    ("http://[::1", "not a URI (Invalid IPv6 URL)"),
    ("https://", "expected a server as http(s)://host[:port]"),
    ("sqlite:////nonexistent-folder/mlflow.db", "no folder /nonexistent-folder for the store"),
])
def test_a_bad_tracking_uri_is_one_line_naming_it(monkeypatch, uri, message):
    monkeypatch.setenv("MLFLOW_TRACKING_URI", uri)
    with pytest.raises(ConfigError) as err:
        tracking.check_tracking()
    assert str(err.value).startswith(f"MLFLOW_TRACKING_URI={uri!r}: ") and message in str(
        err.value)


def test_a_sqlite_store_in_a_folder_as_the_database_is_refused(monkeypatch, tmp_path):
    monkeypatch.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{tmp_path}")
    with pytest.raises(ConfigError, match="exists and is not a file"):
        tracking.check_tracking()


@pytest.mark.parametrize("uri", ["foo://bar", "sqlite:////proc/mlflow.db"])
def test_a_bad_tracking_uri_stops_the_stage_before_any_work(tmp_path, uri):
    res, _ = stage("generate", tmp_path, "data.n=5", "data.out=d.npz",
                   env={"MLFLOW_TRACKING_URI": uri})
    one_line_error(res, f"MLFLOW_TRACKING_URI='{uri}'")
    assert sorted(os.listdir(tmp_path)) == []


# ---------------------------------------------------------------------------- concurrency
@pytest.mark.slow
def test_two_stages_started_at_once_on_a_fresh_sqlite_store_both_succeed(tmp_path, mlflow_db):
    # without the lock, the second process's migration failed (`_alembic_tmp_... already
    # exists`, or alembic's `expected to match one row`) in 2 of 2 tries
    mlflow_db.unlink()  # not the fixture's ready-made store: the two stages create it
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src")}
    procs = [subprocess.Popen([sys.executable, str(ROOT / "stages" / "generate.py"),
                               "data.n=5", f"data.out=d{i}.npz"], cwd=tmp_path, env=env,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for i in (0, 1)]
    outs = [p.communicate(timeout=600) for p in procs]
    for p, (_, err) in zip(procs, outs, strict=True):
        assert p.returncode == 0, err
    runs = runs_of("generate")
    assert sorted(r.data.tags["out"] for r in runs) == ["d0.npz", "d1.npz"]
    assert {r.info.status for r in runs} == {"FINISHED"}


# ---------------------------------------------------------------------------- what runs carry
def test_experiments_are_tagged_for_mlflows_model_training_view():
    key, kind = tracking.EXPERIMENT_KIND
    assert (key, kind) == ("mlflow.experimentKind", "custom_model_development")
    new = tracking.experiment_id("fresh")
    assert client().get_experiment(new).tags[key] == kind
    old = client().create_experiment("made-before")  # e.g. by an earlier version
    assert key not in client().get_experiment(old).tags
    assert tracking.experiment_id("made-before") == old
    assert client().get_experiment(old).tags[key] == kind


def test_a_run_records_the_projects_git_commit(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # not the checkout: the commit is the project's
    with tracking.tracked_run("t", cell="t:1") as run:
        pass
    tags = client().get_run(run.info.run_id).data.tags
    assert tags[tracking.GIT_COMMIT_TAG] == head_commit()
    assert tags["git_sha"].removesuffix("-dirty") == head_commit()


def test_a_child_run_names_its_parent_through_mlflow():
    with tracking.tracked_run("t", cell="t:parent") as parent:
        pass
    with tracking.tracked_run("t", cell="t:child", parent_run_id=parent.info.run_id) as child:
        pass
    tags = client().get_run(child.info.run_id).data.tags
    assert tags["mlflow.parentRunId"] == parent.info.run_id


# ---------------------------------------------------------------------------- where artifacts go
def artifact_of_a_run(tmp_path: Path) -> Path:
    """Track one run logging the file a.txt; returns where MLflow put it."""
    import mlflow

    (tmp_path / "a.txt").write_text("an artifact\n")
    with tracking.tracked_run("t", cell="t:artifact") as run:
        mlflow.log_artifact(str(tmp_path / "a.txt"))
    return Path(urllib.parse.urlsplit(run.info.artifact_uri).path) / "a.txt"


@pytest.mark.parametrize("where", ["store elsewhere", "default store", "artifact root"])
def test_artifacts_go_beside_the_store_unless_the_root_is_set(tmp_path, monkeypatch,
                                                               mlflow_template, where):
    work, elsewhere = tmp_path / "work", tmp_path / "elsewhere"
    for folder in (work, elsewhere):
        folder.mkdir()
    monkeypatch.chdir(work)
    monkeypatch.delenv("STACKGUIDE_ARTIFACT_ROOT")
    db = work / "mlflow.db" if where == "default store" else elsewhere / "m.db"
    shutil.copyfile(mlflow_template, db)
    monkeypatch.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{db}")
    if where == "default store":
        monkeypatch.delenv("MLFLOW_TRACKING_URI")
    expected = db.parent / "mlartifacts"
    if where == "artifact root":
        expected = tmp_path / "root"
        monkeypatch.setenv("STACKGUIDE_ARTIFACT_ROOT", str(expected))
    artifact = artifact_of_a_run(tmp_path)
    assert artifact.read_text() == "an artifact\n"
    assert artifact.is_relative_to(expected / "t"), artifact
    assert (work / "mlartifacts").exists() == (expected == work / "mlartifacts")


@pytest.mark.parametrize("uri, beside", [
    ("sqlite:///{tmp}/stores/m.db", "{tmp}/stores"),
    ("sqlite:///m.db", "{cwd}"),
    ("sqlite://", "{cwd}"),
    ("file://{tmp}/stores/mlruns", "{tmp}/stores"),
    ("{tmp}/stores/mlruns", "{tmp}/stores"),
    ("mlruns", "{cwd}"),
])
def test_the_artifact_root_of_each_local_store(tmp_path, monkeypatch, uri, beside):
    monkeypatch.delenv("STACKGUIDE_ARTIFACT_ROOT")
    monkeypatch.chdir(tmp_path)
    fill = {"tmp": tmp_path, "cwd": Path.cwd()}
    assert tracking.artifact_root(uri.format(**fill)) == Path(beside.format(**fill)) / "mlartifacts"


def test_the_ui_opens_on_the_runs_table_by_the_readmes_url():
    """README's link to an experiment's runs (`?workflowType=machine_learning`): the installed
    MLflow UI reads that search parameter and prefers it to the browser's stored view (seen in
    headless Chromium: the runs table, not "Send your first trace"; docs/results.md)."""
    import mlflow

    build = Path(mlflow.__file__).parent / "server" / "js" / "build" / "static" / "js"
    bundle = "".join(p.read_text(errors="replace") for p in build.glob("main.*.js"))
    assert 'MACHINE_LEARNING="machine_learning"' in bundle  # the view's value ...
    assert '.get("workflowType")' in bundle  # ... read from the URL's search parameters
    assert '"mlflow.workflowType"' in bundle  # (the stored choice it is preferred to)
    assert "?workflowType=machine_learning" in (ROOT / "README.md").read_text()


def test_a_store_that_cannot_grow_stops_the_stage_on_one_line(tmp_path, mlflow_db):
    """A real write failure of the SQLite store (the kernel refuses every write past a file's
    first 4 kB, as a full disk refuses them all): MLflow wraps SQLite's 'disk I/O error' twice
    and logs it with a traceback; the stage ends with one line naming the store, exit 2, and
    no data written."""
    limit = 4096  # bytes: SQLite writes whole pages, every one of the store's past the first
    res, _ = stage("generate", tmp_path, "data.n=5", "data.out=d.npz", timeout=300,
                   preexec_fn=lambda: resource.setrlimit(
                       resource.RLIMIT_FSIZE,
                       (limit, resource.getrlimit(resource.RLIMIT_FSIZE)[1])))
    lines = res.stderr.strip().splitlines()
    assert res.returncode == 2 and "Traceback" not in res.stderr, res.stderr
    assert len(lines) == 1 and lines[0].startswith(
        f"error: generate: MLFLOW_TRACKING_URI='sqlite:///{mlflow_db}': the tracking store "
        "refused a write "), res.stderr
    assert "(disk I/O error)" in lines[0]
    assert not (tmp_path / "d.npz").exists()
