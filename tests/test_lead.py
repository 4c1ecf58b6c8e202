"""The lead planner (ours): batched rollouts equal one-candidate rollouts, exact rollouts are the
follower's best responses, clamped predictions and the leader stay valid, and closed loops from
the paper's starts reach the destination."""

import dataclasses

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from omegaconf import OmegaConf
from planning_helpers import dmd_model

from stackguide.base.errors import ConfigError
from stackguide.control.config import PlannerConfig
from stackguide.control.guidance import TrueFollower, guide
from stackguide.control.lead import _PROBES, make_lead_planner
from stackguide.control.planners import LeaderSpec, LeadSpec, make_planner
from stackguide.models.dmd import DMD
from stackguide.sim import compiled
from stackguide.sim.follower import FollowerCost, best_response
from stackguide.sim.world import World, heading_state

W = World()
STARTS = {  # conf/start/{A,B,C}.yaml
    name: tuple(heading_state(*OmegaConf.load(f"conf/start/{name}.yaml")[robot])
                for robot in ("leader", "follower"))
    for name in "ABC"}


def exact_planner(**knobs):
    return make_lead_planner(W, LeadSpec(**knobs), FollowerCost(), None)


def dmd_planner(**knobs):
    return make_lead_planner(W, LeadSpec(**knobs), None, dmd_model())


def valid_state(rng: np.random.Generator) -> np.ndarray:
    while True:
        p = rng.uniform(W.lower, W.upper, 2)
        if W.is_valid(p):
            return heading_state(p[0], p[1], rng.uniform(-np.pi, np.pi))


@pytest.mark.parametrize("make", [exact_planner, dmd_planner], ids=["exact", "dmd"])
def test_batched_rollout_equals_one_candidate_at_a_time(make):
    planner = make(refine_iterations=0)
    rng = np.random.default_rng(1)
    xl, xf = valid_state(rng), valid_state(rng)
    batch = planner.evaluate(xl, xf, planner.family)
    for i, cand in enumerate(planner.family):
        single = planner.evaluate(xl, xf, cand[None])
        for a, b in zip(batch, single, strict=True):
            np.testing.assert_allclose(a[i], b[0], rtol=0, atol=1e-12)


def test_exact_rollout_is_the_best_response():
    planner = exact_planner()
    for xl, xf in STARTS.values():
        plan = planner.plan(xl, xf)
        pred_l, pred_f = plan.xl, plan.xf
        assert pred_l.shape == pred_f.shape == (planner.horizon + 1, 4)
        for t in range(planner.horizon):
            np.testing.assert_allclose(pred_l[t + 1], W.step(pred_l[t], plan.ul[t]), atol=1e-12)
            u, ok = best_response(pred_f[t][None], pred_l[t + 1][None], FollowerCost(), W)
            assert ok[0]
            np.testing.assert_allclose(pred_f[t + 1], W.step(pred_f[t], u[0]), atol=1e-12)


class Drift(DMD):
    """A deliberately wrong linear model: the follower drifts by a fixed step every step,
    straight through whatever is in the way."""

    def __init__(self, drift):
        super().__init__({})
        theta = np.zeros((4, 10))
        theta[:, :4] = np.eye(4)
        self.theta = theta
        self.drift = np.asarray(drift, dtype=float)

    def step(self, z, xl, ul):
        out = super().step(z, xl, ul)
        out[:, :2] += self.drift
        return out


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**31), angle=st.floats(-np.pi, np.pi), speed=st.floats(0.05, 0.6))
def test_clamp_keeps_every_predicted_follower_position_valid(seed, angle, speed):
    rng = np.random.default_rng(seed)
    model = Drift(speed * np.array([np.cos(angle), np.sin(angle)]))
    planner = make_lead_planner(W, LeadSpec(clamp=True), None, model)
    xl, xf = valid_state(rng), valid_state(rng)
    rolled = planner.evaluate(xl, xf, planner.family)
    xls, xfs = rolled.xl, rolled.xf
    assert W.is_valid(xfs[..., :2]).all()
    assert W.is_valid(xls[..., :2]).all()  # and she, capped by her free run, never collides
    # without the clamp the same model walks him straight on, into whatever is in the way:
    # invalid somewhere exactly when the drift's own line (brute force, dense) leaves the
    # valid set at one of the horizon's samples
    free = make_lead_planner(W, LeadSpec(clamp=False), None, model)
    unclamped = free.evaluate(xl, xf, free.family).xf
    line = xf[:2] + np.arange(1, planner.horizon + 1)[:, None] * model.drift
    crosses = not W.is_valid(line).all()
    assert (~W.is_valid(unclamped[..., :2])).any() == crosses
    if crosses:  # the clamp is what kept him valid: his predicted run stopped short of it
        stopped = np.hypot(*(xfs[:, -1, :2] - xf[:2]).T)
        assert (stopped < planner.horizon * speed - 1e-9).all()


