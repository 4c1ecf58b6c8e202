"""DVC's views of the study: every plot in dvc.yaml names fields its data file has."""

from pathlib import Path

import pandas as pd
import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]


def plot_fields():
    """(data file of the full profile, field) for every x / y of a stage's plots."""
    stages = yaml.safe_load((ROOT / "dvc.yaml").read_text())["stages"]
    for stage in stages.values():
        for entry in stage.get("plots", []):
            for path, spec in entry.items():
                for axis in ("x", "y"):
                    if axis in spec:
                        yield path.replace("${profile.out}", "."), spec[axis]


@pytest.mark.parametrize(("path", "field"), sorted(set(plot_fields())))
def test_a_plot_names_a_column_of_its_data(path, field):
    # the full study's outputs are versioned (cache: false): the real files the stage wrote
    assert field in pd.read_csv(ROOT / path, nrows=1).columns, (path, field)
