"""Synthetic stage outputs for the report tests, shaped exactly like the real ones.

Studies: the jobs of a real ``StudyConfig`` (``jobs.make_jobs``), one synthetic closed-loop
run per job (a ``GuidanceRun`` whose trajectory makes ``classify_run`` give a chosen kind), the
rows built by ``study_rows.result_row`` / ``error_row`` and written by ``studies.write_study``
(results.csv, summary.csv/json, trajectories.npz, config.json). Guide runs: the files
``stages/guide.py`` writes (summary.json from ``guidance.summarize``, trajectory.npz,
config.json from ``settings.guide_settings``). Tables and metrics: the columns their stages
write, with made-up values.

Every setting differs from the shipped configs (77 steps, reach radius 0.45, a 6-step leader
horizon, model seeds 2 / 3 / 4, ...), so a test can tell a setting read from the outputs from one
typed into the report.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pandas as pd

from stackguide.analysis.jobs import make_jobs
from stackguide.analysis.study_config import (
    ConditionConfig,
    ModelsConfig,
    SpreadConfig,
    StartsConfig,
    StudyConfig,
)
from stackguide.analysis.study_rows import error_row, result_row
from stackguide.base.io import save_npz
from stackguide.base.settings import guide_settings, settings_text, study_settings
from stackguide.control.config import (
    GuidanceConfig,
    GuideConfig,
    ModelConfig,
    PlannerConfig,
    StartConfig,
)
from stackguide.control.guidance import GuidanceRun, summarize
from stackguide.control.problem import LeaderSpec, LeadSpec, MppiSpec
from stackguide.pipeline.studies import write_study
from stackguide.sim.world import World, heading_state

W = World()
PLANNERS = ("koopman", "nn", "dmd", "edmdc", "model_based")
NO_MODEL = "no_model"  # the lead problem's no-model baseline: in the lead studies only
STARTS = {"A": ([1.0, 8.0, 1.0], [0.1, 8.5, 0.1]), "B": ([1.0, 2.5, 1.5], [0.5, 3.0, 0.5]),
          "C": ([6.0, 0.5, 2.36], [5.5, 0.1, 3.0])}
MAX_STEPS = 77
REACH = 0.45
HORIZON = 6
N_MODELS, SEED, SPREAD = 800, 2, [3, 4]
COUNT, SPREAD_STARTS, ROBUST_COUNT = 40, 10, 12
PIN = (7.0, 3.11)  # 0.01 from the circle at (7, 2) with its margin: a pinned follower's spot
GUIDANCE = GuidanceConfig(max_steps=MAX_STEPS, reach_radius=REACH)
PAPER_LEADER = LeaderSpec(horizon=HORIZON)
GEODESIC_LEADER = LeaderSpec(name="geodesic", horizon=HORIZON, target_cost="geodesic")
LEAD_LEADER = LeaderSpec(name="lead", problem="lead", horizon=HORIZON,
                         lead=LeadSpec(gaps=(1.0, 2.0, 3.0), offsets=(-0.5, 0.0, 0.5), horizon=8))
HARD = StartsConfig(kind="hard", count=COUNT, seed=0, leader_radius=2.5, min_goal_distance=2.5)
PAPER_LIKE = StartsConfig(kind="paper_like", count=COUNT, seed=0, min_goal_distance=2.5,
                          leader_distance=[0.5, 1.2], heading_offset_deg=55.0)
ROBUST_STARTS = StartsConfig(kind="hard", count=ROBUST_COUNT, seed=0, leader_radius=2.5,
                             min_goal_distance=2.5)
CONDITIONS = [ConditionConfig("nominal"), ConditionConfig("weights", [0.6, 1.4]),
              ConditionConfig("noise_0.03", noise=0.03),
              ConditionConfig("noise_0.07", noise=0.07)]
KINDS = ("reached", "standstill", "pinned", "near_miss", "wandering", "collision", "error")
# outcome probabilities (in KINDS order) of each study's runs
ODDS = {"random_starts": (0.2, 0.35, 0.15, 0.1, 0.12, 0.05, 0.03),
        "random_starts_geodesic": (0.25, 0.3, 0.15, 0.1, 0.2, 0.0, 0.0),
        "random_starts_lead": (0.8, 0.03, 0.06, 0.04, 0.03, 0.02, 0.02),
        "random_starts_lead_paper_like": (0.9, 0.0, 0.04, 0.03, 0.03, 0.0, 0.0),
        "robustness": (0.15, 0.4, 0.15, 0.1, 0.2, 0.0, 0.0),
        "robustness_lead": (0.8, 0.0, 0.1, 0.05, 0.05, 0.0, 0.0),
        "no_guidance": (0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0),
        # the cluttered world's lead studies: more collisions than the paper world's
        "random_starts_lead_cluttered": (0.7, 0.12, 0.06, 0.04, 0.04, 0.02, 0.02),
        "random_starts_lead_paper_like_cluttered": (0.75, 0.1, 0.06, 0.04, 0.05, 0.0, 0.0),
        # the MPPI peer, each start set and K
        "peer_mppi": (0.7, 0.05, 0.05, 0.05, 0.1, 0.05, 0.0)}
PEER_SAMPLES = (12, 345)  # K of the peer's cells (the shipped ones are 16, 256, 2048)
# the paper's starts: the outcome of each (leader problem, planner, start)
GUIDE = {"paper": {"koopman": "reached standstill near_miss", "nn": "wandering standstill "
                   "reached", "dmd": "reached standstill near_miss",
                   "edmdc": "reached standstill near_miss",
                   "model_based": "reached standstill reached"},
         "geodesic": {p: "reached reached reached" for p in PLANNERS},
         "lead": {p: "reached reached reached" for p in PLANNERS} | {"dmd": "reached reached "
                                                                      "pinned"}}


def planner_configs(names) -> dict:
    kinds = {"model_based": "model_based", NO_MODEL: "no_model"}
    return {p: PlannerConfig(p, kinds.get(p, "learned"), "" if p in kinds else p)
            for p in names}


def study_configs(root: Path) -> dict[str, StudyConfig]:
    """The seven studies, shaped like conf/<study>.yaml with non-default settings."""
    models = ModelsConfig(dir=str(root / "models"), n=N_MODELS, seed=SEED)
    spread = SpreadConfig(seeds=list(SPREAD), starts=SPREAD_STARTS)

    def study(name, leader, planners, starts=HARD, conditions=None, spread_=None):
        return StudyConfig(name=name, world=W, leader=leader,
                           planners=planner_configs(planners), starts=starts,
                           spread=spread_ or SpreadConfig(),
                           conditions=conditions or [ConditionConfig("nominal")], models=models,
                           guidance=GUIDANCE, out=str(root / "runs" / name))

    return {
        "random_starts": study("random_starts", PAPER_LEADER, PLANNERS, spread_=spread),
        "random_starts_geodesic": study("random_starts_geodesic", GEODESIC_LEADER,
                                        ("koopman", "model_based")),
        "random_starts_lead": study("random_starts_lead", LEAD_LEADER, (*PLANNERS, NO_MODEL),
                                    spread_=spread),
        "random_starts_lead_paper_like": study("random_starts_lead_paper_like", LEAD_LEADER,
                                               (*PLANNERS, NO_MODEL), starts=PAPER_LIKE),
        "no_guidance": study("no_guidance", PAPER_LEADER, (),
                             conditions=[ConditionConfig("alone", alone=True)]),
        "robustness": study("robustness", PAPER_LEADER, ("koopman", "model_based"),
                            starts=ROBUST_STARTS, conditions=CONDITIONS),
        "robustness_lead": study("robustness_lead", LEAD_LEADER,
                                 ("koopman", "model_based", NO_MODEL), starts=ROBUST_STARTS,
                                 conditions=CONDITIONS),
    }


def cluttered_configs(root: Path) -> dict[str, StudyConfig]:
    """The cluttered world's two lead studies (runs/cluttered/<study>, named <study>_cluttered,
    their models under models_cluttered), shaped like the pipeline's stages; the synthetic
    runs are drawn in the paper's world all the same."""
    base = study_configs(root)
    out = {}
    for name in ("random_starts_lead", "random_starts_lead_paper_like"):
        cfg = base[name]
        out[name] = dataclasses.replace(
            cfg, name=f"{name}_cluttered", out=str(root / "runs" / "cluttered" / name),
            models=dataclasses.replace(cfg.models, dir=str(root / "models_cluttered")))
    return out


