"""Our cluttered world (conf/world/cluttered.yaml), loaded as the stages load it and measured
independently of the yaml's comments and of ``World``'s clearance formulas: each body is
sampled densely along its boundary, drawn from the shape's description (an ellipse of
semi-axes r s, a rectangle of half-sides r s, a diamond of half-diagonals r s), and every gap
is the least distance between samples (of two bodies, or of a body and a wall)."""

import functools
import itertools
import json
import runpy
from pathlib import Path

import numpy as np
import pytest
import yaml
from omegaconf import OmegaConf
from planning_helpers import FIT_DATA, dmd_model
from scipy import ndimage
from scipy.spatial import cKDTree

from stackguide.analysis.conformal import set_starts
from stackguide.base import frozen
from stackguide.base.errors import ModelFileError
from stackguide.control.config import check_model
from stackguide.data import trajectories as datamod
from stackguide.pipeline import cli
from stackguide.sim.leader import DistanceField
from stackguide.sim.world import World
from stages import STUDIES, run_stage

ROOT = Path(__file__).resolve().parents[1]
NEIGHBOURS = 1.5      # m: bodies (or a body and a wall) nearer than this are neighbours ...
PASSAGE = (0.6, 1.2)  # m: ... and the passage between them is this wide
TARGET_CLEAR = 0.6    # m: the target's least distance from every body
SAMPLES = 4000        # boundary samples per body: a multiple of 4, so the extremes are samples
# the stage configs that name a world: a stage's own `world` default, or study_base's
WORLD_STAGES = sorted({p.stem for p in (ROOT / "conf").glob("*.yaml")
                       if "\n  - world: " in p.read_text()
                       and (ROOT / "stages" / p.name).with_suffix(".py").is_file()} | STUDIES)


def conf_layers(group: str, name: str) -> list:
    """conf/<group>/<name>.yaml with the configs of its defaults list merged first (as
    benchmarks/tune_no_model.py composes the shipped world)."""
    node = OmegaConf.load(ROOT / "conf" / group / f"{name}.yaml")
    parents = [d for d in node.pop("defaults", []) if d != "_self_"]
    return [layer for parent in parents for layer in conf_layers(group, parent)] + [node]


@functools.cache
def load_stage(script: str) -> None:
    """Import stages/<script>.py as its command line would (not running it): its stage_main
    registers the stage's schema for its conf/ files."""
    runpy.run_path(str(ROOT / "stages" / f"{script}.py"))


def composed(name: str, overrides: list[str]):
    """conf/<name>.yaml composed by Hydra as its stage composes it, as the frozen schema."""
    load_stage("study" if name in STUDIES else name)
    return frozen.from_view(OmegaConf.to_object(cli.compose(name, overrides)))


@pytest.fixture(scope="module")
def world() -> World:
    w = frozen.compose(World, *conf_layers("world", "cluttered"))
    w.check()
    return w


def kind(ob) -> str:
    if ob.norm == "l2":
        return "circle" if ob.scale[0] == ob.scale[1] else "ellipse"
    return {"linf": "rectangle", "l1": "diamond"}[ob.norm]


def boundary(ob, m: int = SAMPLES) -> np.ndarray:
    """m points (m, 2) evenly along the body's boundary, from its shape's description."""
    (cx, cy), (ax, ay) = ob.centre, (ob.radius * ob.scale[0], ob.radius * ob.scale[1])
    if ob.norm == "l2":  # the ellipse of semi-axes ax, ay
        t = np.linspace(0.0, 2 * np.pi, m, endpoint=False)
        return np.column_stack([cx + ax * np.cos(t), cy + ay * np.sin(t)])
    corners = ([(ax, ay), (-ax, ay), (-ax, -ay), (ax, -ay)] if ob.norm == "linf"
               else [(ax, 0.0), (0.0, ay), (-ax, 0.0), (0.0, -ay)])  # rectangle, diamond
    corners = np.array(corners)
    s = np.arange(m) * 4.0 / m
    k, f = s.astype(int), (s - s.astype(int))[:, None]
    return np.array([cx, cy]) + corners[k] * (1 - f) + corners[(k + 1) % 4] * f


