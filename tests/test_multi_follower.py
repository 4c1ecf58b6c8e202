"""The study of several followers (stage multi_follower): its start sets by the issue's rules,
its step limits, the group's failure kinds by their rules, real closed loops through the
study's own jobs against guide() called directly, and its refusals."""

import dataclasses

import numpy as np
import pytest

from stackguide.analysis.campaign import run_jobs
from stackguide.analysis.jobs import follower_states, make_jobs
from stackguide.analysis.study_config import ConditionConfig, StartsConfig, StudyConfig
from stackguide.base.errors import ConfigError
from stackguide.base.settings import study_settings
from stackguide.control.config import GuidanceConfig, PlannerConfig
from stackguide.control.guidance import (
    GROUP_FAILURES,
    GuidanceRun,
    TrueFollower,
    classify_group_run,
    guide,
)
from stackguide.control.planners import make_planner
from stackguide.control.problem import GroupSpec, LeaderSpec, LeadSpec
from stackguide.pipeline.studies import write_study
from stackguide.sim.world import World, heading_state

W = World()
LEAD = LeaderSpec(name="lead", problem="lead", lead=LeadSpec())
SIZES = (1, 2, 3, 5)


def group_study(count=6, planners=("model_based", "no_model", "herding"), sizes=SIZES,
                max_steps=150, per_follower=75, **kw) -> StudyConfig:
    kinds = {"model_based": "model_based", "no_model": "no_model", "herding": "herding"}
    return StudyConfig(
        name="multi_follower", world=W, leader=LEAD,
        planners={p: PlannerConfig(p, kinds[p], "") for p in planners},
        starts=StartsConfig(kind="group", count=count, seed=2027, leader_radius=2.5,
                            min_apart=0.5, min_goal_distance=2.0),
        conditions=[ConditionConfig(f"k{k}", followers=k) for k in sizes],
        guidance=GuidanceConfig(max_steps=max_steps, reach_radius=0.5,
                                steps_per_follower=per_follower), **kw)


def test_each_group_size_has_its_own_start_sets_by_the_rules_and_its_step_limit():
    cfg = group_study(count=8)
    cfg.validate()
    jobs = make_jobs(cfg)
    for k in SIZES:
        mine = [j for j in jobs if j.followers == k]
        assert len(mine) == 8 * len(cfg.planners)
        assert {j.max_steps for j in mine} == {150 + 75 * (k - 1)}  # the limit
        sets = {}
        for j in mine:  # every planner of a k from the same sets
            sets.setdefault(j.start, set()).add((j.leader0, j.follower0))
        assert all(len(s) == 1 for s in sets.values())
        for (leader, followers), in sets.values():
            p = np.asarray(followers, dtype=float).reshape(k, 3)[:, :2]
            q = np.asarray(leader[:2])
            assert W.is_valid(q) and W.is_valid(p).all()
            assert (np.hypot(*(p - q).T) <= 2.5).all() and (np.hypot(*(p - q).T) >= 0.5).all()
            gaps = np.hypot(*(p[:, None] - p[None]).transpose(2, 0, 1))[np.triu_indices(k, 1)]
            assert (gaps >= 0.5).all()
            assert (W.distance_to_target(p) >= 2.0).all()
    # the k = 1 condition's follower is one state, a group's k states
    assert follower_states(next(j for j in jobs if j.followers == 1)).shape == (4,)
    assert follower_states(next(j for j in jobs if j.followers == 5)).shape == (5, 4)


def _run(xf: np.ndarray, ul: np.ndarray, reason: str, k: int) -> GuidanceRun:
    steps = len(ul)
    xl = np.tile(heading_state(1.0, 1.0, 0.0), (steps + 1, 1))
    return GuidanceRun(xl, xf, ul, np.zeros((steps, k, 2)), np.zeros(steps),
                       np.ones(steps, dtype=int), np.full(steps, "ok"),
                       np.zeros(steps, dtype=bool), reason)


def _walk(starts, ends, steps):
    """States (steps+1, k, 4) of followers walking straight from starts to ends (k, 2)."""
    t = np.linspace(0.0, 1.0, steps + 1)[:, None, None]
    p = np.asarray(starts)[None] + t * (np.asarray(ends) - np.asarray(starts))[None]
    return heading_state(p[..., 0], p[..., 1], np.zeros(p.shape[:2]))


