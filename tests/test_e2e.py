"""The whole pipeline, end to end: the quick profile in a temporary git clone.

`dvc repro quick/dvc.yaml` runs every stage (generate, train, evaluate, ablation, guide, the
three studies, calibrate, the report, and the cluttered world's data, models, bounds and lead
studies) at toy scale; the report's numbers are then recomputed from the stage outputs they came
from (the per-run files, not the report's own tables), and a second `dvc repro` must be a
no-op.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import forkserver
import mlflow
import numpy as np
import pandas as pd
import pytest
import yaml

from stackguide.base.io import md5
from stackguide.control.guidance import REASONS
from stackguide.pipeline.tracking import GIT_COMMIT_TAG

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
# the quick pipeline in its module fixture takes ~9 min on two loaded cores: the suite's 900 s
# per test would count it against the first test
pytestmark = pytest.mark.timeout(2400)


@pytest.fixture(scope="module")
def sh():
    """Runs a shell command in a folder, asserts it succeeded, returns its output. Its
    ``python`` is tests/forkserver.py's shim: each stage process that `dvc repro` starts is
    forked from one warm interpreter, which saves the 3-5 s of imports of each of the ~40
    stage processes (they are still processes of their own, with their own exit status and
    output; the studies' workers start as real processes). casadi's jit cache is this run's,
    cold as on a fresh machine (not ~/.cache)."""
    with forkserver.python_on_path(dict(os.environ)) as shimmed:
        def run(cmd: str, cwd: Path, timeout: float = 1800) -> str:
            env = shimmed({**os.environ, "PATH": f"{BIN}:{os.environ['PATH']}",  # the test's
                           "PYTHONPATH": str(cwd / "src"),
                           "STACKGUIDE_JIT_CACHE": str(cwd.parent / "jit-cache")})
            res = subprocess.run(cmd, cwd=cwd, shell=True, capture_output=True, text=True,
                                 env=env, timeout=timeout)
            assert res.returncode == 0, f"{cmd}\n{res.stdout[-4000:]}\n{res.stderr[-4000:]}"
            return res.stdout + res.stderr
        yield run


def sweep_size(value: object) -> int:
    """How many values a Hydra sweep string of params.yaml holds ('0,1,2' -> 3, '0' -> 1)."""
    return len(str(value).split(","))


@pytest.fixture(scope="module")
def quick(tmp_path_factory, sh):
    """A clone of this checkout (its committed state plus the working tree's edits) after
    `dvc repro quick/dvc.yaml`; returns (clone root, output of a second repro)."""
    clone = tmp_path_factory.mktemp("e2e") / "repo"
    sh(f"git clone -q {ROOT} {clone}", clone.parent)
    diff = subprocess.run(["git", "diff", "HEAD"], cwd=ROOT, capture_output=True).stdout
    if diff:  # test the code as it is on disk, not only as last committed; committed in the
        # clone, so that what the pipeline changes is all `git diff` shows there
        subprocess.run(["git", "apply", "--index", "-"], cwd=clone, input=diff, check=True)
        subprocess.run(["git", "-c", "user.name=e2e", "-c", "user.email=e2e@localhost", "commit",
                        "-qm", "the working tree"], cwd=clone, check=True)
    sh("dvc repro quick/dvc.yaml", clone)
    return clone, sh("dvc repro quick/dvc.yaml", clone)


@pytest.mark.slow
def test_a_second_repro_runs_nothing(quick, sh):
    clone, rerun = quick
    assert "Running stage" not in rerun, rerun
    assert "up to date" in sh("dvc status quick/dvc.yaml", clone)
    tracked = set(subprocess.run(["git", "ls-files"], cwd=clone, capture_output=True, text=True,
                                 check=True).stdout.split())
    outside = [f for top in ("data", "models", "metrics", "runs", "reports")
               for f in (clone / top).rglob("*")
               if f.is_file() and str(f.relative_to(clone)) not in tracked]
    assert not outside, f"the quick profile wrote outside quick/: {outside[:5]}"
    changed = subprocess.run(["git", "diff", "--name-only"], cwd=clone, capture_output=True,
                             text=True, check=True).stdout.split()
    assert all(f.startswith("quick/") for f in changed), changed


def recount_continuous_safety(folder: Path, results: pd.DataFrame) -> None:
    """The least separation and the follower's least swept body clearance of every run,
    recounted by brute force from trajectories.npz: 201 points of each step, both robots moving
    linearly in time; the closed forms of results.csv lie at or below them, by at most the
    sampling's resolution (a step is at most 0.4 m, 0.8 m between the two robots)."""
    from stackguide.base import frozen
    from stackguide.sim.world import World

    world = frozen.compose(World, json.loads((folder / "config.json").read_text())["world"])
    traj = np.load(folder / "trajectories.npz")
    t = np.linspace(0.0, 1.0, 201)[:, None, None]
    for i, row in results.iterrows():
        if row.failure == "error":
            continue
        xl, xf = traj["xl"][i, :int(row.steps) + 1, :2], traj["xf"][i, :int(row.steps) + 1, :2]
        keep = np.isfinite(xf).all(axis=1)
        both = keep[1:] & keep[:-1]
        pl = xl[:-1][both] + t * (xl[1:][both] - xl[:-1][both])  # (201, K', 2)
        pf = xf[:-1][both] + t * (xf[1:][both] - xf[:-1][both])
        apart = min(np.hypot(*(pl - pf).T).min(initial=np.inf), np.hypot(*(xl[0] - xf[0])))
        written = 1e-5 * abs(apart) + 1e-9  # results.csv holds 6 significant digits
        assert row.min_separation <= apart + written, (folder.name, i)
        assert row.min_separation >= apart - 0.006 - written, (folder.name, i)
        if len(world.obstacles) and both.any():
            body = (world.clearance(pf) + world.margin).min()
            written = 1e-5 * abs(body) + 1e-9
            assert row.min_swept_clearance_follower <= body + written, (folder.name, i)
            assert row.min_swept_clearance_follower >= body - 0.006 - written


@pytest.mark.slow
def test_the_report_numbers_are_the_stage_outputs(quick):
    clone, _ = quick
    q = clone / "quick"
    numbers = json.loads((q / "reports" / "numbers.json").read_text())
    assert numbers["profile"] == "quick"
    report = (q / "reports" / "study.md").read_text()

    # Fig. 4: each outcome is the reason in that run's own summary; planning times are the
    # timing stage's: the medians of its per-step plan() times, one row per step of every
    # closed loop it ran, interleaved (every pair once per start, the starts in order)
    planners = ["koopman", "nn", "dmd", "edmdc", "model_based"]
    bench = pd.read_csv(q / "metrics" / "bench_steps.csv")
    loops = bench.groupby("order").first()
    pairs = len(loops) // loops.start.nunique()
    assert list(loops.start) == [s for s in loops.start.unique() for _ in range(pairs)]
    assert (bench.groupby("order").step.max() + 1 == bench.groupby("order").size()).all()
    for leader, suffix in (("paper", ""), ("geodesic", "_geodesic"), ("lead", "_lead")):
        for p in planners:
            for s in "ABC":
                run = q / "runs" / "guide" / p / leader / s
                summary = json.loads((run / "summary.json").read_text())
                assert numbers["guide" + suffix][p][s] == summary["reason"]
            times = bench[(bench.problem == leader) & (bench.planner == p)].plan_ms
            assert numbers["planning_ms_median" + suffix][p] == pytest.approx(
                np.median(times), rel=1e-12)

    # Fig. 3: the headline prediction errors are the evaluate stage's, recomputed from its
    # per-model rows (mean over seeds at the largest N)
    models = pd.read_csv(q / "metrics" / "prediction_models.csv")
    for learner, errs in numbers["prediction"].items():
        rows = models[(models.learner == learner) & (models.n == models.n.max())]
        assert len(rows) == 2  # the quick profile's two seeds
        assert errs["pos_10"] == pytest.approx(rows.pos_10.mean(), rel=1e-5)

    # Table 1: the train times and 10-step errors are the models' own metadata
    for key, row in numbers["table1"].items():
        learner, n = key.split("/n")
        meta = [json.loads(f.read_text())["meta"]["metrics"]
                for f in (q / "models" / learner / f"n{n}").glob("s*/model.json")]
        assert row["train_seconds"] == pytest.approx(np.mean([m["train_seconds"] for m in meta]),
                                                     rel=1e-5), key
        assert row["err_pos_10"] == pytest.approx(np.mean([m["err_pos_10"] for m in meta]),
                                                  rel=1e-5), key

    # the studies: success counts recounted from one row per closed-loop run
    for study in ("random_starts", "random_starts_geodesic", "no_guidance", "robustness",
                  "random_starts_lead", "random_starts_lead_paper_like", "robustness_lead"):
        results = pd.read_csv(q / "runs" / study / "results.csv")
        assert len(results) and set(results.reason) <= {*REASONS, "error"}
        recount_continuous_safety(q / "runs" / study, results)
        # the settings the report prints are the ones the study ran with
        settings = json.loads((q / "runs" / study / "config.json").read_text())
        assert settings["name"] == study and settings["starts"]["count"] == len(
            set(results.start))
        for key, rate in numbers[study].items():
            condition, planner, seed = key.split("/")
            rows = results[(results.condition == condition)
                           & (results.model_seed == int(seed[1:]))]
            if planner != "none":
                rows = rows[rows.planner == planner]
            assert rate["runs"] == len(rows), key
            assert rate["successes"] == int((rows.reason == "reached").sum()), key
            assert rate["successes"] == int(rows.success.sum()), key
    # every planner from each start, the learned ones also with the other model seeds on the
    # first spread_starts (the lead study also runs the no-model baseline); the geodesic
    # study: Koopman and the baseline
    sizes = yaml.safe_load((q / "params.yaml").read_text())["study"]
    spread = sizes["spread_starts"] * sweep_size(sizes["spread_seeds"])
    learned = [p for p in planners if p != "model_based"]
    for study, ran in (("random_starts", planners), ("random_starts_lead",
                                                     [*planners, "no_model"])):
        results = pd.read_csv(q / "runs" / study / "results.csv")
        assert sorted(set(results.planner)) == sorted(ran), study
        assert len(results) == sizes["starts"] * len(ran) + spread * len(learned), study
    assert len(pd.read_csv(q / "runs" / "random_starts_geodesic" / "results.csv")) == (
        sizes["starts"] * 2)
    assert f"at most {settings['guidance']['max_steps']} steps" in report

    # the cluttered world's lead studies: in its world, with its models, every planner from
    # each start (the hard set with the model-seed spread), each summary row its runs' count
    cluttered = yaml.safe_load((q / "params.yaml").read_text())["cluttered"]
    for study, spread in (("random_starts_lead", sizes["spread_starts"]
                           * sweep_size(cluttered["spread_seeds"])),
                          ("random_starts_lead_paper_like", 0)):
        folder = q / "runs" / "cluttered" / study
        results = pd.read_csv(folder / "results.csv")
        assert set(results.reason) <= {*REASONS, "error"}
        recount_continuous_safety(folder, results)
        settings = json.loads((folder / "config.json").read_text())
        assert settings["name"] == f"{study}_cluttered"
        assert len(settings["world"]["obstacles"]) == len(yaml.safe_load(
            (clone / "conf" / "world" / "cluttered.yaml").read_text())["obstacles"])
        assert settings["models"]["dir"] == "quick/models_cluttered"
        assert len(results) == sizes["starts"] * (len(planners) + 1) + spread * len(learned)
        summary = pd.read_csv(folder / "summary.csv")
        for _, row in summary.iterrows():
            rows = results[(results.planner == row.planner)
                           & (results.model_seed == row.model_seed)]
            assert row.runs == len(rows) and row.successes == int(rows.success.sum())

    # several followers: each group size its own sets, every planner from each; each run's
    # step limit, home count and outcome recounted from its trajectory, each cell and the
    # headline file from the runs
    folder = q / "runs" / "multi_follower"
    results = pd.read_csv(folder / "results.csv", keep_default_na=False, na_values=[""])
    settings = json.loads((folder / "config.json").read_text())
    group_sizes = {c["name"]: c["followers"] for c in settings["conditions"]}
    count = yaml.safe_load((q / "params.yaml").read_text())["multi_follower"]["starts"]
    assert len(results) == count * len(group_sizes) * len(settings["planners"])
    assert set(results.reason) <= {*REASONS, "error"}
    traj = np.load(folder / "trajectories.npz")
    guidance = settings["guidance"]
    from stackguide.base import frozen
    from stackguide.sim.world import World
    world = frozen.compose(World, settings["world"])
    for i, row in results.iterrows():
        k = group_sizes[row.condition]
        assert row.followers == k == traj["followers"][i]
        xf = traj["xf"][i, :int(row.steps) + 1, :k]
        home = world.distance_to_target(xf[-1, :, :2]) <= guidance["reach_radius"]
        assert row.home == int(home.sum())
        assert (row.reason == "reached") == bool(home.all()), (i, row.reason)
        if row.reason == "max_steps":
            assert row.steps == guidance["max_steps"] + guidance["steps_per_follower"] * (k - 1)
    headline_k3 = json.loads((q / "metrics" / "headline" /
                              "multi_follower_k3_success.json").read_text())
    for condition, cells in numbers["multi_follower"].items():
        for planner, cell in cells.items():
            rows = results[(results.condition == condition) & (results.planner == planner)]
            wins = int((rows.reason == "reached").sum())
            assert (cell["runs"], cell["successes"]) == (len(rows), wins)
            if condition == "k3":
                assert headline_k3[planner] == pytest.approx(wins / len(rows), rel=1e-12)
    assert "## Several followers: one leader guides a group home" in report

    # the MPPI peer: one study per start set and K of params.yaml, on the lead study's pairs,
    # under leader=mppi with that K; each cell's count and time recounted from its runs, the
    # verdict from the recount against the lead study's own runs
    ks = sorted(int(k) for k in str(yaml.safe_load((q / "params.yaml").read_text())
                                       ["peer"]["samples"]).split(","))
    for kind, lead_study in (("hard", "random_starts_lead"),
                             ("paper_like", "random_starts_lead_paper_like")):
        lead_runs = pd.read_csv(q / "runs" / lead_study / "results.csv")
        lead_runs = lead_runs[lead_runs.model_seed.isin([0, -1])]
        lead_settings = json.loads((q / "runs" / lead_study / "config.json").read_text())
        assert sorted(int(p.name[1:]) for p in (q / "runs" / "peer_mppi" / kind).iterdir()) == ks
        for k in ks:
            folder = q / "runs" / "peer_mppi" / kind / f"k{k}"
            settings = json.loads((folder / "config.json").read_text())
            assert settings["leader"]["problem"] == "mppi"
            assert settings["leader"]["mppi"]["samples"] == k
            assert settings["starts"] == lead_settings["starts"]
            results = pd.read_csv(folder / "results.csv")
            assert set(results.reason) <= {*REASONS, "error"}
            recount_continuous_safety(folder, results)
            for planner in ("koopman", "model_based"):
                rows = results[results.planner == planner]
                lead = lead_runs[lead_runs.planner == planner]
                cell = numbers["peer_mppi"][kind][planner][f"k{k}"]
                assert (cell["runs"], cell["successes"]) == (len(rows), int(rows.success.sum()))
                ms = float(np.median(rows.planning_ms_median))
                assert cell["ms"] == pytest.approx(ms, rel=1e-12)
                met = (int(lead.success.sum()) >= cell["successes"]
                       and 5 * float(np.median(lead.planning_ms_median)) <= ms)
                assert cell["target_met"] == met
    assert "## Our lead planner beside a peer: MPPI" in report

    # every claim's row in the report prints the verdict numbers.json records
    rows = report.splitlines()
    for claim, verdict in numbers["claims"].items():
        (row,) = [r for r in rows if r.startswith(f"| {claim} |")]
        assert row.endswith(f"| **{verdict}** |"), row
    for fig in ("fig3a_prediction_10.png", "fig3b_single.png", "fig4_guidance.png",
                "fig5_planning.png"):
        assert (q / "reports" / "figures" / fig).stat().st_size > 10_000


@pytest.mark.slow
def test_every_stage_run_is_tracked_with_its_data_commit_and_outputs(quick):
    """The profile's MLflow store (the clone's ./mlflow.db, the default): one FINISHED run per
    stage and per sweep job (a train cell's sweep also one parent), none left RUNNING; the
    train runs carry the data file as their dataset input and the commit, table1 and ablation
    log what their files hold, every experiment is of MLflow's model-training kind."""
    clone, _ = quick
    q = clone / "quick"
    params = yaml.safe_load((q / "params.yaml").read_text())
    client = mlflow.MlflowClient(f"sqlite:///{clone / 'mlflow.db'}")
    runs = {e.name: client.search_runs([e.experiment_id], max_results=10_000)
            for e in client.search_experiments() if e.name != "Default"}
    assert {r.info.status for every in runs.values() for r in every} == {"FINISHED"}
    seeds = sweep_size(params["train"]["seeds"])
    ablation_seeds = sweep_size(params["train"]["ablation_seeds"])
    guide = params["guide"]
    guide_runs = ((len(guide["learned"]) + 1) * sweep_size(guide["leaders"])
                  * sweep_size(guide["starts"]))
    cluttered_seeds = sweep_size(params["cluttered"]["seeds"])  # its 4 train cells' sweeps
    peer_runs = 2 * sweep_size(params["peer"]["samples"])  # two start sets, a sweep over K
    assert {name: len(every) for name, every in runs.items()} == {
        "generate": 2, "train": 5 + 4 * seeds + ablation_seeds + 4 + 4 * cluttered_seeds,
        "table1": 1, "guide": guide_runs, "evaluate": 1, "ablation": 1,
        "study": 7 + 2 + 1 + peer_runs,
        "report": 1, "headline": 1, "calibrate": len(guide["learned"]) + 4, "bench": 1}
    for name in runs:
        kind = client.get_experiment_by_name(name).tags["mlflow.experimentKind"]
        assert kind == "custom_model_development", name

    commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=clone, capture_output=True,
                            text=True, check=True).stdout.strip()
    data = q / "data" / "interactions.npz"
    length = params["data"]["length"]
    files = {md5(data): (params["data"]["n"], 4 * seeds + ablation_seeds),  # paper, cluttered
             md5(q / "data" / "cluttered" / "interactions.npz"): (
                 params["cluttered"]["n"], 4 * cluttered_seeds)}
    jobs = [r for r in runs["train"] if "mlflow.parentRunId" in r.data.tags]
    assert len(jobs) == sum(count for _, count in files.values())
    trained_on = []
    for run in jobs:
        (given,) = run.inputs.dataset_inputs
        assert given.dataset.name == "interactions.npz" and given.dataset.digest in files
        trained_on.append(given.dataset.digest)
        n = files[given.dataset.digest][0]
        tags = {t.key: t.value for t in given.tags}
        assert (tags["N"], tags["S"], tags["mlflow.data.context"]) == (
            str(n), str(length), "training")
        assert json.loads(given.dataset.profile)["features_shape"]["xf"] == [n, length + 1, 4]
        assert run.data.tags[GIT_COMMIT_TAG] == commit
    assert {d: trained_on.count(d) for d in files} == {d: c for d, (_, c) in files.items()}

    (table1,) = runs["table1"]
    assert table1.data.metrics["models"] == len(list((q / "models").glob("*/n*/s*/model.json")))
    assert table1.data.tags[GIT_COMMIT_TAG] == commit
    assert sorted(a.path for a in client.list_artifacts(table1.info.run_id)) == [
        "spectrum.csv", "table1.csv", "table1.md"]
    (ablation,) = runs["ablation"]
    saved = json.loads((q / "models" / "koopman" / f"n{params['train']['ablation_n']}" / "s0"
                        / "model.json").read_text())["meta"]["metrics"]
    assert ablation.data.metrics["koopman.err_pos_10"] == pytest.approx(saved["err_pos_10"])


@pytest.mark.slow
def test_a_forced_rerun_replaces_a_study_folder_holding_dvcs_gitignore(quick, sh):
    """`dvc repro` deletes a stage's outputs before running it and leaves their folder's
    .gitignore, DVC's list of its cached outputs (written in the full profile, whose runs/
    git does not ignore as a whole, as `/trajectories.npz`): the rerun of a study must replace
    its folder and keep that file. Last in this module: it adds an MLflow run."""
    clone, _ = quick
    folder = clone / "quick" / "runs" / "no_guidance"
    gitignore = b"/trajectories.npz\n"
    (folder / ".gitignore").write_bytes(gitignore)
    sh("dvc repro --force --single-item quick/dvc.yaml:no_guidance", clone)
    assert (folder / ".gitignore").read_bytes() == gitignore
    assert "up to date" in sh("dvc status quick/dvc.yaml:no_guidance", clone)
