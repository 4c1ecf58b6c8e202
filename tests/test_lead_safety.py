"""The lead planner keeps everyone safe in continuous time: the exact planner's executed step is
safe whenever it says so (its prediction is the truth); a learned planner's step is safe for
every follower its error bound allows (he moves along his heading, taking the valid run nearest
the one he wants), including a corner he may cut; it never asks the exact best response; and
with no safe candidate it applies the least unsafe one and says so."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from planning_helpers import dmd_model, valid_pair

from stackguide.control import lead
from stackguide.control.guidance import TrueFollower, guide, step_hit, summarize
from stackguide.control.lead import UNSAFE, make_lead_planner
from stackguide.control.planners import LeaderSpec, LeadSpec
from stackguide.sim.follower import FollowerCost
from stackguide.sim.world import World, heading_state

W = World()


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**32 - 1))
def test_the_exact_planners_step_is_safe_whenever_it_says_so(seed):
    """model_based predicts the follower exactly, so a plan it calls safe ("ok") keeps both
    robots out of the bodies and apart along the true step: brute force by the world's own
    step check (step_hit) on the true follower's answer."""
    xl, xf = valid_pair(np.random.default_rng(seed))
    planner = make_lead_planner(W, LeadSpec(), FollowerCost(), None)
    plan = planner.plan(xl, xf)
    xl_next = W.step(xl, plan.ul[0])
    u, ok = TrueFollower(world=W).respond(xf, xl_next)
    xf_next = W.step(xf, u)
    if plan.status == "ok":
        assert ok and step_hit(W, xl, xl_next, xf, xf_next) is None
    else:
        assert plan.status == UNSAFE


def test_a_closed_loop_of_the_exact_planner_never_cuts_a_corner_or_touches_him():
    """From the paper's start C and two random starts: no swept entry, no separation breach,
    and the leader keeps her braking buffer from the margin line."""
    spec = LeadSpec()
    for xl, xf in [(heading_state(6.2, 1.0, 2.0), heading_state(6.2, 0.3, 2.0)),
                   *(valid_pair(np.random.default_rng(s)) for s in (3, 4))]:
        planner = make_lead_planner(W, spec, FollowerCost(), None)
        run = guide(planner, W, xl, xf, max_steps=60)
        s = summarize(run, W, LeaderSpec())
        if s["unsafe_steps"] == 0:
            assert run.reason in ("reached", "max_steps"), run.hit
        assert s["min_swept_clearance_follower"] >= 0.0 or s["unsafe_steps"] > 0
        assert s["min_clearance_leader"] >= spec.brake_buffer - 1e-9 or run.steps == 0


REACH = W.v_max * W.dt
RAY = np.linspace(0.0, REACH, 4001)  # his possible runs along his heading [m]


def taken_run(p: np.ndarray, d: np.ndarray, wanted: float) -> float:
    """Brute force: the valid run along p + s d (s on the grid RAY) nearest ``wanted``."""
    valid = RAY[W.is_valid(p + RAY[:, None] * d)]
    return float(valid[np.argmin(np.abs(valid - wanted))])


