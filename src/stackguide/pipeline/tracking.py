"""MLflow helpers: one experiment per stage kind, runs that never stay RUNNING.

Tracking URI: ``MLFLOW_TRACKING_URI`` if set, else a SQLite store ``mlflow.db`` in the working
folder. The experiments of a local store keep their artifacts in ``mlartifacts/`` beside it
(beside the database file of a SQLite store, beside the folder of a file store), or under
``STACKGUIDE_ARTIFACT_ROOT`` if that is set (:func:`artifact_root`). :func:`check_tracking`
checks the URI and probes a server before a stage does any work, and bounds MLflow's HTTP
timeouts and retries; an existing SQLite file must be an MLflow store (no table MLflow did not
create: someone else's database is refused, not extended). A SQLite store is created under a
file lock beside it, so parallel stages can start on a fresh store. Every run carries the tag
``stackguide.cell`` naming what it produced, and the project's git commit; a new run of the same
cell first marks any stale RUNNING run of that cell (left by a killed process) as KILLED.
Experiments are tagged as model development, the view MLflow 3's UI opens them in.

mlflow is a heavy import (about 4 s on this machine, most of a refused command's time), so it
is imported inside the functions that track, here and in the stage scripts: a command the
pre-flight check refuses answers in about 2 s instead of 6.
"""

from __future__ import annotations

import contextlib
import fcntl
import functools
import http.client
import logging
import os
import sqlite3
import subprocess
import time
import urllib.error
import urllib.parse
import urllib.request
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

from stackguide.base.deadline import deadline
from stackguide.base.errors import ConfigError, StageError, causes, first_line
from stackguide.base.interrupts import Terminated
from stackguide.base.io import name_few
from stackguide.base.paths import CONF_DIR

log = logging.getLogger(__name__)
# urllib3 logs each HTTP retry as a warning; a server that stops answering ends in one line
logging.getLogger("urllib3.connectionpool").setLevel(logging.ERROR)


class _CaughtStoreErrors(logging.Filter):
    """MLflow's SQL store logs an OperationalError with its traceback, then raises it again as
    an MlflowException, which the stage reports on one line (``store_refused``): the log
    record only repeats it, as a traceback."""

    def filter(self, record: logging.LogRecord) -> bool:
        return not record.getMessage().startswith("SQLAlchemy database error")


logging.getLogger("mlflow.store.db.utils").addFilter(_CaughtStoreErrors())

CELL_TAG = "stackguide.cell"
GIT_COMMIT_TAG = "mlflow.source.git.commit"  # MLflow's own: the UI links the run to it
EXPERIMENT_KIND = ("mlflow.experimentKind", "custom_model_development")
PROBE_SECONDS = 5.0  # a tracking server that does not answer /health in this time is refused
# MLflow's defaults (120 s timeout, 7 retries with backoff factor 2) stall a stage for minutes
# on a server that stopped answering; each is only a default, an exported value wins (MLflow
# reads each as an integer)
HTTP_BOUNDS = {"MLFLOW_HTTP_REQUEST_TIMEOUT": "10", "MLFLOW_HTTP_REQUEST_MAX_RETRIES": "2",
               "MLFLOW_HTTP_REQUEST_BACKOFF_FACTOR": "1"}
LOCK_SECONDS = 120.0  # waiting for another process to create the SQLite store


def tracking_uri() -> str:
    """The MLflow tracking URI in use."""
    return os.environ.get("MLFLOW_TRACKING_URI") or f"sqlite:///{Path.cwd() / 'mlflow.db'}"


def _is_local_store(uri: str) -> bool:
    return uri.startswith("sqlite:") or uri.startswith("file:") or "://" not in uri


