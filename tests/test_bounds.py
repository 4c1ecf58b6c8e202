"""Values bounded by what the world and the study allow, not only by their sign.

Each length, radius, count, rate, seed and weight of a config has an upper bound (and a lower
one where a sign check let through a value that breaks the run): a reach radius the follower
starts inside, a spread over -1 starts, a distance field of 10^10 nodes or whose destination
node is blocked, fewer training states than RBF centres, a bandwidth or learning rate that
overflows, a negative seed. Each is refused by the validators, before any work, with the
one-line ConfigError naming the key (``key=value: expected ...``); the cases run in-process,
and one through the real command (exit 2, one line on stderr, nothing written).
"""

import math
from pathlib import Path

import forkserver
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stackguide.analysis.study_config import (
    ConditionConfig,
    ModelsConfig,
    SpreadConfig,
    StartsConfig,
    StudyConfig,
)
from stackguide.analysis.tables import AblationConfig
from stackguide.base.errors import ConfigError
from stackguide.control.config import GuidanceConfig, GuideConfig, PlannerConfig, StartConfig
from stackguide.control.model_based import BarrierSpec
from stackguide.control.problem import LeaderSpec, LeadSpec, SolverSpec
from stackguide.data.config import DataConfig, GenerateConfig, LeaderDataConfig
from stackguide.models.config import EDMDcConfig, KoopmanConfig, NNConfig, OptimConfig
from stackguide.pipeline import cli, training
from stackguide.sim.world import Obstacle, World
from stages import stage_argv

W = World()  # the paper's: box [0.1, 9.9]^2 (side 9.8, diagonal 13.86), target (9, 9)
SIDE, DIAG = W.upper - W.lower, math.sqrt(2) * (W.upper - W.lower)
SEED_MAX = 2**32 - 1
EXAMPLES = settings(max_examples=25, deadline=None)

big_floats = st.floats(min_value=1e3, max_value=1e300)  # beyond every bound below but finite
negative_ints = st.integers(min_value=-(2**40), max_value=-1)
bad_seeds = negative_ints | st.integers(min_value=SEED_MAX + 1, max_value=2**80)
good_seeds = st.integers(min_value=0, max_value=SEED_MAX)


@pytest.fixture(scope="module", autouse=True)
def schemas():
    """What importing stages/train.py does: the schemas in Hydra's store."""
    training.register_configs()
    cli.register_schema("train", training.TrainConfig)


@pytest.fixture(scope="module")
def out_dir(tmp_path_factory) -> Path:
    """Output paths that do not exist (the validators only check that they could)."""
    return tmp_path_factory.mktemp("bounds")


def refused(check, key: str, value=None) -> str:
    """Run ``check``; it must raise the one-line ConfigError naming ``key`` (and ``value``)."""
    with pytest.raises(ConfigError) as err:
        check()
    message = str(err.value)
    assert "\n" not in message, message
    head = f"{key}={value!r}: expected " if value is not None else f"{key}="
    assert message.startswith(head), message
    return message


def guide(out_dir: Path, **changes) -> GuideConfig:
    base = {"planner": PlannerConfig("model_based", "model_based", ""),
            "out": str(out_dir / "guide")}
    return GuideConfig(**{**base, **changes})


def study(out_dir: Path, **changes) -> StudyConfig:
    """A study that needs no models: the follower alone."""
    base = {"name": "bounds", "world": W, "conditions": [ConditionConfig("alone", alone=True)],
            "starts": StartsConfig(count=4), "out": str(out_dir / "study")}
    return StudyConfig(**{**base, **changes})


def generate(out_dir: Path, leader: LeaderDataConfig | None = None, world: World = W,
             **changes) -> GenerateConfig:
    data = DataConfig(**{"n": 10, "out": str(out_dir / "d.npz"),
                         "leader": leader or LeaderDataConfig(), **changes})
    return GenerateConfig(world=world, data=data)


# ---------------------------------------------------------------- the reach radius
@EXAMPLES
@given(radius=st.floats(min_value=8.92, max_value=1e300),
       good=st.floats(min_value=1e-6, max_value=8.9))
