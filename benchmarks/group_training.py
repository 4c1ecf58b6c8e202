"""Does a follower model trained on group data, with the nearest follower as an input, help?

    python benchmarks/group_training.py [--k 3] [--train-starts 60] [--test-starts 30] \
        [--train-seed 1011] [--test-seed 1012] [--workers 2] [--models models [--n 10000]]

In a group each follower also keeps ``world.separation`` from every other robot
(``sim.follower.group_response``), which the single-follower data never shows. This script
fits the DMD form (x^F' = A x^F + B1 x^L + B2 u^L, one-step least squares) to group data with
and without inputs from the nearest other follower, and scores each on held-out group data:

* Data: the exact group planner (``planner=model_based``, leader=lead) closed on the true group
  of k followers from start sets of ``analysis.sampling.sample_group_starts``: ``--train-seed``
  for fitting, ``--test-seed`` for scoring, both disjoint from every tuning, calibration,
  evaluation and earlier benchmark seed. The exact planner needs no learned model, so the data
  are the same for every variant.
* Variants, each fit on every follower's transitions of the training runs:
  ``dmd, one follower's loops`` no neighbour input, fit on the same planner's closed loops of
  one follower (start sets of one, ``--train-seed``), which separates what the group changes
  from what closed-loop data change; then on the group's runs: ``dmd`` no neighbour input;
  ``+ rel`` the nearest other follower's position relative to his own, r = p_j - p_i (2
  inputs, linear); ``+ rel, push`` also the push r / |r| * max(0, 2 separation - |r|) (2
  more), nonzero only where the constraint can bind. With ``--models``,
  the pipeline's DMD (``<models>/dmd/n<n>/s0``, fit to the data stage's one follower) is
  scored too.
* Scores: k-step position errors (open loop from his true state, with the leader's actual
  states and controls and, for the neighbour inputs, the other followers' actual positions,
  his own predicted), k = 1, 5, 10: median and 95 % quantile in metres, over every window of
  every follower of the test runs, and over the windows that start with another follower within
  2 ``world.separation`` of him.
"""

from __future__ import annotations

import argparse

import numpy as np
from group_model_error import HORIZON, SHOWN, another_near, closed_loops
from joblib import Parallel, delayed

from stackguide import models
from stackguide.analysis.sampling import sample_group_starts
from stackguide.models.lifted import discounted_least_squares
from stackguide.sim.world import World

VARIANTS = ("dmd", "+ rel", "+ rel, push")


def neighbour_inputs(p: np.ndarray, others: np.ndarray, separation: float,
                     variant: str) -> np.ndarray:
    """The ``variant``'s neighbour inputs (B, 0 | 2 | 4) of followers at p (B, 2) among the
    other followers' positions ``others`` (B, k-1, 2)."""
    if variant == "dmd":
        return np.empty((len(p), 0))
    rel = others - p[:, None]
    dist = np.hypot(rel[..., 0], rel[..., 1])
    j = np.argmin(dist, axis=1)
    rows = np.arange(len(p))
    r, d = rel[rows, j], dist[rows, j]
    if variant == "+ rel":
        return r
    push = r / np.maximum(d, 1e-12)[:, None] * np.maximum(0.0, 2.0 * separation - d)[:, None]
    return np.concatenate([r, push], axis=1)


def transitions(runs: list[tuple], separation: float, variant: str
                ) -> tuple[np.ndarray, np.ndarray]:
    """Regressors [x^F, x^L, u^L, neighbour inputs] (T, 10 + m) and next states (T, 4) of every
    follower's every step of ``runs`` (xl (K+1, 4), xf (K+1, k, 4), ul (K, 2) each)."""
    phi, nxt = [], []
    for xl, xf, ul in runs:
        steps = len(ul)
        for i in range(xf.shape[1]):
            others = np.delete(xf[:steps, :, :2], i, axis=1)
            keep = np.isfinite(xf[1:steps + 1, i]).all(axis=1)
            extra = neighbour_inputs(xf[:steps, i, :2], others, separation, variant)
            phi.append(np.concatenate([xf[:steps, i], xl[:steps], ul, extra], axis=1)[keep])
            nxt.append(xf[1:steps + 1, i][keep])
    return np.concatenate(phi), np.concatenate(nxt)


