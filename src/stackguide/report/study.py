"""The study's report, built from the stage outputs only: our lead planner (the headline) and why
the paper's leader problem fails, each of the paper's claims with a verdict, Table 1, Fig. 3-5,
the guidance outcomes and the beyond-the-paper studies.

Every number in the report comes from a file another stage wrote (listed in ``Inputs``), and so
does every setting it prints (steps, radii, start sets, model seeds, conditions, horizons): each
guide run and study carries its resolved settings in ``config.json`` (``stackguide.base.settings``).
The report also writes ``numbers.json``, the headline numbers it printed, so tests and
``dvc metrics`` can check them against their sources.
"""

from __future__ import annotations

import itertools
import json
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from stackguide.base.errors import require
from stackguide.base.io import check_output
from stackguide.base.settings import load_settings
from stackguide.plots.figures import animation_frames, draw_world, guidance_grid
from stackguide.report import claims as cl
from stackguide.report.document import Bullets, Code, Document, Heading, Paragraph, Table
from stackguide.report.document import Figure as FigureBlock
from stackguide.report.formatting import (
    diag,
    mean_ci,
    mean_std,
    num,
    pct,
    percent,
    seeds_text,
    values,
    words,
)
from stackguide.report.sections import model_buys
from stackguide.sim.world import World

LEARNERS = ("koopman", "nn", "dmd", "edmdc")
PAPER_RS, GEODESIC_RS = "random_starts", "random_starts_geodesic"
LEAD_RS, LEAD_PAPER_LIKE = "random_starts_lead", "random_starts_lead_paper_like"
NO_GUIDANCE, ROBUST, ROBUST_LEAD = "no_guidance", "robustness", "robustness_lead"
STUDIES = (PAPER_RS, GEODESIC_RS, NO_GUIDANCE, ROBUST, LEAD_RS, LEAD_PAPER_LIKE, ROBUST_LEAD)
CLUTTERED = "cluttered"  # runs/cluttered/: our cluttered world's bounds and lead studies
CLUTTERED_STUDIES = (LEAD_RS, LEAD_PAPER_LIKE)
TRAJECTORY_STUDIES = (PAPER_RS, NO_GUIDANCE, LEAD_RS)  # the ones it measures
LEADERS = ("paper", "geodesic", "lead")
# the random-start studies compared in the lead section, with their labels
RATE_STUDIES = ((LEAD_RS, "ours, hard starts"), (LEAD_PAPER_LIKE, "ours, paper-like starts"),
                (PAPER_RS, "paper's problem, hard starts"),
                (GEODESIC_RS, "geodesic, hard starts"))
STUCK = ("standstill", "pinned")  # the failure kinds of a pair that stopped moving
COLOURS = {"koopman": "tab:blue", "nn": "tab:orange", "dmd": "tab:green", "edmdc": "tab:purple",
           "model_based": "tab:red", "koopman_paper": "tab:gray", "no_model": "tab:brown"}


@dataclass
class GifConfig:
    planner: str = "koopman"
    start: str = "A"


@dataclass
class ReportConfig:
    """Stage `report` (conf/report.yaml): where the inputs are and what to show."""

    world: World = field(default_factory=World)
    profile: str = "full"
    tables: str = "reports/tables"
    metrics: str = "metrics"
    runs: str = "runs"
    planners: list[str] = field(default_factory=lambda: [*LEARNERS, "model_based"])
    starts: list[str] = field(default_factory=lambda: ["A", "B", "C"])
    # leader problems (conf/leader/<name>): the paper's first (judged against its claims), then
    # ours: geodesic (the target term along the shortest free path) and lead (the headline)
    leaders: list[str] = field(default_factory=lambda: list(LEADERS))
    detail_start: str = "C"  # the paper's Fig. 5 start
    speedup_rule: float = 0.5  # Koopman's median planning time at most this x the baseline's
    gif: GifConfig = field(default_factory=GifConfig)
    out: str = "reports"

    def validate(self) -> None:
        self.world.check()
        require(self.detail_start in self.starts, "detail_start", self.detail_start,
                f"one of starts={list(self.starts)}")
        require(0 < self.speedup_rule <= 1, "speedup_rule", self.speedup_rule, "in (0, 1]")
        require("koopman" in self.planners and "model_based" in self.planners, "planners",
                list(self.planners), "a list including koopman and model_based")
        require(len(self.leaders) >= 1 and self.leaders[0] == "paper"
                and set(LEADERS) <= set(self.leaders), "leaders", list(self.leaders),
                f"a list starting with paper (the paper's leader problem) and holding "
                f"{', '.join(LEADERS)}")
        check_output(str(Path(self.out) / "study.md"), "out")


# ---------------------------------------------------------------------------- inputs
@dataclass
class Inputs:
    """Everything the report reads, loaded once."""

    table1: pd.DataFrame
    spectrum: pd.DataFrame
    steps: pd.DataFrame  # evaluate: per learner, n, k over seeds
    per_model: pd.DataFrame  # evaluate: one row per model
    single: pd.DataFrame  # evaluate: one trajectory step by step
    # leader -> (planner, start) -> {"summary": dict, "traj": dict of arrays, "settings": dict}
    guide: dict
    # name -> {"summary", "results": DataFrame, "settings": dict, "traj": arrays or None}
    studies: dict
    ablation: pd.DataFrame
    bounds: dict  # world label -> learner -> its calibration.json (stage calibrate)
    cluttered: dict  # name -> {"results": DataFrame, "settings": dict}: runs/cluttered/<name>

    @classmethod
    def load(cls, cfg: ReportConfig) -> Inputs:
        tables, metrics, runs = Path(cfg.tables), Path(cfg.metrics), Path(cfg.runs)
        guide: dict = {leader: {} for leader in cfg.leaders}
        for leader, planner, start in itertools.product(cfg.leaders, cfg.planners, cfg.starts):
            folder = runs / "guide" / planner / leader / start
            guide[leader][(planner, start)] = {
                "summary": json.loads((folder / "summary.json").read_text()),
                "traj": _load_npz(folder / "trajectory.npz"),
                "settings": load_settings(folder)}
        studies = {name: {"summary": pd.read_csv(runs / name / "summary.csv"),
                          "results": pd.read_csv(runs / name / "results.csv"),
                          "settings": load_settings(runs / name),
                          "traj": (_load_npz(runs / name / "trajectories.npz")
                                   if name in TRAJECTORY_STUDIES else None)}
                   for name in STUDIES}
        return cls(pd.read_csv(tables / "table1.csv"), pd.read_csv(tables / "spectrum.csv"),
                   pd.read_csv(metrics / "prediction_steps.csv"),
                   pd.read_csv(metrics / "prediction_models.csv"),
                   pd.read_csv(metrics / "prediction_single.csv"), guide, studies,
                   pd.read_csv(metrics / "ablation.csv"),
                   {world: {learner: json.loads((folder / "calibrate" / learner
                                                 / "calibration.json").read_text())
                            for learner in cfg.planners if learner in LEARNERS}
                    for world, folder in (("paper world", runs),
                                          ("cluttered world", runs / CLUTTERED))},
                   {name: {"results": pd.read_csv(runs / CLUTTERED / name / "results.csv"),
                           "settings": load_settings(runs / CLUTTERED / name)}
                    for name in CLUTTERED_STUDIES})


