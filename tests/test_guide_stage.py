"""The `guide` stage: bad input stops it before any planning; a run writes its files and its
MLflow run, which point at each other."""

import json
from pathlib import Path

import mlflow
import numpy as np
import pytest
from planning_helpers import FIT_DATA, dmd_model

from stages import run_stage

ROOT = Path(__file__).resolve().parents[1]


def run_guide(*overrides, cwd):
    return run_stage("guide", *overrides, cwd=cwd)


@pytest.fixture()
def model_dir(tmp_path):
    path = tmp_path / "models" / "dmd"
    dmd_model().save(path, meta={"note": "test"}, **FIT_DATA)
    return path


@pytest.mark.parametrize("overrides, message", [
    (["start.name=x", "start.follower=[2.5,2.8,0.0]"],
     "start.follower=[2.5, 2.8]: expected a collision-free position (it lies inside obstacle 1"),
    (["start.name=x", "start.leader=[10.5,5.0,0.0]"],
     "start.leader=[10.5, 5.0]: expected a position inside the box [0.1, 9.9]^2"),
    (["start.name=x", "start.leader=[1.0,2.0]"],
     "start.leader=[1.0, 2.0]: expected [x, y, theta] as 3 finite numbers"),
    (["start.leader=[1.0,7.9,1.0]"],
     "start.name='A': expected a new name for a start that differs from the preset A.yaml"),
    (["planner.solver.name=magic"], "planner.solver.name='magic': expected one of sqp_qpoases"),
    (["planner.barrier.mu=0"], "planner.barrier.mu=0.0: expected a positive number"),
    (["guidance.max_steps=0"], "guidance.max_steps=0: expected an integer >= 1"),
    (["model.path=/nonexistent"], "model.path='/nonexistent': expected a saved model folder"),
])
def test_bad_input_stops_before_any_planning(tmp_path, model_dir, overrides, message,
                                             store_untouched):
    planner = "model_based" if "barrier" in overrides[0] else "dmd"
    out = tmp_path / "out"
    res = run_guide(f"planner={planner}", f"model.path={model_dir}", f"out={out}", *overrides,
                    cwd=tmp_path)
    assert res.returncode == 2, res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1, res.stderr
    assert lines[0].startswith("error: guide: ") and message in lines[0], lines[0]
    assert not out.exists() and store_untouched()


