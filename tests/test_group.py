"""A group of followers: each one's best response keeps ``world.separation`` from the other
robots' steps at every instant, and stays the global optimum (checked against brute force);
the group resolves in index order."""

import numpy as np
import pytest
from brute import brute_force
from conftest import random_states
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from stackguide.sim.follower import FollowerCost, best_response, group_response
from stackguide.sim.world import World, heading_state, min_distance_moving


def blocked_states(world: World, n: int, rng: np.random.Generator):
    """Follower states (n, 4), leader next states (n, 4) and the steps of 3 other robots
    (n, 3, 2, 2) each: the leader ahead of him, the others starting along and around his ray
    within his reach and moving up to 0.4 m (a third of them standing), so the separation cuts
    his valid speeds into pieces (and sometimes forbids standing still)."""
    xf = random_states(world, n, rng)
    p, d = xf[:, :2], xf[:, 2:]
    reach = world.v_max * world.dt
    ahead = p + rng.uniform(0.2, 1.5, (n, 1)) * d + rng.normal(0, 0.3, (n, 2))
    xl = heading_state(ahead[:, 0], ahead[:, 1], rng.uniform(-np.pi, np.pi, n))
    along = p[:, None] + rng.uniform(0, 1.2 * reach, (n, 3, 1)) * d[:, None]
    start = along + rng.normal(0, 0.6 * world.separation, (n, 3, 2))
    move = rng.uniform(-0.28, 0.28, (n, 3, 2)) * (rng.uniform(size=(n, 3, 1)) > 1 / 3)
    return xf, xl, np.stack([start, start + move], axis=2)


def test_the_constrained_response_is_the_global_optimum(world):
    xf, xl, others = blocked_states(world, 500, np.random.default_rng(3))
    cost = FollowerCost()
    u, feasible = best_response(xf, xl, cost, world, others)
    brute, _ = brute_force(world, cost, xf, xl, others=others)
    found = np.isfinite(brute)
    assert feasible[found].all(), "a valid, separated control exists where brute force found one"
    ours = cost.evaluate(world, xf, xl, u)
    gap = ours[found] - brute[found]
    assert gap.max() <= 1e-6, f"worst gap {gap.max():.3g}"
    assert np.mean(np.abs(gap) < 1e-6) > 0.99  # brute force resolves the optimum: a real check
    p_next = world.step(xf, u)[feasible, :2]
    assert world.is_valid(p_next).all()
    assert apart(xf[feasible, :2], p_next, others[feasible]).min() >= world.separation
    # the constraint matters: the paper's follower breaks it in many of these rows, and from
    # some of them standing still breaks it too
    free, _ = best_response(xf, xl, cost, world)
    assert np.mean(apart(xf[:, :2], world.step(xf, free)[:, :2], others)
                   < world.separation) > 0.3
    still = apart(xf[:, :2], xf[:, :2], others) < world.separation
    assert still.sum() > 20 and feasible[still].any()


def apart(p0: np.ndarray, p1: np.ndarray, others: np.ndarray) -> np.ndarray:
    """The least distance (B,) of the steps p0 -> p1 ((B, 2) each) from the steps of others
    (B, M, 2, 2) at any instant, both moving linearly in time."""
    shape = (*others.shape[:2], 2)
    return min_distance_moving(np.broadcast_to(p0[:, None], shape),
                               np.broadcast_to(p1[:, None], shape), others[:, :, 0],
                               others[:, :, 1]).min(axis=1)