def check_tracking() -> None:
    """Refuse a tracking URI MLflow cannot use, or a server that does not answer, with a
    ConfigError naming ``MLFLOW_TRACKING_URI``; bound MLflow's HTTP timeouts and retries
    (:data:`HTTP_BOUNDS`, where not set) for this process and the jobs it starts."""
    from mlflow.exceptions import MlflowException
    from mlflow.tracking._tracking_service.utils import _tracking_store_registry as stores

    uri = tracking_uri()
    where = f"MLFLOW_TRACKING_URI={uri!r}"
    try:
        parts = urllib.parse.urlsplit(uri)
        stores.get_store_builder(uri)
    except ValueError as err:
        raise ConfigError(f"{where}: not a URI ({err})") from None
    except MlflowException:
        known = ", ".join(sorted(s for s in stores._registry if s))
        raise ConfigError(f"{where}: unknown scheme {parts.scheme!r}, expected one of "
                          f"{known}") from None
    if parts.scheme == "sqlite":
        _check_sqlite(where, uri)
    elif parts.scheme in ("http", "https"):
        if not parts.hostname:
            raise ConfigError(f"{where}: expected a server as http(s)://host[:port]")
        for key, value in HTTP_BOUNDS.items():
            os.environ.setdefault(key, value)
        _probe(where, uri)


def _sqlite_path(uri: str) -> Path | None:
    """The database file of a ``sqlite:///<path>`` URI; None for an in-memory store."""
    path = uri[len("sqlite://"):]
    return Path(path[1:]) if path.startswith("/") and len(path) > 1 else None


def _check_sqlite(where: str, uri: str) -> None:
    db = _sqlite_path(uri)
    if db is None:
        return
    if db.exists() and not db.is_file():
        raise ConfigError(f"{where}: {db} exists and is not a file")
    if not db.parent.is_dir():
        raise ConfigError(f"{where}: no folder {db.parent} for the store")
    if not os.access(db if db.exists() else db.parent, os.W_OK):
        raise ConfigError(f"{where}: {db if db.exists() else db.parent} is not writable")
    if db.exists():
        _check_store_file(where, db)


def _check_store_file(where: str, db: Path) -> None:
    """Refuse an existing database file that is not an MLflow store: empty, not SQLite, or
    holding a table MLflow did not create (:func:`mlflow_tables`). Read only: the check writes
    nothing, and an empty file being made a store by a parallel stage is waited for."""
    lock = db.with_name(db.name + ".lock")
    if db.stat().st_size == 0 and lock.exists():
        with _locked(lock):
            pass
    if db.stat().st_size == 0:
        raise ConfigError(f"{where}: {db} is an empty file, not an MLflow store; remove it or "
                          "choose another file")
    try:
        names = _schema_names(db)
    except sqlite3.Error as err:
        raise ConfigError(f"{where}: {db} cannot be read as an SQLite database "
                          f"({first_line(err)})") from None
    # sqlite_*: SQLite's own (sqlite_sequence, sqlite_stat1), in any database
    foreign = [n for n in names if n not in mlflow_tables() and not n.startswith("sqlite_")]
    if foreign:
        raise ConfigError(f"{where}: {db} holds tables MLflow did not create "
                          f"({name_few(foreign)}), so it is not an MLflow store; choose "
                          "another file")


def _schema_names(db: Path) -> list[str]:
    """The sorted names of the tables and views of ``db``, opened read-only. A journal left by a
    killed writer needs a rollback only a writer may do: then the file is read as it is
    (``immutable``), which is enough for its names."""
    uri = f"{db.resolve().as_uri()}?mode=ro"
    query = "SELECT name FROM sqlite_master WHERE type IN ('table', 'view') ORDER BY name"
    try:
        with contextlib.closing(sqlite3.connect(uri, uri=True)) as con:
            return [row[0] for row in con.execute(query)]
    except sqlite3.OperationalError as err:
        if err.sqlite_errorname != "SQLITE_READONLY_ROLLBACK":
            raise
    with contextlib.closing(sqlite3.connect(uri + "&immutable=1", uri=True)) as con:
        return [row[0] for row in con.execute(query)]


@functools.cache
def mlflow_tables() -> frozenset[str]:
    """The tables MLflow makes in a SQLite store: those its SQLAlchemy models declare (all
    registered by ``mlflow.store.db.utils``, which reads the same set to tell whether a store
    is complete), alembic's version table, and the temporary copies alembic's batch migrations
    make (left behind by an interrupted migration). MLflow's migrations never drop a table, so
    a store of an older MLflow holds a subset."""
    import mlflow.store.db.utils  # noqa: F401  (registers every model's table)
    from mlflow.store.db.base_sql_model import Base

    own = {*Base.metadata.tables, "alembic_version"}
    return frozenset(own | {f"_alembic_tmp_{name}" for name in own})


