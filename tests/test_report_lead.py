"""The study report on synthetic stage outputs (tests/report_inputs.py): the lead section's
numbers against values recomputed here from the synthetic CSVs and trajectories, the mechanism
paragraph, the settings read from the outputs (never typed in), and each claim function both
ways."""

import json
import os
import re
import sys
from pathlib import Path

import forkserver
import numpy as np
import pandas as pd
import pytest
import report_inputs as ri

from stackguide.report import claims as cl

ROOT = Path(__file__).resolve().parents[1]
RATE_STUDIES = ("random_starts_lead", "random_starts_lead_paper_like", "random_starts",
                "random_starts_geodesic")


def wilson(k: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """The Wilson score interval, written out again here."""
    p = k / n
    c = (p + z**2 / (2 * n)) / (1 + z**2 / n)
    h = z * np.sqrt(p * (1 - p) / n + z**2 / (4 * n**2)) / (1 + z**2 / n)
    return (0.0 if k == 0 else c - h), (1.0 if k == n else c + h)


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    """The synthetic outputs and the report the real stage builds from them."""
    root = tmp_path_factory.mktemp("study")
    configs = ri.write_all(root)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(ROOT / "src"), *filter(None, [os.environ.get("PYTHONPATH")])]))
    res = forkserver.run(
        [sys.executable, str(ROOT / "stages" / "report.py"), "profile=synthetic",
         f"tables={root / 'reports' / 'tables'}", f"metrics={root / 'metrics'}",
         f"runs={root / 'runs'}", f"out={root / 'reports'}"],
        capture_output=True, text=True, cwd=root, env=env)
    assert res.returncode == 0, res.stderr
    return {"root": root, "configs": configs,
            "md": (root / "reports" / "study.md").read_text(),
            "html": (root / "reports" / "study.html").read_text(),
            "numbers": json.loads((root / "reports" / "numbers.json").read_text())}


def results(study, name):
    return pd.read_csv(study["root"] / "runs" / name / "results.csv")


def main(df, condition="nominal"):
    return df[(df.condition == condition) & df.model_seed.isin([ri.SEED, -1])]


def trajectory(study, leader, planner, start):
    with np.load(study["root"] / "runs" / "guide" / planner / leader / start /
                 "trajectory.npz") as z:
        return {k: z[k] for k in z.files}


# ---------------------------------------------------------------------------- the lead section
def test_the_lead_section_is_the_headline_and_comes_first(study):
    md = study["md"]
    head = md.index("## Headline (ours): a leader problem that guides")
    assert head < md.index("## Why the paper's leader problem fails") < md.index(
        "## The paper's claims") < md.index("## Table 1")
    intro = md[:head]
    assert "The headline is ours, and it comes first" in intro
    assert (study["root"] / "reports" / "figures" / "guidance_lead.png").stat().st_size > 1000
    assert "data:image/png;base64," in study["html"]


def test_the_lead_outcomes_are_the_guide_runs(study):
    lead = study["numbers"]["lead"]["guide"]
    for p in ri.PLANNERS:
        for s in ri.STARTS:
            summary = json.loads((study["root"] / "runs" / "guide" / p / "lead" / s /
                                  "summary.json").read_text())
            assert lead[p][s] == summary["reason"]
            assert f"{summary['reason']}, {summary['steps']} steps" in study["md"]
    assert lead["dmd"]["C"] == "max_steps"  # the synthetic pinned run


def test_random_start_rates_and_intervals_are_recounted_from_the_results(study):
    got = study["numbers"]["lead"]["random_starts"]
    assert set(got) == set(RATE_STUDIES)
    for name in RATE_STUDIES:
        res = main(results(study, name))
        assert set(got[name]) == set(res.planner)
        for p, rows in res.groupby("planner"):
            k, n = int(rows.success.sum()), len(rows)
            cell = got[name][p]
            assert (cell["successes"], cell["runs"]) == (k, n), (name, p)
            lo, hi = wilson(k, n)
            assert cell["lo"] == pytest.approx(lo, abs=1e-5)
            assert cell["hi"] == pytest.approx(hi, abs=1e-5)
            assert f"{k}/{n} ({100 * k / n:.0f}%) [{100 * lo:.0f}%, {100 * hi:.0f}%]" in study["md"]
    # the seed spread of the lead study is shown too
    spread = results(study, "random_starts_lead")
    assert sorted(set(spread.model_seed)) == [-1, ri.SEED, *ri.SPREAD]
    assert (f"the models of seeds {ri.SPREAD[0]} and {ri.SPREAD[1]} on the first "
            f"{ri.SPREAD_STARTS} hard starts") in study["md"]


