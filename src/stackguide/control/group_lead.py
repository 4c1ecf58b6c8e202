"""The lead planner for a group of k >= 2 followers (ours): the lead policies of
``control.lead`` searched over a family that collects and drives, every follower rolled out
with the planner's model, the group scored as a whole.

* **Family.** Each policy pi_{g, o} of ``LeadSpec``'s gaps x offsets, anchored on one of k + 1
  points that the rollout moves each step: follower i's predicted position (lead him home down
  the field: she comes to him, so this *collects* a straggler), or the centroid of the
  predicted positions (lead the group home from its middle: *driving*). C = |gaps| |offsets|
  (k + 1) candidates.
* **Rollout.** ``ExactGroupRollout`` (``model_based``): the group's exact constrained best
  responses, in index order (``sim.follower.group_response``). ``LearnedGroupRollout``: the
  single-follower model stepped for each follower, batched over followers and candidates
  (C k rows); it knows neither the other followers nor the separation they keep. His first
  predicted step is moved onto his observed heading, along which he moves first (Euler), and
  the model restarts from there. Each predicted step is then cut where it would end closer
  than ``world.separation`` to another robot's step, as the group's rule cuts the true responses
  (``keep_apart``; the planner knows the rule, the model does not). With
  ``clamp`` each predicted step is cut at the first obstacle crossing, and a cut step he may
  yet take across the gap is judged by ``LeadPolicies.jump_slack``, as in ``control.lead``.
* **Score.** J = path_weight sum_{t=1..H} mean_i D(p^F_{i,t}) + terminal_weight (mean_i
  D(p^F_{i,H}) + max_weight max_i D(p^F_{i,H})) + cohesion_weight sum_{t=1..H} spread_t, where
  spread_t is the largest distance of a follower from the group's centroid (m). The mean drives
  the group home, the max keeps its last follower in view, the spread keeps it together. Plus
  cut_weight sum_{i,t} c_{i,t}, the lengths [m] the clamp cuts off the followers' predicted
  steps, as ``control.lead`` prices them for one follower.
* **Safety in continuous time**, as ``control.lead`` judges one follower, for every follower:
  his predicted step keeps r_t from the obstacles' bodies and ``world.separation`` + r_t from
  her step (r_t the model's error radius for t <= ``margin_steps``, 0 beyond and for the exact
  follower). A learned model's first step is judged on what is known of it, each follower
  on his own ray as ``control.lead`` judges one (``first_step_slack``): he moves first along
  his observed heading, his run within r_1 of the model's own predicted run; the group's rule
  only shortens a run, and a shortened run keeps ``world.separation`` by that rule. Two
  followers' predicted steps keep ``world.separation`` from each other (no radius: the true
  followers keep it at their samples by their own constraint, which a single-follower model
  does not know). Her speed is capped by her free run less
  ``brake_buffer``. When no candidate is safe, the family is rolled out again with her first
  step braked; if still none is safe, the candidate with the safest first step is applied and
  the plan's status is ``unsafe``.
* **The last plan** competes shifted by one step, replaced only by a candidate better by
  ``switch_margin``, as in ``control.lead``. There is no refinement.
"""

from __future__ import annotations

import time

import numpy as np

from stackguide.base.lazy import lazy_module
from stackguide.control.lead import (
    _EPS,
    UNSAFE,
    LeadPolicies,
    Rollouts,
    braked,
    error_radii,
    metres_to_scaled,
    policy_grid,
)
from stackguide.control.ocp import Plan
from stackguide.control.problem import GroupSpec, LeadSpec
from stackguide.models.base import FollowerModel
from stackguide.sim.follower import (
    BOUNDARY_BACKOFF,
    FAR_SLACK,
    FollowerCost,
    group_response,
)
from stackguide.sim.world import World

compiled = lazy_module("stackguide.sim.compiled")  # numba: imported at first use


