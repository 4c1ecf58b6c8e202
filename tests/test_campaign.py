"""Studies that can be compared: paired draws, the two start sets, failure kinds, error rows.

No trained model is needed: the planners are scripted (``FixedControls``-like) or only
configured (``make_jobs`` builds none).
"""

import hashlib
import json
import math
import os
import time
from pathlib import Path

import forkserver
import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from test_study import GOLDEN_SHA256

from stackguide.analysis.jobs import make_jobs
from stackguide.analysis.sampling import sample_paper_like_pairs, sample_start_pairs
from stackguide.analysis.study_config import (
    ConditionConfig,
    SpreadConfig,
    StartsConfig,
    StudyConfig,
)
from stackguide.base.errors import ConfigError
from stackguide.base.settings import study_settings
from stackguide.control.config import GuidanceConfig, PlannerConfig
from stackguide.control.guidance import FAILURES, GuidanceRun, classify_run, guide
from stackguide.control.planners import FixedControls, LeaderSpec
from stackguide.pipeline.studies import run_stage
from stackguide.sim.world import World, heading_state
from stages import stage_argv

ROOT = Path(__file__).resolve().parents[1]
W = World()
PAPER = W
CONDITIONS = [ConditionConfig("nominal"), ConditionConfig("weights", [0.7, 1.3]),
              ConditionConfig("noise", noise=0.05),
              ConditionConfig("both", [0.5, 1.5], noise=0.02)]


# ---------------------------------------------------------------- pairing
def _study(planners, conditions=CONDITIONS, seed=11):
    return StudyConfig(world=PAPER, planners=planners, conditions=list(conditions),
                       starts=StartsConfig(count=6, seed=4),
                       spread=SpreadConfig(seeds=[1, 2], starts=3), seed=seed)


def _draws(jobs):
    """(condition, start) -> the set of (start pair, cost, noise seed) its jobs got."""
    out: dict = {}
    for j in jobs:
        out.setdefault((j.condition, j.start), set()).add(
            (j.leader0, j.follower0, j.cost, j.noise, j.noise_seed))
    return out


def test_every_planner_faces_the_same_follower_on_the_same_start():
    one = make_jobs(_study({"a": PlannerConfig("a", "model_based")}))
    three_cfg = _study({"b": PlannerConfig("b", "learned", "dmd"),
                        "a": PlannerConfig("a", "model_based"),
                        "c": PlannerConfig("c", "learned", "koopman")})
    three = make_jobs(three_cfg)
    d1, d3 = _draws(one), _draws(three)
    # one draw per (condition, start), shared by every planner and model seed (spread too)
    assert all(len(v) == 1 for v in d3.values())
    assert d1 == d3 and len(d1) == len(CONDITIONS) * 6
    spread = [j for j in three if j.model_seed in (1, 2)]
    assert len(spread) == 2 * 2 * 3 and {j.condition for j in spread} == {"nominal"}
    # the draws are real draws: perturbed weights and noise seeds differ between starts
    weights = [next(iter(d1[("weights", i)]))[2] for i in range(6)]
    assert len({w.q_target for w in weights}) == 6
    assert len({next(iter(d1[("noise", i)]))[4] for i in range(6)}) == 6
    assert next(iter(d1[("nominal", 0)]))[2] == three_cfg.follower
    # nor do they depend on the order or the set of the other conditions
    alone = _draws(make_jobs(_study({"a": PlannerConfig("a", "model_based")},
                                    conditions=[CONDITIONS[3], CONDITIONS[1]])))
    assert alone[("weights", 5)] == d1[("weights", 5)] and alone[("both", 2)] == d1[("both", 2)]
    # and another study seed gives other draws
    other = _draws(make_jobs(_study({"a": PlannerConfig("a", "model_based")}, seed=12)))
    assert other[("weights", 0)] != d1[("weights", 0)]


def test_condition_names_must_be_distinct_as_the_draws_and_cells_are_keyed_by_them():
    cfg = _study({"a": PlannerConfig("a", "model_based")},
                 conditions=[ConditionConfig("x"), ConditionConfig("x", noise=0.1)])
    with pytest.raises(ConfigError, match=r"^conditions=\['x', 'x'\]: expected distinct"):
        cfg.validate()