def test_a_reach_radius_the_follower_starts_inside_is_refused(out_dir, radius, good):
    """Start A's follower is 8.914 from the destination: a radius beyond it reported "reached
    after 0 steps" 8.9 m away; below it (and below the box side) the run is accepted."""
    refused(guide(out_dir, guidance=GuidanceConfig(reach_radius=radius)).validate,
            "guidance.reach_radius", radius)
    guide(out_dir, guidance=GuidanceConfig(reach_radius=good)).validate()


def test_the_reach_radius_is_below_the_start_of_any_guide_run(out_dir):
    near = StartConfig("near", leader=[8.0, 8.0, 0.0], follower=[8.7, 8.8, 0.0])  # 0.36 away
    message = refused(guide(out_dir, start=near).validate, "guidance.reach_radius", 0.5)
    assert "(0, 0.3605) m" in message and "start distance" in message
    guide(out_dir, start=near, guidance=GuidanceConfig(reach_radius=0.36)).validate()


@EXAMPLES
@given(gap=st.floats(min_value=0.0, max_value=1e6))
def test_no_study_run_starts_reached(out_dir, gap):
    """The study's follower starts at least starts.min_goal_distance from the destination: the
    reach radius must be below it (and below the box side)."""
    starts = StartsConfig(count=4, min_goal_distance=1.0)
    refused(study(out_dir, starts=starts, guidance=GuidanceConfig(reach_radius=1.0 + gap))
            .validate, "guidance.reach_radius", 1.0 + gap)
    study(out_dir, starts=starts, guidance=GuidanceConfig(reach_radius=0.99)).validate()


def test_a_reach_radius_beyond_the_start_ends_the_guide_command_with_one_line(tmp_path):
    res = forkserver.run([*stage_argv("guide"), "planner=model_based",
                          "guidance.reach_radius=1e9"], cwd=tmp_path, capture_output=True,
                         text=True, timeout=300)
    assert res.returncode == 2, res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1, res.stderr
    assert lines[0].startswith("error: guide: guidance.reach_radius=1000000000.0: expected a "
                               "distance in (0, 8.914) m"), lines[0]
    assert list(tmp_path.iterdir()) == []  # no run folder, no tracking store


@EXAMPLES
@given(steps=st.integers(min_value=10_001, max_value=2**62))
def test_the_closed_loop_has_a_bounded_number_of_steps(out_dir, steps):
    refused(guide(out_dir, guidance=GuidanceConfig(max_steps=steps)).validate,
            "guidance.max_steps", steps)


# ---------------------------------------------------------------- counts of a study
@EXAMPLES
@given(starts=negative_ints)
def test_a_spread_over_negative_starts_is_refused_not_silently_empty(out_dir, starts):
    spread = SpreadConfig(seeds=[1], starts=starts)
    refused(study(out_dir, spread=spread).validate, "spread.starts", starts)


def test_spread_seeds_and_starts_come_together_and_are_new_seeds(out_dir):
    refused(study(out_dir, spread=SpreadConfig(seeds=[1], starts=0)).validate, "spread.starts", 0)
    refused(study(out_dir, spread=SpreadConfig(seeds=[], starts=2)).validate, "spread.starts", 2)
    refused(study(out_dir, spread=SpreadConfig(seeds=[0], starts=2)).validate,
            "spread.seeds", [0])  # models.seed: the study's own runs
    refused(study(out_dir, spread=SpreadConfig(seeds=[1, 1], starts=2)).validate,
            "spread.seeds", [1, 1])
    refused(study(out_dir, spread=SpreadConfig(seeds=[-3], starts=2)).validate,
            "spread.seeds", -3)
    study(out_dir, spread=SpreadConfig(seeds=[1, 2], starts=2)).validate()


@EXAMPLES
@given(count=st.integers(min_value=10_001, max_value=10**6))
def test_the_start_pairs_are_bounded(out_dir, count):
    starts = StartsConfig(count=count)
    refused(study(out_dir, starts=starts).validate, "starts.count", count)


def test_workers_and_model_sizes_are_bounded(out_dir):
    refused(study(out_dir, workers=10**6).validate, "workers", 10**6)
    refused(study(out_dir, models=ModelsConfig(n=0)).validate, "models.n", 0)
    refused(study(out_dir, models=ModelsConfig(n=-5)).validate, "models.n", -5)