def test_the_clamp_stops_him_at_the_margin_he_would_walk_through():
    """By hand: the circle of radius 1 at (7, 2) with margin 0.1, the follower at (7, 4) and a
    model drifting him 0.3 m straight down a step. Unclamped he is at y = 4 - 0.3 k: inside
    the margin (below y = 3.1) and the body (below y = 3) at k = 4..9. Clamped
    he stops on the margin line, y = 3.1, at k = 3 and stays there."""
    model = Drift(np.array([0.0, -0.3]))
    xf = heading_state(7.0, 4.0, -np.pi / 2)
    xl = heading_state(2.0, 9.5, 0.0)  # far away (and valid): she plays no part in his drift
    y_free = make_lead_planner(W, LeadSpec(clamp=False), None, model).evaluate(
        xl, xf, np.array([[1.0, 0.0]])).xf[0, 1:, 1]
    np.testing.assert_allclose(y_free, 4.0 - 0.3 * np.arange(1, 11), atol=1e-12)
    assert (np.abs(y_free[3:9] - 2.0) < 1.0).all()  # k = 4..9: in the body
    y_cut = make_lead_planner(W, LeadSpec(clamp=True), None, model).evaluate(
        xl, xf, np.array([[1.0, 0.0]])).xf[0, 1:, 1]
    np.testing.assert_allclose(y_cut[:2], [3.7, 3.4], atol=1e-12)
    np.testing.assert_allclose(y_cut[2:], 3.1, atol=1e-6)
    assert W.is_valid(np.column_stack([np.full(10, 7.0), y_cut])).all()
    # the score's cut term: on the margin he is cut by the whole 0.3 m of steps 4..10 (2.1 m;
    # step 3 ends on the line), and cut_weight prices each metre of it, nothing else
    scores = [make_lead_planner(W, LeadSpec(clamp=True, cut_weight=w), None, model).evaluate(
        xl, xf, np.array([[1.0, 0.0]])).score[0] for w in (0.0, 10.0)]
    assert np.isfinite(scores).all()
    np.testing.assert_allclose(scores[1] - scores[0], 10.0 * 2.1, atol=1e-5)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**31))
def test_sliding_leader_stays_valid_near_obstacles(seed):
    """Leaders put on an obstacle's margin, facing anywhere, with the follower anywhere near:
    every policy's move keeps her valid, and a slid aim never points into the obstacle."""
    rng = np.random.default_rng(seed)
    planner = exact_planner()
    ob = W.obstacles[rng.integers(len(W.obstacles))]
    xl = None
    for _ in range(1000):  # a valid point within 0.3 of this obstacle
        p = np.asarray(ob.centre) + rng.uniform(-3, 3, 2)
        if W.is_valid(p) and W.min_clearance(p) < 0.3:
            xl = heading_state(p[0], p[1], rng.uniform(-np.pi, np.pi))
            break
    assert xl is not None
    xf = heading_state(*(xl[:2] + rng.uniform(-1.5, 1.5, 2)), 0.0)
    if not W.is_valid(xf[:2]):
        xf = valid_state(rng)
    rolled = planner.evaluate(xl, xf, planner.family)
    ul, xls = rolled.ul, rolled.xl
    assert W.is_valid(xls[..., :2]).all()
    assert (np.abs(ul[..., 1]) <= W.w_max).all() and (ul[..., 0] >= 0).all()
    assert (ul[..., 0] <= W.v_max).all()