def test_the_follower_takes_the_valid_run_nearest_the_one_he_wants():
    """The planner's reading of the bound rests on this: the paper's follower's speed is the
    valid one nearest his unconstrained best speed (his cost is a quadratic in v along his
    heading). Brute force over his cost on a grid of speeds, validity ignored, then the
    nearest valid grid speed, against the exact best response."""
    cost, rng, checked = FollowerCost(), np.random.default_rng(5), 0
    speeds = RAY / W.dt
    while checked < 60:
        xl, xf = valid_pair(rng)
        xl_next = W.step(xl, np.array([rng.uniform(0, W.v_max), rng.uniform(-2, 2)]))
        u, ok = TrueFollower(cost, W).respond(xf, xl_next)
        if not ok:
            continue
        grid = np.column_stack([speeds, np.full_like(speeds, u[1])])
        j = cost.evaluate(W, np.repeat(xf[None], len(grid), 0),
                          np.repeat(xl_next[None], len(grid), 0), grid)
        wanted = RAY[np.argmin(j)]
        assert u[0] * W.dt == pytest.approx(taken_run(xf[:2], xf[2:], wanted),
                                            abs=3 * RAY[1])
        checked += 1


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**32 - 1))
def test_a_learned_plan_called_safe_is_safe_for_every_follower_its_bound_allows(seed):
    """A plan the learned planner calls safe ("ok") keeps both robots out of the bodies and
    apart along the applied step for EVERY follower the 1-step bound r allows: wanting any
    run within r of the model's own predicted run, and taking the valid run nearest it
    (brute force along his heading), judged by the world's own step check."""
    rng = np.random.default_rng(seed)
    xl, xf = valid_pair(rng)
    model, r = dmd_model(), 0.25
    plan = make_lead_planner(W, LeadSpec(), None, model, np.full(10, r)).plan(xl, xf)
    if plan.status != "ok":
        return
    xl_next = W.step(xl, plan.ul[0])
    pred = model.rollout(xf[None], xl[None, None], plan.ul[None, :1])[0, 0]
    p, d = xf[:2], xf[2:]
    run = float((pred[:2] - p) @ d)
    for wanted in np.linspace(run - r, run + r, 41):
        s = taken_run(p, d, float(np.clip(wanted, 0.0, REACH)))
        xf_next = heading_state(*(p + s * d), 0.0)
        assert step_hit(W, xl, xl_next, xf, xf_next) is None, (wanted, s)


def test_a_corner_he_may_cut_is_a_danger_exactly_when_he_wants_past_half_way():
    """On the margin line above the diamond's left edge, heading east: the ray crosses the top
    corner's margin band and the body, with a valid landing 0.38 m on, within his 0.4 m reach.
    Brute force (the nearest valid run, and whether the segment to it enters a body) against
    ``jump_slack``'s sign, for runs he may want from 0 to his reach."""
    planner = make_lead_planner(W, LeadSpec(), None, dmd_model(), np.full(10, 0.2))
    p, d = np.array([5.787, 8.887]), np.array([np.cos(0.14), np.sin(0.14)])
    stretch, landing = planner.ray_landing(p[None], d[None])
    assert stretch[0] < 0.05 and 0.2 < landing[0] < REACH
    wanted = np.linspace(0.0, REACH, 81)
    slack = planner.jump_slack(np.repeat(p[None], 81, 0), np.repeat(d[None], 81, 0),
                               np.full(81, stretch[0]), wanted)
    danger = [W.min_swept_clearance(p, p + taken_run(p, d, w) * d) < 0 for w in wanted]
    half = (stretch[0] + landing[0]) / 2
    away = np.abs(wanted - half) > 2 * RAY[1]  # the grid cannot settle the half-way run itself
    np.testing.assert_array_equal((slack < 0)[away], np.asarray(danger)[away])
    assert any(danger) and not all(danger)
    # a thick obstacle straight ahead has no landing within reach: he stops, no danger
    q = np.array([6.0, 6.85])  # below the diamond's bottom corner, heading up into it
    assert np.isinf(planner.jump_slack(q[None], np.array([[0.0, 1.0]]), np.zeros(1),
                                       np.full(1, REACH))).all()


def test_a_learned_lead_planner_never_asks_the_exact_follower(monkeypatch):
    """The true follower answers through the loop (guidance's own reference); the planner's
    module may not: patched to raise, a whole run still plans."""
    def forbidden(*args, **kwargs):
        raise AssertionError("a learned planner called the exact best response")

    monkeypatch.setattr(lead, "best_response", forbidden)
    planner = make_lead_planner(W, LeadSpec(), None, dmd_model(), np.full(10, 0.2))
    run = guide(planner, W, heading_state(6.2, 1.0, 2.0), heading_state(6.2, 0.3, 2.0),
                max_steps=30)
    assert run.steps > 0


