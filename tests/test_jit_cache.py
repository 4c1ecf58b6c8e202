"""The jit cache: a cached solver solves exactly as a freshly compiled one, a second build loads
it without a compiler, the key follows the problem, and broken or concurrent entries never
break a build."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import random_states
from planning_helpers import dmd_model

import stackguide
from stackguide.base.errors import ConfigError
from stackguide.control import jit_cache
from stackguide.control.guidance import TrueFollower, guide
from stackguide.control.ocp import solver_options
from stackguide.control.planners import (
    BarrierSpec,
    LeaderSpec,
    LearnedPlanner,
    ModelBasedPlanner,
    SolverSpec,
)
from stackguide.sim.follower import FollowerCost
from stackguide.sim.world import World, heading_state

W = World()
JIT = SolverSpec("sqp_qpoases", jit=True)  # the learned planners' shipped solver
START = heading_state(2.0, 5.0, 0.0), heading_state(1.5, 5.5, 0.0)
TESTS = Path(__file__).parent

# builds the DMD planner with jit in a fresh process; prints whether it hit and its first plan
SCRIPT = f"""
import json, sys
sys.path.insert(0, {str(TESTS)!r})
from conftest import random_states
from planning_helpers import dmd_model
from stackguide.control.planners import LeaderSpec, LearnedPlanner, SolverSpec
from stackguide.sim.world import World, heading_state
planner = LearnedPlanner(dmd_model(), World(), LeaderSpec(), SolverSpec("sqp_qpoases", jit=True))
plan = planner.plan(heading_state(2.0, 5.0, 0.0), heading_state(1.5, 5.5, 0.0))
print(json.dumps({{"hit": planner.solver.cache_hit, "ul": plan.ul.tolist()}}))
"""


@pytest.fixture(autouse=True)
def empty_cache(monkeypatch, tmp_path):
    """Each test here starts from an empty cache of its own, not the session's."""
    monkeypatch.setenv(jit_cache.CACHE_ENV, str(tmp_path / "jit-cache"))


def learned(solver=JIT, leader=None):
    return LearnedPlanner(dmd_model(), W, leader or LeaderSpec(), solver)


def uncached(monkeypatch, make):
    """A planner built by ``make`` with today's jit: compiled in a scratch folder, no cache."""
    with monkeypatch.context() as m:
        m.setattr(jit_cache, "cache_dir", lambda: None)
        return make()


def assert_same_solves(a, b):
    """Bit-identical closed loops and cold solves of two planners, both new: a solver's answer
    depends on its past calls (qpOASES hot-starts from the last QP), so only equal histories
    compare."""
    runs = [guide(p, W, *START, TrueFollower(FollowerCost(), W), max_steps=12) for p in (a, b)]
    for field in ("xl", "xf", "ul", "iterations"):
        np.testing.assert_array_equal(getattr(runs[0], field), getattr(runs[1], field))
    rng = np.random.default_rng(0)
    for xl, xf in zip(random_states(W, 5, rng), random_states(W, 5, rng), strict=True):
        p = a.parameters(xl, xf, a.leader.q_target(xl, xf))
        x0 = a.initial_guess(xl, xf)
        warm = (x0, np.zeros_like(x0), np.zeros(len(a.nlp.lbg)))
        ra, rb = a.solver(p, *warm), b.solver(p, *warm)
        for field in ("x", "lam_x", "lam_g"):
            np.testing.assert_array_equal(getattr(ra, field), getattr(rb, field))


