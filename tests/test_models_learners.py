"""The learners against independent truths: an exactly liftable system, the numpy rollout,
the casadi step, save/load, seeds, and a NaN in the training data."""

import casadi as ca
import numpy as np
import pytest
from omegaconf import OmegaConf
from planning_helpers import FIT_DATA

from stackguide import models
from stackguide.base.errors import ConfigError
from stackguide.data.trajectories import Interactions
from stackguide.models.errors import rollout_errors
from stackguide.models.lifted import LiftedLinear
from stackguide.models.optim import TrainingDiverged
from stackguide.pipeline.cli import compose
from stackguide.pipeline.training import register_configs

LEARNERS = ["koopman", "koopman_paper", "nn", "dmd", "edmdc"]


def preset(learner: str, **optim) -> dict:
    """The shipped conf/learner/<learner>.yaml as a dict, with optimiser keys overridden."""
    register_configs()
    cfg = OmegaConf.to_container(compose("train", [f"learner={learner}"]).learner)
    if optim:
        cfg["optim"].update(optim)
    return cfg


def short(learner: str) -> dict:
    """The preset shrunk to a few epochs (same code paths, seconds instead of minutes)."""
    epochs = {"koopman": 3, "koopman_paper": 2, "nn": 2}
    return preset(learner, epochs=epochs[learner]) if learner in epochs else preset(learner)


def exact_lift_data(n: int, s: int = 30, seed: int = 0) -> Interactions:
    """A follower with a finite Koopman lift, in the data layout (not unicycle data):

        x1' = 0.95 x1,  x2' = 0.9 x2 + x1^2 + 0.1 xl1,  x3' = 0.95 x3 + 0.1 ul1,
        x4' = 0.9 x4 + 0.1 x3 + 0.05 xl2

    y = [x; x1^2] evolves linearly ((x1^2)' = 0.9025 x1^2) with the inputs entering linearly,
    so a lifted linear model can be exact while DMD (no x1^2) cannot."""
    rng = np.random.default_rng(seed)
    xl = rng.normal(size=(n, s + 1, 4))
    ul = rng.normal(size=(n, s, 2))
    xf = np.empty((n, s + 1, 4))
    xf[:, 0] = rng.uniform(-1, 1, (n, 4))
    for k in range(s):
        x = xf[:, k]
        xf[:, k + 1, 0] = 0.95 * x[:, 0]
        xf[:, k + 1, 1] = 0.9 * x[:, 1] + x[:, 0] ** 2 + 0.1 * xl[:, k, 0]
        xf[:, k + 1, 2] = 0.95 * x[:, 2] + 0.1 * ul[:, k, 0]
        xf[:, k + 1, 3] = 0.9 * x[:, 3] + 0.1 * x[:, 2] + 0.05 * xl[:, k, 1]
    return Interactions(xf, np.zeros((n, s, 2)), xl, ul, {"seed": seed})


def error_at_30(model, data: Interactions) -> float:
    """Mean norm of the full-state error after 30 open-loop steps from x_0."""
    pred = model.rollout(data.xf[:, 0], data.xl[:, :30], data.ul[:, :30])
    return float(np.linalg.norm(pred[:, -1] - data.xf[:, 30], axis=-1).mean())


@pytest.fixture(scope="module")
def liftable():
    return exact_lift_data(300), exact_lift_data(200, seed=1)


@pytest.fixture(scope="module")
def small_real(interactions):
    """120 training and 40 test trajectories of the real follower (the shared data set)."""
    return interactions.subset(np.arange(120)), interactions.subset(np.arange(120, 160))


@pytest.fixture(scope="module")
def fitted(small_real):
    train, test = small_real
    out = {}
    for learner in LEARNERS:
        m = models.create(learner, short(learner))
        m.fit(train, test, seed=0, progress=False)
        out[learner] = m
    return out


