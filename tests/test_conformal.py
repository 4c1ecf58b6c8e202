"""Split-conformal bounds (stackguide.analysis.conformal, stage `calibrate`): the radius keeps its
finite-sample guarantee, the k-step errors are those of a plain loop over windows, the stage
writes bounds a planner can load, and bad input stops it with one line."""

import json
import math
from pathlib import Path

import mlflow
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from planning_helpers import FIT_DATA, NonlinearView, dmd_model

import stages
from stackguide.analysis import conformal
from stackguide.analysis.conformal import (
    CalibrateConfig,
    SetConfig,
    conformal_radius,
    conformal_rank,
    k_step_errors,
    min_scores,
    set_starts,
)
from stackguide.base.errors import ConfigError, DataFileError
from stackguide.control.bounds import load_bounds
from stackguide.control.guidance import TrueFollower, guide
from stackguide.control.planners import make_planner
from stackguide.control.problem import LeaderSpec, LeadSpec
from stackguide.pipeline import cli
from stackguide.sim.follower import FollowerCost
from stackguide.sim.world import World, heading_state

ROOT = Path(__file__).resolve().parents[1]
H = 10  # conf/leader/lead.yaml's horizon


# ------------------------------------------------------------------------- the radius
@settings(max_examples=40, deadline=None)
@given(n=st.integers(1, 300), delta=st.sampled_from([0.01, 0.05, 0.1, 0.2, 0.25, 0.3, 0.5]),
       seed=st.integers(0, 2**32 - 1))
def test_the_radius_covers_a_new_score_with_the_finite_sample_guarantee(n, delta, seed):
    """Exponential scores (CDF 1 - exp(-r)): over many calibration sets the mean coverage of
    the radius, F(r) in closed form, is ceil((n+1)(1-delta))/(n+1), which lies in [1 - delta,
    1 - delta + 1/(n+1)); a rank one off moves it by 1/(n+1), far beyond the tolerance."""
    reps = 3000
    rng = np.random.default_rng(seed)
    draws = rng.exponential(size=(reps, n))
    radii = np.array([conformal_radius(d, delta) for d in draws])
    cover = np.where(np.isinf(radii), 1.0, 1 - np.exp(-np.minimum(radii, 700)))
    j = conformal_rank(n, delta)
    expected = min(j, n + 1) / (n + 1) if j <= n else 1.0
    assert 1 - delta - 1e-12 <= expected < 1 - delta + 1 / (n + 1) + 1e-12
    # the coverage of the j-th of n uniforms is Beta(j, n + 1 - j): its sd over reps draws
    sd = math.sqrt(expected * (1 - expected) / (n + 2) / reps) if j <= n else 0.0
    assert abs(cover.mean() - expected) <= 5 * sd + 1e-12, (cover.mean(), expected, sd)
    assert cover.mean() >= 1 - delta - 5 * sd - 1e-12
    assert cover.mean() <= 1 - delta + 1 / (n + 1) + 5 * sd + 1e-12


def test_the_radius_covers_half_normal_test_scores():
    """Half-normal scores, many test draws per calibration set: the coverage of fresh scores
    averaged over sets is within the guarantee (binomial tolerance)."""
    rng = np.random.default_rng(7)
    n, delta, reps, tests = 59, 0.05, 2000, 50
    covered = [np.mean(np.abs(rng.standard_normal(tests))
                       <= conformal_radius(np.abs(rng.standard_normal(n)), delta))
               for _ in range(reps)]
    sd = math.sqrt(0.05 * 0.95 / (reps * tests) + 0.95 * 0.05 / (n + 2) / reps)
    assert 1 - delta - 5 * sd <= np.mean(covered) <= 1 - delta + 1 / (n + 1) + 5 * sd