def _load_npz(path: Path) -> dict:
    with np.load(path) as z:
        return {k: z[k] for k in z.files}


# ---------------------------------------------------------------------------- settings
def guide_setting(runs: dict, *keys: str) -> Any:
    """The setting at ``keys`` (e.g. "guidance", "max_steps") shared by every run of one
    leader problem (``Inputs.guide[leader]``); ValueError if the runs disagree."""
    found = []
    for v in runs.values():
        x = v["settings"]
        for k in keys:
            x = x[k]
        found.append(x)
    if any(x != found[0] for x in found):
        raise ValueError(f"the guide runs disagree on {'.'.join(keys)}: {found}")
    return found[0]


_MODEL_PATH = re.compile(r"n(\d+)[/\\]s(\d+)[/\\]?$")


def model_label(runs: dict) -> str:
    """Which models the learned planners of one leader problem used, from their settings'
    model.path (``.../n<N>/s<seed>``): 'the seed-0 models at N = 10000'."""
    found = set()
    for v in runs.values():
        path = v["settings"].get("model", {}).get("path")
        if path:
            m = _MODEL_PATH.search(path)
            found.add((int(m.group(1)), int(m.group(2))) if m else path)
    if len(found) == 1 and isinstance(next(iter(found)), tuple):
        n, seed = next(iter(found))
        return f"the seed-{seed} models at N = {n}"
    return "the models " + ", ".join(f"`{f}`" for f in sorted(map(str, found)))


def main_rows(df: pd.DataFrame, settings: dict, condition: str | None = None) -> pd.DataFrame:
    """The rows (results or summary cells) of a study's ``condition`` (default: its first)
    with its main model seed (models.seed) or none (-1: the model-based planner)."""
    condition = settings["conditions"][0]["name"] if condition is None else condition
    seed = settings["models"]["seed"]
    return df[(df.condition == condition) & df.model_seed.isin([seed, -1])]


def starts_text(starts: dict) -> str:
    """How a study's start pairs were drawn, from its starts settings."""
    if starts["kind"] == "paper_like":
        lo, hi = starts["leader_distance"]
        leader = (f"the leader {lo:g} to {hi:g} from the follower, her heading within "
                  f"{starts['heading_offset_deg']:g} degrees of her bearing to the destination")
    else:
        leader = (f"the leader within {starts['leader_radius']:g} of the follower, both "
                  "headings uniform")
    return (f"{starts['count']} random valid start pairs ({leader}; the follower at least "
            f"{starts['min_goal_distance']:g} from the destination)")


def conditions_text(conditions: list[dict]) -> str:
    """What each condition of a study does to the true follower, from its settings."""
    parts = []
    for c in conditions:
        if c.get("alone"):
            what = "the follower alone, the leader standing still"
        elif c["weight_range"]:
            what = (f"his weights Q1, Q2, Q3, R each scaled by a factor drawn uniformly in "
                    f"{values(c['weight_range'])} per start")
        elif c["noise"] > 0:
            what = f"his position observed with Gaussian noise of std {c['noise']:g}"
        else:
            what = "the nominal follower"
        parts.append(f"`{c['name']}`: {what}")
    return "; ".join(parts)


def lead_text(leader: dict) -> str:
    """The lead planner's candidate family, rollout and score, from its leader settings."""
    lead = leader["lead"]
    g, o = lead["gaps"], lead["offsets"]
    return (f"each step she rolls out {len(g)} x {len(o)} = {len(g) * len(o)} closed-loop lead "
            f"policies (she leads {values(g)} m ahead of him along his shortest path, her "
            f"heading target his descent direction turned by {values(o)} rad) for "
            f"{lead['horizon']} steps against her model of the follower, scores each by the "
            f"follower's geodesic distance to the destination ({lead['path_weight']:g} x its "
            f"sum over the rollout + {lead['terminal_weight']:g} x its last value) and applies "
            "the first control of the best")


# ---------------------------------------------------------------------------- measures
def solve_ms(runs: dict, planner: str, starts: list[str]) -> np.ndarray:
    """Planning time per step [ms] (K_total,) of one planner over the given starts."""
    return 1e3 * np.concatenate([runs[(planner, s)]["traj"]["solve_time"] for s in starts])


def start_geometry(xl0: np.ndarray, xf0: np.ndarray,
                   target: tuple[float, float]) -> tuple[np.ndarray, np.ndarray]:
    """Leader-follower distance (n,) and the leader's heading off her bearing to the target
    [degrees] (n,) of start states xl0, xf0 (n, 4) = [px, py, cos th, sin th]."""
    d = np.linalg.norm(xl0[:, :2] - xf0[:, :2], axis=1)
    to_goal = np.asarray(target, dtype=float) - xl0[:, :2]
    cos = np.einsum("ij,ij->i", to_goal, xl0[:, 2:4]) / (
        np.linalg.norm(to_goal, axis=1) * np.linalg.norm(xl0[:, 2:4], axis=1))
    return d, np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


def study_starts(study: dict) -> tuple[np.ndarray, np.ndarray]:
    """The start states (xl0, xf0), (n_starts, 4) each, of a study with trajectories: the
    first run of every start index (every run of one start has the same pair)."""
    first = study["results"].drop_duplicates("start").index.to_numpy()
    return study["traj"]["xl"][first, 0], study["traj"]["xf"][first, 0]


def max_heading_change(xf: np.ndarray) -> float:
    """The largest heading change [rad] of any run from its start, xf (runs, K+1, 4) padded
    with NaN."""
    th = np.arctan2(xf[..., 3], xf[..., 2])
    change = np.abs((th - th[:, :1] + np.pi) % (2 * np.pi) - np.pi)
    return float(np.nanmax(change)) if np.isfinite(change).any() else 0.0


def paired_costs(paper: pd.DataFrame, lead: pd.DataFrame) -> pd.DataFrame:
    """Runs of the same (planner, start, model_seed) in the two studies' results where both
    reached: columns planner, start, model_seed, control_cost_paper, control_cost_lead."""
    keys = ["planner", "start", "model_seed"]
    a = paper[paper.success.astype(bool)][[*keys, "control_cost"]]
    b = lead[lead.success.astype(bool)][[*keys, "control_cost"]]
    return a.merge(b, on=keys, suffixes=("_paper", "_lead"))


def failure_kinds(summary: pd.DataFrame) -> list[str]:
    """The failure kinds counted in a summary (its ``failure_<kind>`` columns, in order)."""
    return [c[len("failure_"):] for c in summary.columns if c.startswith("failure_")]


