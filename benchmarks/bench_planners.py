"""Planner benchmarks, all in one run on this machine.

    python benchmarks/bench_planners.py [--cold 100]

1. Solver table. For the linear (Koopman-type) problem and the model-based problem, every
   solver candidate (alone, no fallback), with and without casadi's jit, solves the same
   sequence of problems: the states of the closed-loop runs of the shipped configuration from
   the paper's starts A, B, C, each candidate warm-started from its own previous solution as in
   the loop. Then each solves ``--cold`` random situations from a cold start (leader anywhere
   valid, follower within 2 of her). Per candidate: median / p95 / max solve time, failures.
2. Planners. Every planner in its shipped configuration (conf/planner/*.yaml: primary solver,
   jit, IPOPT fallback) in closed loop from A, B, C: outcome and planning time per step, plus
   the whole ``plan()`` call around the solve, to show what the solve time leaves out.

The linear problem uses the trained Koopman model (models/koopman/n10000/s0) when it exists,
else a linear lifted model of the same size (nz = 14, ``linear_lift.py``); the NN planner the
trained NN, else a ReLU network of its size (``mlp_standin.py``; ``--nn-jit`` to plan with it
under jit); DMD (nz = 4) is fitted here on data/interactions.npz with the study's split.
Trained edmdc models are used when present. Times are wall-clock on a shared machine: the load
average is printed before and after. ``--only planners`` skips the solver table.
"""

from __future__ import annotations

import argparse
import logging
import os
import time
from pathlib import Path

import numpy as np
from omegaconf import OmegaConf

from stackguide import models
from stackguide.base import frozen
from stackguide.control.config import PlannerConfig
from stackguide.control.guidance import guide
from stackguide.control.planners import SOLVERS, LeaderSpec, SolverSpec, make_planner
from stackguide.data.trajectories import load, split
from stackguide.sim.follower import FollowerCost
from stackguide.sim.world import World, heading_state

ROOT = Path(__file__).resolve().parents[1]
STARTS = {name: OmegaConf.load(ROOT / "conf" / "start" / f"{name}.yaml") for name in "ABC"}
log = logging.getLogger("bench_planners")


def planner_config(name: str) -> PlannerConfig:
    return frozen.compose(PlannerConfig, OmegaConf.load(ROOT / "conf" / "planner" / f"{name}.yaml"))


def start_states(name):
    s = STARTS[name]
    return heading_state(*s.leader), heading_state(*s.follower)


def build(cfg: PlannerConfig, world, leader, model, solver: SolverSpec | None = None):
    if solver is not None:
        cfg.solver.name, cfg.solver.jit, cfg.solver.fallback = solver.name, solver.jit, ""
    start = time.perf_counter()
    planner = make_planner(cfg, world, leader, FollowerCost(), model)
    return planner, time.perf_counter() - start


def stats(ms: np.ndarray) -> str:
    return f"{np.median(ms):.3f} | {np.percentile(ms, 95):.3f} | {ms.max():.2f}"


def cold_situations(world, n, rng):
    from stackguide.sim.leader import sample_valid_positions

    pl = sample_valid_positions(world, n, rng)
    pf = sample_valid_positions(world, n, rng, centre=pl, half_width=2.0)
    th = rng.uniform(-np.pi, np.pi, (2, n))
    return heading_state(pl[:, 0], pl[:, 1], th[0]), heading_state(pf[:, 0], pf[:, 1], th[1])


