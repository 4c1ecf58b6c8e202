"""Open-loop prediction errors of trained models on the fixed held-out test set.

Every model predicts each test trajectory open loop from its first follower state with the
leader's true states and controls (``FollowerModel.rollout``); the error at step k compares
the k-th prediction with the true x^F_k (position in workspace units, heading in radians, and
the norm of the whole 4-D state difference, the paper's "norm of the state difference").

Summaries over the seeds of one (learner, N) cell use the t distribution for 95% intervals of
the mean, since a cell has few seeds (10 in the study).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
from scipy import stats

from stackguide import models
from stackguide.analysis.spread import seed_std
from stackguide.base.errors import require
from stackguide.base.io import check_output
from stackguide.data.config import DataFileConfig
from stackguide.data.trajectories import Interactions
from stackguide.models.errors import step_errors


@dataclass
class EvaluateConfig:
    """Stage `evaluate` (see stages/evaluate.py)."""

    data: DataFileConfig = field(default_factory=DataFileConfig)
    models: str = "models"
    learners: list[str] = field(default_factory=lambda: ["koopman", "nn", "dmd", "edmdc"])
    horizon: int = 30  # steps of the open-loop predictions over the whole test set
    paper_trajectories: int = 20  # the paper's Fig. 3a: 10-step predictions of 20 trajectories
    paper_horizon: int = 10
    single_trajectory: int = 0  # the paper's Fig. 3b: step-wise errors of one test trajectory
    # score models on data other than the file they were fit on (its md5 differs from their
    # data_md5); recorded per model as the column own_data and in the MLflow run
    allow_other_data: bool = False
    out: str = "metrics"

    def validate(self) -> None:
        require(self.horizon >= 1, "horizon", self.horizon, "at least 1 step")
        require(1 <= self.paper_horizon <= self.horizon, "paper_horizon", self.paper_horizon,
                f"1..horizon={self.horizon}")
        require(self.paper_trajectories >= 1, "paper_trajectories", self.paper_trajectories,
                "at least 1")
        require(self.single_trajectory >= 0, "single_trajectory", self.single_trajectory, ">= 0")
        unknown = sorted(set(self.learners) - set(models.REGISTRY))
        require(not unknown and bool(self.learners), "learners", list(self.learners),
                f"a non-empty list of {sorted(models.REGISTRY)}")
        check_output(str(Path(self.out) / "prediction.json"), "out")


@dataclass(frozen=True)
class StepErrors:
    """Errors of one model on trajectories: each (T, K) for steps k = 1..K."""

    position: np.ndarray
    heading: np.ndarray
    state: np.ndarray


def open_loop_errors(model: models.FollowerModel, test: Interactions, horizon: int) -> StepErrors:
    """Errors of the open-loop predictions x^F_1..x^F_K from x^F_0 of every test trajectory."""
    pred = model.rollout(test.xf[:, 0], test.xl[:, :horizon], test.ul[:, :horizon])
    truth = test.xf[:, 1:horizon + 1]
    pos, head = step_errors(pred, truth)
    return StepErrors(pos, head, np.linalg.norm(pred - truth, axis=-1))


def mean_interval(values: np.ndarray, axis: int = 0) -> tuple[np.ndarray, np.ndarray,
                                                               np.ndarray, np.ndarray]:
    """Mean, sample std and the 95% t-interval of the mean over ``axis``: (mean, std, lo, hi).
    With one value std, lo and hi are NaN (``analysis.spread``)."""
    values = np.asarray(values, dtype=float)
    n = values.shape[axis]
    mean, std = values.mean(axis), seed_std(values, axis)
    if n < 2:
        return mean, std, std.copy(), std.copy()
    half = stats.t.ppf(0.975, n - 1) * std / np.sqrt(n)
    return mean, std, mean - half, mean + half


def model_folders(root: str | Path, learner: str) -> list[tuple[int, int, Path]]:
    """(N, seed, folder) of every saved model of ``learner`` under root/<learner>/n<N>/s<seed>,
    sorted by N then seed (stray folders skipped with a warning, ``models.model_folders``)."""
    return [(n, seed, folder) for _, n, seed, folder in models.model_folders(root, learner)]


def summarize(per_model: pd.DataFrame, horizon: int) -> pd.DataFrame:
    """Per (learner, n, k): mean / std / 95% interval over seeds of the test-set mean errors.

    per_model has one row per (learner, n, seed) with columns pos_<k>, head_<k> (k = 1..K).
    """
    rows = []
    for (learner, n), g in per_model.groupby(["learner", "n"], sort=False):
        for k in range(1, horizon + 1):
            row = {"learner": learner, "n": int(n), "k": k, "seeds": len(g)}
            for q in ("pos", "head"):
                mean, std, lo, hi = mean_interval(g[f"{q}_{k}"].to_numpy())
                row.update({f"{q}_mean": float(mean), f"{q}_std": float(std),
                            f"{q}_lo": float(lo), f"{q}_hi": float(hi)})
            rows.append(row)
    return pd.DataFrame(rows)


def check_own_data(cfg: EvaluateConfig, data_md5: str) -> None:
    """ModelFileError naming the first model of cfg.learners fit on another data file than the
    one of md5 ``data_md5`` (its model.json's data_md5), unless ``cfg.allow_other_data``."""
    if cfg.allow_other_data:
        return
    for learner in cfg.learners:
        for _, _, folder in model_folders(cfg.models, learner):
            fit_on = models.header(folder).data_md5
            if fit_on != data_md5:
                raise models.ModelFileError(
                    f"{folder / models.base.META_FILE}: fit on the data file of md5 {fit_on}, "
                    f"but data.path={cfg.data.path} has md5 {data_md5}; evaluate it on its "
                    "own data, or set allow_other_data=true (recorded in the outputs)")


def evaluate(cfg: EvaluateConfig, data: Interactions, test: Interactions, data_md5: str) -> dict:
    """Errors of every saved model of cfg.learners on the data file of md5 ``data_md5``.
    Returns {"per_model": DataFrame (one row per model: learner, n, seed, own_data (fit on this
    file), pos_k / head_k test-set means, paper_* and single-trajectory errors), "single":
    DataFrame (learner, n, seed, k, position, heading, state)}."""
    rows, single = [], []
    if cfg.single_trajectory >= test.n:
        raise ValueError(f"single_trajectory={cfg.single_trajectory}: the test set has "
                         f"{test.n} trajectories")
    paper = test.subset(np.arange(min(cfg.paper_trajectories, test.n)))
    for learner in cfg.learners:
        for n, seed, folder in model_folders(cfg.models, learner):
            model = models.load(folder)
            if model.learner != learner:
                raise models.ModelFileError(
                    f"{folder / models.base.META_FILE}: a model of learner {model.learner} in "
                    f"the folder of learner {learner}")
            err = open_loop_errors(model, test, cfg.horizon)
            row = {"learner": learner, "n": n, "seed": seed, "folder": str(folder),
                   "own_data": model.header.data_md5 == data_md5}
            row.update({f"pos_{k + 1}": float(v) for k, v in enumerate(err.position.mean(0))})
            row.update({f"head_{k + 1}": float(v) for k, v in enumerate(err.heading.mean(0))})
            p = open_loop_errors(model, paper, cfg.paper_horizon)
            row.update(paper_state=float(p.state[:, -1].mean()),
                       paper_pos=float(p.position[:, -1].mean()),
                       paper_head=float(p.heading[:, -1].mean()))
            rows.append(row)
            one = cfg.single_trajectory
            for k in range(cfg.paper_horizon):
                single.append({"learner": learner, "n": n, "seed": seed, "k": k + 1,
                               "position": float(err.position[one, k]),
                               "heading": float(err.heading[one, k]),
                               "state": float(err.state[one, k])})
    return {"per_model": pd.DataFrame(rows), "single": pd.DataFrame(single)}


def metrics_summary(per_model: pd.DataFrame, steps: pd.DataFrame,
                    ks: tuple[int, ...] = (1, 10, 30)) -> dict:
    """Nested {learner: {n<N>: {...}}} of headline numbers for `dvc metrics show`."""
    out: dict = {}
    for (learner, n), g in per_model.groupby(["learner", "n"], sort=False):
        cell = out.setdefault(learner, {}).setdefault(f"n{n}", {"seeds": len(g)})
        for k in ks:
            s = steps[(steps.learner == learner) & (steps.n == n) & (steps.k == k)]
            if len(s):
                cell[f"pos_{k}_mean"] = float(s.pos_mean.iloc[0])
                cell[f"pos_{k}_std"] = float(s.pos_std.iloc[0])
                cell[f"head_{k}_mean"] = float(s.head_mean.iloc[0])
        mean, std, _, _ = mean_interval(g.paper_state.to_numpy())
        cell.update(paper_state_10_mean=float(mean), paper_state_10_std=float(std))
    return out