def success_radii(summary: pd.DataFrame) -> list[str]:
    """The radii of a summary's ``success_rate_r<radius>`` columns, as written there."""
    return [c[len("success_rate_r"):] for c in summary.columns
            if c.startswith("success_rate_r")]


def _rate(r: dict) -> dict:
    """successes, runs, rate and its Wilson 95% interval of a summary cell (a mapping)."""
    return {"successes": int(r["successes"]), "runs": int(r["runs"]),
            "rate": float(r["success_rate"]), "lo": float(r["success_lo"]),
            "hi": float(r["success_hi"])}


def _rate_cell(r: dict) -> str:
    return (f"{int(r['successes'])}/{int(r['runs'])} ({percent(r['success_rate'])}) "
            f"{pct(r['success_lo'], r['success_hi'])}")


def _records(df: pd.DataFrame) -> list[dict]:
    """A frame's rows as dicts (its columns need not be identifiers: success_rate_r0.5)."""
    return df.to_dict(orient="records")


def _by_planner(summary: pd.DataFrame, settings: dict, condition: str | None = None) -> dict:
    """planner -> its main cell (a summary row, as a dict) in a study's ``condition`` (default:
    its first)."""
    return {r["planner"]: r for r in _records(main_rows(summary, settings, condition))}


def with_study_only(planners: Sequence[str], *cells: dict) -> list[str]:
    """``planners`` (the guide runs' planners, in their order), then the planners that only the
    studies run (keys of ``cells``, e.g. the lead problem's no-model baseline), sorted."""
    extra = {p for c in cells for p in c} - set(planners)
    return [*planners, *sorted(extra)]


# ---------------------------------------------------------------------------- figures
def fig_prediction_bars(per_model: pd.DataFrame) -> Figure:
    """Fig. 3a: the error at step 10 of the paper's protocol (its test trajectories), mean over
    seeds with a 95% t-interval, per learner and data size."""
    from stackguide.analysis.prediction import mean_interval

    fig = Figure(figsize=(7, 3.6), layout="constrained")
    ax = fig.subplots()
    sizes = sorted(per_model.n.unique())
    learners = [lr for lr in LEARNERS if lr in set(per_model.learner)]
    width = 0.8 / len(learners)
    for i, learner in enumerate(learners):
        means, errs = [], []
        for n in sizes:
            v = per_model[(per_model.learner == learner) & (per_model.n == n)].paper_state
            mean, _, _, hi = mean_interval(v.to_numpy()) if len(v) else (np.nan,) * 4
            means.append(mean)
            errs.append(hi - mean)
        ax.bar(np.arange(len(sizes)) + (i - (len(learners) - 1) / 2) * width, means, width,
               yerr=errs, capsize=3, label=learner, color=COLOURS[learner])
    ax.set_xticks(np.arange(len(sizes)), [f"N = {n}" for n in sizes])
    ax.set_ylabel(f"state error at step {cl.PAPER_HORIZON}")
    ax.set_title(f"{cl.PAPER_HORIZON}-step prediction error, the paper's test trajectories "
                 "(95% CI over seeds)", fontsize=10)
    ax.legend(fontsize=8)
    return fig


def fig_single_trajectory(single: pd.DataFrame, n: int) -> Figure:
    """Fig. 3b: step-wise error along one test trajectory, the first seed's models at N = n."""
    fig = Figure(figsize=(5, 3.6), layout="constrained")
    ax = fig.subplots()
    seed = int(single.seed.min()) if len(single) else 0
    for learner in LEARNERS:
        s = single[(single.learner == learner) & (single.n == n) & (single.seed == seed)]
        if len(s):
            ax.plot(s.k, s.state, marker="o", label=learner, color=COLOURS[learner])
    ax.set_xlabel("prediction step k")
    ax.set_ylabel("state error")
    ax.set_title(f"One test trajectory, N = {n}, seed {seed}", fontsize=10)
    ax.legend(fontsize=8)
    return fig


def fig_error_by_step(steps: pd.DataFrame, n: int) -> Figure:
    """Position error against the prediction step over the whole test set, mean and 95% band
    over seeds, per learner at N = n."""
    fig = Figure(figsize=(6, 3.6), layout="constrained")
    ax = fig.subplots()
    for learner in LEARNERS:
        s = steps[(steps.learner == learner) & (steps.n == n)].sort_values("k")
        if len(s):
            ax.plot(s.k, s.pos_mean, label=learner, color=COLOURS[learner])
            ax.fill_between(s.k, s.pos_lo, s.pos_hi, alpha=0.25, color=COLOURS[learner])
    ax.set_xlabel("prediction step k")
    ax.set_ylabel("position error")
    ax.set_title(f"Open-loop position error, whole test set, N = {n}", fontsize=10)
    ax.legend(fontsize=8)
    return fig


def fig_planning(guide: dict, planners: list[str], start: str,
                 leader_r: Sequence[float]) -> Figure:
    """Fig. 5: planning time per step (a) and cumulative control cost (b) from one start."""
    fig = Figure(figsize=(10, 3.6), layout="constrained")
    ax_t, ax_c = fig.subplots(1, 2)
    r = np.asarray(leader_r)
    for planner in planners:
        traj = guide[(planner, start)]["traj"]
        ax_t.plot(1e3 * traj["solve_time"], label=planner, color=COLOURS[planner], lw=1)
        ax_c.plot(np.cumsum((traj["ul"] ** 2) @ r), label=planner, color=COLOURS[planner])
    ax_t.set_yscale("log")
    ax_t.set_xlabel("step")
    ax_t.set_ylabel("planning time per step [ms]")
    ax_t.set_title(f"(a) planning time, start {start}", fontsize=10)
    ax_c.set_xlabel("step")
    ax_c.set_ylabel("cumulative leader control cost")
    ax_c.set_title(f"(b) cumulative control cost, start {start}", fontsize=10)
    ax_t.legend(fontsize=8)
    return fig


def fig_random_outcomes(world: World, results: pd.DataFrame, trajectories: dict, planner: str,
                        seed: int, problem: str = "") -> Figure:
    """Follower start positions of a random-start study, coloured by the run's outcome
    (``planner`` with the models of ``seed``; ``problem`` names the leader problem)."""
    fig = Figure(figsize=(4.5, 4.5), layout="constrained")
    ax = fig.subplots()
    draw_world(ax, world, resolution=250)
    rows = results[(results.planner == planner) & (results.model_seed == seed)]
    colours = {"reached": "tab:green", "max_steps": "tab:orange"}
    for reason, g in rows.groupby("reason"):
        xf = trajectories["xf"][g.index.to_numpy(), 0]
        ax.plot(xf[:, 0], xf[:, 1], "o", ms=4, linestyle="none", label=reason,
                color=colours.get(reason, "tab:red"))
    ax.legend(fontsize=7, loc="lower right")
    ax.set_title(f"{planner}{f' ({problem})' if problem else ''}: follower starts by outcome",
                 fontsize=10)
    return fig


