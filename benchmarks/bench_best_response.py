"""Best-response throughput against the authors' method, timed in the same run.

    python benchmarks/bench_best_response.py [--slsqp-states 5]

Prints states per second of the exact batched solver at batch 10^4 and 10^5, the per-state time
of SLSQP multistart (11 x 21 grid of starts) on a few states, the ratio, and the largest cost
gap of ours over SLSQP's on those states (must be <= 1e-6: ours is the global optimum).
"""

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from common import best_of, slsqp_multistart

from stackguide.sim.follower import FollowerCost, best_response
from stackguide.sim.world import World, heading_state


def states(world, n, rng):
    p = np.empty((0, 2))
    while len(p) < n:
        q = rng.uniform(world.lower, world.upper, (2 * n, 2))
        p = np.concatenate([p, q[world.is_valid(q)]])
    p = p[:n]
    xf = heading_state(p[:, 0], p[:, 1], rng.uniform(-np.pi, np.pi, n))
    pl = p + rng.uniform(-1.5, 1.5, p.shape)
    xl = heading_state(pl[:, 0], pl[:, 1], rng.uniform(-np.pi, np.pi, n))
    return xf, xl


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--slsqp-states", type=int, default=5)
    args = ap.parse_args()
    world, cost, rng = World(), FollowerCost(), np.random.default_rng(0)
    per_state = {}
    for batch in (10_000, 100_000):
        xf, xl = states(world, batch, rng)
        t = best_of(lambda xf=xf, xl=xl: best_response(xf, xl, cost, world))
        per_state[batch] = t / batch
        print(f"exact best response, batch {batch:>6}: {t * 1e3:8.1f} ms, "
              f"{batch / t:12,.0f} states/s, {t / batch * 1e6:6.2f} us/state")
    xf, xl = states(world, args.slsqp_states, rng)
    start = time.perf_counter()
    gaps = []
    for i in range(len(xf)):
        _, j_ref = slsqp_multistart(world, cost, xf[i], xl[i])
        u, _ = best_response(xf[i:i + 1], xl[i:i + 1], cost, world)
        gaps.append(cost.evaluate(world, xf[i:i + 1], xl[i:i + 1], u)[0] - j_ref)
    slsqp = (time.perf_counter() - start) / len(xf)
    print(f"SLSQP multistart (authors' method), {len(xf)} states: {slsqp * 1e3:.1f} ms/state")
    for batch, t in per_state.items():
        print(f"ratio SLSQP / exact at batch {batch}: {slsqp / t:,.0f}x  (target >= 20,000x)")
    print(f"largest cost gap ours - SLSQP: {max(gaps):.2e} (<= 1e-6 required; negative: ours "
          "better)")


if __name__ == "__main__":
    main()