def test_failure_kinds_and_success_radii_are_recounted(study):
    failures = study["numbers"]["lead"]["failures"]
    radii = study["numbers"]["lead"]["success_radii"]
    for name in RATE_STUDIES:
        res = main(results(study, name))
        for p, rows in res.groupby("planner"):
            counts = rows.failure.fillna("").value_counts()
            for kind, n in failures[name][p].items():
                assert n == int(counts.get(kind, 0)), (name, p, kind)
            assert sum(failures[name][p].values()) + int(rows.success.sum()) == len(rows)
            for r in ("0.5", "1.0"):
                assert radii[name][p][r] == pytest.approx(rows[f"success_r{r}"].mean(),
                                                          abs=1e-6)
    kinds = set(failures["random_starts"]["koopman"])
    assert {"standstill", "pinned", "near_miss", "wandering", "error"} <= kinds


def bench_steps(study):
    return pd.read_csv(study["root"] / "metrics" / "bench_steps.csv")


def test_planning_times_per_step_lead_against_paper(study):
    """The timing stage's steps recounted: medians and p95 of the whole plan() call, our
    problem over the paper's; the studies' own times beside them."""
    got = study["numbers"]["lead"]["planning_ms"]
    steps = bench_steps(study)
    for p in ri.PLANNERS:
        for leader in ("lead", "paper"):
            ms = steps[(steps.problem == leader) & (steps.planner == p)].plan_ms
            assert len(ms) > 20 * (len(ri.STARTS) + ri.BENCH_RANDOM)
            assert got[p][leader]["median"] == pytest.approx(np.median(ms), rel=1e-12)
            assert got[p][leader]["p95"] == pytest.approx(np.percentile(ms, 95), rel=1e-12)
        r = got[p]["lead_over_paper"]
        assert r["ratio"] == pytest.approx(got[p]["lead"]["median"] / got[p]["paper"]["median"])
        assert r["lo"] <= r["ratio"] <= r["hi"]
        for key, name in (("lead_random", "random_starts_lead"), ("paper_random",
                                                                 "random_starts")):
            rows = main(results(study, name))
            rows = rows[(rows.planner == p) & (rows.failure != "error")]
            assert got[p][key]["median"] == pytest.approx(rows.planning_ms_median.median())
            assert got[p][key]["p95"] == pytest.approx(rows.planning_ms_p95.median())
    # the synthetic lead planner is slower (ri.BENCH_MS): the table says so per planner
    assert got["koopman"]["lead"]["median"] > got["koopman"]["paper"]["median"]
    assert "under parallel load" in study["md"]


def test_control_cost_is_paired_by_planner_start_and_model_seed(study):
    paper = results(study, "random_starts")
    lead = results(study, "random_starts_lead")
    cost = {}
    for frame, which in ((paper, "paper"), (lead, "lead")):
        for r in frame[frame.success].itertuples():
            cost.setdefault((r.planner, r.start, r.model_seed), {})[which] = r.control_cost
    both = {k: v for k, v in cost.items() if len(v) == 2}
    got = study["numbers"]["lead"]["control_cost"]
    assert sum(c["pairs"] for c in got.values()) == len(both) > 0
    for p in ri.PLANNERS:
        mine = [v for k, v in both.items() if k[0] == p]
        assert got[p]["pairs"] == len(mine)
        if mine:
            assert got[p]["lead_median"] == pytest.approx(np.median([v["lead"] for v in mine]))
            assert got[p]["paper_median"] == pytest.approx(
                np.median([v["paper"] for v in mine]))
            assert got[p]["ratio_median"] == pytest.approx(
                np.median([v["lead"] / v["paper"] for v in mine]))
            assert got[p]["lead_lower"] == sum(v["lead"] < v["paper"] for v in mine)


def test_robustness_lead_against_the_paper_problem(study):
    got = study["numbers"]["lead"]["robustness"]
    assert set(got) == {c.name for c in ri.CONDITIONS}  # numbers.json sorts its keys
    for name, key in (("robustness", "paper"), ("robustness_lead", "lead")):
        res = results(study, name)
        for c in ri.CONDITIONS:
            rows = main(res, c.name)
            for p, g in rows.groupby("planner"):
                cell = got[c.name][p][key]
                assert (cell["successes"], cell["runs"]) == (int(g.success.sum()), len(g))
                assert cell["runs"] == ri.ROBUST_COUNT