def test_koopman_and_edmdc_beat_dmd_tenfold_on_an_exactly_liftable_system(liftable):
    train, test = liftable
    dmd = models.create("dmd", preset("dmd"))
    dmd.fit(train, test, seed=0, progress=False)
    koop = models.create("koopman", preset("koopman"))
    koop.fit(train, test, seed=0, progress=False)
    # fixed Fourier features wide enough to represent x1^2 on [-1, 1]
    edmdc = models.create("edmdc", {"features": "rff", "n_features": 100, "bandwidth": 3.0})
    edmdc.fit(train, test, seed=0, progress=False)
    e_dmd, e_koop, e_edmdc = (error_at_30(m, test) for m in (dmd, koop, edmdc))
    assert e_dmd > 0.5  # the missing x1^2 term makes DMD drift
    assert e_koop < e_dmd / 10, (e_koop, e_dmd)
    assert e_edmdc < e_dmd / 10, (e_edmdc, e_dmd)
    assert koop.diagnostics(train, test)["h_nonaffine"] > 0.01  # h carries x1^2


def test_the_collapse_measures_see_a_lift_that_is_only_a_copy_of_the_state(liftable):
    train, test = liftable
    m = models.create("koopman", preset("koopman"))
    m.h = type(m.h).init(m.sizes, np.random.default_rng(0))
    m.h.biases[0] = m.h.biases[0] + 100.0  # every ReLU active on these states: h is affine
    m.fit_theta(train, 0.9)
    diag = m.diagnostics(train, test)
    assert diag["h_nonaffine"] < 1e-12 and diag["h_scale"] > 1.0
    m.h.weights[-1] = 0.0 * m.h.weights[-1]
    m.h.biases[-1] = 0.0 * m.h.biases[-1]  # h shrunk to nothing
    assert m.diagnostics(train, test)["h_scale"] == 0.0


def test_rollout_loss_from_moments_equals_the_rollout_of_every_window(small_real):
    """The hand-written moment algebra against model.rollout (numpy, float64), for the full
    batch and for a mini-batch of trajectories."""
    import torch

    train, _ = small_real
    batch = np.array([3, 17, 40, 41, 99])
    for horizon, stride in ((30, 1), (10, 3), (30, 7)):
        cfg = preset("koopman")
        cfg.update(horizon=horizon, stride=stride, dtype="float64")
        m = models.create("koopman", cfg)
        rng = np.random.default_rng(4)
        m.h = type(m.h).init(m.sizes, rng)
        m.theta = 0.3 * rng.normal(size=m.theta.shape) / np.sqrt(m.state_dim)
        m.theta[:, :m.state_dim] += 0.8 * np.eye(m.state_dim)
        params = [*m.h.torch_params(torch.float64), torch.tensor(m.theta)]
        tensors = m._tensors(train, torch.float64)
        for idx, data in ((None, train), (torch.as_tensor(batch), train.subset(batch))):
            got = float(m._rollout_loss(params, tensors, idx).detach())
            per_window = []
            for s in range(0, data.length, stride):  # windows run to the horizon or the end
                k = min(horizon, data.length - s)
                pred = m.rollout(data.xf[:, s], data.xl[:, s:s + k], data.ul[:, s:s + k])
                sq = ((pred - data.xf[:, s + 1:s + k + 1]) ** 2).sum(-1)
                per_window.append(sq @ 0.9 ** np.arange(k))
            want = float(np.mean(np.concatenate(per_window)))
            assert got == pytest.approx(want, rel=1e-9)


@pytest.mark.parametrize("learner", LEARNERS)
def test_rollout_shapes_and_errors(fitted, small_real, learner):
    _, test = small_real
    m = fitted[learner]
    pred = m.rollout(test.xf[:5, 0], test.xl[:5, :7], test.ul[:5, :7])
    assert pred.shape == (5, 7, 4) and pred.dtype == np.float64
    assert m.lift(test.xf[:5, 0]).shape == (5, m.state_dim)
    errors = rollout_errors(m, test)
    assert set(errors) == {f"err_{q}_{k}" for q in ("pos", "head") for k in (1, 10, 30)}
    assert all(np.isfinite(v) and v >= 0 for v in errors.values())


