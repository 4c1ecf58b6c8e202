"""The geodesic target cost: the smoothed distance field against independent truths (the
straight-line distance where nothing is in the way, the Dijkstra values it interpolates), and
the leader problem built on it against its numpy definition."""

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from planning_helpers import dmd_model

from stackguide.base.errors import ConfigError
from stackguide.control.ocp import geodesic_distance_sym, rollout
from stackguide.control.planners import LeaderSpec, LearnedPlanner, SolverSpec
from stackguide.sim.leader import DistanceField
from stackguide.sim.world import World


def test_without_obstacles_the_geodesic_distance_is_the_straight_line():
    world = World(obstacles=())
    d = geodesic_distance_sym(world, 0.1)
    rng = np.random.default_rng(0)
    for p in rng.uniform(0.2, 9.8, (200, 2)):
        straight = np.hypot(*(p - np.asarray(world.target)))
        # the 16-neighbour grid overestimates a straight line by at most ~2.7%
        assert float(d(p)) == pytest.approx(straight, rel=0.03, abs=0.02)


def test_the_spline_passes_through_the_field_and_the_fill_is_continuous_at_obstacles(world):
    field = DistanceField.compute(world, spacing=0.1, clearance=0.0)
    d = geodesic_distance_sym(world, 0.1)
    free = field.values < field.blocked_value
    i, j = np.nonzero(free)
    pick = np.random.default_rng(1).choice(len(i), 300, replace=False)
    for a, b in zip(i[pick], j[pick], strict=True):
        assert float(d([a * 0.1, b * 0.1])) == pytest.approx(field.values[a, b], abs=1e-6)
    filled = field.filled()
    np.testing.assert_array_equal(filled[free], field.values[free])
    # a free node and its blocked neighbour differ by a few spacings, not by the blocked value
    # (~40): the fill is the nearest free node's value plus the distance to it
    assert field.blocked_value > 30
    for axis in (0, 1):
        step = np.abs(np.diff(filled, axis=axis))
        edge = np.diff(free.astype(int), axis=axis) != 0
        assert edge.sum() > 100 and step[edge].max() <= 4 * 0.1


def test_behind_an_obstacle_the_geodesic_distance_is_longer_than_the_straight_line(world):
    d = geodesic_distance_sym(world, 0.1)
    behind = np.array([4.5, 7.5])  # the diamond (centre (6, 8)) is on its line to (9, 9)
    assert world.is_valid(behind)
    straight = np.hypot(*(behind - np.asarray(world.target)))
    assert float(d(behind)) > straight + 0.05


def test_geodesic_leader_problem_equals_its_definition(world):
    """The planner's objective with the geodesic target term equals the cost written out in
    numpy with the field's own interpolation (the paper's terms unchanged)."""
    spec = LeaderSpec(target_cost="geodesic")
    planner = LearnedPlanner(dmd_model(), world, spec, SolverSpec("ipopt", fallback=""))
    d = geodesic_distance_sym(world, spec.field_spacing)
    rng = np.random.default_rng(2)
    xl = np.array([3.0, 5.0, 1.0, 0.0])
    xf = np.array([2.5, 5.5, 1.0, 0.0])
    ul = rng.uniform([0, -1], [1.5, 1], (spec.horizon, 2))
    q2 = np.array([1.0, 0.5])  # the geodesic term weighs d^2 by mean(Q2) = 0.75
    xl_traj = rollout(world, xl, ul)
    pf = planner.model.rollout(xf[None], xl_traj[None, :-1], ul[None])[0, :, :2]
    want = (np.sum(np.asarray(spec.r) * ul**2)
            + sum(2.0 * np.sum((xl_traj[t, :2] - pf[t - 1]) ** 2)
                  + 0.75 * float(d(xl_traj[t, :2])) ** 2 for t in range(1, spec.horizon + 1)))
    f = ca.Function("f", [planner.nlp.x, planner.nlp.p], [planner.nlp.f])
    got = float(f(ul.ravel(), planner.parameters(xl, xf, q2)))
    assert got == pytest.approx(want, rel=1e-9)


def test_an_unknown_target_cost_is_named():
    with pytest.raises(ConfigError, match=r"leader\.target_cost='manhattan': expected one of "
                                          r"euclidean, geodesic"):
        LeaderSpec(target_cost="manhattan").check()
    with pytest.raises(ConfigError, match=r"leader\.field_spacing=0\.0"):
        LeaderSpec(target_cost="geodesic", field_spacing=0.0).check()


@settings(max_examples=12, deadline=None)
@given(lower=st.floats(-30.0, 20.0), side=st.floats(3.0, 25.0),
       where=st.tuples(st.floats(0.05, 0.95), st.floats(0.05, 0.95)),
       spacing=st.sampled_from([0.05, 0.1, 0.25]))