@pytest.mark.parametrize("start", "ABC")
def test_first_plan_moves_him_toward_the_destination(start):
    """The chosen plan's predicted follower ends closer (geodesically) than where he starts, and
    closer than if she stood still for the horizon."""
    xl, xf = STARTS[start]
    planner = exact_planner()
    plan = planner.plan(xl, xf)
    assert plan.success and plan.ul.shape == (planner.horizon, 2)
    field = planner.field
    still = xf[None].copy()
    for _ in range(planner.horizon):
        u, _ = best_response(still, xl[None], FollowerCost(), W)
        still = W.step(still, u)
    start_d, end_d = field.distance(xf[None, :2])[0], field.distance(plan.xf[-1:, :2])[0]
    assert end_d < start_d - 0.3
    assert end_d < field.distance(still[:, :2])[0] - 0.3


@pytest.mark.parametrize("start", "ABC")
@pytest.mark.parametrize("make", [exact_planner, dmd_planner], ids=["exact", "dmd"])
def test_closed_loop_from_the_paper_starts_reaches(make, start):
    run = guide(make(), W, *STARTS[start], TrueFollower(FollowerCost(), W), max_steps=150)
    assert run.reason == "reached", (run.reason, run.steps)
    assert W.is_valid(run.xl[:, :2]).all() and W.is_valid(run.xf[:, :2]).all()
    assert (run.status == "ok").all()


def test_refinement_is_reproducible_and_finds_what_the_family_lacks():
    """A family of one poor policy (gap 3 m, offset 0.8 rad): two cross-entropy iterations
    sample around it and find a plan of strictly lower score from every paper start, whose
    score (recomputed from its predicted follower) is that of its own parameters; ``reset``
    restarts the random stream."""
    poor = {"gaps": [3.0], "offsets": [0.8], "keep_previous": False}
    base, refined = exact_planner(**poor), exact_planner(refine_iterations=2, **poor)
    for xl, xf in STARTS.values():
        refined.reset()
        a = refined.plan(xl, xf)
        refined.reset()
        np.testing.assert_array_equal(refined.plan(xl, xf).ul, a.ul)
        assert a.iterations == 1 + 2 * 20
        predicted = base.field.distance(a.xf[1:, :2])
        score = 0.05 * predicted.sum() + predicted[-1]
        assert score < base.evaluate(xl, xf, base.family).score.min() - 1e-6


def test_make_planner_dispatches_on_the_leader_problem():
    """Under leader=lead, make_planner's planners plan exactly as the lead planners built
    directly (the exact follower for model_based, the model for a learned one); under the
    paper's problem (the default) the same configs give the paper's planners, whose plans
    span its horizon, not the lead horizon."""
    lead = LeaderSpec(problem="lead", name="lead")
    lead.check()
    assert lead.uses_lead and lead.lead == LeadSpec()
    exact_cfg = PlannerConfig(name="model_based", kind="model_based", learner="")
    dmd_cfg = PlannerConfig(name="dmd", learner="dmd")
    xl, xf = STARTS["A"]
    pairs = [(make_planner(exact_cfg, W, lead, FollowerCost(), None), exact_planner()),
             (make_planner(dmd_cfg, W, lead, FollowerCost(), dmd_model()), dmd_planner())]
    for via, direct in pairs:
        np.testing.assert_array_equal(via.plan(xl, xf).ul, direct.plan(xl, xf).ul)
    paper = LeaderSpec()
    assert not paper.uses_lead  # the paper's problem stays the default
    plan = make_planner(exact_cfg, W, paper, FollowerCost(), None).plan(xl, xf)
    assert plan.ul.shape == (paper.horizon, 2) and paper.horizon != LeadSpec().horizon


