"""DMD against the closed form on a known linear system; save/load; the model file checks."""

import json

import numpy as np
import pytest
from planning_helpers import FIT_DATA

from stackguide import models
from stackguide.data.trajectories import Interactions, split
from stackguide.models.base import ModelFileError


def linear_system_data(n=400, s=30, noise=0.0, seed=0):
    """Trajectories of x' = A x + B1 xl + B2 ul with known matrices, in the data layout."""
    rng = np.random.default_rng(seed)
    a = np.eye(4) * 0.9 + 0.02 * rng.normal(size=(4, 4))
    b1 = 0.1 * rng.normal(size=(4, 4))
    b2 = 0.1 * rng.normal(size=(4, 2))
    xl = rng.normal(size=(n, s + 1, 4))
    ul = rng.normal(size=(n, s, 2))
    xf = np.empty((n, s + 1, 4))
    xf[:, 0] = rng.normal(size=(n, 4))
    for k in range(s):
        xf[:, k + 1] = xf[:, k] @ a.T + xl[:, k] @ b1.T + ul[:, k] @ b2.T
        xf[:, k + 1] += noise * rng.normal(size=(n, 4))
    uf = np.zeros((n, s, 2))
    return Interactions(xf, uf, xl, ul, {"seed": seed}), (a, b1, b2)


def test_dmd_recovers_a_known_linear_system():
    data, (a, b1, b2) = linear_system_data()
    m = models.create("dmd", {"gamma": 0.9})
    res = m.fit(data, data, seed=0, progress=False)
    lin = m.linear()
    np.testing.assert_allclose(lin.A, a, atol=1e-10)
    np.testing.assert_allclose(lin.B1, b1, atol=1e-10)
    np.testing.assert_allclose(lin.B2, b2, atol=1e-10)
    assert res.train_loss < 1e-18


def test_dmd_matches_the_weighted_normal_equations():
    data, _ = linear_system_data(noise=0.3, seed=1)
    gamma = 0.7
    m = models.create("dmd", {"gamma": gamma})
    m.fit(data, data, seed=0, progress=False)
    phi = np.concatenate([data.xf[:, :-1], data.xl[:, :-1], data.ul], -1)
    w = gamma ** np.arange(30)
    # closed form: Theta = (sum w y phi^T)(sum w phi phi^T)^-1
    g = np.einsum("k,nki,nkj->ij", w, phi, phi)
    c = np.einsum("k,nki,nkj->ij", w, data.xf[:, 1:], phi)
    np.testing.assert_allclose(m.theta, c @ np.linalg.inv(g), atol=1e-10)


def test_rollout_shapes_and_save_load_round_trip(tmp_path):
    data, _ = linear_system_data(n=50, noise=0.1)
    m = models.create("dmd", {})
    m.fit(data, data, seed=0, progress=False)
    pred = m.rollout(data.xf[:, 0], data.xl[:, :10], data.ul[:, :10])
    assert pred.shape == (50, 10, 4)
    m.save(tmp_path / "m", meta={"mlflow_run_id": "abc", "data_md5": "123"}, **FIT_DATA)
    back = models.load(tmp_path / "m")
    assert back.learner == "dmd" and back.meta["mlflow_run_id"] == "abc"
    np.testing.assert_array_equal(back.rollout(data.xf[:, 0], data.xl[:, :10], data.ul[:, :10]),
                                  pred)


def test_loading_rejects_bad_model_folders(tmp_path):
    data, _ = linear_system_data(n=20)
    m = models.create("dmd", {})
    m.fit(data, data, seed=0, progress=False)
    m.save(tmp_path / "m", **FIT_DATA)
    meta = json.loads((tmp_path / "m" / "model.json").read_text())
    with pytest.raises(ModelFileError, match="not a model folder"):
        models.load(tmp_path / "nothing")
    (tmp_path / "m" / "model.json").write_text(json.dumps({**meta, "learner": "magic"}))
    with pytest.raises(ModelFileError, match="unknown learner 'magic'"):
        models.load(tmp_path / "m")
    (tmp_path / "m" / "model.json").write_text(json.dumps({**meta, "schema_version": 7}))
    with pytest.raises(ModelFileError, match="schema_version 7"):
        models.load(tmp_path / "m")
    (tmp_path / "m" / "model.json").write_text(json.dumps(meta))
    from safetensors.numpy import save_file

    save_file({"theta": np.zeros((4, 9))}, str(tmp_path / "m" / "model.safetensors"))
    with pytest.raises(ModelFileError, match=r"tensor theta has shape \(4, 9\), expected"):
        models.load(tmp_path / "m")
    (tmp_path / "m" / "model.safetensors").write_bytes(b"\x80\x04 not a safetensors file")
    with pytest.raises(ModelFileError, match="not a readable safetensors file"):
        models.load(tmp_path / "m")


def test_split_is_the_papers_protocol():
    data, _ = linear_system_data(n=1000, s=2)
    train, test = split(data, 1000, seed=0)
    assert len(test) == 200 and len(train) == 800 and not set(train) & set(test)
    train_small, test_small = split(data, 250, seed=3)
    np.testing.assert_array_equal(test_small, test)  # one fixed test set for every model
    assert len(train_small) == 200 and not set(train_small) & set(test)
    assert not np.array_equal(split(data, 250, seed=4)[0], train_small)
    np.testing.assert_array_equal(split(data, 250, seed=3)[0], train_small)
    with pytest.raises(ValueError, match=r"train.n=1001: expected 1..1000"):
        split(data, 1001, seed=0)
