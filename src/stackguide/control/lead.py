"""The lead planner (ours, not the paper's): receding-horizon search over closed-loop lead
policies, scored by the follower's progress along the shortest free path.

The paper's leader problem pulls the *leader* toward the destination and never asks for the
*follower's* progress; with a 5-step horizon she parks where no short plan moves him
(docs/results.md). Here, each step, the leader rolls out a small family of feedback policies for
``horizon`` steps against a follower model and applies the first control of the best one:

* **Policy** pi_{g, o}(x^L, x^F), a gap g (m) and a heading offset o (rad):
  - lead point q: the follower's position advanced a path length g down the geodesic distance
    field D (steps of 0.1 m along delta = -grad D / |grad D|, from the grid node nearest him);
  - heading target h = rot(o) delta(p^F), the descent direction at the *follower*;
  - aim = s d/|d| + (1 - s) h + bias s h, with d = q - p^L and s = clip(|d| / blend, 0, 1);
  - sliding: within ``slide_clearance`` of an obstacle or a wall of the box, an aim into it
    (aim . n < 0, n the unit clearance gradient at p^L) loses its inward part and gains
    ``slide_push`` n;
  - w = clip(wrap(angle(aim) - theta^L) / dt, +-w_max);
    v = clip(gain |d|, 0, v_max) max(cos err, 0)^2, err the angle between her heading and the
    aim, capped by the largest collision-free step along her heading (``World.max_free_step``,
    exact clearance), so she never collides.
* **Rollout** over all candidates at once, one array operation per step: the exact best response
  (``model_based``: the baseline that knows the follower) or a learned model's own step from its
  lift of x^F. With ``clamp`` each predicted learned step is cut at the first obstacle crossing
  (the leader knows the map; DMD and Koopman otherwise predict him through obstacles), and the
  cut rows are lifted again from the cut state.
* **Score** J = path_weight sum_{t=1..H} D(p^F_t) + terminal_weight D(p^F_H)
  + cut_weight sum_t c_t, c_t the length [m] cut off the predicted step t by the clamp (a
  follower predicted to press on an obstacle is pinned there, or cuts its corner: in the
  cluttered world's tuning sets, closed loops ended in a corner cut about half as often with
  it, docs/decisions.md); a candidate with an invalid leader state scores +inf.
* **Safety in continuous time.** Her speed is capped by her free run shortened by
  ``brake_buffer`` (she keeps that much of the margin in hand). A candidate is unsafe when, at
  some rollout step t, the predicted follower's step (the segment p^F_{t-1} -> p^F_t) comes
  within r_t of an obstacle's body, or within ``world.separation`` + r_t of her step (both
  moving linearly in time); r_t is the model's error radius at step t (``margins``, from its
  conformal bounds) for t <= ``margin_steps``, and 0 beyond (the prediction itself must keep
  clear). The exact follower has r = 0 at every step.
  - The first step is judged on what is known of it rather than on a ball
    (``first_step_slack``): he moves along his observed heading (Euler), his run within r_1 of
    the predicted run and at most v_max dt, and he keeps the margin at his samples. A ball of
    r_1 ~ 0.2 m around a follower who keeps only the 0.1 m margin would call every plan near
    an obstacle unsafe.
  - A cut (clamped) step he may yet take across the gap: where the ray crosses a body and a
    valid landing lies within his reach, he lands there once he wants more than half way to
    it (he takes the valid run nearest the one he wants); ``jump_slack``.
  - Unsafe candidates score +inf. When every candidate is unsafe, the family is rolled out
    again with her first step braked (speed 0; her policy's turn, or a full turn either way);
    if none of those is safe either, escapes: one control held for the whole horizon, at full
    or half speed and ``ESCAPE_TURNS`` turn rates from -w_max to w_max (she drives off: every
    policy of the family steers her back toward a lead point ahead of him, which a follower
    closing in on her from 0.2-0.5 m cannot allow). If still none is safe, the candidate with
    the safest first step (the one applied; then the safest rollout) is applied and the
    plan's status says ``unsafe`` (counted per run: ``unsafe_steps``).
* **The last plan** (``keep_previous``): the previous step's best controls, shifted by one step,
  compete as one more candidate (as in predictive sampling), and another candidate replaces it
  only when its score is lower by ``switch_margin`` (m), so the leader does not flip between
  two ways of turning or round an obstacle from one step to the next.
* **Refinement** (``refine_iterations`` > 0): a few cross-entropy iterations over (g, o), the
  policy parameters held for the whole horizon, sampled around the best candidates.

The field D is ``leader.DistanceField`` (Dijkstra, ``field_spacing``, nodes within
``field_clearance`` of an obstacle blocked), made continuous inside the obstacles (``filled``)
and looked up by bilinear interpolation together with its grid gradient.

**The no-model baseline** (``NoModelPlanner``, planner kind ``no_model``): ONE fixed policy
pi_{g, o} of this family (``PlannerConfig.policy``; the lead field and the policy knobs are
``leader.lead``'s), applied each step to the observed follower state with the same cap of v dt
by her largest collision-free step: no follower model, no rollout, no search, no kept plan. It
is the strongest lead law that needs no model of him (the fixed (g, o) chosen by
``benchmarks/tune_no_model.py``), not the search against a stand-still model.
"""

