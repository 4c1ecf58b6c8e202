"""Leader planners: the learned-model planner (eq. 10), the model-based baseline (eq. 5), our
lead planner (``control.lead``, with either follower model), its no-model baseline (one fixed
lead policy, ``lead.NoModelPlanner``), its MPPI peer on the same score (``control.mppi``,
imported on first use: it loads pytorch-mppi), the herding baseline for a group
(``control.herding``) and a fixed-control leader; all answer ``plan(xl, xf) -> Plan`` (see
``control.ocp``).

    planner = make_planner(cfg.planner, world, leader_spec, follower_cost, model)
    plan = planner.plan(xl, xf)      # xl, xf: (4,) states [px, py, cos th, sin th]
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Protocol

import numpy as np

from stackguide.control.group_lead import GroupLeadPlanner, make_group_lead_planner
from stackguide.control.herding import HerdingPlanner
from stackguide.control.lead import LeadPlanner, NoModelPlanner, make_lead_planner
from stackguide.control.learned import LearnedPlanner, condense
from stackguide.control.model_based import BarrierSpec, ModelBasedPlanner
from stackguide.control.ocp import Plan, rollout
from stackguide.control.problem import SOLVERS, GroupSpec, LeaderSpec, LeadSpec, SolverSpec
from stackguide.models.base import FollowerModel
from stackguide.sim.follower import FollowerCost
from stackguide.sim.world import World

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

    from stackguide.control.config import PlannerConfig
    from stackguide.control.mppi import MppiPlanner


class Planner(Protocol):
    """What the guidance loop needs from a planner."""

    horizon: int

    def plan(self, xl: np.ndarray, xf: np.ndarray) -> Plan: ...

    def reset(self) -> None: ...


class FixedControls:
    """A leader that applies one control forever, e.g. (0, 0) to stand still (runs of the
    follower alone) or a straight drive (scripted situations). Never fails, no solve time."""

    def __init__(self, world: World, control: ArrayLike = (0.0, 0.0), horizon: int = 1) -> None:
        self.world, self.horizon = world, horizon
        self.control = np.asarray(control, dtype=float)

    def plan(self, xl: np.ndarray, xf: np.ndarray) -> Plan:
        ul = np.tile(self.control, (self.horizon, 1))

        # she knows her path; she predicts nothing of the follower
        def predict() -> tuple[np.ndarray, np.ndarray]:
            xf_pred = np.full((self.horizon + 1, 4), np.nan)
            xf_pred[0] = xf
            return rollout(self.world, xl, ul), xf_pred

        return Plan(ul, True, "fixed", 0, 0.0, predict=predict)

    def reset(self) -> None:
        """Nothing to forget."""


def make_planner(cfg: PlannerConfig, world: World, leader: LeaderSpec, follower: FollowerCost,
                 model: FollowerModel | None, margins: np.ndarray | None = None,
                 group: GroupSpec | None = None,
                 ) -> (LearnedPlanner | ModelBasedPlanner | LeadPlanner | MppiPlanner
                       | NoModelPlanner):
    """The planner described by a validated ``PlannerConfig`` for the leader problem
    ``leader`` (the horizon NLP; our lead planner when ``leader.problem`` is "lead"; its MPPI
    peer, with the same model, margins, score and checks, when it is "mppi");
    ``follower`` is the cost the model-based leader believes the follower has, ``model`` the
    learned model (learned kind); a model loaded from a folder must be of ``cfg.learner`` and
    fit in the world (ModelFileError naming its model.json). The no-model baseline
    (``no_model``) and the herding baseline (``herding``) use neither ``follower`` nor
    ``model`` and need the lead problem (ConfigError naming planner.kind and leader.problem
    otherwise). ``margins`` (H,) [m] are a
    learned lead planner's error radii of the model's k-step predictions (its conformal
    bounds); without them its predictions are judged as they are. ``group``: the planner
    guides a group of k >= 2 followers (the lead problem's ``GroupLeadPlanner``, with these
    score terms; the no-model and herding baselines plan for a group as they are)."""
    if cfg.kind in ("no_model", "herding"):
        cfg.check_leader(leader)
        law = NoModelPlanner if cfg.kind == "no_model" else HerdingPlanner
        return law(world, leader.lead, cfg.policy)
    if cfg.kind == "learned" and model is None:
        raise ValueError("a learned planner needs a model")
    if cfg.kind == "learned" and model.header is not None:  # a model loaded from a folder
        model.header.check_fits(cfg.learner, world, f"planner {cfg.name}")
    if leader.uses_lead and group is not None:
        return make_group_lead_planner(world, leader.lead, group, follower,
                                       model if cfg.kind == "learned" else None, margins)
    if group is not None:
        raise ValueError("only the lead problem's planners guide a group (leader=lead)")
    if leader.uses_lead_score:
        lead = make_lead_planner(world, leader.lead, follower,
                                 model if cfg.kind == "learned" else None, margins)
        if leader.problem == "mppi":
            from stackguide.control.mppi import MppiPlanner  # torch and the library: on use

            return MppiPlanner(lead, leader.mppi)
        return lead
    if cfg.kind == "model_based":
        return ModelBasedPlanner(world, leader, cfg.solver, follower, cfg.barrier)
    return LearnedPlanner(model, world, leader, cfg.solver)


__all__ = ["SOLVERS", "BarrierSpec", "FixedControls", "GroupLeadPlanner", "GroupSpec",
           "HerdingPlanner", "LeadPlanner", "LeadSpec", "LeaderSpec", "LearnedPlanner",
           "ModelBasedPlanner", "NoModelPlanner", "Plan", "Planner", "SolverSpec", "condense",
           "make_planner"]
