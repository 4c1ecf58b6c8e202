"""Table 1 and the Koopman spectra, from the saved models' model.json alone.

Every model folder ``<models>/<label>/n<N>/s<seed>/model.json`` carries the metrics its
training run measured (see ``stackguide.pipeline.training``); these functions only read and
aggregate
them, so the tables can be rebuilt without retraining or MLflow. The label is the learner in
the study's layout (``models/koopman/n10000/s0``); any other folder name (e.g. one per
variant of a sweep) labels its own rows.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from stackguide import models
from stackguide.analysis.spread import seed_std
from stackguide.base.errors import require, require_name
from stackguide.base.io import check_output
from stackguide.base.paths import model_folder
from stackguide.data.config import check_seed

# The loss each learner optimises, as Table 1 names it
LOSS_NAMES = {"koopman": "state-space rollout loss", "koopman_paper": "lifted loss (paper)",
              "nn": "one-step squared error", "dmd": "lifted loss, nz = 4",
              "edmdc": "lifted loss, fixed features"}
COLUMNS = {  # column -> metric key in model.json
    "train_loss": "train_loss_final", "test_loss": "test_loss_final",
    "lifted_train": "lifted_train", "lifted_test": "lifted_test",
    "err_pos_10": "err_pos_10", "err_head_10": "err_head_10",
    "train_seconds": "train_seconds", "h_scale": "h_scale", "h_nonaffine": "h_nonaffine",
    "spectral_radius": "spectral_radius"}
ORDER = ["koopman", "koopman_paper", "edmdc", "dmd", "nn"]
MAX_MODEL_N = 10**9  # the largest data size N a model folder n<N> may name


@dataclass
class Table1Config:
    models: str = "models"
    out: str = "reports/tables"

    def validate(self) -> None:
        require(Path(self.models).is_dir(), "models", self.models, "a folder of saved models")
        check_output(str(Path(self.out) / "table1.csv"), "out")


def collect(models_dir: str | Path) -> list[dict]:
    """One record per saved model (``models.model_folders``; each model.json checked by
    ``models.header``): label (folder), learner, n, seed, its metrics and A's spectrum (if
    any). ModelFileError if a model.json names another N or seed than its folder."""
    out = []
    for label, n, seed, folder in models.model_folders(models_dir):
        head = models.header(folder)
        for key, value in (("n", n), ("seed", seed)):
            if head.meta.get(key, value) != value:
                raise models.ModelFileError(
                    f"{folder / models.base.META_FILE}: field meta.{key}="
                    f"{head.meta[key]!r}, but its folder says {value}")
        out.append({"label": label, "learner": head.learner, "n": n, "seed": seed,
                    **head.meta.get("metrics", {}), "spectrum": head.meta.get("spectrum")})
    return out


def table1(records: list[dict]) -> pd.DataFrame:
    """Per label (learner) and N: the number of seeds and mean / std over seeds
    (``analysis.spread``: NaN for one seed) of each column of ``COLUMNS`` (NaN where a learner
    has no such metric)."""
    df = pd.DataFrame(records)
    rows = []
    for (label, n), group in df.groupby(["label", "n"]):
        learner = group["learner"].iloc[0]
        row = {"learner": label, "n": n, "seeds": len(group),
               "loss": LOSS_NAMES.get(learner, "")}
        for col, key in COLUMNS.items():
            values = group[key].to_numpy(dtype=float) if key in group else np.full(len(group),
                                                                                   np.nan)
            row[f"{col}_mean"] = float(np.mean(values))
            row[f"{col}_std"] = float(seed_std(values))
        rows.append(row)
    table = pd.DataFrame(rows)
    table["rank"] = table["learner"].map({name: i for i, name in enumerate(ORDER)}).fillna(
        len(ORDER))
    return table.sort_values(["rank", "learner", "n"]).drop(columns="rank").reset_index(
        drop=True)


def markdown(table: pd.DataFrame) -> str:
    """Table 1 as markdown: mean (std over seeds, 2 significant digits)."""

    def cell(row: pd.Series, col: str, fmt: str) -> str:
        m, s = row[f"{col}_mean"], row[f"{col}_std"]
        if np.isnan(m):
            return "-"
        if np.isnan(s):
            return f"{m:{fmt}}"
        return f"{m:{fmt}} ({0.0 if s < 1e-12 * abs(m) else s:.2g})"  # same data: std 0

    head = ["learner", "N", "seeds", "loss optimised", "train loss", "test loss",
            "lifted loss train (paper's)", "lifted loss test", "10-step position error [m]",
            "10-step heading error [rad]", "train time [s]"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for _, r in table.iterrows():
        lines.append("| " + " | ".join([
            r["learner"], str(r["n"]), str(r["seeds"]), r["loss"],
            cell(r, "train_loss", ".4g"), cell(r, "test_loss", ".4g"),
            cell(r, "lifted_train", ".4g"), cell(r, "lifted_test", ".4g"),
            cell(r, "err_pos_10", ".3f"), cell(r, "err_head_10", ".3f"),
            cell(r, "train_seconds", ".1f")]) + " |")
    return "\n".join(lines) + "\n"


def spectra(records: list[dict]) -> pd.DataFrame:
    """Eigenvalues of A of every lifted model: learner (label), n, seed, index, real, imag,
    modulus."""
    rows = []
    for r in records:
        for i, (re, im) in enumerate(r.get("spectrum") or []):
            rows.append({"learner": r["label"], "n": r["n"], "seed": r["seed"], "index": i,
                         "real": re, "imag": im, "modulus": float(np.hypot(re, im))})
    return pd.DataFrame(rows, columns=["learner", "n", "seed", "index", "real", "imag",
                                       "modulus"])


@dataclass
class AblationConfig:
    models: str = "models"
    learners: list[str] = field(default_factory=lambda: ["koopman", "koopman_paper"])
    n: int = 10000
    seeds: list[int] = field(default_factory=lambda: [0, 1, 2])
    out: str = "metrics"

    def validate(self) -> None:
        """Ranges, and a saved model (model.json) of every learner at ``n`` for every seed."""
        require(Path(self.models).is_dir(), "models", self.models, "a folder of saved models")
        require(len(self.learners) >= 2, "learners", list(self.learners), "two or more learners")
        require(len(set(self.learners)) == len(self.learners), "learners", list(self.learners),
                "distinct learners")
        for learner in self.learners:
            require_name(learner, "learners")
        require(1 <= self.n <= MAX_MODEL_N, "n", self.n,
                f"a data size in 1..{MAX_MODEL_N} (the N of the models' folders n<N>)")
        require(bool(self.seeds), "seeds", list(self.seeds), "at least one seed")
        for seed in self.seeds:
            check_seed("seeds", seed)
        require(len(set(self.seeds)) == len(self.seeds), "seeds", list(self.seeds),
                "distinct seeds")
        for learner in self.learners:
            missing = [s for s in self.seeds
                       if not (model_folder(self.models, learner, self.n, s) / "model.json"
                               ).is_file()]
            require(not missing, "seeds", list(self.seeds),
                    f"seeds with a saved {learner} model at n={self.n} in {self.models} (none "
                    f"for {missing}: train them first)")
        check_output(str(Path(self.out) / "ablation.json"), "out")


ABLATION_METRICS = ("err_pos_1", "err_pos_10", "err_pos_30", "err_head_10", "lifted_test",
                    "train_seconds", "spectral_radius", "h_scale")


def ablation(records: list[dict], learners: list[str], n: int, seeds: list[int]) -> pd.DataFrame:
    """Per learner: its models at size n with the given seeds, mean and std over seeds
    (``analysis.spread``: NaN for one seed) of each of ``ABLATION_METRICS`` (held-out errors,
    the lifted loss, train time, spectral radius, the collapse measure). Raises ValueError
    naming what is missing."""
    df = pd.DataFrame(records)
    rows = []
    for learner in learners:
        g = df[(df.label == learner) & (df.n == n) & (df.seed.isin(seeds))] if len(df) else df
        missing = sorted(set(seeds) - set(g.seed)) if len(g) else sorted(seeds)
        if missing:
            raise ValueError(f"no {learner} models at n{n} for seeds {missing}")
        row = {"learner": learner, "n": n, "seeds": len(g)}
        for key in ABLATION_METRICS:
            v = g[key].to_numpy(dtype=float) if key in g else np.full(len(g), np.nan)
            row[f"{key}_mean"] = float(np.mean(v))
            row[f"{key}_std"] = float(seed_std(v))
        rows.append(row)
    return pd.DataFrame(rows)
