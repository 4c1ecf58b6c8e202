"""Shared fixtures: every test gets its own MLflow store under tmp_path; one small data set
(``interactions``, and the file ``interactions_file``) is generated once per session."""

import os
import shutil
from pathlib import Path

# One torch/OpenMP thread in-process: on this 2-core machine shared with other work, two
# spinning threads made a small L-BFGS fit 13x slower (9.5 s against 0.7 s). Set before any
# test module imports torch; the train stage's subprocesses set their own (train.threads).
os.environ.setdefault("OMP_NUM_THREADS", "1")
# casadi's jit at gcc's -O0: the same solves bit for bit as the shipped -O2 (test_jit_cache), and
# the model-based problem compiles in 3 s instead of 22 (each stage of the e2e pipeline too)
os.environ.setdefault("STACKGUIDE_JIT_OPT", "0")

import numpy as np
import pytest
from planning_helpers import small_data

from stackguide.data import trajectories as datamod
from stackguide.data.trajectories import Interactions
from stackguide.sim.world import World, heading_state


@pytest.fixture(scope="session")
def mlflow_template(tmp_path_factory) -> Path:
    """An empty MLflow SQLite store with its tables, made once per session (per xdist worker).
    Creating a store runs every one of MLflow's schema migrations, 2.5 s of a process's 3.6 s
    with mlflow's import on this machine idle; each test starts from a copy instead. A fresh
    store is still made by the e2e test's clone and by the test of two stages creating one at
    once."""
    import mlflow

    path = tmp_path_factory.mktemp("mlflow-template") / "mlflow.db"
    mlflow.MlflowClient(f"sqlite:///{path}").search_experiments()
    return path


@pytest.fixture(scope="session")
def jit_cache_dir(tmp_path_factory) -> Path:
    """One casadi jit cache per session, shared by the xdist workers (the folder above each
    worker's own), never ~/.cache: a jitted problem is compiled once for every test that plans
    with it, as the pipeline's stages share one cache (two processes compiling one key at once
    each leave a whole entry: control.jit_cache). The cache's own tests (test_jit_cache) and
    the e2e test's pipeline start from empty ones."""
    base = tmp_path_factory.getbasetemp()
    folder = (base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base) / "jit-cache"
    folder.mkdir(exist_ok=True)
    return folder


@pytest.fixture(autouse=True)
def mlflow_db(tmp_path, tmp_path_factory, monkeypatch, mlflow_template, jit_cache_dir) -> Path:
    """The test's own MLflow store, never the project's: a copy of the empty template, in a
    folder of its own (tests compare what a stage left in tmp_path); artifacts under
    tmp_path/mlartifacts, the session's jit cache. Returns the store's file."""
    import mlflow

    db = tmp_path_factory.mktemp("mlflow") / "mlflow.db"
    shutil.copyfile(mlflow_template, db)
    uri = f"sqlite:///{db}"
    monkeypatch.setenv("MLFLOW_TRACKING_URI", uri)
    monkeypatch.setenv("STACKGUIDE_ARTIFACT_ROOT", str(tmp_path / "mlartifacts"))
    monkeypatch.setenv("TMPDIR", str(tmp_path))
    monkeypatch.setenv("STACKGUIDE_JIT_CACHE", str(jit_cache_dir))
    # mlflow.set_tracking_uri (called by in-process helpers) outlives the environment
    # variable: without this, a later test's fluent calls would read an earlier test's store
    mlflow.set_tracking_uri(uri)
    yield db
    os.environ.pop("MLFLOW_RUN_ID", None)


@pytest.fixture()
def store_untouched(mlflow_db, mlflow_template):
    """A check: True while the test's store is still the empty template, byte for byte:
    nothing was tracked in it."""
    return lambda: mlflow_db.read_bytes() == mlflow_template.read_bytes()


@pytest.fixture(scope="session")
def interactions() -> Interactions:
    """The shared data set (planning_helpers.SMALL: 400 trajectories of 30 steps, seed 0)."""
    return small_data()


@pytest.fixture(scope="session")
def interactions_file(tmp_path_factory, interactions):
    """``interactions`` saved as the data stage saves it. Read-only: a test that changes the
    file works on a copy in its own tmp_path."""
    path = tmp_path_factory.mktemp("data") / "interactions.npz"
    datamod.save(path, interactions)
    path.chmod(0o444)
    return path


@pytest.fixture(scope="session")
def world():
    return World()


def random_states(world: World, n: int, rng: np.random.Generator) -> np.ndarray:
    """n valid follower states (n, 4), uniform position and heading."""
    out = np.empty((0, 2))
    while len(out) < n:
        p = rng.uniform(world.lower, world.upper, (2 * n, 2))
        out = np.concatenate([out, p[world.is_valid(p)]])
    p = out[:n]
    return heading_state(p[:, 0], p[:, 1], rng.uniform(-np.pi, np.pi, n))


# Modules without slow tests that still take 15-50 s on one worker (`--durations=0` of make
# test-fast, 2026-12-25): started first among their kind, so no worker starts one last while
# the other runs dry (the property test last made test-fast's tail 17 s long); longest first.
LONG_FAST_MODULES = ("test_overrides_property", "test_follower", "test_report_lead",
                     "test_conformal")


@pytest.hookimpl(trylast=True)  # after `-m` has deselected: rank what will run
def pytest_collection_modifyitems(config, items):
    """Longest first, for the two xdist workers (``--dist loadfile``: a module runs whole on
    one worker, in this order): the end-to-end module, then the modules with slow stage runs
    among the selected tests, then ``LONG_FAST_MODULES`` in their order, then the rest, each
    group in its collected order."""

    by_module: dict = {}
    for item in items:
        by_module.setdefault(item.module, []).append(item)

    def rank(item) -> tuple[int, int]:
        name = item.module.__name__
        if name == "test_e2e":
            return 0, 0
        if any(i.get_closest_marker("slow") for i in by_module[item.module]):
            return 1, 0
        if name in LONG_FAST_MODULES:
            return 2, LONG_FAST_MODULES.index(name)
        return 3, 0

    items.sort(key=rank)