# ---------------------------------------------------------------------------- claims
def claims(inp: Inputs, cfg: ReportConfig, n_max: int) -> list[cl.Claim]:
    """Each of the paper's claims (``stackguide.report.claims``) on the numbers of the outputs."""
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
    pooled = {p: float(np.median(solve_ms(g, p, cfg.starts))) for p in cfg.planners}
    detail = {p: float(np.median(solve_ms(g, p, [d]))) for p in cfg.planners}
    ng = inp.studies[NO_GUIDANCE]
    alone = ng["summary"].iloc[0]
    return [
        cl.koopman_best_over_10(e10, n_max),
        cl.nn_best_early(early, late),
        cl.koopman_training_stable(dict(zip(t1.n, t1.lifted_train_mean, strict=True))),
        cl.koopman_reaches_all(reached["koopman"], cfg.starts,
                               guide_setting(g, "guidance", "reach_radius")),
        cl.nn_fails_b_dmd_twice(fails, guide_setting(g, "leader", "horizon")),
        cl.koopman_half_time(pooled, detail, cfg.starts, d, cfg.speedup_rule),
        cl.baseline_lowest_cost({p: g[(p, d)]["summary"]["control_cost"] for p in cfg.planners},
                                [p for p in cfg.planners if g[(p, d)]["summary"]["success"]], d),
        cl.follower_alone_fails(int(alone.successes), int(alone.runs), float(alone.success_lo),
                                float(alone.success_hi), max_heading_change(ng["traj"]["xf"]),
                                float(ng["settings"]["follower"]["r"][1])),
    ]


# ---------------------------------------------------------------------------- the lead section
def lead_section(inp: Inputs, cfg: ReportConfig, save: Callable[[Figure, str], str],
                 world: World) -> tuple[list, dict]:
    """Our lead planner against the paper's problem: blocks and numbers (the headline)."""
    lead, paper = inp.guide["lead"], inp.guide["paper"]
    st = inp.studies
    hard, like = st[LEAD_RS], st[LEAD_PAPER_LIKE]
    numbers: dict = {}
    blocks: list = [Heading("Headline (ours): a leader problem that guides")]
    max_steps = guide_setting(lead, "guidance", "max_steps")
    clamp = (", their predictions cut at the first obstacle crossing"
             if guide_setting(lead, "leader", "lead", "clamp") else "")
    blocks.append(Paragraph(
        "The paper's leader problem pulls the leader to the destination and hopes the follower "
        "follows (next section: why he often does not). Ours (`leader=lead`, "
        "conf/leader/lead.yaml) scores the follower's progress instead: "
        f"{lead_text(guide_setting(lead, 'leader'))}. Every planner keeps its follower model "
        f"(the learned ones theirs{clamp}; model_based the exact follower). Closed on the true "
        "follower, at most "
        f"{max_steps} steps; success is the follower within "
        f"{guide_setting(lead, 'guidance', 'reach_radius'):g} of the destination with no "
        f"collision; learned planners use {model_label(lead)}. Source: "
        "`runs/guide/<planner>/lead/` (stage `guide`, leader `lead`)."))
    blocks += [FigureBlock(save(guidance_grid(world, _paths(lead), cfg.planners, cfg.starts),
                                "guidance_lead.png"),
                           "Guidance with our lead planner, one row per planner"),
               _outcome_table(lead, cfg.planners, cfg.starts)]
    numbers["guide"] = _outcomes(lead, cfg.planners, cfg.starts)

    # --- random starts: both start sets, beside the paper's problem and the geodesic one
    same = hard["settings"]["starts"] == st[PAPER_RS]["settings"]["starts"]
    blocks.append(Paragraph(
        f"From random starts. Hard set: {starts_text(hard['settings']['starts'])}, "
        + ("the same pairs as the paper's problem's random-start study. " if same else
           "not the pairs of the paper's problem's random-start study. ")
        + f"Paper-like set: {starts_text(like['settings']['starts'])}. Success rates with "
        "Wilson 95% intervals, the main model seed of each learned planner; every run at most "
        f"{hard['settings']['guidance']['max_steps']} steps. Sources: "
        + ", ".join(f"`runs/{name}/`" for name, _ in RATE_STUDIES) + "."))
    cells = {name: _by_planner(st[name]["summary"], st[name]["settings"])
             for name, _ in RATE_STUDIES}
    rate_planners = with_study_only(cfg.planners, *cells.values())
    numbers["random_starts"] = {name: {p: _rate(r) for p, r in cells[name].items()}
                                for name, _ in RATE_STUDIES}
    blocks.append(Table(["planner", *(label for _, label in RATE_STUDIES)],
                        [[p, *(_rate_cell(cells[name][p]) if p in cells[name] else "-"
                               for name, _ in RATE_STUDIES)] for p in rate_planners],
                        caption="Reached / runs (rate) [Wilson 95% interval] from random starts"))
    spread = hard["settings"]["spread"]
    if spread["seeds"] and spread["starts"]:
        rows = []
        for p in cfg.planners:
            for seed in spread["seeds"]:
                row = [p, str(seed)]
                for name in (LEAD_RS, PAPER_RS):
                    s = st[name]["summary"]
                    c = s[(s.planner == p) & (s.model_seed == seed)]
                    row.append(_rate_cell(_records(c)[0]) if len(c) else "-")
                if row[2:] != ["-", "-"]:
                    rows.append(row)
        blocks.append(Table(["planner", "model seed", "ours, hard starts",
                             "paper's problem, hard starts"], rows,
                            caption=f"Other training seeds: the models of "
                                    f"{seeds_text(spread['seeds'])} on the first "
                                    f"{spread['starts']} hard starts"))
    blocks.append(FigureBlock(save(fig_random_outcomes(world, hard["results"], hard["traj"],
                                                       "koopman",
                                                       hard["settings"]["models"]["seed"],
                                                       "lead"),
                                   "random_starts_lead_koopman.png"),
                              "Our lead planner with the Koopman model: follower start "
                              "positions of the hard set by outcome", width_percent=45))

    # --- failure kinds and the success radii
    kinds = failure_kinds(hard["summary"])
    numbers["failures"] = {name: {p: {k: int(r[f"failure_{k}"]) for k in kinds}
                                  for p, r in cells[name].items()} for name, _ in RATE_STUDIES}
    blocks.append(Table(["study", "planner", "reached", *kinds],
                        [[label, p, str(int(r["successes"])),
                          *(str(int(r[f"failure_{k}"])) for k in kinds)]
                         for name, label in RATE_STUDIES for p, r in cells[name].items()],
                        caption="How the runs failed (guidance.classify_run): collision; "
                                "standstill, the leader stopped; pinned, the follower held on "
                                "an obstacle's margin; near_miss, he came within the near-miss "
                                "distance; wandering, anything else; error, the run raised"))
    radii = success_radii(hard["summary"])
    numbers["success_radii"] = {
        name: {p: {rad: float(r[f"success_rate_r{rad}"]) for rad in radii}
               for p, r in cells[name].items()} for name, _ in RATE_STUDIES}
    blocks.append(Table(
        ["planner", *(f"{label}, within {rad}" for _, label in RATE_STUDIES for rad in radii)],
        [[p, *(percent(cells[name][p][f"success_rate_r{rad}"])
               if p in cells[name] else "-" for name, _ in RATE_STUDIES for rad in radii)]
         for p in rate_planners],
        caption="Share of the runs in which the follower came within each radius of the "
                "destination before any collision"))

    # --- planning time per step
    planning: dict = {}
    rows = []
    for p in cfg.planners:
        row = [p]
        planning[p] = {}
        for leader, runs in (("lead", lead), ("paper", paper)):
            ms = solve_ms(runs, p, cfg.starts)
            planning[p][leader] = {"median": float(np.median(ms)),
                                   "p95": float(np.percentile(ms, 95))}
            row += [num(planning[p][leader]["median"]), num(planning[p][leader]["p95"])]
        for leader, name in (("lead_random", LEAD_RS), ("paper_random", PAPER_RS)):
            res = main_rows(st[name]["results"], st[name]["settings"])
            res = res[(res.planner == p) & (res.failure != "error")]
            planning[p][leader] = {"median": float(res.planning_ms_median.median()),
                                   "p95": float(res.planning_ms_p95.median())}
            row += [num(planning[p][leader]["median"]), num(planning[p][leader]["p95"])]
        rows.append(row)
    numbers["planning_ms"] = planning
    blocks.append(Table(
        ["planner", "ours: median", "ours: p95", "paper's: median", "paper's: p95",
         "ours, random: median", "ours, random: p95", "paper's, random: median",
         "paper's, random: p95"], rows,
        caption=f"Planning time per step [ms]: every step from {words(cfg.starts)} (median and "
                "95th percentile), and over the hard random starts (the median over runs of "
                "each run's median and 95th percentile)"))

    # --- control cost on the runs where both reach
    pairs = paired_costs(st[PAPER_RS]["results"][st[PAPER_RS]["results"].condition
                                                  == _first_condition(st[PAPER_RS])],
                         hard["results"][hard["results"].condition == _first_condition(hard)])
    costs, rows = {}, []
    for p in cfg.planners:
        g = pairs[pairs.planner == p]
        ratio = g.control_cost_lead / g.control_cost_paper
        costs[p] = {"pairs": len(g), "lead_median": float(g.control_cost_lead.median()),
                    "paper_median": float(g.control_cost_paper.median()),
                    "ratio_median": float(ratio.median()),
                    "lead_lower": int((g.control_cost_lead < g.control_cost_paper).sum())}
        c = costs[p]
        rows.append([p, str(c["pairs"]), num(c["lead_median"]), num(c["paper_median"]),
                     num(c["ratio_median"]), f"{c['lead_lower']}/{c['pairs']}"])
    numbers["control_cost"] = costs
    r_lead, r_paper = (st[n]["settings"]["leader"]["r"] for n in (LEAD_RS, PAPER_RS))
    blocks.append(Paragraph(
        "Control cost per run, sum over steps of u^T R u with the leader's R = "
        f"{diag(r_lead)} for ours and {diag(r_paper)} for the paper's problem, on the "
        "runs where both reach: the rows of the two hard-start studies paired by planner, start "
        "and model seed."))
    blocks.append(Table(["planner", "runs where both reach", "ours: median",
                         "paper's: median", "median ratio ours / paper's", "ours lower"],
                        rows, caption="Leader control cost per run where both problems reach"))

    # --- robustness
    rb, rbl = st[ROBUST], st[ROBUST_LEAD]
    robust, rows = {}, []
    for c in rbl["settings"]["conditions"]:
        name = c["name"]
        robust[name] = {}
        a = _by_planner(rb["summary"], rb["settings"], name)
        b = _by_planner(rbl["summary"], rbl["settings"], name)
        for p in [p for p in with_study_only(cfg.planners, a, b) if p in a or p in b]:
            robust[name][p] = {"paper": _rate(a[p]) if p in a else None,
                               "lead": _rate(b[p]) if p in b else None}
            rows.append([name, p, _rate_cell(a[p]) if p in a else "-",
                         _rate_cell(b[p]) if p in b else "-"])
    numbers["robustness"] = robust
    blocks.append(Paragraph(
        "Robustness: the planners keep their nominal models while the true follower differs, "
        f"on {rbl['settings']['starts']['count']} hard start pairs per condition, the draws "
        f"paired across planners and problems. {conditions_text(rbl['settings']['conditions'])}"
        ". Sources: `runs/robustness/`, `runs/robustness_lead/`."))
    blocks.append(Table(["condition", "planner", "paper's problem", "ours"], rows,
                        caption="Reached / runs (rate) [Wilson 95% interval] under each "
                                "condition"))
    blocks.append(Paragraph(
        "Every cell of the lead studies (model seeds included). Source: `runs/random_starts_lead/`"
        ", `runs/random_starts_lead_paper_like/`."))
    blocks += [_study_table(hard["summary"]), _study_table(like["summary"])]
    return blocks, numbers


