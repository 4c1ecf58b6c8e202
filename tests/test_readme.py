"""Every command in README.md's code blocks holds: each stage command passes its pre-flight check
(composed, resolved, validated as the stage itself does, sweeps included) in a clean folder
that holds only toy versions of what the command reads (a small data file, quickly fitted
models at the paths the commands name, error bounds), and every other command names what
exists (a make target, a DVC stage) or runs (dvc's views, mlflow's ui flags). A README command
of any other kind fails the test until it is taught here. The one value scaled down is
``train.n`` (the toy data has 40 trajectories: given or not, a train command trains on 30);
``/tmp/...`` paths go into the folder.
"""

import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from planning_helpers import generate
from test_cluttered_world import conf_layers
from test_models_learners import short

from stackguide import models
from stackguide.analysis.conformal import CalibrateConfig
from stackguide.analysis.study_config import StudyConfig
from stackguide.base import frozen
from stackguide.base.io import md5
from stackguide.bench.timing import BenchConfig
from stackguide.control.config import GuideConfig
from stackguide.data import trajectories as datamod
from stackguide.data.config import GenerateConfig
from stackguide.pipeline import cli, training
from stackguide.sim.world import World

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
SCHEMAS = {"generate": GenerateConfig, "train": training.TrainConfig, "guide": GuideConfig,
           "calibrate": CalibrateConfig, "bench": BenchConfig, "study": StudyConfig}
LEARNERS = ("koopman", "nn", "dmd", "edmdc")
DEFAULT_CONFIG = {"study": "random_starts"}  # stages/study.py's primary config
TOY = {"train.n": "30"}  # values scaled to the toy data (40 trajectories)


def readme_commands() -> list[str]:
    """Each command line of README.md's ```bash blocks, its trailing comment removed."""
    text = (ROOT / "README.md").read_text()
    lines = []
    for block in re.findall(r"```bash\n(.*?)```", text, flags=re.S):
        for line in block.splitlines():
            line = re.sub(r"\s+#.*$", "", line).strip()
            if line and not line.startswith("#"):
                lines.append(line)
    return lines


def test_the_readme_has_the_commands_this_test_checks():
    kinds = {shlex.split(c)[0] + (" " + shlex.split(c)[1] if c.startswith(("make", "dvc"))
                                  else "") for c in readme_commands()}
    assert {"make study", "make test", "python", "dvc repro"} <= kinds, kinds


@pytest.fixture(scope="module")
def sandbox(tmp_path_factory) -> Path:
    """A clean folder with toy versions of everything the README's stage commands read: the
    data file, every learner's model at N = 10000 seeds 0-2 in both worlds (one fit per
    learner and world, copied to each seed), their bounds files, and the calibrate command's
    output that the next guide command reads."""
    root = tmp_path_factory.mktemp("readme")
    for world_name, data_path, models_dir, bounds_dir in (
            ("paper", "data/interactions.npz", "models", "runs/calibrate"),
            ("cluttered", "data/cluttered/interactions.npz", "models_cluttered",
             "runs/cluttered/calibrate")):
        world = World() if world_name == "paper" else frozen.compose(
            World, *conf_layers("world", "cluttered"))
        data = generate(40, 30, 0, world)
        path = root / data_path
        datamod.save(path, data)
        train, test = datamod.split(data, data.n, seed=0)
        for learner in LEARNERS:
            model = models.create(learner, short(learner))
            model.fit(data.subset(train), data.subset(test), seed=0, progress=False)
            first = root / models_dir / learner / "n10000" / "s0"
            model.save(first, meta={"note": "toy"}, world=world, data_md5=md5(path))
            for seed in (1, 2):
                shutil.copytree(first, first.parent / f"s{seed}")
            bounds = root / bounds_dir / learner
            bounds.mkdir(parents=True)
            radii = ", ".join(["0.2"] * 10)
            (bounds / "bounds.json").write_text(f'{{"delta": 0.05, "radius_m": [{radii}]}}')
    # what the README's calibrate command writes to /tmp/cal, which its next command reads
    (root / "made" / "cal").mkdir(parents=True)
    shutil.copy(root / "runs" / "calibrate" / "dmd" / "bounds.json", root / "made" / "cal")
    (root / "tmp").mkdir()
    return root


def stage_args(command: str, sandbox: Path) -> tuple[str, list[str]]:
    """(stage name, its arguments) of a ``python stages/<stage>.py ...`` command, the toy
    values put in; a /tmp path moves into the sandbox: under tmp/ (empty) as an ``out``, under
    made/ (what an earlier README command wrote there) as an input."""
    argv = shlex.split(command)
    assert argv[0] == "python" and argv[1].startswith("stages/"), command
    args = []
    for a in argv[2:]:
        key = a.split("=", 1)[0]
        if key in TOY:
            a = f"{key}={TOY[key]}"
        args.append(a.replace("/tmp/", f"{sandbox}/{'tmp' if key == 'out' else 'made'}/"))
    stage = Path(argv[1]).stem
    if stage == "train" and not any(a.startswith("train.n=") for a in args):
        args.append(f"train.n={TOY['train.n']}")  # the default N = 10000 of conf/train.yaml
    return stage, args


def dvc_stages() -> set[str]:
    spec = yaml.safe_load((ROOT / "dvc.yaml").read_text())["stages"]
    return set(spec)


@pytest.fixture(scope="module", autouse=True)
def schemas():
    """What importing each stages/<name>.py does: its schema in Hydra's store."""
    training.register_configs()
    for name, schema in SCHEMAS.items():
        cli.register_schema(name, schema)


@pytest.mark.slow  # the sandbox fits eight models
@pytest.mark.parametrize("command", readme_commands())
def test_a_readme_command_holds(command, sandbox, monkeypatch):
    argv = shlex.split(command)
    if argv[0] == "python":
        stage, args = stage_args(command, sandbox)
        line = cli.command_line(args)
        assert line is not None, command
        monkeypatch.chdir(sandbox)
        config = line.config_name or DEFAULT_CONFIG.get(stage, stage)
        configs = cli.preflight(config, SCHEMAS[stage], line.overrides,
                                multirun=line.multirun, search=line.search)
        assert configs, command
    elif argv[:2] == ["make", argv[1]] and len(argv) == 2:
        res = subprocess.run(["make", "-n", argv[1]], cwd=ROOT, capture_output=True, text=True)
        assert res.returncode == 0, res.stderr
    elif argv[:2] == ["dvc", "repro"]:
        targets = [a for a in argv[2:] if not a.startswith("-")]
        assert set(a for a in argv[2:] if a.startswith("-")) <= {"-f"}, command
        assert targets and set(targets) <= dvc_stages(), command
    elif argv[:2] in (["dvc", "metrics"], ["dvc", "plots"]):
        res = subprocess.run([str(BIN / "dvc"), *argv[1:], *(["-o", str(sandbox / "plots")]
                                                           if argv[1] == "plots" else [])],
                             cwd=ROOT, capture_output=True, text=True)
        assert res.returncode == 0, res.stderr
    elif argv[:2] == ["mlflow", "ui"]:
        res = subprocess.run([str(BIN / "mlflow"), "ui", "--help"], capture_output=True,
                             text=True)
        flags = [a.split("=")[0] for a in argv[2:] if a.startswith("--")]
        assert res.returncode == 0 and all(f in res.stdout for f in flags), command
    else:
        pytest.fail(f"a README command this test does not know how to check: {command}")
