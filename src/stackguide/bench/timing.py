"""The timing stage (stages/bench.py): planning time per step of every planner under every leader
problem, measured where it counts, in one process and one thread.

Each planner (``planners``) is built once per leader problem (``problems``: the paper's, the
geodesic one, our lead problem; the no-model baseline under the lead problem only) and closed on
the true follower from every start: the named presets (``named``, conf/start) and the first
``random.count`` pairs of a random start set. Interleaved: for each start, every (problem,
planner) runs its closed loop before the next start, so a change of the machine's load falls on
all of them alike. Every ``plan()`` call is timed whole (wall clock, ``time.perf_counter``):
what a user of the planner waits for each step, solver and Python around it alike; the solver's
own time as the planner reports it is kept beside it.

``stackguide.bench.stats`` pools the steps and gives each ratio of medians a bootstrap
interval over starts (``summarize``).
"""

from __future__ import annotations

import os
import platform
import time
from dataclasses import dataclass, field

import numpy as np
from omegaconf import OmegaConf

from stackguide import models
from stackguide.analysis.study_config import ModelsConfig, StartsConfig
from stackguide.base.errors import ConfigError, require, require_name
from stackguide.base.io import check_output
from stackguide.base.paths import CONF_DIR, model_folder
from stackguide.bench import stats
from stackguide.control.config import GuidanceConfig, PlannerConfig, StartConfig, check_model
from stackguide.control.guidance import TrueFollower, guide
from stackguide.control.ocp import Plan
from stackguide.control.planners import Planner, make_planner
from stackguide.control.problem import LeaderSpec
from stackguide.sim.follower import FollowerCost
from stackguide.sim.world import World, heading_state

STAGE = "bench"
BASELINE = "model_based"  # the planner every other is also put over, per problem
LEAD = "lead"  # the problem whose planners are also put over the same planner's paper problem
PAPER = "paper"
MAX_RESAMPLES = 100_000
NS_DIGITS = 6  # times in ms rounded to the nanosecond: bench_steps.csv holds them exactly


@dataclass
class BootstrapConfig:
    """The percentile bootstrap of each ratio: ``resamples`` draws of the starts, from
    ``seed``, a ``confidence`` interval."""

    resamples: int = 2000
    seed: int = 0
    confidence: float = 0.95

    def validate(self, key: str = "bootstrap") -> None:
        require(100 <= self.resamples <= MAX_RESAMPLES, f"{key}.resamples", self.resamples,
                f"an integer in 100..{MAX_RESAMPLES}")
        require(0 <= self.seed < 2**32, f"{key}.seed", self.seed, "an integer in 0..2^32-1")
        require(0.5 <= self.confidence < 1, f"{key}.confidence", self.confidence,
                "a level in [0.5, 1)")


