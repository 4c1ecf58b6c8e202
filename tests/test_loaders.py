"""Loaders that cannot be fooled, inputs read only as bounded regular files, nothing useless
saved, and output sets written all or none (issue 10, items 2, 3, 4 and 7).

Every bad input here is a real one: a FIFO (os.mkfifo), /dev/zero, a folder, NaN or a list in
the metadata, a model folder of another learner or dt, a stray ``s0.bak``, a one-trajectory
data file, a writer that fails after the first file of a set.
"""

import importlib.util
import json
import logging
import os
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from planning_helpers import FIT_DATA, dmd_model

from stackguide import models
from stackguide.analysis import prediction, tables
from stackguide.base.errors import ConfigError, DataFileError, ModelFileError, SplitError
from stackguide.base.io import OutputError, atomic_files, save_npz
from stackguide.control.config import GuideConfig
from stackguide.data import trajectories as datamod
from stackguide.data.config import DataFileConfig, LeaderDataConfig
from stackguide.pipeline import cli, training
from stackguide.sim.follower import FollowerCost
from stackguide.sim.world import World

# A loader that blocks (on a FIFO) fails its test after 20 s instead of hanging it
pytestmark = pytest.mark.timeout(20)

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def data_file(tmp_path_factory):
    """60 trajectories of 10 steps from the real generator."""
    world = World()
    leader = LeaderDataConfig().generator(world)
    d = datamod.generate(world, FollowerCost(), 60, 10, seed=3, leader=leader,
                         goal_fraction=0.5, follower_half_width=2.0, progress=False)
    path = tmp_path_factory.mktemp("data") / "interactions.npz"
    datamod.save(path, d)
    return path