def _probe(where: str, uri: str) -> None:
    """GET <server>/health within PROBE_SECONDS; any answer below 500 counts as alive."""
    url = uri.rstrip("/") + "/health"
    try:
        with urllib.request.urlopen(url, timeout=PROBE_SECONDS):
            return
    except urllib.error.HTTPError as err:
        if err.code < 500:
            return
        reason = f"{url} answered {err.code} {err.reason}"
    except (TimeoutError, http.client.HTTPException, OSError) as err:
        cause = getattr(err, "reason", err)
        reason = (f"no answer from {url} within {PROBE_SECONDS:g} s"
                  if isinstance(cause, TimeoutError) else f"{url}: {cause}")
    raise ConfigError(f"{where}: the tracking server does not answer ({reason})")


def ensure_store() -> None:
    """Create (and migrate) the tracking store now, e.g. before a sweep's jobs start (its
    parent run is created in a Hydra callback, outside the stage's error boundary)."""
    _open_store(tracking_uri())


@functools.cache
def _open_store(uri: str) -> None:
    """Create (and migrate) the store at ``uri`` once per process. A SQLite store is created
    under an exclusive lock on ``<db>.lock``: two processes that create it at once collide in
    its migrations (``table _alembic_tmp_experiments already exists``)."""
    import mlflow

    db = _sqlite_path(uri) if uri.startswith("sqlite:") else None
    if not _is_local_store(uri):
        _bound_whole_requests()
    try:
        with _locked(db.with_name(db.name + ".lock")) if db else contextlib.nullcontext():
            mlflow.MlflowClient(uri).search_experiments(max_results=1)
    except ConfigError:
        raise
    except Exception as err:  # whatever the store's driver raises: the store is unusable
        raise ConfigError(f"MLFLOW_TRACKING_URI={uri!r}: cannot open the tracking store "
                          f"({first_line(err)})") from None


def request_seconds() -> float:
    """How long one whole HTTP call of MLflow's may take [s]: each of its tries at the read
    timeout, the backoff and jitter between them, and 5 s more; from MLflow's variables (or
    :data:`HTTP_BOUNDS`, for a value unset or not a number)."""
    def number(key: str, default: str) -> float:
        try:
            return max(float(os.environ.get(key, default)), 0.0)
        except ValueError:
            return float(default)

    bounds = {key: number(key, value) for key, value in HTTP_BOUNDS.items()}
    retries = int(bounds["MLFLOW_HTTP_REQUEST_MAX_RETRIES"])
    jitter = number("MLFLOW_HTTP_REQUEST_BACKOFF_JITTER", "1")
    backoff = sum(bounds["MLFLOW_HTTP_REQUEST_BACKOFF_FACTOR"] * 2**i + jitter
                  for i in range(retries))
    return bounds["MLFLOW_HTTP_REQUEST_TIMEOUT"] * (retries + 1) + backoff + 5.0


def _bound_whole_requests() -> None:
    """Give every HTTP call of this process's main thread (MLflow's, through requests) a
    deadline for the whole call, :func:`request_seconds`: MLflow's timeout bounds each read
    only, so a server that sent its answer a byte every 4 s held a stage past 130 s. Once per
    process; requests has no setting for it, so its ``Session.request`` is wrapped."""
    import requests

    unbounded = requests.Session.request
    if getattr(unbounded, "whole_request_deadline", False):
        return

    @functools.wraps(unbounded)
    def request(self: requests.Session, *args: Any, **kwargs: Any) -> requests.Response:
        seconds = request_seconds()
        with deadline(seconds, lambda: requests.exceptions.ReadTimeout(
                f"no whole answer within {seconds:g} s")):
            return unbounded(self, *args, **kwargs)

    request.whole_request_deadline = True  # type: ignore[attr-defined]
    requests.Session.request = request  # type: ignore[method-assign]


@contextlib.contextmanager
def _locked(path: Path) -> Iterator[None]:
    """Hold an exclusive flock on ``path`` (created, never removed), waiting up to
    LOCK_SECONDS for another holder."""
    with open(path, "a") as f:
        deadline = time.monotonic() + LOCK_SECONDS
        while True:
            try:
                fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except BlockingIOError:
                if time.monotonic() > deadline:
                    raise ConfigError(f"{path}: held by another process for over "
                                      f"{LOCK_SECONDS:g} s") from None
                time.sleep(0.05)
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