@dataclass
class BenchConfig:
    """Stage `bench` (conf/bench.yaml)."""

    world: World = field(default_factory=World)
    follower: FollowerCost = field(default_factory=FollowerCost)
    problems: dict[str, LeaderSpec] = field(default_factory=dict)
    planners: dict[str, PlannerConfig] = field(default_factory=dict)
    named: list[str] = field(default_factory=lambda: ["A", "B", "C"])  # conf/start/<name>.yaml
    random: StartsConfig = field(default_factory=lambda: StartsConfig(count=20))
    models: ModelsConfig = field(default_factory=ModelsConfig)
    guidance: GuidanceConfig = field(default_factory=GuidanceConfig)
    bootstrap: BootstrapConfig = field(default_factory=BootstrapConfig)
    out: str = "metrics"  # bench.json and bench_steps.csv are written into it

    def validate(self) -> None:
        world = self.world
        world.check()
        self.follower.check()
        require(bool(self.problems), "problems", dict(self.problems), "at least one problem")
        for name, leader in self.problems.items():
            require_name(name, f"problems.{name}")
            leader.check(world=world)
        require(bool(self.planners), "planners", dict(self.planners), "at least one planner")
        for name, planner in self.planners.items():
            planner.validate(f"planners.{name}", world=world)
            if planner.kind == "learned":
                path = model_folder(self.models.dir, planner.learner, self.models.n,
                                    self.models.seed)
                if not (path / "model.json").exists():
                    raise ConfigError(f"models.dir={self.models.dir!r}: no model at {path} "
                                      f"for planner {name}; train it first")
                check_model(path, planner, world)
            for leader in self.problems.values():
                self.models.margins(planner, leader)
        require(bool(self.pairs()), "planners", list(self.planners),
                f"a planner that plans one of the problems {list(self.problems)}")
        require(len(set(self.named)) == len(self.named), "named", list(self.named),
                "distinct start names")
        for name in self.named:
            preset_start(name).validate(world, key=f"named[{name}]")
        self.random.validate(world, key="random")
        self.models.validate()
        self.guidance.validate(world=world)
        self.bootstrap.validate()
        for name in ("bench.json", "bench_steps.csv"):
            check_output(f"{self.out}/{name}", "out")

    def pairs(self) -> list[tuple[str, str]]:
        """The (problem, planner) pairs timed, in a fixed order: every planner under every
        problem it plans (the no-model baseline under the lead problem only)."""
        return [(problem, name) for problem, leader in self.problems.items()
                for name, planner in self.planners.items()
                if planner.kind != "no_model" or leader.uses_lead]

    def starts(self) -> list[tuple[str, np.ndarray, np.ndarray]]:
        """(name, x^L_0, x^F_0 (4,) each): the named presets, then the random pairs r0, r1.."""
        out = [(name, *preset_start(name).states()) for name in self.named]
        leaders, followers = self.random.sample(self.world, key="random")
        out += [(f"r{i}", heading_state(*lp), heading_state(*fp))
                for i, (lp, fp) in enumerate(zip(leaders, followers, strict=True))]
        return out


def preset_start(name: str) -> StartConfig:
    """The named start conf/start/<name>.yaml (ConfigError naming ``named`` when there is none)."""
    require_name(name, "named")
    path = CONF_DIR / "start" / f"{name}.yaml"
    if not path.is_file():
        known = sorted(p.stem for p in (CONF_DIR / "start").glob("*.yaml"))
        raise ConfigError(f"named: no start preset {name!r} (conf/start has {', '.join(known)})")
    node = OmegaConf.load(path)
    return StartConfig(name=str(node.name), leader=list(node.leader),
                       follower=list(node.follower))


class TimedPlanner:
    """A planner whose ``plan`` calls are timed whole: ``seconds`` (one per call, s)."""

    def __init__(self, planner: Planner) -> None:
        self.planner, self.horizon = planner, planner.horizon
        self.seconds: list[float] = []

    def reset(self) -> None:
        self.planner.reset()
        self.seconds = []

    def plan(self, xl: np.ndarray, xf: np.ndarray) -> Plan:
        start = time.perf_counter()
        out = self.planner.plan(xl, xf)
        self.seconds.append(time.perf_counter() - start)
        return out


def build_planners(cfg: BenchConfig) -> dict[tuple[str, str], TimedPlanner]:
    """Every (problem, planner) pair's planner, built once (its build is not timed)."""
    loaded = {name: models.load(model_folder(cfg.models.dir, p.learner, cfg.models.n,
                                             cfg.models.seed))
              for name, p in cfg.planners.items() if p.kind == "learned"}
    built = {}
    for problem, name in cfg.pairs():
        planner, leader = cfg.planners[name], cfg.problems[problem]
        built[(problem, name)] = TimedPlanner(make_planner(
            planner, cfg.world, leader, cfg.follower, loaded.get(name),
            cfg.models.margins(planner, leader)))
    return built


def run_bench(cfg: BenchConfig) -> tuple[list[dict], dict]:
    """Every closed loop, interleaved by start, in this process on one thread (torch's, and
    numpy's BLAS through threadpoolctl): the per-step rows (order, start, problem, planner,
    step, plan_ms, solver_ms (ms, to the ns), status, reason) and the machine's state (cores,
    load average before and after, processor, seconds, and the threads torch and the BLAS
    pools had during the loops)."""
    import torch
    from threadpoolctl import threadpool_info, threadpool_limits

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        with threadpool_limits(limits=1):  # numpy's BLAS (OpenBLAS) and any OpenMP pool
            rows, machine = _timed_loops(cfg)
            pools = [pool["num_threads"] for pool in threadpool_info()]
            machine["threads"] = {"torch": torch.get_num_threads(),
                                  "blas": max(pools, default=1)}
    finally:
        torch.set_num_threads(threads)
    return rows, machine


