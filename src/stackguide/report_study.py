"""The study's report, built from the stage outputs only: Table 1, Fig. 3-5, the guidance
outcomes, the beyond-the-paper studies, and each of the paper's claims with a verdict.

Every number in the report comes from a file another stage wrote (listed in ``Inputs``); the
report also writes ``numbers.json``, the headline numbers it printed, so tests and
``dvc metrics`` can check them against their sources.
"""

from __future__ import annotations

import itertools
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from stackguide.config import WorldConfig, check_output, require
from stackguide.plots import animation_frames, draw_world, guidance_grid
from stackguide.report import Bullets, Code, Document, Heading, Paragraph, Table
from stackguide.report import Figure as FigureBlock

LEARNERS = ("koopman", "nn", "dmd", "edmdc")
STUDIES = ("random_starts", "random_starts_geodesic", "no_guidance", "robustness")
COLOURS = {"koopman": "tab:blue", "nn": "tab:orange", "dmd": "tab:green", "edmdc": "tab:purple",
           "model_based": "tab:red", "koopman_paper": "tab:gray"}


@dataclass
class GifConfig:
    planner: str = "koopman"
    start: str = "A"


@dataclass
class ReportConfig:
    """Stage `report` (conf/report.yaml): where the inputs are and what to show."""

    world: WorldConfig = field(default_factory=WorldConfig)
    profile: str = "full"
    tables: str = "reports/tables"
    metrics: str = "metrics"
    runs: str = "runs"
    planners: list[str] = field(default_factory=lambda: [*LEARNERS, "model_based"])
    starts: list[str] = field(default_factory=lambda: ["A", "B", "C"])
    # leader problems (conf/leader/<name>): the first is the paper's, judged against its claims
    leaders: list[str] = field(default_factory=lambda: ["paper", "geodesic"])
    detail_start: str = "C"  # the paper's Fig. 5 start
    speedup_rule: float = 0.5  # Koopman's median planning time at most this x the baseline's
    gif: GifConfig = field(default_factory=GifConfig)
    out: str = "reports"

    def validate(self) -> None:
        self.world.build()
        require(self.detail_start in self.starts, "detail_start", self.detail_start,
                f"one of starts={list(self.starts)}")
        require(0 < self.speedup_rule <= 1, "speedup_rule", self.speedup_rule, "in (0, 1]")
        require("koopman" in self.planners and "model_based" in self.planners, "planners",
                list(self.planners), "a list including koopman and model_based")
        require(len(self.leaders) >= 1 and self.leaders[0] == "paper", "leaders",
                list(self.leaders), "a list starting with paper (the paper's leader problem)")
        check_output(str(Path(self.out) / "study.md"), "out")


# ---------------------------------------------------------------------------- formatting
def num(x: float, digits: int = 3) -> str:
    """A number with ``digits`` significant digits (no exponent for everyday magnitudes)."""
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "-"
    return f"{x:.{digits}g}" if abs(x) < 1e5 else f"{x:.2e}"


def mean_std(mean: float, std: float, digits: int = 3) -> str:
    return f"{num(mean, digits)} ({num(std, 2)})"


def pct(lo: float, hi: float) -> str:
    return f"[{100 * lo:.0f}%, {100 * hi:.0f}%]"


# ---------------------------------------------------------------------------- inputs
@dataclass
class Inputs:
    """Everything the report reads, loaded once."""

    table1: pd.DataFrame
    spectrum: pd.DataFrame
    steps: pd.DataFrame  # evaluate: per learner, n, k over seeds
    per_model: pd.DataFrame  # evaluate: one row per model
    single: pd.DataFrame  # evaluate: one trajectory step by step
    guide: dict  # leader -> (planner, start) -> {"summary": dict, "traj": dict of arrays}
    studies: dict  # name -> {"summary": DataFrame, "results": DataFrame}
    ablation: pd.DataFrame

    @classmethod
    def load(cls, cfg: ReportConfig) -> Inputs:
        tables, metrics, runs = Path(cfg.tables), Path(cfg.metrics), Path(cfg.runs)
        guide: dict = {leader: {} for leader in cfg.leaders}
        for leader, planner, start in itertools.product(cfg.leaders, cfg.planners, cfg.starts):
            folder = runs / "guide" / leader / planner / start
            with np.load(folder / "trajectory.npz") as z:
                traj = {k: z[k] for k in z.files}
            guide[leader][(planner, start)] = {
                "summary": json.loads((folder / "summary.json").read_text()), "traj": traj}
        studies = {name: {"summary": pd.read_csv(runs / name / "summary.csv"),
                          "results": pd.read_csv(runs / name / "results.csv")}
                   for name in STUDIES}
        return cls(pd.read_csv(tables / "table1.csv"), pd.read_csv(tables / "spectrum.csv"),
                   pd.read_csv(metrics / "prediction_steps.csv"),
                   pd.read_csv(metrics / "prediction_models.csv"),
                   pd.read_csv(metrics / "prediction_single.csv"), guide, studies,
                   pd.read_csv(metrics / "ablation.csv"))


