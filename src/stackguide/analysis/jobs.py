"""A study as a list of jobs, each one closed-loop run: which planner and model seed, from which
start pair, under which condition (``make_jobs``).

Studies can be compared: every planner runs from the same start pairs (``starts.kind``: the
``hard`` set or the ``paper_like`` one, ``stackguide.analysis.sampling``) and, per
(condition, start), faces the same follower: his perturbed weights and the seed of the
observation noise are drawn from a generator of (seed, condition name, start) alone
(:func:`condition_rng`), so adding or removing a planner changes no other planner's draws.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

import numpy as np

from stackguide.analysis.sampling import perturbed_cost, without_leader
from stackguide.analysis.study_config import NO_LEADER, StudyConfig
from stackguide.sim.follower import FollowerCost
from stackguide.sim.world import heading_state


@dataclass(frozen=True)
class Job:
    """One closed-loop run: planner (a key of the study's planners, or NO_LEADER), the model
    seed of a learned planner, the start pair ([x, y, theta] each; for a group of k =
    ``followers`` >= 2, k followers' [x, y, theta]), the condition and the follower cost and
    observation noise it implies, the seed of that noise, the run's step limit, and whether
    it is judged as a group's run (a study of groups, whatever its k)."""

    planner: str
    model_seed: int | None
    start: int
    leader0: tuple[float, float, float]
    follower0: tuple[float, float, float] | tuple[tuple[float, float, float], ...]
    condition: str
    cost: FollowerCost
    noise: float
    noise_seed: int
    max_steps: int
    followers: int = 1
    group: bool = False  # judged by a group's rules (a study of groups, k >= 1)


def follower_states(job: Job) -> np.ndarray:
    """The run's follower start as a state (4,), or its group's (k, 4) [x, y, cos, sin]."""
    xf = np.asarray(job.follower0, dtype=float)
    return heading_state(*xf.T) if job.followers > 1 else heading_state(*xf)


def condition_rng(seed: int, condition: str, start: int) -> np.random.Generator:
    """The generator of one (condition, start)'s draws (perturbed weights, then noise seed):
    seeded by the study's seed, a stable hash of the condition's name (sha256, not Python's
    salted ``hash``) and the start's index, so it does not depend on the planners, the order
    of the conditions or the other starts."""
    tag = int.from_bytes(hashlib.sha256(condition.encode()).digest()[:8], "little")
    return np.random.default_rng([seed, 5, tag, start])


def make_jobs(cfg: StudyConfig) -> list[Job]:
    """Every run of the study, in a fixed order (so results do not depend on the workers).

    Paired: every job of one (condition, start), whatever its planner or model seed, has the
    same start pair, follower cost and noise seed (``condition_rng``); the conditions of one
    group size share its start sets.
    """
    world = cfg.world
    nominal = cfg.follower
    sets = {k: cfg.starts.sample(world, followers=k)
            for k in dict.fromkeys(c.followers for c in cfg.conditions)}
    jobs = []
    for c in cfg.conditions:
        leaders, followers = sets[c.followers]
        max_steps = cfg.guidance.steps_for(c.followers)
        base = without_leader(nominal) if c.alone else nominal
        draws = []
        for i in range(cfg.starts.count):
            rng = condition_rng(cfg.seed, c.name, i)
            cost = perturbed_cost(base, rng, *c.weight_range) if c.weight_range else base
            draws.append((cost, int(rng.integers(2**31))))
        runs = [(NO_LEADER, None, i) for i in range(cfg.starts.count)] if c.alone else []
        for name, planner in ([] if c.alone else cfg.planners.items()):
            learned = planner.kind == "learned"
            runs += [(name, cfg.models.seed if learned else None, i)
                     for i in range(cfg.starts.count)]
            if learned and c.name == cfg.conditions[0].name:
                runs += [(name, s, i) for s in cfg.spread.seeds for i in range(cfg.spread.starts)]
        for name, seed, i in runs:
            cost, noise_seed = draws[i]
            start = (tuple(map(tuple, followers[i])) if c.followers > 1
                     else tuple(followers[i]))
            jobs.append(Job(name, seed, i, tuple(leaders[i]), start, c.name, cost,
                            float(c.noise), noise_seed, max_steps, c.followers,
                            cfg.starts.kind == "group"))
    return jobs
