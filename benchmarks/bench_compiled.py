"""The lead planners on the compiled geometry against the numpy code before it, in one run.

    git worktree add /tmp/before 10cec7b    # the last commit before sim/compiled.py
    python benchmarks/bench_compiled.py --before /tmp/before/src --models models \
        --bounds runs/calibrate [--starts 20] [--planners koopman,dmd,edmdc,nn,model_based]

For each planner under leader=lead (models N = 10000 seed 0 and their calibrate bounds), two
processes close it on the true follower from the same ``--starts`` hard pairs of seed 0 (at
most 150 steps each): one on the package at ``--before``, one on this checkout's, one after the
other, each on one BLAS and one torch thread. Every ``plan()`` call is timed whole. Prints, per
planner, the median and p95 ms per step of both, their ratio, and whether every trajectory is
the same bit for bit (the compiled kernels repeat the numpy arithmetic; NaN signs aside).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve()


def closed_loops(planner: str, models_dir: str, bounds_dir: str, starts: int) -> dict:
    """Run in the child: the planner's closed loops -> {median_ms, p95_ms, steps, md5}."""
    import numpy as np
    import torch
    from threadpoolctl import threadpool_limits

    from stackguide import models
    from stackguide.analysis.sampling import sample_start_pairs
    from stackguide.control.config import GuideConfig
    from stackguide.control.guidance import TrueFollower, guide
    from stackguide.control.planners import make_planner
    from stackguide.pipeline import cli
    from stackguide.sim.world import World, heading_state

    torch.set_num_threads(1)
    cli.register_schema("guide", GuideConfig)
    args = [f"planner={planner}", "leader=lead", "start=A", "out=/tmp/bench_compiled"]
    if planner != "model_based":
        args += [f"model.path={models_dir}/{planner}/n10000/s0",
                 f"bounds.path={bounds_dir}/{planner}"]
    cfg = cli.preflight("guide", GuideConfig, args)[0]
    model = models.load(cfg.model.path) if cfg.planner.kind == "learned" else None
    plan = make_planner(cfg.planner, cfg.world, cfg.leader, cfg.follower, model,
                        cfg.bounds.margins(cfg.planner, cfg.leader))
    leaders, followers = sample_start_pairs(World(), starts, 0)
    digest, times, steps = hashlib.md5(), [], 0
    with threadpool_limits(1):
        for xl, xf in zip(leaders, followers, strict=True):
            plan.reset()
            run = guide(plan, cfg.world, heading_state(*xl), heading_state(*xf),
                        TrueFollower(cfg.follower, cfg.world), max_steps=150)
            for a in (run.xl, run.xf, run.ul):
                a = np.asarray(a, dtype=float)
                digest.update(np.where(np.isnan(a), 0.0, a).tobytes())
            times.extend(1e3 * np.asarray(run.solve_time))
            steps += run.steps
    return {"median_ms": float(np.median(times)), "p95_ms": float(np.percentile(times, 95)),
            "steps": steps, "md5": digest.hexdigest()}


def child(src: str, planner: str, args: argparse.Namespace) -> dict:
    """``closed_loops`` in a process of its own on the package at ``src``."""
    env = {**os.environ, "PYTHONPATH": src}
    cmd = [sys.executable, str(HERE), "--child", planner, "--models", args.models,
           "--bounds", args.bounds, "--starts", str(args.starts)]
    out = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--before", help="the src/ folder of the code before")
    parser.add_argument("--models", default="models", help="the full study's, by default")
    parser.add_argument("--bounds", default="runs/calibrate")
    parser.add_argument("--starts", type=int, default=20)
    parser.add_argument("--planners", default="koopman,dmd,edmdc,nn,model_based")
    parser.add_argument("--child", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        print(json.dumps(closed_loops(args.child, args.models, args.bounds, args.starts)))
        return
    if not args.before:
        parser.error("--before is required")
    after = str(HERE.parents[1] / "src")
    print(f"{'planner':<12} {'before ms':>10} {'p95':>7} {'after ms':>9} {'p95':>7} "
          f"{'ratio':>6}  same trajectories (steps)")
    for planner in args.planners.split(","):
        old, new = child(args.before, planner, args), child(after, planner, args)
        same = old["md5"] == new["md5"] and old["steps"] == new["steps"]
        print(f"{planner:<12} {old['median_ms']:>10.2f} {old['p95_ms']:>7.2f} "
              f"{new['median_ms']:>9.2f} {new['p95_ms']:>7.2f} "
              f"{old['median_ms'] / new['median_ms']:>6.2f}  {same} ({new['steps']})")


if __name__ == "__main__":
    main()
