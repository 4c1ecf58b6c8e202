"""Planning time per step of the lead planner (conf/leader/lead.yaml) beside the paper's
planners (conf/leader/paper.yaml), every planner, in one run on this machine.

    python benchmarks/bench_lead.py [--starts 20] [--models models] [--skip-paper]

For each planner (koopman, nn, dmd, edmdc with the trained models of seed 0 at N = 10000, and
model_based), closed loop on the true follower from the paper's starts A, B, C and from the
first ``--starts`` pairs of the random-start study's hard set: outcome counts and the wall time
of every ``plan()`` call (the lead planner has no separate solver; for the paper's planners the
solver time that the study reports, and the whole call). The ratio column is lead / paper on the
same starts. Targets (issue 9): Koopman, DMD, EDMDc median <= 3 ms and p95 <= 6 ms; NN median
<= 5 ms; model_based median <= 8 ms. The load average is printed before and after.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np
from omegaconf import OmegaConf

from stackguide import models
from stackguide.analysis.sampling import sample_start_pairs
from stackguide.base import frozen
from stackguide.control.guidance import TrueFollower, guide
from stackguide.control.planners import make_planner
from stackguide.control.problem import LeaderSpec
from stackguide.sim.follower import FollowerCost
from stackguide.sim.world import World, heading_state

sys.path.insert(0, str(Path(__file__).parent))
from bench_planners import ROOT, planner_config, start_states

PLANNERS = ("koopman", "dmd", "edmdc", "nn", "model_based")
TARGETS = {"koopman": (3, 6), "dmd": (3, 6), "edmdc": (3, 6), "nn": (5, None),
           "model_based": (8, None)}


def leader(name: str):
    """The LeaderSpec of conf/leader/<name>.yaml, its defaults list (parents) merged first."""

    def layers(name: str) -> list:
        node = OmegaConf.load(ROOT / "conf" / "leader" / f"{name}.yaml")
        parents = [d for d in node.pop("defaults", []) if d != "_self_"]
        return [layer for parent in parents for layer in layers(parent)] + [node]

    spec = frozen.compose(LeaderSpec, *layers(name))
    spec.check()
    return spec


def timed_runs(planner, world, starts) -> tuple[list[str], np.ndarray, np.ndarray]:
    """Closed loops from every (xl0, xf0): reasons, solve times and whole plan() times (s)."""
    calls, plan = [], planner.plan

    def timed(xl, xf):
        t = time.perf_counter()
        out = plan(xl, xf)
        calls.append(time.perf_counter() - t)
        return out

    planner.plan = timed
    reasons, solve = [], []
    for xl0, xf0 in starts:
        run = guide(planner, world, xl0, xf0, TrueFollower(FollowerCost(), world))
        reasons.append(run.reason)
        solve.append(run.solve_time)
    planner.plan = plan
    return reasons, np.concatenate(solve), np.asarray(calls)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--starts", type=int, default=20, help="random hard-set starts")
    parser.add_argument("--models", default=str(ROOT / "models"))
    parser.add_argument("--skip-paper", action="store_true",
                        help="time the lead planner only (no jit builds of the paper's)")
    args = parser.parse_args()
    world = World()
    pairs = sample_start_pairs(world, args.starts, 0)
    starts = [start_states(s) for s in "ABC"] + [
        (heading_state(*lp), heading_state(*fp)) for lp, fp in zip(*pairs, strict=True)]
    problems = {"lead": leader("lead")} | ({} if args.skip_paper else {"paper": leader("paper")})
    print(f"load average before: {os.getloadavg()}, cores: {os.cpu_count()}")
    print(f"\n{len(starts)} closed loops per planner (A, B, C + {args.starts} random)\n")
    print("| planner | problem | reached | plan() median ms | p95 | max | solver median ms | "
          "target (median, p95) | lead / paper median |")
    print("|---|---|---|---|---|---|---|---|---|")
    for name in PLANNERS:
        cfg = planner_config(name)
        model = (models.load(Path(args.models) / name / "n10000" / "s0")
                 if cfg.kind == "learned" else None)
        medians = {}
        for problem, spec in problems.items():
            planner = make_planner(cfg, world, spec, FollowerCost(), model)
            reasons, solve, calls = timed_runs(planner, world, starts)
            ms, solve_ms = 1e3 * calls, 1e3 * solve
            medians[problem] = np.median(ms)
            target = TARGETS[name] if problem == "lead" else ("-", "-")
            ratio = (f"{medians['lead'] / medians['paper']:.2f}"
                     if problem == "paper" else "")
            print(f"| {name} | {problem} | {reasons.count('reached')}/{len(reasons)} | "
                  f"{np.median(ms):.2f} | {np.percentile(ms, 95):.2f} | {ms.max():.1f} | "
                  f"{np.median(solve_ms):.2f} | {target[0]}, {target[1] or '-'} | {ratio} |",
                  flush=True)
    print(f"\nload average after: {os.getloadavg()}")


if __name__ == "__main__":
    main()