class ExactGroupRollout:
    """The group's exact constrained best responses (the baseline that knows the followers);
    nothing is clamped."""

    clamp = False
    exact = True  # its predictions need no correction by the group's rules

    def __init__(self, world: World, cost: FollowerCost) -> None:
        self.world, self.cost = world, cost

    def start(self, xf: np.ndarray, count: int) -> np.ndarray:
        """``count`` copies of the group's states xf (k, 4): (count, k, 4)."""
        return np.tile(np.asarray(xf, dtype=float), (count, 1, 1))

    def step(self, state: np.ndarray, xl: np.ndarray, ul: np.ndarray,
             xl_next: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Their answers to the leaders' steps xl -> xl_next ((C, 4) each; ``ul`` unused):
        (state, x^F (C, k, 4))."""
        u, ok = group_response(state, xl, xl_next, self.cost, self.world)
        u[~ok] = 0.0  # no valid control: he stays
        nxt = self.world.step(state, u)
        return nxt, nxt


class LearnedGroupRollout:
    """A single-follower model stepped for each follower of the group, in its own state z,
    batched over candidates and followers: z (C, k, nz)."""

    exact = False

    def __init__(self, model: FollowerModel, clamp: bool) -> None:
        self.model, self.clamp = model, clamp

    def start(self, xf: np.ndarray, count: int) -> np.ndarray:
        """The lifts of the followers' states xf (k, 4), ``count`` times: (count, k, nz)."""
        z = self.model.lift(np.asarray(xf, dtype=float))
        return np.tile(z, (count, 1, 1))

    def step(self, state: np.ndarray, xl: np.ndarray, ul: np.ndarray, xl_next: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray]:
        """Each follower's z_{t+1} = step(z_t, x^L_t, u^L_t): (z, x^F (C, k, 4), unit
        heading), from her states xl (C, 4) and controls ul (C, 2) (``xl_next`` unused)."""
        c, k, nz = state.shape
        z = self.model.step(state.reshape(c * k, nz), np.repeat(xl, k, axis=0),
                            np.repeat(ul, k, axis=0))
        x = self.model.observe(z).copy()
        x[:, 2:] /= np.maximum(np.hypot(x[:, 2], x[:, 3]), _EPS)[:, None]
        return z.reshape(c, k, -1), x.reshape(c, k, 4)

    def replace(self, state: np.ndarray, rows: np.ndarray, x: np.ndarray) -> np.ndarray:
        """z with the followers ``rows`` (bool (C, k)) lifted again from x[rows] (.., 4)."""
        z = state.copy()
        z[rows] = self.model.lift(x[rows])
        return z


class GroupLeadPlanner(LeadPolicies):
    """Receding-horizon search over anchored lead policies for a group (module docstring);
    ``plan(xl, xf) -> Plan`` with xf (k, 4). Times are the whole ``plan`` call."""

    label = "lead"

    def __init__(self, world: World, spec: LeadSpec, group: GroupSpec,
                 rollout: ExactGroupRollout | LearnedGroupRollout,
                 margins: np.ndarray | None = None) -> None:
        super().__init__(world, spec)
        self.group, self.rollout = group, rollout
        self.margins = error_radii(spec, margins)
        self._scaled = metres_to_scaled(world)
        self.policies = policy_grid(spec)  # (P, 2) = [gap m, offset rad]
        self._previous = None

    @property
    def horizon(self) -> int:
        return self.spec.horizon

    def reset(self) -> None:
        """Forget the last plan (before a run)."""
        self._previous = None

    def family(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        """Every policy with every anchor: params (P (k + 1), 2) and anchors (P (k + 1),),
        anchor i < k follower i, k the centroid."""
        anchors = np.repeat(np.arange(k + 1), len(self.policies))
        return np.tile(self.policies, (k + 1, 1)), anchors

    def plan(self, xl: np.ndarray, xf: np.ndarray) -> Plan:
        """Best candidate's controls (H, 2) from the leader's xl (4,) and the group's xf (k, 4)."""
        start = time.perf_counter()
        xl, xf = np.asarray(xl, dtype=float), np.asarray(xf, dtype=float)
        spec, h = self.spec, self.spec.horizon
        params, anchors = self.family(len(xf))
        n_family, fixed = len(params), None
        if spec.keep_previous and self._previous is not None:
            prev_params, prev_anchor, prev_ul = self._previous
            params = np.concatenate([params, prev_params[None]])
            anchors = np.append(anchors, prev_anchor)
            fixed = np.full((len(params), h, 2), np.nan)
            fixed[-1, :-1] = prev_ul[1:]
        result = self.evaluate(xl, xf, params, anchors, fixed)
        score = result.score.copy()
        if fixed is not None:
            score[n_family] -= spec.switch_margin
        if not np.isfinite(score).any():  # no safe plan: the family with her first step braked
            turns = (np.nan, self.world.w_max, -self.world.w_max)
            fam, fam_anchors = params[:n_family], anchors[:n_family]
            braked_ul = np.full((len(turns), len(fam), h, 2), np.nan)
            braked_ul[:, :, 0, 0] = 0.0
            braked_ul[:, :, 0, 1] = np.asarray(turns)[:, None]
            fam, fam_anchors = np.tile(fam, (len(turns), 1)), np.tile(fam_anchors, len(turns))
            trial = self.evaluate(xl, xf, fam, fam_anchors, braked_ul.reshape(len(fam), h, 2))
            params, anchors = np.concatenate([params, fam]), np.append(anchors, fam_anchors)
            result = result.extend(trial)
            score = np.concatenate([score, trial.score])
        safe = np.isfinite(score).any()
        best = (int(np.argmin(score)) if safe
                else int(np.lexsort((result.slack, np.minimum(result.first, 0.0)))[-1]))
        ok = safe or bool(np.isfinite(result.slack[best]))
        self._previous = (params[best], anchors[best], result.ul[best]) if safe else None
        seconds = time.perf_counter() - start
        xl_pred, xf_pred = result.xl[best], result.xf[best]
        status = "ok" if safe else UNSAFE if ok else "no_valid_candidate"
        return Plan(result.ul[best], ok, status, len(params), seconds,
                    predict=lambda: (xl_pred, xf_pred))

    def evaluate(self, xl: np.ndarray, xf: np.ndarray, params: np.ndarray, anchors: np.ndarray,
                 fixed: np.ndarray | None = None) -> Rollouts:
        """Roll out candidates params (C, 2), anchored on ``anchors`` (C,) (follower index, or
        k for the centroid), for H steps from xl (4,) and the group's xf (k, 4); where
        ``fixed`` (C, H, 2) is not NaN its controls replace the policy's. Rollouts.xf is
        (C, H+1, k, 4)."""
        spec, world, field, model, group = (self.spec, self.world, self.field, self.rollout,
                                            self.group)
        c, h, k = len(params), spec.horizon, len(xf)
        xls, uls = np.empty((c, h + 1, 4)), np.empty((c, h, 2))
        xfs = np.empty((c, h + 1, k, 4))
        xls[:, 0], xfs[:, 0] = xl, xf
        state = model.start(xf, c)
        steps = field.steps(params[:, 0])
        cos_o, sin_o = np.cos(params[:, 1]), np.sin(params[:, 1])
        on_centroid = anchors == k
        pick = np.minimum(anchors, k - 1)
        reach = world.v_max * world.dt
        probe = reach + spec.brake_buffer
        free = world.max_free_step(xls[:, 0, :2], xls[:, 0, 2:], probe)
        score, slack = np.zeros(c), np.full(c, np.inf)
        first_slack = np.full(c, np.inf)
        pressed = np.zeros(c * k)  # m: the clamp's cuts of each follower, summed over the rollout
        for t in range(h):
            now = xfs[:, t]
            anchor = now[np.arange(c), pick].copy()  # (C, 4); only its position is read
            anchor[on_centroid, :2] = now[on_centroid, :, :2].mean(axis=1)
            u = self.policy(xls[:, t], anchor, steps, cos_o, sin_o)
            if fixed is not None:
                u = np.where(np.isnan(fixed[:, t]), u, fixed[:, t])
            u[:, 0] = np.minimum(u[:, 0], braked(free, spec.brake_buffer, reach)
                                 * (1.0 / world.dt))
            uls[:, t] = u
            xls[:, t + 1] = nxt = world.step(xls[:, t], u)
            state, x = model.step(state, xls[:, t], u, nxt)
            ray_check = not model.exact and t == 0 and self.margins[0] > 0
            first = x[..., :2].copy() if ray_check else None  # the bounded prediction
            if not model.exact and t == 0:  # his first step runs along his observed heading
                run0 = np.clip(((x[..., :2] - xf[:, :2]) * xf[:, 2:]).sum(-1), 0.0, reach)
                x[..., :2] = xf[:, :2] + run0[..., None] * xf[:, 2:]  # (Euler): on it
                state = model.replace(state, np.ones((c, k), dtype=bool), x)
            if model.clamp:  # each follower's step cut at his first obstacle crossing
                prev = now[..., :2].reshape(-1, 2)
                move = x[..., :2].reshape(-1, 2) - prev
                length = np.hypot(move[:, 0], move[:, 1])
                direction = move / np.maximum(length, _EPS)[:, None]
                run = world.max_free_step(prev, direction, max(float(length.max()), _EPS))
                cut = run < length
                if cut.any():
                    pressed[cut] += length[cut] - run[cut]
                    flat = x.reshape(-1, 4)  # a view: the cut is made in x
                    flat[cut, :2] = prev[cut] + run[cut, None] * direction[cut]
                    state = model.replace(state, cut.reshape(c, k), x)
                    # a cut step he may yet take across the gap, into a body on the way
                    jump = np.full(c * k, np.inf)
                    jump[cut] = self.jump_slack(prev[cut], direction[cut], run[cut],
                                                length[cut] + self.margins[t])
                    slack = np.minimum(slack, jump.reshape(c, k).min(axis=1))
            if not model.exact:
                state = self.keep_apart(state, xls[:, t], nxt, now, x)
            free = world.max_free_step(nxt[:, :2], nxt[:, 2:], probe)
            xfs[:, t + 1] = x
            if ray_check:  # each follower's first step judged on his ray, as one follower's
                step = self.step_slack(xls[:, t], nxt, now, x, 0.0, body=False)
                for i in range(k):
                    step = np.minimum(step, self.first_step_slack(
                        xls[:, 0], nxt, xf[i], first[:, i], self.margins[0]))
            else:
                step = self.step_slack(xls[:, t], nxt, now, x, self.margins[t])
            if t == 0:
                first_slack = step
            slack = np.minimum(slack, step)
            d = field.distance(x[..., :2].reshape(-1, 2)).reshape(c, k)
            centre = x[..., :2].mean(axis=1, keepdims=True)
            spread = np.hypot(*np.moveaxis(x[..., :2] - centre, -1, 0)).max(axis=1)
            score += spec.path_weight * d.mean(axis=1) + group.cohesion_weight * spread
        score += spec.terminal_weight * (d.mean(axis=1) + group.max_weight * d.max(axis=1))
        score += spec.cut_weight * pressed.reshape(c, k).sum(axis=1)
        valid = world.is_valid(xls[:, 1:, :2].reshape(-1, 2)).reshape(c, h).all(axis=1)
        slack = np.where(valid, slack, -np.inf)
        return Rollouts(np.where(slack >= 0.0, score, np.inf), slack, first_slack, uls, xls, xfs)

    def keep_apart(self, state: np.ndarray, xl: np.ndarray, xl_next: np.ndarray,
                   xf: np.ndarray, xf_next: np.ndarray) -> np.ndarray:
        """The group's rule on a learned prediction: in index order, each follower's predicted
        step xf -> xf_next ((C, k, 4), cut in place) is cut where it would come closer than
        ``world.separation`` to her step (xl -> xl_next, (C, 4) each), to the others' cut steps
        below him or to those above him standing (``compiled.keep_apart``); the cut followers are
        lifted again. Returns the model state."""
        cut = compiled.keep_apart(*(np.ascontiguousarray(v, dtype=float)
                                    for v in (xl, xl_next, xf)), xf_next,
                                  float(self.world.separation), FAR_SLACK, BOUNDARY_BACKOFF)
        return self.rollout.replace(state, cut, xf_next) if cut.any() else state

    def step_slack(self, xl: np.ndarray, xl_next: np.ndarray, xf: np.ndarray,
                   xf_next: np.ndarray, radius: float, body: bool = True
                   ) -> np.ndarray:
        """The safety slack [m] (C,) of one step of her (xl -> xl_next, (C, 4)) and of the
        group's prediction (xf -> xf_next, (C, k, 4)), error radius ``radius`` [m]: the least,
        over the followers, of his body clearance less the radius (scaled units) and his least
        distance from her less ``world.separation`` and the radius, and over the pairs of
        followers of their least distance less ``world.separation``; < 0 is unsafe."""
        world, arrays = self.world, self.world.obstacle_arrays
        return compiled.group_step_slack(
            *(np.ascontiguousarray(v, dtype=float) for v in (xl, xl_next, xf, xf_next)),
            float(world.separation), float(radius), self._scaled, bool(body), arrays.kind,
            arrays.centre, arrays.scale, arrays.radius)


def make_group_lead_planner(world: World, spec: LeadSpec, group: GroupSpec,
                            follower: FollowerCost | None, model: FollowerModel | None,
                            margins: np.ndarray | None = None) -> GroupLeadPlanner:
    """The group's lead planner over a learned ``model`` (each follower's, with its error
    radii ``margins`` (H,) [m]) or over the exact followers of cost ``follower`` when
    ``model`` is None (the model-based baseline, margin 0)."""
    if model is None:
        if follower is None:
            raise ValueError("the exact group lead planner needs the followers' cost")
        return GroupLeadPlanner(world, spec, group, ExactGroupRollout(world, follower))
    return GroupLeadPlanner(world, spec, group, LearnedGroupRollout(model, spec.clamp), margins)
