"""Each domain object's defaults live in one place: a config's defaults build its frozen spec's."""

import pytest

from stackguide.control.config import BarrierConfig, LeadConfig, LeaderConfig, SolverConfig
from stackguide.control.lead import LeadSpec
from stackguide.control.model_based import BarrierSpec
from stackguide.control.ocp import LeaderSpec, SolverSpec
from stackguide.sim.config import FollowerConfig, WorldConfig
from stackguide.sim.follower import FollowerCost
from stackguide.sim.world import World


@pytest.mark.parametrize("config, spec", [
    (WorldConfig, World), (FollowerConfig, FollowerCost), (LeaderConfig, LeaderSpec),
    (SolverConfig, SolverSpec), (BarrierConfig, BarrierSpec), (LeadConfig, LeadSpec)])
def test_a_default_config_builds_the_default_spec(config, spec):
    assert config().build(config.__name__.lower()) == spec()
