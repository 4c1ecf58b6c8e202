"""Study building blocks: start pairs, Wilson intervals, perturbed and leaderless followers."""

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from stackguide.follower import FollowerCost
from stackguide.study import (
    perturbed_cost,
    sample_start_pairs,
    wilson_interval,
)


def test_start_pairs_meet_their_definition(world):
    leader, follower = sample_start_pairs(world, 500, seed=3)
    assert world.is_valid(leader[:, :2]).all() and world.is_valid(follower[:, :2]).all()
    assert (np.linalg.norm(leader[:, :2] - follower[:, :2], axis=1) <= 2.0).all()
    assert (world.distance_to_target(follower[:, :2]) >= 2.0).all()
    again = sample_start_pairs(world, 500, seed=3)
    np.testing.assert_array_equal(again[0], leader)


@given(st.integers(0, 200), st.integers(1, 200))
def test_wilson_interval_contains_the_estimate_and_matches_closed_form(k, n):
    k = min(k, n)
    lo, hi = wilson_interval(k, n)
    assert 0.0 <= lo <= k / n <= hi <= 1.0
    z2 = 1.959964**2
    if k == 0:  # closed form of the upper end at zero successes
        assert np.isclose(hi, z2 / (n + z2)) and lo == 0.0


def test_wilson_interval_known_value():
    # 50/100 -> [0.4038, 0.5962] (Wilson 1927; standard tables)
    lo, hi = wilson_interval(50, 100)
    assert np.isclose(lo, 0.40383, atol=1e-5) and np.isclose(hi, 0.59617, atol=1e-5)


def test_perturbed_cost_scales_each_weight_in_range():
    base = FollowerCost()
    rng = np.random.default_rng(0)
    for _ in range(100):
        c = perturbed_cost(base, rng)
        ratios = [c.q_leader[0] / base.q_leader[0], c.q_target[0] / base.q_target[0],
                  c.q_align / base.q_align, c.r[0] / base.r[0]]
        assert all(0.7 <= r <= 1.3 for r in ratios)
        assert c.q_leader[0] / base.q_leader[0] == c.q_leader[1] / base.q_leader[1]


def test_noisy_observations_stay_in_the_free_space_and_are_unbiased_away_from_obstacles(world):
    """Next to an obstacle every draw is valid (the planner's barrier needs it); far from one
    the noise is the plain Gaussian (mean ~ the truth, std ~ as configured)."""
    from stackguide.campaign import noisy_observation

    rng = np.random.default_rng(0)
    near = np.array([1.905, 2.5, 1.0, 0.0])  # on the margin of the rectangle (left face x = 2)
    draws = np.array([noisy_observation(near, world, 0.05, rng) for _ in range(300)])
    assert world.is_valid(draws[:, :2]).all()
    np.testing.assert_array_equal(draws[:, 2:], np.tile(near[2:], (300, 1)))
    free = np.array([5.0, 5.0, 0.0, 1.0])
    draws = np.array([noisy_observation(free, world, 0.05, rng) for _ in range(2000)])
    assert np.abs(draws[:, :2].mean(0) - free[:2]).max() < 0.005
    assert np.allclose(draws[:, :2].std(0), 0.05, rtol=0.1)
