"""Best response at small batches (the lead planner's B ~ 20) against the frozen reference.

    python benchmarks/bench_best_response_small.py [--check-states 100000]

Times ``best_response`` and the frozen pre-speed-up copy (tests/follower_reference.py) in the
same run at B = 20, 100 and 10^4 on the planners' kind of states (valid, leader within 1.5;
32 different batches at B <= 100, whose Newton iteration counts vary) and prints the mean
per-call times and their ratio. First asserts that both give the same bits
(u and feasible) on ``--check-states`` varied states (obstacle boundaries, box edges, exact
axis headings, leaders near and far, invalid starts) under the default cost and 20 random
cost weights: the data stage's output bytes depend on every bit.
"""

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from follower_reference import (
    random_cost,
    reference_best_response,
    reference_states,
    same_bits,
    varied_states,
)

from stackguide.sim.follower import FollowerCost, best_response
from stackguide.sim.world import World


def per_call(fn, budget: float = 0.3, repeats: int = 7) -> float:
    """Median over ``repeats`` rounds of the mean time of one fn() call, in seconds; each round
    lasts about ``budget / repeats`` seconds."""
    start = time.perf_counter()
    fn()
    calls = max(1, int(budget / repeats / max(time.perf_counter() - start, 1e-7)))
    rounds = []
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(calls):
            fn()
        rounds.append((time.perf_counter() - start) / calls)
    return float(np.median(rounds))


def check_bits(world: World, n: int, rng: np.random.Generator) -> int:
    """Assert bit-identity on about n varied states per cost; returns the states checked."""
    costs = [FollowerCost()] + [random_cost(rng) for _ in range(20)]
    checked = 0
    for i, cost in enumerate(costs):
        xf, xl = varied_states(world, n if i == 0 else max(n // 20, 100), rng)
        with np.errstate(all="ignore"):
            u_ref, ok_ref = reference_best_response(xf, xl, cost, world)
            u, ok = best_response(xf, xl, cost, world)
        assert same_bits(u, u_ref) and same_bits(ok, ok_ref), f"bits differ under {cost}"
        checked += len(xf)
    return checked


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--check-states", type=int, default=100_000)
    args = ap.parse_args()
    world, cost, rng = World(), FollowerCost(), np.random.default_rng(0)
    checked = check_bits(world, args.check_states, rng)
    print(f"bit-identical to the frozen reference on {checked} varied states, 21 costs")
    for batch in (20, 100, 10_000):
        sets = [reference_states(world, batch, np.random.default_rng(seed))
                for seed in range(32 if batch <= 100 else 1)]
        budget = 1.0 if batch <= 100 else 2.0

        def timed(fn, sets=sets, budget=budget):
            return per_call(lambda: [fn(xf, xl, cost, world) for xf, xl in sets],
                            budget) / len(sets)

        ref, new = timed(reference_best_response), timed(best_response)
        print(f"batch {batch:>6}: reference {ref * 1e3:7.3f} ms, new {new * 1e3:7.3f} ms per "
              f"call ({new / batch * 1e6:6.2f} us/state), speed-up {ref / new:4.2f}x")


if __name__ == "__main__":
    main()