def test_the_interval_of_too_close_speeds_against_a_scan(world):
    """The separation interval's shadow geometry (``compiled._separation_interval``, every pair
    near at an unbounded reach) against a scan of 40001 speeds per row (the world's own
    min_distance_moving): the speeds too close form one open interval, with the ends found, for
    standing and moving others, heading at, past and away from them."""
    from stackguide.sim import compiled
    from stackguide.sim.follower import FAR_SLACK

    rng = np.random.default_rng(5)
    b = 400
    p = rng.uniform(4, 6, (b, 2))
    e = 0.2 * heading_state(p[:, 0], p[:, 1], rng.uniform(-np.pi, np.pi, b))[:, 2:]
    q0 = p + rng.normal(0, 0.5, (b, 2))
    q1 = q0 + rng.uniform(-0.4, 0.4, (b, 2)) * (rng.uniform(size=(b, 1)) > 0.3)
    others = np.stack([q0, q1], axis=1)[:, None]
    lo, hi = (x[:, 0] for x in compiled.near_intervals(p, e, np.full(b, np.inf), others,
                                                       world.separation, FAR_SLACK))
    v = np.linspace(-2.0, 6.0, 40001)  # speeds beyond [0, v_max] too: the geometry is global
    h = v[1] - v[0]
    shape = (b, len(v), 2)
    gap = min_distance_moving(np.broadcast_to(p[:, None], shape),
                              p[:, None] + v[None, :, None] * e[:, None],
                              np.broadcast_to(q0[:, None], shape),
                              np.broadcast_to(q1[:, None], shape))
    close = gap < world.separation
    inside = np.hypot(*(p - q0).T) < world.separation
    for i in range(b):
        if inside[i]:
            assert lo[i] == -np.inf and hi[i] == np.inf
            continue
        hits = np.flatnonzero(close[i])
        if hits.size < 3:  # none, or a touch below the scan's resolution
            continue
        assert np.all(np.diff(hits) == 1), f"row {i}: the speeds too close are not one interval"
        # an end at the scan's edge: the interval runs on past it (the shadow is unbounded)
        assert (lo[i] <= v[0] if hits[0] == 0 else abs(lo[i] - v[hits[0]]) <= h), i
        assert (hi[i] >= v[-1] if hits[-1] == len(v) - 1 else abs(hi[i] - v[hits[-1]]) <= h), i
    assert (~inside & (close.sum(axis=1) >= 3)).sum() > 60
    assert (close.sum(axis=1) == 0).sum() > 20


def test_others_that_never_bind_leave_the_papers_follower(world):
    rng = np.random.default_rng(4)
    xf = random_states(world, 400, rng)
    xl = heading_state(*(xf[:, :2] + rng.normal(0, 1, (400, 2))).T, rng.uniform(-3, 3, 400))
    free = best_response(xf, xl, FollowerCost(), world)
    nowhere = np.full((400, 2, 2, 2), np.nan)
    far = np.repeat(xf[:, None, None, :2] + np.array([[[50.0, 0.0]], [[0.0, -50.0]]]), 2,
                    axis=2)  # standing beyond any step
    for others in (nowhere, far):
        u, ok = best_response(xf, xl, FollowerCost(), world, others)
        assert np.array_equal(u, free[0]) and np.array_equal(ok, free[1])


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(2, 5), st.integers(0, 2**32 - 1))
def test_the_group_resolves_in_index_order(world, k, seed):
    """Follower i answers with the constrained best response against her step, the lower
    indices' resolved steps and the higher indices standing, and his step keeps the
    separation from each at every instant."""
    rng = np.random.default_rng(seed)
    b = 30
    centre = random_states(world, b, rng)[:, :2]
    xf = np.empty((b, k, 4))
    for i in range(k):  # a crowd within a metre of a point, valid positions
        p = np.clip(centre + rng.uniform(-1, 1, (b, 2)), world.lower, world.upper)
        p = np.where(world.is_valid(p)[:, None], p, centre)
        xf[:, i] = heading_state(p[:, 0], p[:, 1], rng.uniform(-np.pi, np.pi, b))
    xl = heading_state(*(centre + rng.normal(0, 0.5, (b, 2))).T, rng.uniform(-3, 3, b))
    xl_next = xl.copy()
    xl_next[:, :2] += rng.uniform(-0.3, 0.3, (b, 2))
    cost = FollowerCost()
    u, feasible = group_response(xf, xl, xl_next, cost, world)
    assert u.shape == (b, k, 2) and feasible.shape == (b, k)
    nxt = world.step(xf, u)[..., :2]
    for i in range(k):
        her = np.stack([xl[:, :2], xl_next[:, :2]], axis=1)[:, None]
        below = np.stack([xf[:, :i, :2], nxt[:, :i]], axis=2)
        below[~feasible[:, :i]] = np.nan  # an infeasible earlier follower is ignored
        above = np.repeat(xf[:, i + 1:, None, :2], 2, axis=2)
        others = np.concatenate([her, below, above], axis=1)
        want = best_response(xf[:, i], xl_next, cost, world, others)
        np.testing.assert_array_equal(u[:, i], want[0])
        np.testing.assert_array_equal(feasible[:, i], want[1])
        ok = feasible[:, i] & ~np.isnan(others).any(axis=(1, 2, 3))
        assert (apart(xf[ok, i, :2], nxt[ok, i], others[ok]) >= world.separation).all()


