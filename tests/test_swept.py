"""Continuous-time safety of a step: the body clearance along a segment and the distance of two
robots moving within a step, against brute force along the step, and the cases that sampled
states miss (a corner cut between two valid samples, robots crossing mid-step)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stackguide.sim.backend import NUMPY
from stackguide.sim.world import (
    NORMS,
    Obstacle,
    World,
    min_distance_moving,
    min_distance_moving_run,
    obstacle_clearance,
)

T = np.linspace(0.0, 1.0, 4001)
coords = st.floats(-3.0, 3.0)
points = st.tuples(coords, coords)


@settings(max_examples=300, deadline=None)
@given(p0=points, p1=points, norm=st.sampled_from(NORMS),
       scale=st.tuples(st.floats(0.3, 3.0), st.floats(0.3, 3.0)), radius=st.floats(0.1, 2.0))
def test_the_swept_clearance_is_the_smallest_body_clearance_along_the_segment(p0, p1, norm, scale,
                                                                               radius):
    """Brute force: the body clearance (margin 0) at 4001 points of the segment. The closed
    form is never above the sampled minimum, and below it by at most the step between samples
    times the norm's Lipschitz constant in scaled units."""
    ob = Obstacle((0.0, 0.0), radius, norm, scale)
    world = World(obstacles=(ob,), lower=-10.0, upper=10.0, target=(9.0, 9.0))
    p0, p1 = np.asarray(p0), np.asarray(p1)
    path = p0 + T[:, None] * (p1 - p0)
    brute = obstacle_clearance(path[:, 0], path[:, 1], ob, 0.0, NUMPY).min()
    exact = float(world.swept_clearance(p0, p1)[0])
    lipschitz = 2.0 / min(scale)  # the l1 norm's constant is sqrt(2) in the worst direction
    assert exact <= brute + 1e-12
    assert exact >= brute - lipschitz * np.hypot(*(p1 - p0)) * (T[1] - T[0]) - 1e-12


def test_a_step_that_cuts_a_corner_between_two_valid_samples_enters_the_body(world):
    """Both samples keep the paper's margin around the diamond (centre (6, 8), radius 1), but the
    straight step between them crosses its corner: the sampled check passes, the swept one
    does not."""
    p0, p1 = np.array([4.95, 8.0 + 0.2]), np.array([6.2, 6.85])  # left corner to bottom corner
    assert world.is_valid(p0) and world.is_valid(p1)
    diamond = world.swept_clearance(p0, p1)[3]
    assert diamond < 0.0  # |x - 6| + |y - 8| < 1 somewhere along it
    mid = (p0 + p1) / 2
    assert abs(mid[0] - 6.0) + abs(mid[1] - 8.0) < 1.0
    assert world.min_swept_clearance(p0, p1) == pytest.approx(diamond)
    assert World(obstacles=()).min_swept_clearance(p0, p1) == np.inf


def test_robots_crossing_paths_mid_step_come_together_between_the_samples():
    """Two robots swap places in one step: 2 m apart at both samples, 0 at the middle."""
    a0, a1 = np.array([1.0, 5.0]), np.array([3.0, 5.0])
    b0, b1 = a1.copy(), a0.copy()
    assert np.hypot(*(a0 - b0)) == 2.0 and np.hypot(*(a1 - b1)) == 2.0
    assert min_distance_moving(a0, a1, b0, b1) == pytest.approx(0.0, abs=1e-15)
    # passing side by side 0.15 m apart, the closest instant inside the step
    b0, b1 = np.array([3.0, 5.15]), np.array([1.0, 5.15])
    assert min_distance_moving(a0, a1, b0, b1) == pytest.approx(0.15)


@settings(max_examples=200, deadline=None)
@given(a0=points, a1=points, b0=points, b1=points)
def test_the_moving_distance_is_the_minimum_over_the_step(a0, a1, b0, b1):
    a0, a1, b0, b1 = map(np.asarray, (a0, a1, b0, b1))
    brute = np.hypot(*((a0 + T[:, None] * (a1 - a0)) - (b0 + T[:, None] * (b1 - b0))).T).min()
    exact = float(min_distance_moving(a0, a1, b0, b1))
    speed = np.hypot(*((a1 - a0) - (b1 - b0)))
    assert brute - speed * (T[1] - T[0]) - 1e-12 <= exact <= brute + 1e-12


@settings(max_examples=200, deadline=None)
@given(a0=points, a1=points, p=points, angle=st.floats(-np.pi, np.pi),
       runs=st.tuples(st.floats(0.0, 3.0), st.floats(0.0, 3.0)))
def test_the_distance_to_a_run_of_unknown_length_is_the_least_over_every_length(a0, a1, p,
                                                                                 angle, runs):
    """Brute force over 201 run lengths in [lo, hi], each by the exact moving distance: the
    triangle's distance is their minimum (to the grid's resolution), and with lo = hi it is the
    moving distance itself."""
    a0, a1, p = map(np.asarray, (a0, a1, p))
    d = np.array([np.cos(angle), np.sin(angle)])
    lo, hi = sorted(runs)
    lengths = np.linspace(lo, hi, 201)
    every = min_distance_moving(a0, a1, p, p + lengths[:, None] * d)
    exact = float(min_distance_moving_run(a0, a1, p, d, lo, hi))
    # between two grid lengths the point at any instant moves at most (hi - lo) / 200
    assert every.min() - (hi - lo) / 200 - 1e-9 <= exact <= every.min() + 1e-9
    fixed = float(min_distance_moving_run(a0, a1, p, d, lo, lo))
    assert fixed == pytest.approx(float(min_distance_moving(a0, a1, p, p + lo * d)), abs=1e-12)


def test_both_are_batched_over_leading_axes(world):
    rng = np.random.default_rng(0)
    p0, p1 = rng.uniform(0, 10, (3, 5, 2)), rng.uniform(0, 10, (3, 5, 2))
    batched = world.swept_clearance(p0, p1)
    assert batched.shape == (3, 5, 4)
    for i in range(3):
        for j in range(5):
            np.testing.assert_allclose(batched[i, j], world.swept_clearance(p0[i, j], p1[i, j]))
    assert min_distance_moving(p0, p1, p1, p0).shape == (3, 5)