# ---------------------------------------------------------------------------- figures
def fig_prediction_bars(per_model: pd.DataFrame) -> Figure:
    """Fig. 3a: the error at step 10 of the paper's protocol (20 test trajectories), mean over
    seeds with a 95% t-interval, per learner and data size."""
    from stackguide.evaluation import mean_interval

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
    ax.set_ylabel("state error at step 10")
    ax.set_title("10-step prediction error, 20 test trajectories (95% CI over seeds)",
                 fontsize=10)
    ax.legend(fontsize=8)
    return fig


def fig_single_trajectory(single: pd.DataFrame, n: int) -> Figure:
    """Fig. 3b: step-wise error along one test trajectory, seed-0 models at the largest N."""
    fig = Figure(figsize=(5, 3.6), layout="constrained")
    ax = fig.subplots()
    for learner in LEARNERS:
        s = single[(single.learner == learner) & (single.n == n) & (single.seed == 0)]
        if len(s):
            ax.plot(s.k, s.state, marker="o", label=learner, color=COLOURS[learner])
    ax.set_xlabel("prediction step k")
    ax.set_ylabel("state error")
    ax.set_title(f"One test trajectory, N = {n}, seed 0", fontsize=10)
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


def fig_planning(guide: dict, planners: list[str], start: str, leader_r) -> Figure:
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


def fig_random_outcomes(world, results: pd.DataFrame, trajectories: dict, planner: str) -> Figure:
    """Follower start positions of the random-start study, coloured by the run's outcome."""
    fig = Figure(figsize=(4.5, 4.5), layout="constrained")
    ax = fig.subplots()
    draw_world(ax, world, resolution=250)
    rows = results[(results.planner == planner) & (results.model_seed == 0)]
    colours = {"reached": "tab:green", "max_steps": "tab:orange"}
    for reason, g in rows.groupby("reason"):
        xf = trajectories["xf"][g.index.to_numpy(), 0]
        ax.plot(xf[:, 0], xf[:, 1], "o", ms=4, linestyle="none", label=reason,
                color=colours.get(reason, "tab:red"))
    ax.legend(fontsize=7, loc="lower right")
    ax.set_title(f"{planner}: follower starts by outcome", fontsize=10)
    return fig


