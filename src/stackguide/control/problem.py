"""The leader's problem as configured, defined once: the frozen specs that the planners take and
that Hydra merges ``conf/leader`` and ``conf/planner/*`` into (OmegaConf accepts frozen
dataclasses as structured configs; ``base.frozen``).

* :class:`LeaderSpec` (key ``leader``): ``problem: horizon`` is the paper's horizon NLP
  (``control.ocp``; T = 5, Q1 = diag(2,2), R = diag(2,1), Q2 switched at lambda = 1 between
  diag(1,1) near the follower and diag(0.1,0.1) away from him), with ``target_cost`` the paper's
  "euclidean" or our "geodesic"; ``problem: lead`` is our lead planner (``control.lead``), whose
  knobs are :class:`LeadSpec`, and which keeps only R, for the control cost of a run;
  ``problem: mppi`` is the peer beside it (``control.mppi``: pytorch-mppi's sampler, knobs
  :class:`MppiSpec`) on the lead planner's score, horizon and safety checks. ``name`` labels
  the runs (conf/leader/<name>.yaml).
* :class:`SolverSpec` (key ``planner.solver``): the NLP solver of a horizon planner.
* :class:`LeadPolicy` (key ``planner.policy``): the one lead policy (gap, heading offset) that
  the no-model baseline (planner kind ``no_model``) applies.

Each spec's ``check(key)`` raises ``ConfigError`` naming the full key, the value and what was
expected; the stage configs call it before any work.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from stackguide.base.errors import require
from stackguide.base.frozen import freeze
from stackguide.data.config import check_field, check_seed, check_world_length
from stackguide.sim.backend import NUMPY
from stackguide.sim.world import pair

if TYPE_CHECKING:
    from collections.abc import Sequence

    from stackguide.sim.world import World

SOLVERS = ("sqp_qpoases", "sqp_qpoases_gn", "sqp_osqp", "ipopt", "ipopt_warm", "fatrop")
TARGET_COSTS = ("euclidean", "geodesic")
LEADER_PROBLEMS = ("horizon", "lead", "mppi")


def number_in(key: str, value: float, lo: float, hi: float, what: str) -> None:
    """A ConfigError naming key unless value is a number in [lo, hi]."""
    ok = isinstance(value, int | float) and not isinstance(value, bool) and lo <= value <= hi
    require(ok, key, value, what)


MAX_WEIGHT = 1e3  # of a cost's weights: beyond it the NLP is ill-conditioned, not more exact
MIN_CONTROL_WEIGHT = 1e-6  # of R: the control cost keeps the horizon NLP strictly convex in u
MAX_STAND_IN_ORDER = 64  # of the p-norm stand-ins: z**order is finite up to |z| = 1e4
LEAD_FIELD_NODES_PER_SIDE = 500  # the lead field keeps ~100 walk steps per node: 500^2 nodes
MAX_SOLVER_ITERATIONS = 10000  # per solve, at every step of a run
MIN_SOLVER_TOL = 1e-12
MAX_MPPI_SAMPLES = 100_000  # per step: each is a rollout of the horizon


def diagonal(key: str, value: Sequence[float]) -> None:
    """A ConfigError naming key unless the 2-list ``value`` is a diagonal of numbers in
    [0, MAX_WEIGHT]."""
    out = pair(key, value, what="a list of 2 numbers (a diagonal)")
    require(min(out) >= 0, key, list(value), "numbers >= 0")
    require(max(out) <= MAX_WEIGHT, key, list(value), f"weights in [0, {MAX_WEIGHT:g}]")


def stand_in_order(key: str, value: int) -> None:
    """A ConfigError naming key unless ``value`` is an even order in 2..MAX_STAND_IN_ORDER."""
    require(value >= 2 and value % 2 == 0, key, value, "an even integer >= 2")
    require(value <= MAX_STAND_IN_ORDER, key, value,
            f"an even integer in 2..{MAX_STAND_IN_ORDER}")


# the lead planner's real-valued knobs: (name, lowest, highest)
_LEAD_RANGES = (("blend", 0.01, 10.0), ("heading_bias", 0.0, 10.0), ("speed_gain", 0.01, 100.0),
                ("slide_clearance", 0.0, 5.0), ("slide_push", 0.0, 10.0),
                ("path_weight", 0.0, 100.0), ("terminal_weight", 0.0, 100.0),
                ("cut_weight", 0.0, 100.0), ("switch_margin", 0.0, 100.0),
                ("field_spacing", 0.02, 0.5), ("field_clearance", 0.0, 1.0))


@dataclass(frozen=True)
class LeadSpec:
    """Knobs of the lead planner (``control.lead``, whose docstring defines each); lengths in
    m, angles in rad: the candidate family (gaps x heading offsets), rollout horizon, policy
    gains, score weights, the obstacle clamp of learned predictions, the distance field and
    the cross-entropy refinement."""

    gaps: tuple[float, ...] = (1.0, 1.5, 2.2, 3.0)
    offsets: tuple[float, ...] = (-0.8, -0.4, 0.0, 0.4, 0.8)
    horizon: int = 10
    blend: float = 0.5
    heading_bias: float = 0.5
    speed_gain: float = 1.5
    slide_clearance: float = 0.3
    slide_push: float = 0.1
    path_weight: float = 0.05
    terminal_weight: float = 1.0
    cut_weight: float = 10.0
    clamp: bool = True
    keep_previous: bool = True
    switch_margin: float = 0.5
    field_spacing: float = 0.1
    field_clearance: float = 0.2
    refine_iterations: int = 0
    refine_samples: int = 20
    refine_elite: int = 5
    seed: int = 0
    brake_buffer: float = 0.05  # m kept from the margin line: her free run, shortened by it
    margin_steps: int = 1  # rollout steps judged with the model's error radius (later: 0)

    def __post_init__(self) -> None:
        freeze(self)

    def check(self, key: str = "leader.lead", world: World | None = None) -> None:
        """Ranges; with the ``world``, its lengths and the distance field's grid too."""
        require(1 <= len(self.gaps) <= 50, f"{key}.gaps", list(self.gaps), "1 to 50 gaps")
        for g in self.gaps:
            number_in(f"{key}.gaps", g, 0.05, 10.0, "gaps in [0.05, 10] m")
        require(1 <= len(self.offsets) <= 50, f"{key}.offsets", list(self.offsets),
                "1 to 50 offsets")
        for o in self.offsets:
            number_in(f"{key}.offsets", o, -np.pi, np.pi, "offsets in [-pi, pi] rad")
        require(1 <= self.horizon <= 100, f"{key}.horizon", self.horizon, "an integer in 1..100")
        number_in(f"{key}.brake_buffer", self.brake_buffer, 0.0, 1.0, "a distance in [0, 1] m")
        require(0 <= self.margin_steps <= self.horizon, f"{key}.margin_steps",
                self.margin_steps, f"an integer in 0..{key}.horizon={self.horizon}")
        for name, lo, hi in _LEAD_RANGES:
            number_in(f"{key}.{name}", getattr(self, name), lo, hi, f"a number in [{lo}, {hi}]")
        require(self.path_weight + self.terminal_weight > 0, f"{key}.terminal_weight",
                self.terminal_weight, "a positive number when path_weight is 0")
        require(0 <= self.refine_iterations <= 20, f"{key}.refine_iterations",
                self.refine_iterations, "an integer in 0..20")
        require(1 <= self.refine_samples <= 10000, f"{key}.refine_samples", self.refine_samples,
                "an integer in 1..10000")
        family = len(self.gaps) * len(self.offsets)
        require(1 <= self.refine_elite <= family, f"{key}.refine_elite", self.refine_elite,
                f"an integer in 1..{family} (the family)")
        check_seed(f"{key}.seed", self.seed)
        if world is not None:
            for g in self.gaps:
                check_world_length(f"{key}.gaps", g, world, "gaps")
            for name in ("blend", "slide_clearance"):
                check_world_length(f"{key}.{name}", getattr(self, name), world)
            check_field(world, f"{key}.field_spacing", self.field_spacing,
                        f"{key}.field_clearance", self.field_clearance,
                        per_side=LEAD_FIELD_NODES_PER_SIDE)