def inside(ob, p: np.ndarray) -> np.ndarray:
    """True where points p (..., 2) lie in the closed body (the shape's description)."""
    ax, ay = ob.radius * ob.scale[0], ob.radius * ob.scale[1]
    u, v = np.abs(p[..., 0] - ob.centre[0]) / ax, np.abs(p[..., 1] - ob.centre[1]) / ay
    if ob.norm == "l2":
        return u * u + v * v <= 1.0
    return np.maximum(u, v) <= 1.0 if ob.norm == "linf" else u + v <= 1.0


def gaps(world: World) -> tuple[dict, dict]:
    """The least distance between the boundary samples of every two bodies, {(i, j): m}, and
    from each body's samples to each wall, {(i, wall): m} (1-based obstacle numbers)."""
    samples = [boundary(ob) for ob in world.obstacles]
    trees = [cKDTree(b) for b in samples]
    pairs = {(i + 1, j + 1): float(trees[j].query(samples[i])[0].min())
             for i, j in itertools.combinations(range(len(samples)), 2)}
    lo, hi = world.lower, world.upper
    walls = {}
    for i, b in enumerate(samples):
        for wall, d in (("left", b[:, 0] - lo), ("right", hi - b[:, 0]),
                        ("bottom", b[:, 1] - lo), ("top", hi - b[:, 1])):
            walls[(i + 1, wall)] = float(d.min())
    return pairs, walls


def test_every_stage_with_a_world_composes_this_one(world):
    """world=cluttered is the same World through every stage config that names a world (the
    studies through conf/study_base.yaml), and the paper's stays their default."""
    assert {"generate", "guide", "calibrate", "random_starts_lead",
            "random_starts_lead_paper_like"} <= set(WORLD_STAGES)
    for name in WORLD_STAGES:
        cfg = composed(name, ["world=cluttered"])
        assert cfg.world == world, name
        assert composed(name, []).world == frozen.compose(World, *conf_layers("world", "paper"))
    assert world.fingerprint() != World().fingerprint()


def test_it_has_8_to_10_obstacles_of_every_kind_in_the_papers_box(world):
    paper = frozen.compose(World, *conf_layers("world", "paper"))
    assert 8 <= len(world.obstacles) <= 10
    assert {kind(ob) for ob in world.obstacles} == {"rectangle", "circle", "ellipse", "diamond"}
    for key in ("lower", "upper", "target", "dt", "v_max", "w_max", "margin", "separation"):
        assert getattr(world, key) == getattr(paper, key), key
    # the boundary samples are the bodies' boundaries as World reads them (clearance -margin)
    for j, ob in enumerate(world.obstacles):
        np.testing.assert_allclose(world.clearance(boundary(ob))[:, j], -world.margin,
                                   atol=1e-12)


def test_neighbours_are_apart_by_a_narrow_passage(world):
    """Every two bodies, and every body and wall, nearer than 1.5 m are 0.6-1.2 m apart; no
    body overlaps another or leaves the box; and there are narrow passages to speak of."""
    pairs, walls = gaps(world)
    near = {k: d for k, d in {**pairs, **walls}.items() if d < NEIGHBOURS}
    wrong = {k: round(d, 3) for k, d in near.items() if not PASSAGE[0] <= d <= PASSAGE[1]}
    assert not wrong, wrong
    assert min(walls.values()) > 0  # every body inside the box
    for i, j in itertools.combinations(range(len(world.obstacles)), 2):  # and apart
        a, b = world.obstacles[i], world.obstacles[j]
        assert not inside(b, boundary(a)).any() and not inside(a, boundary(b)).any(), (i, j)
    assert sum(1 for k in near if isinstance(k[1], int)) >= 8, near  # body-to-body passages
    assert sum(1 for k in near if isinstance(k[1], str)) >= 4, near  # body-to-wall passages