# ---------------------------------------------------------------------------- claims
def claims(inp: Inputs, cfg: ReportConfig, n_max: int) -> list[dict]:
    """Each of the paper's claims: the paper's statement, ours, the rule and the verdict."""
    out = []

    def add(claim, paper, ours, rule, holds):
        out.append({"claim": claim, "paper": paper, "ours": ours, "rule": rule,
                    "verdict": "reproduced" if holds else "not reproduced"})

    pm = inp.per_model[inp.per_model.n == n_max]
    e10 = {lr: pm[pm.learner == lr].paper_state.mean() for lr in LEARNERS}
    add("Koopman predicts the follower better over 10 steps than NN and DMD (Fig. 3a)",
        "smallest 10-step error in 3 of 4 data sizes",
        ", ".join(f"{lr} {num(e10[lr])}" for lr in LEARNERS) + f" (N = {n_max})",
        f"Koopman's mean 10-step state error over seeds (20 test trajectories) at N = {n_max} "
        "is below both NN's and DMD's", e10["koopman"] < min(e10["nn"], e10["dmd"]))
    st = inp.steps[inp.steps.n == n_max]
    first3 = {lr: st[(st.learner == lr) & (st.k <= 3)].pos_mean.mean() for lr in LEARNERS}
    add("The one-step NN predicts best for the first ~3 steps (Fig. 3b)",
        "NN best in steps 1-3 of one trajectory",
        ", ".join(f"{lr} {num(first3[lr])}" for lr in LEARNERS),
        "NN has the lowest mean position error over steps 1-3 on the whole test set",
        first3["nn"] == min(first3.values()))
    t1 = inp.table1[inp.table1.learner == "koopman"]
    spread = t1.lifted_train_mean.max() / t1.lifted_train_mean.min() - 1
    add("Koopman training is stable across data sizes (Table 1)",
        "train loss 0.178 / 0.173 / 0.172 / 0.169",
        " / ".join(num(v) for v in t1.sort_values("n").lifted_train_mean) +
        " (lifted loss, the paper's measure)",
        "the paper's lifted training loss varies by less than 10% across N", spread < 0.10)
    g = inp.guide["paper"]
    reached = {p: [s for s in cfg.starts if g[(p, s)]["summary"]["success"]]
               for p in cfg.planners}
    add("Koopman guides the follower to the destination from all three starts (Fig. 4)",
        "reaches from A, B and C",
        f"reaches from {', '.join(reached['koopman']) or 'none'}",
        "reason `reached` (within 0.5 of the destination, no collision) from every start",
        len(reached["koopman"]) == len(cfg.starts))
    fails = {p: [s for s in cfg.starts if s not in reached[p]] for p in ("nn", "dmd")}
    add("The NN fails from B; DMD fails from two starts (Fig. 4)",
        "NN fails from B only; DMD fails twice",
        f"NN fails from {', '.join(fails['nn']) or 'none'}; DMD from "
        f"{', '.join(fails['dmd']) or 'none'}",
        "NN fails exactly from B and DMD from exactly two starts",
        fails["nn"] == ["B"] and len(fails["dmd"]) == 2)
    med = {p: float(np.median(np.concatenate([g[(p, s)]["traj"]["solve_time"]
                                              for s in cfg.starts]))) * 1e3
           for p in cfg.planners}
    ratio = med["koopman"] / med["model_based"]
    add("Koopman planning takes about half the baseline's time (Fig. 5a)",
        "about 1/2", f"Koopman {num(med['koopman'])} ms, baseline {num(med['model_based'])} "
        f"ms per step (median), ratio {num(ratio, 2)}",
        f"Koopman's median planning time over all steps from {', '.join(cfg.starts)} is at "
        f"most {cfg.speedup_rule} x the baseline's, both with the fastest solver we measured",
        ratio <= cfg.speedup_rule)
    d = cfg.detail_start
    cost = {p: g[(p, d)]["summary"]["control_cost"] for p in cfg.planners}
    ok = [p for p in cfg.planners if g[(p, d)]["summary"]["success"]]
    add(f"The baseline has the lowest cumulative control cost (Fig. 5b, start {d})",
        "lowest for the model-based baseline",
        ", ".join(f"{p} {num(cost[p])}{'' if p in ok else ' (failed)'}" for p in cfg.planners),
        f"the baseline reaches from {d} and its control cost is the lowest of the planners "
        "that reach", "model_based" in ok and cost["model_based"] == min(cost[p] for p in ok))
    ng = inp.studies["no_guidance"]["summary"].iloc[0]
    add("Without guidance the follower does not reach the destination (premise)",
        "stated as the motivation",
        f"{int(ng.successes)}/{int(ng.runs)} random starts reach, 95% CI "
        f"{pct(ng.success_lo, ng.success_hi)}",
        "the Wilson 95% upper bound of the follower-alone success rate is below 10%",
        ng.success_hi < 0.10)
    return out