def _first_condition(study: dict) -> str:
    return study["settings"]["conditions"][0]["name"]


# ---------------------------------------------------------------------------- the mechanism
def mechanism(inp: Inputs, cfg: ReportConfig) -> tuple[Paragraph, dict]:
    """Why the paper's problem fails: the mechanism, with its numbers from the outputs."""
    rs = inp.studies[PAPER_RS]
    s = rs["settings"]
    world, leader, follower = s["world"], s["leader"], s["follower"]
    turn = leader["horizon"] * world["dt"] * world["w_max"]
    res = main_rows(rs["results"], s)
    failed = res[~res.success.astype(bool)]
    stuck = {k: int((failed.failure == k).sum()) for k in STUCK}
    share = sum(stuck.values()) / len(failed) if len(failed) else float("nan")
    d, off = start_geometry(*study_starts(rs), tuple(world["target"]))
    paper = inp.guide["paper"]
    first = cfg.planners[0]
    xl0 = np.stack([paper[(first, st)]["traj"]["xl"][0] for st in cfg.starts])
    xf0 = np.stack([paper[(first, st)]["traj"]["xf"][0] for st in cfg.starts])
    d_paper, off_paper = start_geometry(xl0, xf0, tuple(world["target"]))
    lam = leader["switch_distance"]
    # per planner of the guide runs: the ranges of "ours" leave out a study-only baseline
    rates = {name: [c["success_rate"] for p, c in _by_planner(
        inp.studies[name]["summary"], inp.studies[name]["settings"]).items()
        if p in cfg.planners] for name in (PAPER_RS, LEAD_RS, LEAD_PAPER_LIKE)}
    numbers = {
        "max_turn_rad": turn, "paper_failures": len(failed),
        "paper_failures_stuck": sum(stuck.values()), "paper_failures_stuck_share": share,
        **{f"paper_failures_{k}": v for k, v in stuck.items()},
        "random_start_distance_median": float(np.median(d)),
        "random_start_far_share": float(np.mean(d > lam)),
        "random_start_facing_away_share": float(np.mean(off > 90)),
        "paper_start_distance": dict(zip(cfg.starts, d_paper.tolist(), strict=True)),
        "paper_start_off_bearing_deg": dict(zip(cfg.starts, off_paper.tolist(), strict=True)),
        "rates": {name: [min(v), max(v)] for name, v in rates.items()},
    }
    text = (
        "The follower copies the leader's heading (his "
        f"alignment term, Q3 = {follower['q_align']:g}) and moves only along his own heading, "
        "toward the projection of her next position onto it. Within her "
        f"{leader['horizon']}-step horizon she turns at most {leader['horizon']} x "
        f"{world['dt']:g} s x {world['w_max']:g} rad/s = {turn:g} rad; her heading has no cost, "
        "and with v = 0 her heading does not move her: facing him, neither moves. Her cost pulls "
        "her to the destination; nothing in it asks for his progress. The outputs show it. Of "
        f"the {len(failed)} runs of the paper's problem that fail from the hard random starts "
        f"(`runs/{PAPER_RS}/`, every planner, main model seed), {sum(stuck.values())} "
        f"({percent(share)}) end with the pair stuck: {stuck['standstill']} standstill (she "
        f"stopped) and {stuck['pinned']} pinned (he is held on an obstacle's margin). These "
        "starts are harder than the paper's: the median leader-follower distance at the start "
        f"is {num(float(np.median(d)))}, {percent(float(np.mean(d > lam)))} of the pairs start "
        f"farther apart than the switch distance lambda = {lam:g} (the mode that sends her back "
        f"to him) and {percent(float(np.mean(off > 90)))} of the leaders face more than 90 "
        f"degrees away from the destination; from {words(cfg.starts)} the pair starts "
        f"{words(num(x) for x in d_paper)} apart and the leader "
        f"{words(f'{x:.0f}' for x in off_paper)} degrees off her bearing to the destination. "
        "From the hard starts the paper's problem reaches in "
        f"{_range(rates[PAPER_RS])} of the runs (per planner); ours, which asks for his "
        f"progress, in {_range(rates[LEAD_RS])}, and in {_range(rates[LEAD_PAPER_LIKE])} from "
        f"the paper-like starts.")
    return Paragraph(text), numbers


