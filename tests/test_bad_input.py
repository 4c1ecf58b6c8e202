"""Bad input of every kind: configs and command-line overrides, data files, model files.

Each case checks the exact one-line message, which names the key or the file. Most run
in-process (the pre-flight check a stage runs before Hydra, or the loaders); the stage-level
cases at the end run the real commands and check the exit status, that stderr is that one
line, and that an existing good output and the tracking store were left alone.
tests/test_data.py, test_train_stage.py, test_guide_stage.py, test_models_dmd.py and
test_faults.py hold the earlier cases; docs/reliability.md lists them all.
"""

import json
import os
import pickle
import re
from pathlib import Path

import forkserver
import numpy as np
import pytest
from planning_helpers import FIT_DATA, dmd_model

from stackguide import models
from stackguide.analysis.prediction import EvaluateConfig
from stackguide.base.errors import ConfigError
from stackguide.base.io import atomic_dir, save_npz
from stackguide.control.config import GuideConfig
from stackguide.data import trajectories as datamod
from stackguide.data.config import GenerateConfig
from stackguide.models.base import ModelFileError
from stackguide.pipeline import cli, training
from stackguide.sim.world import World
from stages import stage_argv

ROOT = Path(__file__).resolve().parents[1]
SCHEMAS = {"generate": GenerateConfig, "evaluate": EvaluateConfig, "guide": GuideConfig,
           "train": training.TrainConfig}


@pytest.fixture(scope="module", autouse=True)
def schemas():
    """What importing stages/<name>.py does: the primary configs' schemas in the store."""
    training.register_configs()
    for name, schema in SCHEMAS.items():
        cli.register_schema(name, schema)