def test_the_no_model_baseline_is_a_row_of_the_lead_tables_but_not_ours(study):
    """The lead studies' no-model baseline (a planner the guide runs do not have) gets its row in
    the headline's tables, and stays out of the range the text gives for our problem."""
    got, md = study["numbers"], study["md"]
    for name in ("random_starts_lead", "random_starts_lead_paper_like"):
        res = main(results(study, name))
        rows = res[res.planner == ri.NO_MODEL]
        k, n = int(rows.success.sum()), len(rows)
        assert n == ri.COUNT and got["lead"]["random_starts"][name][ri.NO_MODEL]["successes"] == k
        ours = res[res.planner.isin(ri.PLANNERS)].groupby("planner").success.mean()
        assert got["mechanism"]["rates"][name] == pytest.approx([ours.min(), ours.max()])
    rates = main(results(study, "random_starts_lead")).groupby("planner").success.mean()
    assert rates[ri.NO_MODEL] > rates[list(ri.PLANNERS)].max()  # the synthetic data: outside
    assert re.search(r"^\| no_model \| \d+/40 \(\d+%\) \[", md, re.M)
    for c in ri.CONDITIONS:
        assert got["lead"]["robustness"][c.name][ri.NO_MODEL]["paper"] is None
        assert got["lead"]["robustness"][c.name][ri.NO_MODEL]["lead"]["runs"] == ri.ROBUST_COUNT


# ---------------------------------------------------------------------------- the mechanism
def test_the_mechanism_paragraph_numbers_come_from_the_outputs(study):
    got = study["numbers"]["mechanism"]
    res = main(results(study, "random_starts"))
    failed = res[~res.success]
    assert got["paper_failures"] == len(failed)
    stuck = int(failed.failure.isin(["standstill", "pinned"]).sum())
    assert got["paper_failures_stuck"] == stuck
    assert got["paper_failures_stuck_share"] == pytest.approx(stuck / len(failed))
    # start geometry, from the study's trajectories and the guide runs
    with np.load(study["root"] / "runs" / "random_starts" / "trajectories.npz") as z:
        xl, xf = z["xl"][:, 0], z["xf"][:, 0]
    all_rows = results(study, "random_starts")
    first = [all_rows.index[all_rows.start == s][0] for s in range(ri.COUNT)]
    d = np.hypot(*(xl[first, :2] - xf[first, :2]).T)
    assert got["random_start_distance_median"] == pytest.approx(np.median(d))
    assert got["random_start_far_share"] == pytest.approx(np.mean(d > 1.0))  # lambda
    bearing = np.arctan2(9 - xl[first, 1], 9 - xl[first, 0])
    off = np.abs((np.arctan2(xl[first, 3], xl[first, 2]) - bearing + np.pi) % (2 * np.pi)
                 - np.pi)
    assert got["random_start_facing_away_share"] == pytest.approx(np.mean(off > np.pi / 2))
    for s, (l0, f0) in ri.STARTS.items():
        assert got["paper_start_distance"][s] == pytest.approx(np.hypot(l0[0] - f0[0],
                                                                        l0[1] - f0[1]))
    assert got["max_turn_rad"] == pytest.approx(ri.HORIZON * 0.2 * 2.0)
    md = study["md"]
    assert f"{stuck} ({100 * stuck / len(failed):.0f}%) end with the pair stuck" in md
    assert f"Within her {ri.HORIZON}-step horizon she turns at most" in md
    assert "nothing in it asks for his progress" in md