# ---------------------------------------------------------------- seeds
@EXAMPLES
@given(seed=bad_seeds)
def test_every_seed_of_a_study_is_a_32_bit_seed(out_dir, seed):
    refused(study(out_dir, starts=StartsConfig(count=4, seed=seed)).validate, "starts.seed",
            seed)
    noisy = [ConditionConfig("nominal"), ConditionConfig("noise", noise=0.02)]
    refused(study(out_dir, conditions=noisy, seed=seed, planners={
        "m": PlannerConfig("m", "model_based", "")}).validate, "seed", seed)
    refused(study(out_dir, models=ModelsConfig(seed=seed)).validate, "models.seed", seed)


@EXAMPLES
@given(seed=bad_seeds, good=good_seeds)
def test_the_lead_planners_seed_is_a_32_bit_seed(seed, good):
    lead = LeaderSpec(problem="lead", lead=LeadSpec(refine_iterations=2, seed=seed))
    refused(lambda: lead.check(world=W), "leader.lead.seed", seed)
    LeaderSpec(problem="lead", lead=LeadSpec(refine_iterations=2, seed=good)).check(world=W)


@EXAMPLES
@given(seed=st.integers(min_value=SEED_MAX + 1, max_value=2**80))
def test_the_data_seed_is_a_32_bit_seed(out_dir, seed):
    refused(generate(out_dir, seed=seed).validate, "data.seed", seed)


@settings(max_examples=8, deadline=None)
@given(seed=st.integers(min_value=SEED_MAX + 1, max_value=2**80))
def test_the_train_seed_is_a_32_bit_seed(interactions_file, seed):
    refused(lambda: cli.preflight("train", training.TrainConfig, [
        "learner=dmd", "train.n=100", f"data.path={interactions_file}", f"seed={seed}"]),
        "seed", seed)


def test_the_ablations_seeds_and_size_are_bounded_and_its_models_exist(tmp_path):
    models = tmp_path / "models"
    for learner in ("koopman", "koopman_paper"):
        for seed in (0, 1):
            folder = models / learner / "n100" / f"s{seed}"
            folder.mkdir(parents=True)
            (folder / "model.json").write_text("{}")
    good = {"models": str(models), "n": 100, "out": str(tmp_path / "metrics")}
    AblationConfig(**good, seeds=[0, 1]).validate()
    refused(AblationConfig(**good, seeds=[0, -1]).validate, "seeds", -1)
    refused(AblationConfig(**good, seeds=[0, 0]).validate, "seeds", [0, 0])
    refused(AblationConfig(**{**good, "n": 0}, seeds=[0]).validate, "n", 0)
    message = refused(AblationConfig(**good, seeds=[0, 5]).validate, "seeds", [0, 5])
    assert "none for [5]" in message


# ---------------------------------------------------------------- the distance field
@EXAMPLES
@given(spacing=st.floats(min_value=1e-300, max_value=SIDE / 1000 * 0.999)
       | st.floats(min_value=SIDE / 10 * 1.001, max_value=1e300))
def test_the_distance_fields_grid_is_bounded_by_the_box(out_dir, spacing):
    """1e-4 was a 74.5 GiB MemoryError and 20 a traceback: the spacing lies between 1/1000
    (about a million nodes) and 1/10 of the box side."""
    leader = LeaderDataConfig(field_spacing=spacing)
    refused(generate(out_dir, leader).validate, "data.leader.field_spacing", spacing)


@EXAMPLES
@given(spacing=st.floats(min_value=SIDE / 1000, max_value=SIDE / 10))
def test_a_spacing_in_range_is_accepted_and_a_blocking_clearance_is_not(out_dir, spacing):
    """The default world's destination is 2.9 from the diamond (margin included): a clearance
    of 3 blocks its node at the default spacing (a traceback before), 5 at any spacing."""
    generate(out_dir, LeaderDataConfig(field_spacing=spacing)).validate()
    leader = LeaderDataConfig(field_spacing=spacing, field_clearance=5.0)
    refused(generate(out_dir, leader).validate, "data.leader.field_clearance", 5.0)
    message = refused(generate(out_dir, LeaderDataConfig(field_clearance=3.0)).validate,
                      "data.leader.field_clearance", 3.0)
    assert "a clearance in [0, 2.9" in message


