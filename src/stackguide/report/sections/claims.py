"""Section "The paper's claims", on metrics/ (the timing stage's included), Table 1,
runs/guide/*/paper/, runs/no_guidance/."""

from __future__ import annotations

import numpy as np

from stackguide.report import claims as cl
from stackguide.report.document import Heading, Table
from stackguide.report.inputs import LEARNERS, NO_GUIDANCE, Inputs, ReportConfig
from stackguide.report.sections.common import (
    bench_medians,
    bench_starts,
    guide_setting,
    max_heading_change,
)


def section(inp: Inputs, cfg: ReportConfig) -> tuple[list, dict]:
    """Each of the paper's claims (``stackguide.report.claims``) on the numbers of the outputs:
    the table, and the numbers (the verdicts and Koopman's planning time over the baseline's,
    from the timing stage: pooled with its interval, and from the detail start alone)."""
    d = cfg.detail_start
    steps = inp.bench_steps
    paper = steps[(steps.problem == "paper") & (steps.start == d)]
    detail = {p: float(np.median(paper[paper.planner == p].plan_ms)) for p in cfg.planners}
    judged = _judged(inp, cfg, detail)
    ratio = inp.bench["over_baseline"]["paper"]["koopman"]
    numbers = {"claims": {c.claim: c.verdict for c in judged},
               "planning_ratio": {"pooled": ratio["ratio"], "pooled_lo": ratio["lo"],
                                  "pooled_hi": ratio["hi"],
                                  d: detail["koopman"] / detail["model_based"]}}
    blocks = [Heading("The paper's claims"),
              Table(["claim", "paper", "ours", "rule", "verdict"],
                    [[c.claim, c.paper, c.ours, c.rule, f"**{c.verdict}**"] for c in judged])]
    return blocks, numbers


def _judged(inp: Inputs, cfg: ReportConfig, detail: dict[str, float]) -> list[cl.Claim]:
    """The claims; ``detail``: each planner's median planning time [ms] under the paper's
    problem from the detail start (the timing stage's)."""
    n_max = inp.n_max
    pm = inp.per_model[inp.per_model.n == n_max]
    e10 = {lr: pm[pm.learner == lr].paper_state.mean() for lr in LEARNERS}
    st = inp.steps[inp.steps.n == n_max]
    early = {lr: st[(st.learner == lr) & (st.k <= cl.PAPER_EARLY_STEPS)].pos_mean.mean()
             for lr in LEARNERS}
    late = {lr: st[(st.learner == lr) & (st.k > cl.PAPER_EARLY_STEPS)
                   & (st.k <= cl.PAPER_HORIZON)].pos_mean.mean() for lr in LEARNERS}
    t1 = inp.table1[inp.table1.learner == "koopman"]
    g = inp.guide["paper"]
    reached = {p: [s for s in cfg.starts if g[(p, s)]["summary"]["success"]]
               for p in cfg.planners}
    fails = {p: [s for s in cfg.starts if s not in reached[p]] for p in ("nn", "dmd",
                                                                          "model_based")}
    d = cfg.detail_start
    ng = inp.studies[NO_GUIDANCE]
    alone = ng["summary"].iloc[0]
    return [
        cl.koopman_best_over_10(e10, n_max),
        cl.nn_best_early(early, late),
        cl.koopman_training_stable(dict(zip(t1.n, t1.lifted_train_mean, strict=True))),
        cl.koopman_reaches_all(reached["koopman"], cfg.starts,
                               guide_setting(g, "guidance", "reach_radius")),
        cl.nn_fails_b_dmd_twice(fails, guide_setting(g, "leader", "horizon")),
        cl.koopman_half_time(inp.bench["over_baseline"]["paper"]["koopman"],
                             bench_medians(inp.bench, "paper", ["koopman", "model_based"]),
                             detail, bench_starts(inp.bench), d, cfg.speedup_rule),
        cl.baseline_lowest_cost({p: g[(p, d)]["summary"]["control_cost"] for p in cfg.planners},
                                [p for p in cfg.planners if g[(p, d)]["summary"]["success"]], d),
        cl.follower_alone_fails(int(alone.successes), int(alone.runs), float(alone.success_lo),
                                float(alone.success_hi), max_heading_change(ng["traj"]["xf"]),
                                float(ng["settings"]["follower"]["r"][1])),
    ]
