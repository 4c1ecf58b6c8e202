"""The follower's best response is the global optimum: checked against brute force."""

import casadi as ca
import numpy as np
import pytest
from brute import brute_force
from conftest import random_states
from follower_reference import (
    other_worlds,
    random_cost,
    reference_best_response,
    same_bits,
    varied_states,
)
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from stackguide.sim.follower import FollowerCost, best_response
from stackguide.sim.world import World, heading_state


def hard_states(world: World, n_per_kind: int, rng: np.random.Generator):
    """Follower states (B, 4) and leader next states (B, 4) where a solver can go wrong.

    Kinds: uniform; close to each obstacle (clearance < 0.3) heading at it; in the four corners
    of the box heading out; the leader's next position behind the follower.
    """
    xs, xls = [], []

    def leader_near(pf, spread):
        pl = pf + rng.uniform(-spread, spread, pf.shape)
        return heading_state(pl[:, 0], pl[:, 1], rng.uniform(-np.pi, np.pi, len(pf)))

    x = random_states(world, n_per_kind, rng)
    xs.append(x)
    xls.append(leader_near(x[:, :2], 1.5))
    for j, ob in enumerate(world.obstacles):
        pts = np.empty((0, 2))
        while len(pts) < n_per_kind:
            p = np.asarray(ob.centre) + rng.uniform(-2.5, 2.5, (20 * n_per_kind, 2))
            c = world.clearance(p)[:, j]
            pts = np.concatenate([pts, p[world.is_valid(p) & (c < 0.3)]])
        p = pts[:n_per_kind]
        towards = np.arctan2(ob.centre[1] - p[:, 1], ob.centre[0] - p[:, 0])
        x = heading_state(p[:, 0], p[:, 1], towards + rng.normal(0, 0.6, len(p)))
        xs.append(x)
        # leader beyond the obstacle: the follower is pulled into it
        xls.append(leader_near(x[:, :2] + 1.5 * x[:, 2:], 0.5))
    corners = np.array([[0.1, 0.1], [9.9, 0.1], [0.1, 9.9], [9.9, 9.9]])
    c = corners[rng.integers(0, 4, n_per_kind)]
    p = np.clip(c + rng.uniform(-0.3, 0.3, c.shape), 0.1, 9.9)
    p = p[world.is_valid(p)]
    outward = np.arctan2(p[:, 1] - 5, p[:, 0] - 5) + rng.normal(0, 0.5, len(p))
    x = heading_state(p[:, 0], p[:, 1], outward)
    xs.append(x)
    xls.append(leader_near(x[:, :2] + 0.5 * x[:, 2:], 0.3))  # leader outside the box
    x = random_states(world, n_per_kind, rng)
    xs.append(x)
    xls.append(leader_near(x[:, :2] - rng.uniform(0.3, 2.0, (len(x), 1)) * x[:, 2:], 0.2))
    return np.concatenate(xs), np.concatenate(xls)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_cost_is_its_definition_in_numpy_and_casadi(world, seed):
    # J^F from the module docstring with heading angles (<dL', d'> = cos(th' - thL')), for
    # the default weights and random ones (zeros and negative Q3 included)
    rng = np.random.default_rng(seed)
    cost = FollowerCost() if seed == 0 else random_cost(rng)
    xf, xl = varied_states(world, 3000, rng)
    keep = np.isfinite(xf).all(1) & np.isfinite(xl).all(1)
    xf, xl = xf[keep], xl[keep]
    u = np.column_stack([rng.uniform(0, 2, len(xf)), rng.uniform(-2, 2, len(xf))])
    th = np.arctan2(xf[:, 3], xf[:, 2]) + world.dt * u[:, 1]
    p = xf[:, :2] + world.dt * u[:, :1] * xf[:, 2:]
    want = (((p - xl[:, :2]) ** 2) @ np.asarray(cost.q_leader)
            + ((p - np.asarray(world.target)) ** 2) @ np.asarray(cost.q_target)
            + cost.q_align * np.cos(th - np.arctan2(xl[:, 3], xl[:, 2]))
            + u**2 @ np.asarray(cost.r))
    got = cost.evaluate(world, xf, xl, u)
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-10)
    # batched over two leading axes, row by row the same bits
    n = len(xf) // 10 * 10
    grid = cost.evaluate(world, *(a[:n].reshape(10, -1, a.shape[1]) for a in (xf, xl, u)))
    assert same_bits(grid.ravel(), got[:n])
    # casadi: the same formula on symbols
    us, xs, xls = ca.SX.sym("u", 2), ca.SX.sym("x", 4), ca.SX.sym("xl", 4)
    f = ca.Function("j", [xs, xls, us], [cost.evaluate_sym(world, xs, xls, us)]).map(len(xf))
    np.testing.assert_allclose(np.asarray(f(xf.T, xl.T, u.T)).ravel(), got, rtol=1e-14,
                               atol=1e-13)


