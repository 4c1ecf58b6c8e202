"""What the continuous-time safety check costs the lead planner per step, in one run.

    python benchmarks/bench_lead_safety.py [--states 200] [--repeats 3]

For the exact follower (model_based) and a DMD model fit by the project's learner on small
data, ``plan()`` is timed on the same random valid states (leader 0.3-2 m from the follower)
with the safety check (the planner as shipped: swept body clearance and separation of every
candidate's every rollout step, the first step judged along his heading with a 0.2 m error
radius, the corner jumps of cut steps, the braking buffer) and without it (the same planner
with ``step_slack``, ``first_step_slack`` and ``jump_slack`` returning +inf and no buffer:
the arithmetic the check adds, and nothing else). The two are interleaved state by state, so
load hits both alike. Prints the median and p95 per call and the ratio with / without.
Target: the median ratio <= 1.5.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from planning_helpers import dmd_model

from stackguide.control.lead import make_lead_planner
from stackguide.control.problem import LeadSpec
from stackguide.sim.follower import FollowerCost
from stackguide.sim.world import World, heading_state


def states(world: World, count: int, seed: int) -> list[tuple[np.ndarray, np.ndarray]]:
    rng, out = np.random.default_rng(seed), []
    while len(out) < count:
        pf = rng.uniform(world.lower, world.upper, 2)
        a = rng.uniform(-np.pi, np.pi)
        pl = pf + rng.uniform(0.3, 2.0) * np.array([np.cos(a), np.sin(a)])
        if world.is_valid(pf) and world.is_valid(pl):
            th = rng.uniform(-np.pi, np.pi, 2)
            out.append((heading_state(*pl, th[0]), heading_state(*pf, th[1])))
    return out


def unchecked(planner):
    """The same planner without the safety check: every step's slack +inf (the first step's
    and a cut step's too), no buffer."""
    planner.step_slack = lambda xl, xl_next, xf, xf_next, radius, body: np.full(len(xl), np.inf)
    planner.first_step_slack = lambda xl, xl_next, xf, pf, radius: np.full(len(xl), np.inf)
    planner.jump_slack = lambda p, d, stretch, wanted: np.full(len(p), np.inf)
    planner.spec = dataclasses.replace(planner.spec, brake_buffer=0.0)
    return planner


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--states", type=int, default=200)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    world = World()
    model = dmd_model()
    makers = {"model_based": lambda: make_lead_planner(world, LeadSpec(), FollowerCost(), None),
              "dmd": lambda: make_lead_planner(world, LeadSpec(), None, model,
                                               np.full(10, 0.2))}
    print(f"load average before: {os.getloadavg()[0]:.2f}")
    print(f"{'planner':12s} {'with ms':>9s} {'p95':>7s} {'without ms':>11s} {'p95':>7s} "
          f"{'ratio':>6s}")
    for name, make in makers.items():
        checked, bare = make(), unchecked(make())
        times = {"with": [], "without": []}
        for xl, xf in states(world, args.states, seed=0):
            for _ in range(args.repeats):
                for label, planner in (("with", checked), ("without", bare)):
                    planner.reset()
                    start = time.perf_counter()
                    planner.plan(xl, xf)
                    times[label].append(1e3 * (time.perf_counter() - start))
        w, wo = np.asarray(times["with"]), np.asarray(times["without"])
        print(f"{name:12s} {np.median(w):9.2f} {np.percentile(w, 95):7.2f} "
              f"{np.median(wo):11.2f} {np.percentile(wo, 95):7.2f} "
              f"{np.median(w) / np.median(wo):6.2f}")
    print(f"load average after: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