def test_the_field_covers_any_box_and_is_zero_at_its_target(lower, side, where, spacing):
    """Wherever the box lies and however large it is, the field's grid covers it, its zero sits
    at the target and, with nothing in the way, it is the straight-line distance (closed form;
    both the data stage's interpolation and the lead planner's look-up)."""
    from stackguide.control.lead import LeadField

    upper = lower + side
    target = tuple(lower + f * side for f in where)
    world = World(obstacles=(), lower=lower, upper=upper, target=target)
    field = DistanceField.compute(world, spacing=spacing, clearance=0.0)
    nodes = field.nodes
    assert nodes[0] <= lower - 0.1 + 1e-9 and nodes[-1] >= upper + 0.1 - 1e-9
    assert nodes[1] - nodes[0] == pytest.approx(spacing)
    assert float(field(np.asarray(target))) <= spacing  # the nearest node is the Dijkstra root
    rng = np.random.default_rng(0)
    p = rng.uniform(lower + spacing, upper - spacing, (200, 2))  # cells of free nodes only
    straight = np.hypot(*(p - np.asarray(target)).T)
    np.testing.assert_allclose(field(p), straight, rtol=0.03, atol=2 * spacing)
    lead = LeadField(world, spacing, 0.0, 2.0)
    np.testing.assert_allclose(lead.distance(p), straight, rtol=0.03, atol=2 * spacing)


def test_the_paper_box_keeps_the_grid_it_always_had(world):
    """The paper's box [0.1, 9.9] at the study's spacings is the grid over [0, 10] of before
    (the data stage's bytes depend on it)."""
    for spacing in (0.05, 0.1):
        nodes = DistanceField.compute(world, spacing=spacing, clearance=0.15).nodes
        np.testing.assert_array_equal(nodes, np.arange(round(10 / spacing) + 1) * spacing)


def visibility_distance(p: np.ndarray, target: np.ndarray, centre: np.ndarray,
                        half: float) -> float:
    """The exact shortest path from p to target around the open square |x - centre|_inf < half:
    Dijkstra (Floyd-Warshall) over the visibility graph of p, target and the square's corners,
    an edge wherever no point of the segment (2001 samples) lies strictly inside."""
    corners = [centre + half * np.array(s) for s in ((1, 1), (1, -1), (-1, 1), (-1, -1))]
    nodes = [np.asarray(p, float), *corners, np.asarray(target, float)]
    t = np.linspace(0.0, 1.0, 2001)[:, None]
    n = len(nodes)
    d = np.full((n, n), np.inf)
    for i in range(n):
        for j in range(n):
            seg = nodes[i] + t * (nodes[j] - nodes[i])
            if not (np.abs(seg - centre).max(axis=1) < half - 1e-9).any():
                d[i, j] = np.hypot(*(nodes[j] - nodes[i]))
    for k in range(n):
        d = np.minimum(d, d[:, k:k + 1] + d[k:k + 1, :])
    return float(d[0, -1])


def test_the_field_is_the_shortest_path_around_an_obstacle_by_its_visibility_graph():
    """One square obstacle: the Dijkstra field at grid nodes against the exact shortest path
    around the square grown by the margin and the field's clearance. The grid path is never
    shorter (bar the segment checks' resolution at a corner) and at most the 16-neighbour
    stencil's ~2.8% longer."""
    from stackguide.sim.world import Obstacle

    world = World(obstacles=(Obstacle(centre=(5.0, 5.0), radius=1.0, norm="linf",
                                      scale=(1.0, 1.0)),))
    spacing, clearance = 0.05, 0.15
    field = DistanceField.compute(world, spacing, clearance)
    half = 1.0 + world.margin + clearance
    nodes = field.nodes
    rng = np.random.default_rng(4)
    checked = 0
    for _ in range(400):
        i, j = rng.integers(0, len(nodes), 2)
        p = np.array([nodes[i], nodes[j]])
        if not world.in_box(p) or np.abs(p - 5.0).max() < half + 2 * spacing:
            continue
        exact = visibility_distance(p, np.asarray(world.target), np.array([5.0, 5.0]), half)
        got = field.values[i, j]
        assert exact - 0.02 <= got <= 1.028 * exact + 0.02, (p, exact, got)
        checked += 1
    assert checked > 200
    # the far corner: straight through the square is blocked, round its corner is the way
    k = round((1.0 - field.origin) / spacing)
    exact = 2 * np.hypot(5.0 - half - 1.0, 5.0 + half - 1.0)
    assert visibility_distance(np.array([1.0, 1.0]), np.asarray(world.target),
                               np.array([5.0, 5.0]), half) == pytest.approx(exact)
    assert exact - 0.02 <= field.values[k, k] <= 1.028 * exact + 0.02
    assert exact > np.hypot(8.0, 8.0) + 0.5  # the detour is real