def test_a_noise_no_observation_survives_is_refused_before_the_study_and_never_faked():
    """Rejection sampling of the noisy observation: at a std where almost no draw is a valid
    position the study is refused by its key before it runs, and a run that still meets
    such a state ends with an error instead of the true state passed off as observed."""
    from stackguide.analysis.observation import noise_acceptance, noisy_observation

    assert noise_acceptance(W, 0.05) == 1.0  # the robustness study's levels pass untouched
    assert noise_acceptance(W, 1e3) < 1e-3
    cfg = _study({"a": PlannerConfig("a", "model_based")},
                 conditions=[ConditionConfig("x"), ConditionConfig("far", noise=1e3)])
    with pytest.raises(ConfigError, match=r"^conditions\[1\]\.noise=1000\.0: expected a "
                       r"standard deviation whose draws .* \(0\.0% are\)$"):
        cfg.validate()
    x = np.array([5.0, 5.0, 0.0, 1.0])
    with pytest.raises(RuntimeError, match=r"no valid noisy observation .* in 100 draws"):
        noisy_observation(x, W, 1e3, np.random.default_rng(0))


# ---------------------------------------------------------------- start sets
def test_the_hard_set_through_the_config_is_the_golden_draw():
    """Without a separation the draw is the original one; with it, every leader keeps it."""
    apart = World(separation=0.0)
    leader, follower = StartsConfig().sample(apart)  # kind: hard, the studies' default
    assert hashlib.sha256(leader.tobytes() + follower.tobytes()).hexdigest() == GOLDEN_SHA256
    kept, follower_kept = StartsConfig().sample(W)
    np.testing.assert_array_equal(follower_kept[:, :2], follower[:, :2])  # drawn first
    assert (np.hypot(*(kept[:, :2] - follower[:, :2]).T) >= W.separation).all()


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 80),
       lo=st.floats(0.1, 1.5), width=st.floats(0.0, 1.0), offset=st.floats(0.0, 180.0),
       goal=st.floats(0.0, 8.0))
def test_paper_like_starts_meet_their_definition(seed, n, lo, width, offset, goal):
    apart = World(separation=0.0)  # leader distances from 0.1, below the default separation
    hi = lo + width
    leader, follower = sample_paper_like_pairs(apart, n, seed, (lo, hi), offset, goal)
    assert leader.shape == follower.shape == (n, 3)
    assert W.is_valid(leader[:, :2]).all() and W.is_valid(follower[:, :2]).all()
    assert (W.distance_to_target(follower[:, :2]) >= goal).all()
    d = np.linalg.norm(leader[:, :2] - follower[:, :2], axis=1)
    assert ((d >= lo - 1e-12) & (d <= hi + 1e-12)).all()
    to_goal = np.asarray(W.target) - leader[:, :2]
    bearing = np.arctan2(to_goal[:, 1], to_goal[:, 0])
    off = np.rad2deg(np.angle(np.exp(1j * (leader[:, 2] - bearing))))
    assert (np.abs(off) <= offset + 1e-9).all()
    assert (np.abs(leader[:, 2]) <= np.pi).all() and (np.abs(follower[:, 2]) <= np.pi).all()
    again = sample_paper_like_pairs(apart, n, seed, (lo, hi), offset, goal)
    np.testing.assert_array_equal(again[0], leader)
    # the same follower positions as the hard set of that seed
    np.testing.assert_array_equal(sample_start_pairs(W, n, seed, 2.0, goal)[1][:, :2],
                                  follower[:, :2])


def test_paper_like_set_from_the_config_spreads_over_its_ranges():
    cfg = StartsConfig(kind="paper_like", count=2000, seed=1)
    cfg.validate(W)
    leader, follower = cfg.sample(W)
    d = np.linalg.norm(leader[:, :2] - follower[:, :2], axis=1)
    assert d.min() < 0.62 and d.max() > 1.08  # uniform over [0.6, 1.1], not a point
    bearing = np.arctan2(*(np.asarray(W.target) - leader[:, :2]).T[::-1])
    off = np.rad2deg(np.angle(np.exp(1j * (leader[:, 2] - bearing))))
    assert off.min() < -60 and off.max() > 60


