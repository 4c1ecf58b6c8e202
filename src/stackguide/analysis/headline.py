"""The study's headline numbers, a few per file, for ``dvc metrics show``.

DVC prints one row per metrics file and one column per key, so every file here uses the same
short keys (learner or planner names) and its file name says what the number is:

- ``prediction_pos_err_10.json``: per learner, the 10-step open-loop position error [m], mean
  over model seeds at the largest data size (from the evaluate stage's ``prediction.json``);
- ``ablation_pos_err_10.json``: the same for the fast Koopman preset and the authors' protocol
  (from ``ablation.json``);
- ``<study>_success.json``: per planner (``none``: no guidance), the fraction of the study's
  closed-loop runs that reached the destination, pooled over its conditions and model seeds
  (from ``runs/<study>/summary.csv``); ``<study>_<condition>_success.json``: the same over
  one condition of a study of groups (``multi_follower_k3_success.json``: three followers);
- ``claims.json``: how many of the report's claims are reproduced, partly reproduced and not
  reproduced (from ``numbers.json``).

The detail stays in the CSVs and JSON files these are read from.
"""

from __future__ import annotations

import io
import math
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from stackguide.base.errors import StageError, require
from stackguide.base.io import check_output, parse_json, read_input

MAX_INPUT_BYTES = 64 << 20  # the full study's numbers.json is about 40 kB
VERDICTS = {"reproduced": "reproduced", "partly reproduced": "partly",
            "not reproduced": "not_reproduced", "undecided": "undecided"}


@dataclass
class HeadlineConfig:
    metrics: str = "metrics"          # prediction.json and ablation.json
    runs: str = "runs"                # runs/<study>/summary.csv
    studies: list[str] = field(default_factory=lambda: [
        "random_starts", "random_starts_geodesic", "random_starts_lead",
        "random_starts_lead_paper_like", "no_guidance", "robustness", "robustness_lead"])
    # study of groups -> the condition (group size) whose success is a headline file
    group_studies: dict[str, str] = field(default_factory=lambda: {"multi_follower": "k3"})
    numbers: str = "reports/numbers.json"
    out: str = "metrics/headline"

    def validate(self) -> None:
        require(Path(self.metrics).is_dir(), "metrics", self.metrics, "a folder of metrics")
        require(Path(self.runs).is_dir(), "runs", self.runs, "a folder of study outputs")
        for key, names in (("studies", list(self.studies)),
                           ("group_studies", list(self.group_studies))):
            require(len(set(names)) == len(names) and all(
                s and Path(s).name == s and s not in (".", "..") for s in names),
                key, names, "distinct study folder names")
        for study, condition in self.group_studies.items():
            require(bool(condition) and Path(condition).name == condition,
                    f"group_studies.{study}", condition, "a condition name, e.g. k3")
        check_output(str(Path(self.out) / "claims.json"), "out")


def _json(path: Path) -> dict:
    data = parse_json(read_input(path, MAX_INPUT_BYTES, StageError, "metrics file"), StageError,
                      f"{path}: ")
    if not isinstance(data, dict):
        raise StageError(f"{path}: expected a JSON object, got {type(data).__name__}")
    return data


def _finite_field(path: Path, node: object, where: str, key: str) -> float:
    """``node[key]`` as a finite float; StageError naming the file and the field
    ``<where>.<key>`` when ``node`` is not a mapping holding it, or the value is no finite
    number."""
    field_name = f"{path}: field {where}.{key}"
    if not isinstance(node, dict) or key not in node:
        raise StageError(f"{field_name} is missing")
    value = node[key]
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise StageError(f"{field_name}: expected a finite number, got {value!r}")
    return float(value)


def prediction_errors(path: Path) -> dict[str, float]:
    """learner -> pos_10_mean at the largest size ``n<N>`` of the evaluate stage's
    prediction.json ({learner: {"n<N>": {"pos_10_mean": ...}}})."""
    out = {}
    for learner, sizes in _json(path).items():
        if not isinstance(sizes, dict) or not sizes:
            raise StageError(f"{path}: field {learner}: expected a mapping of sizes n<N>")
        try:
            largest = max(sizes, key=lambda key: int(key.removeprefix("n")))
        except ValueError:
            raise StageError(f"{path}: field {learner}: sizes must be named n<N>, got "
                             f"{sorted(sizes)}") from None
        out[learner] = _finite_field(path, sizes[largest], f"{learner}.{largest}",
                                     "pos_10_mean")
    return out