def assert_global_optimum(world, cost, xf, xl):
    u, feasible = best_response(xf, xl, cost, world)
    assert feasible.all(), "from a valid state v = 0 is always feasible"
    assert world.is_valid(world.step(xf, u)[:, :2]).all()
    assert np.all((u[:, 0] >= 0) & (u[:, 0] <= world.v_max) & (np.abs(u[:, 1]) <= world.w_max))
    ours = cost.evaluate(world, xf, xl, u)
    brute, _ = brute_force(world, cost, xf, xl)
    gap = ours - brute
    worst = int(np.argmax(gap))
    assert gap.max() <= 1e-6, f"state {worst}: ours {ours[worst]}, brute force {brute[worst]}"
    return gap


def test_best_response_is_global_optimum_on_hard_states(world):
    xf, xl = hard_states(world, 300, np.random.default_rng(10))
    assert len(xf) > 2000
    gap = assert_global_optimum(world, FollowerCost(), xf, xl)
    # the brute force is a real check: it gets within 1e-6 of our optimum on almost all rows
    assert np.mean(np.abs(gap) < 1e-6) > 0.99


weights = st.tuples(
    st.floats(0, 30), st.floats(0, 30), st.floats(0, 2), st.floats(0, 2),
    st.floats(-60, 60), st.floats(0, 5), st.floats(0, 3),
)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(weights, st.integers(0, 2**32 - 1))
def test_best_response_is_global_optimum_for_any_weights(world, w, seed):
    # Large |Q3| against a small R_w makes the turn cost non-convex, several local minima.
    cost = FollowerCost((w[0], w[1]), (w[2], w[3]), w[4], (w[5], w[6]))
    xf, xl = hard_states(world, 8, np.random.default_rng(seed))
    assert_global_optimum(world, cost, xf, xl)


def assert_same_bits_as_reference(world, cost, xf, xl):
    with np.errstate(all="ignore"):  # the NaN rows may warn in either
        u_ref, ok_ref = reference_best_response(xf, xl, cost, world)
        u, ok = best_response(xf, xl, cost, world)
    assert same_bits(ok, ok_ref)
    differ = np.flatnonzero((u.view(np.uint64) != u_ref.view(np.uint64)).any(axis=1))
    assert not len(differ), f"{len(differ)} rows differ, first {differ[0]}: {u[differ[0]]} " \
        f"vs {u_ref[differ[0]]}"


def test_bits_match_the_frozen_reference(world):
    # The data stage's bytes (their md5 is tracked by DVC) depend on every bit of u: the
    # optimised solver must repeat the pre-speed-up arithmetic exactly, -0.0 and NaN included.
    xf, xl = varied_states(world, 4000, np.random.default_rng(13))
    assert len(xf) > 3500
    assert_same_bits_as_reference(world, FollowerCost(), xf, xl)
    assert_same_bits_as_reference(world, random_cost(np.random.default_rng(14)), xf, xl)
    for other in other_worlds():
        xf, xl = varied_states(other, 1000, np.random.default_rng(15))
        assert_same_bits_as_reference(other, FollowerCost(), xf, xl)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(weights, st.integers(0, 2**32 - 1))
def test_bits_match_the_frozen_reference_for_any_weights(world, w, seed):
    cost = FollowerCost((w[0], w[1]), (w[2], w[3]), w[4], (w[5], w[6]))
    xf, xl = varied_states(world, 300, np.random.default_rng(seed))
    assert_same_bits_as_reference(world, cost, xf, xl)
    assert_same_bits_as_reference(world, cost, xf[-1:], xl[-1:])  # B = 1


