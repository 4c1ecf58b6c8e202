"""The lead planner (or its MPPI peer) on the TUNING start sets only (params.yaml:
study.tuning_seeds, and paper-like seed 0): every decision about the lead planner and the MPPI
peer is measured here, never on the evaluation seed the studies report.

    python benchmarks/lead_tuning_sets.py --models models --bounds runs/calibrate \
        [--planners koopman,nn,dmd,edmdc,model_based] [--hard-seeds 0,1,3] \
        [--paper-like-seeds 0] [--starts 100] [--leader lead|mppi] [--set key=value ...]

Each planner is composed as ``stages/guide.py planner=<p> leader=<leader> <--set ...>``
composes it (the real configs, its model ``<models>/<p>/n10000/s0`` and its bounds
``<bounds>/<p>``), and each run is
the real closed loop (``control.guidance.guide``, the true follower, at most 150 steps, reach
radius 0.5: the lead studies' settings) from ``sample_start_pairs`` (hard) or
``sample_paper_like_pairs`` (paper-like). Success = reached with no collision, no swept entry
and no separation breach (a breach ends the run). Prints one line per planner and set:
successes, the median planning time per step, then each failure as (start, reason, steps,
unsafe steps). One process, one thread.
To compare two versions of the code, run it under each (``PYTHONPATH=<tree>/src``).
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch
from threadpoolctl import threadpool_limits

from stackguide import models
from stackguide.analysis.sampling import sample_paper_like_pairs, sample_start_pairs
from stackguide.control.config import GuideConfig
from stackguide.control.guidance import TrueFollower, guide
from stackguide.control.lead import UNSAFE
from stackguide.control.planners import make_planner
from stackguide.pipeline import cli
from stackguide.sim.world import heading_state

SAMPLERS = {"hard": sample_start_pairs, "paper-like": sample_paper_like_pairs}


def composed(planner: str, models_dir: str, bounds_dir: str, leader: str = "lead",
             overrides: tuple[str, ...] = ()) -> GuideConfig:
    """The guide stage's config of ``planner`` under ``leader`` with ``overrides`` (start and
    out unused)."""
    args = [f"planner={planner}", f"leader={leader}", "start.name=tuning", "out=unused",
            "start.follower=[1,1,0]", "start.leader=[0.5,1.5,0]", *overrides]
    if planner not in ("model_based", "no_model"):
        args += [f"model.path={models_dir}/{planner}/n10000/s0",
                 f"bounds.path={bounds_dir}/{planner}"]
    return cli.preflight("guide", GuideConfig, args)[0]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--models", required=True)
    ap.add_argument("--bounds", required=True)
    ap.add_argument("--planners", default="koopman,nn,dmd,edmdc,model_based")
    ap.add_argument("--hard-seeds", default="0,1,3")
    ap.add_argument("--paper-like-seeds", default="0")
    ap.add_argument("--starts", type=int, default=100)
    ap.add_argument("--leader", default="lead", choices=("lead", "mppi"))
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="a Hydra override of the planner's config, e.g. leader.mppi.samples=64")
    args = ap.parse_args()
    cli.register_schema("guide", GuideConfig)
    torch.set_num_threads(1)
    sets = [("hard", int(s)) for s in args.hard_seeds.split(",") if s]
    sets += [("paper-like", int(s)) for s in args.paper_like_seeds.split(",") if s]
    total: dict[str, int] = {}
    with threadpool_limits(1):
        for name in args.planners.split(","):
            cfg = composed(name, args.models, args.bounds, args.leader, tuple(args.set))
            model = models.load(cfg.model.path) if cfg.planner.kind == "learned" else None
            planner = make_planner(cfg.planner, cfg.world, cfg.leader, cfg.follower, model,
                                   cfg.bounds.margins(cfg.planner, cfg.leader))
            truth = TrueFollower(cfg.follower, cfg.world)
            for kind, seed in sets:
                start = time.perf_counter()
                leaders, followers = SAMPLERS[kind](cfg.world, args.starts, seed)
                fails, seconds = [], []
                for i, (xl, xf) in enumerate(zip(leaders, followers, strict=True)):
                    planner.reset()
                    run = guide(planner, cfg.world, heading_state(*xl), heading_state(*xf),
                                truth, max_steps=150, reach_radius=0.5)
                    seconds.extend(run.solve_time)
                    if not run.success:
                        fails.append((i, run.reason, run.steps, int((run.status == UNSAFE).sum())))
                won = args.starts - len(fails)
                total[name] = total.get(name, 0) + won
                print(f"{name} {kind} s{seed}: {won}/{args.starts}, "
                      f"{1e3 * float(np.median(seconds)):.2f} ms/step "
                      f"({time.perf_counter() - start:.0f} s) failures {fails}", flush=True)
    print("in all:", ", ".join(f"{k} {v}/{args.starts * len(sets)}" for k, v in total.items()))


if __name__ == "__main__":
    main()