# ---------------------------------------------------------------------------- settings
def test_no_study_setting_is_typed_into_the_report(study):
    md = study["md"]
    # read from the outputs' config.json
    for text in (f"at most {ri.MAX_STEPS} steps", f"within {ri.REACH:g} of the destination",
                 f"the seed-{ri.SEED} models at N = {ri.N_MODELS}",
                 f"models of seeds {ri.SPREAD[0]} and {ri.SPREAD[1]} on the first "
                 f"{ri.SPREAD_STARTS} starts", "[0.6, 1.4]", "std 0.03", "std 0.07",
                 "the leader within 2.5 of the follower", "at least 2.5 from the destination",
                 "0.5 to 1.2 from the follower", "within 55 degrees",
                 f"receding horizon is {ri.HORIZON} steps", f"{ri.HORIZON}-step receding horizon",
                 "3 x 3 = 9 closed-loop lead policies", "for 8 steps",
                 f"on {ri.ROBUST_COUNT} hard start pairs per condition", "R_w = 0.05"):
        assert text in md, text
    # and never the shipped configs' values
    for text in ("150 steps", "seed-0", "seed-1 and seed-2", "[0.7, 1.3]", "std 0.02",
                 "within 2 of", "within 0.5 of the destination", "5-step", "0.6 to 1.1",
                 "65 degrees", "20 closed-loop", "first 30"):
        assert text not in md, text
    assert not re.search(r"(?<![\d.])150(?![\d.])", md)


# ---------------------------------------------------------------------------- claims
def test_every_claim_has_a_verdict_in_the_report(study):
    verdicts = study["numbers"]["claims"]
    rows = study["md"].splitlines()
    for claim, verdict in verdicts.items():  # the claims table prints the verdict recorded
        (row,) = [r for r in rows if r.startswith(f"| {claim} |")]
        assert row.endswith(f"| **{verdict}** |"), row
    fig3b = next(c for c in verdicts if "(Fig. 3b)" in c)
    assert verdicts[fig3b] == cl.PARTLY  # synthetic: NN best at every step
    premise = next(c for c in verdicts if "premise" in c)
    assert "by construction" in premise and verdicts[premise] == cl.REPRODUCED
    b = next(c for c in verdicts if "fails from B" in c)
    assert f"{ri.HORIZON}-step receding horizon" in b
    ratio = study["numbers"]["planning_ratio"]
    steps = bench_steps(study)
    paper = steps[steps.problem == "paper"]
    c = paper[paper.start == "C"]
    ms = {p: np.median(c[c.planner == p].plan_ms) for p in ("koopman", "model_based")}
    assert ratio["C"] == pytest.approx(ms["koopman"] / ms["model_based"])
    pooled = {p: np.median(paper[paper.planner == p].plan_ms) for p in ("koopman", "model_based")}
    assert ratio["pooled"] == pytest.approx(pooled["koopman"] / pooled["model_based"])
    # synthetic: 0.4 ms against 1.0 ms, its interval below the rule of one half
    assert ratio["pooled_hi"] < 0.5
    half = next(c for c in verdicts if "half the baseline" in c)
    assert verdicts[half] == cl.REPRODUCED
    assert "start C alone (Fig. 5a's start)" in study["md"]


def test_fig3a_claim_both_ways():
    good = cl.koopman_best_over_10({"koopman": 0.1, "nn": 0.2, "dmd": 0.3, "edmdc": 0.1}, 800)
    bad = cl.koopman_best_over_10({"koopman": 0.25, "nn": 0.2, "dmd": 0.3, "edmdc": 0.1}, 800)
    assert (good.verdict, bad.verdict) == (cl.REPRODUCED, cl.NOT_REPRODUCED)
    assert "N = 800" in good.ours


def test_fig3b_claim_all_three_ways():
    early_nn = {"koopman": 0.2, "nn": 0.1, "dmd": 0.2, "edmdc": 0.2}
    assert cl.nn_best_early(early_nn, {"koopman": 0.3, "nn": 0.4}).verdict == cl.REPRODUCED
    partly = cl.nn_best_early(early_nn, {"koopman": 0.5, "nn": 0.4})
    assert partly.verdict == cl.PARTLY
    assert "not worse than Koopman" in partly.rule
    equal = cl.nn_best_early(early_nn, {"koopman": 0.4, "nn": 0.4})  # not worse: partly
    assert equal.verdict == cl.PARTLY
    early_k = {"koopman": 0.05, "nn": 0.1, "dmd": 0.2, "edmdc": 0.2}
    assert cl.nn_best_early(early_k, {"koopman": 0.3, "nn": 0.4}).verdict == cl.NOT_REPRODUCED


def test_table1_claim_both_ways():
    assert cl.koopman_training_stable({100: 1.0, 200: 1.05}).verdict == cl.REPRODUCED
    assert cl.koopman_training_stable({100: 1.0, 200: 1.2}).verdict == cl.NOT_REPRODUCED


