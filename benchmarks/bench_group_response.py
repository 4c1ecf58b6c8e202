"""A group's best responses against the paper follower's, in the same run.

    python benchmarks/bench_group_response.py

``group_response`` for k = 2, 3 and 5 followers (each constrained to keep world.separation
from the leader and the others, resolved in index order) against k calls of the
unconstrained ``best_response`` on the same states, at B = 1 (the true group in the guidance
loop) and B = 20 (a lead planner's candidates). Prints mean per-call times and their ratio:
what the separation constraint costs.
"""

import numpy as np
from bench_best_response_small import per_call

from stackguide.sim.follower import FollowerCost, best_response, group_response
from stackguide.sim.world import World, heading_state


def crowd(world: World, b: int, k: int, rng: np.random.Generator):
    """b groups of k valid followers within a metre of a free point, and leader next states."""
    centre = np.empty((0, 2))
    while len(centre) < b:
        p = rng.uniform(world.lower + 1, world.upper - 1, (4 * b, 2))
        centre = np.concatenate([centre, p[world.is_valid(p)]])
    centre = centre[:b]
    xf = np.empty((b, k, 4))
    for i in range(k):
        p = centre + rng.uniform(-1, 1, (b, 2))
        p = np.where(world.is_valid(p)[:, None], p, centre)
        xf[:, i] = heading_state(p[:, 0], p[:, 1], rng.uniform(-np.pi, np.pi, b))
    xl = heading_state(*(centre + rng.normal(0, 0.5, (b, 2))).T, rng.uniform(-3, 3, b))
    return xf, xl


def main() -> None:
    world, cost, rng = World(), FollowerCost(), np.random.default_rng(0)
    print(f"{'B':>3} {'k':>2} {'group ms':>9} {'k x paper ms':>13} {'ratio':>6}")
    for b in (1, 20):
        for k in (2, 3, 5):
            xf, xl = crowd(world, b, k, rng)
            group = per_call(lambda xf=xf, xl=xl: group_response(xf, xl, xl, cost, world))
            alone = per_call(lambda xf=xf, xl=xl, k=k: [best_response(xf[:, i], xl, cost, world)
                                                        for i in range(k)])
            print(f"{b:>3} {k:>2} {1e3 * group:>9.3f} {1e3 * alone:>13.3f} "
                  f"{group / alone:>6.2f}")


if __name__ == "__main__":
    main()