def test_a_run_writes_its_outputs_and_its_mlflow_run(tmp_path, model_dir):
    out = tmp_path / "run"
    res = run_guide("planner=dmd", "start=B", f"model.path={model_dir}", f"out={out}",
                    "guidance.max_steps=6", "planner.solver.jit=false", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert sorted(p.name for p in out.iterdir()) == [".stackguide-output.json", "config.json",
                                                    "summary.json", "trajectory.npz",
                                                    "trajectory.png"]
    assert json.loads((out / ".stackguide-output.json").read_text()) == {
        "files": ["config.json", "summary.json", "trajectory.npz", "trajectory.png"],
        "stage": "guide"}
    # the run's resolved settings, as the report reads them
    settings = json.loads((out / "config.json").read_text())
    assert settings["guidance"] == {"max_steps": 6, "reach_radius": 0.5}
    assert settings["start"]["name"] == "B" and settings["model"]["path"] == str(model_dir)
    assert settings["leader"]["name"] == "paper" and "lead" not in settings["leader"]
    assert "out" not in settings
    with np.load(out / "trajectory.npz", allow_pickle=False) as npz:
        t = {k: npz[k] for k in npz.files}
    k = len(t["ul"])
    assert k == 6 and t["xl"].shape == t["xf"].shape == (7, 4) and t["uf"].shape == (6, 2)
    assert t["status"].dtype.kind == "U" and set(t["status"]) <= {"ok", "fail_shifted",
                                                                   "fail_stop"}
    np.testing.assert_allclose(t["xl"][0], [1.0, 2.5, np.cos(1.5), np.sin(1.5)])
    summary = json.loads((out / "summary.json").read_text())
    assert summary["reason"] == "max_steps" and summary["steps"] == 6
    assert summary["planning_ms_median"] == pytest.approx(1e3 * np.median(t["solve_time"]))
    runs = mlflow.search_runs(experiment_names=["guide"])
    assert len(runs) == 1 and runs.loc[0, "status"] == "FINISHED"
    assert runs.loc[0, "run_id"] == summary["mlflow_run_id"]
    assert runs.loc[0, "tags.planner"] == "dmd" and runs.loc[0, "tags.start"] == "B"
    client = mlflow.MlflowClient()
    steps = client.get_metric_history(summary["mlflow_run_id"], "planning_ms")
    assert [m.step for m in steps] == list(range(6))
    cost = client.get_metric_history(summary["mlflow_run_id"], "cumulative_control_cost")
    assert cost[-1].value == pytest.approx(summary["control_cost"])
    artifacts = [a.path for a in client.list_artifacts(summary["mlflow_run_id"])]
    assert "trajectory.png" in artifacts


@pytest.mark.slow
def test_the_model_based_stage_runs(tmp_path):
    out = tmp_path / "mb"
    res = run_guide("planner=model_based", "start=C", f"out={out}", "guidance.max_steps=4",
                    "planner.solver.jit=false", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["planner"] == "model_based" and summary["solver"] == "fatrop"
    assert summary["steps"] == 4 and summary["failed_solves"] == 0


@pytest.mark.slow
@pytest.mark.parametrize("planner", ["dmd", "model_based"])
def test_the_lead_problem_guides_home_and_is_recorded(tmp_path, model_dir, planner):
    """leader=lead through the stage: the run reaches from the paper's start C, its summary and
    MLflow run name the leader problem, and its knobs are logged as parameters."""
    res = run_guide(f"planner={planner}", "leader=lead", "start=C", f"model.path={model_dir}",
                    cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    out = tmp_path / "runs" / "guide" / planner / "lead" / "C"  # the default out names it
    summary = json.loads((out / "summary.json").read_text())
    assert summary["reason"] == "reached" and summary["leader"] == "lead"
    assert summary["solver"] == "lead" and summary["failed_solves"] == 0
    run = mlflow.search_runs(experiment_names=["guide"]).iloc[0]
    assert run["tags.leader"] == "lead" and run["tags.mlflow.runName"] == f"lead/{planner}/C"
    assert run["params.leader.lead.gaps"] == "[1.0, 1.5, 2.2, 3.0]"
    assert run["params.leader.problem"] == "lead"


@pytest.mark.slow
def test_a_group_through_the_stage(tmp_path):
    """start.followers of three with the no-model law: the group's shapes in trajectory.npz,
    each follower in the summary and in MLflow, the settings naming the followers' starts."""
    out = tmp_path / "three"
    group = "[[0.1,8.5,0.1],[1.5,9,0],[0.5,7,1]]"
    res = run_guide("planner=no_model", "leader=lead", "start.name=three",
                    f"start.followers={group}", "guidance.max_steps=10", f"out={out}",
                    cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    with np.load(out / "trajectory.npz") as z:
        assert z["xl"].shape == (11, 4) and z["ul"].shape == (10, 2)
        assert z["xf"].shape == (11, 3, 4) and z["uf"].shape == (10, 3, 2)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["reason"] == "max_steps" and len(summary["followers"]) == 3
    assert summary["final_distance"] == max(f["final_distance"] for f in summary["followers"])
    start = json.loads((out / "config.json").read_text())["start"]
    assert "follower" not in start and start["followers"] == json.loads(group)
    run = mlflow.search_runs(experiment_names=["guide"]).iloc[0]
    assert run["metrics.follower2_final_distance"] == summary["followers"][2]["final_distance"]
    assert (out / "trajectory.png").stat().st_size > 0