@pytest.mark.parametrize("n, delta, rank", [
    (9, 0.1, 9),     # crepes' int((1 - 0.9) * 10) - 1 gives no finite interval here
    (19, 0.1, 18),   # and the 19th of 19 here
    (9, 0.3, 7),
    (99, 0.45, 55),  # 100 * (1 - 0.45) is 55.00000000000001 in floats: ceil 56
    (19, 0.05, 19),
    (18, 0.05, 19),  # more than n: too few scores for delta
    (99, 0.05, 95),
])
def test_the_rank_is_exact_in_decimal(n, delta, rank):
    assert conformal_rank(n, delta) == rank
    scores = np.random.default_rng(n).permutation(np.arange(1.0, n + 1))
    assert conformal_radius(scores, delta) == (rank if rank <= n else math.inf)


@given(delta=st.floats(0.001, 0.999))
def test_min_scores_is_the_fewest_scores_with_a_finite_radius(delta):
    m = min_scores(delta)
    assert conformal_rank(m, delta) <= m
    assert m == 1 or conformal_rank(m - 1, delta) > m - 1
    assert math.isinf(conformal_radius(np.ones(m - 1), delta)) or m == 1
    assert conformal_radius(np.arange(1.0, m + 1), delta) == conformal_rank(m, delta)


# ------------------------------------------------------------------------- k-step errors
@pytest.fixture(scope="module")
def tiny_run():
    """A short closed loop of the lead planner with the tests' DMD model."""
    world, cost = World(), FollowerCost()
    leader = LeaderSpec(name="lead", problem="lead", lead=LeadSpec())
    from stackguide.control.config import PlannerConfig

    model = dmd_model()
    planner = make_planner(PlannerConfig(name="dmd", learner="dmd"), world, leader, cost, model)
    run = guide(planner, world, heading_state(1.0, 8.0, 1.0), heading_state(0.1, 8.5, 0.1),
                TrueFollower(cost, world), max_steps=14)
    return model, run


def brute_force_errors(model, xl, xf, ul, horizon):
    k_steps = len(ul)
    out = np.full((k_steps, horizon), np.nan)
    for t in range(k_steps):
        for k in range(1, horizon + 1):
            if t + k > k_steps or not np.isfinite(xf[t + k]).all():
                continue
            pred = model.rollout(xf[t][None], xl[t:t + k][None], ul[t:t + k][None])[0, k - 1]
            out[t, k - 1] = math.dist(pred[:2], xf[t + k][:2])
    return out


def test_k_step_errors_are_those_of_a_loop_over_windows(tiny_run):
    model, run = tiny_run
    assert len(run.ul) >= H + 2  # windows of every k, and windows cut short by the run's end
    got = k_step_errors(model, run.xl, run.xf, run.ul, H)
    want = brute_force_errors(model, run.xl, run.xf, run.ul, H)
    assert got.shape == (len(run.ul), H)
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)  # NaN where want is
    assert np.isnan(got[-1, 1:]).all() and np.isfinite(got[-1, 0])
    # the one-step error of window t is the model's step from the true state
    z = model.step(model.lift(run.xf[:-1]), run.xl[:-1], run.ul)
    np.testing.assert_allclose(got[:, 0], np.hypot(*(z[:, :2] - run.xf[1:, :2]).T), atol=1e-12)


def test_a_missing_truth_is_no_window_and_a_diverged_prediction_is_never_covered(tiny_run):
    model, run = tiny_run
    xf = run.xf.copy()
    xf[-1] = np.nan  # as after an infeasible last step
    got = k_step_errors(model, run.xl, xf, run.ul, H)
    k_steps = len(run.ul)
    for t in range(k_steps):
        k = k_steps - t  # the window ending at the last state
        if k <= H:
            assert np.isnan(got[t, k - 1])
    np.testing.assert_allclose(got, brute_force_errors(model, run.xl, xf, run.ul, H))

    class Diverging(NonlinearView):
        def step(self, z, xl, ul):
            return np.full_like(z, np.nan)

    bad = k_step_errors(Diverging(model), run.xl, run.xf, run.ul, H)
    valid = ~np.isnan(brute_force_errors(model, run.xl, run.xf, run.ul, H))
    assert np.isinf(bad[valid]).all() and np.isnan(bad[~valid]).all()
    assert conformal_radius(conformal.scores([bad], 1), 0.05) == math.inf