def experiment_id(name: str) -> str:
    """Point MLflow at the tracking URI and return the id of experiment ``name`` (created once,
    tagged as model development)."""
    import mlflow

    uri = tracking_uri()
    _open_store(uri)
    mlflow.set_tracking_uri(uri)
    exp = mlflow.get_experiment_by_name(name)
    if exp is None:
        location = None
        if _is_local_store(uri):
            location = (artifact_root(uri) / name).resolve().as_uri()
        try:
            return mlflow.create_experiment(name, artifact_location=location,
                                            tags=dict([EXPERIMENT_KIND]))
        except Exception:  # created meanwhile by a parallel job
            exp = mlflow.get_experiment_by_name(name)
            if exp is None:
                raise
    key, kind = EXPERIMENT_KIND
    if exp.tags.get(key) != kind:  # an experiment of an earlier version of this project
        mlflow.MlflowClient().set_experiment_tag(exp.experiment_id, key, kind)
    return exp.experiment_id


def artifact_root(uri: str) -> Path:
    """The folder of the artifacts of the local store at ``uri``: ``STACKGUIDE_ARTIFACT_ROOT``
    if set, else ``mlartifacts/`` beside the store (beside a SQLite database file, beside a
    file store's folder; in the working folder for an in-memory database)."""
    from mlflow.utils.file_utils import local_file_uri_to_path

    root = os.environ.get("STACKGUIDE_ARTIFACT_ROOT")
    if root:
        return Path(root)
    if uri.startswith("sqlite:"):
        db = _sqlite_path(uri)
        beside = Path() if db is None else db.parent
    else:
        beside = Path(local_file_uri_to_path(uri)).parent
    return beside.resolve() / "mlartifacts"


