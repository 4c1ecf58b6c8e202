"""Planners: stand-ins contain the shapes, casadi problems equal their numpy definitions, first
moves are sensible, the baseline's follower is the minimiser of his barrier cost, and the
condensed, uncondensed and differently solved problems agree."""

import casadi as ca
import numpy as np
import pytest
from planning_helpers import NonlinearView, dmd_model, relaxed_log

from stackguide.control.model_based import barrier_cost_sym
from stackguide.control.ocp import rollout
from stackguide.control.planners import (
    SOLVERS,
    BarrierSpec,
    LeaderSpec,
    LearnedPlanner,
    ModelBasedPlanner,
    SolverSpec,
    condense,
)
from stackguide.sim.follower import FollowerCost
from stackguide.sim.shapes import smooth_clearance, smooth_clearance_sym
from stackguide.sim.world import World, heading_state

LEADER = LeaderSpec()
# the shipped solver choices (conf/planner/*.yaml) without jit, which only changes speed
QUICK = SolverSpec("sqp_qpoases", jit=False, fallback="ipopt")
BASELINE = SolverSpec("fatrop", jit=False, fallback="ipopt")


def learned(solver=QUICK, model=None, leader=LEADER):
    return LearnedPlanner(model or dmd_model(), World(), leader, solver)


def baseline(solver=BASELINE, leader=LEADER):
    return ModelBasedPlanner(World(), leader, solver, FollowerCost(), BarrierSpec())


# ---------------------------------------------------------------------- stand-ins
@pytest.mark.parametrize("order", [4, 16])
def test_stand_ins_bracket_the_true_shapes(world, order):
    rng = np.random.default_rng(0)
    near = np.concatenate([np.asarray(ob.centre) + rng.uniform(-2.5, 2.5, (40_000, 2))
                           for ob in world.obstacles])
    p = np.concatenate([rng.uniform(0, 10, (100_000, 2)), near])
    exact = world.clearance(p)
    outer = smooth_clearance(world, p, order, "outer")
    inner = smooth_clearance(world, p, order, "inner")
    # outer contains the obstacle: it never calls a point freer than it is
    assert np.all(outer <= exact + 1e-12)
    assert not np.any((exact < 0) & (outer >= 0))
    # inner lies inside it: every free point is free for it
    assert np.all(inner >= exact - 1e-12)
    assert not np.any((exact >= 0) & (inner < 0))
    # and neither is vacuous: within the scaled gap (2^(1/k) - 1) ||y||_inf of the true one
    # (||y||_inf = clearance + R; distances are in scaled units times the largest scale 1.2)
    gap = (2 ** (1 / order) - 1) * (exact + 1.1) * 1.2 + 1e-12
    assert np.all(exact - outer <= gap) and np.all(inner - exact <= gap)
    # circles are exact
    np.testing.assert_allclose(outer[:, 1:3], exact[:, 1:3], atol=1e-12)
    # the casadi expression is the same function
    ps = ca.SX.sym("p", 2)
    for side, ref in (("outer", outer), ("inner", inner)):
        f = ca.Function("c", [ps], [smooth_clearance_sym(world, ps, order, side)]).map(2000)
        np.testing.assert_allclose(np.asarray(f(p[:2000].T)).T, ref[:2000], rtol=1e-12,
                                   atol=1e-12)


# ---------------------------------------------------------------------- casadi == numpy
def random_situation(rng, world):
    from conftest import random_states

    xl, xf = random_states(world, 2, rng)
    t = LEADER.horizon
    u = np.column_stack([rng.uniform(0, 2, t), rng.uniform(-2, 2, t)])
    return xl, xf, u, rng.uniform(0.05, 1.5, 2)


def leader_terms(world, xl, ul, pf, q2):
    """The leader's objective and safety rows from their definitions, in numpy."""
    pl = rollout(world, xl, ul)[1:, :2]
    cost = (np.sum(np.asarray(LEADER.r) * ul**2)
            + np.sum(np.asarray(LEADER.q_follower) * (pl - pf) ** 2)
            + np.sum(q2 * (pl - np.asarray(world.target)) ** 2))
    rows = np.concatenate([smooth_clearance(world, pl, LEADER.stand_in_order, "outer"), pl], 1)
    return cost, rows


@pytest.mark.parametrize("r", [(2.0, 1.0), (0.3, 1.7), (3.0, 0.0)])
def test_leader_control_cost_is_u_r_u(r):
    # the numpy cost of the summaries and the NLP's control residual are one formula
    spec, rng = LeaderSpec(r=r), np.random.default_rng(4)
    ul = rng.uniform([-0.5, -2.5], [2.5, 2.5], (6, 50, 2))
    want = np.einsum("...i,ij,...j->...", ul, np.diag(r), ul)
    np.testing.assert_allclose(spec.control_cost(ul), want, rtol=1e-15, atol=0)
    us = ca.SX.sym("u", 2)
    res = ca.Function("r", [us], [ca.sumsqr(ca.vertcat(*spec.control_residual([us[0], us[1]])))])
    np.testing.assert_allclose(np.asarray(res.map(300)(ul.reshape(-1, 2).T)).ravel(),
                               want.ravel(), rtol=1e-15, atol=0)