def test_fig4_claims_both_ways():
    assert cl.koopman_reaches_all(["A", "B", "C"], ["A", "B", "C"], 0.45).verdict == \
        cl.REPRODUCED
    miss = cl.koopman_reaches_all(["A"], ["A", "B", "C"], 0.45)
    assert miss.verdict == cl.NOT_REPRODUCED and "within 0.45" in miss.rule
    paper = cl.nn_fails_b_dmd_twice({"nn": ["B"], "dmd": ["B", "C"], "model_based": ["B"]}, 5)
    assert paper.verdict == cl.REPRODUCED
    assert "5-step receding horizon" in paper.claim and "property of that 5-step" in paper.rule
    assert "as here, where the baseline fails from B too" in paper.rule
    ours = cl.nn_fails_b_dmd_twice({"nn": ["A", "B"], "dmd": ["B", "C"], "model_based": []}, 7)
    assert ours.verdict == cl.NOT_REPRODUCED and "7-step" in ours.claim
    assert "here it does not" in ours.rule


def test_fig5_claims_both_ways():
    def half(ratio, lo, hi):
        return cl.koopman_half_time({"ratio": ratio, "lo": lo, "hi": hi},
                                    {"koopman": 1.0, "model_based": 4.0},
                                    {"koopman": 2.0, "model_based": 3.0}, "A, B, C", "C", 0.5)

    fast = half(0.25, 0.2, 0.5)  # the interval's upper end at the rule: reproduced
    assert fast.verdict == cl.REPRODUCED
    assert "ratio 0.25 [0.2, 0.5]" in fast.ours and "start C alone" in fast.ours
    assert "[0.501, 0.7]" in half(0.56, 0.501, 0.7).ours  # an end near the rule, to 3 digits
    assert "ratio 0.67" in fast.ours
    assert half(0.6, 0.51, 0.7).verdict == cl.NOT_REPRODUCED  # judged on the interval ...
    assert half(0.45, 0.3, 0.6).verdict == cl.UNDECIDED  # ... straddling the rule
    assert half(0.55, 0.5, 0.6).verdict == cl.UNDECIDED  # the lower end at the rule
    cost = {"koopman": 10.0, "model_based": 8.0, "nn": 7.0}
    assert cl.baseline_lowest_cost(cost, ["koopman", "model_based"], "C").verdict == \
        cl.REPRODUCED
    assert cl.baseline_lowest_cost(cost, ["nn", "model_based"], "C").verdict == \
        cl.NOT_REPRODUCED
    assert cl.baseline_lowest_cost(cost, ["koopman"], "C").verdict == cl.NOT_REPRODUCED


def test_premise_claim_both_ways():
    held = cl.follower_alone_fails(0, 100, 0.0, 0.037, 0.0, 0.05)
    assert held.verdict == cl.REPRODUCED
    assert "by construction" in held.claim and "R_w w^2 only (R_w = 0.05)" in held.rule
    assert "w = 0" in held.rule
    assert cl.follower_alone_fails(5, 40, 0.05, 0.26, 0.0, 0.05).verdict == cl.NOT_REPRODUCED


def test_what_the_model_buys_is_recounted_from_the_runs_start_by_start(study):
    """Each lead planner's paired row against no_model, recounted here by walking the starts
    of the synthetic results.csv; the headline paragraph carries the same verdicts; the
    bounds table's radii are calibration.json's."""
    labels = {("random_starts_lead", ""): "paper world, hard starts",
              ("random_starts_lead_paper_like", ""): "paper world, paper-like starts",
              ("random_starts_lead", "cluttered"): "cluttered world, hard starts",
              ("random_starts_lead_paper_like", "cluttered"): "cluttered world, paper-like starts"}
    paired = study["numbers"]["model_buys"]["paired"]
    assert set(paired) == set(labels.values())
    for (name, world), label in labels.items():
        df = main(pd.read_csv(study["root"] / "runs" / world / name / "results.csv"))
        base = {r.start: r for r in df[df.planner == ri.NO_MODEL].itertuples()}
        rows = {r["planner"]: r for r in paired[label]}
        assert set(rows) == set(df.planner) - {ri.NO_MODEL}
        for planner, row in rows.items():
            own = {r.start: r for r in df[df.planner == planner].itertuples()}
            starts = sorted(set(own) & set(base))
            gained = sum(own[s].success and not base[s].success for s in starts)
            lost = sum(base[s].success and not own[s].success for s in starts)
            saved = [base[s].steps - own[s].steps for s in starts
                     if own[s].success and base[s].success]
            assert (row["runs"], row["gained"], row["lost"]) == (len(starts), gained, lost)
            assert row["median_steps_saved"] == (np.median(saved) if saved else None) or (
                not saved and np.isnan(row["median_steps_saved"]))
    bounds = study["numbers"]["model_buys"]["bounds"]
    for world, folder in (("paper world", ""), ("cluttered world", "cluttered")):
        for learner, b in bounds[world].items():
            cal = json.loads((study["root"] / "runs" / folder / "calibrate" / learner
                              / "calibration.json").read_text())
            assert b["radius_m"] == cal["radius_m"] and b["coverage"] == cal["coverage"]
    intro = study["md"].split("\n## ")[0]  # the title and the paragraphs before any section
    assert "What the follower model buys" in intro
    for label, rows in paired.items():
        assert f"{label}: " in intro and all(r["planner"] in intro for r in rows)


