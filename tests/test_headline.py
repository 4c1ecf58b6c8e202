"""The headline metrics: each number recomputed from the rows it summarises, bad sources
refused with one line naming the file and field, and DVC's views of them without warnings."""

import json
import math
import subprocess
import sys
from pathlib import Path

import forkserver
import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stackguide.analysis import headline
from stackguide.base.errors import StageError
from stages import stage_argv

ROOT = Path(__file__).resolve().parents[1]
DVC = Path(sys.executable).parent / "dvc"


@settings(max_examples=60, deadline=None)
@given(rows=st.lists(st.tuples(st.sampled_from(["koopman", "nn", "model_based"]),
                               st.integers(1, 50), st.floats(0, 1)), min_size=1, max_size=12))
def test_a_success_rate_pools_every_condition_and_seed(tmp_path_factory, rows):
    table = pd.DataFrame([{"condition": f"c{i % 3}", "planner": p, "model_seed": i,
                           "runs": runs, "successes": int(frac * runs)}
                          for i, (p, runs, frac) in enumerate(rows)])
    path = tmp_path_factory.mktemp("study") / "summary.csv"
    table.to_csv(path, index=False)
    rates = headline.success_rates(path)
    assert set(rates) == set(table.planner)
    for planner, rate in rates.items():  # brute force: count the runs one by one
        outcomes = [ok for _, r in table[table.planner == planner].iterrows()
                    for ok in [1] * r.successes + [0] * (r.runs - r.successes)]
        assert rate == pytest.approx(np.mean(outcomes), rel=1e-15)


def test_the_prediction_error_is_at_the_largest_size_by_number(tmp_path):
    # "n7500" > "n10000" as strings: the largest N must be found by its number
    path = tmp_path / "prediction.json"
    path.write_text(json.dumps({"koopman": {f"n{n}": {"pos_10_mean": n / 1e4}
                                            for n in (2500, 7500, 10000)}}))
    assert headline.prediction_errors(path) == {"koopman": 1.0}


@pytest.mark.parametrize(("name", "content", "message"), [
    ("prediction.json", '{"koopman": {"n10": {"pos_10_mean": NaN}}}',
     "field koopman.n10.pos_10_mean: expected a finite number, got nan"),
    ("prediction.json", '{"koopman": {"n10": {}}}', "field koopman.n10.pos_10_mean is missing"),
    ("prediction.json", '{"koopman": {"ten": {"pos_10_mean": 1}}}', "sizes must be named n<N>"),
    ("prediction.json", '[1, 2]', "expected a JSON object, got list"),
    ("prediction.json", '{"koopman": ', "not valid JSON"),
    ("ablation.json", '{"koopman": {"err_pos_10_mean": "0.5"}}',
     "expected a finite number, got '0.5'"),
    ("summary.csv", "planner,runs\nkoopman,3\n", "successes"),
    ("summary.csv", "planner,runs,successes\nkoopman,3,4\n", "0 <= successes <= runs"),
    ("summary.csv", "planner,runs,successes\n", "no rows"),
    ("summary.csv", "planner,runs,successes\nnn,4,1\nkoopman,16,\n",
     "row 2, column successes: '' is not a count (expected an integer >= 0)"),
    ("summary.csv", "planner,runs,successes\nkoopman,,3\n",
     "row 1, column runs: '' is not a count"),
    ("summary.csv", "planner,runs,successes\nkoopman,16,three\n",
     "row 1, column successes: 'three' is not a count"),
    ("summary.csv", "planner,runs,successes\nkoopman,16,2.5\n",
     "row 1, column successes: '2.5' is not a count"),
    ("summary.csv", "planner,runs,successes\nkoopman,16,NaN\n",
     "row 1, column successes: 'NaN' is not a count"),
    ("summary.csv", "planner,runs,successes\nkoopman,16,-1\n",
     "row 1, column successes: '-1' is not a count"),
    ("summary.csv", "planner,runs,successes\n,16,3\n", "row 1, column planner: empty"),
    ("numbers.json", '{"claims": {"a": "maybe"}}', "unknown verdicts ['maybe']"),
    ("numbers.json", '{"claims": []}', "field claims: expected a mapping"),
])
def test_a_bad_source_is_one_line_naming_file_and_field(tmp_path, name, content, message):
    path = tmp_path / name
    path.write_text(content)
    read = {"prediction.json": headline.prediction_errors, "ablation.json":
            headline.ablation_errors, "summary.csv": headline.success_rates,
            "numbers.json": headline.claim_counts}[name]
    with pytest.raises(StageError) as err:
        read(path)
    assert str(path) in str(err.value) and message in str(err.value)
    assert "\n" not in str(err.value)


