"""What a model buys, paired over the same starts: the counts against a loop over the starts,
the sign test against its closed form, and the pairing by start (not by row order)."""

import math

import numpy as np
import pandas as pd
import pytest

from stackguide.analysis.paired import paired_rows, verdict


def run(planner, seed, start, success, steps, cost=10.0, reason=None, sep=0.5, swept=0.3):
    return {"planner": planner, "model_seed": seed, "condition": "nominal", "start": start,
            "success": success, "reason": reason or ("reached" if success else "max_steps"),
            "steps": steps, "control_cost": cost, "min_separation": sep,
            "min_swept_clearance_follower": swept}


def test_counts_steps_and_the_sign_test_match_a_loop_over_the_starts():
    rng = np.random.default_rng(3)
    won = rng.random(40) < 0.9
    base_won = rng.random(40) < 0.6
    steps, base_steps = rng.integers(20, 60, 40), rng.integers(30, 90, 40)
    rows = [run("koopman", 0, i, bool(won[i]), int(steps[i]), reason=None if won[i] else
                "collision_follower") for i in range(40)]
    rows += [run("koopman", 1, i, False, 150) for i in range(10)]  # another seed: not paired
    rows += [run("no_model", -1, i, bool(base_won[i]), int(base_steps[i])) for i in range(40)]
    # rows of the baseline in reverse order: pairing is by start, not by position
    df = pd.DataFrame(rows[:50] + rows[50:][::-1])
    (row,) = paired_rows(df, model_seed=0)
    gained = int(sum(w and not b for w, b in zip(won, base_won, strict=True)))
    lost = int(sum(b and not w for w, b in zip(won, base_won, strict=True)))
    assert (row["runs"], row["reached"], row["reached_baseline"]) == (40, won.sum(),
                                                                      base_won.sum())
    assert (row["gained"], row["lost"]) == (gained, lost)
    both = won & base_won
    assert row["median_steps_saved"] == np.median((base_steps - steps)[both])
    assert row["unsafe_ends"] == (~won).sum() and row["unsafe_ends_baseline"] == 0
    # exact two-sided sign test: 2 P(X >= max) for X ~ Bin(g + l, 1/2), capped at 1
    n, k = gained + lost, max(gained, lost)
    closed = min(1.0, 2 * sum(math.comb(n, j) for j in range(k, n + 1)) / 2 ** n)
    assert row["p_value"] == pytest.approx(closed, rel=1e-12)


def test_the_verdict_needs_the_test_to_reject_a_tie():
    """8 gained, 1 lost: p = 2 * 10 / 512 = 0.039 -> more reached; 5 against 2: p = 0.45."""
    def study(gained, lost, ties):
        rows, i = [], 0
        for won, base in [(True, False)] * gained + [(False, True)] * lost + [(True, True)] * ties:
            rows += [run("dmd", 0, i, won, 30), run("no_model", -1, i, base, 40)]
            i += 1
        return paired_rows(pd.DataFrame(rows), model_seed=0)[0]

    strong = study(8, 1, 20)
    assert strong["p_value"] == pytest.approx(20 / 512)
    assert verdict(strong) == "more reached"
    assert verdict(study(1, 8, 20)) == "fewer reached"
    weak = study(5, 2, 20)
    assert weak["p_value"] == pytest.approx(2 * (21 + 7 + 1) / 128)
    assert verdict(weak) == "no difference in reaching"
    assert verdict(study(0, 0, 20)) == "no difference in reaching"


def test_a_study_without_the_baseline_pairs_nothing():
    df = pd.DataFrame([run("dmd", 0, 0, True, 30)])
    assert paired_rows(df, model_seed=0) == []