def test_the_group_study_table_is_recounted_from_its_runs(study):
    """Several followers: each (k, planner) row's reached count, Wilson interval and failure
    kinds recounted from the synthetic results.csv; the settings read from its config.json
    (the synthetic group sizes, radius and step limits are not the shipped ones); the
    animation is of the largest group when none has three followers."""
    res = pd.read_csv(study["root"] / "runs" / "multi_follower" / "results.csv",
                      keep_default_na=False, na_values=[""])
    cfg = ri.multi_follower_config(study["root"])
    md = study["md"]
    for condition in cfg.conditions:
        k = condition.followers
        for planner in cfg.planners:
            rows = res[(res.condition == condition.name) & (res.planner == planner)]
            wins = int((rows.reason == "reached").sum())
            lo, hi = wilson(wins, len(rows))
            (line,) = [r for r in md.splitlines()
                       if r.startswith(f"| {k} | {planner} | {wins}/{len(rows)} | "
                                       f"[{100 * lo:.0f}%, {100 * hi:.0f}%] |")]
            for kind, n in rows.failure.dropna().value_counts().items():
                assert f"{n} {kind}" in line, (line, kind, n)
            cell = study["numbers"]["multi_follower"][condition.name][planner]
            assert (cell["runs"], cell["successes"]) == (len(rows), wins)
    steps = [ri.MAX_STEPS + 11 * (c.followers - 1) for c in cfg.conditions]
    assert f"step limits {steps[0]} (k = 1), {steps[1]} (k = 2) and {steps[2]} (k = 4)" in md
    assert "within 2.4 m of her, at least 0.6 m from her" in md
    assert (study["root"] / "reports" / "figures" / "multi_follower_koopman_k4.gif").exists()


def test_the_peer_table_is_recounted_from_its_runs(study):
    """The MPPI peer: each (start set, planner, K) row's reached count recounted from its
    synthetic results.csv beside the lead study's own; the time per step, the median over runs
    of each run's median; the target's verdict from those recounts; the knobs and K read from
    the cells' config.json (not the shipped ones)."""
    md, numbers = study["md"], study["numbers"]["peer_mppi"]
    lead_study = {"hard": "random_starts_lead", "paper_like": "random_starts_lead_paper_like"}
    for (kind, k), cfg in ri.peer_configs(study["root"]).items():
        res = pd.read_csv(Path(cfg.out) / "results.csv")
        lead = main(results(study, lead_study[kind]))
        for planner in ("koopman", "model_based"):
            rows, mine = res[res.planner == planner], lead[lead.planner == planner]
            wins = int((rows.reason == "reached").sum())
            ms, lead_ms = (float(np.median(r.planning_ms_median)) for r in (rows, mine))
            cell = numbers[kind][planner][f"k{k}"]
            assert (cell["runs"], cell["successes"]) == (len(rows), wins)
            assert cell["ms"] == pytest.approx(ms, rel=1e-12)
            lead_wins = int((mine.reason == "reached").sum())
            assert cell["target_met"] == (lead_wins >= wins and 5 * lead_ms <= ms)
            assert numbers[kind][planner]["lead"]["successes"] == lead_wins
            assert f"| {planner}, MPPI K={k} | {wins}/{len(rows)} (" in md
    assert "lambda = 0.02, noise std 1.1 m/s and 0.9 rad/s" in md
    assert "Samples K per step: 12 and 345" in md