def evaluate(planner, x, p):
    n = planner.nlp
    f = ca.Function("fg", [n.x, n.p], [n.f, n.g])
    cost, g = f(x, p)
    return float(cost), np.asarray(g).ravel()


def test_learned_problem_equals_its_numpy_definition(world):
    rng = np.random.default_rng(1)
    planner = learned()
    model = dmd_model()
    for _ in range(20):
        xl, xf, ul, q2 = random_situation(rng, world)
        xl_traj = rollout(world, xl, ul)
        pf = model.rollout(xf[None], xl_traj[None, :-1], ul[None])[0, :, :2]
        cost, rows = leader_terms(world, xl, ul, pf, q2)
        f, g = evaluate(planner, ul.ravel(), planner.parameters(xl, xf, q2))
        assert f == pytest.approx(cost, rel=1e-10, abs=1e-10)
        np.testing.assert_allclose(g, rows.ravel(), rtol=1e-10, atol=1e-10)


def test_condensed_prediction_equals_the_models_rollout():
    rng = np.random.default_rng(2)
    model = dmd_model()
    g, h1, h2 = condense(model.linear(), 5)
    xf = heading_state(*rng.uniform(0, 10, 2), 0.3)
    xl = rng.normal(size=(5, 4))
    ul = rng.normal(size=(5, 2))
    ref = model.rollout(xf[None], xl[None], ul[None])[0, :, :2].ravel()
    np.testing.assert_allclose(g @ model.lift(xf[None])[0] + h1 @ xl.ravel() + h2 @ ul.ravel(),
                               ref, rtol=1e-12, atol=1e-12)


def barrier_cost_np(world, cost, barrier, u, xf, xl_next):
    """J~ from its definition in numpy: the follower's cost plus -mu sum ln_tau(g)."""
    p = world.step(xf, u)[..., :2]
    g = np.concatenate([
        smooth_clearance(world, p, barrier.stand_in_order, "inner"),
        np.stack([p[..., 0] - world.lower, world.upper - p[..., 0], p[..., 1] - world.lower,
                  world.upper - p[..., 1], u[..., 0], world.v_max - u[..., 0],
                  u[..., 1] + world.w_max, world.w_max - u[..., 1]], -1)], -1)
    return (cost.evaluate(world, xf, xl_next, u)
            - barrier.mu * relaxed_log(g, barrier.relax).sum(-1))