# ---------------------------------------------------------------------------- the document
def build(cfg: ReportConfig, inp: Inputs, out: Path) -> tuple[Document, dict]:
    """Write the figures into out/figures and return the document and its numbers."""
    world = cfg.world.build()
    figs = out / "figures"
    figs.mkdir(parents=True, exist_ok=True)
    n_max = int(inp.per_model.n.max())
    numbers: dict = {"profile": cfg.profile}

    def save(fig: Figure, name: str) -> str:
        fig.savefig(figs / name, dpi=110, metadata={"Software": None})
        return f"figures/{name}"

    doc = Document("Stackelberg-Koopman trajectory guidance: the study")
    doc.add(Paragraph(
        f"Profile **{cfg.profile}**. A reproduction and extension of Zhao & Zhu, *Stackelberg "
        "Game-Theoretic Trajectory Guidance for Multi-Robot Systems with Koopman Operator*. "
        "Every number below was computed by this project's pipeline (`dvc repro`) from the "
        "stage outputs named in each section; nothing is copied from the paper except the "
        "paper's own numbers, quoted as such."))

    # --- claims
    cl = claims(inp, cfg, n_max)
    numbers["claims"] = {c["claim"]: c["verdict"] for c in cl}
    doc.add(Heading("The paper's claims"),
            Table(["claim", "paper", "ours", "rule", "verdict"],
                  [[c["claim"], c["paper"], c["ours"], c["rule"], f"**{c['verdict']}**"]
                   for c in cl]))

    # --- Table 1
    t1 = inp.table1
    doc.add(Heading("Table 1: learning statistics"), Paragraph(
        "Per learner and data size N (trained on 0.8 N trajectories, tested on the fixed 20% of "
        "the data file), mean (std) over seeds. `train loss` is the loss each learner "
        "optimises; the lifted loss is the paper's Koopman loss (its Table 1: train 0.178 / "
        "0.173 / 0.172 / 0.169, test 0.188 / 0.228 / 0.182 / 0.183 on a GPU, 18-71 min per "
        "run). The 10-step error (all 10-step windows of the test set) is the measure that "
        "compares learners. Source: `reports/tables/table1.csv` (stage `table1`)."))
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
    sp = inp.spectrum[(inp.spectrum.learner == "koopman") & (inp.spectrum.seed == 0)]
    if len(sp):
        top = sp[sp.n == sp.n.max()].sort_values("modulus", ascending=False)
        doc.add(Paragraph(
            "Spectrum of A (koopman, largest N, seed 0), largest moduli: "
            + ", ".join(num(m, 4) for m in top.modulus.head(6))
            + ". Source: `reports/tables/spectrum.csv`."))

    # --- prediction
    doc.add(Heading("Prediction of the follower (Fig. 3)"), Paragraph(
        "Open-loop predictions from each test trajectory's first state, driven by the leader's "
        "true states and controls. Source: `metrics/` (stage `evaluate`)."),
        FigureBlock(save(fig_prediction_bars(inp.per_model), "fig3a_prediction_10.png"),
                    "Fig. 3a: state error at step 10 over the paper's 20 test trajectories"),
        FigureBlock(save(fig_single_trajectory(inp.single, n_max), "fig3b_single.png"),
                    "Fig. 3b: step-wise error along one test trajectory"),
        FigureBlock(save(fig_error_by_step(inp.steps, n_max), "prediction_by_step.png"),
                    "Beyond Fig. 3: position error against the step over all test "
                    "trajectories, 95% bands over seeds"))
    st = inp.steps[inp.steps.n == n_max]
    rows = []
    for learner in LEARNERS:
        s = st[st.learner == learner].set_index("k")
        if len(s):
            rows.append([learner] + [f"{num(s.pos_mean[k])} [{num(s.pos_lo[k])}, "
                                     f"{num(s.pos_hi[k])}]" for k in (1, 3, 10, 30)])
            numbers.setdefault("prediction", {})[learner] = {
                f"pos_{k}": float(s.pos_mean[k]) for k in (1, 3, 10, 30)}
    doc.add(Table(["learner", "k = 1", "k = 3", "k = 10", "k = 30"], rows,
                  caption=f"Position error at step k from the trajectory start, whole test "
                          f"set, N = {n_max}: mean [95% CI] over seeds"))

    # --- guidance
    paper = inp.guide["paper"]
    doc.add(Heading("Guidance from the paper's starts (Fig. 4)"), Paragraph(
        "Algorithm 1 closed on the true follower (exact best response), at most 150 steps; "
        "success is the follower within 0.5 of the destination with no collision. Learned "
        f"planners use the seed-0 models at N = {n_max}. Source: `runs/guide/paper/` (stage "
        "`guide`)."),
        FigureBlock(save(guidance_grid(world, _paths(paper), cfg.planners, cfg.starts),
                         "fig4_guidance.png"),
                    "Fig. 4: leader (blue) and follower (red) paths, one row per planner"),
        _outcome_table(paper, cfg.planners, cfg.starts),
        _planning_table(paper, cfg.planners, cfg.starts))
    numbers["guide"] = _outcomes(paper, cfg.planners, cfg.starts)
    numbers["planning_ms_median"] = _planning_medians(paper, cfg.planners, cfg.starts)
    leader_r = [2.0, 1.0]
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
    rs = inp.studies["random_starts"]
    summary = rs["summary"]
    doc.add(Heading("Beyond the paper: random starts"), Paragraph(
        f"Every planner from the same {int(summary.runs.max())} random valid start pairs "
        "(leader within 2 of the follower, follower at least 2 from the destination); success "
        "rates with Wilson 95% intervals; the learned planners also with the seed-1 and seed-2 "
        "models on the first starts. Source: `runs/random_starts/` (stage `random_starts`)."))
    doc.add(_study_table(summary))
    numbers["random_starts"] = _rates(summary)
    with np.load(Path(cfg.runs) / "random_starts" / "trajectories.npz") as z:
        traj = {k: z[k] for k in z.files}
    doc.add(FigureBlock(save(fig_random_outcomes(world, rs["results"], traj, "koopman"),
                             "random_starts_koopman.png"),
                        "Koopman planner: follower start positions by outcome",
                        width_percent=45))

    ng = inp.studies["no_guidance"]["summary"]
    doc.add(Heading("Beyond the paper: the follower without guidance"), Paragraph(
        "The same start pairs, the follower alone with his cost minus the leader's terms "
        "(distance to her and heading alignment), the leader standing still. Source: "
        "`runs/no_guidance/`."), _study_table(ng))
    numbers["no_guidance"] = _rates(ng)

    rb = inp.studies["robustness"]["summary"]
    doc.add(Heading("Beyond the paper: robustness"), Paragraph(
        "Koopman and the baseline keep their nominal models while the true follower differs: "
        "his weights Q1, Q2, Q3, R each scaled by a factor drawn in [0.7, 1.3] per run, or his "
        "position observed with Gaussian noise (std 0.02 or 0.05); `nominal` is the same "
        "starts with the nominal follower. Source: `runs/robustness/`."),
        _study_table(rb))
    numbers["robustness"] = _rates(rb)

    for leader in cfg.leaders[1:]:
        runs_l = inp.guide[leader]
        doc.add(Heading(f"Beyond the paper: the {leader} target cost"), Paragraph(
            "The paper's leader cost pulls her along the straight line to the destination, "
            "which has local minima wherever an obstacle faces the destination (the leader "
            "parks at the diamond's vertex from B). Here the target term is instead the "
            "shortest obstacle-free path length to the destination (a Dijkstra distance field "
            "smoothed by a cubic B-spline, conf/leader/geodesic.yaml); everything else is "
            f"unchanged. Source: `runs/guide/{leader}/`."),
            FigureBlock(save(guidance_grid(world, _paths(runs_l), cfg.planners, cfg.starts),
                             f"guidance_{leader}.png"),
                        f"Guidance with the {leader} target cost, one row per planner"),
            _outcome_table(runs_l, cfg.planners, cfg.starts),
            _planning_table(runs_l, cfg.planners, cfg.starts))
        numbers[f"guide_{leader}"] = _outcomes(runs_l, cfg.planners, cfg.starts)
        numbers[f"planning_ms_median_{leader}"] = _planning_medians(runs_l, cfg.planners,
                                                                    cfg.starts)
    geo = inp.studies["random_starts_geodesic"]["summary"]
    doc.add(Paragraph(
        "The random-start study's start pairs with the geodesic target cost, Koopman and the "
        "baseline. Source: `runs/random_starts_geodesic/` (stage `random_starts_geodesic`)."),
        _study_table(geo))
    numbers["random_starts_geodesic"] = _rates(geo)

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
            "`evaluate`, `guide` (one run per planner and start), `study`.",
            "Each model folder's `model.json` names the MLflow run that trained it; each "
            "guidance `summary.json` names its run."]))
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


