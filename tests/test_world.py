"""World invariants: heading stays a unit vector, clearance matches the shapes, numpy == casadi."""

import casadi as ca
import numpy as np
import pytest
from follower_reference import (
    other_worlds,
    reference_clearance,
    reference_is_valid_xy,
    reference_ray_free_intervals,
    same_bits,
    varied_states,
)
from hypothesis import given, settings
from hypothesis import strategies as st

from stackguide.sim.world import World, heading_state, unicycle_step


def inside_shape_by_definition(p: np.ndarray, margin: float) -> np.ndarray:
    """Point-in-shape from the obstacles' plain descriptions, not from the norm code."""
    x, y = p[:, 0], p[:, 1]
    m = margin
    rect = (np.abs(x - 2.5) < 0.5 * (1 + m)) & (np.abs(y - 2.8) < 1.2 * (1 + m))
    circle2 = (x - 7) ** 2 + (y - 2) ** 2 < (1 + m) ** 2
    circle3 = (x - 2) ** 2 + (y - 7) ** 2 < (1 + m) ** 2
    diamond = np.abs(x - 6) + np.abs(y - 8) < 1 + m
    return np.stack([rect, circle2, circle3, diamond], -1)


def test_paper_rectangle_is_as_described(world):
    # The rectangle of the paper without margin: x in [2, 3], y in [1.6, 4.0].
    bare = World(margin=0.0)
    corners = np.array([[2, 1.6], [3, 1.6], [2, 4.0], [3, 4.0], [2.5, 4.0], [3.0, 2.8]])
    np.testing.assert_allclose(bare.clearance(corners)[:, 0], 0.0, atol=1e-12)
    assert world.is_valid(np.array([[1.94, 2.0], [2.5, 4.13]])).all()
    assert not world.is_valid(np.array([[1.96, 2.0], [2.5, 4.11]])).any()


def test_clearance_sign_matches_point_in_shape(world):
    rng = np.random.default_rng(1)
    p = rng.uniform(0, 10, (200_000, 2))
    for margin in (0.0, world.margin):
        w = World(margin=margin)
        np.testing.assert_array_equal(w.clearance(p) < 0, inside_shape_by_definition(p, margin))


def test_box_validity_is_closed(world):
    edge = np.array([[0.1, 5.0], [9.9, 5.0], [5.0, 0.1], [0.1, 9.9]])
    assert world.is_valid(edge).all()
    nudge = np.array([[-1e-9, 0], [1e-9, 0], [0, -1e-9], [-1e-9, 0]])
    assert not world.is_valid(edge + nudge).any()


