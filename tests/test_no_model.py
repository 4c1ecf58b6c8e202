"""The no-model baseline (``planner=no_model``, ``control.lead.NoModelPlanner``): its control is
the lead policy of the lead.py docstring computed by hand, it never asks a follower model or his
best response anything, it is one fixed candidate of the lead planner's family, the guide stage
runs it and refuses it with a leader problem other than lead, and the lead studies compose it."""

import json
import math
import sys
from pathlib import Path

import forkserver
import numpy as np
import pytest
from omegaconf import OmegaConf

import stackguide.control.lead as lead_mod
import stackguide.sim.follower as follower_mod
from stackguide.base.errors import ConfigError
from stackguide.control.config import PlannerConfig
from stackguide.control.guidance import REASONS, guide
from stackguide.control.lead import NoModelPlanner, make_lead_planner
from stackguide.control.planners import LeaderSpec, LeadSpec, make_planner
from stackguide.control.problem import LeadPolicy
from stackguide.sim.follower import FollowerCost
from stackguide.sim.world import World, heading_state

ROOT = Path(__file__).resolve().parents[1]
W = World()
LEAD = LeaderSpec(name="lead", problem="lead")
START_C = tuple(heading_state(*OmegaConf.load(ROOT / "conf" / "start" / "C.yaml")[robot])
                for robot in ("leader", "follower"))
# no obstacles, the destination on the row y = 0.5: from a follower on that row his shortest
# path is the row itself, D(p) = 9 - x along it and his descent direction (1, 0)
OPEN = World(obstacles=(), target=(9.0, 0.5))


def no_model(gap: float, offset: float, world: World = W, leader: LeaderSpec = LEAD):
    cfg = PlannerConfig("no_model", "no_model", "", policy=LeadPolicy(gap, offset))
    cfg.validate(leader=leader, world=world)
    return make_planner(cfg, world, leader, FollowerCost(), None)


def by_hand(xl: tuple, xf: tuple, gap: float, offset: float) -> tuple[float, float, set]:
    """The policy pi_{g, o} of the lead.py docstring in OPEN, from its definition: LeadSpec's
    default knobs, the follower on the row y = 0.5 at a node of the 0.1 m grid. Returns v, w
    and which of "clipped" (w at +-w_max), "slid" and "capped" (v by the free run) happened."""
    spec, world = LeadSpec(), OPEN
    (xL, yL, thL), (xF, yF, _) = xl, xf
    assert yF == 0.5
    # lead point: gap / 0.1 walk steps of 0.1 m down D from his node, i.e. along +x
    q = (xF + round(gap / 0.1) * 0.1, yF)
    delta = (1.0, 0.0)
    h = (math.cos(offset) * delta[0] - math.sin(offset) * delta[1],
         math.sin(offset) * delta[0] + math.cos(offset) * delta[1])
    d = (q[0] - xL, q[1] - yL)
    dist = math.hypot(*d)
    s = min(max(dist / spec.blend, 0.0), 1.0)
    aim = [s * d[i] / dist + (1 - s) * h[i] + spec.heading_bias * s * h[i] for i in range(2)]
    # sliding: no obstacles; the nearest wall of the box [0.1, 9.9]^2 and its inward normal
    walls = {(xL - 0.1): (1.0, 0.0), (9.9 - xL): (-1.0, 0.0), (yL - 0.1): (0.0, 1.0),
             (9.9 - yL): (0.0, -1.0)}
    clear = min(walls)
    n = walls[clear]
    inward = aim[0] * n[0] + aim[1] * n[1]
    happened = set()
    if clear < spec.slide_clearance and inward < 0:
        aim = [aim[i] + (spec.slide_push - inward) * n[i] for i in range(2)]
        happened.add("slid")
    err = math.atan2(aim[1], aim[0]) - thL
    err = (err + math.pi) % (2 * math.pi) - math.pi
    w = min(max(err / world.dt, -world.w_max), world.w_max)
    if abs(err / world.dt) > world.w_max:
        happened.add("clipped")
    v = min(max(spec.speed_gain * dist, 0.0), world.v_max) * max(math.cos(err), 0.0) ** 2
    # the cap: her largest collision-free step along her heading (the box's walls), <= v_max dt
    c, sn = math.cos(thL), math.sin(thL)
    # less the braking buffer kept from the walls, at most v_max dt
    walls = [(9.9 - xL) / c] if c > 0 else [(xL - 0.1) / -c] if c < 0 else []
    walls += [(9.9 - yL) / sn] if sn > 0 else [(yL - 0.1) / -sn] if sn < 0 else []
    run = min([world.v_max * world.dt, *(max(r - spec.brake_buffer, 0.0) for r in walls)])
    if run / world.dt < v:
        v = run / world.dt
        happened.add("capped")
    return v, w, happened