@dataclass(frozen=True)
class MppiSpec:
    """Knobs of the MPPI peer (``control.mppi``): K sampled control sequences per step, the
    temperature lambda (in the lead score's units, m), the standard deviations of the speed
    (m/s) and turn (rad/s) noise, and the seed of its noise (reset every run)."""

    samples: int = 256
    temperature: float = 0.001
    noise_v: float = 1.5
    noise_w: float = 1.5
    seed: int = 0

    def check(self, key: str = "leader.mppi") -> None:
        require(1 <= self.samples <= MAX_MPPI_SAMPLES, f"{key}.samples", self.samples,
                f"an integer in 1..{MAX_MPPI_SAMPLES}")
        number_in(f"{key}.temperature", self.temperature, 1e-4, 1e3, "a number in [1e-4, 1e3]")
        number_in(f"{key}.noise_v", self.noise_v, 1e-3, 10.0, "a speed in [1e-3, 10] m/s")
        number_in(f"{key}.noise_w", self.noise_w, 1e-3, 10.0, "a turn rate in [1e-3, 10] rad/s")
        check_seed(f"{key}.seed", self.seed)


@dataclass(frozen=True)
class LeadPolicy:
    """One policy pi_{g, o} of the lead planner's family (``control.lead``): the gap g (m) she
    leads ahead of him along his shortest path and the heading offset o (rad); the no-model
    baseline applies it every step, with the rest of the policy's knobs from ``LeadSpec``."""

    gap: float = 1.5
    offset: float = 0.0

    def check(self, key: str = "planner.policy", world: World | None = None) -> None:
        """Ranges (those of ``LeadSpec``'s gaps and offsets); with the ``world``, the gap at
        most its box's diagonal."""
        number_in(f"{key}.gap", self.gap, 0.05, 10.0, "a gap in [0.05, 10] m")
        number_in(f"{key}.offset", self.offset, -np.pi, np.pi, "an offset in [-pi, pi] rad")
        if world is not None:
            check_world_length(f"{key}.gap", self.gap, world, "a gap")


