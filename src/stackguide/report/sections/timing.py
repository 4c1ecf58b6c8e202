"""Section "Planning time per step, measured alone", from metrics/bench.json (stage bench)."""

from __future__ import annotations

from stackguide.report.document import Heading, Paragraph, Table
from stackguide.report.formatting import num, ratio_interval
from stackguide.report.inputs import Inputs, ReportConfig
from stackguide.report.sections.common import bench_source, bench_starts


def section(inp: Inputs, cfg: ReportConfig) -> tuple[list, dict]:
    """Every planner under every leader problem of the timing stage: pooled median, p95 and
    its tail ratio, runs reached; each planner over the baseline per problem and our problem
    over the paper's, with bootstrap intervals over starts. The numbers: under "timing"."""
    bench = inp.bench
    problems = [q for q in cfg.leaders if q in bench["planners"]]  # the paper's first
    planners = [p for p in (*cfg.planners, "no_model")
                if any(p in bench["planners"][q] for q in problems)]
    rows = []
    for p in planners:
        row = [p]
        for q in problems:
            c = bench["planners"][q].get(p)
            row += (["-"] * 4 if c is None else
                    [num(c["median_ms"]), num(c["p95_ms"]), num(c["p95_over_median"], 2),
                     f"{c['reached']}/{c['runs']}"])
        rows.append(row)
    ratio_rows = [[p, *(ratio_interval(bench["over_baseline"][q][p])
                        if p in bench["over_baseline"].get(q, {}) else "-" for q in problems),
                   ratio_interval(bench["lead_over_paper"][p]) if p in bench["lead_over_paper"]
                   else "-"] for p in planners]
    blocks = [
        Heading("Planning time per step, measured alone"),
        Paragraph(
            f"Every planner under every leader problem, closed on the true follower from "
            f"{bench_starts(bench)}: {bench_source(bench)}, {bench['machine']['seconds']:.0f} s "
            "of closed loops. For each start every (problem, planner) runs before the next "
            "start, so the machine's load falls on all of them alike. The studies' own times "
            "elsewhere in this report are times under parallel load. Source: "
            "`metrics/bench.json`, every step in `metrics/bench_steps.csv`."),
        Table(["planner", *(f"{q}: {h}" for q in problems
                            for h in ("median [ms]", "p95 [ms]", "p95 / median", "reached"))],
              rows, caption="Planning time per step (the whole plan() call), pooled over every "
                            "step of every start"),
        Table(["planner", *(f"over model_based, {q}" for q in problems),
               "lead over paper (same planner)"], ratio_rows,
              caption="Ratios of median planning time per step, with 95% bootstrap intervals "
                      f"over starts ({bench['bootstrap']['resamples']} resamples, percentile)")]
    return blocks, {"timing": {"planners": bench["planners"],
                               "over_baseline": bench["over_baseline"],
                               "lead_over_paper": bench["lead_over_paper"]}}
