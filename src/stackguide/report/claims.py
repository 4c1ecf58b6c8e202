"""The paper's claims, one function each: the numbers the claim needs in, a :class:`Claim` out
(the statement, the paper's number, ours, the rule, the verdict).

The functions know nothing about files: ``report.sections.claims`` takes the numbers from the stage
outputs and calls them, and the tests call them on synthetic numbers, each both ways. A verdict
is one of ``VERDICTS``; ``partly reproduced`` is used where the paper's claim has two halves and
only one holds, ``undecided`` where the claim is judged on an interval that straddles its rule.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

REPRODUCED = "reproduced"
PARTLY = "partly reproduced"
NOT_REPRODUCED = "not reproduced"
UNDECIDED = "undecided"
VERDICTS = (REPRODUCED, PARTLY, NOT_REPRODUCED, UNDECIDED)

# The paper's own numbers that its claims are stated in (quoted, not settings of ours)
PAPER_EARLY_STEPS = 3  # Fig. 3b: "the NN is best for the first ~3 steps"
PAPER_HORIZON = 10  # Fig. 3a/3b: 10-step predictions
PAPER_TABLE1_TRAIN = (0.178, 0.173, 0.172, 0.169)  # Table 1, Koopman train loss per N
STABLE_SPREAD = 0.10  # Table 1 rule: the loss varies by less than this fraction across N
PREMISE_CAP = 0.10  # the premise rule: the follower alone reaches in fewer than this share


@dataclass(frozen=True)
class Claim:
    """One judged claim; ``verdict`` is one of ``VERDICTS``."""

    claim: str
    paper: str
    ours: str
    rule: str
    verdict: str


def verdict(holds: bool) -> str:
    return REPRODUCED if holds else NOT_REPRODUCED


def _num(x: float, digits: int = 3) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "-"
    return f"{x:.{digits}g}" if abs(x) < 1e5 else f"{x:.2e}"


def _starts(starts: Sequence[str]) -> str:
    return ", ".join(starts) or "none"


def koopman_best_over_10(e10: Mapping[str, float], n: int) -> Claim:
    """Fig. 3a. ``e10``: learner -> mean over seeds of the 10-step state error on the paper's
    test trajectories at data size ``n``."""
    return Claim(
        f"Koopman predicts the follower better over {PAPER_HORIZON} steps than NN and DMD "
        "(Fig. 3a)",
        f"smallest {PAPER_HORIZON}-step error in 3 of 4 data sizes",
        ", ".join(f"{lr} {_num(v)}" for lr, v in e10.items()) + f" (N = {n})",
        f"Koopman's mean {PAPER_HORIZON}-step state error over seeds (the paper's test "
        f"trajectories) at N = {n} is below both NN's and DMD's",
        verdict(e10["koopman"] < min(e10["nn"], e10["dmd"])))


def nn_best_early(early: Mapping[str, float], late: Mapping[str, float]) -> Claim:
    """Fig. 3b. ``early`` / ``late``: learner -> mean position error over the whole test set
    (mean over seeds) over steps 1..PAPER_EARLY_STEPS / PAPER_EARLY_STEPS+1..PAPER_HORIZON.

    Reproduced: the NN is best early and Koopman below the NN later; partly reproduced: the NN
    is best early but not worse than Koopman later; not reproduced: the NN is not best early.
    """
    e, h = PAPER_EARLY_STEPS, PAPER_HORIZON
    best_early = early["nn"] == min(early.values())
    koopman_later = late["koopman"] < late["nn"]
    return Claim(
        f"The one-step NN predicts best for the first ~{e} steps, Koopman better after (Fig. 3b)",
        f"NN best in steps 1-{e} of one trajectory, Koopman best over {h}",
        f"steps 1-{e}: " + ", ".join(f"{lr} {_num(v)}" for lr, v in early.items())
        + f"; steps {e + 1}-{h}: " + ", ".join(f"{lr} {_num(v)}" for lr, v in late.items()),
        f"reproduced if the NN has the lowest mean position error over steps 1-{e} (whole test "
        f"set) and Koopman's is below the NN's over steps {e + 1}-{h}; partly reproduced if the "
        f"NN is best over steps 1-{e} but not worse than Koopman over steps {e + 1}-{h}; not "
        f"reproduced if the NN is not best over steps 1-{e}",
        (REPRODUCED if koopman_later else PARTLY) if best_early else NOT_REPRODUCED)


def koopman_training_stable(lifted_train: Mapping[int, float]) -> Claim:
    """Table 1. ``lifted_train``: data size N -> Koopman's mean lifted training loss."""
    values = [lifted_train[n] for n in sorted(lifted_train)]
    spread = max(values) / min(values) - 1
    return Claim(
        "Koopman training is stable across data sizes (Table 1)",
        "train loss " + " / ".join(str(v) for v in PAPER_TABLE1_TRAIN),
        " / ".join(_num(v) for v in values) + " (lifted loss, the paper's measure)",
        f"the paper's lifted training loss varies by less than {100 * STABLE_SPREAD:.0f}% "
        "across N", verdict(spread < STABLE_SPREAD))