@dataclass(frozen=True)
class GroupSpec:
    """The group terms of the lead planner's score for k >= 2 followers
    (``control.group_lead``): the weight of the farthest follower's terminal distance beside
    the mean's, and of the group's spread (m) at each rollout step."""

    max_weight: float = 1.0
    cohesion_weight: float = 0.2

    def __post_init__(self) -> None:
        freeze(self)

    def check(self, key: str = "group") -> None:
        number_in(f"{key}.max_weight", self.max_weight, 0.0, 100.0, "a number in [0, 100]")
        number_in(f"{key}.cohesion_weight", self.cohesion_weight, 0.0, 100.0,
                  "a number in [0, 100]")


@dataclass(frozen=True)
class LeaderSpec:
    """The leader's problem: its label, which problem, the horizon NLP's weights (diagonals),
    horizon and scenario switch (see ``control.ocp``), the lead planner's knobs (used when
    ``problem`` is "lead" or "mppi") and the MPPI peer's (when it is "mppi")."""

    name: str = "paper"
    problem: str = "horizon"  # one of LEADER_PROBLEMS
    horizon: int = 5
    q_follower: tuple[float, float] = (2.0, 2.0)
    r: tuple[float, float] = (2.0, 1.0)
    q_target_near: tuple[float, float] = (1.0, 1.0)
    q_target_far: tuple[float, float] = (0.1, 0.1)
    switch_distance: float = 1.0
    stand_in_order: int = 16
    safety_margin: float = 1e-3
    target_cost: str = "euclidean"  # one of TARGET_COSTS
    field_spacing: float = 0.1  # grid of the geodesic distance field (m)
    lead: LeadSpec = field(default_factory=LeadSpec)
    mppi: MppiSpec = field(default_factory=MppiSpec)

    def __post_init__(self) -> None:
        freeze(self)

    @property
    def uses_lead(self) -> bool:
        """True when our lead planner replaces the horizon NLP."""
        return self.problem == "lead"

    @property
    def uses_lead_score(self) -> bool:
        """True when the lead planner's score, horizon, field and safety checks plan her
        steps (``leader.lead``): the lead planner, and the MPPI peer that samples against
        them."""
        return self.problem in ("lead", "mppi")

    def check(self, key: str = "leader", world: World | None = None) -> None:
        """Ranges; with the ``world``, its lengths and the distance field's grid too."""
        require(bool(self.name) and self.name.replace("_", "").replace("-", "").isalnum(),
                f"{key}.name", self.name, "a label of letters, digits, '_' or '-'")
        require(self.problem in LEADER_PROBLEMS, f"{key}.problem", self.problem,
                f"one of {', '.join(LEADER_PROBLEMS)}")
        if self.uses_lead_score:
            self.lead.check(f"{key}.lead", world)
        if self.problem == "mppi":
            self.mppi.check(f"{key}.mppi")
        require(1 <= self.horizon <= 50, f"{key}.horizon", self.horizon, "an integer in 1..50")
        for name in ("q_follower", "r", "q_target_near", "q_target_far"):
            diagonal(f"{key}.{name}", getattr(self, name))
        require(min(self.r) > 0, f"{key}.r", list(self.r), "positive numbers")
        require(min(self.r) >= MIN_CONTROL_WEIGHT, f"{key}.r", list(self.r),
                f"weights in [{MIN_CONTROL_WEIGHT:g}, {MAX_WEIGHT:g}]")
        require(self.switch_distance >= 0, f"{key}.switch_distance", self.switch_distance,
                "a distance >= 0")
        if world is not None:
            check_world_length(f"{key}.switch_distance", self.switch_distance, world,
                               "a distance")
        stand_in_order(f"{key}.stand_in_order", self.stand_in_order)
        require(0 <= self.safety_margin < 0.5, f"{key}.safety_margin", self.safety_margin,
                "a number in [0, 0.5)")
        require(self.target_cost in TARGET_COSTS, f"{key}.target_cost", self.target_cost,
                f"one of {', '.join(TARGET_COSTS)}")
        require(0.01 <= self.field_spacing <= 0.5, f"{key}.field_spacing", self.field_spacing,
                "a grid spacing in [0.01, 0.5] m")
        if world is not None and self.target_cost == "geodesic" and not self.uses_lead:
            check_field(world, f"{key}.field_spacing", self.field_spacing)

    def q_target(self, xl: np.ndarray, xf: np.ndarray) -> np.ndarray:
        """Q2 diagonal (2,) for the current leader and follower states (4,) each."""
        near = np.hypot(*(xl[:2] - xf[:2])) <= self.switch_distance
        return np.asarray(self.q_target_near if near else self.q_target_far, dtype=float)

    def control_cost(self, ul: np.ndarray) -> np.ndarray:
        """u^T R u of leader controls (..., 2) -> (...), as the horizon NLP has it: the squared
        norm of ``control_residual``."""
        rv, rw = self.control_residual(NUMPY.split(np.asarray(ul, dtype=float)))
        return rv * rv + rw * rw

    def control_residual(self, u: list) -> list:
        """sqrt(R) u on the components [v, w] of a control (numpy arrays or casadi scalars):
        u^T R u = ||sqrt(R) u||^2, the objective's control block (``LeaderHorizon.residuals``)."""
        return [math.sqrt(self.r[0]) * u[0], math.sqrt(self.r[1]) * u[1]]