@pytest.mark.parametrize(("starts", "message"), [
    (StartsConfig(min_goal_distance=100.0), "starts.min_goal_distance=100.0: expected a "
     "distance in [0, 12.6) (the farthest point of the box from the destination)"),
    (StartsConfig(kind="easy"), "starts.kind='easy': expected one of hard, paper_like, group"),
    (StartsConfig(leader_distance=[1.1, 0.6]),
     "starts.leader_distance=[1.1, 0.6]: expected [lo, hi] with 0 < lo <= hi"),
    (StartsConfig(heading_offset_deg=-5.0),
     "starts.heading_offset_deg=-5.0: expected an angle in [0, 180] degrees"),
])
def test_impossible_start_requests_are_refused_by_validate(starts, message):
    with pytest.raises(ConfigError) as err:
        StudyConfig(world=PAPER, starts=starts,
                    conditions=[ConditionConfig("alone", alone=True)]).validate()
    assert str(err.value) == message


@pytest.mark.parametrize(("sample", "message"), [
    # allowed by the box, but almost no valid position is that far: bounded, not endless
    (lambda: sample_start_pairs(W, 100, 0, min_goal_distance=12.55),
     "starts.min_goal_distance=12.55: expected a distance that leaves valid follower "
     "positions (only 0 of 100 found in 80000 uniform draws)"),
    (lambda: sample_paper_like_pairs(W, 100, 0, leader_distance=(20.0, 30.0)),
     "starts.leader_distance=[20.0, 30.0]: expected a range that leaves a valid leader "
     "position near every follower (none found for 100 of 100, e.g. the follower at "
     "[1.393, 3.286], in 200 rounds)"),
])
def test_an_impossible_draw_fails_fast_naming_the_key(sample, message):
    start = time.perf_counter()
    with pytest.raises(ConfigError) as err:
        sample()
    assert time.perf_counter() - start < 2.0
    assert str(err.value) == message


def test_the_stage_stops_an_impossible_draw_on_one_line(tmp_path, store_untouched):
    """Past the pre-flight check (the box allows the distance), the draw itself stops the
    stage: exit status 2, one line, nothing written, no tracked run."""
    out = tmp_path / "runs" / "no_guidance"
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src")}
    res = forkserver.run([*stage_argv("no_guidance"), "starts.min_goal_distance=12.55",
                          "starts.count=10", f"out={out}"],
                         cwd=tmp_path, capture_output=True, text=True, env=env, timeout=300)
    assert res.returncode == 2, res.stderr
    assert res.stderr.strip() == (
        "error: no_guidance: starts.min_goal_distance=12.55: expected a distance that leaves "
        "valid follower positions (only 0 of 10 found in 8000 uniform draws)")
    assert not out.exists() and store_untouched()


# ---------------------------------------------------------------- failure kinds
def _run(points, reason="max_steps", ul=None, nan_last=False):
    """A hand-built run whose follower visits ``points`` (K+1, 2); the leader stays at (5, 5)
    and applies ``ul`` (K, 2) (default: driving, (1, 0) each step)."""
    p = np.asarray(points, dtype=float)
    k = len(p) - 1
    xf = heading_state(p[:, 0], p[:, 1], np.zeros(k + 1))
    if nan_last:
        xf[-1] = np.nan
    ul = np.tile([1.0, 0.0], (k, 1)) if ul is None else np.asarray(ul, dtype=float)
    return GuidanceRun(np.tile(heading_state(5.0, 5.0, 0.0), (k + 1, 1)), xf, ul,
                       np.zeros((k, 2)), np.zeros(k), np.zeros(k, int), np.full(k, "ok"),
                       np.zeros(k, bool), reason)


def _line(a, b, n):
    return np.linspace(a, b, n)


# a point of clearance 0.01 on the circle at (7, 2) (radius 1, margin 0.1), and its approach
ON_MARGIN = (7.0 - 1.11, 2.0)
PINNED = np.vstack([_line((3.0, 0.5), ON_MARGIN, 11), np.tile(ON_MARGIN, (25, 1))])
FAR = _line((1.0, 5.0), (4.0, 5.0), 40)  # open space, far from the destination


def _classify(run, **kw):
    return classify_run(run, W, LeaderSpec(), **kw)


