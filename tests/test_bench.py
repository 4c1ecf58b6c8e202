"""The timing stage: its ratios against exact truths, and a real run (a DMD model, the exact
follower, the no-model law) whose files are recounted here: interleaved by start, every step of
every closed loop, the summary's medians those of its rows; bad input stops it with one line."""

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from planning_helpers import FIT_DATA, dmd_model

from stackguide.bench import stats
from stages import run_stage

ROOT = Path(__file__).resolve().parents[1]

per_start = st.lists(st.lists(st.floats(0.05, 50.0), min_size=1, max_size=12), min_size=1,
                     max_size=6)


@settings(max_examples=30, deadline=None)
@given(times=per_start, scale=st.floats(0.01, 100.0), seed=st.integers(0, 2**32 - 1))
def test_a_planner_scale_times_slower_has_that_ratio_in_every_resample(times, scale, seed):
    """Resampling starts pairs both planners: when every step of one takes ``scale`` times the
    other's, every bootstrap sample's ratio is ``scale``, so the interval is the point."""
    den = [np.asarray(t) for t in times]
    r = stats.median_ratio([scale * t for t in den], den, resamples=200, seed=seed)
    assert r["ratio"] == pytest.approx(scale, rel=1e-12)
    assert r["lo"] == pytest.approx(scale, rel=1e-9) and r["hi"] == pytest.approx(scale,
                                                                                  rel=1e-9)


def test_the_interval_is_the_exact_bootstrap_distributions_percentiles():
    """Three starts: the bootstrap distribution is the 27 equally likely draws of starts, here
    enumerated; scipy's sampled percentile interval lands on its 2.5th and 97.5th percentiles."""
    rng = np.random.default_rng(4)
    num = [rng.lognormal(0.0, 0.3, k) * f for k, f in ((30, 1.0), (20, 2.0), (25, 4.0))]
    den = [rng.lognormal(0.0, 0.3, k) for k in (30, 20, 25)]
    exact = np.array([np.median(np.concatenate([num[i] for i in (a, b, c)]))
                      / np.median(np.concatenate([den[i] for i in (a, b, c)]))
                      for a in range(3) for b in range(3) for c in range(3)])
    r = stats.median_ratio(num, den, resamples=20000, seed=0)
    lo, hi = np.percentile(exact, [2.5, 97.5], method="inverted_cdf")  # of the discrete law
    spread = exact.max() - exact.min()
    assert abs(r["lo"] - lo) < 0.05 * spread and abs(r["hi"] - hi) < 0.05 * spread
    assert r["ratio"] == pytest.approx(np.median(np.concatenate(num))
                                       / np.median(np.concatenate(den)))


def test_pooled_times_are_over_every_step_of_every_start():
    times = [np.array([1.0, 2.0, 9.0]), np.array([3.0]), np.array([4.0, 5.0])]
    got = stats.pooled(times)
    flat = np.concatenate(times)
    assert got["median_ms"] == np.median(flat) == 3.5 and got["steps"] == 6
    assert got["p95_ms"] == np.percentile(flat, 95) and got["max_ms"] == 9.0
    assert got["p95_over_median"] == pytest.approx(got["p95_ms"] / 3.5)


# the stage on a small setting: two problems, three planners, A and one random start
SMALL = ["~problems.geodesic", "~planners.koopman", "~planners.nn", "~planners.edmdc",
         "named=[A]", "random.count=1", "guidance.max_steps=6", "bootstrap.resamples=100",
         "planners.dmd.solver.jit=false", "planners.model_based.solver.jit=false",
         "models.n=500", "models.seed=0", "models.bounds="]


@pytest.fixture(scope="module")
def models_dir(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("bench_models")
    dmd_model().save(root / "dmd" / "n500" / "s0", meta={"note": "test"}, **FIT_DATA)
    return root


@pytest.mark.slow
def test_a_run_times_every_step_interleaved_by_start(tmp_path, models_dir):
    out = tmp_path / "metrics"
    res = run_stage("bench", *SMALL, f"models.dir={models_dir}", f"out={out}", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    steps = pd.read_csv(out / "bench_steps.csv")
    summary = json.loads((out / "bench.json").read_text(),
                         parse_constant=lambda c: pytest.fail(f"non-strict JSON {c}"))
    pairs = [("paper", "dmd"), ("paper", "model_based"), ("lead", "dmd"),
             ("lead", "model_based"), ("lead", "no_model")]  # no_model plans the lead problem
    loops = steps.groupby("order").first()
    assert list(zip(loops.start, loops.problem, loops.planner, strict=True)) == [
        (s, *pair) for s in ("A", "r0") for pair in pairs]
    assert summary["starts"] == ["A", "r0"]
    assert summary["machine"]["threads"] == {"torch": 1, "blas": 1}  # numpy's BLAS too
    for (problem, planner), rows in steps.groupby(["problem", "planner"]):
        cell = summary["planners"][problem][planner]
        assert cell["steps"] == len(rows) and cell["runs"] == 2
        assert cell["median_ms"] == pytest.approx(np.median(rows.plan_ms), rel=1e-12)
        assert cell["p95_ms"] == pytest.approx(np.percentile(rows.plan_ms, 95), rel=1e-12)
        assert (rows.plan_ms >= rows.solver_ms - 1e-6).all()  # the call holds the solve
        for _, run in rows.groupby("order"):  # one row per step, as many as the loop ran
            assert list(run.step) == list(range(len(run))) and 1 <= len(run) <= 6
    r = summary["lead_over_paper"]["dmd"]
    med = {p: np.median(steps[(steps.problem == p) & (steps.planner == "dmd")].plan_ms)
           for p in ("lead", "paper")}
    assert r["ratio"] == pytest.approx(med["lead"] / med["paper"], rel=1e-12)
    assert set(summary["over_baseline"]["lead"]) == {"dmd", "no_model"}


@pytest.mark.parametrize("override, message", [
    ("named=[A,Z]", "named: no start preset 'Z'"),
    ("bootstrap.resamples=5", "bootstrap.resamples=5: expected an integer in 100..100000"),
    ("random.count=0", "random.count=0: expected at least 1"),
    ("models.dir=/nonexistent", "models.dir='/nonexistent': no model at"),
])
def test_bad_input_stops_before_any_timing(tmp_path, models_dir, override, message,
                                           store_untouched):
    out = tmp_path / "metrics"
    res = run_stage("bench", *SMALL, f"models.dir={models_dir}", f"out={out}", override,
                    cwd=tmp_path)
    assert res.returncode == 2, res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: bench: ") and message in lines[0], \
        res.stderr
    assert not out.exists() and store_untouched()
