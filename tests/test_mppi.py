"""The MPPI peer (``leader=mppi``): pytorch-mppi's update on the lead planner's own score and
safety checks. Checked against closed forms (a vanishing temperature makes the weighted mean
the best sample), the truth (a step it calls safe is safe for the true follower), its
isolation (reproducible from its seed, torch's global generator untouched, no exact best
response for a learned model) and the config's refusals by key."""

import dataclasses

import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from planning_helpers import dmd_model, valid_pair

from stackguide.base.errors import ConfigError
from stackguide.control import lead
from stackguide.control.config import PlannerConfig
from stackguide.control.guidance import TrueFollower, guide, step_hit
from stackguide.control.mppi import UNSAFE_COST, MppiPlanner
from stackguide.control.planners import LeaderSpec, LeadSpec, make_planner
from stackguide.control.problem import MppiSpec
from stackguide.sim.follower import FollowerCost
from stackguide.sim.world import World, heading_state

W = World()
MPPI_LEADER = LeaderSpec(name="mppi", problem="mppi")
EXACT = PlannerConfig(name="model_based", kind="model_based")
START_C = (heading_state(6.2, 1.0, 2.0), heading_state(6.2, 0.3, 2.0))


def exact_mppi(**knobs) -> MppiPlanner:
    leader = dataclasses.replace(MPPI_LEADER, mppi=MppiSpec(**knobs))
    return make_planner(EXACT, W, leader, FollowerCost(), None)


def test_at_a_vanishing_temperature_the_nominal_becomes_the_best_sample():
    """exp(-cost / lambda) with lambda -> 0 puts all the weight on the cheapest sample, so the
    library's weighted mean is that sample's controls; the samples' costs are the lead
    evaluator's scores (or the unsafe cost), recomputed here from the sampled sequences."""
    planner = exact_mppi(samples=32, temperature=1e-4)
    xl, xf = START_C
    planner.plan(xl, xf)
    sampled = planner.mppi.perturbed_action.numpy()  # (K, H, 2)
    scored = planner.evaluator.evaluate_controls(xl, xf, sampled)
    cost = np.where(np.isfinite(scored.score), scored.score, UNSAFE_COST)
    best = int(np.argmin(cost))
    assert np.isfinite(scored.score[best])
    assert np.allclose(planner.mppi.U.numpy(), sampled[best], atol=1e-9)


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**32 - 1))
def test_a_step_it_calls_safe_is_safe_for_the_true_follower(seed):
    """On the exact model, a plan with status ok keeps both robots out of the bodies and apart
    along the true step (the world's own step check on the true answer)."""
    xl, xf = valid_pair(np.random.default_rng(seed))
    plan = exact_mppi(samples=16).plan(xl, xf)
    xl_next = W.step(xl, plan.ul[0])
    u, ok = TrueFollower(world=W).respond(xf, xl_next)
    if plan.status == "ok":
        assert ok and step_hit(W, xl, xl_next, xf, W.step(xf, u)) is None
    else:
        assert plan.status in (lead.UNSAFE, "no_valid_candidate")


def test_a_run_is_reproducible_and_leaves_torchs_generator_alone():
    """The same seed plans the same run twice; the global generator draws what it would have
    drawn without the planner; another seed plans another run."""
    torch.manual_seed(123)
    expected = torch.rand(3)
    torch.manual_seed(123)
    runs = []
    for seed in (0, 0, 1):
        planner = exact_mppi(samples=16, seed=seed)
        runs.append(guide(planner, W, *START_C, max_steps=8).ul)
    assert torch.equal(torch.rand(3), expected)
    np.testing.assert_array_equal(runs[0], runs[1])
    assert not np.array_equal(runs[0], runs[2])


def test_a_learned_mppi_never_asks_the_exact_follower(monkeypatch):
    def forbidden(*args, **kwargs):
        raise AssertionError("a learned planner called the exact best response")

    monkeypatch.setattr(lead, "best_response", forbidden)
    cfg = PlannerConfig(name="dmd", kind="learned", learner="dmd")
    planner = make_planner(cfg, W, MPPI_LEADER, FollowerCost(), dmd_model(), np.full(10, 0.2))
    run = guide(planner, W, *START_C, max_steps=10)
    assert run.steps > 0


def test_it_guides_the_follower_home_from_the_paper_start_c():
    """The exact model and 64 samples: reached within the lead studies' 150 steps, safely."""
    run = guide(exact_mppi(samples=64), W, *START_C, max_steps=150)
    assert run.reason == "reached", run.hit


@pytest.mark.parametrize("key, value, message", [
    ("samples", 0, "leader.mppi.samples=0: expected an integer in 1..100000"),
    ("temperature", 0.0, "leader.mppi.temperature=0.0: expected a number in [1e-4, 1e3]"),
    ("noise_v", float("nan"), "leader.mppi.noise_v=nan: expected a speed in"),
    ("seed", -1, "leader.mppi.seed=-1: expected"),
])
def test_bad_mppi_knobs_name_their_key(key, value, message):
    spec = dataclasses.replace(MPPI_LEADER, mppi=dataclasses.replace(MppiSpec(), **{key: value}))
    with pytest.raises(ConfigError) as err:
        spec.check()
    assert str(err.value).startswith(message), str(err.value)


def test_the_lead_knobs_are_checked_for_mppi_too():
    spec = dataclasses.replace(MPPI_LEADER, lead=dataclasses.replace(LeadSpec(), horizon=0))
    with pytest.raises(ConfigError, match=r"^leader.lead.horizon=0"):
        spec.check()