def test_a_set_alternates_hard_and_paper_like_starts_from_its_own_seed():
    cfg = CalibrateConfig()
    a = set_starts(cfg, SetConfig(seed=1001, runs=6))
    b = set_starts(cfg, SetConfig(seed=1002, runs=6))
    assert [k for k, _, _ in a] == ["hard", "paper_like"] * 3
    followers = np.array([f[:2] for _, _, f in a])
    assert len(np.unique(followers.round(9), axis=0)) == 6  # every follower position distinct
    assert not np.isclose(followers, np.array([f[:2] for _, _, f in b])).all(axis=1).any()
    for kind, leader, follower in a:
        d = math.dist(leader[:2], follower[:2])
        assert d <= 2.0 if kind == "hard" else 0.6 <= d <= 1.1


def test_the_default_config_bounds_the_lead_planners_horizon():
    cli.register_schema("calibrate", CalibrateConfig)
    cfg = cli.compose("calibrate", ["planner=dmd"])
    assert cfg.leader.problem == "lead" and cfg.leader.lead.horizon == H
    assert cfg.delta == 0.05 and cfg.model.path == "models/dmd/n10000/s0"
    seeds = {cfg.calibration.seed, cfg.coverage.seed}
    assert len(seeds) == 2 and not seeds & conformal.REPORTED_START_SEEDS


# ------------------------------------------------------------------------- bounds.json
def write(path, text):
    path.write_text(text)
    return path


@pytest.mark.parametrize("text, message", [
    ('{"delta": 0.05}', "missing field radius_m"),
    ('{"delta": 0.05, "radius_m": [0.1], "n": 3}', "unknown fields ['n']"),
    ('{"delta": 0, "radius_m": [0.1]}', "field delta=0: expected a miscoverage level in (0, 1)"),
    ('{"delta": true, "radius_m": [0.1]}', "field delta=True"),
    ('{"delta": 0.05, "radius_m": []}', "field radius_m=[]: expected a non-empty list"),
    ('{"delta": 0.05, "radius_m": [0.1, -0.2]}', "field radius_m[1]=-0.2: expected a finite"),
    ('{"delta": 0.05, "radius_m": [0.1, null]}', "field radius_m[1]=None"),
    ('{"delta": 0.05, "radius_m": [NaN]}', "not valid JSON (NaN is not a JSON number"),
    ('{"delta": 0.05, "radius_m": [0.1, 0.2]}', "field radius_m has 2 radii, expected 10"),
    ('[0.1]', "a list, expected an object with fields delta, radius_m"),
    ('{"delta": 0.05,', "not valid JSON"),
])
def test_a_bad_bounds_file_is_one_error_naming_the_file_and_field(tmp_path, text, message):
    path = write(tmp_path / "bounds.json", text)
    with pytest.raises(DataFileError) as err:
        load_bounds(path, horizon=H)
    assert str(err.value).startswith(f"{path}: ") and message in str(err.value), err.value
    assert "\n" not in str(err.value)


def test_bounds_load_from_the_file_or_its_folder(tmp_path):
    path = write(tmp_path / "bounds.json", '{"delta": 0.1, "radius_m": [0.2, 0.35, 0.5]}')
    for where in (path, tmp_path):
        b = load_bounds(where, horizon=3)
        assert b.delta == 0.1 and b.radius_m == (0.2, 0.35, 0.5) and b.horizon == 3
        assert b.path == path
    with pytest.raises(DataFileError, match=r"bounds\.json"):
        load_bounds(tmp_path / "missing")


# ------------------------------------------------------------------------- the stage
def run_stage(*overrides, cwd):
    return stages.run_stage("calibrate", *overrides, cwd=cwd)


@pytest.fixture()
def model_dir(tmp_path):
    path = tmp_path / "models" / "dmd"
    dmd_model().save(path, meta={"note": "test", "n": 400, "seed": 0}, **FIT_DATA)
    return path


