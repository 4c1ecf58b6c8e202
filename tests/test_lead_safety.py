"""The lead planner keeps everyone safe in continuous time: the exact planner's executed step is
safe whenever it says so (its prediction is the truth), a learned planner keeps its error
radius around the predicted follower and never asks the exact best response, and with no safe
candidate it applies the least unsafe one and says so."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from planning_helpers import dmd_model

from stackguide.control import lead
from stackguide.control.guidance import TrueFollower, guide, step_hit, summarize
from stackguide.control.lead import UNSAFE, make_lead_planner
from stackguide.control.planners import LeaderSpec, LeadSpec
from stackguide.sim.follower import FollowerCost
from stackguide.sim.world import World, heading_state, min_distance_moving

W = World()


def valid_pair(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """A valid follower anywhere and a valid leader 0.3-2 m from him, headings uniform."""
    while True:
        pf = rng.uniform(W.lower, W.upper, 2)
        pl = pf + rng.uniform(0.3, 2.0) * np.array([np.cos(a := rng.uniform(-np.pi, np.pi)),
                                                     np.sin(a)])
        if W.is_valid(pf) and W.is_valid(pl):
            th = rng.uniform(-np.pi, np.pi, 2)
            return heading_state(*pl, th[0]), heading_state(*pf, th[1])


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


def test_the_learned_planner_keeps_its_error_radius_and_only_as_far_as_asked():
    """With radius r on step 1 the chosen plan's predicted first step keeps r more than the
    bodies and the separation; the radii past margin_steps are not used."""
    model = dmd_model()
    rng = np.random.default_rng(11)
    radii = np.linspace(0.3, 1.2, 10)
    planner = make_lead_planner(W, LeadSpec(margin_steps=1), None, model, radii)
    np.testing.assert_array_equal(planner.margins, [0.3] + [0.0] * 9)
    checked = 0
    for _ in range(40):
        xl, xf = valid_pair(rng)
        plan = planner.plan(xl, xf)
        if plan.status != "ok":
            continue
        xl_pred, xf_pred = plan.predict()
        body = W.swept_clearance(xf_pred[0, :2], xf_pred[1, :2]) - 0.3 * planner._scaled
        apart = min_distance_moving(xl_pred[0, :2], xl_pred[1, :2], xf_pred[0, :2],
                                    xf_pred[1, :2])
        assert body.min() >= 0 and apart >= W.separation + 0.3
        checked += 1
    assert checked >= 20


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
    """A radius no candidate can keep (10 m): every step is the least unsafe candidate, the
    plan says so, the run counts it, and it is not a failed solve."""
    planner = make_lead_planner(W, LeadSpec(), None, dmd_model(), np.full(10, 10.0))
    run = guide(planner, W, heading_state(6.2, 1.0, 2.0), heading_state(6.2, 0.3, 2.0),
                max_steps=5)
    s = summarize(run, W, LeaderSpec())
    assert s["unsafe_steps"] == run.steps == 5 and s["failed_solves"] == 0
    assert (run.status == UNSAFE).all()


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