CASES = {  # (leader [x, y, th], follower [x, y, th], gap, offset): what happens
    # far from walls and the lead point: aim d/|d| + 0.5 h, a turn clipped at w_max
    "open": ((2.0, 2.0, 0.3), (3.0, 0.5, 1.0), 1.5, 0.4, {"clipped"}),
    # 0.02 above the bottom wall heading into it: the speed capped by the free run (0.1 m)
    "capped": ((2.0, 0.12, -0.2), (3.0, 0.5, 0.0), 1.0, 0.0, {"capped"}),
    # 0.1 above the bottom wall, an aim into it: slid along it with the outward push
    "sliding": ((5.0, 0.2, 0.0), (4.0, 0.5, 0.0), 3.0, -0.8, {"slid"}),
}


@pytest.mark.parametrize("case", CASES)
def test_the_first_control_is_the_policy_computed_by_hand(case):
    xl, xf, gap, offset, expected = CASES[case]
    v, w, happened = by_hand(xl, xf, gap, offset)
    assert happened == expected  # each case exercises the part of the policy it is named for
    planner = no_model(gap, offset, world=OPEN)
    plan = planner.plan(heading_state(*xl), heading_state(*xf))
    assert plan.success and plan.ul.shape == (1, 2) and plan.iterations == 1
    np.testing.assert_allclose(plan.ul[0], [v, w], rtol=0, atol=1e-6)
    assert plan.solve_time > 0  # the policy call's time
    # her next state is the only prediction; his is unknown to her
    np.testing.assert_allclose(plan.xl[1], OPEN.step(heading_state(*xl), plan.ul[0]))
    assert np.isnan(plan.xf[1]).all() and np.array_equal(plan.xf[0], heading_state(*xf))


@pytest.mark.parametrize("gap, offset", [(1.0, -0.8), (1.5, 0.0), (2.2, 0.4), (3.0, 0.8)])
def test_it_is_one_fixed_candidate_of_the_lead_planners_family(gap, offset):
    """From the paper's start C and along the run: its control is the first control that the
    lead planner's rollout gives that candidate (the same policy, the same cap), bit for bit."""
    baseline = no_model(gap, offset)
    search = make_lead_planner(W, LEAD.lead, FollowerCost(), None)
    assert (gap, offset) in {tuple(c) for c in search.family}
    run = guide(baseline, W, *START_C, max_steps=25)
    for k in range(len(run.ul)):
        ul = search.evaluate(run.xl[k], run.xf[k], np.array([[gap, offset]])).ul
        np.testing.assert_array_equal(run.ul[k], ul[0, 0])
    # and from leaders near the obstacles and walls, facing anywhere: there the cap binds
    rng = np.random.default_rng(7)
    capped = 0
    for _ in range(150):
        xl, xf = near_a_wall(rng), None
        while xf is None or not W.is_valid(xf[:2]):
            xf = heading_state(*(xl[:2] + rng.uniform(-2, 2, 2)), rng.uniform(-np.pi, np.pi))
        u = baseline.plan(xl, xf).ul[0]
        ul = search.evaluate(xl, xf, np.array([[gap, offset]])).ul
        np.testing.assert_array_equal(u, ul[0, 0])
        raw = baseline.policy(xl[None], xf[None], baseline.field.steps(np.array([gap])),
                              np.cos([offset]), np.sin([offset]))[0]
        capped += u[0] < raw[0]
    assert capped >= 1  # the cap was exercised


def near_a_wall(rng: np.random.Generator) -> np.ndarray:
    """A valid leader state whose position is 0.3 to 0.4 from an obstacle or a wall of the box
    (beyond the sliding band, within one step's reach), facing anywhere."""
    while True:
        p = rng.uniform(W.lower, W.upper, 2)
        if W.is_valid(p) and 0.3 <= min(W.min_clearance(p), *(p - W.lower),
                                        *(W.upper - p)) <= 0.4:
            return heading_state(p[0], p[1], rng.uniform(-np.pi, np.pi))


class Raising:
    """A follower model that must never be touched."""

    def __getattr__(self, name):
        raise AssertionError(f"the no-model baseline used its model's {name!r}")


def test_it_never_calls_a_follower_model_or_his_best_response(monkeypatch):
    real = follower_mod.best_response

    def forbidden(*args, **kwargs):
        raise AssertionError("the no-model baseline called a follower's best response")

    monkeypatch.setattr(follower_mod, "best_response", forbidden)
    monkeypatch.setattr(lead_mod, "best_response", forbidden)
    monkeypatch.setattr(lead_mod.LeadPlanner, "evaluate", forbidden)  # no rollout, no search
    monkeypatch.setattr(lead_mod.ExactRollout, "__init__", forbidden)
    monkeypatch.setattr(lead_mod.LearnedRollout, "__init__", forbidden)
    cfg = PlannerConfig("no_model", "no_model", "", policy=LeadPolicy(1.5, 0.0))
    planner = make_planner(cfg, W, LEAD, FollowerCost(), Raising())
    assert isinstance(planner, NoModelPlanner)

    class TrueFollower:  # the closed loop's real follower, on the saved best response
        def respond(self, xf, xl_next, xl=None):
            u, ok = real(xf[None], xl_next[None], FollowerCost(), W)
            return u[0], bool(ok[0])

    run = guide(planner, W, *START_C, TrueFollower(), max_steps=150)
    assert run.steps >= 10 and run.reason in REASONS
    assert set(run.status) == {"ok"} and (run.iterations == 1).all()