def arrays_of(path):
    with np.load(path, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


def with_meta(data_file, out, change):
    arrays = arrays_of(data_file)
    meta = json.loads(str(arrays["meta"]))
    change(meta)
    arrays["meta"] = np.array(json.dumps(meta))
    save_npz(out, arrays)
    return out


# ---------------------------------------------------------------- regular files, bounded
def special_inputs(tmp_path):
    fifo = tmp_path / "fifo.npz"
    os.mkfifo(fifo)
    folder = tmp_path / "folder.npz"
    folder.mkdir()
    return {"a FIFO": fifo, "a character device": Path("/dev/zero"), "a folder": folder}


def test_a_fifo_a_device_or_a_folder_as_data_is_one_line_at_once(tmp_path):
    for kind, path in special_inputs(tmp_path).items():
        message = f"{path}: {kind}, not a regular file; a data file must be one"
        with pytest.raises(DataFileError) as err:
            datamod.load(path)
        assert str(err.value) == message
        with pytest.raises(ConfigError) as err:  # the train stage's pre-flight
            training.data_shape(str(path))
        assert str(err.value) == f"data.path={str(path)!r}: {kind}, not a regular file; a " \
                                 "data file must be one"
        assert datamod.data_file_problem(path) == f"{kind}, not a regular file; a data file " \
                                                  "must be one"


def test_a_data_file_beyond_the_bound_is_refused_by_its_size(tmp_path, monkeypatch, data_file):
    size = data_file.stat().st_size
    monkeypatch.setattr(datamod, "MAX_FILE_BYTES", size - 1)
    with pytest.raises(DataFileError) as err:
        datamod.load(data_file)
    assert str(err.value) == f"{data_file}: {size} bytes, more than the {size - 1} a data " \
                             "file can hold"


def test_the_bound_holds_the_largest_file_the_schema_allows():
    """160 bytes a transition: the worst case S = 1 (2 states and 1 control per robot)."""
    per_trajectory = 8 * (2 * 4 * 2 + 1 * 2 * 2)  # float64, S = 1
    assert datamod.MAX_FILE_BYTES >= per_trajectory * datamod.MAX_TRANSITIONS


def test_a_fifo_or_a_device_in_a_model_folder_is_one_line_at_once(tmp_path):
    folder = tmp_path / "m"
    dmd_model().save(folder, **FIT_DATA)
    weights = folder / "model.safetensors"
    weights.unlink()
    weights.symlink_to("/dev/zero")
    with pytest.raises(ModelFileError) as err:
        models.load(folder)
    assert str(err.value) == (f"{weights}: a character device, not a regular file; a "
                              "model.safetensors must be one")
    meta = folder / "model.json"
    meta.unlink()
    os.mkfifo(meta)
    with pytest.raises(ModelFileError) as err:
        models.load(folder)
    assert str(err.value) == f"{meta}: a FIFO, not a regular file; a model.json must be one"


# ---------------------------------------------------------------- data file metadata
def _set(path: str, value):
    def change(meta):
        node, *keys = [meta, *path.split(".")]
        for k in keys[:-1]:
            node = node.setdefault(k, {})
        node[keys[-1]] = value
    return change


META_CASES = [
    ("NaN dt", "config.world.dt", float("nan"),
     "meta field config.world.dt=nan: expected a finite number"),
    ("infinite seed", "seed", float("inf"), "meta field seed=inf: expected a finite number"),
    ("a list for the world", "config.world", [0.2],
     "meta field config.world=[0.2]: expected a mapping"),
    ("a list for the config", "config", [1], "meta field config=[1]: expected a mapping "
     "(the generating config)"),
    ("a string for dt", "config.world.dt", "fast",
     "meta field config.world.dt: Value 'fast' of type 'str' could not be converted to Float"),
    ("a negative dt", "config.world.dt", -0.2,
     "meta field config.world.dt=-0.2: expected a positive number"),
    ("a string for the seed", "seed", "3", "meta field seed='3': expected an integer >= 0"),
    ("a count that disagrees", "n", 61, "meta field n=61: expected 60, as in the arrays"),
    ("a list for the drop counts", "dropped", [0],
     "meta field dropped=[0]: expected a mapping of reasons to counts >= 0"),
]


@pytest.mark.parametrize("name, field, value, message", META_CASES,
                         ids=[c[0] for c in META_CASES])
def test_every_meta_field_is_checked_naming_field_and_file(data_file, tmp_path, name, field,
                                                           value, message):
    datamod.load(data_file)  # good before the change
    bad = with_meta(data_file, tmp_path / "bad.npz", _set(field, value))
    with pytest.raises(DataFileError) as err:
        datamod.load(bad)
    assert str(err.value) == f"{bad}: {message}"


def test_the_meta_world_is_the_one_checked(data_file, tmp_path):
    """A sound dt of another world is used, not ignored: the dynamics no longer hold."""
    bad = with_meta(data_file, tmp_path / "dt.npz", _set("config.world.dt", 0.25))
    with pytest.raises(DataFileError, match=r"transition 0 of trajectory 0 breaks the "
                                            r"unicycle dynamics"):
        datamod.load(bad)


def test_positions_outside_the_workspace_are_refused(data_file, tmp_path):
    """A trajectory moved as a whole keeps its dynamics (the unicycle step is translation
    invariant) but leaves the box: only the workspace check can see it."""
    arrays = arrays_of(data_file)
    arrays["xf"] = arrays["xf"].copy()
    arrays["xf"][4, :, 0] += 20.0
    save_npz(tmp_path / "moved.npz", arrays)
    with pytest.raises(DataFileError) as err:
        datamod.load(tmp_path / "moved.npz")
    assert str(err.value).startswith(f"{tmp_path / 'moved.npz'}: xf[4, 0] at position ")
    assert str(err.value).endswith("lies outside the workspace (out of the box or inside an "
                                   "obstacle with its margin)")


# ---------------------------------------------------------------- model folders
def saved_dmd(folder: Path, **fields) -> Path:
    dmd_model().save(folder, meta={"n": 400, "seed": 0}, **{**FIT_DATA, **fields})
    return folder


def _edit_json(path: Path, change):
    record = json.loads(path.read_text())
    change(record)
    path.write_text(json.dumps(record))


MODEL_JSON_CASES = [
    ("NaN dt", lambda r: r["world"].update(dt=float("nan")),
     "field world.dt=nan: expected a finite number"),
    ("no world", lambda r: r.pop("world"),
     "field world=None: expected a world's fields " + repr(sorted(World().fingerprint()))),
    ("an edited world", lambda r: r["world"].update(target=[5.0, 5.0]),
     "field world_sha256: not the sha256 of field world (the file was edited)"),
    ("no world hash", lambda r: r.pop("world_sha256"),
     "field world_sha256=None: expected the sha256 of its world, 64 hex digits"),
    ("another dtype", lambda r: r.update(dtype="float16"),
     "field dtype='float16': expected 'float64'"),
    ("an unknown field", lambda r: r.update(dt=0.2, notes="mine"),
     "fields ['dt', 'notes']: unknown (a model.json holds " + ", ".join(models.base.FIELDS)
     + ")"),
    ("a list for meta", lambda r: r.update(meta=[1, 2]), "field meta=[1, 2]: expected a mapping"),
    ("a list for config", lambda r: r.update(config=["dmd"]),
     "field config=['dmd']: expected a mapping"),
    ("a string for n", lambda r: r["meta"].update(n="400"),
     "field meta.n='400': expected an integer >= 0"),
    ("another layout", lambda r: r.update(layout={"state": ["x", "y"]}),
     "field layout={'state': ['x', 'y']}: expected " + repr(models.base.LAYOUT)),
    ("a bad md5", lambda r: r.update(data_md5=12),
     "field data_md5=12: expected the md5 of its data file, 32 hex digits"),
    ("a config the learner refuses", lambda r: r["config"].update(gamma=7),
     "config learner.gamma=7.0: expected a discount in (0, 1]"),
]


@pytest.mark.parametrize("name, change, message", MODEL_JSON_CASES,
                         ids=[c[0] for c in MODEL_JSON_CASES])
def test_every_model_json_field_is_checked_naming_the_file(tmp_path, name, change, message):
    folder = saved_dmd(tmp_path / "m")
    models.load(folder)
    _edit_json(folder / "model.json", change)
    with pytest.raises(ModelFileError) as err:
        models.load(folder)
    assert str(err.value) == f"{folder / 'model.json'}: {message}"


def test_a_model_folder_records_learner_world_layout_and_data_md5(tmp_path, data_file):
    world = World(target=(8.0, 8.5), dt=0.25)
    folder = saved_dmd(tmp_path / "m", world=world, data_md5="ab" * 16)
    record = json.loads((folder / "model.json").read_text())
    assert (record["learner"], record["data_md5"], record["dtype"]) == ("dmd", "ab" * 16,
                                                                         "float64")
    assert record["world"]["target"] == [8.0, 8.5] and record["world"]["dt"] == 0.25
    assert len(record["world"]["obstacles"]) == 4 and record["world"]["margin"] == 0.1
    assert models.header(folder).dt == 0.25
    assert record["layout"] == {"state": ["px", "py", "cos", "sin"], "control": ["v", "w"]}


@pytest.fixture(scope="module", autouse=True)
def guide_schema():
    cli.register_schema("guide", GuideConfig)


def test_a_planner_refuses_a_model_of_another_learner_or_world(tmp_path):
    folder = saved_dmd(tmp_path / "dmd")
    meta = folder / "model.json"
    with pytest.raises(ModelFileError) as err:
        cli.preflight("guide", GuideConfig, ["planner=nn", f"model.path={folder}"])
    assert str(err.value) == (f"{meta}: a model of learner dmd, but planner nn plans with nn "
                              "models; give it a nn model folder")
    for override, name, theirs, mine in [
            ("world.dt=0.25", "dt", 0.2, 0.25), ("world.target=[5,5]", "target", [9.0, 9.0],
                                                 [5.0, 5.0]),
            ("world.margin=0.05", "margin", 0.1, 0.05), ("world.upper=9.5", "upper", 9.9, 9.5),
            ("world.obstacles.0.radius=0.8", "obstacles", None, None),
            ("world.v_max=1.5", "v_max", 2.0, 1.5)]:
        with pytest.raises(ModelFileError) as err:
            cli.preflight("guide", GuideConfig, ["planner=dmd", override,
                                                 f"model.path={folder}"])
        assert str(err.value).startswith(f"{meta}: a model of another world (world.{name}=")
        if theirs is not None:
            assert str(err.value) == (
                f"{meta}: a model of another world (world.{name}={theirs!r}), but planner "
                f"dmd plans in world.{name}={mine!r}; train a model in this world or plan "
                "in its")
    cli.preflight("guide", GuideConfig, ["planner=dmd", f"model.path={folder}"])  # its own


def test_make_planner_refuses_a_loaded_model_of_another_learner(tmp_path):
    from stackguide.control.config import PlannerConfig
    from stackguide.control.planners import LeaderSpec, make_planner

    model = models.load(saved_dmd(tmp_path / "dmd"))
    with pytest.raises(ModelFileError, match="a model of learner dmd, but planner nn plans"):
        make_planner(PlannerConfig(name="nn", learner="nn"), World(), LeaderSpec(),
                     FollowerCost(), model)


@pytest.mark.parametrize("dtype", ["int64", "bool", "float16", "float32", "complex64"])
def test_weights_of_any_dtype_but_the_recorded_one_are_refused(tmp_path, dtype):
    """The weights' bytes replaced by the same tensors in another dtype (each a readable
    safetensors file) are refused by name: none is silently cast to float64."""
    from safetensors.numpy import load_file, save_file

    folder = saved_dmd(tmp_path / "m")
    weights = folder / "model.safetensors"
    tensors = load_file(str(weights))
    if dtype == "complex64":  # safetensors has no complex dtype: its bytes as float32 pairs
        cast = {k: (v.astype(np.complex64).view(np.float32)) for k, v in tensors.items()}
    else:
        cast = {k: v.astype(dtype) for k, v in tensors.items()}
    save_file(cast, str(weights))
    with pytest.raises(ModelFileError) as err:
        models.load(folder)
    assert str(err.value).startswith(f"{weights}: tensor ")
    assert str(err.value).endswith(f"is {'float32' if dtype == 'complex64' else dtype}, but "
                                   "model.json records float64")


def test_a_stray_folder_among_the_models_is_skipped_with_a_warning(tmp_path, caplog):
    root = tmp_path / "models"
    saved_dmd(root / "dmd" / "n400" / "s0")
    saved_dmd(root / "dmd" / "n400" / "s0.bak")
    saved_dmd(root / "dmd" / "n4k" / "s1")
    with caplog.at_level(logging.WARNING):
        found = prediction.model_folders(root, "dmd")
        records = tables.collect(root)
    assert found == [(400, 0, root / "dmd" / "n400" / "s0")]
    assert [(r["label"], r["n"], r["seed"]) for r in records] == [("dmd", 400, 0)]
    assert f"skipping {root / 'dmd' / 'n400' / 's0.bak'}: not a model folder name" in caplog.text
    assert f"skipping {root / 'dmd' / 'n4k' / 's1'}: not a model folder name" in caplog.text


def test_a_model_in_the_folder_of_another_learner_is_refused_by_name(tmp_path, data_file):
    root = tmp_path / "models"
    folder = saved_dmd(root / "nn" / "n400" / "s0")
    d = datamod.load(data_file)
    _, test_idx = datamod.split(d, d.n, 0)
    cfg = prediction.EvaluateConfig(data=DataFileConfig(str(data_file)), models=str(root),
                                    learners=["nn"], horizon=10, paper_horizon=10)
    with pytest.raises(ModelFileError) as err:
        prediction.evaluate(cfg, d, d.subset(test_idx), FIT_DATA["data_md5"])
    assert str(err.value) == f"{folder / 'model.json'}: a model of learner dmd in the folder " \
                             "of learner nn"


# ---------------------------------------------------------------- nothing useless saved
def test_a_one_trajectory_data_file_is_refused_before_training(tmp_path, data_file):
    one = with_meta(data_file, tmp_path / "one.npz", _set("n", 1))
    save_npz(one, {k: (v[:1] if k != "meta" else v) for k, v in arrays_of(one).items()})
    training.register_configs()
    with pytest.raises(ConfigError) as err:
        cli.preflight("train", training.TrainConfig, ["learner=dmd", "train.n=1",
                                                      f"data.path={one}",
                                                      f"out={tmp_path / 'm'}"])
    assert str(err.value) == (f"data.path={str(one)!r}: expected a data file of at least 3 "
                              "trajectories (it holds 1: its 20% test set would be empty)")
    with pytest.raises(SplitError, match=r"holds 1 trajectories: its test set .* is empty"):
        datamod.split(datamod.load(one), 1, 0)
    assert not (tmp_path / "m").exists()


def test_a_model_with_nan_is_not_saved(tmp_path):
    model = models.create("dmd", {})
    model.load_tensors({"theta": np.full((4, 10), np.nan)})
    with pytest.raises(ModelFileError) as err:
        model.save(tmp_path / "m", **FIT_DATA)
    assert str(err.value) == (f"{tmp_path / 'm'}: not saved: tensor theta holds non-finite "
                              "values (training gave no usable model)")
    with pytest.raises(ModelFileError, match=r"not saved: field meta.metrics.err_pos_10=nan"):
        dmd_model().save(tmp_path / "m", meta={"metrics": {"err_pos_10": float("nan")}},
                         **FIT_DATA)
    assert list(tmp_path.iterdir()) == []


# ---------------------------------------------------------------- output sets
def snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file()}