@pytest.mark.parametrize("key, value, message", [
    ("gaps", [1.0, -1.0], "leader.lead.gaps=-1.0: expected gaps in [0.05, 10] m"),
    ("gaps", [], "leader.lead.gaps=[]: expected 1 to 50 gaps"),
    ("offsets", [4.0], "leader.lead.offsets=4.0: expected offsets in [-pi, pi] rad"),
    ("horizon", 0, "leader.lead.horizon=0: expected an integer in 1..100"),
    ("speed_gain", float("inf"), "leader.lead.speed_gain=inf: expected a number in"),
    ("blend", float("nan"), "leader.lead.blend=nan: expected a number in"),
    ("refine_elite", 21, "leader.lead.refine_elite=21: expected an integer in 1..20"),
    ("cut_weight", -1.0, "leader.lead.cut_weight=-1.0: expected a number in [0.0, 100.0]"),
])
def test_bad_lead_knobs_name_their_key(key, value, message):
    cfg = LeaderSpec(problem="lead", lead=dataclasses.replace(LeadSpec(), **{key: value}))
    with pytest.raises(ConfigError) as err:
        cfg.check()
    assert str(err.value).startswith(message), str(err.value)


@pytest.mark.parametrize("key, value, message", [
    ("q_follower", (1.0, 2.0, 3.0), "leader.q_follower=[1.0, 2.0, 3.0]: expected a list of 2 "
                                    "numbers (a diagonal)"),
    ("q_target_near", (float("nan"), 1.0), "leader.q_target_near=[nan, 1.0]: expected a list of "
                                           "2 numbers (a diagonal) (finite)"),
    ("q_target_far", (-0.1, 0.1), "leader.q_target_far=[-0.1, 0.1]: expected numbers >= 0"),
    ("r", (0.0, 1.0), "leader.r=[0.0, 1.0]: expected positive numbers"),
])
def test_bad_weight_diagonals_name_their_key(key, value, message):
    with pytest.raises(ConfigError) as err:
        dataclasses.replace(LeaderSpec(), **{key: value}).check()
    assert str(err.value).startswith(message), str(err.value)


def test_a_leader_stalled_against_the_diamond_now_guides_home():
    """From this random start (hard set, seed 3, pair 8) the leader came to rest on the
    diamond's upper-left face for good: every candidate slid along the tangent of an
    interpolated grid gradient, which near the vertex mixes the two faces and points a hair
    into the face; her free run along it was 0. The exact normal's tangent is free."""
    xl = heading_state(5.66893277, 9.01683487, -2.17296938)
    xf = heading_state(6.65245002, 8.73335343, -1.02516937)
    run = guide(exact_planner(), W, xl, xf, TrueFollower(FollowerCost(), W))
    assert run.reason == "reached", (run.reason, run.steps)


@settings(max_examples=50, deadline=None)
@given(x=st.floats(0.5, 9.5), gap=st.floats(0.0, 0.25), wall=st.integers(0, 3))
def test_the_sliding_normal_sees_the_box_walls(x, gap, wall):
    """Near a wall of the box, away from the obstacles, the clearance the leader slides by is
    her distance to the wall and its normal points into the box (a leader facing a wall with
    only the obstacles in her clearance stalled there)."""
    lo, hi = W.lower + gap, W.upper - gap
    p = np.array([[x, hi], [x, lo], [hi, x], [lo, x]])[wall][None]
    assume(W.min_clearance(p)[0] > 0.3)
    arrays = W.obstacle_arrays
    clear, nx, ny = compiled.clearance_normal(p, _PROBES, W.lower, W.upper, arrays.kind,
                                              arrays.centre, arrays.scale, arrays.big)
    inward = np.array([(0, -1), (0, 1), (-1, 0), (1, 0)])[wall]
    assert clear[0] == pytest.approx(gap, abs=1e-9)
    np.testing.assert_allclose([nx[0], ny[0]], inward, atol=1e-6)


def test_an_unknown_leader_problem_names_its_key():
    with pytest.raises(ConfigError) as err:
        LeaderSpec(problem="magic").check()
    assert str(err.value) == "leader.problem='magic': expected one of horizon, lead, mppi"