def koopman_reaches_all(reached: Sequence[str], starts: Sequence[str],
                        reach_radius: float) -> Claim:
    """Fig. 4. ``reached``: the starts from which the Koopman planner reached."""
    return Claim(
        "Koopman guides the follower to the destination from all three starts (Fig. 4)",
        "reaches from A, B and C", f"reaches from {_starts(reached)}",
        f"reason `reached` (within {reach_radius:g} of the destination, no collision) from "
        f"every start ({_starts(starts)})", verdict(set(reached) >= set(starts)))


def nn_fails_b_dmd_twice(fails: Mapping[str, Sequence[str]], horizon: int) -> Claim:
    """Fig. 4 from start B. ``fails``: planner (nn, dmd, model_based) -> the starts from
    which it did not reach, with the paper's receding horizon of ``horizon`` steps."""
    base = list(fails.get("model_based", []))
    on_b = "B" in base
    return Claim(
        "The NN fails from B; DMD fails from two starts (Fig. 4), with the paper's "
        f"{horizon}-step receding horizon",
        "NN fails from B only (its prediction diverges near the diamond); DMD fails twice",
        f"NN fails from {_starts(fails['nn'])}; DMD from {_starts(fails['dmd'])}; the baseline, "
        f"which knows the follower, from {_starts(base)}",
        f"NN fails exactly from B and DMD from exactly two starts, every planner with the "
        f"paper's leader problem and its {horizon}-step receding horizon; the B outcome is a "
        f"property of that {horizon}-step problem, not of a model, "
        + ("as here, where the baseline fails from B too" if on_b
           else "wherever the baseline fails from B too (here it does not)"),
        verdict(list(fails["nn"]) == ["B"] and len(fails["dmd"]) == 2))


def koopman_half_time(ratio: Mapping[str, float], medians: Mapping[str, float],
                      detail: Mapping[str, float], starts: str, detail_start: str,
                      rule: float) -> Claim:
    """Fig. 5a, on the timing stage. ``ratio``: Koopman's pooled median plan() time over the
    baseline's under the paper's problem, with its bootstrap interval over starts (keys ratio,
    lo, hi); ``medians`` / ``detail``: planner -> median time per step [ms] over every step of
    ``starts`` (their description) / from ``detail_start`` alone. Reproduced if the interval's
    upper end is at most ``rule``, not reproduced if its lower end exceeds it, undecided
    otherwise."""
    lo, hi = ratio["lo"], ratio["hi"]
    judged = REPRODUCED if hi <= rule else NOT_REPRODUCED if lo > rule else UNDECIDED
    ratio_d = detail["koopman"] / detail["model_based"]
    return Claim(
        "Koopman planning takes about half the baseline's time (Fig. 5a)", "about 1/2",
        f"pooled over {starts}: Koopman {_num(medians['koopman'])} ms, baseline "
        f"{_num(medians['model_based'])} ms per step (median), ratio {_num(ratio['ratio'])} "
        f"[{_num(lo)}, {_num(hi)}]; start {detail_start} alone (Fig. 5a's start): Koopman "
        f"{_num(detail['koopman'])} ms, baseline {_num(detail['model_based'])} ms, ratio "
        f"{_num(ratio_d, 2)}",
        f"the ratio of Koopman's median planning time (the whole plan() call, one process, one "
        f"thread, interleaved by start) to the baseline's, both with the fastest solver we "
        f"measured: reproduced if its 95% bootstrap interval over starts lies at or below "
        f"{rule:g}, not reproduced if above, undecided if it straddles {rule:g} (the start-"
        f"{detail_start} ratio is shown beside it)", judged)


def baseline_lowest_cost(cost: Mapping[str, float], reached: Sequence[str],
                         detail_start: str) -> Claim:
    """Fig. 5b. ``cost``: planner -> cumulative leader control cost from ``detail_start``;
    ``reached``: the planners that reached from it."""
    ok = [p for p in cost if p in reached]
    holds = "model_based" in ok and cost["model_based"] == min(cost[p] for p in ok)
    return Claim(
        f"The baseline has the lowest cumulative control cost (Fig. 5b, start {detail_start})",
        "lowest for the model-based baseline",
        ", ".join(f"{p} {_num(c)}{'' if p in ok else ' (failed)'}" for p, c in cost.items()),
        f"the baseline reaches from {detail_start} and its control cost is the lowest of the "
        "planners that reach", verdict(holds))


def follower_alone_fails(successes: int, runs: int, lo: float, hi: float, max_turn: float,
                         turn_weight: float) -> Claim:
    """The premise, from runs/no_guidance: ``successes`` of ``runs`` reached, Wilson 95%
    interval [lo, hi]; ``max_turn`` [rad] the largest heading change of the follower over all
    runs; ``turn_weight`` his R_w. Holds if ``hi`` < PREMISE_CAP."""
    return Claim(
        "Without guidance the follower does not reach the destination (premise; by "
        "construction: alone he never turns)",
        "stated as the motivation",
        f"{successes}/{runs} random starts reach, 95% CI [{100 * lo:.0f}%, {100 * hi:.0f}%]; "
        f"his largest heading change over all runs: {_num(max_turn)} rad",
        f"the Wilson 95% upper bound of the follower-alone success rate is below "
        f"{100 * PREMISE_CAP:.0f}%. It holds by construction: with the leader's terms removed "
        f"his turn cost is R_w w^2 only (R_w = {turn_weight:g}), so his best turn is w = 0; he "
        "never turns and reaches only if the line of his initial heading passes the "
        "destination", verdict(hi < PREMISE_CAP))