def test_a_set_fails_part_way_and_every_old_file_stays(tmp_path):
    out = tmp_path / "metrics"
    out.mkdir()
    (out / "a.csv").write_text("old a\n")
    (out / "b.json").write_text("old b\n")
    (out / "other_stage.csv").write_text("not ours\n")
    before = snapshot(out)
    with pytest.raises(RuntimeError, match="disk on fire"), atomic_files(out) as tmp:
        (tmp / "a.csv").write_text("new a\n")
        raise RuntimeError("disk on fire")
    assert snapshot(out) == before
    with atomic_files(out) as tmp:
        (tmp / "a.csv").write_text("new a\n")
        (tmp / "figures").mkdir()
        (tmp / "figures" / "f.png").write_bytes(b"png")
    assert snapshot(out) == {"a.csv": b"new a\n", "b.json": b"old b\n",
                             "figures/f.png": b"png", "other_stage.csv": b"not ours\n"}


def test_a_failing_rename_puts_every_replaced_file_back(tmp_path, monkeypatch):
    out = tmp_path / "out"
    out.mkdir()
    for name in ("a", "b", "c"):
        (out / name).write_text(f"old {name}\n")
    before = snapshot(out)
    real, calls = os.replace, []

    def flaky(src, dst):
        calls.append(dst)
        if Path(dst) == out / "b" and calls.count(dst) == 1:  # the new b, after a
            raise OSError(28, "No space left on device")
        return real(src, dst)

    from stackguide.base import io

    monkeypatch.setattr(io.os, "replace", flaky)
    with pytest.raises(io.OutputError, match="No space left on device"), \
            atomic_files(out) as tmp:
        for name in ("a", "b", "c"):
            (tmp / name).write_text(f"new {name}\n")
    assert out / "a" in calls  # a had been replaced before b failed
    assert snapshot(out) == before