def test_a_clearance_that_blocks_the_destination_is_refused_by_name(out_dir):
    near = World(target=(7.0, 3.5))  # 0.4 from the circle at (7, 2) with its margin
    message = refused(generate(out_dir, LeaderDataConfig(field_clearance=0.5), near).validate,
                      "data.leader.field_clearance", 0.5)
    assert "[0, 0.3999] m" in message  # rounded down: every value shown is allowed
    generate(out_dir, LeaderDataConfig(field_clearance=0.3999), near).validate()
    lead = LeaderSpec(problem="lead", lead=LeadSpec(field_clearance=0.45))
    refused(lambda: lead.check(world=near), "leader.lead.field_clearance", 0.45)
    LeaderSpec(problem="lead", lead=LeadSpec(field_clearance=0.35)).check(world=near)


def test_the_grid_of_a_small_world_follows_its_box(out_dir):
    small = World(obstacles=(Obstacle((1.0, 1.0), 0.2),), lower=0.0, upper=2.0,
                  target=(1.8, 1.8))
    refused(lambda: LeaderSpec(target_cost="geodesic", field_spacing=0.5).check(world=small),
            "leader.field_spacing", 0.5)  # 1/4 of the box side
    LeaderSpec(target_cost="geodesic", field_spacing=0.1).check(world=small)
    lead = LeaderSpec(problem="lead", lead=LeadSpec(gaps=(1.0, 3.0)))  # 3 > the diagonal 2.83
    refused(lambda: lead.check(world=small), "leader.lead.gaps", 3.0)


# ---------------------------------------------------------------- lengths in the world
@EXAMPLES
@given(length=st.floats(min_value=DIAG * 1.001, max_value=1e300))
def test_lengths_in_the_world_are_at_most_the_boxs_diagonal(out_dir, length):
    refused(generate(out_dir, LeaderDataConfig(lookahead=length)).validate,
            "data.leader.lookahead", length)
    refused(generate(out_dir, follower_start_half_width=length).validate,
            "data.follower_start_half_width", length)
    refused(study(out_dir, starts=StartsConfig(count=4, leader_radius=length)).validate,
            "starts.leader_radius", length)
    refused(study(out_dir, starts=StartsConfig(count=4, leader_distance=[0.6, length]))
            .validate, "starts.leader_distance", [0.6, length])
    refused(lambda: LeaderSpec(switch_distance=length).check(world=W), "leader.switch_distance",
            length)


def test_the_data_leaders_speeds_and_gains_are_bounded(out_dir):
    refused(generate(out_dir, LeaderDataConfig(speed_range=[0.6, 50.0])).validate,
            "data.leader.speed_range", [0.6, 50.0])  # world.v_max = 2
    refused(generate(out_dir, LeaderDataConfig(turn_gain=1e300)).validate,
            "data.leader.turn_gain", 1e300)
    refused(generate(out_dir, LeaderDataConfig(heading_noise=1e300)).validate,
            "data.leader.heading_noise", 1e300)
    refused(generate(out_dir, LeaderDataConfig(n_directions=10**9)).validate,
            "data.leader.n_directions", 10**9)


# ---------------------------------------------------------------- weights, rates, orders
@EXAMPLES
@given(weight=big_floats.filter(lambda w: w > 1e3))
def test_weights_are_bounded(out_dir, weight):
    refused(lambda: LeaderSpec(q_follower=(2.0, weight)).check(), "leader.q_follower",
            [2.0, weight])
    refused(lambda: BarrierSpec(mu=weight).check(), "planner.barrier.mu", weight)
    cond = [ConditionConfig("weights", weight_range=[0.7, weight])]
    refused(study(out_dir, conditions=cond, planners={
        "m": PlannerConfig("m", "model_based", "")}).validate, "conditions[0].weight_range",
        [0.7, weight])


@EXAMPLES
@given(tiny=st.floats(min_value=1e-300, max_value=1e-7))
def test_tiny_positive_numbers_that_break_a_solver_are_refused(tiny):
    refused(lambda: BarrierSpec(relax=tiny).check(), "planner.barrier.relax", tiny)
    refused(lambda: LeaderSpec(r=(tiny, 1.0)).check(), "leader.r", [tiny, 1.0])
    refused(lambda: SolverSpec(tol=tiny * 1e-6).check(), "planner.solver.tol", tiny * 1e-6)


