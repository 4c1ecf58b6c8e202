"""The herding baseline for a group of followers (planner kind ``herding``): the collect/drive
switch of Strömbom et al. (J. R. Soc. Interface 11: 20140719, 2014), turned from a herder who
repels into a leader who attracts. It needs no model of the followers.

Strömbom's herder, for N agents that repel each other within r_a:

* **collect** when the agent farthest from the group's centroid is farther than
  f(N) = r_a N^(2/3): go to r_a behind that agent (on the far side from the centroid) and push
  it in;
* **drive** otherwise: go to r_a sqrt(N) behind the centroid (on the far side from the goal)
  and push the group toward the goal.

Our followers are drawn to the leader rather than pushed, so she takes the mirror positions:

* collect: she leads the straggler s back to the group as the no-model law leads one follower
  home, the law's gap g ahead of him, but toward the group's centroid c instead of down the
  field: q = p_s + g u with u = (c - p_s) / |c - p_s|, heading target u (Strömbom's herder
  stands r_a from the agent it pushes; she stands where her pull works, the gap she keeps
  from one follower);
* drive: she leads the group down the geodesic field from its centroid, the no-model law's gap
  g plus Strömbom's driving distance r_a sqrt(k) ahead: q = the field's lead point of c at
  g + r_a sqrt(k), heading target the descent direction there.

Scaled to this world: r_a is the agents' personal space, the distance within which they push
each other apart. Our followers keep ``world.separation`` from each other (their best responses
are constrained by it), so r_a = ``world.separation`` (0.2 m: f(3) = 0.42 m, f(5) = 0.58 m;
the driving distance 0.35 m at k = 3), in the switching rule and the driving distance. The
gap, the heading knobs, the sliding along walls and the cap of her step by her free run are
the no-model law's (``lead.NoModelPlanner``), so the two baselines differ only in where she
leads.
"""

from __future__ import annotations

import numpy as np

from stackguide.control.lead import NoModelPlanner
from stackguide.control.problem import LeadPolicy, LeadSpec
from stackguide.sim.world import World


class HerdingPlanner(NoModelPlanner):
    """Strömbom's collect/drive switch for an attracting leader (module docstring);
    ``plan(xl, xf) -> Plan`` with xf (k, 4) for a group or (4,) for one follower (who is his
    own centroid: she drives). ``last_mode`` is the mode of the last plan."""

    label = "herding"

    def __init__(self, world: World, spec: LeadSpec, law: LeadPolicy) -> None:
        super().__init__(world, spec, law)
        self.r_a = float(world.separation)
        self.last_mode = ""

    def reset(self) -> None:
        self.last_mode = ""

    def lead_control(self, xl: np.ndarray, xf: np.ndarray) -> np.ndarray:
        """Her control (1, 2) from xl (4,) and the followers' states (k, 4) or (4,)."""
        p = np.reshape(xf, (-1, 4))[:, :2]
        k = len(p)
        c = p.mean(axis=0)
        spread = np.hypot(*(p - c).T)
        s = int(np.argmax(spread))
        if spread[s] > self.r_a * k ** (2.0 / 3.0):
            self.last_mode = "collect"
            u = (c - p[s]) / spread[s]  # spread[s] > 0 here
            q, (hx, hy) = (p[s] + self.law.gap * u)[None], u[:, None]
        else:
            self.last_mode = "drive"
            steps = self.field.steps(np.array([self.law.gap + self.r_a * np.sqrt(k)]))
            q, delta = self.field.lead(c[None], steps)
            hx, hy = delta[:, 0], delta[:, 1]
        xl = xl[None]
        return self.capped(xl, self.steer(xl, q, hx, hy))