def _solve_ms(runs: dict, planner: str, starts: list[str]) -> np.ndarray:
    """Planning time per step [ms] of one planner over the given starts, concatenated."""
    return 1e3 * np.concatenate([runs[(planner, s)]["traj"]["solve_time"] for s in starts])


def _planning_medians(runs: dict, planners: list[str], starts: list[str]) -> dict:
    return {p: float(np.median(_solve_ms(runs, p, starts))) for p in planners}


def _planning_table(runs: dict, planners: list[str], starts: list[str]) -> Table:
    rows = []
    for p in planners:
        ms = _solve_ms(runs, p, starts)
        fails = sum(runs[(p, s)]["summary"]["failed_solves"] for s in starts)
        rows.append([p, num(float(np.median(ms))), num(float(np.percentile(ms, 95))),
                     num(float(ms.max())), str(len(ms)), str(fails)])
    return Table(["planner", "median [ms]", "p95 [ms]", "max [ms]", "steps", "failed solves"],
                 rows, caption="Planning time per step over the three starts")


def _cell(v) -> str:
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
    return {f"{r.condition}/{r.planner}/s{r.model_seed}": {
        "successes": int(r.successes), "runs": int(r.runs), "rate": float(r.success_rate),
        "lo": float(r.success_lo), "hi": float(r.success_hi)} for r in summary.itertuples()}