def ablation_errors(path: Path) -> dict[str, float]:
    """learner -> err_pos_10_mean of the ablation stage's ablation.json."""
    out = {}
    for learner, row in _json(path).items():
        out[learner] = _finite_field(path, row, learner, "err_pos_10_mean")
    return out


def success_rates(path: Path) -> dict[str, float]:
    """planner -> successes / runs over every row (condition, model seed) of a study's
    summary.csv. Every cell read must hold a value: an empty, non-numeric or fractional count
    is a StageError naming the file, the row (1 = the first under the header) and the column,
    never a count of 0."""
    return _rates(_counts(path, ["planner"]), "planner")


def condition_success_rates(path: Path, condition: str) -> dict[str, float]:
    """planner -> successes / runs (over its model seeds) of one ``condition`` of a study's
    summary.csv, read as ``success_rates`` reads it (a study of groups: one condition per
    group size); StageError naming the file when it has no such condition."""
    table = _counts(path, ["condition", "planner"])
    rows = table[table.condition == condition]
    if rows.empty:
        raise StageError(f"{path}: no rows of condition {condition!r} (it has "
                         f"{', '.join(sorted(set(table.condition)))})")
    return _rates(rows, "planner")


def _counts(path: Path, labels: list[str]) -> pd.DataFrame:
    """The ``labels`` columns (text, none empty) and the integer counts runs and successes of
    a study's summary.csv; StageError naming the file, row and column of a bad cell."""
    try:
        table = pd.read_csv(io.BytesIO(read_input(path, MAX_INPUT_BYTES, StageError,
                                                  "summary file")),
                            usecols=[*labels, "runs", "successes"], dtype=str,
                            keep_default_na=False)
    except ValueError as err:  # a missing column, not CSV, not text
        raise StageError(f"{path}: {str(err).splitlines()[0]}") from None
    if table.empty:
        raise StageError(f"{path}: no rows")
    for column in ("runs", "successes"):
        table[column] = [_count(path, row, column, text)
                         for row, text in enumerate(table[column], start=1)]
    for column in labels:
        for row, label in enumerate(table[column], start=1):
            if not label.strip():
                raise StageError(f"{path}: row {row}, column {column}: empty, expected a "
                                 f"{column}")
    if ((table.successes > table.runs) | (table.runs <= 0)).any():
        raise StageError(f"{path}: runs and successes must satisfy 0 <= successes <= runs")
    return table


def _rates(table: pd.DataFrame, by: str) -> dict[str, float]:
    totals = table.groupby(by, sort=True)[["runs", "successes"]].sum()
    return {str(p): float(row.successes / row.runs) for p, row in totals.iterrows()}


def _count(path: Path, row: int, column: str, text: str) -> int:
    """The integer count >= 0 written in one cell; StageError naming file, row and column."""
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value >= 0 and value == int(value)):
        raise StageError(f"{path}: row {row}, column {column}: {text!r} is not a count "
                         "(expected an integer >= 0)")
    return int(value)


def claim_counts(path: Path) -> dict[str, int]:
    """How many of numbers.json's claims carry each verdict (keys of ``VERDICTS``' values)."""
    claims = _json(path).get("claims")
    if not isinstance(claims, dict) or not claims:
        raise StageError(f"{path}: field claims: expected a mapping of claim -> verdict")
    unknown = sorted({v for v in claims.values() if v not in VERDICTS}, key=str)
    if unknown:
        raise StageError(f"{path}: field claims: unknown verdicts {unknown}")
    return {key: sum(v == verdict for v in claims.values()) for verdict, key in VERDICTS.items()}


def headline(cfg: HeadlineConfig) -> dict[str, dict]:
    """File name -> contents of every headline file (see the module docstring)."""
    metrics, runs = Path(cfg.metrics), Path(cfg.runs)
    files: dict[str, dict] = {
        "prediction_pos_err_10.json": prediction_errors(metrics / "prediction.json"),
        "ablation_pos_err_10.json": ablation_errors(metrics / "ablation.json")}
    for study in cfg.studies:
        files[f"{study}_success.json"] = success_rates(runs / study / "summary.csv")
    for study, condition in cfg.group_studies.items():
        files[f"{study}_{condition}_success.json"] = condition_success_rates(
            runs / study / "summary.csv", condition)
    files["claims.json"] = claim_counts(Path(cfg.numbers))
    return files