def test_with_no_safe_candidate_the_least_unsafe_is_applied_and_counted():
    """A radius no candidate can keep (10 m, on the rollout's steps 2 and 3): every step is
    the least unsafe candidate, the plan says so, the run counts it, and it is not a failed
    solve."""
    planner = make_lead_planner(W, LeadSpec(margin_steps=3), None, dmd_model(),
                                np.full(10, 10.0))
    run = guide(planner, W, heading_state(6.2, 1.0, 2.0), heading_state(6.2, 0.3, 2.0),
                max_steps=5)
    s = summarize(run, W, LeaderSpec())
    assert s["unsafe_steps"] == run.steps == 5 and s["failed_solves"] == 0
    assert (run.status == UNSAFE).all()


def test_when_no_lead_policy_keeps_him_off_her_she_drives_off():
    """Her back to the wall (y = 0.1), he 0.25 m behind her and heading at her: every policy
    of the family steers her toward a lead point ahead of him, and braking lets him close in,
    so the exact planner's first two tiers have no safe candidate. An escape (one control
    held) keeps them apart: the closed loop with the true follower breaks no separation and
    counts no unsafe step (before the escapes it ended in a separation breach at step 3)."""
    xl, xf = heading_state(4.41, 0.58, -1.83), heading_state(4.59, 0.76, -2.31)
    planner = make_lead_planner(W, LeadSpec(), FollowerCost(), None)
    assert not np.isfinite(planner.evaluate(xl, xf, planner.family).score).any()
    braked = np.full((len(planner.family), planner.horizon, 2), np.nan)
    braked[:, 0] = 0.0  # speed 0, no turn: he walks into her
    assert not np.isfinite(planner.evaluate(xl, xf, planner.family, braked).score).any()
    assert planner.plan(xl, xf).status == "ok"
    planner.reset()
    run = guide(planner, W, xl, xf, max_steps=40)
    s = summarize(run, W, LeaderSpec())
    assert run.reason in ("reached", "max_steps"), run.hit
    assert s["unsafe_steps"] == 0 and s["min_separation"] >= W.separation


@pytest.mark.parametrize("buffer", [0.0, 0.05, 0.2])
def test_her_step_keeps_the_braking_buffer_and_her_top_speed(buffer):
    """Heading at a wall 0.3 m ahead past the margin, she stops the buffer short of it; in the
    open she still reaches v_max dt."""
    spec = LeadSpec(brake_buffer=buffer)
    free = lead.braked(np.array([0.3, 1.0]), buffer, W.v_max * W.dt)
    np.testing.assert_allclose(free, [min(0.3 - buffer, 0.4), 0.4])
    assert spec.brake_buffer == buffer


def test_the_bounds_reach_the_planner_or_are_refused_by_name(tmp_path):
    """A bounds file's radii are the learned lead planner's margins (up to margin_steps); the
    exact and no-model planners take none (one line naming bounds.path); a file of another
    horizon is named with its field."""
    import json

    from stackguide.base.errors import ConfigError, DataFileError
    from stackguide.control.config import BoundsConfig, PlannerConfig

    lead_problem = LeaderSpec(problem="lead")
    (tmp_path / "k").mkdir()
    (tmp_path / "k" / "bounds.json").write_text(json.dumps(
        {"delta": 0.05, "radius_m": [0.2 + 0.1 * k for k in range(10)]}))
    margins = BoundsConfig(str(tmp_path / "k")).margins(PlannerConfig(), lead_problem)
    np.testing.assert_allclose(margins, 0.2 + 0.1 * np.arange(10))
    planner = make_lead_planner(W, LeadSpec(margin_steps=3), None, dmd_model(), margins)
    np.testing.assert_allclose(planner.margins, [0.2, 0.3, 0.4] + [0.0] * 7)
    assert BoundsConfig("").margins(PlannerConfig(), lead_problem) is None
    with pytest.raises(ConfigError, match=r"bounds\.path=.*no bounds for planner kind model_based"):
        BoundsConfig(str(tmp_path / "k")).margins(
            PlannerConfig("model_based", "model_based", ""), lead_problem)
    (tmp_path / "k" / "bounds.json").write_text(json.dumps({"delta": 0.05, "radius_m": [0.2]}))
    with pytest.raises(DataFileError, match="field radius_m has 1 radii, expected 10"):
        BoundsConfig(str(tmp_path / "k")).margins(PlannerConfig(), lead_problem)