# ---------------------------------------------------------------- configs and overrides
CONFIG_CASES = [
    ("generate", ["world.dt=-0.1"], "world.dt=-0.1: expected a positive number"),
    ("generate", ["world.obstacles.0.norm=l3"],
     "world.obstacles[0].norm='l3': expected one of l1, l2, linf"),
    ("generate", ["world.obstacles.0.radius=0"],
     "world.obstacles[0].radius=0.0: expected a positive number"),
    ("generate", ["data.leader.goal_fraction=1.5"],
     "data.leader.goal_fraction=1.5: expected a fraction in [0, 1]"),
    ("generate", ["follower.q_align=nan"], "follower.q_align=nan: expected a finite number"),
    ("generate", ["data.seed=-1"], "data.seed=-1: expected a seed >= 0"),
    ("generate", ["data.length=3.5"],
     "data.length: Value '3.5' of type 'float' could not be converted to Integer"),
    ("generate", ["+data.nn=5"], "unknown config key 'data.nn'"),
    ("generate", ["+world.obstacles.0.spin=2"], "unknown config key 'world.obstacles[0].spin'"),
    ("generate", ["data.n=[1,2"],
     "cannot parse overrides ['data.n=[1,2']: no viable alternative at input '[1,2'"),
    ("generate", ["world=mars"], "In 'generate': Could not find 'world/mars'"),
    ("evaluate", ["horizon=0"], "horizon=0: expected at least 1 step"),
    ("evaluate", ["paper_horizon=40"], "paper_horizon=40: expected 1..horizon=30"),
    ("guide", ["planner=magic"], "In 'guide': Could not find 'planner/magic'"),
    ("guide", ["start=Z"], "In 'guide': Could not find 'start/Z'"),
    ("guide", ["planner=model_based", "guidance.reach_radius=-1"],
     "guidance.reach_radius=-1.0: expected a positive distance"),
    ("guide", ["planner=model_based", "start.name=x", "start.leader=[1,8,nan]"],
     "start.leader=[1.0, 8.0, nan]: expected finite numbers"),
    ("guide", ["planner=model_based", "+planner.horizon=5"],
     "unknown config key 'planner.horizon'"),
    # a group's starts (start.followers): each named by its index
    ("guide", ["planner=herding", "leader=lead", "start.name=g", "start.followers=[]"],
     "start.followers=[]: expected at least one follower, [[x, y, theta], ...]"),
    ("guide", ["planner=herding", "leader=lead", "start.name=g",
               "start.followers=[[0.1,8.5,0.1],[1.5,9]]"],
     "start.followers[1]=[1.5, 9]: expected [x, y, theta] as 3 finite numbers"),
    ("guide", ["planner=herding", "leader=lead", "start.name=g", "start.followers=[1,2]"],
     "start.followers[0]=1: expected [x, y, theta] as 3 finite numbers"),
    ("guide", ["planner=herding", "leader=lead", "start.name=g",
               "start.followers=[[0.1,8.5,0.1],[0.2,8.5,0]]"],
     "start.followers[1]=[0.2, 8.5, 0]: expected a position at least world.separation=0.2 m "
     "from start.followers[0]'s (it is 0.1 m)"),
    ("guide", ["planner=herding", "leader=lead", "start.name=g",
               "start.followers=[[0.1,8.5,0.1],[1.05,8.05,0]]"],
     "start.followers[1]=[1.05, 8.05, 0]: expected a position at least world.separation=0.2 m "
     "from start.leader's (it is 0.0707 m)"),
    ("guide", ["planner=herding", "leader=lead", "start.name=g",
               "start.followers=[[0.1,8.5,0.1],[2,7,0]]"],
     "start.followers[1]=[2.0, 7.0]: expected a collision-free position (it lies inside "
     "obstacle 3 with its margin, clearance -1.100)"),
    ("guide", ["planner=koopman", "start.name=g", "start.followers=[[0.1,8.5,0.1],[1.5,9,0]]"],
     "leader.problem='horizon': expected 'lead' (leader=lead) for planner=koopman to guide a "
     "group of 2 followers (start.followers): the paper's horizon problem plans for one "
     "follower"),
    ("guide", ["planner=model_based", "leader=lead", "start.name=g", "group.max_weight=-1",
               "start.followers=[[0.1,8.5,0.1],[1.5,9,0]]"],
     "group.max_weight=-1.0: expected a number in [0, 100]"),
    ("train", ["learner=dmd", "train.n=100", "train.threads=0", "data.path={data}"],
     "train.threads=0: expected at least 1"),
    ("train", ["learner=dmd", "train.n=0", "data.path={data}"],
     "train.n=0: expected 1..400, the trajectories in {data}"),
    ("train", ["learner=edmdc", "train.n=100", "learner.features=magic", "data.path={data}"],
     "learner.features='magic': expected one of rff, rbf"),
    ("train", ["learner=dmd", "data.path={tmp}/notes.txt"],
     "data.path='{tmp}/notes.txt': not a data file (File is not a zip file)"),
    ("train", ["learner=dmd", "train.n=100", "data.path={data}", "out={tmp}/notes.txt/m"],
     "out='{tmp}/notes.txt/m': expected a writable model folder ({tmp}/notes.txt is not a "
     "folder)"),
    ("train", ["learner=dmd", "train.n=100", "data.path={data}", "out=/dev/full"],
     "out='/dev/full': expected a writable model folder (it exists and is not a folder)"),
]


@pytest.mark.parametrize("stage, overrides, message", CONFIG_CASES,
                         ids=[" ".join(c[1]) for c in CONFIG_CASES])
def test_a_bad_config_is_one_line_naming_the_key(tmp_path, interactions_file, stage, overrides,
                                                 message):
    (tmp_path / "notes.txt").write_text("a regular file")
    fill = {"data": interactions_file, "tmp": tmp_path}
    with pytest.raises(ConfigError) as err:
        cli.preflight(stage, SCHEMAS[stage], [o.format(**fill) for o in overrides])
    assert str(err.value) == message.format(**fill)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes.txt"]