def fit(runs: list[tuple], separation: float, variant: str) -> np.ndarray:
    """Theta (4, 10 + m): one-step least squares over ``transitions``."""
    phi, nxt = transitions(runs, separation, variant)
    return discounted_least_squares(phi[:, None], nxt[:, None], 1.0)


def window_errors(theta: np.ndarray, runs: list[tuple], separation: float, variant: str
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Every window's k-step position errors (W, HORIZON) over every follower of ``runs``
    (NaN past a run's end), and whether another follower was within 2 ``separation`` of him at
    the window's start (W,)."""
    errs, near = [], []
    for xl, xf, ul in runs:
        steps = len(ul)
        t = np.arange(steps)
        for i in range(xf.shape[1]):
            x = xf[:steps, i].copy()
            err = np.full((steps, HORIZON), np.nan)
            for h in range(HORIZON):
                s = np.minimum(t + h, steps - 1)  # inputs past the run: masked below
                others = np.delete(xf[s, :, :2], i, axis=1)
                extra = neighbour_inputs(x[:, :2], others, separation, variant)
                x = np.concatenate([x, xl[s], ul[s], extra], axis=1) @ theta.T
                truth = xf[np.minimum(t + h + 1, steps), i, :2]
                ok = (t + h + 1 <= steps) & np.isfinite(truth).all(axis=1)
                err[ok, h] = np.hypot(*(x[ok, :2] - truth[ok]).T)
            errs.append(err)
            near.append(another_near(xf[:steps], i, separation))
    return np.concatenate(errs), np.concatenate(near)


def cells(e: np.ndarray) -> str:
    """'median p95' at each k of SHOWN over the windows of ``e`` with a truth."""
    out = []
    for k in SHOWN:
        col = e[:, k - 1][~np.isnan(e[:, k - 1])]
        out.append(f"{np.median(col):5.3f} {np.quantile(col, 0.95):5.3f}")
    return "  ".join(out)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--k", type=int, default=3)
    parser.add_argument("--train-starts", type=int, default=60)
    parser.add_argument("--test-starts", type=int, default=30)
    parser.add_argument("--train-seed", type=int, default=1011)
    parser.add_argument("--test-seed", type=int, default=1012)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--models", help="also score <models>/dmd/n<n>/s0")
    parser.add_argument("--n", type=int, default=10000, help="its data size")
    args = parser.parse_args()
    world = World()
    sep = world.separation
    sets = {"train": (args.k, args.train_starts, args.train_seed),
            "test": (args.k, args.test_starts, args.test_seed),
            "one": (1, args.train_starts, args.train_seed)}
    jobs = []
    for name, (k, n, seed) in sets.items():
        leaders, groups = sample_group_starts(world, k, n, seed)
        starts = list(zip(leaders, groups, strict=True))
        jobs += [(name, starts[j:j + 5]) for j in range(0, n, 5)]
    done = Parallel(n_jobs=args.workers)(
        delayed(closed_loops)("model_based", sets[name][0], part, "", "")
        for name, part in jobs)
    runs = {name: [r for (nm, _), rs in zip(jobs, done, strict=True) if nm == name for r in rs]
            for name in sets}
    print(f"{args.k} followers under the exact group planner (leader=lead): "
          f"{len(runs['train'])} training runs (seed {args.train_seed}, "
          f"{sum(len(u) for _, _, u in runs['train'])} steps), {len(runs['test'])} test runs "
          f"(seed {args.test_seed}); {len(runs['one'])} runs of one follower "
          f"({sum(len(u) for _, _, u in runs['one'])} steps)")
    head = "  ".join(f"k={k:<2} med    p95  " for k in SHOWN)
    print(f"  {'model':<26} {'windows':>7}  {head}")
    scored = {"dmd, one follower's loops": (fit(runs["one"], sep, "dmd"), "dmd")}
    scored |= {v: (fit(runs["train"], sep, v), v) for v in VARIANTS}
    if args.models:
        pipeline = models.load(f"{args.models}/dmd/n{args.n}/s0")
        scored["dmd, one-follower data"] = (pipeline.theta, "dmd")
    for name, (theta, variant) in scored.items():
        e, near = window_errors(theta, runs["test"], sep, variant)
        print(f"  {name:<26} {len(e):>7}  {cells(e)}")
        print(f"  {'  another within %.1f m' % (2 * sep):<26} {int(near.sum()):>7}  "
              f"{cells(e[near])}")


if __name__ == "__main__":
    main()