def test_each_failure_kind_by_its_rule():
    # reached: within 0.5, so within 1.0 too
    c = _classify(_run(_line((7.0, 7.0), (8.7, 8.7), 8), "reached"))
    assert c == {"failure": "", "min_distance": pytest.approx(math.hypot(0.3, 0.3)),
                 "success_r0.5": True, "success_r1.0": True}
    # collision: the colliding state is not a success, even within 1.0 ...
    c = _classify(_run([(7.0, 7.0), (7.8, 7.8), (8.4, 8.4)], "collision_leader"))
    assert c["failure"] == "collision" and not c["success_r1.0"]
    assert c["min_distance"] == pytest.approx(0.6 * math.sqrt(2))
    # ... but a pass within 1.0 before it is
    c = _classify(_run([(7.0, 7.0), (8.4, 8.4), (6.0, 6.0), (5.0, 5.0)],
                       "collision_follower"))
    assert c["failure"] == "collision" and c["success_r1.0"] and not c["success_r0.5"]
    # standstill: she stops for the last 20 steps (mean u^T R u 2 * 0.02^2 = 8e-4 < 1e-3)
    stop = np.vstack([np.tile([1.0, 0.0], (15, 1)), np.tile([0.02, 0.0], (20, 1))])
    c = _classify(_run(PINNED, ul=stop))
    assert c["failure"] == "standstill"  # before pinned: he is pinned too
    # just above the threshold (2 * 0.025^2 = 1.25e-3) she moves: he is pinned
    moving = np.vstack([np.zeros((15, 2)), np.tile([0.025, 0.0], (20, 1))])
    assert _classify(_run(PINNED, ul=moving))["failure"] == "pinned"
    # a follower alone: his leader stands by design, so no standstill
    assert _classify(_run(PINNED, ul=stop), guided=False)["failure"] == "pinned"
    assert _classify(_run(FAR, ul=np.zeros((39, 2))), guided=False)["failure"] == "wandering"
    # not pinned when he still moves along the margin, or stands off it
    slide = PINNED.copy()
    slide[-5:, 1] += 0.06
    slide[-5:, 0] = 7.0 - np.sqrt(1.11**2 - 0.06**2)  # still 0.01 from the margin
    assert float(W.min_clearance(slide[-1])) == pytest.approx(0.01)
    assert _classify(_run(slide))["failure"] == "wandering"
    off = PINNED.copy()
    off[11:, 0] -= 0.02  # clearance 0.03
    assert _classify(_run(off))["failure"] == "wandering"
    # near miss: within 1.0 once (0.8 away), then gone
    miss = np.vstack([_line((6.0, 6.0), (9.0, 8.2), 10), _line((9.0, 8.2), (9.0, 5.0), 10)])
    c = _classify(_run(miss))
    assert c["failure"] == "near_miss" and c["success_r1.0"] and not c["success_r0.5"]
    assert c["min_distance"] == pytest.approx(0.8)
    # wandering
    c = _classify(_run(FAR))
    assert c == {"failure": "wandering", "min_distance": pytest.approx(math.hypot(5, 4)),
                 "success_r0.5": False, "success_r1.0": False}
    # follower_infeasible: judged on his finite states (NaN last one)
    c = _classify(_run(np.vstack([PINNED, PINNED[-1:]]), "follower_infeasible",
                       nan_last=True))
    assert c["failure"] == "pinned" and np.isfinite(c["min_distance"])
    # a short run: the window is the whole run
    assert _classify(_run(FAR[:4], ul=np.zeros((3, 2))))["failure"] == "standstill"


def test_a_real_leader_standing_still_is_a_standstill():
    apart = World(separation=0.0)
    run = guide(FixedControls(apart), apart, heading_state(3.0, 5.0, 0.0),
                heading_state(1.0, 5.0, 0.0), max_steps=25)
    assert run.reason == "max_steps"
    assert _classify(run)["failure"] == "standstill"


def test_a_follower_walking_into_the_standing_leader_breaks_the_separation():
    """The same run in the world of robots kept 0.2 m apart: he walks up to her (his cost pulls
    him toward her) and the run ends there, the failure kind and hit saying so; the sampled
    distances before the last step all kept the separation."""
    run = guide(FixedControls(W), W, heading_state(3.0, 5.0, 0.0), heading_state(1.0, 5.0, 0.0),
                max_steps=25)
    assert run.reason == "separation" and run.hit.startswith("leader and follower ")
    assert _classify(run)["failure"] == "separation"
    gaps = np.hypot(*(run.xl[:-1, :2] - run.xf[:-1, :2]).T)
    assert (gaps >= W.separation).all()


# ---------------------------------------------------------------- errors
class Flaky:
    """A leader driving a slow curve whose third plan raises from the start with the follower at
    ``bad`` (a solver crash mid-run)."""

    def __init__(self, world, bad):
        self.inner, self.bad = FixedControls(world, (0.5, 0.3)), bad
        self.calls, self.doomed = 0, False

    def reset(self):
        self.calls, self.doomed = 0, False

    def plan(self, xl, xf):
        if self.calls == 0:
            self.doomed = bool(np.allclose(xf[:2], self.bad[:2]))
        self.calls += 1
        if self.doomed and self.calls == 3:
            raise ValueError("solver blew up\n  at iteration 7")
        return self.inner.plan(xl, xf)


