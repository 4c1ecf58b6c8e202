"""Section "Headline (ours)": our lead planner, from runs/guide/*/lead/ and the lead studies."""

from __future__ import annotations

from collections.abc import Callable, Sequence

import pandas as pd
from matplotlib.figure import Figure

from stackguide.plots.figures import guidance_grid
from stackguide.report.document import Figure as FigureBlock
from stackguide.report.document import Heading, Paragraph, Table
from stackguide.report.figures import fig_random_outcomes
from stackguide.report.formatting import (
    diag,
    num,
    percent,
    ratio_interval,
    seeds_text,
    values,
)
from stackguide.report.inputs import (
    GEODESIC_RS,
    LEAD_PAPER_LIKE,
    LEAD_RS,
    PAPER_RS,
    ROBUST,
    ROBUST_LEAD,
    Inputs,
    ReportConfig,
)
from stackguide.report.sections.common import (
    bench_medians,
    bench_source,
    bench_starts,
    by_planner,
    conditions_text,
    guide_setting,
    main_rows,
    model_label,
    outcome_table,
    outcomes,
    paths,
    rate,
    rate_cell,
    records,
    starts_text,
    study_rates,
    study_table,
)

# the random-start studies compared here, with their labels
_RATE_STUDIES = ((LEAD_RS, "ours, hard starts"), (LEAD_PAPER_LIKE, "ours, paper-like starts"),
                 (PAPER_RS, "paper's problem, hard starts"),
                 (GEODESIC_RS, "geodesic, hard starts"))


def section(inp: Inputs, cfg: ReportConfig,
            save: Callable[[Figure, str], str]) -> tuple[list, dict]:
    """Our lead planner against the paper's problem: the blocks, and the numbers (under "lead",
    and the lead runs' outcomes, planning times and study rates)."""
    lead, st = inp.guide["lead"], inp.studies
    hard, like = st[LEAD_RS], st[LEAD_PAPER_LIKE]
    lead_numbers: dict = {}
    blocks: list = [Heading("Headline (ours): a leader problem that guides")]
    for part, found in (_guidance(lead, cfg, save), _random_starts(st, cfg, save),
                        _planning(inp, cfg), _control_cost(st, cfg), _robustness(st, cfg)):
        blocks += part
        lead_numbers.update(found)
    blocks.append(Paragraph(
        "Every cell of the lead studies (model seeds included). Source: `runs/random_starts_lead/`"
        ", `runs/random_starts_lead_paper_like/`."))
    blocks += [study_table(hard["summary"]), study_table(like["summary"])]
    numbers = {"lead": lead_numbers, "guide_lead": lead_numbers["guide"],
               "planning_ms_median_lead": bench_medians(inp.bench, "lead", cfg.planners),
               **{name: study_rates(st[name]["summary"])
                  for name in (LEAD_RS, LEAD_PAPER_LIKE, ROBUST_LEAD)}}
    return blocks, numbers


def _lead_text(leader: dict) -> str:
    """The lead planner's candidate family, rollout and score, from its leader settings."""
    lead = leader["lead"]
    g, o = lead["gaps"], lead["offsets"]
    return (f"each step she rolls out {len(g)} x {len(o)} = {len(g) * len(o)} closed-loop lead "
            f"policies (she leads {values(g)} m ahead of him along his shortest path, her "
            f"heading target his descent direction turned by {values(o)} rad) for "
            f"{lead['horizon']} steps against her model of the follower, scores each by the "
            f"follower's geodesic distance to the destination ({lead['path_weight']:g} x its "
            f"sum over the rollout + {lead['terminal_weight']:g} x its last value, plus "
            f"{lead['cut_weight']:g} per metre of a learned prediction cut off at an obstacle) "
            "and applies the first control of the best")


def _guidance(lead: dict, cfg: ReportConfig,
              save: Callable[[Figure, str], str]) -> tuple[list, dict]:
    """The lead problem from the paper's starts: its settings, Fig. 4's grid and outcomes."""
    max_steps = guide_setting(lead, "guidance", "max_steps")
    clamp = (", their predictions cut at the first obstacle crossing"
             if guide_setting(lead, "leader", "lead", "clamp") else "")
    blocks: list = [Paragraph(
        "The paper's leader problem pulls the leader to the destination and hopes the follower "
        "follows (next section: why he often does not). Ours (`leader=lead`, "
        "conf/leader/lead.yaml) scores the follower's progress instead: "
        f"{_lead_text(guide_setting(lead, 'leader'))}. Every planner keeps its follower model "
        f"(the learned ones theirs{clamp}; model_based the exact follower). Closed on the true "
        "follower, at most "
        f"{max_steps} steps; success is the follower within "
        f"{guide_setting(lead, 'guidance', 'reach_radius'):g} of the destination with no "
        f"collision; learned planners use {model_label(lead)}. Source: "
        "`runs/guide/<planner>/lead/` (stage `guide`, leader `lead`).")]
    blocks += [FigureBlock(save(guidance_grid(cfg.world, paths(lead), cfg.planners, cfg.starts),
                                "guidance_lead.png"),
                           "Guidance with our lead planner, one row per planner"),
               outcome_table(lead, cfg.planners, cfg.starts)]
    return blocks, {"guide": outcomes(lead, cfg.planners, cfg.starts)}