@pytest.mark.slow
def test_the_stage_writes_the_numbers_of_its_sources_or_nothing(tmp_path):
    """The stage on the full study's committed outputs: each file's numbers recomputed from
    the detail files; then one source damaged, and the old output stays as it was."""
    q = ROOT
    out = tmp_path / "headline"
    cfg = headline.HeadlineConfig()
    # the group studies the committed full study holds (docs/results.md says which it lacks)
    groups = {s: c for s, c in cfg.group_studies.items()
              if (q / "runs" / s / "summary.csv").exists()}
    argv = [*stage_argv("headline"), f"metrics={q / 'metrics'}", f"runs={q / 'runs'}",
            f"group_studies={{{','.join(f'{s}:{c}' for s, c in groups.items())}}}",
            f"numbers={q / 'reports' / 'numbers.json'}", f"out={out}"]
    forkserver.run(argv, check=True, capture_output=True, text=True, cwd=tmp_path)
    files = {p.name: json.loads(p.read_text()) for p in out.glob("*.json")}
    assert set(files) == {"prediction_pos_err_10.json", "ablation_pos_err_10.json",
                          "claims.json"} | {f"{s}_success.json" for s in cfg.studies} | {
                              f"{s}_{c}_success.json" for s, c in groups.items()}
    models = pd.read_csv(q / "metrics" / "prediction_models.csv")
    largest = models[models.n == models.n.max()]
    for learner, err in files["prediction_pos_err_10.json"].items():
        assert err == pytest.approx(largest[largest.learner == learner].pos_10.mean(), rel=1e-6)
    for study in cfg.studies:  # recounted from one row per closed-loop run
        results = pd.read_csv(q / "runs" / study / "results.csv")
        rates = files[f"{study}_success.json"]
        assert set(rates) == set(results.planner.fillna("none"))
        for planner, rate in rates.items():
            rows = results[results.planner.fillna("none") == planner]
            assert rate == pytest.approx((rows.reason == "reached").mean(), rel=1e-12)
    for study, condition in groups.items():  # one group size, recounted from the runs
        results = pd.read_csv(q / "runs" / study / "results.csv")
        rows = results[results.condition == condition]
        rates = files[f"{study}_{condition}_success.json"]
        assert set(rates) == set(rows.planner)
        for planner, rate in rates.items():
            mine = rows[rows.planner == planner]
            assert rate == pytest.approx((mine.reason == "reached").mean(), rel=1e-12)
    verdicts = json.loads((q / "reports" / "numbers.json").read_text())["claims"].values()
    assert sum(files["claims.json"].values()) == len(verdicts)
    assert all(math.isfinite(v) for f in files.values() for v in f.values())

    before = {p.name: p.read_bytes() for p in out.iterdir()}
    damaged = tmp_path / "runs"
    for study in (*cfg.studies, *groups):
        (damaged / study).mkdir(parents=True)
        (damaged / study / "summary.csv").write_bytes((q / "runs" / study /
                                                       "summary.csv").read_bytes())
    (damaged / cfg.studies[-1] / "summary.csv").write_text("planner,runs\nkoopman,3\n")
    res = forkserver.run([*argv[:-4], f"runs={damaged}", *argv[-3:]], capture_output=True,
                         text=True, cwd=tmp_path)
    assert res.returncode == 2 and res.stderr.count("\n") == 1, res.stderr
    assert "summary.csv" in res.stderr and "successes" in res.stderr
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


def dvc(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([str(DVC), *args], cwd=ROOT, capture_output=True, text=True)


def test_dvc_metrics_show_fits_a_screen_without_warnings():
    res = dvc("metrics", "show", "--md")
    assert res.returncode == 0 and not res.stderr.strip(), res.stderr
    header = res.stdout.splitlines()[0]
    # Path, a column per learner or planner (9 with none and herding), and claims.json's four
    # verdict counts
    assert header.count("|") - 1 <= 14, header
    rows = [line for line in res.stdout.splitlines()[2:] if line.startswith("|")]
    assert len(rows) == 2 * 11  # the eleven headline files of each profile, each filled in
    # (quick/.gitignore lets the quick profile's headline files into git for this view)
    assert all(line.count(" - ") < line.count("|") - 1 for line in rows), res.stdout


def test_dvc_plots_show_without_warnings(tmp_path):
    res = dvc("plots", "show", "-o", str(tmp_path / "plots"))
    assert res.returncode == 0 and not res.stderr.strip(), res.stderr
    assert "WARNING" not in res.stdout and "could not find" not in res.stdout, res.stdout