def test_the_same_overrides_without_the_fault_pass(interactions_file):
    """The cases above fail for the reason named, not because the base is broken."""
    cli.preflight("generate", GenerateConfig, ["data.n=5"])
    cli.preflight("evaluate", EvaluateConfig, [])
    cli.preflight("guide", GuideConfig, ["planner=model_based"])
    cli.preflight("guide", GuideConfig, ["planner=herding", "leader=lead", "start.name=g",
                                         "start.followers=[[0.1,8.5,0.1],[1.5,9,0]]"])
    for learner in ("dmd", "edmdc"):
        cli.preflight("train", training.TrainConfig, [f"learner={learner}", "train.n=100",
                                                      f"data.path={interactions_file}"])


# ---------------------------------------------------------------- data files
class Trap:
    """Unpickling this creates the file ``marker``: proof that a loader unpickled."""

    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):
        return (open, (self.marker, "w"))


def arrays_of(path):
    with np.load(path, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


def test_a_pickle_in_a_data_file_is_refused_and_never_unpickled(interactions_file, tmp_path):
    marker = tmp_path / "unpickled"
    arrays = arrays_of(interactions_file)
    np.savez(tmp_path / "evil.npz", **{**arrays, "xf": np.array([Trap(marker)], dtype=object)})
    with pytest.raises(datamod.DataFileError) as err:
        datamod.load(tmp_path / "evil.npz")
    assert str(err.value) == (f"{tmp_path / 'evil.npz'}: not a readable .npz data file "
                              "(Object arrays cannot be loaded when allow_pickle=False)")
    assert not marker.exists()
    pickle.loads(pickle.dumps(Trap(marker)))  # the trap works when something does unpickle
    assert marker.exists()


def _with(interactions_file, out, **changes):
    arrays = arrays_of(interactions_file)
    for k, f in changes.items():
        arrays[k] = f(arrays[k])
    save_npz(out, arrays)
    return out


def _inf_at_2_3_0(a):
    a = a.copy()
    a[2, 3, 0] = np.inf
    return a


def _unit_heading_broken(a):
    a = a.copy()
    a[5, 0, 2:] *= 1.01
    return a


DATA_CASES = [
    ("meta not JSON", {"meta": lambda m: np.array("{not json")},
     "{f}: meta is not valid JSON (Expecting property name enclosed in double quotes: "
     "line 1 column 2 (char 1))"),
    ("no schema version", {"meta": lambda m: np.array("[]")},
     "{f}: schema_version None, expected 1"),
    ("heading not a unit vector", {"xf": _unit_heading_broken},
     "{f}: xf[5, 0] heading is not a unit vector"),
    ("one state per trajectory", {k: (lambda a: a[:, :1]) for k in ("xf", "xl")} |
     {k: (lambda a: a[:, :0]) for k in ("uf", "ul")},
     "{f}: array xf has shape (400, 1, 4), expected (N, S+1, 4) with N >= 1 trajectories of "
     "S >= 1 steps"),
    ("no trajectories", {k: (lambda a: a[:0]) for k in ("xf", "uf", "xl", "ul")},
     "{f}: array xf has shape (0, 31, 4), expected (N, S+1, 4) with N >= 1 trajectories of "
     "S >= 1 steps"),
    ("integer controls", {"ul": lambda a: a.astype(np.int64)},
     "{f}: array ul has dtype int64, expected float64"),
    ("lengths that disagree", {"ul": lambda a: a[:, :-1]},
     "{f}: array ul has shape (400, 29, 2), expected (400, 30, 2) to match xf (400, 31, 4)"),
    ("a 2-d array", {"uf": lambda a: a[:, 0]}, "{f}: array uf has shape (400, 2), expected "
     "(N, *, 2)"),
]


@pytest.mark.parametrize("name, changes, message", DATA_CASES, ids=[c[0] for c in DATA_CASES])
def test_a_bad_data_file_is_one_line_naming_the_file(interactions_file, tmp_path, name, changes,
                                                     message):
    bad = _with(interactions_file, tmp_path / "bad.npz", **changes)
    with pytest.raises(datamod.DataFileError) as err:
        datamod.load(bad)
    assert str(err.value) == message.format(f=bad)


def test_data_of_another_world_breaks_its_dynamics(interactions_file):
    datamod.load(interactions_file, World())  # the world it was generated in
    with pytest.raises(datamod.DataFileError) as err:
        datamod.load(interactions_file, World(dt=0.25))
    assert str(err.value).startswith(
        f"{interactions_file}: transition 0 of trajectory 0 breaks the unicycle dynamics "
        "(xf[0, 1] is off by ")


# ---------------------------------------------------------------- model files
@pytest.fixture()
def model_dir(tmp_path):
    folder = tmp_path / "model"
    dmd_model().save(folder, meta={"note": "test"}, **FIT_DATA)
    return folder


def _set_tensor(folder, name, value):
    from safetensors.numpy import load_file, save_file

    tensors = load_file(str(folder / "model.safetensors"))
    if value is None:
        del tensors[name]
    else:
        tensors[name] = value(tensors[name])
    save_file(tensors, str(folder / "model.safetensors"))


MODEL_CASES = [
    ("truncated weights", lambda f: (f / "model.safetensors").write_bytes(
        (f / "model.safetensors").read_bytes()[:40]),
     "{f}/model.safetensors: not a readable safetensors file (Error while deserializing"
     ": invalid header length)"),
    ("empty weights", lambda f: (f / "model.safetensors").write_bytes(b""),
     "{f}/model.safetensors: not a readable safetensors file (Error while deserializing"
     ": header too small)"),
    ("NaN in a tensor", lambda f: _set_tensor(f, "theta", lambda t: t * np.nan),
     "{f}/model.safetensors: tensor theta holds non-finite values"),
    ("a missing tensor", lambda f: _set_tensor(f, "theta", None),
     "{f}/model.safetensors: tensors [], expected ['theta'] for learner dmd"),
    ("model.json not JSON", lambda f: (f / "model.json").write_text("{"),
     "{f}/model.json: not valid JSON (Expecting property name enclosed in double quotes: "
     "line 1 column 2 (char 1))"),
    ("a model of an unknown kind", lambda f: (f / "model.json").write_text(json.dumps(
        {**json.loads((f / "model.json").read_text()), "learner": "gpt"})),
     "{f}/model.json: unknown learner 'gpt', expected one of ['dmd', 'edmdc', 'koopman', "
     "'koopman_paper', 'nn']"),
    ("no weights file", lambda f: (f / "model.safetensors").unlink(),
     "{f}: not a model folder (needs model.json and model.safetensors)"),
    # 5000 levels: past what Python's JSON parser recurses into (RecursionError, a traceback)
    ("model.json nested too deeply", lambda f: (f / "model.json").write_text(
        "[" * 5000 + "]" * 5000), "{f}/model.json: not valid JSON (nested too deeply to parse)"),
]


@pytest.mark.parametrize("name, damage, message", MODEL_CASES, ids=[c[0] for c in MODEL_CASES])
def test_a_bad_model_file_is_one_line_naming_the_file(model_dir, name, damage, message):
    models.load(model_dir)  # good before the damage
    damage(model_dir)
    with pytest.raises(ModelFileError) as err:
        models.load(model_dir)
    assert str(err.value) == message.format(f=model_dir)


@pytest.mark.parametrize("learner, sizes", [
    ("nn", {"hidden": [100_000, 100_000]}),
    ("koopman", {"hidden": [100_000, 100_000]}),
    ("edmdc", {"n_features": 1_000_000_000}),
])
def test_a_config_too_large_for_its_weights_is_refused_before_anything_is_allocated(
        tmp_path, learner, sizes):
    """A config is checked for its values, not its size: model.json asking for 80 GB of
    weights was a MemoryError at load. Its tensors' shapes come from the config alone and are
    checked against the file's before the model is built."""
    folder = tmp_path / learner
    models.create(learner, {}).save(folder, world=World(), data_md5="0" * 32)
    models.load(folder)  # good before the edit
    record = json.loads((folder / "model.json").read_text())
    record["config"] |= sizes
    (folder / "model.json").write_text(json.dumps(record))
    with pytest.raises(ModelFileError) as err:
        models.load(folder)
    assert re.fullmatch(rf"{re.escape(str(folder))}/model\.safetensors: tensor \S+ has shape "
                        r"\(\d+(, \d+)?\), expected \(\d+(, \d+)?\)", str(err.value)), err.value


def test_a_pickle_as_model_weights_is_refused_and_never_unpickled(model_dir, tmp_path):
    marker = tmp_path / "unpickled"
    (model_dir / "model.safetensors").write_bytes(pickle.dumps(Trap(marker)))
    with pytest.raises(ModelFileError, match=r"model\.safetensors: not a readable safetensors"):
        models.load(model_dir)
    assert not marker.exists()


# ---------------------------------------------------------------- through the stages
def stage(name, *overrides, cwd):
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src")}
    return forkserver.run([*stage_argv(name), *overrides],
                          cwd=cwd, capture_output=True, text=True, env=env, timeout=300)


def snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file()}


