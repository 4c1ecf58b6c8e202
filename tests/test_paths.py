"""The model folder layout is spelled once in Python (``base.paths``); the YAML that must spell it
for Hydra and DVC agrees with it."""

from pathlib import Path

import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from stackguide.base.paths import model_folder, parse_model_folder
from stackguide.pipeline import cli, training

ROOT = Path(__file__).resolve().parents[1]
learners = st.sampled_from(["koopman", "koopman_paper", "nn", "dmd", "edmdc"])


@settings(max_examples=25, deadline=None)
@given(learner=learners, n=st.integers(1, 10**6), seed=st.integers(0, 10**4))
def test_a_model_folder_parses_back_and_the_train_stage_writes_it(learner, n, seed):
    folder = model_folder("models", learner, n, seed)
    assert parse_model_folder(folder) == (learner, n, seed)
    training.register_configs()
    cfg = cli.compose("train", [f"learner={learner}", f"train.n={n}", f"seed={seed}"])
    assert Path(cfg.out) == folder


def test_the_pipeline_points_the_guide_stage_at_the_trained_folder():
    stages = yaml.safe_load((ROOT / "dvc.yaml").read_text())["stages"]
    cmd = stages["guide"]["cmd"]
    path = next(a.split("=", 1)[1] for a in cmd.split() if a.startswith("model.path="))
    spelled = path.replace("${profile.out}/models", "M").replace("${item.planner}", "dmd")
    spelled = spelled.replace("${guide.n}", "7").replace("${guide.seed}", "3")
    assert Path(spelled) == model_folder("M", "dmd", 7, 3)


def test_other_folders_are_not_model_folders():
    for name in ("models/dmd/n10k/s0", "models/dmd/n100/s0.bak", "models/dmd/100/s0"):
        assert parse_model_folder(Path(name)) is None