def _timed_loops(cfg: BenchConfig) -> tuple[list[dict], dict]:
    """``run_bench``'s loops, on the threads it has set: the rows, and the machine's state
    without the threads."""
    built = build_planners(cfg)
    load_before, start_time = os.getloadavg(), time.perf_counter()
    rows: list[dict] = []
    order = 0
    truth = TrueFollower(cfg.follower, cfg.world)
    for start, xl0, xf0 in cfg.starts():
        for (problem, name), planner in built.items():
            run = guide(planner, cfg.world, xl0, xf0, truth,
                        max_steps=cfg.guidance.max_steps,
                        reach_radius=cfg.guidance.reach_radius)
            rows += [{"order": order, "start": start, "problem": problem, "planner": name,
                      "step": k, "plan_ms": round(1e3 * wall, NS_DIGITS),
                      "solver_ms": round(1e3 * solver, NS_DIGITS),
                      "status": status, "reason": run.reason}
                     for k, (wall, solver, status) in enumerate(zip(
                         planner.seconds, run.solve_time, run.status, strict=True))]
            order += 1
    machine = {"cores": os.cpu_count(), "processor": platform.processor()
               or platform.machine(), "python": platform.python_version(),
               "load_before": list(load_before), "load_after": list(os.getloadavg()),
               "seconds": time.perf_counter() - start_time}
    return rows, machine


def summarize(cfg: BenchConfig, rows: list[dict], machine: dict) -> dict:
    """bench.json: per (problem, planner) the pooled times (``stats.pooled``), the runs
    reached and the steps whose plan failed (the guidance loop's status fail_*);
    per problem every planner over the baseline (model_based); per planner its lead problem
    over its paper problem; each ratio with its bootstrap interval over starts."""
    starts = list(dict.fromkeys(r["start"] for r in rows))
    # one pass over the rows: per (problem, planner) the plan() times [ms] of each start, the
    # reason each start's run ended, and the steps whose plan failed
    by_start = {pair: {s: [] for s in starts} for pair in cfg.pairs()}
    reasons: dict[tuple[str, str], dict[str, str]] = {pair: {} for pair in by_start}
    failed = dict.fromkeys(by_start, 0)
    for r in rows:
        pair = (r["problem"], r["planner"])
        by_start[pair][r["start"]].append(r["plan_ms"])
        reasons[pair][r["start"]] = r["reason"]
        failed[pair] += str(r["status"]).startswith("fail")
    times = {pair: [np.asarray(t) for t in per.values()] for pair, per in by_start.items()}
    b = cfg.bootstrap

    def ratio(num: tuple[str, str], den: tuple[str, str]) -> dict:
        return stats.median_ratio(times[num], times[den], b.resamples, b.seed, b.confidence)

    planners = {problem: {} for problem in cfg.problems}
    for (problem, name), t in times.items():
        outcome = reasons[(problem, name)]
        planners[problem][name] = stats.pooled(t) | {
            "runs": len(starts), "reached": sum(v == "reached" for v in outcome.values()),
            "failed_steps": failed[(problem, name)]}
    over_baseline = {problem: {name: ratio((problem, name), (problem, BASELINE))
                               for name in planners[problem] if name != BASELINE}
                     for problem in planners if BASELINE in planners[problem]}
    lead_over_paper = ({name: ratio((LEAD, name), (PAPER, name)) for name in planners[LEAD]
                        if name in planners[PAPER]}
                       if LEAD in planners and PAPER in planners else {})
    return {"starts": starts, "named": list(cfg.named),
            "random": {"kind": cfg.random.kind, "count": cfg.random.count,
                       "seed": cfg.random.seed},
            "machine": machine, "planners": planners,
            "over_baseline": over_baseline, "lead_over_paper": lead_over_paper,
            "bootstrap": {"resamples": b.resamples, "seed": b.seed,
                          "confidence": b.confidence, "method": "percentile, over starts"},
            "timed": "the whole plan() call, wall clock (time.perf_counter), one process, "
                     "one thread, interleaved by start"}