@settings(max_examples=50, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_unicycle_keeps_unit_heading_and_moves_along_old_heading(seed):
    rng = np.random.default_rng(seed)
    x = heading_state(*rng.uniform(0, 10, (2, 500)), rng.uniform(-np.pi, np.pi, 500))
    u = np.column_stack([rng.uniform(0, 2, 500), rng.uniform(-2, 2, 500)])
    for _ in range(200):  # long chains: the rotation must not drift off the unit circle
        xn = unicycle_step(x, u, 0.2)
        np.testing.assert_allclose(xn[:, :2], x[:, :2] + 0.2 * u[:, :1] * x[:, 2:], atol=1e-12)
        x = xn
    np.testing.assert_allclose(np.hypot(x[:, 2], x[:, 3]), 1.0, atol=1e-12)
    # the heading angle advances by w dt per step
    x0 = heading_state(0, 0, 0.3)
    x1 = unicycle_step(x0, np.array([1.0, 1.5]), 0.2)
    np.testing.assert_allclose(np.arctan2(x1[3], x1[2]), 0.3 + 1.5 * 0.2, atol=1e-14)


@pytest.mark.parametrize("w", [World(), *other_worlds()], ids=["paper", "scaled", "empty"])
def test_numpy_and_casadi_agree(w):
    # one formula, two backends: the clearance (+ - * / sqrt abs max, correctly rounded in
    # both) to the bit; the step to rounding (numpy's cos and sin need not be the C library's)
    rng = np.random.default_rng(2)
    xs, us = ca.SX.sym("x", 4), ca.SX.sym("u", 2)
    step = ca.Function("step", [xs, us], [w.step_sym(xs, us)])
    clear = ca.Function("clear", [xs], [w.clearance_sym(xs[:2])])
    x = heading_state(*rng.uniform(-1, 11, (2, 2000)), rng.uniform(-np.pi, np.pi, 2000))
    u = np.column_stack([rng.uniform(0, 2, 2000), rng.uniform(-2, 2, 2000)])
    step_map, clear_map = step.map(2000), clear.map(2000)
    np.testing.assert_allclose(np.asarray(step_map(x.T, u.T)).T, w.step(x, u), rtol=1e-15,
                               atol=1e-15)
    if w.obstacles:
        assert same_bits(np.asarray(clear_map(x.T)).T, w.clearance(x[:, :2]))
    # and both are the definition: position along the old heading, heading angle + w dt
    theta = np.arctan2(x[:, 3], x[:, 2]) + w.dt * u[:, 1]
    np.testing.assert_allclose(w.step(x, u), np.column_stack(
        [x[:, :2] + w.dt * u[:, :1] * x[:, 2:], np.cos(theta), np.sin(theta)]), atol=1e-14)


def test_ray_intervals_match_dense_sampling(world):
    rng = np.random.default_rng(3)
    p = rng.uniform(0, 10, (300, 2))
    d = heading_state(0, 0, rng.uniform(-np.pi, np.pi, 300))[:, 2:] * rng.uniform(0.5, 3, (300, 1))
    t = np.linspace(-5, 5, 20001)
    box_lo, box_hi, obs_lo, obs_hi = world.ray_free_intervals(p, d)
    pts = p[:, None] + t[None, :, None] * d[:, None]
    inside_obs = world.clearance(pts) < 0  # (B, T, M)
    in_box = world.in_box(pts)
    pred_obs = (t[None, :, None] > obs_lo[:, None]) & (t[None, :, None] < obs_hi[:, None])
    pred_box = (t[None] >= box_lo[:, None]) & (t[None] <= box_hi[:, None])
    # sampled points within 1e-9 of an interval end may fall either side
    tt = t[None, :, None]
    near_obs = (np.abs(tt - obs_lo[:, None]) < 1e-9) | (np.abs(tt - obs_hi[:, None]) < 1e-9)
    near_box = (np.abs(t - box_lo[:, None]) < 1e-9) | (np.abs(t - box_hi[:, None]) < 1e-9)
    ok_obs = (inside_obs == pred_obs) | near_obs
    ok_box = (in_box == pred_box) | near_box
    assert ok_obs.all() and ok_box.all()


def test_max_free_step_is_the_first_boundary(world):
    rng = np.random.default_rng(4)
    from conftest import random_states

    x = random_states(world, 5000, rng)
    e = world.dt * x[:, 2:]
    t = world.max_free_step(x[:, :2], e, world.v_max)
    s = np.linspace(0, 1, 400)
    path = x[:, None, :2] + (s[None, :, None] * t[:, None, None]) * e[:, None]
    assert world.is_valid(path).all()
    # just beyond the returned step the ray is blocked, unless the speed limit was binding
    beyond = x[:, :2] + (t * (1 + 1e-6) + 1e-6)[:, None] * e
    limited = t >= world.v_max * (1 - 1e-8)
    assert (~world.is_valid(beyond) | limited).all()
    assert (~limited).sum() > 100


def test_the_papers_starts_are_valid_though_on_the_box_edge(world):
    starts = np.array([[1, 8], [0.1, 8.5], [1, 2.5], [0.5, 3], [6, 0.5], [5.5, 0.1]])
    assert world.is_valid(starts).all()


@pytest.mark.parametrize("w", [World(), *other_worlds()], ids=["paper", "scaled", "empty"])
def test_geometry_bits_match_the_frozen_reference(w):
    # max_free_step (leaders) and best_response (followers) feed the data stage's bytes
    rng = np.random.default_rng(5)
    xf, _ = varied_states(w, 3000, rng)
    p, e = xf[:, :2], w.dt * xf[:, 2:]
    with np.errstate(all="ignore"):
        got, ref = w.ray_free_intervals(p, e), reference_ray_free_intervals(w, p, e)
    assert all(same_bits(g, r) for g, r in zip(got, ref, strict=True))
    cand = rng.uniform(-0.5, 2.5, (len(p), 13))
    cand[:, :3] = [0.0, -0.0, w.v_max]
    px, py = p[:, :1] + cand * e[:, :1], p[:, 1:] + cand * e[:, 1:]
    assert same_bits(w.is_valid_xy(px, py), reference_is_valid_xy(w, px, py))
    clear = np.empty((len(p), len(w.obstacles)))
    for j, ob in enumerate(w.obstacles):
        clear[:, j] = reference_clearance(p[:, 0], p[:, 1], ob, w.margin)
    assert same_bits(w.clearance(p), clear)