def _range(rates: list[float]) -> str:
    if not rates:
        return "-"
    lo, hi = min(rates), max(rates)
    return percent(lo) if percent(lo) == percent(hi) else f"{percent(lo)}-{percent(hi)}"


# ---------------------------------------------------------------------------- the document
def build(cfg: ReportConfig, inp: Inputs, out: Path) -> tuple[Document, dict]:
    """Write the figures into out/figures and return the document and its numbers."""
    world = cfg.world
    figs = out / "figures"
    figs.mkdir(parents=True, exist_ok=True)
    n_max = int(inp.per_model.n.max())
    numbers: dict = {"profile": cfg.profile}

    def save(fig: Figure, name: str) -> str:
        fig.savefig(figs / name, dpi=110, metadata={"Software": None})
        return f"figures/{name}"

    lead_blocks, numbers["lead"] = lead_section(inp, cfg, save, world)
    buys = {f"{world}, {kind}": (study["results"], study["settings"]["models"]["seed"])
            for world, studies in (("paper world", inp.studies), ("cluttered world",
                                                                  inp.cluttered))
            for name, kind in ((LEAD_RS, "hard starts"), (LEAD_PAPER_LIKE, "paper-like starts"))
            for study in [studies[name]]}
    buys_blocks, numbers["model_buys"] = model_buys.section(buys, inp.bounds)
    why, numbers["mechanism"] = mechanism(inp, cfg)
    rates = numbers["mechanism"]["rates"]
    count = inp.studies[PAPER_RS]["settings"]["starts"]["count"]
    doc = Document("Stackelberg-Koopman trajectory guidance: the study")
    doc.add(Paragraph(
        f"Profile **{cfg.profile}**. A reproduction and extension of Zhao & Zhu, *Stackelberg "
        "Game-Theoretic Trajectory Guidance for Multi-Robot Systems with Koopman Operator*. "
        "Every number below was computed by this project's pipeline (`dvc repro`) from the "
        "stage outputs named in each section, and every setting is read from the settings those "
        "outputs carry; nothing is copied from the paper except the paper's own numbers, quoted "
        "as such."), Paragraph(
        "**The headline is ours, and it comes first:** the paper's leader problem rarely guides "
        f"the follower (from {count} random start pairs its planners reach in "
        f"{_range(rates[PAPER_RS])} of the runs). Our leader problem, which scores the "
        f"follower's progress instead of the leader's, reaches in {_range(rates[LEAD_RS])} "
        f"from the same starts and in {_range(rates[LEAD_PAPER_LIKE])} from starts drawn like "
        "the paper's. **What the follower model buys** over the best lead law without one, "
        "paired over the same starts (a reached run is a safe one): "
        f"{model_buys.summary_sentence(numbers['model_buys']['paired'])} The next section "
        "reports the lead planner, the one after what its model buys; then why the paper's "
        "problem fails, the paper's claims judged one by one, and the reproduction in full."))
    doc.add(*lead_blocks)
    doc.add(*buys_blocks)
    doc.add(Heading("Why the paper's leader problem fails"), why)

    # --- claims
    judged = claims(inp, cfg, n_max)
    numbers["claims"] = {c.claim: c.verdict for c in judged}
    g = inp.guide["paper"]
    pooled = {p: float(np.median(solve_ms(g, p, cfg.starts))) for p in ("koopman",
                                                                          "model_based")}
    detail = {p: float(np.median(solve_ms(g, p, [cfg.detail_start])))
              for p in ("koopman", "model_based")}
    numbers["planning_ratio"] = {
        "pooled": pooled["koopman"] / pooled["model_based"],
        cfg.detail_start: detail["koopman"] / detail["model_based"]}
    doc.add(Heading("The paper's claims"),
            Table(["claim", "paper", "ours", "rule", "verdict"],
                  [[c.claim, c.paper, c.ours, c.rule, f"**{c.verdict}**"] for c in judged]))

    # --- Table 1
    t1 = inp.table1
    doc.add(Heading("Table 1: learning statistics"), Paragraph(
        "Per learner and data size N (trained on 0.8 N trajectories, tested on the fixed 20% of "
        "the data file), mean (std) over seeds. `train loss` is the loss each learner "
        "optimises; the lifted loss is the paper's Koopman loss (its Table 1: train "
        + " / ".join(str(v) for v in cl.PAPER_TABLE1_TRAIN) + ", test 0.188 / 0.228 / 0.182 / "
        "0.183 on a GPU, 18-71 min per run). The 10-step error (all 10-step windows of the test "
        "set) is the measure that compares learners. Source: `reports/tables/table1.csv` "
        "(stage `table1`)."))
    doc.add(Table(["learner", "N", "seeds", "loss optimised", "train loss", "test loss",
                   "lifted loss train", "lifted loss test", "10-step position error",
                   "train time [s]"],
                  [[r.learner, str(r.n), str(r.seeds), r.loss,
                    mean_std(r.train_loss_mean, r.train_loss_std),
                    mean_std(r.test_loss_mean, r.test_loss_std),
                    mean_std(r.lifted_train_mean, r.lifted_train_std),
                    mean_std(r.lifted_test_mean, r.lifted_test_std),
                    mean_std(r.err_pos_10_mean, r.err_pos_10_std),
                    mean_std(r.train_seconds_mean, r.train_seconds_std)]
                   for r in t1.itertuples()]))
    numbers["table1"] = {f"{r.learner}/n{r.n}": {"err_pos_10": r.err_pos_10_mean,
                                                 "train_seconds": r.train_seconds_mean}
                         for r in t1.itertuples()}
    sp = inp.spectrum[inp.spectrum.learner == "koopman"]
    sp = sp[sp.seed == sp.seed.min()] if len(sp) else sp
    if len(sp):
        top = sp[sp.n == sp.n.max()].sort_values("modulus", ascending=False)
        doc.add(Paragraph(
            f"Spectrum of A (koopman, largest N, seed {int(sp.seed.min())}), largest moduli: "
            + ", ".join(num(m, 4) for m in top.modulus.head(6))
            + ". Source: `reports/tables/spectrum.csv`."))

    # --- prediction
    doc.add(Heading("Prediction of the follower (Fig. 3)"), Paragraph(
        "Open-loop predictions from each test trajectory's first state, driven by the leader's "
        "true states and controls. Source: `metrics/` (stage `evaluate`)."),
        FigureBlock(save(fig_prediction_bars(inp.per_model), "fig3a_prediction_10.png"),
                    f"Fig. 3a: state error at step {cl.PAPER_HORIZON} over the paper's test "
                    "trajectories"),
        FigureBlock(save(fig_single_trajectory(inp.single, n_max), "fig3b_single.png"),
                    "Fig. 3b: step-wise error along one test trajectory"),
        FigureBlock(save(fig_error_by_step(inp.steps, n_max), "prediction_by_step.png"),
                    "Beyond Fig. 3: position error against the step over all test "
                    "trajectories, 95% bands over seeds"))
    st = inp.steps[inp.steps.n == n_max]
    ks = [k for k in (1, cl.PAPER_EARLY_STEPS, cl.PAPER_HORIZON, int(st.k.max()))
          if k in set(st.k)] if len(st) else []
    ks = list(dict.fromkeys(ks))
    rows = []
    for learner in LEARNERS:
        s = st[st.learner == learner].set_index("k")
        if len(s):
            rows.append([learner] + [mean_ci(s.pos_mean[k], s.pos_lo[k], s.pos_hi[k])
                                     for k in ks])
            numbers.setdefault("prediction", {})[learner] = {
                f"pos_{k}": float(s.pos_mean[k]) for k in ks}
    doc.add(Table(["learner", *(f"k = {k}" for k in ks)], rows,
                  caption=f"Position error at step k from the trajectory start, whole test "
                          f"set, N = {n_max}: mean [95% CI] over seeds"))

    # --- guidance
    paper = inp.guide["paper"]
    doc.add(Heading("Guidance from the paper's starts (Fig. 4)"), Paragraph(
        "Algorithm 1 closed on the true follower (exact best response), at most "
        f"{guide_setting(paper, 'guidance', 'max_steps')} steps; success is the follower within "
        f"{guide_setting(paper, 'guidance', 'reach_radius'):g} of the destination with no "
        f"collision. The leader's receding horizon is {guide_setting(paper, 'leader', 'horizon')}"
        f" steps. Learned planners use {model_label(paper)}. Source: "
        "`runs/guide/<planner>/paper/` (stage `guide`)."),
        FigureBlock(save(guidance_grid(world, _paths(paper), cfg.planners, cfg.starts),
                         "fig4_guidance.png"),
                    "Fig. 4: leader (blue) and follower (red) paths, one row per planner"),
        _outcome_table(paper, cfg.planners, cfg.starts),
        _planning_table(paper, cfg.planners, cfg.starts))
    numbers["guide"] = _outcomes(paper, cfg.planners, cfg.starts)
    numbers["planning_ms_median"] = _planning_medians(paper, cfg.planners, cfg.starts)
    leader_r = guide_setting(paper, "leader", "r")
    doc.add(Heading(f"Planning time and control cost from start {cfg.detail_start} (Fig. 5)"),
            FigureBlock(save(fig_planning(paper, cfg.planners, cfg.detail_start, leader_r),
                             "fig5_planning.png"),
                        "Fig. 5: (a) planning time per step, (b) cumulative leader control cost"))
    frames = animation_frames(world, paper[(cfg.gif.planner, cfg.gif.start)]["traj"]["xl"],
                              paper[(cfg.gif.planner, cfg.gif.start)]["traj"]["xf"],
                              f"{cfg.gif.planner}, start {cfg.gif.start}")
    gif = figs / f"guidance_{cfg.gif.planner}_{cfg.gif.start}.gif"
    frames[0].save(gif, save_all=True, append_images=frames[1:], duration=80, loop=0)
    doc.add(FigureBlock(f"figures/{gif.name}", f"Animation: {cfg.gif.planner} from start "
                                                f"{cfg.gif.start}", width_percent=50))

    # --- random starts
    rs = inp.studies[PAPER_RS]
    s = rs["settings"]
    spread = s["spread"]
    spread_text = (f"; the learned planners also with the models of "
                   f"{seeds_text(spread['seeds'])} on the first {spread['starts']} starts"
                   if spread["seeds"] and spread["starts"] else "")
    doc.add(Heading("Beyond the paper: random starts"), Paragraph(
        f"Every planner from the same {starts_text(s['starts'])}, at most "
        f"{s['guidance']['max_steps']} steps; success rates with Wilson 95% intervals"
        f"{spread_text}. Source: `runs/{PAPER_RS}/` (stage `{PAPER_RS}`)."))
    doc.add(_study_table(rs["summary"]))
    numbers[PAPER_RS] = _rates(rs["summary"])
    doc.add(FigureBlock(save(fig_random_outcomes(world, rs["results"], rs["traj"], "koopman",
                                                 s["models"]["seed"]),
                             "random_starts_koopman.png"),
                        "Koopman planner: follower start positions by outcome",
                        width_percent=45))

    ng = inp.studies[NO_GUIDANCE]
    same = ng["settings"]["starts"] == s["starts"]
    doc.add(Heading("Beyond the paper: the follower without guidance"), Paragraph(
        f"{'The same' if same else 'Other'} {ng['settings']['starts']['count']} start pairs, the "
        "follower alone with his cost minus the leader's terms (distance to her and heading "
        "alignment), the leader standing still, at most "
        f"{ng['settings']['guidance']['max_steps']} steps. By construction he never turns: "
        "without the leader's terms his turn cost is R_w w^2 only (R_w = "
        f"{ng['settings']['follower']['r'][1]:g}), so w = 0 (largest heading change measured: "
        f"{num(max_heading_change(ng['traj']['xf']))} rad). Source: `runs/{NO_GUIDANCE}/`."),
        _study_table(ng["summary"]))
    numbers[NO_GUIDANCE] = _rates(ng["summary"])

    rb = inp.studies[ROBUST]
    doc.add(Heading("Beyond the paper: robustness"), Paragraph(
        f"The planners ({words(sorted(rb['settings']['planners']))}) keep their nominal models "
        "while the true follower differs, on "
        f"{rb['settings']['starts']['count']} hard start pairs per condition: "
        f"{conditions_text(rb['settings']['conditions'])}. Source: `runs/{ROBUST}/`; with our "
        "lead planner in the headline section."), _study_table(rb["summary"]))
    numbers[ROBUST] = _rates(rb["summary"])

    geo = inp.guide["geodesic"]
    doc.add(Heading("Beyond the paper: the geodesic target cost"), Paragraph(
        "The paper's leader cost pulls her along the straight line to the destination, "
        "which has local minima wherever an obstacle faces the destination (the leader "
        "parks at the diamond's vertex from B). Here the target term is instead the "
        "shortest obstacle-free path length to the destination (a Dijkstra distance field "
        "smoothed by a cubic B-spline, conf/leader/geodesic.yaml); everything else is "
        "unchanged. Source: `runs/guide/<planner>/geodesic/`."),
        FigureBlock(save(guidance_grid(world, _paths(geo), cfg.planners, cfg.starts),
                         "guidance_geodesic.png"),
                    "Guidance with the geodesic target cost, one row per planner"),
        _outcome_table(geo, cfg.planners, cfg.starts),
        _planning_table(geo, cfg.planners, cfg.starts))
    for leader in ("geodesic", "lead"):
        runs_l = inp.guide[leader]
        numbers[f"guide_{leader}"] = _outcomes(runs_l, cfg.planners, cfg.starts)
        numbers[f"planning_ms_median_{leader}"] = _planning_medians(runs_l, cfg.planners,
                                                                    cfg.starts)
    gs = inp.studies[GEODESIC_RS]
    doc.add(Paragraph(
        f"The random-start study's start pairs with the geodesic target cost, "
        f"{words(sorted(gs['settings']['planners']))}. Source: `runs/{GEODESIC_RS}/` (stage "
        f"`{GEODESIC_RS}`)."), _study_table(gs["summary"]))
    for name in (GEODESIC_RS, LEAD_RS, LEAD_PAPER_LIKE, ROBUST_LEAD):
        numbers[name] = _rates(inp.studies[name]["summary"])

    ab = inp.ablation
    doc.add(Heading("Beyond the paper: ablation koopman vs koopman_paper"), Paragraph(
        "The fast preset (state-space rollout loss, least-squares initial A, B, full-batch "
        "L-BFGS) against the authors' protocol (lifted one-step loss, SGD, 1000 epochs), same "
        "data, architecture and seeds. Source: `metrics/ablation.csv` (stage `ablation`)."),
        Table(list(ab.columns), [[_cell(v) for v in row] for row in ab.itertuples(index=False)]))
    numbers["ablation"] = ab.to_dict(orient="records")

    doc.add(Heading("Reproduce and browse"), Code(
        "make study                      # the whole study (dvc repro)\n"
        "make quick                      # the same pipeline at toy scale, under quick/\n"
        "dvc metrics show                # headline numbers\n"
        "dvc plots show                  # prediction error curves\n"
        "mlflow ui --backend-store-uri sqlite:///mlflow.db   # every run: params, curves, "
        "artifacts"), Bullets([
            "MLflow experiments: `generate`, `train` (a parent run per cell, a child per seed), "
            "`evaluate`, `guide` (one run per leader problem, planner and start), `study`.",
            "Each model folder's `model.json` names the MLflow run that trained it; each "
            "guidance `summary.json` names its run, and its `config.json` (like each study's) "
            "holds the settings it ran with."]))
    return doc, numbers


