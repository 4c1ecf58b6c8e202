"""The MPPI peer's time per step against its samples K, beside the lead planner's, in one run:
which K meets each time budget (params.yaml: peer.cells), and each K's time as a ratio of the
lead planner's.

    python benchmarks/bench_mppi_budget.py --models models --bounds runs/calibrate \
        [--planners koopman,model_based] [--samples 2,4,8,16,32,64,128,256] [--starts 6]

For each planner, closed loops (``control.guidance.guide``, the true follower, at most 60
steps) from the first ``--starts`` pairs of hard TUNING seed 0, interleaved: for each start,
the lead planner, then MPPI at every K, so load hits them alike. One process, one thread.
Prints, per planner and K, the median and p95 of the planning time per step (the whole
``plan`` call) and the ratio of the median to the lead planner's.
"""

from __future__ import annotations

import argparse

import numpy as np
import torch
from lead_tuning_sets import composed
from threadpoolctl import threadpool_limits

from stackguide import models
from stackguide.analysis.sampling import sample_start_pairs
from stackguide.control.config import GuideConfig
from stackguide.control.guidance import TrueFollower, guide
from stackguide.control.planners import make_planner
from stackguide.pipeline import cli
from stackguide.sim.world import World, heading_state


def planner_of(cfg: GuideConfig):
    model = models.load(cfg.model.path) if cfg.planner.kind == "learned" else None
    return make_planner(cfg.planner, cfg.world, cfg.leader, cfg.follower, model,
                        cfg.bounds.margins(cfg.planner, cfg.leader))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--models", default="models", help="the full study's, by default")
    ap.add_argument("--bounds", default="runs/calibrate")
    ap.add_argument("--planners", default="koopman,model_based")
    ap.add_argument("--samples", default="2,4,8,16,32,64,128,256")
    ap.add_argument("--starts", type=int, default=6)
    args = ap.parse_args()
    cli.register_schema("guide", GuideConfig)
    torch.set_num_threads(1)
    samples = [int(k) for k in args.samples.split(",")]
    leaders, followers = sample_start_pairs(World(), args.starts, 0)
    with threadpool_limits(1):
        for name in args.planners.split(","):
            lead_cfg = composed(name, args.models, args.bounds)
            labels = ["lead", *(f"mppi K={k}" for k in samples)]
            cfgs = [lead_cfg, *(composed(name, args.models, args.bounds, "mppi",
                                         (f"leader.mppi.samples={k}",)) for k in samples)]
            planners = [planner_of(cfg) for cfg in cfgs]
            truth = TrueFollower(lead_cfg.follower, lead_cfg.world)
            times: list[list[float]] = [[] for _ in planners]
            for xl, xf in zip(leaders, followers, strict=True):
                for planner, seconds in zip(planners, times, strict=True):
                    planner.reset()
                    run = guide(planner, lead_cfg.world, heading_state(*xl),
                                heading_state(*xf), truth, max_steps=60, reach_radius=0.5)
                    seconds.extend(run.solve_time)
            base = float(np.median(times[0]))
            for label, seconds in zip(labels, times, strict=True):
                ms = 1e3 * np.asarray(seconds)
                print(f"{name:12s} {label:14s} median {np.median(ms):7.2f} ms  p95 "
                      f"{np.percentile(ms, 95):7.2f} ms  ratio to lead "
                      f"{1e-3 * np.median(ms) / base:6.2f}  ({len(ms)} steps)", flush=True)


if __name__ == "__main__":
    main()
