"""The train stage end to end: bad input, a tracked run, a failed run, memory refusals (the
parallel sweep is in test_scaleout)."""

import json
import math
import os
import sys
from pathlib import Path

import forkserver
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

ROOT = Path(__file__).resolve().parents[1]


def train(tmp_path, *overrides, data=None):
    """Run stages/train.py in tmp_path (own MLflow store from the autouse fixture)."""
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src")}
    args = [*overrides] + ([f"data.path={data}"] if data else [])
    return forkserver.run([sys.executable, str(ROOT / "stages" / "train.py"), *args],
                          cwd=tmp_path, capture_output=True, text=True, env=env, timeout=600)


def runs(experiment="train"):
    import mlflow

    mlflow.set_tracking_uri(os.environ["MLFLOW_TRACKING_URI"])
    client = mlflow.MlflowClient()
    exp = client.get_experiment_by_name(experiment)
    return [] if exp is None else client.search_runs([exp.experiment_id])


@pytest.mark.parametrize(("overrides", "message"), [
    (["learner=magic"], "Could not find 'learner/magic'"),
    (["learner.bogus=1"], "unknown config key 'learner.bogus'"),
    (["learner=nn", "learner.lift_dim=3"], "unknown config key 'learner.lift_dim'"),
    (["learner.optim.lr=fast"], "learner.optim.lr"),
    (["learner=dmd", "learner.gamma=1.5"], "learner.gamma=1.5: expected a discount in (0, 1]"),
    (["learner=dmd", "train.n=401"], "train.n=401: expected 1..400, the trajectories in"),
    (["-m", "learner=koopman,nn", "train.n=200", "seed=0,-1"],
     "seed=-1: expected a seed >= 0"),
])
def test_bad_input_fails_on_one_line_and_writes_nothing(tmp_path, interactions_file, overrides,
                                                        message):
    res = train(tmp_path, *overrides, data=interactions_file)
    assert res.returncode == 2, res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: train: "), res.stderr
    assert message in lines[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == []  # no model, no MLflow store


def test_missing_data_file_is_one_line(tmp_path):
    res = train(tmp_path, "learner=dmd", data=tmp_path / "none.npz")
    assert res.returncode == 2
    assert res.stderr.strip() == (f"error: train: data.path='{tmp_path / 'none.npz'}': "
                                  "no such data file")


@pytest.mark.slow
def test_a_run_saves_the_model_with_its_run_and_tracks_it(tmp_path, interactions_file):
    from stackguide import models
    from stackguide.base.io import md5

    res = train(tmp_path, "learner=nn", "train.n=200", "seed=3", "learner.optim.epochs=3",
                "train.threads=1", data=interactions_file)  # one thread: see conftest.py
    assert res.returncode == 0, res.stderr
    folder = tmp_path / "models" / "nn" / "n200" / "s3"
    model = models.load(folder)
    meta = model.meta
    assert meta["data_md5"] == md5(interactions_file) and meta["n_train"] == 160
    assert meta["n_test"] == 80
    (run,) = runs()
    assert run.info.run_id == meta["mlflow_run_id"] and run.info.status == "FINISHED"
    tags = run.data.tags
    assert (tags["learner"], tags["n"], tags["seed"]) == ("nn", "200", "3")
    assert tags["data_md5"] == meta["data_md5"] and tags["git_sha"]
    assert run.data.params["learner.optim.epochs"] == "3"
    assert run.data.params["train.n"] == "200"
    for key in ("err_pos_1", "err_head_10", "err_pos_30", "train_seconds", "test_loss_final"):
        assert run.data.metrics[key] == pytest.approx(meta["metrics"][key])
    import mlflow

    client = mlflow.MlflowClient()
    curve = client.get_metric_history(run.info.run_id, "train_loss")
    assert [m.step for m in curve] == [0, 1, 2]
    assert {a.path for a in client.list_artifacts(run.info.run_id, "model")} == {
        "model/.stackguide-output.json", "model/model.json", "model/model.safetensors"}
    assert json.loads((folder / ".stackguide-output.json").read_text()) == {
        "files": ["model.json", "model.safetensors"], "stage": "train"}
    assert "err_pos_10" in json.loads((folder / "model.json").read_text())["meta"]["metrics"]


def test_a_diverging_run_fails_clearly_and_is_marked_failed(tmp_path, interactions_file):
    res = train(tmp_path, "learner=koopman_paper", "learner.optim.lr=10", "train.n=100",
                "train.threads=1", "out=m", data=interactions_file)
    assert res.returncode == 2
    assert ("error: train: koopman_paper on 80 trajectories, seed 0: loss is"
            in res.stderr)
    assert "training diverged" in res.stderr
    assert not (tmp_path / "m").exists()
    (run,) = runs()
    assert run.info.status == "FAILED"


@pytest.mark.parametrize(("override", "key"), [
    ("learner=koopman learner.hidden=[200000,200000]", "learner.hidden, learner.lift_dim="),
    ("learner=nn learner.hidden=[300000,300000]", "learner.hidden=[300000, 300000]"),
])
def test_a_model_too_big_for_memory_is_refused_before_training(interactions_file, override,
                                                               key):
    from stackguide.base.errors import ConfigError
    from stackguide.pipeline import cli, training

    training.register_configs()  # as importing stages/train.py does
    with pytest.raises(ConfigError) as err:
        cli.preflight("train", training.TrainConfig,
                      [*override.split(), "train.n=300", f"data.path={interactions_file}"])
    assert str(err.value).startswith(key), err.value
    assert "expected a size that fits in memory (training on train.n=300 trajectories of 30 " \
           "steps would need about" in str(err.value)


def test_the_edmdc_memory_estimate_bounds_what_its_fit_allocates(interactions):
    """The closed-form fit allocates with numpy, which tracemalloc sees: the estimate is above
    the measured peak, and not by more than a factor of 10."""
    import tracemalloc

    from stackguide import models
    from stackguide.data.trajectories import split

    train_idx, test_idx = split(interactions, interactions.n, 0)
    train_set, test_set = interactions.subset(train_idx), interactions.subset(test_idx)
    for n_features in (200, 800):
        model = models.create("edmdc", {"n_features": n_features})
        tracemalloc.start()
        model.fit(train_set, test_set, seed=0, progress=False)
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        estimate, _, _ = model.cfg.memory_bytes(train_set.n, train_set.length)
        assert peak <= estimate <= 10 * peak, (n_features, peak, estimate)


@given(st.lists(st.one_of(
    st.integers(0, 9).map(lambda v: (str(v), 1)),
    st.lists(st.integers(0, 99), min_size=2, max_size=4, unique=True).map(
        lambda vs: (",".join(map(str, vs)), len(vs))),
    st.tuples(st.integers(0, 5), st.integers(1, 6)).map(
        lambda ab: (f"range({ab[0]},{ab[0] + ab[1]})", ab[1]))), max_size=4))
@settings(max_examples=40, deadline=None)
def test_a_sweeps_job_count_is_the_product_of_its_sweeps_lengths(values):
    # the count a sweep's parent passes its jobs (for their share of train.threads): the
    # product of each key's number of values, as Hydra's basic sweeper expands them
    from hydra._internal.core_plugins.basic_sweeper import BasicSweeper
    from hydra.core.override_parser.overrides_parser import OverridesParser

    from stackguide.pipeline.training import sweep_jobs

    overrides = [f"key{i}={text}" for i, (text, _) in enumerate(values)]
    expected = math.prod(n for _, n in values)
    assert sweep_jobs(overrides) == expected
    parsed = OverridesParser.create().parse_overrides(overrides)
    assert len(BasicSweeper.split_arguments(parsed, None)[0]) == expected