def test_shapes_are_checked(world):
    x = random_states(world, 3, np.random.default_rng(0))
    with pytest.raises(ValueError, match="others"):
        best_response(x, x, FollowerCost(), world, np.zeros((3, 2, 2)))
    with pytest.raises(ValueError, match=r"\(B, k, 4\)"):
        group_response(x, x, x, FollowerCost(), world)


# ---------------------------------------------------------------- a group guided
GROUP = [[0.1, 8.5, 0.1], [1.5, 9.0, 0.0], [0.5, 7.0, 1.0]]  # [x, y, theta] each
LEADER = [1.0, 8.0, 1.0]


def lead_spec():
    from stackguide.control.problem import LeaderSpec, LeadSpec

    return LeaderSpec(name="lead", problem="lead", lead=LeadSpec())


def test_a_group_answers_in_order_and_is_home_only_all_together(world):
    """A k = 3 run of the exact group lead planner: every step's responses are the group's
    (recomputed from the stored states, to the bit), and the run ends reached at the first
    step where all three are within the radius, not before."""
    from stackguide.control.guidance import guide

    xl0, xf0 = heading_state(*LEADER), heading_state(*np.array(GROUP).T)
    run = guide(group_planner(world), world, xl0, xf0, max_steps=150, reach_radius=0.5)
    assert run.reason == "reached" and run.group
    k = run.steps
    assert run.xf.shape == (k + 1, 3, 4) and run.uf.shape == (k, 3, 2)
    for t in range(k):
        u, ok = group_response(run.xf[t][None], run.xl[t][None], run.xl[t + 1][None],
                               FollowerCost(), world)
        assert ok.all() and np.array_equal(u[0], run.uf[t])
        np.testing.assert_array_equal(world.step(run.xf[t], run.uf[t]), run.xf[t + 1])
    home = np.linalg.norm(run.xf[:, :, :2] - np.asarray(world.target), axis=-1) <= 0.5
    assert home[-1].all() and not home[:-1].all(axis=1).any()
    assert home[:-1].any(), "some follower came home before the last of them did"


def test_followers_crossing_mid_step_break_the_separation(world):
    """Both samples of two followers are 0.41 m apart, yet they pass 0.1 m from each other
    half-way through the step; the leader is far from both."""
    from stackguide.control.guidance import step_hit

    xl = heading_state(8.0, 5.0, 0.0)
    xf = heading_state(np.array([4.0, 4.4]), np.array([5.0, 5.1]), np.array([0.0, np.pi]))
    nxt = xf.copy()
    nxt[:, 0] = [4.4, 4.0]
    assert np.linalg.norm(nxt[0, :2] - nxt[1, :2]) > 0.4
    assert step_hit(world, xl, xl, xf, nxt) == ("separation",
                                                 "follower 0 and follower 1 0.1 m apart")
    # one follower's hits name him by his index
    inside = nxt.copy()
    inside[1, :2] = [7.0, 2.0]  # the centre of obstacle 1
    assert step_hit(world, xl, xl, xf, inside) == ("collision_follower",
                                                    "follower 1: obstacle 1 (margin)")