from __future__ import annotations

import functools
import time
from typing import NamedTuple

import numpy as np

from stackguide.base.lazy import lazy_module
from stackguide.control.ocp import Plan
from stackguide.control.problem import LeadPolicy, LeadSpec
from stackguide.models.base import FollowerModel
from stackguide.sim.follower import FollowerCost, best_response
from stackguide.sim.world import World, min_distance_moving, min_distance_moving_run

compiled = lazy_module("stackguide.sim.compiled")  # numba: imported at first use

_EPS = 1e-12
UNSAFE = "unsafe"  # the status of a plan applied although no candidate was safe
# offsets (m) of the central differences of the exact clearance: p, p +- h x, p +- h y
_PROBES = 1e-6 * np.array([[0.0, 0.0], [1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])
_MAX_REFINED_GAP = 5.0  # m: the longest gap the refinement may sample
_REFINE_MIN_STD = np.array([0.1, 0.1])  # m, rad: the refinement never samples a single point


class GridLookup:
    """Bilinear interpolation of K channels sampled on a square grid of spacing h from
    (origin, origin).

    ``table`` (G, G, K): value at position origin + (i h, j h). Each cell stores the four
    coefficients of its bilinear patch, so a look-up is one gather and three multiply-adds.
    Positions outside the grid are clamped to its edge.
    """

    def __init__(self, table: np.ndarray, spacing: float, origin: float) -> None:
        t = np.asarray(table, dtype=float)
        self.n, self.spacing, self.origin = t.shape[0], float(spacing), float(origin)
        a, bx, by = t[:-1, :-1], t[1:, :-1] - t[:-1, :-1], t[:-1, 1:] - t[:-1, :-1]
        bxy = t[1:, 1:] - t[1:, :-1] - t[:-1, 1:] + t[:-1, :-1]
        self.coef = np.stack([a, bx, by, bxy], axis=2).reshape((self.n - 1) ** 2, 4, t.shape[2])

    def __call__(self, p: np.ndarray) -> np.ndarray:
        """Channels at positions p (B, 2) -> (B, K) (``compiled.grid_lookup``)."""
        return compiled.grid_lookup(np.ascontiguousarray(p, dtype=float), self.coef, self.n,
                                    1.0 / self.spacing, self.origin)


class LeadField:
    """What the lead policies read off the map, precomputed once per world.

    * ``distance(p)``: the geodesic distance D to the destination (bilinear, m);
    * ``lead(p, k)``: from the grid node nearest to p, the point k walk steps (of ``walk_step``
      m, along the normalised descent direction, shortened to end at the destination) down the
      field, and the unit descent direction delta at that node: (B, 2) each. Nearest-node
      tables keep both sides of a ridge of D apart, where interpolation would average the two
      ways round an obstacle into a point inside it.
    """

    def __init__(self, world: World, spacing: float, clearance: float,
                 max_gap: float) -> None:
        from stackguide.sim.leader import DistanceField

        field = DistanceField.compute(world, spacing=spacing, clearance=clearance)
        dist, axis = field.filled(), field.nodes
        n = dist.shape[0]
        nodes = np.stack(np.meshgrid(axis, axis, indexing="ij"), axis=-1).reshape(-1, 2)
        self.n, self.spacing, self.origin = n, float(spacing), field.origin
        self._distance = GridLookup(_with_gradient(dist, spacing), spacing, field.origin)
        self.walk_step = max(self.spacing, max_gap / 100.0)
        self.max_steps = int(np.ceil(max_gap / self.walk_step - 1e-9))
        walk = np.empty((self.max_steps + 1, n * n, 2))
        walk[0] = q = nodes
        for k in range(1, self.max_steps + 1):
            v = self._distance(q)
            grad = v[:, 1:]
            norm = np.maximum(np.hypot(grad[:, 0], grad[:, 1]), _EPS)
            q = q - (np.minimum(self.walk_step, v[:, 0]) / norm)[:, None] * grad
            walk[k] = q
        grad = self._distance(nodes)[:, 1:]
        self._walk = walk
        self._delta = -grad / np.maximum(np.hypot(grad[:, 0], grad[:, 1]), _EPS)[:, None]

    def steps(self, gap: np.ndarray) -> np.ndarray:
        """Walk steps (int, >= 1) nearest to path lengths ``gap`` (m)."""
        return np.clip(np.rint(np.asarray(gap) / self.walk_step), 1, self.max_steps).astype(int)

    def distance(self, p: np.ndarray) -> np.ndarray:
        """D at positions p (B, 2) -> (B,)."""
        return self._distance(p)[:, 0]

    def lead(self, p: np.ndarray, k: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Lead points and descent directions, (B, 2) each, for positions p (B, 2) and walk
        steps k (B,)."""
        return compiled.nearest_node_lead(
            np.ascontiguousarray(p, dtype=float), np.ascontiguousarray(k, dtype=np.intp),
            self._walk, self._delta, self.n, 1.0 / self.spacing, self.origin)


def _with_gradient(v: np.ndarray, spacing: float) -> np.ndarray:
    """Channels [v, dv/dx, dv/dy] (G, G, 3) of grid values v (G, G) (central differences)."""
    gx, gy = np.gradient(v, spacing)
    return np.stack([v, gx, gy], axis=-1)


@functools.lru_cache(maxsize=8)
def lead_field(world: World, spacing: float, clearance: float, max_gap: float) -> LeadField:
    """The ``LeadField`` of a world, built once per process and settings (~0.3 s)."""
    return LeadField(world, spacing, clearance, max_gap)


class ExactRollout:
    """The follower's exact best response (the baseline that knows his cost); his predicted
    states are valid by construction, so nothing is clamped."""

    clamp = False

    def __init__(self, world: World, cost: FollowerCost) -> None:
        self.world, self.cost = world, cost

    def start(self, xf: np.ndarray, count: int) -> np.ndarray:
        """``count`` copies of his state xf (4,): (count, 4)."""
        return np.tile(np.asarray(xf, dtype=float), (count, 1))

    def step(self, state: np.ndarray, xl: np.ndarray, ul: np.ndarray,
             xl_next: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """His answers to the leaders' next states xl_next (B, 4): (state, x^F_{t+1} (B, 4))."""
        u, ok = best_response(state, xl_next, self.cost, self.world)
        u[~ok] = 0.0  # no valid control only from an invalid state: he stays
        nxt = self.world.step(state, u)
        return nxt, nxt


class LearnedRollout:
    """A learned model stepped in its own state z; ``clamp`` asks the planner to cut each
    predicted step at the first obstacle crossing (then ``replace`` lifts the cut rows again)."""

    def __init__(self, model: FollowerModel, clamp: bool) -> None:
        self.model, self.clamp = model, clamp

    def start(self, xf: np.ndarray, count: int) -> np.ndarray:
        """The lift of his state xf (4,), ``count`` times: z (count, nz)."""
        return np.tile(self.model.lift(np.asarray(xf, dtype=float)[None]), (count, 1))

    def step(self, state: np.ndarray, xl: np.ndarray, ul: np.ndarray,
             xl_next: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """z_{t+1} = step(z_t, x^L_t, u^L_t): (z (B, nz), x^F_{t+1} (B, 4), unit heading)."""
        z = self.model.step(state, xl, ul)
        x = self.model.observe(z).copy()
        x[:, 2:] /= np.maximum(np.hypot(x[:, 2], x[:, 3]), _EPS)[:, None]
        return z, x

    def replace(self, state: np.ndarray, rows: np.ndarray, x: np.ndarray) -> np.ndarray:
        """z with the rows ``rows`` (bool (B,)) lifted again from x[rows] (.., 4)."""
        z = state.copy()
        z[rows] = self.model.lift(x[rows])
        return z


class LeadPolicies:
    """The lead policies pi_{g, o} of the module docstring over one world's ``LeadField``
    (built for gaps up to ``max_gap`` m, at least those the planner may try): the family the
    lead planner searches and the no-model baseline applies one of."""

    def __init__(self, world: World, spec: LeadSpec, max_gap: float = 0.0) -> None:
        self.world, self.spec = world, spec
        self.field = lead_field(world, spec.field_spacing, spec.field_clearance,
                                max(max(spec.gaps), _MAX_REFINED_GAP, max_gap))

    def policy(self, xl: np.ndarray, xf: np.ndarray, steps: np.ndarray, cos_o: np.ndarray,
               sin_o: np.ndarray) -> np.ndarray:
        """Controls u^L (B, 2) of the policies (walk steps to the lead point, cos and sin of the
        heading offset; (B,) each) at states xl, xf (B, 4), before the cap of v dt by her
        largest collision-free step (``evaluate`` applies it)."""
        q, delta = self.field.lead(xf[:, :2], steps)
        hx = cos_o * delta[:, 0] - sin_o * delta[:, 1]
        hy = sin_o * delta[:, 0] + cos_o * delta[:, 1]
        return self.steer(xl, q, hx, hy)

    def steer(self, xl: np.ndarray, q: np.ndarray, hx: np.ndarray, hy: np.ndarray) -> np.ndarray:
        """Controls u^L (B, 2) at her states xl (B, 4) toward lead points q (B, 2) with heading
        targets (hx, hy) ((B,) each, unit): the aim, sliding, turn and speed of the module
        docstring, before the cap of v dt."""
        world, arrays = self.world, self.world.obstacle_arrays
        return compiled.steer(*(np.ascontiguousarray(v, dtype=float) for v in (xl, q, hx, hy)),
                              self._gains, _PROBES, float(world.lower), float(world.upper),
                              arrays.kind, arrays.centre, arrays.scale, arrays.big)

    @functools.cached_property
    def _gains(self) -> np.ndarray:
        """``compiled.steer``'s gains (8,): 1 / blend, heading_bias, slide_clearance,
        slide_push, 1 / dt, w_max, v_max, speed_gain."""
        spec, world = self.spec, self.world
        return np.array([1.0 / spec.blend, spec.heading_bias, spec.slide_clearance,
                         spec.slide_push, 1.0 / world.dt, world.w_max, world.v_max,
                         spec.speed_gain], dtype=float)

    def ray_landing(self, p: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Along the rays p + s d ((B, 2) each, d unit): his first free stretch (the run s
        up to the first invalid point or the box) and the first valid run past it (inf when
        none), (B,) each [m]."""
        _, box_hi, enter, leave = self.world.ray_free_intervals(p, d)
        crossed = (enter < leave) & (leave > 0.0)
        stretch = np.minimum(box_hi, np.where(crossed, np.maximum(enter, 0.0), np.inf)
                             .min(axis=-1, initial=np.inf))
        landing = np.where(crossed & (leave > stretch[:, None]), leave, np.inf).min(
            axis=-1, initial=np.inf)
        return stretch, landing

    def jump_slack(self, p: np.ndarray, d: np.ndarray, stretch: np.ndarray,
                   wanted: np.ndarray, landing: np.ndarray | None = None) -> np.ndarray:
        """The slack [m] (B,) of his step along p + s d ((B, 2) each, d unit) when his free
        stretch there is ``stretch`` and he may want a run up to ``wanted`` ((B,) each): where
        a valid landing lies across a gap within his reach v_max dt and the segment to it
        enters an obstacle's body, the half-way run to the landing (past which the nearest
        valid run is the landing) less ``wanted``; +inf where no such landing exists.
        ``landing`` (B,): the rays' first valid runs past their stretch when known
        (``ray_landing``), else found here."""
        world = self.world
        out = np.full(len(p), np.inf)
        rows = np.flatnonzero(wanted > stretch)
        if rows.size == 0:
            return out
        landing = (self.ray_landing(p[rows], d[rows])[1] if landing is None
                   else landing[rows])
        near = landing <= world.v_max * world.dt
        rows, landing = rows[near], landing[near]
        ends = p[rows] + landing[:, None] * d[rows]
        hurts = world.min_swept_clearance(p[rows], ends) < 0.0
        rows, landing = rows[hurts], landing[hurts]
        out[rows] = (stretch[rows] + landing) / 2.0 - wanted[rows]
        return out

    def first_step_slack(self, xl: np.ndarray, xl_next: np.ndarray, xf: np.ndarray,
                         pf_next: np.ndarray, radius: float) -> np.ndarray:
        """The safety slack [m] (B,) of the first step, judged on what is known of it, from
        her step xl -> xl_next, his observed state xf (4,), his predicted position pf_next
        (B, 2) (the model's own, unclamped: the one its bound is calibrated on) and the
        model's 1-step error radius [m].

        He moves first along his observed heading d (Euler), so his true step is p -> p + s d
        with s in [0, v_max dt] and p + s d valid (he keeps the margin at his samples); where
        the bound holds, the run he wants is within ``radius`` of the prediction's run
        (p^_1 - p) . d. He takes the valid run nearest the one he wants (his speed's cost is a
        quadratic along the ray): within his first free stretch of the ray, or across a gap
        once he wants more than half way to its far side (``jump_slack``). Slack: the least of
        the jump's and the robots' least distance over every run he may take, less
        ``world.separation``."""
        world = self.world
        p, d = xf[:2], xf[2:]
        run = (pf_next - p) @ d
        reach = world.v_max * world.dt
        lo, hi = np.clip(run - radius, 0.0, reach), np.clip(run + radius, 0.0, reach)
        stretch, landing = (float(v[0]) for v in self.ray_landing(p[None], d[None]))
        taken_hi = np.where(hi > (stretch + landing) / 2.0, np.maximum(hi, landing),
                            np.minimum(hi, stretch))
        slack = min_distance_moving_run(xl[:, :2], xl_next[:, :2], p, d,
                                        np.minimum(lo, stretch), taken_hi) - world.separation
        jump = self.jump_slack(np.broadcast_to(p, (len(hi), 2)), np.broadcast_to(d, (len(hi), 2)),
                               np.full(len(hi), stretch), hi, np.full(len(hi), landing))
        return np.minimum(slack, jump)


class Rollouts(NamedTuple):
    """C candidates rolled out for H steps (``LeadPlanner.evaluate``)."""

    score: np.ndarray  # (C,): +inf where unsafe or invalid
    slack: np.ndarray  # (C,) m: the worst step's safety slack, < 0 unsafe, -inf her state invalid
    first: np.ndarray  # (C,) m: the first step's slack
    ul: np.ndarray  # (C, H, 2): her controls
    xl: np.ndarray  # (C, H+1, 4): her states
    xf: np.ndarray  # (C, H+1, 4): his predicted states

    def extend(self, other: Rollouts) -> Rollouts:
        """These candidates, then ``other``'s."""
        return Rollouts(*(np.concatenate(pair) for pair in zip(self, other, strict=True)))

    def least_unsafe(self) -> int:
        """The candidate to apply when none is safe: the safest first step (the one applied),
        then the safest rollout."""
        return int(np.lexsort((self.slack, np.minimum(self.first, 0.0)))[-1])


class LeadPlanner(LeadPolicies):
    """Receding-horizon search over lead policies; ``plan(xl, xf) -> Plan`` like the others.

    ``rollout`` predicts the follower (``ExactRollout`` or ``LearnedRollout``). Times are the
    whole ``plan`` call (there is no separate solver).
    """

    label = "lead"

    def __init__(self, world: World, spec: LeadSpec,
                 rollout: ExactRollout | LearnedRollout,
                 margins: np.ndarray | None = None) -> None:
        super().__init__(world, spec)
        self.rollout = rollout
        self.margins = error_radii(spec, margins)
        self._scaled = metres_to_scaled(world)
        # a clamped prediction keeps the margin along its whole step (its free run is exact),
        # so its body clearance is checked only at the steps whose radius exceeds that margin
        self._check_body = (not rollout.clamp) | (
            self.margins * self._scaled.max(initial=0.0) > world.margin)
        self.family = policy_grid(spec)  # (C, 2) = [gap m, offset rad]
        self.rng = np.random.default_rng(spec.seed)
        self._previous: tuple[np.ndarray, np.ndarray] | None = None  # last best (params, ul)
        self._escapes = escape_controls(world)

    @property
    def horizon(self) -> int:
        return self.spec.horizon

    def reset(self) -> None:
        """Forget the last plan and restart the refinement's random stream (before a run)."""
        self.rng = np.random.default_rng(self.spec.seed)
        self._previous = None

    def plan(self, xl: np.ndarray, xf: np.ndarray) -> Plan:
        """Best policy's controls (H, 2) from the leader's xl (4,) and the follower's xf (4,)."""
        start = time.perf_counter()
        xl, xf = np.asarray(xl, dtype=float), np.asarray(xf, dtype=float)
        spec = self.spec
        params, fixed = self.family, None
        if spec.keep_previous and self._previous is not None:
            # the last plan shifted by one step, its policy for the new last step
            prev_params, prev_ul = self._previous
            params = np.concatenate([params, prev_params[None]])
            fixed = np.full((len(params), spec.horizon, 2), np.nan)
            fixed[-1, :-1] = prev_ul[1:]
        result = self.evaluate(xl, xf, params, fixed)
        for _ in range(spec.refine_iterations):
            elite = params[np.argsort(result.score)[:spec.refine_elite]]
            spread = elite.std(axis=0) + _REFINE_MIN_STD
            samples = elite.mean(axis=0) + spread * self.rng.standard_normal(
                (spec.refine_samples, 2))
            samples[:, 0] = np.clip(samples[:, 0], self.field.walk_step, _MAX_REFINED_GAP)
            trial = self.evaluate(xl, xf, samples)
            params = np.concatenate([params, samples])
            result = result.extend(trial)
        score = result.score.copy()
        if fixed is not None:  # the last plan is kept unless another is better by the margin
            score[len(self.family)] -= spec.switch_margin
        if not np.isfinite(score).any():  # no safe plan: the family with her first step braked
            turns = (np.nan, self.world.w_max, -self.world.w_max)  # its own turn, or a full one
            braked = np.full((len(turns), len(self.family), spec.horizon, 2), np.nan)
            braked[:, :, 0, 0] = 0.0
            braked[:, :, 0, 1] = np.asarray(turns)[:, None]
            family = np.tile(self.family, (len(turns), 1))
            trial = self.evaluate(xl, xf, family, braked.reshape(len(family), spec.horizon, 2))
            params = np.concatenate([params, family])
            result = result.extend(trial)
            score = np.concatenate([score, trial.score])
        if not np.isfinite(score).any():  # still none: escapes, one control held throughout
            escape = self._escapes
            trial = self.evaluate_controls(
                xl, xf, np.broadcast_to(escape[:, None], (len(escape), spec.horizon, 2)))
            params = np.concatenate([params, np.broadcast_to(self.family[0], (len(escape), 2))])
            result = result.extend(trial)
            score = np.concatenate([score, trial.score])
        slack, ul, xls, xfs = result.slack, result.ul, result.xl, result.xf
        safe = np.isfinite(score).any()
        k = int(np.argmin(score)) if safe else result.least_unsafe()
        ok = safe or bool(np.isfinite(slack[k]))
        self._previous = (params[k], ul[k]) if safe else None
        seconds = time.perf_counter() - start
        xl_pred, xf_pred = xls[k], xfs[k]
        status = "ok" if safe else UNSAFE if ok else "no_valid_candidate"
        return Plan(ul[k], ok, status, len(params), seconds, predict=lambda: (xl_pred, xf_pred))

    def evaluate(self, xl: np.ndarray, xf: np.ndarray, params: np.ndarray,
                 fixed: np.ndarray | None = None) -> Rollouts:
        """Roll out candidates params (C, 2) = [gap m, offset rad] for H steps from the states
        xl, xf (4,); where ``fixed`` (C, H, 2) is not NaN, its controls replace the policy's
        (the speed still capped by her free run)."""
        spec, world, field, model = self.spec, self.world, self.field, self.rollout
        c, h = len(params), spec.horizon
        xls, xfs, uls = np.empty((c, h + 1, 4)), np.empty((c, h + 1, 4)), np.empty((c, h, 2))
        xls[:, 0], xfs[:, 0] = xl, xf
        state = model.start(xf, c)
        steps = field.steps(params[:, 0])
        cos_o, sin_o = np.cos(params[:, 1]), np.sin(params[:, 1])
        reach = world.v_max * world.dt
        probe = reach + spec.brake_buffer  # her free run is looked up this far
        free = world.max_free_step(xls[:, 0, :2], xls[:, 0, 2:], probe)
        path, slack, first_slack = np.zeros(c), np.full(c, np.inf), np.full(c, np.inf)
        pressed = np.zeros(c)  # m: the clamp's cuts, summed over the rollout
        held = (np.zeros(h, dtype=bool) if fixed is None
                else ~np.isnan(fixed).any(axis=(0, 2)))  # steps every candidate's controls fix
        for t in range(h):
            if held[t]:
                u = fixed[:, t].copy()
            else:
                u = self.policy(xls[:, t], xfs[:, t], steps, cos_o, sin_o)
                if fixed is not None:
                    u = np.where(np.isnan(fixed[:, t]), u, fixed[:, t])
            u[:, 0] = np.minimum(u[:, 0], braked(free, spec.brake_buffer, reach)
                                 * (1.0 / world.dt))
            uls[:, t] = u
            xls[:, t + 1] = nxt = world.step(xls[:, t], u)
            state, x = model.step(state, xls[:, t], u, nxt)
            first = x[:, :2].copy() if t == 0 else None  # the bounded prediction: unclamped
            if model.clamp:  # one exact ray query for his cut and her next free run
                prev = xfs[:, t, :2]
                move = x[:, :2] - prev
                length = np.hypot(move[:, 0], move[:, 1])
                direction = move / np.maximum(length, _EPS)[:, None]
                run = world.max_free_step(np.concatenate([prev, nxt[:, :2]]),
                                          np.concatenate([direction, nxt[:, 2:]]),
                                          max(float(length.max()), probe))
                cut = run[:c] < length
                if cut.any():
                    pressed[cut] += length[cut] - run[:c][cut]
                    x[cut, :2] = prev[cut] + run[:c][cut, None] * direction[cut]
                    state = model.replace(state, cut, x)
                    # a cut step he may yet take across the gap, into a body on the way
                    wanted = length[cut] + self.margins[t]
                    slack[cut] = np.minimum(slack[cut], self.jump_slack(
                        prev[cut], direction[cut], run[:c][cut], wanted))
                free = np.minimum(run[c:], probe)
            else:
                free = world.max_free_step(nxt[:, :2], nxt[:, 2:], probe)
            xfs[:, t + 1] = x
            if t == 0 and self.margins[0] > 0:
                step = self.first_step_slack(xls[:, 0], nxt, xf, first, self.margins[0])
            else:
                step = self.step_slack(xls[:, t], nxt, xfs[:, t], x, self.margins[t],
                                       self._check_body[t])
            if t == 0:
                first_slack = step
            slack = np.minimum(slack, step)
            d = field.distance(x[:, :2])
            path += d
        score = spec.path_weight * path + spec.terminal_weight * d + spec.cut_weight * pressed
        valid = world.is_valid(xls[:, 1:, :2].reshape(-1, 2)).reshape(c, h).all(axis=1)
        slack = np.where(valid, slack, -np.inf)
        return Rollouts(np.where(slack >= 0.0, score, np.inf), slack, first_slack, uls, xls, xfs)

    def evaluate_controls(self, xl: np.ndarray, xf: np.ndarray, ul: np.ndarray) -> Rollouts:
        """Roll out her control sequences ul (C, H, 2) as they are, no policy (her speed still
        capped by her free run), from the states xl, xf (4,): the same prediction, score and
        safety checks as the family's."""
        return self.evaluate(xl, xf, np.broadcast_to(self.family[0], (len(ul), 2)), ul)

    def step_slack(self, xl: np.ndarray, xl_next: np.ndarray, xf: np.ndarray,
                   xf_next: np.ndarray, radius: float, body: bool = True) -> np.ndarray:
        """The safety slack [m] (B,) of one step of her (xl -> xl_next) and of his prediction
        (xf -> xf_next), (B, 4) each, with his error radius ``radius`` [m]: the least of his
        segment's body clearance less the radius (in each obstacle's scaled units; skipped
        when ``body`` is False, for a step known to keep it) and the robots' least distance
        less ``world.separation`` and the radius; < 0 is unsafe."""
        world = self.world
        apart = min_distance_moving(xl[:, :2], xl_next[:, :2], xf[:, :2], xf_next[:, :2])
        slack = apart - world.separation - radius
        if body:
            clear = world.swept_clearance(xf[:, :2], xf_next[:, :2]) - radius * self._scaled
            slack = np.minimum(slack, clear.min(axis=-1, initial=np.inf))
        return slack


class NoModelPlanner(LeadPolicies):
    """The no-model baseline: one fixed lead policy pi_{g, o} (``law``), no follower model.

    Each step she applies that policy's control to (x^L, observed x^F), v capped by her largest
    collision-free step as ``LeadPlanner.evaluate`` caps it: no rollout, no search, no kept
    plan. ``plan(xl, xf) -> Plan`` like the others, one control long (``horizon`` 1); it never
    fails where the policy's control is finite. Times are the whole ``plan`` call.
    """

    label = "no_model"
    horizon = 1

    def __init__(self, world: World, spec: LeadSpec, law: LeadPolicy) -> None:
        super().__init__(world, spec, law.gap)
        self.law = law
        self._steps = self.field.steps(np.array([law.gap], dtype=float))
        offset = np.array([law.offset], dtype=float)
        self._cos, self._sin = np.cos(offset), np.sin(offset)

    def reset(self) -> None:
        """Nothing to forget: the law has no state."""

    def control(self, xl: np.ndarray, xf: np.ndarray) -> np.ndarray:
        """The law's capped controls u^L (B, 2) at states xl, xf (B, 4)."""
        u = self.policy(xl, xf, np.broadcast_to(self._steps, len(xl)),
                        np.broadcast_to(self._cos, len(xl)), np.broadcast_to(self._sin, len(xl)))
        return self.capped(xl, u)

    def capped(self, xl: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Controls u (B, 2) at her states xl (B, 4) with v dt capped by her largest
        collision-free step less the braking buffer (in place, returned)."""
        world = self.world
        reach, buffer = world.v_max * world.dt, self.spec.brake_buffer
        free = world.max_free_step(xl[:, :2], xl[:, 2:], reach + buffer)
        u[:, 0] = np.minimum(u[:, 0], braked(free, buffer, reach) * (1.0 / world.dt))
        return u

    def lead_control(self, xl: np.ndarray, xf: np.ndarray) -> np.ndarray:
        """Her control (1, 2) from xl (4,) and the observed follower xf (4,): the law's; for a
        group xf (k, 4), the law applied to its straggler, the follower farthest from the
        destination along the field D."""
        if xf.ndim == 2:
            xf = xf[int(np.argmax(self.field.distance(xf[:, :2])))]
        return self.control(xl[None], xf[None])

    def plan(self, xl: np.ndarray, xf: np.ndarray) -> Plan:
        """Her control (1, 2) from the leader's xl (4,) and the observed follower's xf (4,), or
        a group's (k, 4) (``lead_control``); she predicts her own next state only (his
        prediction is NaN: no model)."""
        start = time.perf_counter()
        xl, xf = np.asarray(xl, dtype=float), np.asarray(xf, dtype=float)
        ul = self.lead_control(xl, xf)
        ok = bool(np.isfinite(ul).all())
        seconds = time.perf_counter() - start
        world = self.world

        def predict() -> tuple[np.ndarray, np.ndarray]:
            xf_pred = np.full((2, *xf.shape), np.nan)
            xf_pred[0] = xf
            return np.stack([xl, world.step(xl, ul[0])]), xf_pred

        return Plan(ul, ok, "ok" if ok else "no_valid_control", 1, seconds, predict=predict)


ESCAPE_TURNS = 9  # turn rates of the escapes, evenly from -w_max to w_max


def escape_controls(world: World) -> np.ndarray:
    """The escapes' controls (2 ESCAPE_TURNS, 2) = [v m/s, w rad/s]: full and half speed, each
    at ESCAPE_TURNS turn rates from -w_max to w_max (``LeadPlanner.plan``'s last tier)."""
    turns = world.w_max * np.linspace(-1.0, 1.0, ESCAPE_TURNS)
    return np.array([(v, w) for v in (world.v_max, world.v_max / 2) for w in turns])


def error_radii(spec: LeadSpec, margins: np.ndarray | None) -> np.ndarray:
    """r_t [m] (H,) for the rollout's steps t = 1..H: the model's error radii ``margins`` up to
    ``spec.margin_steps``, then 0 (0 throughout without them)."""
    radius = np.zeros(spec.horizon)
    if margins is not None:
        given = np.asarray(margins, dtype=float)[:spec.margin_steps]
        radius[:len(given)] = given
    return radius


def metres_to_scaled(world: World) -> np.ndarray:
    """(M,): how much a displacement of 1 m can change each obstacle's scaled norm, at most
    1 / min(scale), times sqrt(2) for the l1 norm."""
    return np.array([(np.sqrt(2.0) if ob.norm == "l1" else 1.0) / min(ob.scale)
                     for ob in world.obstacles])


def policy_grid(spec: LeadSpec) -> np.ndarray:
    """The family's policies (P, 2) = [gap m, offset rad], gaps x offsets."""
    g, o = np.meshgrid(np.asarray(spec.gaps, float), np.asarray(spec.offsets, float),
                       indexing="ij")
    return np.column_stack([g.ravel(), o.ravel()])


def braked(free: np.ndarray, buffer: float, reach: float) -> np.ndarray:
    """Her longest step (B,) [m]: her free run ``free`` (looked up to ``reach`` + ``buffer``)
    less the braking buffer, at most ``reach`` (v_max dt) and at least 0; with no buffer, the
    free run itself."""
    return np.clip(free - buffer, 0.0, reach)


def make_lead_planner(world: World, spec: LeadSpec, follower: FollowerCost | None,
                      model: FollowerModel | None,
                      margins: np.ndarray | None = None) -> LeadPlanner:
    """The lead planner over a learned ``model`` with its error radii ``margins`` (H,) [m],
    or over the exact follower of cost ``follower`` when ``model`` is None (the model-based
    baseline, whose predictions are exact: margin 0)."""
    if model is None:
        if follower is None:
            raise ValueError("the exact lead planner needs the follower's cost")
        return LeadPlanner(world, spec, ExactRollout(world, follower))
    return LeadPlanner(world, spec, LearnedRollout(model, spec.clamp), margins)