def test_model_based_problem_equals_its_numpy_definition(world):
    rng = np.random.default_rng(3)
    planner, cost, barrier = baseline(), FollowerCost(), BarrierSpec()
    us, xs, xls = ca.SX.sym("u", 2), ca.SX.sym("x", 4), ca.SX.sym("xl", 4)
    j_sym = ca.Function("j", [us, xs, xls], [barrier_cost_sym(world, cost, barrier, us, xs, xls)])
    for _ in range(20):
        xl, xf, ul, q2 = random_situation(rng, world)
        uf = np.column_stack([rng.uniform(0, 2, 5), rng.uniform(-2, 2, 5)])
        xl_traj, xf_traj = rollout(world, xl, ul), rollout(world, xf, uf)
        lead_cost, rows = leader_terms(world, xl, ul, xf_traj[1:, :2], q2)
        # the stationarity rows: central differences of the numpy J~
        grads = []
        for t in range(5):
            def jt(u, x=xf_traj[t], xl_next=xl_traj[t + 1]):
                return barrier_cost_np(world, cost, barrier, u, x, xl_next)
            assert float(j_sym(uf[t], xf_traj[t], xl_traj[t + 1])) == pytest.approx(
                jt(uf[t]), rel=1e-10, abs=1e-9)
            h = 1e-6
            grads.append([(jt(uf[t] + h * e) - jt(uf[t] - h * e)) / (2 * h) for e in np.eye(2)])
        f, g = evaluate(planner, np.concatenate([ul.ravel(), uf.ravel()]),
                        planner.parameters(xl, xf, q2))
        assert f == pytest.approx(lead_cost, rel=1e-10, abs=1e-10)
        g = g.reshape(5, -1)
        np.testing.assert_allclose(g[:, 2:], rows, rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(g[:, :2], np.asarray(grads), rtol=1e-5, atol=1e-4)


# ---------------------------------------------------------------------- behaviour
FACING_CIRCLE = (heading_state(5.6, 2.0, 0.0), heading_state(4.9, 2.3, 0.0))  # circle at (7, 2)
NEXT_TO_DIAMOND = (heading_state(5.3, 6.5, 0.8), heading_state(5.0, 6.9, 0.6))
AHEAD_OF_FOLLOWER = (heading_state(5.0, 5.0, np.pi / 4), heading_state(3.6, 3.6, np.pi / 4))


@pytest.mark.parametrize("make", [learned, baseline], ids=["dmd", "model_based"])
def test_first_moves_are_sensible(world, make):
    planner = make()
    # straight ahead, 0.3 from a circle, destination up to the left: she turns left, stays clear
    xl, xf = FACING_CIRCLE
    plan = planner.plan(xl, xf)
    assert plan.success, plan.status
    assert plan.ul[0, 1] > 0.5
    assert (world.min_clearance(plan.xl[:, :2]) > 0).all()
    heading = np.arctan2(plan.xl[1, 3], plan.xl[1, 2])
    to_centre = np.arctan2(2.0 - plan.xl[1, 1], 7.0 - plan.xl[1, 0])
    assert abs(np.angle(np.exp(1j * (heading - to_centre)))) > 0.2
    # 2 ahead of the follower on the way to the destination: beyond lambda = 1 she waits for
    # him (Q2 small) instead of driving on, as she does when the switch says "near"
    xl, xf = AHEAD_OF_FOLLOWER
    planner.reset()
    wait = planner.plan(xl, xf)
    drive = make(leader=LeaderSpec(switch_distance=3.0)).plan(xl, xf)
    assert wait.success and drive.success
    progress = [np.hypot(*(p.xl[0, :2] - world.target)) - np.hypot(*(p.xl[-1, :2] - world.target))
                for p in (wait, drive)]
    assert progress[0] < 0.1 < 0.5 < progress[1]


def brute_force_min(fun, lo, hi, n=201, levels=12):
    """argmin of fun(u (G, 2)) -> (G,) over the box [lo, hi]: a grid, then zooming grids."""
    grid = np.stack(np.meshgrid(np.linspace(lo[0], hi[0], n), np.linspace(lo[1], hi[1], n),
                                indexing="ij"), -1).reshape(-1, 2)
    u = grid[np.argmin(fun(grid))]
    h = (np.asarray(hi) - np.asarray(lo)) / (n - 1)
    offs = np.stack(np.meshgrid(np.linspace(-2, 2, 21), np.linspace(-2, 2, 21),
                                indexing="ij"), -1).reshape(-1, 2)
    for _ in range(levels):
        cand = np.clip(u + offs * h, lo, hi)
        u = cand[np.argmin(fun(cand))]
        h = h * 0.2
    return u


@pytest.mark.parametrize("situation", [
    FACING_CIRCLE,
    NEXT_TO_DIAMOND,
    (heading_state(2.0, 1.0, 1.4), heading_state(1.5, 0.3, -1.2)),  # follower at the box edge
    (heading_state(3.4, 3.0, 1.5), heading_state(3.15, 2.8, 3.0)),  # at the rectangle
], ids=["circle", "diamond", "box", "rectangle"])
def test_baseline_predicts_the_minimiser_of_the_barrier_cost(world, situation):
    cost, barrier = FollowerCost(), BarrierSpec()
    planner = baseline()
    plan = planner.plan(*situation)
    assert plan.success, plan.status
    lo, hi = (0.0, -world.w_max), (world.v_max, world.w_max)
    for t in range(planner.horizon):
        xf_t, xl_next = plan.xf[t], plan.xl[t + 1]
        # the predicted control: the one that moves xf_t to xf_{t+1}
        u_pred = _control_between(world, xf_t, plan.xf[t + 1])
        def j(u, x=xf_t, xl=xl_next):
            return barrier_cost_np(world, cost, barrier, u, np.broadcast_to(x, (len(u), 4)),
                                   np.broadcast_to(xl, (len(u), 4)))

        u_best = brute_force_min(j, lo, hi)
        np.testing.assert_allclose(u_pred, u_best, atol=1e-4)


def _control_between(world, x, x_next):
    """(v, w) of the Euler step from x to x_next (both (4,))."""
    v = np.dot(x_next[:2] - x[:2], x[2:]) / world.dt
    w = np.arctan2(x[2] * x_next[3] - x[3] * x_next[2], x[2] * x_next[2] + x[3] * x_next[3])
    return np.array([v, w / world.dt])


# ---------------------------------------------------------------------- agreement
def test_condensed_and_uncondensed_problems_give_the_same_plan(world):
    condensed, general = learned(), learned(model=NonlinearView(dmd_model()))
    assert condensed.linear and not general.linear
    for xl, xf in (FACING_CIRCLE, AHEAD_OF_FOLLOWER):
        a, b = condensed.plan(xl, xf), general.plan(xl, xf)
        assert a.success and b.success
        np.testing.assert_allclose(a.ul, b.ul, atol=1e-6)
        np.testing.assert_allclose(a.xf, b.xf, atol=1e-6)


@pytest.mark.parametrize("make", [learned, baseline], ids=["dmd", "model_based"])
def test_every_solver_finds_the_same_plan(make):
    xl, xf = NEXT_TO_DIAMOND
    plans = {name: make(SolverSpec(name, jit=False)).plan(xl, xf) for name in SOLVERS}
    for name, plan in plans.items():
        assert plan.success, (name, plan.status)
        np.testing.assert_allclose(plan.ul, plans["ipopt"].ul, atol=1e-4, err_msg=name)
