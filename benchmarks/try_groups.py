"""A first look at guiding a group: every group planner closed on the true group from random
start sets of k followers, before the multi-follower study exists.

    python benchmarks/try_groups.py --models models --bounds runs/calibrate \
        [--k 3] [--starts 20] [--seed 0] [--workers 2]

Start sets: ``analysis.sampling.sample_group_starts`` with ``--seed`` (the leader anywhere
free, each follower within 2.5 m of her, at least 0.5 m from her and from each other and 2 m
from the destination, headings uniform). Each run is the real closed loop
(``control.guidance.guide``, the true group answering in index order) for at most
150 + 75 (k - 1) steps, success when every follower is within 0.5 m of the destination at one
step with no collision and no separation break before (any break ends a run). Planners: the
group lead planner (leader=lead) with each learned model (N = 10000, seed 0, its conformal
bounds as margins) and with the exact followers (model_based), the no-model law on the
straggler and the herding baseline. Prints, per planner: reached, the failures by reason, the
median steps of the reached runs and the median planning time per step.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections import Counter

import numpy as np
from joblib import Parallel, delayed

from stackguide import models
from stackguide.analysis.sampling import sample_group_starts
from stackguide.control.config import GuideConfig
from stackguide.control.guidance import TrueFollower, guide
from stackguide.control.planners import make_planner
from stackguide.pipeline import cli
from stackguide.sim.world import World, heading_state

PLANNERS = ("model_based", "koopman", "nn", "dmd", "edmdc", "no_model", "herding")
EXAMPLE = "[[0.1,8.5,0.1],[1.5,9,0],[0.5,7,1]]"  # any valid group: the config is composed once


def config(planner: str, models_dir: str, bounds_dir: str) -> GuideConfig:
    """The guide stage's validated config of ``planner`` for a group under leader=lead."""
    cli.register_schema("guide", GuideConfig)
    args = [f"planner={planner}", "leader=lead", "start.name=try",
            f"start.followers={EXAMPLE}", "out=/tmp/try_groups"]
    if planner not in ("model_based", "no_model", "herding"):
        args += [f"model.path={models_dir}/{planner}/n10000/s0",
                 f"bounds.path={bounds_dir}/{planner}"]
    return cli.preflight("guide", GuideConfig, args)[0]


def run_planner(planner: str, models_dir: str, bounds_dir: str, starts, k: int) -> list[dict]:
    """Every start set closed with ``planner``: one dict per run."""
    cfg = config(planner, models_dir, bounds_dir)
    model = models.load(cfg.model.path) if cfg.planner.kind == "learned" else None
    plan = make_planner(cfg.planner, cfg.world, cfg.leader, cfg.follower, model,
                        cfg.bounds.margins(cfg.planner, cfg.leader), group=cfg.group)
    rows = []
    for xl, xf in starts:
        t0 = time.perf_counter()
        run = guide(plan, cfg.world, heading_state(*xl), heading_state(*xf.T),
                    TrueFollower(cfg.follower, cfg.world), max_steps=150 + 75 * (k - 1),
                    reach_radius=0.5)
        rows.append({"reason": run.reason, "steps": run.steps, "hit": run.hit,
                     "ms": 1e3 * float(np.median(run.solve_time)),
                     "seconds": time.perf_counter() - t0})
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--models", required=True)
    parser.add_argument("--bounds", required=True)
    parser.add_argument("--k", type=int, default=3)
    parser.add_argument("--starts", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--planners", default=",".join(PLANNERS))
    args = parser.parse_args()
    leaders, groups = sample_group_starts(World(), args.k, args.starts, args.seed)
    starts = list(zip(leaders, groups, strict=True))
    names = args.planners.split(",")
    results = Parallel(n_jobs=args.workers)(
        delayed(run_planner)(name, args.models, args.bounds, starts, args.k) for name in names)
    print(f"k = {args.k}, {args.starts} start sets of seed {args.seed}")
    print(f"{'planner':<12} {'reached':>8}  {'median steps':>12} {'median ms':>9}  failures")
    for name, rows in zip(names, results, strict=True):
        reached = [r for r in rows if r["reason"] == "reached"]
        fails = Counter(r["reason"] for r in rows if r["reason"] != "reached")
        steps = np.median([r["steps"] for r in reached]) if reached else float("nan")
        ms = np.median([r["ms"] for r in rows])
        print(f"{name:<12} {len(reached):>4}/{len(rows):<3}  {steps:>12.0f} {ms:>9.2f}  "
              f"{dict(fails)}")
    sys.stdout.flush()


if __name__ == "__main__":
    main()