def _with_study_only(planners: Sequence[str], *cells: dict) -> list[str]:
    """``planners`` (the guide runs' planners, in their order), then the planners that only the
    studies run (keys of ``cells``, e.g. the lead problem's no-model baseline), sorted."""
    extra = {p for c in cells for p in c} - set(planners)
    return [*planners, *sorted(extra)]


def _failure_kinds(summary: pd.DataFrame) -> list[str]:
    """The failure kinds counted in a summary (its ``failure_<kind>`` columns, in order)."""
    return [c[len("failure_"):] for c in summary.columns if c.startswith("failure_")]


def _success_radii(summary: pd.DataFrame) -> list[str]:
    """The radii of a summary's ``success_rate_r<radius>`` columns, as written there."""
    return [c[len("success_rate_r"):] for c in summary.columns
            if c.startswith("success_rate_r")]


def _random_starts(st: dict, cfg: ReportConfig,
                   save: Callable[[Figure, str], str]) -> tuple[list, dict]:
    """Both start sets beside the paper's problem and the geodesic one: rates, other seeds,
    the outcome map, the failure kinds and the success radii."""
    hard, like = st[LEAD_RS], st[LEAD_PAPER_LIKE]
    numbers: dict = {}
    same = hard["settings"]["starts"] == st[PAPER_RS]["settings"]["starts"]
    blocks: list = [Paragraph(
        f"From random starts. Hard set: {starts_text(hard['settings']['starts'])}, "
        + ("the same pairs as the paper's problem's random-start study. " if same else
           "not the pairs of the paper's problem's random-start study. ")
        + f"Paper-like set: {starts_text(like['settings']['starts'])}. Success rates with "
        "Wilson 95% intervals, the main model seed of each learned planner; every run at most "
        f"{hard['settings']['guidance']['max_steps']} steps. Sources: "
        + ", ".join(f"`runs/{name}/`" for name, _ in _RATE_STUDIES) + ".")]
    cells = {name: by_planner(st[name]["summary"], st[name]["settings"])
             for name, _ in _RATE_STUDIES}
    rate_planners = _with_study_only(cfg.planners, *cells.values())
    numbers["random_starts"] = {name: {p: rate(r) for p, r in cells[name].items()}
                                for name, _ in _RATE_STUDIES}
    blocks.append(Table(["planner", *(label for _, label in _RATE_STUDIES)],
                        [[p, *(rate_cell(cells[name][p]) if p in cells[name] else "-"
                               for name, _ in _RATE_STUDIES)] for p in rate_planners],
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
                    row.append(rate_cell(records(c)[0]) if len(c) else "-")
                if row[2:] != ["-", "-"]:
                    rows.append(row)
        blocks.append(Table(["planner", "model seed", "ours, hard starts",
                             "paper's problem, hard starts"], rows,
                            caption=f"Other training seeds: the models of "
                                    f"{seeds_text(spread['seeds'])} on the first "
                                    f"{spread['starts']} hard starts"))
    blocks.append(FigureBlock(save(fig_random_outcomes(cfg.world, hard["results"], hard["traj"],
                                                       "koopman",
                                                       hard["settings"]["models"]["seed"],
                                                       "lead"),
                                   "random_starts_lead_koopman.png"),
                              "Our lead planner with the Koopman model: follower start "
                              "positions of the hard set by outcome", width_percent=45))

    # --- failure kinds and the success radii
    kinds = _failure_kinds(hard["summary"])
    numbers["failures"] = {name: {p: {k: int(r[f"failure_{k}"]) for k in kinds}
                                  for p, r in cells[name].items()} for name, _ in _RATE_STUDIES}
    blocks.append(Table(["study", "planner", "reached", *kinds],
                        [[label, p, str(int(r["successes"])),
                          *(str(int(r[f"failure_{k}"])) for k in kinds)]
                         for name, label in _RATE_STUDIES for p, r in cells[name].items()],
                        caption="How the runs failed (guidance.classify_run): collision; "
                                "standstill, the leader stopped; pinned, the follower held on "
                                "an obstacle's margin; near_miss, he came within the near-miss "
                                "distance; wandering, anything else; error, the run raised"))
    radii = _success_radii(hard["summary"])
    numbers["success_radii"] = {
        name: {p: {rad: float(r[f"success_rate_r{rad}"]) for rad in radii}
               for p, r in cells[name].items()} for name, _ in _RATE_STUDIES}
    blocks.append(Table(
        ["planner", *(f"{label}, within {rad}" for _, label in _RATE_STUDIES for rad in radii)],
        [[p, *(percent(cells[name][p][f"success_rate_r{rad}"])
               if p in cells[name] else "-" for name, _ in _RATE_STUDIES for rad in radii)]
         for p in rate_planners],
        caption="Share of the runs in which the follower came within each radius of the "
                "destination before any collision"))
    return blocks, numbers


def _planning(inp: Inputs, cfg: ReportConfig) -> tuple[list, dict]:
    """Planning time per step of both problems: the timing stage's (one process, one thread),
    our problem's over the paper's with its interval, and the hard random-start studies' own
    times (under parallel load)."""
    st, bench = inp.studies, inp.bench
    planning: dict = {}
    rows = []
    for p in cfg.planners:
        row = [p]
        planning[p] = {}
        for leader in ("lead", "paper"):
            cell = bench["planners"][leader][p]
            planning[p][leader] = {"median": cell["median_ms"], "p95": cell["p95_ms"]}
            row += [num(cell["median_ms"]), num(cell["p95_ms"])]
        r = bench["lead_over_paper"][p]
        planning[p]["lead_over_paper"] = r
        row.append(ratio_interval(r))
        for leader, name in (("lead_random", LEAD_RS), ("paper_random", PAPER_RS)):
            res = main_rows(st[name]["results"], st[name]["settings"])
            res = res[(res.planner == p) & (res.failure != "error")]
            planning[p][leader] = {"median": float(res.planning_ms_median.median()),
                                   "p95": float(res.planning_ms_p95.median())}
            row += [num(planning[p][leader]["median"]), num(planning[p][leader]["p95"])]
        rows.append(row)
    table = Table(
        ["planner", "ours: median", "ours: p95", "paper's: median", "paper's: p95",
         "ours / paper's (median)", "study, ours: median", "study, ours: p95",
         "study, paper's: median", "study, paper's: p95"], rows,
        caption=f"Planning time per step [ms] over {bench_starts(bench)}, median and 95th "
                f"percentile over every step ({bench_source(bench)}); the ratio's 95% bootstrap "
                "interval is over starts. The study columns are the hard random-start studies' "
                "own times, taken under parallel load (two workers on the machine's cores): "
                "the median over runs of each run's median and 95th percentile")
    return [table], {"planning_ms": planning}


def _paired_costs(paper: pd.DataFrame, lead: pd.DataFrame) -> pd.DataFrame:
    """Runs of the same (planner, start, model_seed) in the two studies' results where both
    reached: columns planner, start, model_seed, control_cost_paper, control_cost_lead."""
    keys = ["planner", "start", "model_seed"]
    a = paper[paper.success.astype(bool)][[*keys, "control_cost"]]
    b = lead[lead.success.astype(bool)][[*keys, "control_cost"]]
    return a.merge(b, on=keys, suffixes=("_paper", "_lead"))


def _first_condition(study: dict) -> str:
    return study["settings"]["conditions"][0]["name"]


def _control_cost(st: dict, cfg: ReportConfig) -> tuple[list, dict]:
    """The leader's control cost on the hard-start runs where both problems reach."""
    hard = st[LEAD_RS]
    pairs = _paired_costs(st[PAPER_RS]["results"][st[PAPER_RS]["results"].condition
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
    r_lead, r_paper = (st[n]["settings"]["leader"]["r"] for n in (LEAD_RS, PAPER_RS))
    blocks = [Paragraph(
        "Control cost per run, sum over steps of u^T R u with the leader's R = "
        f"{diag(r_lead)} for ours and {diag(r_paper)} for the paper's problem, on the "
        "runs where both reach: the rows of the two hard-start studies paired by planner, start "
        "and model seed."),
        Table(["planner", "runs where both reach", "ours: median",
               "paper's: median", "median ratio ours / paper's", "ours lower"],
              rows, caption="Leader control cost per run where both problems reach")]
    return blocks, {"control_cost": costs}


def _robustness(st: dict, cfg: ReportConfig) -> tuple[list, dict]:
    """Both problems under each robustness condition of the true follower."""
    rb, rbl = st[ROBUST], st[ROBUST_LEAD]
    robust, rows = {}, []
    for c in rbl["settings"]["conditions"]:
        name = c["name"]
        robust[name] = {}
        a = by_planner(rb["summary"], rb["settings"], name)
        b = by_planner(rbl["summary"], rbl["settings"], name)
        for p in [p for p in _with_study_only(cfg.planners, a, b) if p in a or p in b]:
            robust[name][p] = {"paper": rate(a[p]) if p in a else None,
                               "lead": rate(b[p]) if p in b else None}
            rows.append([name, p, rate_cell(a[p]) if p in a else "-",
                         rate_cell(b[p]) if p in b else "-"])
    blocks = [Paragraph(
        "Robustness: the planners keep their nominal models while the true follower differs, "
        f"on {rbl['settings']['starts']['count']} hard start pairs per condition, the draws "
        f"paired across planners and problems. {conditions_text(rbl['settings']['conditions'])}"
        ". Sources: `runs/robustness/`, `runs/robustness_lead/`."),
        Table(["condition", "planner", "paper's problem", "ours"], rows,
              caption="Reached / runs (rate) [Wilson 95% interval] under each condition")]
    return blocks, {"robustness": robust}
