"""The data stage: determinism, schema, the loader's checks, and bad input."""

import json
import sys
from pathlib import Path

import forkserver
import numpy as np
import pytest
from planning_helpers import SMALL, generate

from stackguide.base.io import save_npz
from stackguide.data import trajectories as datamod
from stackguide.data.config import DataConfig, LeaderDataConfig
from stackguide.sim.follower import FollowerCost, best_response

ROOT = Path(__file__).resolve().parents[1]


def test_trajectories_are_exact_interactions(interactions, world):
    d = interactions
    n, s = SMALL["n"], SMALL["length"]
    assert d.xf.shape == (n, s + 1, 4) and d.uf.shape == (n, s, 2)
    assert d.xl.shape == (n, s + 1, 4) and d.ul.shape == (n, s, 2)
    assert world.is_valid(d.xf[..., :2]).all() and world.is_valid(d.xl[..., :2]).all()
    # every follower control is his best response to the leader's NEXT state
    u, ok = best_response(d.xf[:, :-1].reshape(-1, 4), d.xl[:, 1:].reshape(-1, 4))
    assert ok.all()
    np.testing.assert_allclose(u, d.uf.reshape(-1, 2), atol=1e-12)
    # follower starts in the 4 x 4 square around the leader's start
    assert np.abs(d.xf[:, 0, :2] - d.xl[:, 0, :2]).max() <= 2.0
    # the leader's controls are admissible and both modes occur
    assert (d.ul[..., 0] >= 0).all() and (d.ul[..., 0] <= 2).all()
    assert (np.abs(d.ul[..., 1]) <= 2).all()
    assert d.meta["dropped"] == {"follower_infeasible": 0, "invalid_state": 0}


def test_same_seed_same_bytes_other_seed_other_data(interactions_file, interactions, tmp_path):
    path, d = interactions_file, interactions
    datamod.save(tmp_path / "again.npz", generate(**SMALL))
    assert (tmp_path / "again.npz").read_bytes() == path.read_bytes()
    other = generate(**{**SMALL, "seed": SMALL["seed"] + 1})
    assert not np.allclose(other.xf, d.xf)


def test_goal_fraction_selects_the_leader_mode(world):
    leader = LeaderDataConfig().generator(world)
    goal = datamod.generate(world, FollowerCost(), 200, 30, 1, leader, 1.0, 2.0, progress=False)
    rand = datamod.generate(world, FollowerCost(), 200, 30, 1, leader, 0.0, 2.0, progress=False)
    d_goal = world.distance_to_target(goal.xl[:, -1, :2])
    d_rand = world.distance_to_target(rand.xl[:, -1, :2])
    assert np.median(d_goal) < 1.0 < np.median(d_rand)


def corrupt(path: Path, out: Path, **changes):
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files}
    for k, f in changes.items():
        arrays[k] = f(arrays[k])
    save_npz(out, arrays)
    return out


def _nan_at(a):
    a = a.copy()
    a[3, 2, 1] = np.nan
    return a


def _kick(a):
    a = a.copy()
    a[7, 4, 0] += 1e-6
    return a


def _meta_version(v):
    return lambda m: np.array(json.dumps({**json.loads(str(m)), "schema_version": v}))


@pytest.mark.parametrize("name, change, message", [
    ("shape", {"uf": lambda a: a[:, :-1]}, r"array uf has shape .* expected"),
    ("nan", {"xf": _nan_at}, r"array xf holds non-finite values \(first at \[3, 2, 1\]\)"),
    ("dynamics", {"xf": _kick}, r"transition 3 of trajectory 7 breaks the unicycle dynamics"),
    ("leader dynamics", {"ul": lambda a: a * 1.01}, r"breaks the unicycle dynamics"),
    ("schema", {"meta": _meta_version(99)}, r"schema_version 99, expected 1"),
    ("dtype", {"xl": lambda a: a.astype(np.float32)}, r"array xl has dtype float32"),
])
def test_loader_rejects_corrupted_files(interactions_file, tmp_path, name, change, message):
    bad = corrupt(interactions_file, tmp_path / "bad.npz", **change)
    with pytest.raises(datamod.DataFileError, match=message) as err:
        datamod.load(bad)
    assert str(bad) in str(err.value)


def test_loader_rejects_truncated_and_missing_files(interactions_file, tmp_path):
    truncated = tmp_path / "truncated.npz"
    truncated.write_bytes(interactions_file.read_bytes()[: 50_000])
    with pytest.raises(datamod.DataFileError, match=r"not a readable \.npz data file"):
        datamod.load(truncated)
    with pytest.raises(datamod.DataFileError, match="no such data file"):
        datamod.load(tmp_path / "absent.npz")
    with np.load(interactions_file) as z:
        arrays = {k: z[k] for k in z.files if k != "ul"}
    save_npz(tmp_path / "missing.npz", arrays)
    with pytest.raises(datamod.DataFileError, match=r"missing arrays \['ul'\]"):
        datamod.load(tmp_path / "missing.npz")


def test_data_config_defaults_are_the_paper_scale():
    cfg = DataConfig()
    assert (cfg.n, cfg.length) == (10000, 30)


def run_generate(*overrides, cwd=ROOT):
    return forkserver.run([sys.executable, str(ROOT / "stages" / "generate.py"), *overrides],
                          capture_output=True, text=True, cwd=cwd)


@pytest.mark.parametrize("override, message", [
    ("data.n=0", "data.n=0: expected a positive number of trajectories"),
    ("data.n=-5", "data.n=-5: expected a positive number of trajectories"),
    ("data.length=0", "data.length=0: expected a positive trajectory length"),
    ("data.n=abc", "data.n: Value 'abc' of type 'str' could not be converted to Integer"),
    ("world.target=[2.5,2.8]", "world.target=[2.5, 2.8]: expected a collision-free position"),
    ("data.bogus=1", "unknown config key 'data.bogus'"),
])
def test_generate_rejects_bad_input_without_touching_outputs(tmp_path, override, message):
    out = tmp_path / "existing.npz"
    out.write_bytes(b"a good file from an earlier run")
    res = run_generate(override, f"data.out={out}", "data.n=50" if "data.n" not in override
                       else "data.length=3", cwd=tmp_path)
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1, res.stderr
    assert lines[0].startswith("error: generate: ") and message in lines[0], lines[0]
    assert out.read_bytes() == b"a good file from an earlier run"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["existing.npz"]


@pytest.mark.slow
def test_generate_stage_writes_a_loadable_file_and_tracks_it(tmp_path):
    out = tmp_path / "d.npz"
    res = run_generate("data.n=40", "data.length=5", f"data.out={out}", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    d = datamod.load(out)
    assert d.n == 40 and d.length == 5 and "out" not in d.meta["config"]["data"]
    import mlflow

    runs = mlflow.search_runs(experiment_names=["generate"])
    assert len(runs) == 1 and runs.loc[0, "status"] == "FINISHED"
    from stackguide.base.io import md5

    assert runs.loc[0, "tags.output_md5"] == md5(out)
    assert runs.loc[0, "metrics.trajectories"] == 40
    # the data file only (the tracking store is elsewhere; artifacts: only if logged)
    assert {p.name for p in tmp_path.iterdir()} - {"mlartifacts"} == {"d.npz"}