def assert_one_line(res, stage_name, message):
    assert res.returncode == 2, res.stderr
    assert res.stderr.strip() == f"error: {stage_name}: {message}", res.stderr


def test_guide_on_a_truncated_model_fails_on_one_line_and_keeps_the_old_run(
        tmp_path, model_dir, store_untouched):
    out = tmp_path / "runs" / "dmd" / "B"
    with atomic_dir(out, stage="guide") as tmp:  # an earlier run, as the stage writes it
        (tmp / "summary.json").write_text('{"from": "an earlier good run"}\n')
    before = snapshot(tmp_path / "runs")
    weights = model_dir / "model.safetensors"
    weights.write_bytes(weights.read_bytes()[:40])
    res = stage("guide", "planner=dmd", "start=B", f"model.path={model_dir}", f"out={out}",
                cwd=tmp_path)
    assert_one_line(res, "guide", f"{weights}: not a readable safetensors file (Error while "
                    "deserializing: invalid header length)")
    assert snapshot(tmp_path / "runs") == before
    assert store_untouched()  # stopped before any tracked run


def test_train_on_a_corrupted_data_file_keeps_the_existing_model(tmp_path, interactions_file,
                                                                  model_dir, store_untouched):
    bad = _with(interactions_file, tmp_path / "bad.npz", xf=_inf_at_2_3_0)
    before = snapshot(model_dir)
    res = stage("train", "learner=dmd", "train.n=100", f"data.path={bad}", f"out={model_dir}",
                cwd=tmp_path)
    assert_one_line(res, "train", f"{bad}: array xf holds non-finite values (first at "
                    "[2, 3, 0])")
    assert snapshot(model_dir) == before
    assert store_untouched()