@pytest.mark.parametrize("overrides, message", [
    (["delta=0"], "delta=0.0: expected a miscoverage level in (0, 1)"),
    (["delta=1"], "delta=1.0: expected a miscoverage level in (0, 1)"),
    (["delta=-0.5"], "delta=-0.5: expected a miscoverage level in (0, 1)"),
    (["calibration.runs=0"], "calibration.runs=0: expected an integer in 1..10000"),
    (["coverage.runs=0"], "coverage.runs=0: expected an integer in 1..10000"),
    (["calibration.runs=1", "guidance.max_steps=12"],
     "calibration.runs=1: expected enough runs for delta=0.05: the radius needs at least 19"),
    (["calibration.seed=3"], "calibration.seed=3: expected a start seed disjoint from the "
                             "reported and tuning sets"),
    (["coverage.seed=1001"], "coverage.seed=1001: expected a seed other than calibration.seed"),
    (["model.path=NOMODEL"], "model.path='NOMODEL': expected a saved model folder"),
    (["model.path=FILE"], "model.path='FILE': expected a saved model folder"),
    (["planner=koopman"], "planner='koopman': expected the planner of the model at model.path"),
    (["planner=model_based"], "planner.kind='model_based': expected learned"),
    (["workers=0"], "workers=0: expected an integer in 1..")])
def test_bad_input_stops_the_stage_with_one_line(tmp_path, model_dir, overrides, message,
                                                 store_untouched):
    (tmp_path / "empty").mkdir()
    (tmp_path / "file").write_text("x")
    subs = {"NOMODEL": str(tmp_path / "empty"), "FILE": str(tmp_path / "file")}
    overrides = [o.replace("NOMODEL", subs["NOMODEL"]).replace("FILE", subs["FILE"])
                 for o in overrides]
    message = message.replace("NOMODEL", subs["NOMODEL"]).replace("FILE", subs["FILE"])
    out = tmp_path / "out"
    planner = [] if any(o.startswith("planner=") for o in overrides) else ["planner=dmd"]
    res = run_stage(*planner, f"model.path={model_dir}", f"out={out}", *overrides,
                    cwd=tmp_path)
    assert res.returncode == 2, res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1, res.stderr
    assert lines[0].startswith("error: calibrate: ") and message in lines[0], lines[0]
    assert not out.exists() and store_untouched()


def test_a_damaged_model_stops_the_stage_with_one_line(tmp_path, model_dir, store_untouched):
    meta = model_dir / "model.json"
    meta.chmod(0o644)
    meta.write_text(meta.read_text().replace('"learner": "dmd"', '"learner": "magic"'))
    res = run_stage("planner=dmd", f"model.path={model_dir}", f"out={tmp_path / 'out'}",
                    cwd=tmp_path)
    assert res.returncode == 2 and len(res.stderr.strip().splitlines()) == 1, res.stderr
    assert "unknown learner 'magic'" in res.stderr and str(meta) in res.stderr
    assert store_untouched()


def strict(text):
    def refuse(name):
        raise ValueError(name)
    return json.loads(text, parse_constant=refuse)


