"""Receding-horizon guidance (paper Algorithm 1), closed on the true follower.

Each step k: the leader observes the follower (``observe``, identity by default), plans from
(x^L_k, observed x^F_k), applies the first control; the true follower answers the leader's next
state with his exact best response. A group of k >= 2 followers (x^F_0 of shape (k, 4)) answers
in index order, each step also keeping ``world.separation`` from the other robots' at every
instant (``sim.follower.group_response``); the planner then plans from the whole group's states. A
run ends with one of ``REASONS``:

* ``reached`` (success): the follower (every follower of a group, at the same step) is within
  ``reach_radius`` of the destination;
* ``max_steps``: ``max_steps`` steps without reaching it;
* ``collision_leader`` / ``collision_follower``: a robot's new state is not valid (exact
  clearance with margin, closed box), or its step entered an obstacle's body between the
  samples (``World.swept_clearance`` < 0), judged leader first;
* ``separation``: two robots came closer than ``world.separation`` at some instant of the
  step (both moving linearly in time, ``min_distance_moving``);
* ``follower_infeasible``: no control keeps the follower (a follower of a group) valid (his
  row is NaN, see below).

``hit`` says which robot and what: ``"follower: obstacle 3 between samples"``,
``"leader: the box"``, ``"leader and follower 0.13 m apart"``; in a group the followers are
numbered from 0 (``"follower 1 and follower 2 0.13 m apart"``), and an infeasible end names
the followers with no valid control (``"follower 2: no valid control"``); "" when the run did
not collide (one follower's infeasible end included).

A failed solve is never applied: the loop applies the previous successful plan shifted by one
more step (status ``fail_shifted``) or, when that plan is used up or there is none, stops the
leader, u = (0, 0) (``fail_stop``); a good solve is ``ok``, and a lead plan applied although
none of its candidates was safe is ``unsafe`` (``control.lead``).

The loop is reusable: the true follower (his cost and the world he believes in) and the
observation of his state are parameters, so random starts, perturbed follower weights, noisy
observations or a follower alone (a ``FixedControls`` leader standing still, his cost without
the leader term) run through the same code.

``summarize`` gives a run's numbers, ``classify_run`` how it failed (``FAILURES``, by a fixed
rule on its trajectory) and whether it came within 0.5 / 1.0 of the destination.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from tqdm.auto import tqdm

from stackguide.control.lead import UNSAFE
from stackguide.control.planners import Planner
from stackguide.control.problem import LeaderSpec
from stackguide.sim.follower import FollowerCost, best_response, group_response
from stackguide.sim.world import World, min_distance_moving

log = logging.getLogger(__name__)

REASONS = ("reached", "max_steps", "collision_leader", "collision_follower", "separation",
           "follower_infeasible")
COLLISIONS = ("collision_leader", "collision_follower", "separation")  # what counts as one
STATUSES = ("ok", UNSAFE, "fail_shifted", "fail_stop")

Observation = Callable[[np.ndarray], np.ndarray]


@dataclass(frozen=True)
class TrueFollower:
    """The real follower: his cost and the world he plans in (by default the true one)."""

    cost: FollowerCost = field(default_factory=FollowerCost)
    world: World = field(default_factory=World)

    def respond(self, xf: np.ndarray, xl_next: np.ndarray,
                xl: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """His exact best response u (2,) and whether he has one, from xf (4,) to the leader's
        next state (4,); for a group xf (k, 4), the group's responses u (k, 2) and (k,) bools
        to her step xl -> xl_next (``group_response``: they keep apart from it)."""
        if xf.ndim == 2:
            if xl is None:
                raise ValueError("a group answers the leader's step: pass her state xl too")
            u, ok = group_response(xf[None], xl[None], xl_next[None], self.cost, self.world)
            return u[0], ok[0]
        u, ok = best_response(xf[None], xl_next[None], self.cost, self.world)
        return u[0], ok[0]


@dataclass(frozen=True)
class GuidanceRun:
    """A closed-loop run of K steps.

    xl, xf (K+1, 4) states; ul, uf (K, 2) controls (a group's xf (K+1, k, 4), uf (K, k, 2));
    solve_time (K,) seconds of the solver calls; iterations (K,); status (K,) strings in
    ``STATUSES``; fallback (K,) whether the fallback solver was needed; reason in
    ``REASONS``; hit: which robot and what it hit (see the module docstring). When the run
    ends ``follower_infeasible``, the follower's last control and state are NaN.
    """

    xl: np.ndarray
    xf: np.ndarray
    ul: np.ndarray
    uf: np.ndarray
    solve_time: np.ndarray
    iterations: np.ndarray
    status: np.ndarray
    fallback: np.ndarray
    reason: str
    hit: str = ""

    @property
    def steps(self) -> int:
        return len(self.ul)

    @property
    def success(self) -> bool:
        return self.reason == "reached"

    @property
    def group(self) -> bool:
        """Whether the run guided a group of followers (xf (K+1, k, 4))."""
        return self.xf.ndim == 3


def guide(planner: Planner, world: World, xl0: np.ndarray, xf0: np.ndarray,
          follower: TrueFollower | None = None, observe: Observation | None = None,
          max_steps: int = 150, reach_radius: float = 0.5,
          progress: bool = False) -> GuidanceRun:
    """Run Algorithm 1 from x^L_0 (4,) and x^F_0, (4,) for one follower or (k, 4) for a group
    of k >= 2; see the module docstring."""
    follower = TrueFollower(world=world) if follower is None else follower
    observe = (lambda x: x) if observe is None else observe
    target = np.asarray(world.target)
    xl, xf = [np.asarray(xl0, dtype=float)], [np.asarray(xf0, dtype=float)]
    if xf[0].ndim == 2 and len(xf[0]) < 2:
        raise ValueError(f"a group has k >= 2 followers (one follower's state is (4,)), got "
                         f"x^F_0 of shape {xf[0].shape}")
    ul, uf, times, iters, status, fallback = [], [], [], [], [], []
    planner.reset()
    last, age = None, 0  # last successful plan and how many of its steps were applied

    def home(x: np.ndarray) -> bool:  # every follower within reach_radius of the destination
        return bool((np.hypot(*np.moveaxis(x[..., :2] - target, -1, 0)) <= reach_radius).all())

    reason = "reached" if home(xf[0]) else None
    hit = ""
    bar = tqdm(total=max_steps, desc="guide", disable=not progress, leave=False)
    while reason is None:
        plan = planner.plan(xl[-1], observe(xf[-1]))
        times.append(plan.solve_time)
        iters.append(plan.iterations)
        fallback.append(plan.fallback)
        if plan.success:
            last, age, u_l = plan, 0, plan.ul[0]
            status.append(UNSAFE if plan.status == UNSAFE else "ok")
        elif last is not None and age + 1 < len(last.ul):
            age += 1
            u_l = last.ul[age]
            status.append("fail_shifted")
        else:
            last, u_l = None, np.zeros(2)
            status.append("fail_stop")
        xl_next = world.step(xl[-1], u_l)
        u_f, feasible = follower.respond(xf[-1], xl_next, xl[-1])
        xf_next = world.step(xf[-1], u_f)  # NaN when infeasible
        ul.append(u_l)
        uf.append(u_f)
        xl.append(xl_next)
        xf.append(xf_next)
        bar.update()
        if not np.all(feasible):
            reason = "follower_infeasible"
            if xf_next.ndim == 2:  # which followers of the group
                hit = ", ".join(f"{name}: no valid control" for name, ok in zip(
                    follower_names(xf_next), np.atleast_1d(feasible), strict=True) if not ok)
        elif (broken := step_hit(world, xl[-2], xl_next, xf[-2], xf_next)) is not None:
            reason, hit = broken
        elif home(xf_next):
            reason = "reached"
        elif len(ul) >= max_steps:
            reason = "max_steps"
    bar.close()
    k = len(ul)
    return GuidanceRun(np.stack(xl), np.stack(xf), np.reshape(ul, (k, 2)),
                       np.reshape(uf, (k, *xf[0].shape[:-1], 2)), np.asarray(times, dtype=float),
                       np.asarray(iters, dtype=int), np.asarray(status, dtype=str),
                       np.asarray(fallback, dtype=bool), reason, hit)


def step_hit(world: World, xl: np.ndarray, xl_next: np.ndarray, xf: np.ndarray,
             xf_next: np.ndarray) -> tuple[str, str] | None:
    """(reason, hit) if the step from the states xl, xf to xl_next, xf_next breaks the world's
    safety, leader first, then the followers in index order, sampled states before the
    segments, then the separation of every pair of robots; else None. xl, xl_next (4,); xf,
    xf_next (4,) for one follower, (k, 4) for a group."""
    robots = [("leader", xl[:2], xl_next[:2]), *zip(
        follower_names(xf), np.reshape(xf[..., :2], (-1, 2)),
        np.reshape(xf_next[..., :2], (-1, 2)), strict=True)]
    for robot, p0, p1 in robots:
        if not world.in_box(p1):
            return f"collision_{kind(robot)}", f"{robot}: the box"
        clear = world.clearance(p1)
        if (clear < 0).any():
            return (f"collision_{kind(robot)}",
                    f"{robot}: obstacle {int(np.argmin(clear))} (margin)")
        body = world.swept_clearance(p0, p1)
        if (body < 0).any():
            return (f"collision_{kind(robot)}",
                    f"{robot}: obstacle {int(np.argmin(body))} between samples")
    for i, (a, a0, a1) in enumerate(robots):
        for b, b0, b1 in robots[i + 1:]:
            gap = float(min_distance_moving(a0, a1, b0, b1))
            if gap < world.separation:
                return "separation", f"{a} and {b} {gap:.3g} m apart"
    return None


def follower_names(xf: np.ndarray) -> list[str]:
    """"follower" for one follower's state (4,), "follower 0" .. "follower k-1" for a group's
    (k, 4)."""
    return ["follower"] if xf.ndim == 1 else [f"follower {i}" for i in range(len(xf))]


def kind(robot: str) -> str:
    """The robot's role in a reason: "leader" or "follower" ("follower 2" is a follower)."""
    return robot.split()[0]


def summarize(run: GuidanceRun, world: World, leader: LeaderSpec) -> dict:
    """The numbers of a run: outcome, distances, clearances, control cost, planning times.

    Distances and clearances in workspace units (clearance: exact, margin included, minimum
    over obstacles and samples; swept clearance: to the bodies, margin 0, minimum over the
    steps' segments; +inf without obstacles, written as null in JSON; separation: the least
    distance of two robots at any instant); control cost sum_k u_k^T R u_k with the
    leader's R; times in ms. A group's run gives the group's numbers (the largest final
    distance, the least clearances and separation over all followers and pairs of robots)
    and, under ``followers``, each follower's (his separation: to any other robot).
    """
    ms = 1e3 * run.solve_time
    has = len(ms) > 0
    if run.group:
        each = [follower_numbers(run.xl, run.xf[:, i], world) for i in range(run.xf.shape[1])]
        group = {"final_distance": max(f["final_distance"] for f in each),
                 "min_clearance_follower": min(f["min_clearance"] for f in each),
                 "min_swept_clearance_follower": min(f["min_swept_clearance"] for f in each),
                 "min_separation": min(f["min_separation"] for f in each)}
        for i, f in enumerate(each):  # his separation from the other followers
            for j in range(i + 1, len(each)):
                gap = pair_separation(run.xf[:, i], run.xf[:, j])
                f["min_separation"] = min(f["min_separation"], gap)
                each[j]["min_separation"] = min(each[j]["min_separation"], gap)
                group["min_separation"] = min(group["min_separation"], gap)
    else:
        only = follower_numbers(run.xl, run.xf, world)
        group = {"final_distance": only["final_distance"],
                 "min_clearance_follower": only["min_clearance"],
                 "min_swept_clearance_follower": only["min_swept_clearance"],
                 "min_separation": only["min_separation"]}
    numbers = {
        "success": run.success,
        "reason": run.reason,
        "steps": run.steps,
        "final_distance": group["final_distance"],
        "min_clearance_leader": float(world.min_clearance(run.xl[:, :2]).min()),
        "min_clearance_follower": group["min_clearance_follower"],
        "min_swept_clearance_leader": float(world.min_swept_clearance(
            run.xl[:-1, :2], run.xl[1:, :2]).min(initial=np.inf)),
        "min_swept_clearance_follower": group["min_swept_clearance_follower"],
        "min_separation": group["min_separation"],
        "hit": run.hit,
        "control_cost": float(leader.control_cost(run.ul).sum()),
        "planning_ms_median": float(np.median(ms)) if has else 0.0,
        "planning_ms_p95": float(np.percentile(ms, 95)) if has else 0.0,
        "planning_ms_max": float(ms.max()) if has else 0.0,
        "failed_solves": int(np.isin(run.status, ("fail_shifted", "fail_stop")).sum()),
        "unsafe_steps": int(np.sum(run.status == UNSAFE)),
        "fallback_solves": int(np.sum(run.fallback)),
    }
    return numbers | ({"followers": each} if run.group else {})


def follower_numbers(xl: np.ndarray, xf: np.ndarray, world: World) -> dict:
    """One follower's numbers in a run (``summarize``): final distance, least clearance,
    least swept clearance and least separation from the leader; xl, xf (K+1, 4), his NaN
    states (after an infeasible step) left out."""
    finite = np.isfinite(xf).all(axis=1)
    steps = finite[1:] & finite[:-1]  # his steps with both ends known
    return {
        "final_distance": float(world.distance_to_target(xf[finite][-1][:2])),
        "min_clearance": float(world.min_clearance(xf[finite, :2]).min()),
        "min_swept_clearance": float(world.min_swept_clearance(
            xf[:-1][steps, :2], xf[1:][steps, :2]).min(initial=np.inf)),
        "min_separation": pair_separation(xl, xf),
    }


def pair_separation(a: np.ndarray, b: np.ndarray) -> float:
    """The least distance [m] of two robots' paths a, b (K+1, 4) at any instant, over the
    steps where both ends of both are known; their start distance included."""
    known = np.isfinite(a).all(axis=1) & np.isfinite(b).all(axis=1)
    steps = known[1:] & known[:-1]
    return float(min_distance_moving(a[:-1][steps, :2], a[1:][steps, :2], b[:-1][steps, :2],
                                     b[1:][steps, :2]).min(
        initial=np.hypot(*(a[0, :2] - b[0, :2]))))


# ---------------------------------------------------------------------------- failure kinds
FAILURES = ("", "collision", "separation", "standstill", "pinned", "near_miss", "wandering",
            "error")
WINDOW = 20  # steps: the end of a run that standstill and pinned look at
STANDSTILL_COST = 1e-3  # mean leader u^T R u per step over the window below which she stands
PINNED_CLEARANCE = 0.02  # follower clearance (margin included) at the end below which he is on it
PINNED_MOTION = 0.05  # farthest distance from his final position over the window (units)
NEAR_MISS_DISTANCE = 1.0  # smallest follower distance to the destination of a near miss
SUCCESS_RADII = (0.5, 1.0)  # the radii of the success_r<radius> columns


def classify_run(run: GuidanceRun, world: World, leader: LeaderSpec,
                 guided: bool = True) -> dict:
    """How a run ended, from its trajectory: ``failure`` (one of ``FAILURES``), ``min_distance``
    and ``success_r0.5`` / ``success_r1.0``.

    ``min_distance``: the smallest distance (workspace units) of the follower to the
    destination over the run's finite states x^F_0..x^F_K. ``success_r<r>``: the follower was
    within r of the destination at some state before any collision (a run ending in a
    collision counts x^F_0..x^F_{K-1} only, not the colliding state).

    ``failure``: the first rule that holds, in this order (deterministic; the window is the
    last w = min(WINDOW, K) steps):

    1. ``""`` the run ``reached`` the destination;
    2. ``collision``: it ended ``collision_leader`` or ``collision_follower`` (a sample or a
       step of a robot in an obstacle or out of the box);
    3. ``separation``: it ended ``separation`` (the robots closer than ``world.separation``);
    4. ``standstill``: the leader's mean control cost u^T R u (her R) over the window's w
       controls is below ``STANDSTILL_COST`` (she stopped, e.g. a planner stuck at
       ``fail_stop`` or in a local minimum); skipped when ``guided`` is False (a follower
       alone, whose leader stands still by design);
    5. ``pinned``: the follower's last finite position has clearance (margin included) below
       ``PINNED_CLEARANCE`` to an obstacle and his last w + 1 finite positions all lie within
       ``PINNED_MOTION`` of it (he is held on an obstacle's margin);
    6. ``near_miss``: ``min_distance`` <= ``NEAR_MISS_DISTANCE``;
    7. ``wandering``: anything else (``max_steps`` or ``follower_infeasible`` far from the
       destination while both still move).

    ``error`` (the run raised, no trajectory) is set by the caller
    (``stackguide.analysis.study_rows``). One follower's runs only (a group's run is judged
    by the group's own rules, ``classify_group_run``).
    """
    if run.group:
        raise ValueError("classify_run judges one follower's run, got a group's "
                         f"(x^F of shape {run.xf.shape})")
    finite = np.isfinite(run.xf).all(axis=1)
    d = np.where(finite, world.distance_to_target(np.nan_to_num(run.xf[:, :2])), np.inf)
    out = _closeness(d, run.reason)
    w = min(WINDOW, run.steps)
    pf = run.xf[finite, :2][-(w + 1):]
    if run.reason == "reached":
        failure = ""
    elif run.reason in COLLISIONS:
        failure = "separation" if run.reason == "separation" else "collision"
    elif guided and _stood(run, leader):
        failure = "standstill"
    elif (float(world.min_clearance(pf[-1])) < PINNED_CLEARANCE
          and float(np.linalg.norm(pf - pf[-1], axis=1).max()) < PINNED_MOTION):
        failure = "pinned"
    elif out["min_distance"] <= NEAR_MISS_DISTANCE:
        failure = "near_miss"
    else:
        failure = "wandering"
    return {"failure": failure, **out}


def _closeness(d: np.ndarray, reason: str) -> dict:
    """``min_distance`` and ``success_r<r>`` from the distance to the destination at each
    state (K+1,) (inf where unknown); a run that ended in a collision counts its states before
    the colliding one only."""
    before = d[:-1] if reason in COLLISIONS else d
    return {"min_distance": float(d.min())} | {
        f"success_r{r}": bool((before <= r).any()) for r in SUCCESS_RADII}


def _stood(run: GuidanceRun, leader: LeaderSpec) -> bool:
    """Her mean control cost u^T R u over the run's last min(WINDOW, K) steps is below
    ``STANDSTILL_COST`` (False for a run of no steps)."""
    w = min(WINDOW, run.steps)
    return w > 0 and float(leader.control_cost(run.ul[-w:]).mean()) < STANDSTILL_COST


GROUP_FAILURES = ("", "collision", "separation", "infeasible", "standstill", "straggler_lost",
                  "max_steps", "error")


def classify_group_run(run: GuidanceRun, world: World, leader: LeaderSpec) -> dict:
    """How a group's run ended (x^F (K+1, k, 4); one follower's (K+1, 4) is a group of one):
    ``failure`` (one of ``GROUP_FAILURES``),
    ``min_distance`` and ``success_r0.5`` / ``success_r1.0``, judged on the group as a whole.

    ``min_distance``: the smallest, over the run's states, of the largest distance of a
    follower to the destination (the group is home within it); a follower's unknown state
    (NaN, after an infeasible step) counts as infinitely far. ``success_r<r>``: every follower
    within r of the destination at the same state, before any collision.

    ``failure``: the first rule that holds, in this order (the window is the last
    w = min(WINDOW, K) steps):

    1. ``""`` the run ``reached`` the destination;
    2. ``collision``: a robot's sample or step entered an obstacle or left the box (``hit``
       names the robot and what);
    3. ``separation``: two robots came closer than ``world.separation``;
    4. ``infeasible``: a follower had no valid control (``follower_infeasible``);
    5. ``standstill``: her mean control cost u^T R u over the window is below
       ``STANDSTILL_COST``;
    6. ``straggler_lost``: at the end part of the group is home and a straggler is not: the
       nearest follower within ``NEAR_MISS_DISTANCE`` of the destination, the farthest beyond;
    7. ``max_steps``: anything else (the whole group still out when the steps ran out).
    """
    xf = run.xf if run.group else run.xf[:, None]  # (K+1, k, 4)
    finite = np.isfinite(xf).all(axis=-1)
    d = np.where(finite, world.distance_to_target(np.nan_to_num(xf[..., :2])), np.inf)
    out = _closeness(d.max(axis=1), run.reason)
    if run.reason == "reached":
        failure = ""
    elif run.reason in COLLISIONS:
        failure = "separation" if run.reason == "separation" else "collision"
    elif run.reason == "follower_infeasible":
        failure = "infeasible"
    elif _stood(run, leader):
        failure = "standstill"
    elif d[-1].min() <= NEAR_MISS_DISTANCE < d[-1].max():
        failure = "straggler_lost"
    else:
        failure = "max_steps"
    return {"failure": failure, **out}