# ---------------------------------------------------------------------------- synthetic runs
def _states(pos: np.ndarray, theta0: float, fixed: bool = False) -> np.ndarray:
    """States (K+1, 4) along positions (K+1, 2): heading along the motion (kept while
    standing), or theta0 throughout."""
    th = np.full(len(pos), theta0)
    if not fixed:
        for k in range(1, len(pos)):
            d = pos[k] - pos[k - 1]
            th[k] = np.arctan2(d[1], d[0]) if np.hypot(*d) > 1e-9 else th[k - 1]
    return heading_state(pos[:, 0], pos[:, 1], th)


def _line(p0, p1, k: int) -> np.ndarray:
    return np.asarray(p0) + np.linspace(0, 1, k + 1)[:, None] * (np.asarray(p1) - p0)


def synthetic_run(kind: str, leader0, follower0, rng: np.random.Generator, study: str,
                  planner: str) -> GuidanceRun:
    """A run of ``MAX_STEPS`` steps at most whose trajectory ``classify_run`` calls ``kind``
    (reached, standstill, pinned, near_miss, wandering, collision)."""
    target = np.asarray(W.target)
    p0 = np.asarray(follower0[:2], dtype=float)
    away = (p0 - target) / np.linalg.norm(p0 - target)
    k = MAX_STEPS
    wiggle = 0.1 * np.stack([np.sin(np.arange(k + 1)), np.cos(np.arange(k + 1))], axis=1)
    if kind == "reached":
        k = int(rng.integers(20, MAX_STEPS))
        pos = _line(p0, target + 0.4 * away, k)
    elif kind == "standstill":
        half = k // 2
        pos = np.concatenate([_line(p0, p0 - 0.5 * away, half), np.repeat(
            (p0 - 0.5 * away)[None], k - half, axis=0)])
    elif kind == "pinned":
        half = k // 2
        pos = np.concatenate([_line(p0, PIN, half), np.repeat(np.asarray(PIN)[None], k - half,
                                                             axis=0)])
    elif kind == "near_miss":
        pos = _line(p0, target + 0.8 * away, k) + np.linspace(0, 1, k + 1)[:, None] * wiggle
    elif kind == "wandering":
        pos = _line(p0, p0 + 1.0 * away, k) + wiggle
    elif kind == "collision":
        k = int(rng.integers(5, MAX_STEPS))
        pos = _line(p0, p0 - 0.3 * away, k)
    else:
        raise ValueError(kind)
    alone = planner == "none"
    xf = _states(pos, float(follower0[2]), fixed=alone)
    xl = xf.copy()
    xl[:, :2] += np.asarray(leader0[:2]) - p0
    lead = "lead" in study
    v = rng.uniform(0.8, 1.6, k) if lead else rng.uniform(0.4, 1.2, k)
    ul = np.stack([v, rng.uniform(-0.5, 0.5, k)], axis=1)
    if kind == "standstill" or alone:
        ul[k // 2:] = 0.0
    scale = {"nn": 15.0, "model_based": 3.0}.get(planner, 1.0) * (5.0 if lead else 1.0)
    reason = {"reached": "reached", "collision": "collision_follower"}.get(kind, "max_steps")
    return GuidanceRun(xl, xf, ul, np.zeros((k, 2)),
                       1e-3 * scale * rng.lognormal(0.0, 0.3, k), np.ones(k, dtype=int),
                       np.full(k, "ok"), np.zeros(k, dtype=bool), reason)


def write_study_outputs(cfg: StudyConfig, index: int) -> None:
    """One study folder, as ``pipeline.studies`` writes it, from synthetic runs."""
    world, leader = cfg.world, cfg.leader
    planners = sorted({*cfg.planners, "none"})
    conditions = [c.name for c in cfg.conditions]
    rows = []
    for job in make_jobs(cfg):
        rng = np.random.default_rng([index, planners.index(job.planner), job.start,
                                     job.model_seed + 1 if job.model_seed is not None else 0,
                                     conditions.index(job.condition)])
        kind = KINDS[rng.choice(len(KINDS), p=ODDS[cfg.name])]
        if kind == "error":
            rows.append(error_row(job, "RuntimeError: synthetic failure", 0.1))
        else:
            run = synthetic_run(kind, job.leader0, job.follower0, rng, cfg.name, job.planner)
            rows.append(result_row(job, run, world, leader, 0.1))
    write_study(cfg.out, rows, study_settings(cfg), cfg.name)


def write_guide_outputs(root: Path) -> None:
    """runs/guide/<planner>/<leader>/<start>/, as stages/guide.py writes them."""
    world = W
    leaders = {"paper": PAPER_LEADER, "geodesic": GEODESIC_LEADER, "lead": LEAD_LEADER}
    for li, (name, leader) in enumerate(leaders.items()):
        for pi, planner in enumerate(PLANNERS):
            pcfg = planner_configs([planner])[planner]
            for si, (start, (xl0, xf0)) in enumerate(STARTS.items()):
                kind = GUIDE[name][planner].split()[si]
                rng = np.random.default_rng([li, pi, si])
                run = synthetic_run(kind, xl0, xf0, rng, name, planner)
                cfg = GuideConfig(world=world, leader=leader, planner=pcfg,
                                  start=StartConfig(start, list(xl0), list(xf0)),
                                  model=ModelConfig(f"models/{planner}/n{N_MODELS}/s{SEED}"),
                                  guidance=GUIDANCE, out="unused")
                summary = summarize(run, world, leader) | {
                    "planner": planner, "start": start, "leader": name,
                    "solver": "lead" if leader.uses_lead else pcfg.solver.name,
                    "build_seconds": 0.1, "mlflow_run_id": f"run-{li}{pi}{si}"}
                out = root / "runs" / "guide" / planner / name / start
                out.mkdir(parents=True)
                save_npz(out / "trajectory.npz", {
                    "xl": run.xl, "xf": run.xf, "ul": run.ul, "uf": run.uf,
                    "solve_time": run.solve_time, "iterations": run.iterations,
                    "status": run.status, "fallback": run.fallback})
                (out / "summary.json").write_text(json.dumps(summary, indent=2,
                                                             sort_keys=True) + "\n")
                (out / "config.json").write_text(settings_text(guide_settings(cfg)))


# ---------------------------------------------------------------------------- tables, metrics
LEARNERS = ("koopman", "nn", "dmd", "edmdc")
SIZES = (200, 400, N_MODELS)
LOSSES = {"koopman": "state-space rollout loss", "nn": "one-step squared error",
          "dmd": "lifted loss, nz = 4", "edmdc": "lifted loss, fixed features",
          "koopman_paper": "lifted loss (paper)"}


def write_tables_and_metrics(root: Path, rng: np.random.Generator) -> None:
    """reports/tables/{table1,spectrum}.csv and metrics/prediction_*.csv, ablation.csv."""
    tables, metrics = root / "reports" / "tables", root / "metrics"
    tables.mkdir(parents=True)
    metrics.mkdir(parents=True)
    stats = ["train_loss", "test_loss", "lifted_train", "lifted_test", "err_pos_10",
             "err_head_10", "train_seconds", "h_scale", "h_nonaffine", "spectral_radius"]
    rows = []
    for learner in (*LEARNERS, "koopman_paper"):
        for n in (SIZES if learner != "koopman_paper" else (N_MODELS,)):
            row = {"learner": learner, "n": n, "seeds": 3, "loss": LOSSES[learner]}
            for s in stats:
                row[f"{s}_mean"], row[f"{s}_std"] = rng.uniform(0.02, 0.03), rng.uniform(0, 1e-3)
            rows.append(row)
    pd.DataFrame(rows).to_csv(tables / "table1.csv", index=False)
    pd.DataFrame([{"learner": "koopman", "n": N_MODELS, "seed": s, "index": i,
                   "real": m, "imag": 0.0, "modulus": m}
                  for s in range(3) for i, m in enumerate(np.linspace(1.0, 0.5, 8))]
                 ).to_csv(tables / "spectrum.csv", index=False)
    growth = {"koopman": 0.05, "nn": 0.03, "dmd": 0.06, "edmdc": 0.055}
    steps, models, single = [], [], []
    for learner, n in ((lr, n) for lr in LEARNERS for n in SIZES):
        for k in range(1, 31):
            m = growth[learner] * k
            steps.append({"learner": learner, "n": n, "k": k, "seeds": 3, "pos_mean": m,
                          "pos_std": 0.01, "pos_lo": 0.95 * m, "pos_hi": 1.05 * m,
                          "head_mean": m, "head_std": 0.01, "head_lo": 0.9 * m,
                          "head_hi": 1.1 * m})
        for seed in range(3):
            row = {"learner": learner, "n": n, "seed": seed,
                   "folder": f"models/{learner}/n{n}/s{seed}"}
            row |= {f"pos_{k}": growth[learner] * k for k in range(1, 31)}
            row |= {f"head_{k}": growth[learner] * k for k in range(1, 31)}
            row |= {"paper_state": 10 * growth[learner] + rng.uniform(0, 0.01),
                    "paper_pos": 0.4, "paper_head": 0.1}
            models.append(row)
            single += [{"learner": learner, "n": n, "seed": seed, "k": k, "position": 0.1 * k,
                        "heading": 0.05 * k, "state": 0.12 * k} for k in range(1, 11)]
    pd.DataFrame(steps).to_csv(metrics / "prediction_steps.csv", index=False)
    pd.DataFrame(models).to_csv(metrics / "prediction_models.csv", index=False)
    pd.DataFrame(single).to_csv(metrics / "prediction_single.csv", index=False)
    ab = [{"learner": lr, "n": N_MODELS, "seeds": 3} | {
        f"{s}_{m}": rng.uniform(0, 1) for s in ("err_pos_1", "err_pos_10", "err_pos_30",
                                                "err_head_10", "lifted_test", "train_seconds",
                                                "spectral_radius", "h_scale")
        for m in ("mean", "std")} for lr in ("koopman", "koopman_paper")]
    pd.DataFrame(ab).to_csv(metrics / "ablation.csv", index=False)


def write_calibration_outputs(runs: Path, rng: np.random.Generator) -> None:
    """<runs>/calibrate/<learner>/calibration.json for every learner, from the stage's own
    ``conformal.calibrate`` and ``conformal.report`` on synthetic k-step errors (40 runs of 30
    steps per set, errors growing with k at a learner's own rate)."""
    from stackguide.analysis import conformal

    cfg = conformal.CalibrateConfig(delta=0.1)
    for j, learner in enumerate(LEARNERS):
        sets = {name: [conformal.RunErrors(name, i, "hard", "reached", 30, (0.05 + 0.01 * j)
                                           * np.arange(1, cfg.horizon + 1)
                                           * rng.exponential(1.0, (30, cfg.horizon)))
                       for i in range(40)] for name in ("calibration", "coverage")}
        result = conformal.calibrate(sets, cfg.delta, cfg.horizon)
        folder = runs / "calibrate" / learner
        folder.mkdir(parents=True)
        (folder / "calibration.json").write_text(json.dumps(conformal.report(
            cfg, result, sets, {"learner": learner}, 1.0)))


BENCH_RANDOM = 5  # the timing stage's random starts, after A, B, C
# median plan() time [ms] of each planner under each problem (lognormal steps around it)
BENCH_MS = {"paper": {"koopman": 0.4, "nn": 4.0, "dmd": 0.5, "edmdc": 0.45, "model_based": 1.0},
            "geodesic": {"koopman": 0.9, "nn": 6.0, "dmd": 1.0, "edmdc": 0.95,
                         "model_based": 2.0},
            "lead": {"koopman": 2.0, "nn": 5.0, "dmd": 2.1, "edmdc": 2.2, "model_based": 9.0,
                     NO_MODEL: 0.3}}


def write_bench_outputs(metrics: Path, rng: np.random.Generator) -> None:
    """metrics/bench_steps.csv and metrics/bench.json as stage bench writes them: synthetic
    per-step times (lognormal, sigma 0.3, around ``BENCH_MS``; 20-40 steps a run, a failed
    step now and then) summarised by the stage's own ``bench.timing.summarize``."""
    from stackguide.base.io import write_json
    from stackguide.bench.timing import BenchConfig, summarize

    cfg = BenchConfig(world=W, problems={"paper": PAPER_LEADER, "geodesic": GEODESIC_LEADER,
                                         "lead": LEAD_LEADER},
                      planners=planner_configs((*PLANNERS, NO_MODEL)), named=list(STARTS),
                      random=dataclasses.replace(HARD, count=BENCH_RANDOM, seed=9))
    starts = [*STARTS, *(f"r{i}" for i in range(BENCH_RANDOM))]
    rows, order = [], 0
    for start in starts:
        for problem, planner in cfg.pairs():
            k = int(rng.integers(20, 41))
            ms = BENCH_MS[problem][planner] * rng.lognormal(0.0, 0.3, k)
            failed = rng.random(k) < 0.03
            reason = "reached" if rng.random() < 0.8 else "max_steps"
            rows += [{"order": order, "start": start, "problem": problem, "planner": planner,
                      "step": i, "plan_ms": round(ms[i], 6), "solver_ms": round(0.8 * ms[i], 6),
                      "status": "fail_shifted" if failed[i] else "ok", "reason": reason}
                     for i in range(k)]
            order += 1
    machine = {"cores": 2, "threads": {"torch": 1, "blas": 1}, "processor": "x86_64",
               "python": "3.11",
               "load_before": [0.5, 0.4, 0.3], "load_after": [0.7, 0.5, 0.3], "seconds": 12.0}
    pd.DataFrame(rows).to_csv(metrics / "bench_steps.csv", index=False, float_format="%.6f")
    write_json(metrics / "bench.json", summarize(cfg, rows, machine))


# ---------------------------------------------------------------------------- several followers
GROUP_SIZES = {"k1": 1, "k2": 2, "k4": 4}  # not the shipped 1, 2, 3, 5
GROUP_KINDS = ("reached", "straggler_lost", "max_steps", "collision")
GROUP_ODDS = {1: (0.7, 0.0, 0.2, 0.1), 2: (0.5, 0.2, 0.2, 0.1), 4: (0.3, 0.4, 0.2, 0.1)}
GROUP_GUIDANCE = GuidanceConfig(max_steps=MAX_STEPS, reach_radius=REACH, steps_per_follower=11)


def multi_follower_config(root: Path) -> StudyConfig:
    """The group study, shaped like conf/multi_follower.yaml with non-default settings."""
    return StudyConfig(
        name="multi_follower", world=W, leader=LEAD_LEADER,
        planners=planner_configs((*PLANNERS, NO_MODEL)) | {
            "herding": PlannerConfig("herding", "herding", "")},
        starts=StartsConfig(kind="group", count=ROBUST_COUNT, seed=5, leader_radius=2.4,
                            min_apart=0.6, min_goal_distance=2.5),
        conditions=[ConditionConfig(name, followers=k) for name, k in GROUP_SIZES.items()],
        models=ModelsConfig(dir=str(root / "models"), n=N_MODELS, seed=SEED),
        guidance=GROUP_GUIDANCE, out=str(root / "runs" / "multi_follower"))


def synthetic_group_run(kind: str, leader0, followers0, k: int, max_steps: int,
                        rng: np.random.Generator) -> GuidanceRun:
    """A run of k followers (one follower's states (K+1, 4) when k = 1) whose trajectory
    ``classify_group_run`` calls ``kind`` (``GROUP_KINDS``): every follower walks home, all but
    the last walk home while he stays, or all stay out."""
    target = np.asarray(W.target)
    starts = np.asarray(followers0, dtype=float).reshape(k, 3)
    steps = int(rng.integers(20, max_steps)) if kind in ("reached", "collision") else max_steps
    xf = np.empty((steps + 1, k, 4))
    for i, (x, y, th) in enumerate(starts):
        p0 = np.array([x, y])
        away = (p0 - target) / np.linalg.norm(p0 - target)
        home = kind == "reached" or (kind == "straggler_lost" and i < k - 1)
        end = target + 0.3 * away if home else p0 - 0.2 * away
        xf[:, i] = _states(_line(p0, end, steps), float(th))
    xl = xf[:, 0].copy()
    xl[:, :2] += np.asarray(leader0[:2]) - starts[0, :2]
    ul = np.stack([rng.uniform(0.8, 1.6, steps), rng.uniform(-0.5, 0.5, steps)], axis=1)
    reason = {"reached": "reached", "collision": "collision_follower"}.get(kind, "max_steps")
    hit = f"follower {k - 1}: obstacle 2 between samples" if kind == "collision" else ""
    return GuidanceRun(xl, xf if k > 1 else xf[:, 0], ul, np.zeros((steps, *xf.shape[1:-1], 2)),
                       1e-3 * (1.0 + k) * rng.lognormal(0.0, 0.3, steps),
                       np.ones(steps, dtype=int), np.full(steps, "ok"),
                       np.zeros(steps, dtype=bool), reason, hit)


def write_multi_follower_outputs(cfg: StudyConfig) -> None:
    """runs/multi_follower/, as ``pipeline.studies`` writes it, from synthetic group runs."""
    rows = []
    names = sorted(cfg.planners)
    for job in make_jobs(cfg):
        rng = np.random.default_rng([11, names.index(job.planner), job.start, job.followers])
        kind = GROUP_KINDS[rng.choice(len(GROUP_KINDS), p=GROUP_ODDS[job.followers])]
        if job.followers == 1 and kind == "straggler_lost":
            kind = "max_steps"
        run = synthetic_group_run(kind, job.leader0, job.follower0, job.followers,
                                  job.max_steps, rng)
        rows.append(result_row(job, run, cfg.world, cfg.leader, 0.1))
    write_study(cfg.out, rows, study_settings(cfg), cfg.name)


def peer_configs(root: Path) -> dict[tuple[str, int], StudyConfig]:
    """The MPPI peer's cells (stage peer_mppi): per start set (the lead studies' pairs) and K,
    a study of koopman and model_based under leader=mppi with non-default knobs."""
    models = ModelsConfig(dir=str(root / "models"), n=N_MODELS, seed=SEED)
    return {(kind, k): StudyConfig(
        name="peer_mppi", world=W, planners=planner_configs(("koopman", "model_based")),
        leader=dataclasses.replace(LEAD_LEADER, name="mppi", problem="mppi", mppi=MppiSpec(
            samples=k, temperature=0.02, noise_v=1.1, noise_w=0.9)),
        starts=starts, conditions=[ConditionConfig("nominal")], models=models,
        guidance=GUIDANCE, out=str(root / "runs" / "peer_mppi" / kind / f"k{k}"))
        for kind, starts in (("hard", HARD), ("paper_like", PAPER_LIKE)) for k in PEER_SAMPLES}


def write_all(root: Path) -> dict[str, StudyConfig]:
    """Every input of the report under ``root``; returns the studies' configs."""
    write_tables_and_metrics(root, np.random.default_rng(0))
    write_bench_outputs(root / "metrics", np.random.default_rng(3))
    write_calibration_outputs(root / "runs", np.random.default_rng(1))
    write_calibration_outputs(root / "runs" / "cluttered", np.random.default_rng(2))
    write_guide_outputs(root)
    configs = study_configs(root)
    for i, cfg in enumerate([*configs.values(), *cluttered_configs(root).values()]):
        write_study_outputs(cfg, i)
    write_multi_follower_outputs(multi_follower_config(root))
    for i, cfg in enumerate(peer_configs(root).values()):
        write_study_outputs(cfg, 100 + i)
    return configs
