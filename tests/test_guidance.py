"""The guidance loop: it ends for each of its reasons, never applies a failed plan, plans on what
it observes while the true follower moves on the truth."""

import numpy as np
import pytest
from planning_helpers import dmd_model

from stackguide.control.guidance import TrueFollower, guide, summarize
from stackguide.control.planners import FixedControls, LeaderSpec, LearnedPlanner, Plan, SolverSpec
from stackguide.sim.follower import FollowerCost
from stackguide.sim.world import Obstacle, World, heading_state

W = World()
APART = World(separation=0.0)  # for behaviour other than the robots' separation


def dmd_planner():
    return LearnedPlanner(dmd_model(), W, LeaderSpec(),
                          SolverSpec("sqp_qpoases", jit=False, fallback="ipopt"))


def test_reached_with_a_real_planner():
    run = guide(dmd_planner(), APART, heading_state(8.6, 8.7, 0.8),
                heading_state(8.1, 8.2, 0.7))
    assert run.reason == "reached" and run.success
    assert np.hypot(*(run.xf[-1, :2] - np.asarray(W.target))) <= 0.5
    assert np.hypot(*(run.xf[-2, :2] - np.asarray(W.target))) > 0.5  # it stops on arrival
    k = run.steps
    assert run.xl.shape == run.xf.shape == (k + 1, 4) and run.ul.shape == run.uf.shape == (k, 2)
    assert (run.status == "ok").all() and (run.solve_time > 0).all()
    # the follower's moves are his exact best responses to the leader's next states
    for i in range(k):
        u, _ = TrueFollower(world=W).respond(run.xf[i], run.xl[i + 1])
        np.testing.assert_array_equal(run.uf[i], u)
    s = summarize(run, W, LeaderSpec())
    assert s["success"] and s["steps"] == k and s["failed_solves"] == 0
    assert s["control_cost"] == pytest.approx(
        float(np.sum(run.ul**2 * np.array([2.0, 1.0]))))


def test_max_steps():
    run = guide(dmd_planner(), W, heading_state(1, 8, 1.0), heading_state(0.1, 8.5, 0.1),
                max_steps=3)
    assert run.reason == "max_steps" and run.steps == 3 and not run.success


def test_collision_leader_is_judged_by_the_exact_clearance():
    # the scripted leader drives straight at the circle at (7, 2): 0.3 away, 0.4 per step
    run = guide(FixedControls(W, (2.0, 0.0)), W, heading_state(5.6, 2.0, 0.0),
                heading_state(4.0, 5.0, 1.0))
    assert run.reason == "collision_leader" and run.steps == 1
    assert W.min_clearance(run.xl[-1, :2]) < 0


def test_collision_follower_with_a_follower_who_does_not_see_the_obstacle():
    # he does not see the circle at (7, 2) and follows the leader standing beyond it
    blind = TrueFollower(FollowerCost(), World(obstacles=tuple(
        ob for ob in W.obstacles if ob.centre != (7.0, 2.0))))
    run = guide(FixedControls(W), W, heading_state(8.5, 2.0, 0.0), heading_state(5.5, 2.0, 0.0),
                follower=blind)
    assert run.reason == "collision_follower"
    assert W.min_clearance(run.xf[-1, :2]) < 0 <= W.min_clearance(run.xf[-2, :2])


def test_follower_infeasible_leaves_nan_rather_than_a_made_up_move():
    # he believes an obstacle covers his position: no control keeps him valid in his world
    trapped = TrueFollower(FollowerCost(), World(obstacles=(*W.obstacles,
                                                            Obstacle((5.0, 5.0), 0.5, "l2"))))
    run = guide(FixedControls(W), W, heading_state(6.0, 6.0, 0.0), heading_state(5.0, 5.0, 0.0),
                follower=trapped)
    assert run.reason == "follower_infeasible" and run.steps == 1
    assert np.isnan(run.uf[-1]).all() and np.isnan(run.xf[-1]).all()
    s = summarize(run, W, LeaderSpec())
    assert np.isfinite(s["final_distance"]) and np.isfinite(s["min_clearance_follower"])


class Scripted:
    """A planner whose k-th answer succeeds or fails as scripted; its controls encode (k, t) so
    the test can tell which plan's which step was applied, and it records what it was shown."""

    def __init__(self, world, outcomes, horizon=3):
        self.world, self.outcomes, self.horizon = world, outcomes, horizon
        self.seen, self.k = [], 0

    def reset(self):
        self.seen, self.k = [], 0

    def plan(self, xl, xf):
        self.seen.append(xf.copy())
        ul = np.array([[0.1 * (self.k + 1), 0.01 * t] for t in range(self.horizon)])
        ok = self.outcomes[self.k]
        self.k += 1
        return Plan(ul, ok, "ok" if ok else "scripted failure", 1, 1e-3 * self.k)


def test_failed_plans_are_never_applied_and_observations_feed_the_planner():
    outcomes = [True, False, False, False, True, False]
    planner = Scripted(W, outcomes, horizon=3)
    rng = np.random.default_rng(0)

    def noisy(x):
        y = x.copy()
        y[:2] += rng.normal(0, 0.05, 2)
        return y

    run = guide(planner, W, heading_state(3.5, 6.0, 0.0), heading_state(3.0, 6.0, 0.0),
                observe=noisy, max_steps=6)
    assert list(run.status) == ["ok", "fail_shifted", "fail_shifted", "fail_stop", "ok",
                                "fail_shifted"]
    # step 0 applies plan 0's step 0; steps 1, 2 plan 0's steps 1, 2; step 3 stops; step 4
    # plan 4's step 0, step 5 its step 1
    expected = [(0.1, 0.0), (0.1, 0.01), (0.1, 0.02), (0.0, 0.0), (0.5, 0.0), (0.5, 0.01)]
    np.testing.assert_allclose(run.ul, expected)
    np.testing.assert_allclose(run.solve_time, 1e-3 * np.arange(1, 7))
    # the planner saw noisy positions, the follower moved from the true ones
    seen = np.stack(planner.seen)
    assert np.all(np.abs(seen[:, :2] - run.xf[:-1, :2]) > 0)
    np.testing.assert_array_equal(seen[:, 2:], run.xf[:-1, 2:])
    for i in range(run.steps):
        u, _ = TrueFollower(world=W).respond(run.xf[i], run.xl[i + 1])
        np.testing.assert_array_equal(run.uf[i], u)
    assert summarize(run, W, LeaderSpec())["failed_solves"] == 4
