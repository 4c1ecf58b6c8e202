"""Shared pieces of the tests: the one small real data set (also conftest's ``interactions``
fixture) and models on it."""

from functools import lru_cache

import numpy as np

from stackguide import models
from stackguide.data import trajectories as datamod
from stackguide.data.config import LeaderDataConfig
from stackguide.models.base import FollowerModel
from stackguide.sim.follower import FollowerCost
from stackguide.sim.world import World, heading_state

SMALL = {"n": 400, "length": 30, "seed": 0}  # the shared data set's size and seed


def generate(n: int, length: int, seed: int, world: World | None = None
             ) -> datamod.Interactions:
    """n trajectories of ``length`` steps from the real generator and the exact follower, with
    the data stage's default leader (half goal-seeking, followers within 2 of her start), in
    ``world`` (the paper's by default)."""
    world = World() if world is None else world
    leader = LeaderDataConfig().generator(world)
    return datamod.generate(world, FollowerCost(), n, length, seed, leader, 0.5, 2.0,
                            progress=False)


@lru_cache(maxsize=1)
def small_data() -> datamod.Interactions:
    """The shared data set: ``generate(**SMALL)``, built once per session (~0.5 s)."""
    return generate(**SMALL)


@lru_cache(maxsize=1)
def dmd_model() -> FollowerModel:
    """DMD fitted on ``small_data`` by the project's learner (closed form)."""
    data = small_data()
    train, test = datamod.split(data, data.n, seed=0)
    model = models.create("dmd", {})
    model.fit(data.subset(train), data.subset(test), seed=0, progress=False)
    return model


class NonlinearView(FollowerModel):
    """The same model seen through ``step_sym`` only (``linear()`` is None), so a planner
    takes its general, uncondensed path."""

    learner = "nonlinear_view"

    def __init__(self, inner: FollowerModel):
        super().__init__({})
        self.inner = inner

    @property
    def state_dim(self):
        return self.inner.state_dim

    def fit(self, *args, **kwargs):
        return self.inner.fit(*args, **kwargs)

    def lift(self, xf):
        return self.inner.lift(xf)

    def step(self, z, xl, ul):
        return self.inner.step(z, xl, ul)

    def step_sym(self, z, xl, ul):
        return self.inner.step_sym(z, xl, ul)

    def tensors(self):
        return self.inner.tensors()

    def expected_shapes(self):
        return self.inner.expected_shapes()

    def load_tensors(self, tensors):
        self.inner.load_tensors(tensors)


def relaxed_log(g: np.ndarray, tau: float) -> np.ndarray:
    """numpy twin of the relaxed barrier's logarithm, written from its definition."""
    g = np.asarray(g, dtype=float)
    below = np.log(tau) + (g - tau) / tau - (g - tau) ** 2 / (2 * tau**2)
    return np.where(g >= tau, np.log(np.maximum(g, tau)), below)


# what save records of the data behind a model fit in memory (the train stage records the
# data file's world and md5)
FIT_DATA = {"world": World(), "data_md5": "0123456789abcdef0123456789abcdef"}


def valid_pair(rng: np.random.Generator, world: World | None = None
               ) -> tuple[np.ndarray, np.ndarray]:
    """A valid follower anywhere and a valid leader 0.3-2 m from him, headings uniform:
    (x^L, x^F) (4,) each."""
    world = World() if world is None else world
    while True:
        pf = rng.uniform(world.lower, world.upper, 2)
        r = rng.uniform(0.3, 2.0)
        a = rng.uniform(-np.pi, np.pi)
        pl = pf + r * np.array([np.cos(a), np.sin(a)])
        if world.is_valid(pf) and world.is_valid(pl):
            th = rng.uniform(-np.pi, np.pi, 2)
            return heading_state(*pl, th[0]), heading_state(*pf, th[1])