def test_the_target_is_valid_and_well_clear(world):
    target = np.array(world.target)
    assert world.is_valid(target)
    for ob in world.obstacles:
        assert not inside(ob, target)
        assert np.hypot(*(boundary(ob) - target).T).min() >= TARGET_CLEAR, ob


@pytest.mark.parametrize("grid", ["valid", "data", "lead"])
def test_the_free_space_is_connected_to_the_target(world, grid):
    """The Dijkstra field from the target is finite at every free node of its grid: no sealed
    pockets, for the valid positions (zero clearance, 0.05 m) and for the fields the data
    stage's goal-directed leaders and the lead planner build (their spacings, clearances)."""
    spacing, clearance = 0.05, 0.0
    if grid == "data":
        leader = composed("generate", ["world=cluttered"]).data.leader
        spacing, clearance = leader.field_spacing, leader.field_clearance
    elif grid == "lead":
        lead = composed("random_starts_lead", ["world=cluttered"]).leader.lead
        spacing, clearance = lead.field_spacing, lead.field_clearance
    field = DistanceField.compute(world, spacing=spacing, clearance=clearance)
    nodes = np.stack(np.meshgrid(field.nodes, field.nodes, indexing="ij"), axis=-1)
    free = world.in_box(nodes) & (world.min_clearance(nodes) >= clearance)
    if clearance == 0.0:
        assert (free == world.is_valid(nodes)).all()
    assert free.sum() > 0.7 * world.in_box(nodes).sum()
    unreached = nodes[free & (field.values >= field.blocked_value)]
    assert not len(unreached), unreached[:5].round(2).tolist()


def test_the_clutter_stands_between_the_lower_left_and_the_target(world):
    """Grow every body and wall by half a passage's width (0.6 m): the target's component no
    longer reaches the lower left, so every way there leads through passages under 1.2 m;
    grown by less than half the narrowest gap, everything free is still one component."""
    h = 0.02
    axis = np.arange(world.lower, world.upper + h / 2, h)
    grid = np.stack(np.meshgrid(axis, axis, indexing="ij"), axis=-1)
    tree = cKDTree(np.concatenate([boundary(ob) for ob in world.obstacles]))
    to_body = tree.query(grid.reshape(-1, 2))[0].reshape(grid.shape[:2])
    to_wall = np.minimum(grid - world.lower, world.upper - grid).min(axis=-1)
    outside = ~np.any([inside(ob, grid) for ob in world.obstacles], axis=0)

    def components(grow: float) -> tuple[np.ndarray, int]:
        labels, _ = ndimage.label(outside & (to_body > grow) & (to_wall > grow),
                                  structure=np.ones((3, 3)))
        i, j = np.rint((np.array(world.target) - world.lower) / h).astype(int)
        return labels, labels[i, j]

    labels, target = components(PASSAGE[1] / 2)
    lower_left = (grid[..., 0] < 3.0) & (grid[..., 1] < 3.0) & (labels > 0)
    assert target > 0 and lower_left.any()
    assert not (labels[lower_left] == target).any()
    pairs, walls = gaps(world)
    labels, target = components(0.45 * min([*pairs.values(), *walls.values()]))
    assert set(np.unique(labels[labels > 0])) == {target}