def stage_module(name):
    spec = importlib.util.spec_from_file_location(f"stage_{name}", ROOT / "stages" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_evaluate_failing_after_its_first_file_keeps_the_old_set(tmp_path, data_file,
                                                                 monkeypatch):
    root = tmp_path / "models"
    saved_dmd(root / "dmd" / "n60" / "s0")
    out = tmp_path / "metrics"
    cfg = prediction.EvaluateConfig(data=DataFileConfig(str(data_file)), models=str(root),
                                    learners=["dmd"], horizon=10, paper_horizon=10,
                                    allow_other_data=True, out=str(out))
    evaluate = stage_module("evaluate")
    evaluate.run(cfg)  # the old, complete set
    names = {"prediction.json", "prediction_steps.csv", "prediction_models.csv",
             "prediction_single.csv", "prediction_paper.csv"}
    assert set(snapshot(out)) == names
    (out / "ablation.csv").write_text("another stage's file\n")
    before = snapshot(out)
    real, written = pd.DataFrame.to_csv, []

    def fail_after_first(self, path, *args, **kwargs):
        if written:
            raise OSError(5, "Input/output error")
        written.append(path)
        return real(self, path, *args, **kwargs)

    monkeypatch.setattr(pd.DataFrame, "to_csv", fail_after_first)
    saved_dmd(root / "dmd" / "n60" / "s1")  # the new set would differ
    with pytest.raises(OutputError, match="Input/output error"):
        evaluate.run(cfg)
    assert written  # the first file was written, in the staging folder
    assert snapshot(out) == before


@pytest.mark.parametrize("learner", sorted(models.REGISTRY))
def test_the_shapes_a_config_names_are_the_models_own(learner):
    """``parameter_shapes`` (from the config alone, what a loader checks a file against) is
    what a model of that config holds, name for name and shape for shape."""
    model = models.create(learner, {})
    assert model.parameter_shapes(model.config) == {
        name: t.shape for name, t in model.tensors().items()}