def test_evaluate_with_a_horizon_beyond_the_data_keeps_the_old_metrics(
        tmp_path, interactions_file, store_untouched):
    metrics = tmp_path / "metrics"
    metrics.mkdir()
    (metrics / "prediction.json").write_text('{"from": "an earlier good run"}\n')
    res = stage("evaluate", f"data.path={interactions_file}", "horizon=31", "paper_horizon=10",
                f"out={metrics}", cwd=tmp_path)
    assert_one_line(res, "evaluate", f"horizon=31: expected at most 30, the steps per "
                    f"trajectory in {interactions_file}")
    res = stage("evaluate", f"data.path={interactions_file}", "horizon=10", "single_trajectory=80",
                f"out={metrics}", cwd=tmp_path)
    assert_one_line(res, "evaluate", f"single_trajectory=80: expected an index below 80, the "
                    f"test trajectories of {interactions_file}")
    assert snapshot(metrics) == {"prediction.json": b'{"from": "an earlier good run"}\n'}
    assert store_untouched()


def test_an_appended_unknown_key_stops_generate(tmp_path):
    out = tmp_path / "d.npz"
    out.write_bytes(b"a good file from an earlier run")
    res = stage("generate", "data.n=20", "data.length=2", "+data.nn=5", f"data.out={out}",
                cwd=tmp_path)
    assert_one_line(res, "generate", "unknown config key 'data.nn'")
    assert out.read_bytes() == b"a good file from an earlier run"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d.npz"]