def build_in_subprocess(env: dict | None = None) -> subprocess.Popen:
    """Run ``SCRIPT`` with this checkout's code and the environment updated by ``env``."""
    src = str(Path(stackguide.__file__).parents[1])
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([src, os.environ.get("PYTHONPATH", "")]),
           **(env or {})}
    return subprocess.Popen([sys.executable, "-c", SCRIPT], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def finished(proc: subprocess.Popen) -> tuple[int, str, str]:
    out, err = proc.communicate(timeout=300)
    return proc.returncode, out, err


def entry(cache: Path) -> dict[str, Path]:
    """The cache's one entry: its manifest, solver and library files by role."""
    (manifest,) = cache.glob("*.json")
    record = json.loads(manifest.read_text())
    return {"manifest": manifest} | {role: cache / record[role]["file"]
                                     for role in ("solver", "library")}


def test_cached_solver_solves_as_a_fresh_jit_build(monkeypatch):
    fresh, cold = uncached(monkeypatch, learned), learned()
    assert not fresh.solver.cache_hit and not cold.solver.cache_hit
    assert_same_solves(fresh, learned())
    assert_same_solves(cold, learned())


@pytest.mark.slow
def test_cached_baseline_solves_as_a_fresh_jit_build():
    # the model-based planner's shipped solver (conf/planner/model_based.yaml): 22 s of gcc at
    # -O2, 3 s at the tests' -O0
    def make():
        return ModelBasedPlanner(W, LeaderSpec(), SolverSpec("fatrop", jit=True),
                                 FollowerCost(), BarrierSpec())

    # the cold build is a fresh compile (stored as it is built); one gcc run, not two
    cold, warm = make(), make()
    assert not cold.solver.cache_hit and warm.solver.cache_hit
    assert warm.solver.build_seconds < 3
    assert_same_solves(cold, warm)


def test_a_second_build_loads_without_a_compiler(tmp_path):
    no_compiler = {"PATH": str(tmp_path / "empty")}  # no gcc, no cc: compiling must fail
    code, _, _ = finished(build_in_subprocess(no_compiler))
    assert code != 0, "a build without a compiler should fail on a cold cache"
    code, cold, err = finished(build_in_subprocess())
    assert code == 0, err
    code, warm, err = finished(build_in_subprocess(no_compiler))
    assert code == 0, err
    cold, warm = json.loads(cold), json.loads(warm)
    assert not cold["hit"] and warm["hit"]
    assert cold["ul"] == warm["ul"]


def test_concurrent_cold_builds_leave_one_loadable_entry(tmp_path):
    results = [finished(p) for p in [build_in_subprocess(), build_in_subprocess()]]
    assert all(code == 0 for code, _, _ in results), [err for _, _, err in results]
    cache = jit_cache.cache_dir()
    entry(cache)  # exactly one entry, no partial file left
    assert not list(cache.glob("*.tmp"))
    assert learned().solver.cache_hit


def overwrite(path: Path) -> None:
    """Overwrite 4 kB in the middle of a file with other bytes, its size kept."""
    data = bytearray(path.read_bytes())
    middle = len(data) // 2
    data[middle:middle + 4096] = bytes(b ^ 0xA5 for b in data[middle:middle + 4096])
    path.write_bytes(bytes(data))


DAMAGE = {
    # a library cut short or overwritten crashes the process that loads it (bus error, rc 135;
    # segfault, rc 139), so the damaged entry is loaded in a process of its own
    "truncate_library": lambda e: e["library"].write_bytes(e["library"].read_bytes()[:90_000]),
    "overwrite_library": lambda e: overwrite(e["library"]),
    "remove_library": lambda e: e["library"].unlink(),
    "unreadable_manifest": lambda e: e["manifest"].write_text('{"format": "2", "solver": '),
}


@pytest.mark.parametrize("damage", [  # two compiles each: all but the first in make test only
    d if d == "truncate_library" else pytest.param(d, marks=pytest.mark.slow)
    for d in sorted(DAMAGE)])
def test_a_damaged_entry_is_compiled_again_not_loaded(damage):
    expected = learned().plan(*START).ul.tolist()  # before the damage: it maps the library
    DAMAGE[damage](entry(jit_cache.cache_dir()))
    code, out, err = finished(build_in_subprocess())
    assert code == 0, (code, err)
    assert "does not load" in err and "compiling again" in err, err
    rebuilt = json.loads(out)
    assert not rebuilt["hit"]
    assert rebuilt["ul"] == expected
    assert learned().solver.cache_hit  # the entry compiled again is whole


def test_unwritable_cache_compiles_without_it(monkeypatch, tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    monkeypatch.setenv(jit_cache.CACHE_ENV, str(blocker / "cache"))  # under a file
    planner = learned()
    assert not planner.solver.cache_hit and planner.plan(*START).success


def test_the_key_follows_the_problem():
    def key(planner, spec=JIT, name="planner"):
        plugin, opts = solver_options(spec, planner.nlp)
        problem = {"x": planner.nlp.x, "p": planner.nlp.p, "f": planner.nlp.f,
                   "g": planner.nlp.g}
        return jit_cache.problem_key(name, plugin, problem, opts)

    nojit = SolverSpec("sqp_qpoases", jit=False)
    base = key(learned(nojit))
    assert key(learned(nojit)) == base  # the same problem built again
    assert key(learned(nojit), SolverSpec("sqp_qpoases", jit=True, tol=1e-7)) != base
    assert key(learned(nojit), SolverSpec("sqp_qpoases_gn", jit=True)) != base  # hess_lag
    assert key(learned(nojit), name="other") != base
    assert key(learned(nojit, LeaderSpec(horizon=6))) != base
    assert key(learned(nojit, LeaderSpec(q_follower=(3.0, 3.0)))) != base  # a constant
    assert key(learned(nojit, LeaderSpec(safety_margin=2e-3))) == base  # bounds: call arguments


def test_the_optimisation_level_is_in_the_key_and_changes_no_bit(monkeypatch):
    """gcc compiles without fast-math at every level, so each level's solver takes the same
    iterates; each level is an entry of its own; any other value names the variable."""
    planners = {}
    for level in ("0", "2"):
        monkeypatch.setenv(jit_cache.OPT_ENV, level)
        planners[level] = learned()
        assert not planners[level].solver.cache_hit  # not the other level's entry
    assert_same_solves(planners["0"], planners["2"])
    for bad in ("fast", "-O2", "4", ""):
        monkeypatch.setenv(jit_cache.OPT_ENV, bad)
        with pytest.raises(ConfigError, match=rf"^STACKGUIDE_JIT_OPT='{bad}': expected gcc's "):
            learned()


def test_the_cache_folder(monkeypatch, tmp_path):
    monkeypatch.setenv(jit_cache.CACHE_ENV, "rel/cache")
    monkeypatch.chdir(tmp_path)
    assert jit_cache.cache_dir() == tmp_path / "rel" / "cache"  # absolute
    monkeypatch.delenv(jit_cache.CACHE_ENV)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert jit_cache.cache_dir() == tmp_path / "xdg" / "stackguide" / "casadi-jit"
    monkeypatch.delenv("XDG_CACHE_HOME")
    assert jit_cache.cache_dir() == Path.home() / ".cache" / "stackguide" / "casadi-jit"