def test_a_groups_summary_against_a_dense_scan(world):
    """The group's least separation (any two robots, any instant) and each follower's, and
    the group's final distance, against a scan of 2001 instants per step (random paths, so
    some pairs pass within millimetres: the scan must pick the right pair)."""
    from stackguide.control.guidance import GuidanceRun, summarize

    rng = np.random.default_rng(7)
    steps, k = 12, 3
    xl = np.cumsum(np.vstack([[5.0, 5.0], rng.normal(0, 0.2, (steps, 2))]), axis=0)
    xf = xl[:, None] + rng.normal(0, 0.5, (steps + 1, k, 2))
    pad = lambda p: np.concatenate([p, np.ones((*p.shape[:-1], 1)),  # noqa: E731
                                    np.zeros((*p.shape[:-1], 1))], axis=-1)
    run = GuidanceRun(pad(xl), pad(xf), np.zeros((steps, 2)), np.zeros((steps, k, 2)),
                      np.zeros(steps), np.zeros(steps, int), np.full(steps, "ok"),
                      np.zeros(steps, bool), "max_steps")
    summary = summarize(run, world, lead_spec())
    tau = np.linspace(0, 1, 2001)[:, None, None, None]
    robots = np.concatenate([xl[:, None], xf], axis=1)  # (K+1, k+1, 2)
    path = robots[:-1] + tau * (robots[1:] - robots[:-1])  # (T, K, k+1, 2)
    gaps = np.linalg.norm(path[:, :, :, None] - path[:, :, None], axis=-1)
    scan = [[gaps[:, :, i, j].min() for j in range(k + 1)] for i in range(k + 1)]
    for i in range(k + 1):
        scan[i][i] = np.inf
    def close(exact, scanned):  # the closed form is the least; the scan misses by < 1e-3 m
        return exact <= scanned + 1e-12 and scanned - exact < 1e-3

    assert close(summary["min_separation"], min(map(min, scan)))
    for i, numbers in enumerate(summary["followers"]):
        assert close(numbers["min_separation"], min(scan[i + 1]))
    final = np.linalg.norm(xf[-1] - np.asarray(world.target), axis=-1)
    assert summary["final_distance"] == pytest.approx(final.max())


def test_herding_switches_by_stromboms_rule(world):
    """Collect (lead the straggler toward the centroid, the law's gap ahead of him) when the
    follower farthest from the centroid is beyond r_a k^(2/3), r_a = world.separation; else
    drive (lead the centroid down the field, gap + r_a sqrt(k) ahead). Each against the
    steering of the lead point computed here."""
    from stackguide.control.herding import HerdingPlanner
    from stackguide.control.problem import LeadPolicy

    law = LeadPolicy(1.0, -0.4)
    planner = HerdingPlanner(world, lead_spec().lead, law)
    xl = heading_state(4.0, 5.0, 0.3)
    tight = heading_state(np.array([4.5, 4.8, 4.6]), np.array([5.0, 5.1, 5.3]), np.zeros(3))
    spread = tight.copy()
    spread[2, :2] = [4.6, 6.0]  # 0.67 m from the centroid, beyond 0.2 * 3^(2/3) = 0.416 m
    r_a, k = world.separation, 3
    c = tight[:, :2].mean(axis=0)
    assert np.linalg.norm(tight[:, :2] - c, axis=1).max() < r_a * k ** (2 / 3)
    u = planner.plan(xl, tight).ul
    assert planner.last_mode == "drive"
    q, delta = planner.field.lead(c[None], planner.field.steps(np.array([1.0 + r_a * np.sqrt(k)])))
    want = planner.capped(xl[None], planner.steer(xl[None], q, delta[:, 0], delta[:, 1]))
    np.testing.assert_array_equal(u, want)

    c = spread[:, :2].mean(axis=0)
    to_group = (c - spread[2, :2]) / np.linalg.norm(c - spread[2, :2])
    u = planner.plan(xl, spread).ul
    assert planner.last_mode == "collect"
    q = spread[2, :2] + 1.0 * to_group
    want = planner.capped(xl[None], planner.steer(xl[None], q[None], to_group[:1], to_group[1:]))
    np.testing.assert_array_equal(u, want)


def test_the_no_model_law_leads_a_groups_straggler(world):
    """For a group the no-model law is its one-follower law applied to the follower farthest
    from home: here the one far down the left side, the others next to the destination."""
    from stackguide.control.lead import NoModelPlanner
    from stackguide.control.problem import LeadPolicy

    planner = NoModelPlanner(world, lead_spec().lead, LeadPolicy(1.0, -0.4))
    xl = heading_state(4.0, 5.0, 0.3)
    group = heading_state(np.array([8.5, 0.5, 8.8]), np.array([8.6, 1.0, 8.2]), np.zeros(3))
    alone = planner.plan(xl, group[1]).ul
    np.testing.assert_array_equal(planner.plan(xl, group).ul, alone)
    assert not np.array_equal(planner.plan(xl, group[0]).ul, alone)