def test_orders_and_iterations_are_bounded():
    refused(lambda: BarrierSpec(stand_in_order=1000).check(), "planner.barrier.stand_in_order",
            1000)
    refused(lambda: LeaderSpec(stand_in_order=1000).check(), "leader.stand_in_order", 1000)
    refused(lambda: SolverSpec(max_iter=10**9).check(), "planner.solver.max_iter", 10**9)


# ---------------------------------------------------------------- learners
@EXAMPLES
@given(lr=st.floats(min_value=1e12, max_value=1e300, exclude_min=True),
       good=st.floats(min_value=1e-8, max_value=1e12))
def test_the_learning_rate_is_in_a_sane_range(lr, good):
    """1e300 overflowed torch into a traceback; up to 1e12 the divergence guard answers."""
    refused(lambda: OptimConfig(lr=lr).validate("learner.optim"), "learner.optim.lr", lr)
    OptimConfig(lr=good).validate("learner.optim")


@EXAMPLES
@given(bandwidth=st.floats(min_value=1e-300, max_value=1e-6, exclude_max=True)
       | st.floats(min_value=1e3, max_value=1e300, exclude_min=True),
       good=st.floats(min_value=1e-6, max_value=1e3))
def test_the_kernel_bandwidth_is_in_standardised_units(bandwidth, good):
    """1e-300 underflowed every feature to 0 (LinAlgError), 1e300 overflowed."""
    refused(lambda: EDMDcConfig(bandwidth=bandwidth).validate(), "learner.bandwidth", bandwidth)
    EDMDcConfig(bandwidth=good).validate()


def test_training_sizes_and_shapes_are_bounded():
    refused(lambda: OptimConfig(epochs=10**9).validate("learner.optim"), "learner.optim.epochs",
            10**9)
    refused(lambda: OptimConfig(explode=1e300).validate("learner.optim"),
            "learner.optim.explode", 1e300)
    refused(lambda: NNConfig(hidden=[8] * 17).validate(), "learner.hidden", [8] * 17)
    refused(lambda: KoopmanConfig(lift_dim=10**6).validate(), "learner.lift_dim", 10**6)
    refused(lambda: EDMDcConfig(ridge=1e300).validate(), "learner.ridge", 1e300)


@pytest.mark.parametrize("n", [1, 2, 3, 4])
def test_fewer_training_trajectories_than_the_learner_needs_are_refused(interactions_file, n):
    """train.n=3 trains on 2 trajectories (62 states) and drew 100 RBF centres from them: a
    traceback; EDMDc's 111 unknowns per output need 4 trajectories of 30 steps."""
    message = refused(lambda: cli.preflight("train", training.TrainConfig, [
        "learner=edmdc", f"train.n={n}", f"data.path={interactions_file}"]), "train.n", n)
    assert message.startswith(f"train.n={n}: expected 5..400 for learner edmdc")
    cli.preflight("train", training.TrainConfig, [
        "learner=edmdc", "train.n=5", f"data.path={interactions_file}"])
    refused(lambda: cli.preflight("train", training.TrainConfig, [
        "learner=edmdc", "train.n=400", "learner.n_features=9999",
        f"data.path={interactions_file}"]), "learner.n_features", 9999)


def test_torch_threads_are_bounded(interactions_file):
    refused(lambda: cli.preflight("train", training.TrainConfig, [
        "learner=dmd", "train.n=100", f"data.path={interactions_file}",
        "train.threads=1000000"]), "train.threads", 1000000)


@EXAMPLES
@given(dt=st.floats(min_value=0.01, max_value=1.0), factor=st.floats(1.001, 1e6))
def test_a_step_neither_crosses_the_box_nor_turns_past_half_a_turn(dt, factor):
    """A speed whose one step spans more than the box, or a turn rate past pi per step (the
    heading aliases), is refused naming its key; at the bound it is accepted."""
    world = World()
    diagonal = float(np.sqrt(2.0) * (world.upper - world.lower))
    refused(lambda: World(dt=dt, v_max=factor * diagonal / dt).check(), "world.v_max")
    refused(lambda: World(dt=dt, w_max=factor * np.pi / dt).check(), "world.w_max")
    World(dt=dt, v_max=0.999 * diagonal / dt, w_max=0.999 * np.pi / dt).check()