def test_each_group_failure_kind_by_its_rule():
    target = np.asarray(W.target)
    starts = np.array([[2.0, 2.0], [2.5, 1.5], [1.5, 2.5]])
    moving = np.tile([1.0, 0.3], (40, 1))
    home = target + np.array([[0.2, 0.0], [0.0, 0.3], [0.1, 0.1]])
    part = home.copy()
    part[2] = starts[2]  # the last follower never leaves
    cases = {
        "": (_walk(starts, home, 40), moving, "reached"),
        "straggler_lost": (_walk(starts, part, 40), moving, "max_steps"),
        "max_steps": (_walk(starts, starts + 0.5, 40), moving, "max_steps"),
        "standstill": (_walk(starts, part, 40), np.zeros((40, 2)), "max_steps"),
        "infeasible": (_walk(starts, starts + 0.5, 40), moving, "follower_infeasible"),
        "collision": (_walk(starts, starts + 0.5, 40), moving, "collision_follower"),
        "separation": (_walk(starts, starts + 0.5, 40), moving, "separation"),
    }
    assert set(cases) == set(GROUP_FAILURES) - {"error"}
    for kind, (xf, ul, reason) in cases.items():
        out = classify_group_run(_run(xf, ul, reason, 3), W, LEAD)
        assert out["failure"] == kind, (kind, out)
        worst = W.distance_to_target(xf[..., :2]).max(axis=1)
        assert out["min_distance"] == pytest.approx(worst.min())
    # success within r: all at one state, before a collision's last state
    xf, ul, _ = cases[""]
    out = classify_group_run(_run(xf, ul, "collision_follower", 3), W, LEAD)
    worst = W.distance_to_target(xf[..., :2]).max(axis=1)
    assert out["success_r0.5"] == bool((worst[:-1] <= 0.5).any())


@pytest.mark.slow
def test_the_study_runs_are_the_closed_loops_guide_runs_directly(tmp_path):
    """A small study (k = 1 and 2, two start sets, the exact group planner and both
    baselines) through the study's own jobs; each row and trajectory against guide() called
    directly with a planner built here, and the written folder's shapes."""
    cfg = group_study(count=2, sizes=(1, 2), max_steps=60, per_follower=20,
                      out=str(tmp_path / "mf"), workers=1)
    cfg.validate()
    jobs = make_jobs(cfg)
    rows = run_jobs(cfg, jobs, progress=False)
    for job, row in zip(jobs, rows, strict=True):
        pcfg = cfg.planners[job.planner]
        planner = make_planner(pcfg, W, LEAD, cfg.follower, None,
                               group=GroupSpec() if job.followers > 1 else None)
        run = guide(planner, W, heading_state(*job.leader0), follower_states(job),
                    TrueFollower(cfg.follower, W), max_steps=60 + 20 * (job.followers - 1),
                    reach_radius=0.5)
        assert row["reason"] == run.reason and row["steps"] == run.steps
        np.testing.assert_array_equal(row["xf"], run.xf)
        np.testing.assert_array_equal(row["xl"], run.xl)
        xf = run.xf.reshape(len(run.xf), -1, 4)
        assert row["followers"] == job.followers
        assert row["home"] == int((W.distance_to_target(xf[-1, :, :2]) <= 0.5).sum())
        assert row["failure"] in GROUP_FAILURES
        assert (row["failure"] == "") == (row["reason"] == "reached")
    summary = write_study(cfg.out, rows, study_settings(cfg), cfg.name)
    traj = np.load(tmp_path / "mf" / "trajectories.npz")
    assert traj["xf"].shape[2:] == (2, 4) and list(traj["followers"]) == [r["followers"]
                                                                         for r in rows]
    one = [i for i, r in enumerate(rows) if r["followers"] == 1]
    assert np.isnan(traj["xf"][one, :, 1]).all()  # a group of one pads the second follower
    assert {(s["condition"], s["planner"]) for s in summary} == {
        (f"k{k}", p) for k in (1, 2) for p in cfg.planners}
    assert all(f"failure_{kind}" in s for s in summary for kind in GROUP_FAILURES if kind)


@pytest.mark.parametrize(("change", "key"), [
    (dict(conditions=[ConditionConfig("k0", followers=0)]), "conditions[0].followers"),
    (dict(conditions=[ConditionConfig("k11", followers=11)]), "conditions[0].followers"),
    (dict(leader=LeaderSpec(), planners={"model_based": PlannerConfig(
        "model_based", "model_based", "")}), "leader.problem"),
    (dict(conditions=[ConditionConfig("k3", followers=3, noise=0.05)]), "conditions[0]"),
    (dict(guidance=GuidanceConfig(max_steps=9000, steps_per_follower=600)),
     "conditions[0].followers"),
])
def test_a_group_study_that_cannot_run_is_refused_by_its_key(change, key):
    cfg = dataclasses.replace(group_study(sizes=(3,)), **change)
    with pytest.raises(ConfigError) as err:
        cfg.validate()
    assert str(err.value).startswith(f"{key}="), str(err.value)


def test_followers_need_group_start_sets_and_single_studies_keep_their_settings():
    cfg = dataclasses.replace(group_study(sizes=(2,)), starts=StartsConfig(kind="hard"))
    with pytest.raises(ConfigError, match=r"^starts\.kind"):
        cfg.validate()
    single = StudyConfig(world=W)  # a study of one follower records no key of groups
    record = study_settings(single)
    assert "group" not in record and "min_apart" not in record["starts"]
    assert "steps_per_follower" not in record["guidance"]
    assert all("followers" not in c for c in record["conditions"])