@pytest.mark.parametrize("study", ["random_starts_lead", "random_starts_lead_paper_like"])
def test_the_study_start_sampler_draws_100_valid_pairs(world, study):
    """The lead studies' start sets (conf/study_base.yaml's settings, the hard and the
    paper-like kind) on the pipeline's evaluation seed: 100 valid pairs, as specified."""
    seed = yaml.safe_load((ROOT / "params.yaml").read_text())["study"]["evaluation_seed"]
    cfg = composed(study, ["world=cluttered", "starts.count=100", f"starts.seed={seed}"])
    s = cfg.starts
    assert s.kind == ("hard" if study == "random_starts_lead" else "paper_like")
    s.validate(cfg.world)
    leaders, followers = s.sample(cfg.world)
    assert leaders.shape == followers.shape == (100, 3)
    assert world.is_valid(leaders[:, :2]).all() and world.is_valid(followers[:, :2]).all()
    apart = np.hypot(*(leaders[:, :2] - followers[:, :2]).T)
    assert (apart >= world.separation).all()
    assert (world.distance_to_target(followers[:, :2]) >= s.min_goal_distance).all()
    if s.kind == "hard":
        assert (apart <= s.leader_radius).all()
    else:
        assert (apart >= s.leader_distance[0]).all() and (apart <= s.leader_distance[1]).all()
        to_goal = np.array(world.target) - leaders[:, :2]
        off = np.angle(np.exp(1j * (leaders[:, 2] - np.arctan2(to_goal[:, 1], to_goal[:, 0]))))
        assert (np.abs(np.rad2deg(off)) <= s.heading_offset_deg + 1e-9).all()
    assert len(np.unique(followers[:, :2].round(9), axis=0)) == 100
    assert ((followers[:, :2] < 5.0).all(axis=1)).sum() >= 15  # the lower left gets its share


def test_the_calibrate_stage_draws_its_sets_in_it():
    params = yaml.safe_load((ROOT / "params.yaml").read_text())["calibrate"]
    cfg = composed("calibrate", ["world=cluttered", "planner=dmd",
                                 f"calibration.seed={params['calibration_seed']}",
                                 f"calibration.runs={params['calibration_runs']}",
                                 f"coverage.seed={params['coverage_seed']}",
                                 f"coverage.runs={params['coverage_runs']}"])
    for s in (cfg.calibration, cfg.coverage):
        starts = set_starts(cfg, s)
        assert len(starts) == s.runs
        for _, leader, follower in starts:
            assert cfg.world.is_valid(np.array([leader[:2], follower[:2]])).all()


@pytest.mark.slow
def test_its_data_and_models_stay_in_it(world, tmp_path):
    """The generate stage with world=cluttered writes data of this world (the loader checks
    every position against the world its meta names), the train stage's model of it records
    the world: the cluttered studies' planners take it, the paper world's refuse it (and a
    model of the paper world is refused in this one)."""
    data_file, models_dir = tmp_path / "interactions.npz", tmp_path / "models"
    res = run_stage("generate", "world=cluttered", "data.n=120", f"data.out={data_file}",
                    cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    data = datamod.load(data_file)
    assert frozen.compose(World, data.meta["config"]["world"]) == world
    assert world.is_valid(data.xf[..., :2]).all() and world.is_valid(data.xl[..., :2]).all()
    assert not any(data.meta["dropped"].values())
    res = run_stage("train", "learner=dmd", "train.n=120", "seed=0", f"data.path={data_file}",
                    f"models_dir={models_dir}", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    folder = models_dir / "dmd" / "n120" / "s0"
    assert json.loads((folder / "model.json").read_text())["world"] == world.fingerprint()
    for study in ("random_starts_lead", "random_starts_lead_paper_like"):
        mine = composed(study, ["world=cluttered"])
        check_model(folder, mine.planners["dmd"], mine.world)  # taken
        paper = composed(study, [])
        with pytest.raises(ModelFileError, match=r"a model of another world \(world.obstacles="):
            check_model(folder, paper.planners["dmd"], paper.world)
    # and a model of the paper world is refused in this one
    theirs = tmp_path / "paper" / "dmd" / "n400" / "s0"
    dmd_model().save(theirs, meta={"n": 400, "seed": 0}, **FIT_DATA)
    with pytest.raises(ModelFileError, match=r"a model of another world \(world.obstacles="):
        check_model(theirs, mine.planners["dmd"], mine.world)
