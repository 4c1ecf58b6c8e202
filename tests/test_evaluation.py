"""Evaluation: open-loop errors against a direct computation, intervals against closed form,
and the evaluate stage end to end on real (small) models."""

import json
import sys
from pathlib import Path

import forkserver
import numpy as np
import pandas as pd
import pytest
from planning_helpers import FIT_DATA, dmd_model
from scipy import stats

from stackguide import models
from stackguide.analysis import prediction
from stackguide.base.io import md5
from stackguide.data import trajectories as datamod

ROOT = Path(__file__).resolve().parents[1]


def test_open_loop_errors_equal_a_step_by_step_rollout(interactions):
    d = interactions
    m = models.create("dmd", {})
    m.fit(d, d, seed=0, progress=False)
    err = prediction.open_loop_errors(m, d, horizon=12)
    x = d.xf[:, 0]
    for k in range(12):
        x = np.concatenate([x, d.xl[:, k], d.ul[:, k]], -1) @ m.theta.T
        np.testing.assert_allclose(err.position[:, k], np.hypot(*(x[:, :2] - d.xf[:, k + 1, :2]).T))
        np.testing.assert_allclose(err.state[:, k], np.linalg.norm(x - d.xf[:, k + 1], axis=-1))
    ang = np.arctan2(x[:, 3], x[:, 2]) - np.arctan2(d.xf[:, 12, 3], d.xf[:, 12, 2])
    np.testing.assert_allclose(err.heading[:, -1], np.abs(np.angle(np.exp(1j * ang))), atol=1e-12)


def test_mean_interval_is_the_t_interval():
    v = np.array([1.0, 2.0, 4.0, 7.0])
    mean, std, lo, hi = prediction.mean_interval(v)
    half = stats.t.ppf(0.975, 3) * np.std(v, ddof=1) / 2
    assert np.isclose(mean, 3.5) and np.isclose(std, np.std(v, ddof=1))
    assert np.isclose(lo, 3.5 - half) and np.isclose(hi, 3.5 + half)
    # one seed: the mean, and no spread or interval (analysis.spread), not a spread of 0
    mean, *rest = prediction.mean_interval(np.array([[2.0, 3.0]]))
    np.testing.assert_array_equal(mean, [2.0, 3.0])
    assert all(np.isnan(r).all() and r.shape == (2,) for r in rest)


@pytest.mark.slow
def test_evaluate_stage_summarizes_every_model(interactions_file, interactions, tmp_path):
    path, d = interactions_file, interactions
    _, test_idx = datamod.split(d, d.n, 0)
    test = d.subset(test_idx)
    for n in (100, 200):
        for seed in (0, 1):
            train_idx, _ = datamod.split(d, n, seed)
            m = models.create("dmd", {})
            m.fit(d.subset(train_idx), test, seed, progress=False)
            m.save(tmp_path / "models" / "dmd" / f"n{n}" / f"s{seed}", world=FIT_DATA["world"],
                   data_md5=md5(path))
    out = tmp_path / "metrics"
    res = forkserver.run([sys.executable, str(ROOT / "stages" / "evaluate.py"), f"data.path={path}",
                          f"models={tmp_path / 'models'}", "learners=[dmd]", f"out={out}"],
                         capture_output=True, text=True, cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    per_model = pd.read_csv(out / "prediction_models.csv")
    assert len(per_model) == 4 and per_model.own_data.all()
    steps = pd.read_csv(out / "prediction_steps.csv")
    # the summary is the mean over seeds of each model's test-set mean error
    for n in (100, 200):
        direct = []
        for seed in (0, 1):
            m = models.load(tmp_path / "models" / "dmd" / f"n{n}" / f"s{seed}")
            direct.append(prediction.open_loop_errors(m, test, 30).position.mean(0))
        got = steps[(steps.n == n)].sort_values("k").pos_mean.to_numpy()
        np.testing.assert_allclose(got, np.mean(direct, axis=0), rtol=1e-5)
    summary = json.loads((out / "prediction.json").read_text())
    assert summary["dmd"]["n200"]["seeds"] == 2
    assert np.isclose(summary["dmd"]["n200"]["pos_10_mean"],
                      steps[(steps.n == 200) & (steps.k == 10)].pos_mean.iloc[0])
    single = pd.read_csv(out / "prediction_single.csv")
    assert set(single.k) == set(range(1, 11))


def test_evaluate_refuses_data_its_models_were_not_fit_on_unless_asked(interactions_file,
                                                                      tmp_path):
    """A model whose data_md5 is not the md5 of data.path is named, exit 2, nothing written;
    asked explicitly (allow_other_data=true), it is scored and its row says own_data False."""
    folder = tmp_path / "models" / "dmd" / "n100" / "s0"
    dmd_model().save(folder, **FIT_DATA)  # fit on another file
    out = tmp_path / "metrics"
    args = [sys.executable, str(ROOT / "stages" / "evaluate.py"), f"data.path={interactions_file}",
            f"models={tmp_path / 'models'}", "learners=[dmd]", f"out={out}", "horizon=10",
            "paper_horizon=10"]
    res = forkserver.run(args, capture_output=True, text=True, cwd=tmp_path)
    assert res.returncode == 2, res.stderr
    assert res.stderr.strip().splitlines()[-1] == (
        f"error: evaluate: {folder / 'model.json'}: fit on the data file of md5 "
        f"{FIT_DATA['data_md5']}, but data.path={interactions_file} has md5 "
        f"{md5(interactions_file)}; evaluate it on its own data, or set allow_other_data=true "
        "(recorded in the outputs)")
    assert not out.exists()
    res = forkserver.run([*args, "allow_other_data=true"], capture_output=True, text=True,
                         cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert not pd.read_csv(out / "prediction_models.csv").own_data.any()


def test_evaluate_rejects_unknown_learners_before_any_work(tmp_path):
    res = forkserver.run([sys.executable, str(ROOT / "stages" / "evaluate.py"),
                          "learners=[dmd,magic]", f"out={tmp_path / 'm'}"],
                         capture_output=True, text=True, cwd=tmp_path)
    assert res.returncode == 2
    assert "learners=['dmd', 'magic']: expected a non-empty list of" in res.stderr
    assert list(tmp_path.iterdir()) == []
