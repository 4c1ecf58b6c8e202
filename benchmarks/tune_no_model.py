"""Choose the no-model baseline's law (conf/planner/no_model.yaml): every candidate of the lead
planner's family (conf/leader/lead.yaml: gaps x offsets, 20) applied as ONE fixed lead policy,
closed on the true follower, from TUNING starts only; the law with the most successes wins
(ties: fewer median steps of its successes, then the smaller gap, then the smaller |offset|).

    python benchmarks/tune_no_model.py [--starts 30] [--hard-seeds 0,1,3]
        [--paper-like-seeds 0] [--workers 2]

Tuning starts: the study's hard set (analysis/sampling.py, ``starts.kind: hard``) drawn with
each of ``--hard-seeds`` and the paper-like set with each of ``--paper-like-seeds``, ``--starts``
pairs each, the study's other start settings (conf/study_base.yaml) unchanged. Each run is the
real closed loop (``control.guidance.guide`` with the true follower, the study's max_steps and
reach radius), the planner ``NoModelPlanner`` (no rollouts: a few ms a run). Prints the table
it chose from, one row per law: successes per start set, in all, the median steps of the
successes, the failures by reason; then the chosen law.
"""

from __future__ import annotations

import argparse
import datetime
import os
import sys
import time
from pathlib import Path

import numpy as np
from omegaconf import OmegaConf

from stackguide.analysis.study_config import StartsConfig
from stackguide.base import frozen
from stackguide.control.config import PlannerConfig
from stackguide.control.guidance import TrueFollower, guide
from stackguide.control.planners import make_planner
from stackguide.control.problem import LeaderSpec, LeadPolicy
from stackguide.sim.follower import FollowerCost
from stackguide.sim.world import World, heading_state

ROOT = Path(__file__).resolve().parents[1]


def conf_layers(group: str, name: str) -> list:
    """conf/<group>/<name>.yaml with the configs of its defaults list (parents) merged first."""
    node = OmegaConf.load(ROOT / "conf" / group / f"{name}.yaml")
    parents = [d for d in node.pop("defaults", []) if d != "_self_"]
    return [layer for parent in parents for layer in conf_layers(group, parent)] + [node]


def study_settings() -> tuple[World, FollowerCost, LeaderSpec, dict, dict]:
    """The lead studies' world, true follower, leader problem, start settings and guidance
    (conf/world/paper.yaml, conf/follower/paper.yaml, conf/leader/lead.yaml,
    conf/study_base.yaml)."""
    world = frozen.compose(World, *conf_layers("world", "paper"))
    follower = frozen.compose(FollowerCost, *conf_layers("follower", "paper"))
    leader = frozen.compose(LeaderSpec, *conf_layers("leader", "lead"))
    world.check()
    follower.check()
    leader.check(world=world)
    base = OmegaConf.to_container(OmegaConf.load(ROOT / "conf" / "study_base.yaml"))
    return world, follower, leader, base["starts"], base["guidance"]


def run_law(law: tuple[float, float], sets: list[tuple[str, StartsConfig]], world: World,
            follower: FollowerCost, leader: LeaderSpec, guidance: dict) -> dict:
    """Every tuning start's closed loop with the fixed law (gap, offset): per set the successes,
    the steps of every success and the reason of every failure."""
    cfg = PlannerConfig("no_model", "no_model", "", policy=LeadPolicy(*law))
    cfg.validate(leader=leader, world=world)
    planner = make_planner(cfg, world, leader, follower, None)
    out: dict = {"law": law, "sets": {}, "steps": [], "reasons": {}}
    for label, starts in sets:
        leaders, followers = starts.sample(world)
        wins = 0
        for l0, f0 in zip(leaders, followers, strict=True):
            run = guide(planner, world, heading_state(*l0), heading_state(*f0),
                        TrueFollower(follower, world), max_steps=guidance["max_steps"],
                        reach_radius=guidance["reach_radius"])
            if run.success:
                wins += 1
                out["steps"].append(run.steps)
            else:
                out["reasons"][run.reason] = out["reasons"].get(run.reason, 0) + 1
        out["sets"][label] = wins
    return out


def rank_key(row: dict) -> tuple:
    """Most successes, then fewer median steps, then the smaller gap and |offset|."""
    steps = float(np.median(row["steps"])) if row["steps"] else np.inf
    gap, offset = row["law"]
    return (-sum(row["sets"].values()), steps, gap, abs(offset), offset)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--starts", type=int, default=30, help="start pairs per tuning set")
    ap.add_argument("--hard-seeds", default="0,1,3")
    ap.add_argument("--paper-like-seeds", default="0")
    ap.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1))
    args = ap.parse_args()
    world, follower, leader, base_starts, guidance = study_settings()
    sets = []
    for kind, seeds in (("hard", args.hard_seeds), ("paper_like", args.paper_like_seeds)):
        for seed in (int(s) for s in seeds.split(",") if s.strip()):
            starts = StartsConfig(**(base_starts | {"kind": kind, "count": args.starts,
                                                    "seed": seed}))
            starts.validate(world)
            sets.append((f"{kind} s{seed}", starts))
    laws = [(float(g), float(o)) for g in leader.lead.gaps for o in leader.lead.offsets]
    print(f"# {datetime.datetime.now().isoformat(timespec='seconds')}: python "
          f"benchmarks/tune_no_model.py {' '.join(sys.argv[1:])}".rstrip())
    print(f"# {len(laws)} laws (conf/leader/lead.yaml gaps x offsets) x {len(sets)} tuning sets "
          f"x {args.starts} starts, at most {guidance['max_steps']} steps, reach radius "
          f"{guidance['reach_radius']:g}; {args.workers} worker(s)")
    start = time.perf_counter()
    if args.workers > 1:
        from joblib import Parallel, delayed

        rows = Parallel(n_jobs=args.workers)(
            delayed(run_law)(law, sets, world, follower, leader, guidance) for law in laws)
    else:
        rows = [run_law(law, sets, world, follower, leader, guidance) for law in laws]
    seconds = time.perf_counter() - start
    rows.sort(key=rank_key)
    labels = [label for label, _ in sets]
    total = args.starts * len(sets)
    head = ["rank", "gap m", "offset rad", *labels, "reached", "median steps", "failures"]
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    for i, row in enumerate(rows, 1):
        steps = f"{np.median(row['steps']):g}" if row["steps"] else "-"
        fails = ", ".join(f"{k} {v}" for k, v in sorted(row["reasons"].items())) or "-"
        print(f"| {i} | {row['law'][0]:g} | {row['law'][1]:g} | "
              + " | ".join(str(row["sets"][label]) for label in labels)
              + f" | {sum(row['sets'].values())}/{total} | {steps} | {fails} |")
    best = rows[0]
    print(f"# chosen: gap {best['law'][0]:g} m, offset {best['law'][1]:g} rad: "
          f"{sum(best['sets'].values())}/{total} reached, median "
          f"{np.median(best['steps']) if best['steps'] else float('nan'):g} steps "
          f"({seconds:.0f} s)")


if __name__ == "__main__":
    main()