def solver_table(title, cfg, world, leader, model, references, cold):
    print(f"\n### {title}\n")
    print("| solver | jit | build s | replay: median ms | p95 | max | failed / solves | "
          "cold: median ms | p95 | failed / solves |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for name in SOLVERS:
        for jit in (False, True):
            planner, seconds = build(planner_config(cfg), world, leader, model,
                                     SolverSpec(name, jit))
            times, fails, n = [], 0, 0
            for run in references.values():
                planner.reset()
                for k in range(run.steps):
                    plan = planner.plan(run.xl[k], run.xf[k])
                    times.append(plan.solve_time)
                    fails += not plan.success
                    n += 1
            cold_t, cold_f = [], 0
            for xl, xf in zip(*cold, strict=True):
                planner.reset()
                plan = planner.plan(xl, xf)
                cold_t.append(plan.solve_time)
                cold_f += not plan.success
            print(f"| {name} | {'yes' if jit else 'no'} | {seconds:.1f} | "
                  f"{stats(1e3 * np.asarray(times))} | {fails} / {n} | "
                  f"{np.median(cold_t) * 1e3:.3f} | {np.percentile(cold_t, 95) * 1e3:.3f} | "
                  f"{cold_f} / {len(cold_t)} |", flush=True)


def closed_loop(planner, world):
    runs, overhead = {}, []
    plan = planner.plan

    def timed(xl, xf):
        start = time.perf_counter()
        out = plan(xl, xf)
        overhead.append(time.perf_counter() - start - out.solve_time)
        return out

    planner.plan = timed
    for name in STARTS:
        runs[name] = guide(planner, world, *start_states(name))
    planner.plan = plan
    return runs, 1e3 * np.asarray(overhead)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cold", type=int, default=100, help="random cold-start situations")
    parser.add_argument("--data", default=str(ROOT / "data" / "interactions.npz"))
    parser.add_argument("--only", choices=("solvers", "planners"), default=None,
                        help="run one of the two parts")
    parser.add_argument("--nn-jit", action="store_true",
                        help="plan with the NN under jit (conf/planner/nn.yaml ships without)")
    args = parser.parse_args()
    logging.basicConfig(level=logging.WARNING)
    world = World()
    leader = frozen.compose(LeaderSpec, OmegaConf.load(ROOT / "conf/leader/paper.yaml"))
    leader.check()
    print(f"load average before: {os.getloadavg()}, cores: {os.cpu_count()}")

    data = load(args.data)
    train, test = split(data, data.n, seed=0)
    fitted = {}
    for key, model in (("dmd", models.create("dmd", {})),
                       ("linear nz=14 (random-feature lift)",
                        _standin("linear_lift", "RandomFeatureLift"))):
        model.fit(data.subset(train), data.subset(test), seed=0, progress=False)
        fitted[key] = model
    trained = {}
    for learner in ("koopman", "nn", "edmdc"):
        path = ROOT / "models" / learner / "n10000" / "s0"
        try:
            trained[learner] = models.load(path)
        except (models.ModelFileError, OSError) as err:
            print(f"(no trained {learner} model: {err})")
    linear_key = "koopman" if "koopman" in trained else "linear nz=14 (random-feature lift)"
    linear_model = trained.get("koopman", fitted["linear nz=14 (random-feature lift)"])

    cold = cold_situations(world, args.cold, np.random.default_rng(0))
    # reference trajectories: the shipped configuration in closed loop
    tables = () if args.only == "planners" else (
        (f"linear problem: {linear_key}", "koopman", linear_model),
        ("model-based problem", "model_based", None))
    for title, cfg, model in tables:
        planner, _ = build(planner_config(cfg), world, leader, model)
        references, _ = closed_loop(planner, world)
        steps = {k: (r.reason, r.steps) for k, r in references.items()}
        solver_table(f"{title} (reference runs {steps})", cfg, world, leader, model,
                     references, cold)

    if args.only == "solvers":
        print(f"\nload average after: {os.getloadavg()}")
        return
    print("\n### every planner, shipped configuration, closed loop from A, B, C\n")
    print("| planner | model | solver (+ fallback) | A | B | C | median ms | p95 | max | "
          "failed | fallbacks | plan() beyond the solve: median ms |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    nn_key = "nn" if "nn" in trained else "10-30-30-4 MLP stand-in"
    nn_model = trained.get("nn") or _standin("mlp_standin", "MLPStandIn", fitted["dmd"])
    rows = [("dmd", "dmd", fitted["dmd"]),
            ("koopman", linear_key, linear_model),
            ("nn", nn_key, nn_model),
            *((name, name, trained[name]) for name in ("edmdc",) if name in trained),
            ("model_based", "-", None)]
    for cfg_name, label, model in rows:
        cfg = planner_config(cfg_name)
        if args.nn_jit and cfg_name == "nn":
            cfg.solver.jit = True
        planner, seconds = build(cfg, world, leader, model)
        label = f"{label}, built in {seconds:.1f} s{' with jit' if cfg.solver.jit else ''}"
        runs, overhead = closed_loop(planner, world)
        ms = 1e3 * np.concatenate([r.solve_time for r in runs.values()])
        outcome = [f"{r.reason} ({r.steps})" for r in runs.values()]
        fails = sum(int((r.status != "ok").sum()) for r in runs.values())
        falls = sum(int(r.fallback.sum()) for r in runs.values())
        print(f"| {cfg_name} | {label} | {cfg.solver.name} + {cfg.solver.fallback or '-'} | "
              f"{' | '.join(outcome)} | {stats(ms)} | {fails} | {falls} | "
              f"{np.median(overhead):.3f} |", flush=True)
    print(f"\nload average after: {os.getloadavg()}")


def _standin(module: str, name: str, *args):
    """A stand-in model from this folder (linear_lift.py, mlp_standin.py)."""
    import importlib
    import sys

    sys.path.insert(0, str(Path(__file__).parent))
    return getattr(importlib.import_module(module), name)(*args)


if __name__ == "__main__":
    main()
