"""Study building blocks: start pairs, Wilson intervals, perturbed and leaderless followers."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stackguide.analysis.sampling import perturbed_cost, sample_start_pairs, wilson_interval
from stackguide.sim.follower import FollowerCost


def test_start_pairs_meet_their_definition(world):
    leader, follower = sample_start_pairs(world, 500, seed=3)
    assert world.is_valid(leader[:, :2]).all() and world.is_valid(follower[:, :2]).all()
    assert (np.linalg.norm(leader[:, :2] - follower[:, :2], axis=1) <= 2.0).all()
    assert (world.distance_to_target(follower[:, :2]) >= 2.0).all()
    again = sample_start_pairs(world, 500, seed=3)
    np.testing.assert_array_equal(again[0], leader)


Z = 1.959963984540054  # the 97.5% normal quantile


@settings(deadline=None)  # the first call imports scipy.stats
@given(st.integers(0, 200), st.integers(1, 200))
def test_wilson_interval_contains_the_estimate_and_matches_closed_form(k, n):
    k = min(k, n)
    lo, hi = wilson_interval(k, n)
    assert 0.0 <= lo <= k / n <= hi <= 1.0
    # Wilson (1927): the roots in p of (k/n - p)^2 = z^2 p (1 - p) / n
    p, z2 = k / n, Z * Z
    centre, half = (p + z2 / (2 * n)) / (1 + z2 / n), (
        Z * np.sqrt(p * (1 - p) / n + z2 / (4 * n * n)) / (1 + z2 / n))
    assert np.isclose(lo, 0.0 if k == 0 else centre - half, rtol=1e-12, atol=1e-14)
    assert np.isclose(hi, 1.0 if k == n else centre + half, rtol=1e-12, atol=1e-14)


def test_wilson_interval_known_values():
    # published values: 7/10 -> [0.3968, 0.8922], 50/100 -> [0.4038, 0.5962] (Newcombe 1998,
    # Table I; standard tables)
    for (k, n), want in {(7, 10): (0.3968, 0.8922), (50, 100): (0.4038, 0.5962)}.items():
        np.testing.assert_allclose(wilson_interval(k, n), want, atol=5e-5)
    # the ends: at 0/n and n/n one end is exact, the other z^2 / (n + z^2) from it
    z2 = Z * Z
    for n in (1, 10, 200):
        assert wilson_interval(0, n) == (0.0, pytest.approx(z2 / (n + z2), rel=1e-12))
        assert wilson_interval(n, n) == (pytest.approx(n / (n + z2), rel=1e-12), 1.0)
    assert wilson_interval(0, 0) == (0.0, 1.0)
    # a wider confidence level gives a wider interval
    lo90, hi90 = wilson_interval(7, 10, confidence=0.90)
    assert 0.3968 < lo90 and hi90 < 0.8922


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
    from stackguide.analysis.observation import noisy_observation

    rng = np.random.default_rng(0)
    near = np.array([1.905, 2.5, 1.0, 0.0])  # on the margin of the rectangle (left face x = 2)
    draws = np.array([noisy_observation(near, world, 0.05, rng) for _ in range(300)])
    assert world.is_valid(draws[:, :2]).all()
    np.testing.assert_array_equal(draws[:, 2:], np.tile(near[2:], (300, 1)))
    free = np.array([5.0, 5.0, 0.0, 1.0])
    draws = np.array([noisy_observation(free, world, 0.05, rng) for _ in range(2000)])
    assert np.abs(draws[:, :2].mean(0) - free[:2]).max() < 0.005
    assert np.allclose(draws[:, :2].std(0), 0.05, rtol=0.1)


# Golden draws of the hard start set, computed from the sampler as it was before the paper-like
# set was added (results/ and runs/ depend on them): the first pairs to 1e-12 and a hash of the
# whole 100-pair draw of the studies' default (seed 0, radius 2, goal distance 2).
GOLDEN_LEADER = [[0.8131388111730843, 1.5742985311672448, -2.064766875064535],
                 [4.387806760934348, 2.2141336368000717, 3.1166549718884005],
                 [5.700057228364557, 1.3053324149690788, 0.25997531093373594],
                 [2.904021775772528, 6.256935223641225, 2.388814597946574]]
GOLDEN_FOLLOWER = [[1.392650380732137, 3.2859389318336047, -2.2787816653581427],
                   [3.204394694453698, 2.3422246486310794, -0.17666057097299825],
                   [5.642851889295236, 1.2241533091239032, -0.8311294286532589],
                   [3.742705392539992, 7.770537954202138, -2.964201807008938]]
GOLDEN_SHA256 = "bef18c4761b5b370416fece794586a0f529008f0433c569cba375cfbf9301aca"


def test_hard_start_set_is_byte_identical_to_the_original_sampler(world):
    """Without a separation to keep, the draws are the original sampler's, byte for byte; with
    one, only a leader drawn closer than it to her follower is redrawn."""
    import dataclasses
    import hashlib

    world = dataclasses.replace(world, separation=0.0)

    leader, follower = sample_start_pairs(world, 4, seed=0)
    np.testing.assert_allclose(leader, GOLDEN_LEADER, rtol=0, atol=1e-12)
    np.testing.assert_allclose(follower, GOLDEN_FOLLOWER, rtol=0, atol=1e-12)
    leader, follower = sample_start_pairs(world, 100, seed=0, leader_radius=2.0,
                                          min_goal_distance=2.0)
    assert hashlib.sha256(leader.tobytes() + follower.tobytes()).hexdigest() == GOLDEN_SHA256
    # other radii and distances keep their draws too
    leader, follower = sample_start_pairs(world, 50, seed=7, leader_radius=1.5,
                                          min_goal_distance=3.0)
    np.testing.assert_allclose(leader[-1], [6.140991898526625, 5.135823497108303,
                                            -0.1425827178378336], rtol=0, atol=1e-12)
    np.testing.assert_allclose(follower[-1], [7.116677882090354, 4.699883373733138,
                                              1.6273842322484162], rtol=0, atol=1e-12)