@pytest.mark.parametrize("rows", [2, 40])  # few brackets and many
@pytest.mark.parametrize("max_iter", [0, 1, 2, 4, 100])
def test_newton_bits_match_the_frozen_reference_at_any_iteration_cap(rows, max_iter):
    # the compiled Newton root, bracket by bracket, stops where the old numpy loop did
    from follower_reference import _TurnCost as ReferenceTurnCost

    from stackguide.sim import compiled

    q3, rw, dt = -1.0, 0.05, 0.2  # the default cost: one root per row
    th = np.random.default_rng(rows + max_iter).uniform(-np.pi, np.pi, rows)
    alpha, beta = np.cos(th), np.sin(th)
    old = ReferenceTurnCost(q3, rw, dt)
    breaks = old.inflection_points(alpha, beta, -2.0, 2.0)
    lo, hi = breaks[:, :-1], breaks[:, 1:]
    a, b = np.broadcast_to(alpha[:, None], lo.shape), np.broadcast_to(beta[:, None], lo.shape)
    ref = old.stationary_points(lo, hi, a, b, max_iter)
    has = ~np.isnan(ref)
    assert has.sum() >= rows
    rising = old.df(lo, a, b)[has] < 0
    ours = np.array([compiled._newton_root(*bracket, dt, q3 * dt, q3 * dt**2, 2.0 * rw, max_iter)
                     for bracket in zip(lo[has], hi[has], rising, a[has], b[has], strict=True)])
    assert same_bits(ours, ref[has])


def test_negative_weights_are_handled_exactly(world):
    # concave speed cost and negative turn weight: optima sit at interval ends
    cost = FollowerCost((-3.0, -1.0), (0.5, 0.5), 40.0, (-0.5, -0.02))
    xf, xl = hard_states(world, 40, np.random.default_rng(11))
    assert_global_optimum(world, cost, xf, xl)


def test_turn_part_against_dense_scan(world):
    # A 1-D check of the w-part alone at 1e-6 resolution: non-convex weights.
    cost = FollowerCost((0, 0), (0, 0), -60.0, (0.0, 0.01))
    rng = np.random.default_rng(12)
    xf = random_states(world, 200, rng)
    xl = heading_state(5, 5, rng.uniform(-np.pi, np.pi, 200))
    u, _ = best_response(xf, xl, cost, world)
    w = np.linspace(-2, 2, 4_000_001)
    for i in range(0, 200, 20):
        d, dl = xf[i, 2:], xl[i, 2:]
        th = np.arctan2(d[1], d[0]) + w * world.dt
        f = cost.q_align * (dl[0] * np.cos(th) + dl[1] * np.sin(th)) + cost.r[1] * w**2
        ours = cost.q_align * (dl[0] * np.cos(np.arctan2(d[1], d[0]) + u[i, 1] * world.dt)
                               + dl[1] * np.sin(np.arctan2(d[1], d[0]) + u[i, 1] * world.dt))
        ours += cost.r[1] * u[i, 1] ** 2
        assert ours <= f.min() + 1e-12


def test_infeasible_only_from_invalid_states(world):
    # deep inside the circle at (7, 2) facing its centre: no speed leaves it -> NaN, infeasible
    trapped = heading_state(7.0, 2.5, -np.pi / 2)
    # inside the margin of the same circle facing out: a positive speed exits -> feasible
    escapable = heading_state(7.0, 3.05, np.pi / 2)
    outside_box = heading_state(0.05, 5.0, np.pi)  # outside the box, facing further out
    valid = heading_state(5.0, 5.0, 0.0)
    xf = np.stack([trapped, escapable, outside_box, valid])
    xl = np.tile(heading_state(5.0, 5.0, 0.0), (4, 1))
    u, feasible = best_response(xf, xl)
    np.testing.assert_array_equal(feasible, [False, True, False, True])
    assert np.isnan(u[~feasible]).all() and np.isfinite(u[feasible]).all()
    assert u[1, 0] > 0 and world.is_valid(world.step(xf[1], u[1])[:2])


def test_shape_errors_are_clear():
    with pytest.raises(ValueError, match=r"shape \(B, 4\)"):
        best_response(np.zeros((3, 3)), np.zeros((3, 3)))


def test_an_empty_world_is_a_box(world):
    from stackguide.sim.world import World

    empty = World(obstacles=())
    xf = heading_state(9.5, 5.0, 0.0)[None]  # facing the right wall 0.4 away
    xl = heading_state(12.0, 5.0, 0.0)[None]  # the leader's pull is through the wall
    u, ok = best_response(xf, xl, world=empty)
    assert ok[0] and empty.clearance(xf[:, :2]).shape == (1, 0)
    assert np.isclose(empty.step(xf, u)[0, 0], 9.9, atol=1e-6)  # stops at the wall