def test_the_figure_and_the_animation_draw_every_follower(world):
    from stackguide.plots.figures import animation_frames, guidance_figure

    xl = np.tile(heading_state(1.0, 8.0, 0.0), (3, 1))
    xf = np.tile(heading_state(*np.array(GROUP).T), (3, 1, 1))
    fig = guidance_figure(world, xl, xf, "three")
    labels = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert labels == ["destination", "leader", "follower 0", "follower 1", "follower 2"]
    # the animation: its frames change when the last follower's path changes, and only then
    moved = xf.copy()
    moved[1:, 2, :2] += [0.0, -1.5]
    frames = [np.asarray(f) for f in animation_frames(world, xl, xf, "three", every=1)]
    again = [np.asarray(f) for f in animation_frames(world, xl, xf, "three", every=1)]
    other = [np.asarray(f) for f in animation_frames(world, xl, moved, "three", every=1)]
    assert len(frames) == 3
    assert all(np.array_equal(a, b) for a, b in zip(frames, again, strict=True))
    assert np.array_equal(frames[0], other[0]) and not np.array_equal(frames[2], other[2])


# ---------------------------------------------------------------- the group's lead planner
def test_a_separated_run_is_the_last_one_that_keeps_apart_below_the_wanted_run(world):
    """Against a scan of 4001 runs along each ray: the largest run at or below the wanted one
    whose step keeps the separation from every other robot's step at every instant."""
    from stackguide.sim import compiled
    from stackguide.sim.follower import BOUNDARY_BACKOFF, FAR_SLACK

    rng = np.random.default_rng(11)
    b, m = 200, 3
    p = rng.uniform(3, 7, (b, 2))
    angle = rng.uniform(-np.pi, np.pi, b)
    d = np.column_stack([np.cos(angle), np.sin(angle)])
    wanted = rng.uniform(0, 0.4, b)
    start = p[:, None] + rng.uniform(0, 0.5, (b, m, 1)) * d[:, None] \
        + rng.normal(0, 0.15, (b, m, 2))
    move = rng.uniform(-0.2, 0.2, (b, m, 2)) * (rng.uniform(size=(b, m, 1)) > 0.5)
    others = np.stack([start, start + move], axis=2)
    ours = np.array([compiled._separated_run(p[i], d[i], wanted[i], others[i],
                                             world.separation, FAR_SLACK, BOUNDARY_BACKOFF)
                     for i in range(b)])
    s = np.linspace(0, 1, 4001)[None] * wanted[:, None]  # (B, S)
    ends = p[:, None] + s[..., None] * d[:, None]
    shape = (b, s.shape[1], m, 2)
    gap = min_distance_moving(np.broadcast_to(p[:, None, None], shape),
                              np.broadcast_to(ends[:, :, None], shape),
                              np.broadcast_to(others[:, None, :, 0], shape),
                              np.broadcast_to(others[:, None, :, 1], shape))
    ok = (gap >= world.separation).all(axis=-1)
    scan = np.where(ok, s, -np.inf).max(axis=1)
    found = np.isfinite(scan)
    assert np.all(np.abs(ours[found] - scan[found]) <= wanted[found] / 4000 + 1e-9)
    assert np.all(ours[~found] == 0.0)
    assert 0.2 < np.mean(ours < wanted) < 0.9  # cut and uncut rays both occur
    end = p + ours[:, None] * d
    assert (apart(p[found], end[found], others[found]) >= world.separation - 1e-9).all()


def group_planner(world, model=None):
    from stackguide.control.group_lead import make_group_lead_planner
    from stackguide.control.problem import GroupSpec, LeadSpec

    return make_group_lead_planner(world, LeadSpec(), GroupSpec(), FollowerCost(), model,
                                   None if model is None else np.full(10, 0.2))


