"""The frozen domain specs are the stage schemas, through their generated Hydra views
(``stackguide.base.frozen``): defaults in one place, every override composed into the spec."""

import dataclasses

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from omegaconf import OmegaConf
from omegaconf.errors import OmegaConfBaseException

from stackguide.base import frozen
from stackguide.control.config import GuideConfig, PlannerConfig
from stackguide.control.model_based import BarrierSpec
from stackguide.control.problem import LeaderSpec, LeadSpec, SolverSpec
from stackguide.sim.follower import FollowerCost
from stackguide.sim.world import Obstacle, World

SPECS = [World, Obstacle, FollowerCost, LeaderSpec, LeadSpec, SolverSpec, BarrierSpec]


@pytest.mark.parametrize("spec", [*SPECS, GuideConfig, PlannerConfig])
def test_a_view_has_the_fields_and_defaults_of_its_spec(spec):
    view = frozen.hydra_view(spec)
    assert [f.name for f in dataclasses.fields(view)] == [f.name for f in dataclasses.fields(spec)]
    built = frozen.compose(spec)
    assert type(built) is spec and built == spec()
    if spec in SPECS:  # frozen: hashable, equal hash to one built in code
        assert hash(built) == hash(spec())
    # the view itself is writable, as Hydra needs: every leaf set in place
    node = OmegaConf.structured(view)
    for key in [f.name for f in dataclasses.fields(view)]:
        OmegaConf.update(node, key, OmegaConf.select(node, key), merge=False)


obstacle = st.builds(dict, centre=st.tuples(st.floats(1, 9), st.floats(1, 9)).map(list),
                     radius=st.floats(0.1, 2.0), norm=st.sampled_from(["l1", "l2", "linf"]),
                     scale=st.tuples(st.floats(0.2, 2), st.floats(0.2, 2)).map(list))


@settings(max_examples=40, deadline=None)
@given(obstacles=st.lists(obstacle, max_size=5), margin=st.floats(0, 0.5),
       dt=st.floats(0.01, 1.0), gaps=st.lists(st.floats(0.1, 5.0), min_size=1, max_size=6),
       horizon=st.integers(1, 20), mu=st.floats(0.1, 10.0))
def test_overrides_compose_into_the_specs_built_in_code(obstacles, margin, dt, gaps, horizon,
                                                        mu):
    """A guide config composed from YAML-like layers (any number of obstacles, nested lead
    knobs, a solver and barrier inside a mutable config) is the tree of frozen specs built
    directly, tuples and all."""
    layers = [{"world": {"obstacles": obstacles, "margin": margin}},
              {"world": {"dt": dt}, "leader": {"problem": "lead", "lead": {"gaps": gaps}}},
              OmegaConf.from_dotlist([f"leader.lead.horizon={horizon}",
                                      f"planner.barrier.mu={mu}", "planner.solver.jit=true",
                                      "world.obstacles=[]" if not obstacles else
                                      "world.lower=0.1"])]
    got = frozen.compose(GuideConfig, *layers)
    world = World(tuple(Obstacle(tuple(o["centre"]), o["radius"], o["norm"], tuple(o["scale"]))
                        for o in obstacles), margin=margin, dt=dt)
    assert got.world == world and hash(got.world) == hash(world)
    assert got.leader == LeaderSpec(problem="lead",
                                    lead=LeadSpec(gaps=tuple(gaps), horizon=horizon))
    assert got.planner.solver == SolverSpec(jit=True) and got.planner.barrier == BarrierSpec(mu)
    assert isinstance(got.world.obstacles, tuple) and isinstance(got.leader.lead.gaps, tuple)
    with pytest.raises(dataclasses.FrozenInstanceError):
        got.world.margin = 1.0


def test_a_wrong_type_is_refused_at_composition_with_its_key():
    with pytest.raises(OmegaConfBaseException) as err:
        frozen.compose(GuideConfig, OmegaConf.from_dotlist(["leader.lead.horizon=many"]))
    assert "full_key: leader.lead.horizon" in str(err.value)
    with pytest.raises(OmegaConfBaseException) as err:
        frozen.compose(GuideConfig, {"world": {"obstacles": [{"radius": "big"}]}})
    assert "'big'" in str(err.value) and "radius" in str(err.value)


def test_a_field_added_to_a_spec_is_in_its_view():
    @dataclasses.dataclass(frozen=True)
    class Inner:
        pair: tuple[float, float] = (1.0, 2.0)

        def __post_init__(self):
            frozen.freeze(self)

    @dataclasses.dataclass(frozen=True)
    class Outer:
        inners: tuple[Inner, ...] = (Inner(),)
        by_name: dict[str, Inner] = dataclasses.field(default_factory=dict)
        maybe: Inner | None = None
        added: int = 7

        def __post_init__(self):
            frozen.freeze(self)

    got = frozen.compose(Outer, {"inners": [{"pair": [3, 4]}, {}], "by_name": {"a": {}},
                                 "maybe": {"pair": [5, 6]}})
    assert got == Outer((Inner((3.0, 4.0)), Inner()), {"a": Inner()}, Inner((5.0, 6.0)), 7)
    assert frozen.compose(Outer, {"added": 8}).added == 8