@pytest.mark.slow
def test_the_stage_writes_bounds_a_planner_can_load_and_the_numbers_behind_them(tmp_path,
                                                                              model_dir):
    out = tmp_path / "cal"
    res = run_stage("planner=dmd", f"model.path={model_dir}", f"out={out}",
                    "calibration.runs=3", "coverage.runs=2", "workers=1",
                    "guidance.max_steps=40", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    files = ["bounds.json", "calibration.csv", "calibration.json", "config.json", "errors.npz"]
    assert sorted(p.name for p in out.iterdir()) == sorted([".stackguide-output.json", *files])
    assert strict((out / ".stackguide-output.json").read_text()) == {"files": files,
                                                                      "stage": "calibrate"}
    bounds = strict((out / "bounds.json").read_text())
    assert list(bounds) == ["delta", "radius_m"] and bounds["delta"] == 0.05
    radii = np.array(bounds["radius_m"])
    assert radii.shape == (H,) and np.isfinite(radii).all() and (radii > 0).all()
    assert (np.diff(radii) >= 0).all(), radii  # in practice: errors grow with the horizon
    assert load_bounds(out, horizon=H).radius_m == tuple(radii)

    # the radii and the coverage, recomputed from every window's error
    report = strict((out / "calibration.json").read_text())
    with np.load(out / "errors.npz", allow_pickle=False) as z:
        cal, cov = z["calibration"], z["coverage"]
        steps, kinds = z["calibration_steps"], z["calibration_kinds"]
    assert cal.shape[0] == 3 and cov.shape[0] == 2 and list(kinds) == ["hard", "paper_like",
                                                                       "hard"]
    for k in range(1, H + 1):
        s = np.sort(cal[:, :, k - 1][~np.isnan(cal[:, :, k - 1])])
        n = len(s)
        assert n == sum(max(int(m) - k + 1, 0) for m in steps) == report["windows"][
            "calibration"][k - 1]
        j = math.ceil((n + 1) * 0.95 - 1e-9)
        assert radii[k - 1] == s[j - 1] and report["rank"][k - 1] == j
        c = cov[:, :, k - 1][~np.isnan(cov[:, :, k - 1])]
        assert report["coverage"][k - 1] == pytest.approx(np.mean(c <= radii[k - 1]))
    sets = report["sets"]
    assert sets["calibration"]["seed"] == 1001 and sets["coverage"]["seed"] == 1002
    assert sets["calibration"]["runs"] == 3 and sum(sets["coverage"]["outcomes"].values()) == 2
    model = report["model"]
    assert model["learner"] == "dmd" and model["data_md5"] == FIT_DATA["data_md5"]
    assert model["world"] == World().fingerprint() and model["path"] == str(model_dir)
    table = np.genfromtxt(out / "calibration.csv", delimiter=",", names=True)
    np.testing.assert_allclose(table["radius_m"], radii, rtol=1e-5)
    np.testing.assert_allclose(table["coverage"], report["coverage"], rtol=1e-5)
    settings_ = strict((out / "config.json").read_text())
    assert settings_["calibration"] == {"seed": 1001, "runs": 3} and "out" not in settings_
    assert settings_["leader"]["lead"]["horizon"] == H

    runs = mlflow.search_runs(experiment_names=["calibrate"])
    assert len(runs) == 1 and runs.loc[0, "status"] == "FINISHED"
    assert runs.loc[0, "tags.learner"] == "dmd"
    for k in range(1, H + 1):
        assert runs.loc[0, f"metrics.radius_m_k{k}"] == pytest.approx(radii[k - 1])
        assert runs.loc[0, f"metrics.coverage_k{k}"] == pytest.approx(report["coverage"][k - 1])
    client = mlflow.MlflowClient()
    artifacts = [a.path for a in client.list_artifacts(runs.loc[0, "run_id"], "calibrate")]
    assert "calibrate/bounds.json" in artifacts

    # a second run replaces its own output; the result does not depend on the workers
    again = run_stage("planner=dmd", f"model.path={model_dir}", f"out={out}",
                      "calibration.runs=3", "coverage.runs=2", "workers=2",
                      "guidance.max_steps=40", cwd=tmp_path)
    assert again.returncode == 0, again.stderr
    assert strict((out / "bounds.json").read_text()) == bounds


def test_the_config_refuses_what_validate_names(tmp_path, model_dir):
    """In-process: the same checks, and a config that passes them."""
    ok = CalibrateConfig(leader=LeaderSpec(name="lead", problem="lead", lead=LeadSpec()),
                         model=conformal.ModelConfig(str(model_dir)), out=str(tmp_path / "o"),
                         planner=conformal.PlannerConfig(name="dmd", learner="dmd"))
    ok.validate()
    assert ok.horizon == H
    with pytest.raises(ConfigError, match=r"^delta=1\.5: expected"):
        CalibrateConfig(**{**ok.__dict__, "delta": 1.5}).validate()