def test_the_exact_group_planner_predicts_the_true_first_step_and_keeps_it_safe(world):
    """model_based for k = 3: every plan's predicted first step is the group's true answer to
    her first control (the same bits), and every step planned safe ("ok") is safe in
    continuous time on the true group (no collision, no separation break); it brings the
    group home from the example start."""
    from stackguide.control.guidance import guide, step_hit

    planner = group_planner(world)
    xl0, xf0 = heading_state(*LEADER), heading_state(*np.array(GROUP).T)
    run = guide(planner, world, xl0, xf0, max_steps=80)
    assert run.reason == "reached", run.hit
    planner.reset()
    for t in range(run.steps):
        plan = planner.plan(run.xl[t], run.xf[t])
        np.testing.assert_array_equal(plan.ul[0], run.ul[t])
        xf_pred = plan.predict()[1]
        np.testing.assert_array_equal(xf_pred[1], run.xf[t + 1])
        if plan.status == "ok":
            assert step_hit(world, run.xl[t], run.xl[t + 1], run.xf[t], run.xf[t + 1]) is None


def test_a_learned_group_planner_never_asks_the_exact_followers(world, monkeypatch):
    from planning_helpers import dmd_model

    from stackguide.control import group_lead
    from stackguide.control.guidance import guide

    def forbidden(*args, **kwargs):
        raise AssertionError("a learned planner called the exact best response")

    monkeypatch.setattr(group_lead, "group_response", forbidden)
    planner = group_planner(world, dmd_model())
    xl0, xf0 = heading_state(*LEADER), heading_state(*np.array(GROUP).T)
    run = guide(planner, world, xl0, xf0, max_steps=15)
    assert run.steps == 15 or run.reason != "max_steps"
    assert run.status.size == run.steps


def test_the_family_collects_and_drives(world):
    """Every lead policy anchored on each follower (collect him) and on the centroid (drive):
    |gaps| |offsets| (k + 1) candidates, and her first control of each anchor is the policy
    applied to that anchor's position."""
    planner = group_planner(world)
    params, anchors = planner.family(3)
    assert len(params) == 20 * 4 and sorted(set(anchors.tolist())) == [0, 1, 2, 3]
    xl, xf = heading_state(*LEADER), heading_state(*np.array(GROUP).T)
    result = planner.evaluate(xl, xf, params, anchors)
    for anchor in range(4):
        rows = anchors == anchor
        at = xf[anchor] if anchor < 3 else np.r_[xf[:, :2].mean(axis=0), 1.0, 0.0]
        u = planner.policy(np.tile(xl, (rows.sum(), 1)), np.tile(at, (rows.sum(), 1)),
                           planner.field.steps(params[rows, 0]), np.cos(params[rows, 1]),
                           np.sin(params[rows, 1]))
        np.testing.assert_allclose(result.ul[rows, 0, 1], u[:, 1])
        assert (result.ul[rows, 0, 0] <= u[:, 0] + 1e-15).all()  # her speed only capped


def test_the_group_score_prices_each_followers_cut_on_the_clamp(world):
    """By hand, as for one follower (test_lead.py): a model drifting every follower 0.3 m
    straight down a step; the one at (7, 4) stops on the circle's margin line y = 3.1 at
    step 3 and is cut by the whole 0.3 m of steps 4..10 (2.1 m), the one at (4.5, 6) walks
    free to y = 3. cut_weight prices those 2.1 m and nothing else."""
    from test_lead import Drift

    from stackguide.control.group_lead import make_group_lead_planner
    from stackguide.control.problem import GroupSpec, LeadSpec

    model = Drift(np.array([0.0, -0.3]))
    xl = heading_state(2.0, 9.5, 0.0)  # far away: she plays no part in their drift
    xf = heading_state(np.array([7.0, 4.5]), np.array([4.0, 6.0]), np.full(2, -np.pi / 2))
    rolled = []
    for weight in (0.0, 10.0):
        planner = make_group_lead_planner(world, LeadSpec(cut_weight=weight), GroupSpec(),
                                          FollowerCost(), model, None)
        rolled.append(planner.evaluate(xl, xf, np.array([[1.0, 0.0]]), np.array([0])))
    np.testing.assert_allclose(rolled[0].xf[0, 1:, 0, 1][2:], 3.1, atol=1e-6)
    np.testing.assert_allclose(rolled[0].xf[0, 1:, 1, 1], 6.0 - 0.3 * np.arange(1, 11),
                               atol=1e-12)
    assert np.isfinite(rolled[0].score).all()
    np.testing.assert_allclose(rolled[1].score - rolled[0].score, 10.0 * 2.1, atol=1e-5)