def git_sha() -> str:
    """The project checkout's HEAD commit, with ``-dirty`` when its work tree has changes;
    'unknown' outside git."""
    def git(*args: str) -> str:
        return subprocess.run(["git", *args], cwd=CONF_DIR.parent, capture_output=True,
                              text=True, check=True).stdout.strip()

    try:
        sha = git("rev-parse", "HEAD")
        return sha + ("-dirty" if git("status", "--porcelain", "--untracked-files=no") else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def run_tags() -> dict[str, str]:
    """The commit tags of every run: ``git_sha`` (``-dirty`` when the checkout has changes)
    and MLflow's own ``mlflow.source.git.commit`` (the bare commit, as MLflow records it)."""
    sha = git_sha()
    tags = {"git_sha": sha}
    if sha != "unknown":
        tags[GIT_COMMIT_TAG] = sha.removesuffix("-dirty")
    return tags


def kill_stale_runs(exp_id: str, cell: str) -> int:
    """Mark RUNNING runs of ``cell`` (left by killed processes) as KILLED; returns how many.

    The cell (an output path: any characters) is matched here, not in the filter string, which
    has no escape for a quote: ``out=/tmp/it's`` broke the search.
    """
    import mlflow

    client = mlflow.MlflowClient()
    running = client.search_runs([exp_id], filter_string="attributes.status = 'RUNNING'",
                                 max_results=50000)
    stale = [run for run in running if run.data.tags.get(CELL_TAG) == cell]
    for run in stale:
        client.set_terminated(run.info.run_id, status="KILLED")
        log.warning("marked stale run %s of %s as KILLED", run.info.run_id, cell)
    return len(stale)


@contextlib.contextmanager
def tracked_run(experiment: str, cell: str, run_name: str | None = None,
                tags: Mapping[str, Any] | None = None, params: Mapping[str, Any] | None = None,
                parent_run_id: str | None = None) -> Iterator[Any]:
    """Start an MLflow run that ends FINISHED, FAILED (exception) or KILLED (signal, Ctrl-C)."""
    import mlflow

    try:
        exp_id = experiment_id(experiment)
        kill_stale_runs(exp_id, cell)
        all_tags = {CELL_TAG: cell, **run_tags(),
                    **{k: str(v) for k, v in (tags or {}).items()}}
        run = mlflow.start_run(experiment_id=exp_id, run_name=run_name, tags=all_tags,
                               parent_run_id=parent_run_id)
    except Exception as err:
        failure = _tracking_failure(err, "before the run started", "nothing was written")
        if failure is None:
            raise
        raise failure from None
    try:
        if params:
            mlflow.log_params({k: _param(v) for k, v in params.items()})
        yield run
    except (KeyboardInterrupt, Terminated):
        _end_run("KILLED")
        raise
    except BaseException as err:
        _end_run("FAILED")
        failure = _tracking_failure(err, "during the run", "outputs already written stay, the "
                                    "run is not complete in MLflow")
        if failure is None:
            raise
        raise failure from None
    else:
        try:
            mlflow.end_run(status="FINISHED")
        except Exception as err:
            failure = _tracking_failure(err, "as the run ended", "the outputs are written, the "
                                        "run stays RUNNING in MLflow until the next run of "
                                        "this cell marks it KILLED")
            if failure is None:
                raise
            raise failure from None


class MetricBatch:
    """Per-step metrics of one run, buffered and written with ``log_batch`` (a
    :class:`~stackguide.models.base.MetricLogger`): ``batch(metrics, step)``, then ``flush()``."""

    LIMIT = 1000  # MLflow's maximum metrics per log_batch call

    def __init__(self, run_id: str) -> None:
        self.run_id = run_id
        self.buffer: list = []

    def __call__(self, metrics: Mapping[str, float], step: int) -> None:
        from mlflow.entities import Metric

        now = int(time.time() * 1000)
        self.buffer += [Metric(k, float(v), now, int(step)) for k, v in metrics.items()]
        if len(self.buffer) >= self.LIMIT:
            self.flush()

    def flush(self) -> None:
        import mlflow

        client = mlflow.MlflowClient()
        for i in range(0, len(self.buffer), self.LIMIT):
            client.log_batch(self.run_id, metrics=self.buffer[i:i + self.LIMIT])
        self.buffer = []


def _tracking_failure(err: BaseException, when: str, consequence: str) -> StageError | None:
    """The one line of a stage whose tracking server stopped answering, or whose SQLite store
    refused it, ``when`` (``err`` is one of those), with what stays; None for any other
    error."""
    where = f"MLFLOW_TRACKING_URI={tracking_uri()!r}"
    if server_lost(err):
        return StageError(f"{where}: the tracking server stopped answering {when} "
                          f"({first_line(err)}); {consequence}")
    refused = store_refused(err)
    if refused is not None:
        return StageError(f"{where}: the tracking store refused a write {when} "
                          f"({first_line(refused)}); {consequence}")
    return None


def store_refused(err: BaseException) -> sqlite3.Error | None:
    """The SQLite error behind ``err`` when it is the local store refusing a write or a read (a
    full disk, a file size limit, a read-only file or folder, a lock held too long): a
    ``sqlite3.Error`` anywhere in its chain of causes, which MLflow and SQLAlchemy wrap in
    their own exceptions. None otherwise."""
    return next((node for node in causes(err) if isinstance(node, sqlite3.Error)), None)


def server_lost(err: BaseException) -> bool:
    """Whether ``err`` is MLflow failing to reach its tracking server (connection refused or
    reset, timeouts after the retries of HTTP_BOUNDS), not a misuse of its API."""
    import requests
    from mlflow.exceptions import MlflowException

    if isinstance(err, requests.exceptions.RequestException):
        return True
    return isinstance(err, MlflowException) and str(err).startswith("API request to ")


def _end_run(status: str) -> None:
    """End the active run with ``status``; a server that cannot record it is logged, as the
    error being raised already says what went wrong."""
    import mlflow

    try:
        mlflow.end_run(status=status)
    except Exception as err:
        if not server_lost(err) and store_refused(err) is None:
            raise
        log.warning("could not mark the run %s: %s", status, first_line(err))


def _param(value: Any) -> str:
    text = str(value)
    return text if len(text) <= 6000 else text[:5997] + "..."


def flatten(d: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested mapping -> {'a.b.c': value}; lists kept as values, and the frozen specs' tuples
    logged as the lists they are in the YAML (``[1.0, 2.0]``, at any depth)."""
    out: dict[str, Any] = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping):
            out.update(flatten(v, key + "."))
        else:
            out[key] = _as_lists(v)
    return out


def _as_lists(value: Any) -> Any:
    if isinstance(value, list | tuple):
        return [_as_lists(v) for v in value]
    if isinstance(value, Mapping):
        return {k: _as_lists(v) for k, v in value.items()}
    return value
