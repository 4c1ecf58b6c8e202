"""How well the single-follower models predict a follower who is one of a group.

    python benchmarks/group_model_error.py --models models --bounds runs/calibrate \
        [--k 3] [--starts 30] [--seed 1003] [--workers 2] [--planner own|model_based]

The learned models were trained on one leader and one follower. In a group each follower also
keeps ``world.separation`` from every other robot (``sim.follower.group_response``), which the
models never saw. This script measures what that costs them, on closed-loop data:

* Runs: a lead planner (leader=lead) closed on the true group from ``--starts`` start sets of
  k followers (``analysis.sampling.sample_group_starts``, ``--seed``, disjoint from the tuning,
  calibration and evaluation seeds), and the same planner on one follower from start sets of
  one drawn by the same rules, so the two data sets differ in the group alone. ``--planner
  own``: each model's errors on the runs of its own lead planner (with its bounds as margins),
  the states its bound was calibrated on (``stages/calibrate.py``); ``model_based``: every
  model on the runs of the exact planner.
* Errors: for each learned model and each follower of each run, its k-step position errors
  (``analysis.conformal.k_step_errors``: open loop from the follower's true state with the
  leader's actual states and controls), k = 1..10.
* Printed per model and data set: the median and 95 % quantile of the error at k = 1, 5, 10, and
  the coverage of the model's own conformal radius r_k (``--bounds``, calibrated on one
  follower) on these errors: below 0.95 means the single-follower bound does not hold for a
  follower in a group. The group's errors are split by whether another follower was within
  2 ``world.separation`` at the window's first state (the constraint can bind), or not.
"""

from __future__ import annotations

import argparse

import numpy as np
from joblib import Parallel, delayed
from try_groups import config

from stackguide import models
from stackguide.analysis.conformal import k_step_errors
from stackguide.analysis.sampling import sample_group_starts
from stackguide.control.bounds import load_bounds
from stackguide.control.guidance import TrueFollower, guide
from stackguide.control.planners import make_planner
from stackguide.sim.world import World, heading_state

LEARNERS = ("koopman", "nn", "dmd", "edmdc")
HORIZON = 10
SHOWN = (1, 5, 10)


def closed_loops(planner: str, k: int, starts: list, models_dir: str,
                 bounds_dir: str) -> list[tuple]:
    """``planner``'s runs from ``starts``: (xl (K+1, 4), xf (K+1, k, 4), ul (K, 2)) each."""
    cfg = config(planner, models_dir, bounds_dir)
    model = models.load(cfg.model.path) if cfg.planner.kind == "learned" else None
    plan = make_planner(cfg.planner, cfg.world, cfg.leader, cfg.follower, model,
                        cfg.bounds.margins(cfg.planner, cfg.leader),
                        group=cfg.group if k > 1 else None)
    out = []
    for xl, xf in starts:
        xf0 = heading_state(*xf.T) if k > 1 else heading_state(*xf[0])
        run = guide(plan, cfg.world, heading_state(*xl), xf0,
                    TrueFollower(cfg.follower, cfg.world), max_steps=150 + 75 * (k - 1),
                    reach_radius=0.5)
        xfs = run.xf if k > 1 else run.xf[:, None]
        out.append((run.xl, xfs, run.ul))
    return out


def errors(model, runs: list[tuple], separation: float) -> tuple[np.ndarray, np.ndarray]:
    """Every window's k-step errors (W, HORIZON) over every follower of ``runs``, and whether
    another follower was within 2 ``separation`` of him at the window's start (W,)."""
    errs, near = [], []
    for xl, xf, ul in runs:
        for i in range(xf.shape[1]):
            errs.append(k_step_errors(model, xl, xf[:, i], ul, HORIZON))
            near.append(another_near(xf[:-1], i, separation))
    return np.concatenate(errs), np.concatenate(near)


def another_near(xf: np.ndarray, i: int, separation: float) -> np.ndarray:
    """Whether another follower is within 2 ``separation`` of follower i at each state of
    xf (K, k, 4): (K,) bool (all False for a group of one)."""
    others = np.delete(xf[:, :, :2], i, axis=1)  # (K, k-1, 2)
    gap = np.hypot(*(others - xf[:, i, None, :2]).transpose(2, 0, 1))
    return (gap < 2.0 * separation).any(axis=1)


def line(name: str, e: np.ndarray, radius: np.ndarray) -> str:
    cells = []
    for k in SHOWN:
        col = e[:, k - 1][~np.isnan(e[:, k - 1])]
        cells.append(f"{np.median(col):5.2f} {np.quantile(col, 0.95):5.2f}")
    cover = [np.mean(c[~np.isnan(c)] <= r) for c, r in zip(e.T, radius, strict=True)]
    return (f"  {name:<22} {len(e):>6}  " + "  ".join(cells)
            + f"   {min(cover):.3f}-{max(cover):.3f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--models", required=True)
    parser.add_argument("--bounds", required=True)
    parser.add_argument("--k", type=int, default=3)
    parser.add_argument("--starts", type=int, default=30)
    parser.add_argument("--seed", type=int, default=1003)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--planner", choices=("own", "model_based"), default="own")
    args = parser.parse_args()
    world = World()
    sets = {}
    for k in (1, args.k):
        leaders, groups = sample_group_starts(world, k, args.starts, args.seed)
        sets[k] = list(zip(leaders, groups, strict=True))
    planners = {learner: learner if args.planner == "own" else "model_based"
                for learner in LEARNERS}
    chunk = max(1, args.starts // 3)
    jobs = [(p, k, starts[j:j + chunk]) for p in sorted(set(planners.values()))
            for k, starts in sets.items() for j in range(0, len(starts), chunk)]
    done = Parallel(n_jobs=args.workers)(
        delayed(closed_loops)(p, k, part, args.models, args.bounds) for p, k, part in jobs)
    runs = {(p, k): [r for (pp, kk, _), rs in zip(jobs, done, strict=True)
                     if (pp, kk) == (p, k) for r in rs] for p, k, _ in jobs}
    print(f"{args.starts} start sets of one and of {args.k} followers, seed {args.seed}, "
          f"leader=lead, each model on the runs of "
          f"{'its own lead planner' if args.planner == 'own' else 'the exact planner'}")
    head = "  ".join(f"k={k:<2} med   p95" for k in SHOWN)
    print(f"  {'data':<22} {'windows':>6}  {head}   coverage of r_k, k = 1..{HORIZON}")
    for learner, planner in planners.items():
        model = models.load(f"{args.models}/{learner}/n10000/s0")
        radius = np.asarray(load_bounds(f"{args.bounds}/{learner}/bounds.json",
                                        HORIZON).radius_m)
        print(f"{learner} (r_1 {radius[0]:.2f}, r_5 {radius[4]:.2f}, r_10 {radius[9]:.2f} m)")
        one, _ = errors(model, runs[planner, 1], world.separation)
        group, near = errors(model, runs[planner, args.k], world.separation)
        print(line("one follower", one, radius))
        print(line(f"{args.k} followers", group, radius))
        print(line(f"  another within {2 * world.separation:.1f} m", group[near], radius))
        print(line("  none that close", group[~near], radius))


if __name__ == "__main__":
    main()