@dataclass(frozen=True)
class SolverSpec:
    """Which NLP solver (one of ``SOLVERS``), compiled with casadi's jit or not, its limits,
    and the solver (or "") that retries from the same warm start when it fails (never jitted:
    it runs rarely, and its build would double the start-up time). conf/planner/ sets each."""

    name: str = "sqp_qpoases"
    jit: bool = False
    max_iter: int = 100
    tol: float = 1e-6
    fallback: str = ""

    def check(self, key: str = "planner.solver") -> None:
        require(self.name in SOLVERS, f"{key}.name", self.name, f"one of {', '.join(SOLVERS)}")
        require(self.fallback in ("", *SOLVERS), f"{key}.fallback", self.fallback,
                f"'' (none) or one of {', '.join(SOLVERS)}")
        require(self.max_iter >= 1, f"{key}.max_iter", self.max_iter, "an integer >= 1")
        require(self.max_iter <= MAX_SOLVER_ITERATIONS, f"{key}.max_iter", self.max_iter,
                f"an integer in 1..{MAX_SOLVER_ITERATIONS} (iterations per solve)")
        require(0 < self.tol < 1, f"{key}.tol", self.tol, "a tolerance in (0, 1)")
        require(self.tol >= MIN_SOLVER_TOL, f"{key}.tol", self.tol,
                f"a tolerance in [{MIN_SOLVER_TOL:g}, 1)")
