"""The lead planner's time per step for a group of three against one follower, in one run.

    python benchmarks/bench_group_lead.py --models models --bounds runs/calibrate [--starts 10]

From each of ``--starts`` start sets of ``sample_group_starts`` (seed 0, k = 3) the planner is
closed twice, interleaved: on the group, and on its first follower alone (the same leader
start), each run at most 60 steps. One process, one BLAS and torch thread. Every ``plan()``
call is timed whole. Prints, per planner (model_based and Koopman under leader=lead), the
median ms per step for k = 1 and k = 3 and their ratio (the multi-follower target: at most
2.5).
"""

from __future__ import annotations

import argparse

import numpy as np
import torch
from threadpoolctl import threadpool_limits
from try_groups import config

from stackguide import models
from stackguide.analysis.sampling import sample_group_starts
from stackguide.control.guidance import TrueFollower, guide
from stackguide.control.planners import make_planner
from stackguide.sim.world import World, heading_state


def planners(name: str, models_dir: str, bounds_dir: str):
    """(one follower's planner, the group's planner, the config) of ``name``."""
    cfg = config(name, models_dir, bounds_dir)
    model = models.load(cfg.model.path) if cfg.planner.kind == "learned" else None
    margins = cfg.bounds.margins(cfg.planner, cfg.leader)
    one = make_planner(cfg.planner, cfg.world, cfg.leader, cfg.follower, model, margins)
    group = make_planner(cfg.planner, cfg.world, cfg.leader, cfg.follower, model, margins,
                         group=cfg.group)
    return one, group, cfg


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--models", default="models", help="the full study's, by default")
    parser.add_argument("--bounds", default="runs/calibrate")
    parser.add_argument("--starts", type=int, default=10)
    args = parser.parse_args()
    torch.set_num_threads(1)
    leaders, groups = sample_group_starts(World(), 3, args.starts, 0)
    print(f"{'planner':<12} {'k=1 ms':>8} {'k=3 ms':>8} {'ratio':>6}  (steps timed)")
    with threadpool_limits(1):
        for name in ("model_based", "koopman"):
            one, group, cfg = planners(name, args.models, args.bounds)
            times = {1: [], 3: []}
            for xl, xf in zip(leaders, groups, strict=True):
                for k, planner, start in ((1, one, heading_state(*xf[0])),
                                          (3, group, heading_state(*xf.T))):
                    run = guide(planner, cfg.world, heading_state(*xl), start,
                                TrueFollower(cfg.follower, cfg.world), max_steps=60)
                    times[k].extend(1e3 * run.solve_time)
            m1, m3 = np.median(times[1]), np.median(times[3])
            print(f"{name:<12} {m1:>8.2f} {m3:>8.2f} {m3 / m1:>6.2f}  "
                  f"({len(times[1])}, {len(times[3])})")


if __name__ == "__main__":
    main()