def test_a_failing_run_and_an_unbuildable_planner_become_error_rows(tmp_path, monkeypatch,
                                                                    caplog):
    import stackguide.control.planners as planners_mod

    cfg = StudyConfig(name="errors", world=PAPER,
                      planners={"steady": PlannerConfig("steady", "model_based"),
                                "broken": PlannerConfig("broken", "model_based")},
                      starts=StartsConfig(count=3, seed=2),
                      conditions=[ConditionConfig("nominal"),
                                  ConditionConfig("weights", [0.8, 1.2])],
                      guidance=GuidanceConfig(max_steps=5), workers=1,
                      out=str(tmp_path / "runs" / "errors"))
    cfg.validate()
    bad = make_jobs(cfg)[1].follower0  # start 1

    def fake_make_planner(pcfg, world, leader, follower, model, margins=None, group=None):
        if pcfg.name == "broken":
            raise RuntimeError("no solver\nfound")
        return Flaky(world, bad)

    monkeypatch.setattr(planners_mod, "make_planner", fake_make_planner)
    with caplog.at_level("WARNING", logger="stackguide.analysis.campaign"):
        run_stage(cfg)
    out = Path(cfg.out)
    res = pd.read_csv(out / "results.csv")  # NaN and "" are both empty fields
    assert len(res) == 2 * 2 * 3
    err = res[res.failure == "error"]
    steady_err = err[err.planner == "steady"]
    assert sorted(steady_err.start) == [1, 1] and (steady_err.reason == "error").all()
    assert (steady_err.error_message == "ValueError: solver blew up at iteration 7").all()
    broken = res[res.planner == "broken"]
    assert (broken.failure == "error").all() and len(broken) == 6
    assert (broken.error_message ==
            "building planner broken: RuntimeError: no solver found").all()
    assert err[["steps", "final_distance", "min_distance", "control_cost"]].isna().all().all()
    assert not err.success.any() and not err["success_r1.0"].any()
    ok = res[res.failure != "error"]
    assert len(ok) == 4 and ok.error_message.isna().all()
    assert set(ok.failure) <= set(FAILURES[:-1]) and ok.steps.between(1, 5).all()
    assert list(res.columns[:3]) == ["success", "reason", "steps"]
    # one warning per error row
    warned = [r for r in caplog.records if "failed: " in r.getMessage()]
    assert len(warned) == 8
    summary = pd.read_csv(out / "summary.csv")
    cell = summary.set_index(["condition", "planner"])
    assert cell.loc[("nominal", "steady"), "failure_error"] == 1
    assert cell.loc[("nominal", "steady"), "runs"] == 3
    assert cell.loc[("weights", "broken"), "failure_error"] == 3
    assert math.isnan(cell.loc[("weights", "broken"), "planning_ms_median"])
    assert math.isnan(cell.loc[("weights", "broken"), "median_min_distance"])
    kinds = [f"failure_{k}" for k in FAILURES if k]
    assert (summary[kinds].sum(axis=1) + summary.successes == summary.runs).all()
    for r in ("0.5", "1.0"):
        assert {f"success_rate_r{r}", f"success_r{r}_lo", f"success_r{r}_hi"} <= set(summary)
    assert json.loads((out / "summary.json").read_text())[0].keys() == set(summary.columns)
    # the resolved settings beside the results, as the report reads them
    settings = json.loads((out / "config.json").read_text())
    assert settings == json.loads(json.dumps(study_settings(cfg)))
    assert settings["guidance"]["max_steps"] == 5 and settings["starts"]["count"] == 3
    assert [c["name"] for c in settings["conditions"]] == ["nominal", "weights"]
    assert "out" not in settings and "workers" not in settings
    assert "lead" not in settings["leader"]  # the paper's problem has no lead knobs
    with np.load(out / "trajectories.npz") as z:
        xf, steps = z["xf"], z["steps"]
    assert xf.shape == (12, 6, 4)
    k = int(steady_err.index[0])
    np.testing.assert_allclose(xf[k, 0], heading_state(*bad))  # the start, then NaN
    assert np.isnan(xf[k, 1:]).all() and np.isnan(steps[k])