@pytest.mark.parametrize("learner", LEARNERS)
def test_casadi_step_and_matrices_agree_with_the_numpy_step(fitted, small_real, learner):
    _, test = small_real
    m = fitted[learner]
    z = m.lift(test.xf[:4, 3])
    xl, ul = test.xl[:4, 3], test.ul[:4, 3]
    zs, xs, us = ca.MX.sym("z", m.state_dim), ca.MX.sym("xl", 4), ca.MX.sym("ul", 2)
    f = ca.Function("f", [zs, xs, us], [m.step_sym(zs, xs, us)])
    want = m.step(z, xl, ul)
    for i in range(4):
        got = np.asarray(f(z[i], xl[i], ul[i])).ravel()
        np.testing.assert_allclose(got, want[i], rtol=1e-10, atol=1e-10)
    lin = m.linear()
    if isinstance(m, LiftedLinear):
        np.testing.assert_allclose(z @ lin.A.T + xl @ lin.B1.T + ul @ lin.B2.T, want,
                                   rtol=1e-12, atol=1e-12)
        np.testing.assert_array_equal(m.lift(test.xf[:4, 3])[:, :4], test.xf[:4, 3])
    else:
        assert lin is None


@pytest.mark.parametrize("learner", LEARNERS)
def test_save_load_round_trip_gives_identical_predictions(fitted, small_real, tmp_path,
                                                          learner):
    _, test = small_real
    m = fitted[learner]
    m.save(tmp_path / learner, meta={"mlflow_run_id": "r1"}, **FIT_DATA)
    back = models.load(tmp_path / learner)
    assert type(back) is type(m) and back.config == m.config
    args = (test.xf[:, 0], test.xl[:, :12], test.ul[:, :12])
    np.testing.assert_array_equal(back.rollout(*args), m.rollout(*args))


@pytest.mark.parametrize("learner", ["koopman", "nn", "edmdc"])
def test_same_seed_same_model_other_seed_other_model(small_real, learner):
    train, test = small_real

    def tensors(seed):
        m = models.create(learner, short(learner))
        m.fit(train, test, seed=seed, progress=False)
        return m.tensors()

    a, b, c = tensors(0), tensors(0), tensors(1)
    assert all(np.array_equal(a[k], b[k]) for k in a)
    assert not all(np.array_equal(a[k], c[k]) for k in a)


@pytest.mark.parametrize("learner", ["koopman_paper", "nn"])
def test_a_nan_in_the_training_data_stops_training(small_real, learner):
    train, test = small_real
    xf = train.xf.copy()
    xf[5, 7, 1] = np.nan
    bad = Interactions(xf, train.uf, train.xl, train.ul, train.meta)
    m = models.create(learner, short(learner))
    with pytest.raises(TrainingDiverged, match="loss is nan at epoch 0"):
        m.fit(bad, test, seed=0, progress=False)


def test_learner_configs_are_checked_with_the_key_named():
    with pytest.raises(ConfigError, match=r"learner\.optim\.lr=-0\.1: expected a positive"):
        models.create("koopman", {"optim": {"lr": -0.1}})
    with pytest.raises(ConfigError, match=r"learner\.horizn"):
        models.create("koopman", {"horizn": 3})
    with pytest.raises(ConfigError, match=r"learner\.hidden=\[\]"):
        models.create("nn", {"hidden": []})
    with pytest.raises(ConfigError, match=r"learner\.activation='sigmoid': expected one "
                                          r"of relu, tanh"):
        models.create("nn", {"activation": "sigmoid"})
    with pytest.raises(ConfigError, match=r"learner\.name='nn': expected 'dmd'"):
        models.create("dmd", {"name": "nn"})


@pytest.mark.parametrize("learner", LEARNERS)
def test_schema_defaults_are_the_shipped_presets_but_for_the_paper_protocol(learner):
    built = models.create(learner, {}).config
    if learner == "koopman_paper":
        assert preset(learner) != built  # the authors' protocol lives in its YAML only
    else:
        assert preset(learner) == built


def test_lbfgs_undoes_a_step_whose_line_search_meets_a_non_finite_loss(small_real, caplog):
    train, test = small_real
    m = models.create("koopman", {"optim": {"optimizer": "lbfgs", "lr": 1e3, "epochs": 4}})
    with caplog.at_level("WARNING", logger="stackguide.models.optim"):
        fit = m.fit(train, test, seed=0, progress=False)
    assert "step undone, lr -> 1e+02" in caplog.text
    assert np.isfinite(fit.train_loss) and fit.train_loss < fit.curves["train_loss"][0]
    hopeless = models.create("koopman", {"optim": {"optimizer": "lbfgs", "lr": 1e12,
                                                   "epochs": 6}})
    with pytest.raises(TrainingDiverged, match="L-BFGS trial steps keep giving non-finite"):
        hopeless.fit(train, test, seed=0, progress=False)