def _paths(runs: dict) -> dict:
    """(planner, start) -> (leader xy, follower xy, label) for ``guidance_grid``."""
    return {key: (v["traj"]["xl"], v["traj"]["xf"],
                  f"{v['summary']['reason']} ({v['summary']['steps']})")
            for key, v in runs.items()}


def _outcomes(runs: dict, planners: list[str], starts: list[str]) -> dict:
    return {p: {s: runs[(p, s)]["summary"]["reason"] for s in starts} for p in planners}


def _outcome_table(runs: dict, planners: list[str], starts: list[str]) -> Table:
    rows = [[p, *(f"{runs[(p, s)]['summary']['reason']}, {runs[(p, s)]['summary']['steps']} "
                  f"steps, {num(runs[(p, s)]['summary']['final_distance'])} from goal"
                  for s in starts)] for p in planners]
    return Table(["planner", *starts], rows, caption="Outcome of each planner and start")


def _planning_medians(runs: dict, planners: list[str], starts: list[str]) -> dict:
    return {p: float(np.median(solve_ms(runs, p, starts))) for p in planners}


def _planning_table(runs: dict, planners: list[str], starts: list[str]) -> Table:
    rows = []
    for p in planners:
        ms = solve_ms(runs, p, starts)
        fails = sum(runs[(p, s)]["summary"]["failed_solves"] for s in starts)
        rows.append([p, num(float(np.median(ms))), num(float(np.percentile(ms, 95))),
                     num(float(ms.max())), str(len(ms)), str(fails)])
    return Table(["planner", "median [ms]", "p95 [ms]", "max [ms]", "steps", "failed solves"],
                 rows, caption=f"Planning time per step over starts {words(starts)}")


def _cell(v: object) -> str:
    return num(v) if isinstance(v, float) else str(v)


def _study_table(summary: pd.DataFrame) -> Table:
    rows = [[r.condition, r.planner, "-" if r.model_seed < 0 else str(r.model_seed),
             f"{int(r.successes)}/{int(r.runs)}", f"{100 * r.success_rate:.0f}%",
             pct(r.success_lo, r.success_hi), str(int(r.collision_leader)),
             str(int(r.collision_follower)), str(int(r.max_steps)),
             str(int(r.follower_infeasible)), num(r.median_steps_success),
             num(r.planning_ms_median)]
            for r in summary.itertuples()]
    return Table(["condition", "planner", "model seed", "reached", "rate", "95% CI",
                  "leader collisions", "follower collisions", "max steps", "infeasible",
                  "median steps (reached)", "planning [ms]"], rows)


def _rates(summary: pd.DataFrame) -> dict:
    return {f"{r['condition']}/{r['planner']}/s{r['model_seed']}": _rate(r)
            for r in _records(summary)}