def test_it_needs_the_lead_problem():
    paper = LeaderSpec()
    cfg = PlannerConfig("no_model", "no_model", "")
    with pytest.raises(ConfigError, match=r"planner\.kind='no_model': expected "
                                          r"leader\.problem='lead'.*leader\.problem='horizon'"):
        cfg.validate(leader=paper)
    with pytest.raises(ConfigError, match=r"planners\.base\.kind='no_model'"):
        cfg.validate("planners.base", leader=paper)
    # a study builds it without a validated pairing: make_planner refuses it the same way
    with pytest.raises(ConfigError, match=r"planner\.kind='no_model'.*leader\.problem"):
        make_planner(cfg, W, paper, FollowerCost(), None)


@pytest.mark.parametrize("policy, message", [
    (LeadPolicy(gap=0.0), "planner.policy.gap=0.0: expected a gap in [0.05, 10] m"),
    (LeadPolicy(gap=float("nan")), "planner.policy.gap=nan"),
    (LeadPolicy(offset=4.0), "planner.policy.offset=4.0: expected an offset in [-pi, pi] rad"),
])
def test_a_bad_policy_is_refused_naming_its_key(policy, message):
    with pytest.raises(ConfigError) as err:
        PlannerConfig("no_model", "no_model", "", policy=policy).validate(leader=LEAD)
    assert message in str(err.value)


def test_the_lead_studies_compose_it_with_the_shipped_law():
    """conf/random_starts_lead*.yaml and conf/robustness_lead.yaml run it beside their other
    planners, with conf/planner/no_model.yaml's law; the paper's problem's studies do not."""
    from stackguide.analysis.study_config import StudyConfig
    from stackguide.base import frozen
    from stackguide.pipeline import cli

    cli.register_schema("study", StudyConfig)
    shipped = OmegaConf.load(ROOT / "conf" / "planner" / "no_model.yaml")
    law = LeadPolicy(float(shipped.policy.gap), float(shipped.policy.offset))
    others = {"random_starts_lead": ["koopman", "nn", "dmd", "edmdc", "model_based"],
              "random_starts_lead_paper_like": ["koopman", "nn", "dmd", "edmdc", "model_based"],
              "robustness_lead": ["koopman", "model_based"]}
    for name, planners in others.items():
        cfg = frozen.from_view(OmegaConf.to_object(cli.compose(name, [])))
        assert list(cfg.planners) == [*planners, "no_model"], name
        assert cfg.leader.uses_lead and cfg.planners["no_model"].kind == "no_model"
        assert cfg.planners["no_model"].policy == law
        cfg.planners["no_model"].validate("planners.no_model", leader=cfg.leader,
                                          world=cfg.world)
    for name in ("random_starts", "robustness"):
        assert "no_model" not in frozen.from_view(OmegaConf.to_object(cli.compose(name, [])))\
            .planners


def run_guide(*overrides, cwd):
    return forkserver.run([sys.executable, str(ROOT / "stages" / "guide.py"), *overrides],
                          capture_output=True, text=True, cwd=cwd)


def test_the_guide_stage_runs_it_from_start_c(tmp_path):
    res = run_guide("planner=no_model", "leader=lead", "start=C", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    out = tmp_path / "runs" / "guide" / "no_model" / "lead" / "C"  # the default out names it
    summary = json.loads((out / "summary.json").read_text())
    assert summary["planner"] == "no_model" and summary["leader"] == "lead"
    assert summary["start"] == "C" and summary["reason"] in REASONS and summary["steps"] >= 1
    assert summary["failed_solves"] == 0
    settings = json.loads((out / "config.json").read_text())
    assert settings["planner"]["kind"] == "no_model" and "model" not in settings
    shipped = OmegaConf.load(ROOT / "conf" / "planner" / "no_model.yaml")
    assert settings["planner"]["policy"] == OmegaConf.to_container(shipped.policy)
    with np.load(out / "trajectory.npz") as z:
        assert len(z["ul"]) == summary["steps"] and (z["iterations"] == 1).all()


def test_the_guide_stage_refuses_it_with_the_papers_problem(tmp_path, store_untouched):
    out = tmp_path / "out"
    res = run_guide("planner=no_model", "leader=paper", "start=C", f"out={out}", cwd=tmp_path)
    assert res.returncode == 2, res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1, res.stderr
    assert lines[0].startswith("error: guide: planner.kind='no_model': expected "
                               "leader.problem='lead'"), lines[0]
    assert "leader=paper" in lines[0]
    assert not out.exists() and store_untouched()
