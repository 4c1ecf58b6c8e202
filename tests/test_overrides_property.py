"""One error boundary: whatever a user types, a stage runs or stops with one line.

The property test draws stage overrides (existing keys and new ones; numbers huge, tiny and
non-finite; odd paths; interpolations; sweeps) and runs the stage's pre-flight check in-process
(``cli.preflight``: compose once per swept value, resolve, validate), from an empty current
folder. Each example must pass, or raise one of ``cli.USER_ERRORS`` with a one-line message;
any other exception is a bug of ours and fails the test, and no file may appear or change.
The subprocess cases check the same contract through the real command (exit 2, one line on
stderr), for a representative of each class; the other tests pin the classes one by one.
"""

import dataclasses
import math
import os
import shutil
import subprocess
import sys
import tempfile
import warnings
from pathlib import Path

import mlflow
import pytest
import test_bad_input as bad
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from omegaconf import DictConfig, ListConfig

from stackguide.analysis.study_config import StudyConfig
from stackguide.base import errors
from stackguide.base import io as sio
from stackguide.base.errors import ConfigError, StageError
from stackguide.pipeline import cli, tracking, training
from stackguide.sim.leader import sample_valid_positions
from stackguide.sim.world import World

ROOT = bad.ROOT
SCHEMAS = {**bad.SCHEMAS, "no_guidance": StudyConfig}
BASES = {  # overrides under which each stage's pre-flight check passes
    "generate": ["data.n=5", "data.out=d.npz"],
    "guide": ["planner=model_based", "start=C", "out=run"],
    "train": ["learner=dmd", "train.n=100", "data.path={data}", "out=m"],
    "no_guidance": ["starts.count=1", "guidance.max_steps=3", "out=study"],
}


@pytest.fixture(scope="module", autouse=True)
def schemas():
    """What importing stages/<name>.py does: the primary configs' schemas in the store."""
    training.register_configs()
    for name, schema in SCHEMAS.items():
        cli.register_schema(name, schema)
    cli.register_schema("study", StudyConfig)  # as stages/study.py


def leaf_keys(node, prefix=""):
    """Full keys of the scalar and list leaves of a composed config."""
    if isinstance(node, DictConfig):
        for k in node.keys():
            yield from leaf_keys(node._get_node(k), f"{prefix}{k}.")
    elif isinstance(node, ListConfig):
        yield prefix.rstrip(".")
        for i in range(len(node)):
            yield from leaf_keys(node._get_node(i), f"{prefix}{i}.")
    else:
        yield prefix.rstrip(".")


@pytest.fixture(scope="module")
def keys(schemas, interactions_file):
    out = {}
    for name, base in BASES.items():
        cfg = cli.compose(name, [b.format(data=interactions_file) for b in base])
        out[name] = sorted(leaf_keys(cfg))
    return out


ODD_PATHS = ["/", ".", "..", "", "it's/x", "a b/c", "/dev/full", "/dev/null", "/proc/x",
             "~", "$HOME", "x" * 300, "../../escape", "/tmp/../tmp/ok", "d.npz/inner", "-"]
INTERPOLATIONS = ["${oc.env:STACKGUIDE_UNSET_VAR}", "${oc.env:HOME}", "${nope}", "${seed}",
                  "${data.n}", "${oc.decode:'[1,2'}", "${", "${oc.create:{a: 1}}"]
NUMBERS = st.one_of(
    st.integers(-10, 10**4), st.sampled_from([10**9, 10**12, 10**18, 2**63, 10**30, -2**63]),
    st.floats(allow_nan=True, allow_infinity=True), st.sampled_from(["inf", "-inf", "nan"]))
TEXT = st.text(st.characters(codec="utf-8", exclude_categories=["Cs"]), max_size=12)


def render(value) -> str:
    """An override's value as typed: numbers bare, strings quoted (Hydra's grammar)."""
    if isinstance(value, str) and not value.startswith("${") and value not in ("inf", "-inf",
                                                                               "nan"):
        return "'" + value.replace("\\", "\\\\").replace("'", "\\'") + "'"
    return str(value)


@st.composite
def overrides(draw, keys):
    name = draw(st.sampled_from(sorted(BASES)))
    value = st.one_of(NUMBERS, st.sampled_from(INTERPOLATIONS), st.sampled_from(ODD_PATHS),
                      TEXT, st.lists(NUMBERS, max_size=4).map(lambda v: "[" + ",".join(
                          str(x) for x in v) + "]"),
                      st.sampled_from(["glob(*)", "1,2", "range(0,3)", "glob(d*)", "null"]))
    existing = st.sampled_from(keys[name])
    key = st.one_of(existing, existing, existing, st.sampled_from(
        ["bogus", "data.bogus", "hydra.run.dir", "hydra.job.chdir", "+extra", "+world.spin"]))
    pairs = draw(st.lists(st.tuples(key, value), min_size=1, max_size=2))
    return name, [f"{k}={v if isinstance(v, str) and v.startswith('[') else render(v)}"
                  for k, v in pairs]


def finite_numbers(obj) -> bool:
    """Every float in a validated config (dataclasses, lists, dicts) is finite."""
    if dataclasses.is_dataclass(obj):
        return all(finite_numbers(getattr(obj, f.name)) for f in dataclasses.fields(obj))
    if isinstance(obj, list | tuple):
        return all(finite_numbers(v) for v in obj)
    if isinstance(obj, dict):
        return all(finite_numbers(v) for v in obj.values())
    return not isinstance(obj, float) or math.isfinite(obj)


def tree(folder: Path) -> dict[str, tuple[int, int]]:
    """(size, mtime) of everything under folder."""
    return {str(p.relative_to(folder)): (p.lstat().st_size, p.lstat().st_mtime_ns)
            for p in sorted(folder.rglob("*"))}


@pytest.fixture(scope="module")
def keys_and_folder(keys, interactions_file, tmp_path_factory):
    return keys, tmp_path_factory.mktemp("cwd")


def test_any_overrides_pass_or_stop_on_one_line(keys_and_folder, interactions_file, monkeypatch):
    keys, cwd = keys_and_folder
    monkeypatch.chdir(cwd)
    data_before = interactions_file.read_bytes()
    conf_before = tree(ROOT / "conf")

    @settings(max_examples=120, deadline=None, database=None,
              suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
    @given(overrides(keys))
    def check(example):
        name, extra = example
        args = [b.format(data=interactions_file) for b in BASES[name]] + extra
        before = tree(cwd)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # e.g. the heading warning: not an error
            try:
                validated = cli.preflight(name, SCHEMAS[name], args)
            except cli.USER_ERRORS as err:
                message = str(err)
                assert message.strip() and "\n" not in message.strip(), (args, message)
            else:  # accepted: what the stage would run on is finite, in every swept variant
                assert validated and all(finite_numbers(v) for v in validated), args
        assert tree(cwd) == before, args

    check()
    assert interactions_file.read_bytes() == data_before
    assert tree(ROOT / "conf") == conf_before


# ---------------------------------------------------------------- through the real command
@pytest.mark.parametrize("stage, args, message", [
    ("generate", ["data.out=${oc.env:STACKGUIDE_UNSET_VAR}"],
     "data.out: KeyError raised while resolving interpolation: \"Environment variable "
     "'STACKGUIDE_UNSET_VAR' not found\""),
    ("generate", ["data.out=${data.out}"], "data.out: Recursive interpolation detected"),
    ("generate", ["world.v_max=inf"], "world.v_max=inf: expected a finite number"),
    ("generate", ["data.n=1000000000000"], None),  # memory: the numbers depend on the machine
    ("generate", ["-m", "data.seed=glob(*)"], "data.seed=glob(*): the sweep gives no value "
     "(glob() matches the options of a config group only)"),
    ("generate", ["hydra.run.dir=${oc.env:STACKGUIDE_UNSET_VAR}"],
     "hydra.run.dir: KeyError raised while resolving interpolation: \"Environment variable "
     "'STACKGUIDE_UNSET_VAR' not found\""),
    ("generate", ["--config-name", "generate", "data.n=0"],
     "data.n=0: expected a positive number of trajectories"),
    ("guide", ["planner=model_based", "start.name=..", "start.leader=[1,7,0]"],
     "start.name='..': expected a name usable in a file path (1-100 printable characters, not "
     "'.' or '..', no '/' or '\\')"),
])
def test_the_command_exits_2_with_one_line(tmp_path, stage, args, message):
    res = bad.stage(stage, *args, cwd=tmp_path)
    assert res.returncode == 2, res.stderr
    line = res.stderr.strip()
    assert "\n" not in line and line.startswith(f"error: {stage}: "), res.stderr
    if message is not None:
        assert line == f"error: {stage}: {message}"
    else:
        assert "expected a size that fits in memory" in line
    assert list(tmp_path.iterdir()) == []  # no output, no tracking store, no Hydra folder


@pytest.mark.timeout(120)
@pytest.mark.parametrize("stage, args, key", [
    ("generate", ["data.n=5", "data.out=d.npz"], "data.leader.field_clearance"),
    ("guide", ["planner=model_based", "start=C", "out=run"], "follower.q_align"),
])
def test_omegaconfs_full_backtrace_still_ends_on_one_line(tmp_path, monkeypatch, stage, args,
                                                          key):
    """OC_CAUSE=1 (OmegaConf's switch for full backtraces, also on under a debugger) makes a
    nested key's error its own cause: the chain of causes loops. Walking it looped forever,
    the stage's memory growing."""
    monkeypatch.setenv("OC_CAUSE", "1")
    res = bad.stage(stage, *args, f"{key}=${{oc.env:HOME}}", cwd=tmp_path)
    assert res.returncode == 2, res.stderr
    assert res.stderr.strip() == (
        f"error: {stage}: {key}: While dereferencing interpolation '${{oc.env:HOME}}': Value "
        f"'{os.environ['HOME']}' of type 'str' could not be converted to Float")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("stage, override, message", [
    ("no_guidance", "conditions=${oc.env:HOME}",
     "conditions: Invalid value assigned: str is not a ListConfig, list or tuple."),
    ("no_guidance", "conditions=${oc.decode:'[1,2]'}",
     "conditions[0]: Invalid type assigned: int is not a subclass of ConditionConfig. value: 1"),
    ("no_guidance", "planners=${oc.env:HOME}",
     "planners: Cannot assign str to Dict[str, PlannerConfig]"),
    ("no_guidance", "spread.seeds=${oc.decode:'[1,x]'}",
     "spread.seeds[1]: Value 'x' of type 'str' could not be converted to Integer"),
    ("generate", "world.obstacles=${oc.env:HOME}",
     "world.obstacles: Invalid value assigned: str is not a ListConfig, list or tuple."),
    ("guide", "start.leader=${oc.env:HOME}",
     "start.leader: Invalid value assigned: str is not a ListConfig, list or tuple."),
])
def test_an_interpolated_value_is_checked_against_its_fields_type(stage, override, message):
    """OmegaConf.to_object let an interpolation stand in for a list or a mapping unchecked:
    the study got a string for its conditions (AttributeError) or its seeds (TypeError)."""
    with pytest.raises(ConfigError) as err:
        cli.preflight(stage, SCHEMAS[stage], [*BASES[stage], override])
    assert str(err.value) == message


def test_an_interpolated_list_of_the_right_type_is_resolved():
    [cfg] = cli.preflight("no_guidance", StudyConfig,
                          [*BASES["no_guidance"], "spread.seeds=${oc.decode:'[1,2]'}",
                           "spread.starts=1"])
    assert cfg.spread.seeds == [1, 2]


def test_a_valid_glob_sweep_is_checked_for_every_option(interactions_file):
    """``learner=glob(*)`` sweeps every learner: each is composed and validated (before, the
    pre-flight check raised Hydra's 'ConfigLoader is not set')."""
    base = ["train.n=100", f"data.path={interactions_file}"]
    cli.preflight("train", training.TrainConfig, [*base, "learner=glob(*)"])
    with pytest.raises(ConfigError) as err:  # a key that one option lacks is found
        cli.preflight("train", training.TrainConfig, [*base, "learner=glob(*)",
                                                      "learner.optim.lr=0.1"])
    assert str(err.value) == "unknown config key 'learner.optim'"  # dmd has no optimiser
    with pytest.raises(ConfigError) as err:  # a bad value for the options matched
        cli.preflight("train", training.TrainConfig, [*base, "learner=glob(k*)",
                                                      "learner.optim.lr=0"])
    assert str(err.value) == "learner.optim.lr=0.0: expected a positive learning rate"


def test_a_sweep_without_multirun_is_one_line():
    with pytest.raises(ConfigError) as err:
        cli.preflight("generate", SCHEMAS["generate"], ["data.seed=1,2"], multirun=False)
    assert str(err.value).startswith("data.seed=1,2: a sweep needs -m")


def test_hydra_flags_are_parsed_as_hydra_does():
    assert cli.command_line(["-m", "--config-name", "x", "a=1"]) == (
        "x", ["a=1"], True, cli.ConfigSearch())
    assert cli.command_line(["--config-name=x", "a=1", "-cp", "/c", "--config-dir=d"]) == (
        "x", ["a=1"], False, cli.ConfigSearch("/c", "d"))
    assert cli.command_line(["--cfg", "job"]) is None  # prints the config, runs no task
    with pytest.raises(ConfigError, match="unrecognized arguments: --bogus"):
        cli.command_line(["--bogus"])


def test_a_yaml_error_names_the_conf_file(tmp_path, monkeypatch):
    conf = tmp_path / "conf"
    shutil.copytree(ROOT / "conf", conf)
    with open(conf / "world" / "paper.yaml", "a") as f:
        f.write("extra: [1, 2\n")
    monkeypatch.setattr(cli, "CONF_DIR", conf)
    with pytest.raises(ConfigError) as err:
        cli.compose("generate", [])
    assert str(err.value).startswith(f"{conf / 'world' / 'paper.yaml'}: line ")
    assert "while parsing a flow sequence" in str(err.value)


def test_other_config_folders_get_the_same_preflight(tmp_path):
    """--config-path (another primary folder) and --config-dir (a folder searched first) are
    composed and checked as Hydra would compose them: a bad value, a broken YAML file or a
    missing folder is one line naming it."""
    conf = tmp_path / "conf"
    shutil.copytree(ROOT / "conf", conf)
    (conf / "generate.yaml").write_text((conf / "generate.yaml").read_text() + "data:\n  n: 0\n")
    with pytest.raises(ConfigError, match=r"^data\.n=0: expected a positive number"):
        cli.preflight("generate", SCHEMAS["generate"], [], search=cli.ConfigSearch(str(conf)))
    extra = tmp_path / "extra" / "world"
    extra.mkdir(parents=True)
    (extra / "mars.yaml").write_text((ROOT / "conf" / "world" / "paper.yaml").read_text()
                                     .replace("dt:", "dt: [") )
    with pytest.raises(ConfigError) as err:
        cli.preflight("generate", SCHEMAS["generate"], ["world=mars"],
                      search=cli.ConfigSearch(None, str(tmp_path / "extra")))
    assert str(err.value).startswith(f"{extra / 'mars.yaml'}: line ")
    good = cli.preflight("generate", SCHEMAS["generate"], ["data.n=7"],
                         search=cli.ConfigSearch(None, str(tmp_path / "extra")))
    assert good[0].data.n == 7  # conf/ is still the primary folder
    for search, flag in ((cli.ConfigSearch(str(tmp_path / "none")), "--config-path"),
                         (cli.ConfigSearch(None, "no/such"), "--config-dir")):
        with pytest.raises(ConfigError, match=f"^{flag}=.*: no such folder "):
            cli.preflight("generate", SCHEMAS["generate"], [], search=search)


# ---------------------------------------------------------------- non-finite numbers
def test_a_non_finite_number_is_refused_in_any_field(interactions_file):
    """Fields with no range check of their own (world.v_max) and fields whose check inf
    passes (> 0) alike; NaN too, which every comparison lets through as False."""
    for key, value in [("world.v_max", "inf"), ("data.follower_start_half_width", "inf"),
                       ("data.leader.lookahead", "nan"), ("world.lower", "-inf")]:
        with pytest.raises(ConfigError) as err:
            cli.preflight("generate", SCHEMAS["generate"], [f"{key}={value}"])
        assert str(err.value) == f"{key}={float(value)!r}: expected a finite number"
    with pytest.raises(ConfigError) as err:
        cli.preflight("train", training.TrainConfig, ["learner=dmd", "train.n=100",
                                                      f"data.path={interactions_file}",
                                                      "learner.gamma=nan"])
    assert str(err.value) == "learner.gamma=nan: expected a finite number"


def test_require_refuses_a_non_finite_value_whatever_the_check_says():
    with pytest.raises(ConfigError) as err:
        errors.require(float("inf") > 0, "k", float("inf"), "a positive number")
    assert str(err.value) == "k=inf: expected a positive number (finite)"
    with pytest.raises(ConfigError):
        errors.require(True, "k", [1.0, float("nan")], "two numbers")
    errors.require(True, "k", [1.0, 2], "two numbers")  # finite: passes


# ---------------------------------------------------------------- memory, sampling, names
def test_a_size_beyond_the_memory_is_refused_before_allocating(monkeypatch):
    monkeypatch.setattr(errors, "available_memory", lambda: 10 * 2**20)  # 10 MiB
    # 2000 x 30 steps: xl, xf 2000 x 31 x 4 and ul, uf 2000 x 30 x 2 float64, held twice:
    # 2 * 8 * 2000 * (2 * 124 + 2 * 60) = 11 776 000 bytes = 0.011 GiB
    with pytest.raises(ConfigError) as err:
        cli.preflight("generate", SCHEMAS["generate"], ["data.n=2000"])
    assert str(err.value) == ("data.n=2000: expected a size that fits in memory (2000 "
                              "trajectories of 30 steps need about 0.011 GiB, 0.00977 GiB "
                              "available)")
    cli.preflight("generate", SCHEMAS["generate"], ["data.n=20"])  # about 0.4 MB: fits
    with pytest.raises(ConfigError, match=r"^starts.count=1000000: expected a size that fits"):
        cli.preflight("no_guidance", StudyConfig, ["starts.count=1000000", "spread.starts=0"])


def test_an_impossible_start_square_is_a_stage_error():
    """Bounded rejection sampling: squares of half width 1e-9 inside an obstacle."""
    import numpy as np
    world = World()
    inside = np.array([[2.5, 2.8]])  # the centre of obstacle 1
    with pytest.raises(StageError, match="1 of 1 start squares hold no valid position"):
        sample_valid_positions(world, 1, np.random.default_rng(0), centre=inside,
                               half_width=1e-9, max_rounds=5)


@pytest.mark.parametrize("name", ["..", ".", "", "a/b", "a\\b", "nul\x00", "tab\there",
                                  "x" * 101])
def test_a_path_unsafe_start_name_is_refused(name):
    with pytest.raises(ConfigError, match=r"^start.name=.*: expected a name usable in a file"):
        errors.require_name(name, "start.name")


def test_a_start_name_is_checked_before_planning():
    with pytest.raises(ConfigError, match=r"^start.name='a/b': expected a name usable"):
        cli.preflight("guide", SCHEMAS["guide"], ["planner=model_based", "start.name='a/b'",
                                                  "start.leader=[1,7,0]"])


def test_a_heading_outside_two_pi_warns_that_it_is_radians():
    args = ["planner=model_based", "start.name=deg", "start.follower=[0.1,8.5,90]"]
    with pytest.warns(UserWarning, match=r"start.follower: heading 90.0 is read as radians"):
        cli.preflight("guide", SCHEMAS["guide"], args)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a heading in [-2 pi, 2 pi] gives no warning
        cli.preflight("guide", SCHEMAS["guide"], ["planner=model_based", "start.name=rad",
                                                  "start.follower=[0.1,8.5,-6.2]"])


# ---------------------------------------------------------------- writability
def test_an_unwritable_folder_is_refused_up_front(tmp_path, monkeypatch):
    """As a non-root user would see it: os.access says no for this folder only."""
    locked = tmp_path / "locked"
    locked.mkdir()
    real = os.access
    monkeypatch.setattr(sio.os, "access",
                        lambda p, mode, **kw: Path(p) != locked and real(p, mode, **kw))
    problem = f"{locked} is not writable by this user"
    assert sio.output_problem(locked / "d.npz") == problem
    assert sio.output_problem(locked / "new" / "deeper" / "d.npz") == problem
    assert sio.output_dir_problem(locked / "run", "guide") == problem
    with pytest.raises(ConfigError) as err:
        cli.preflight("guide", SCHEMAS["guide"], ["planner=model_based", f"out={locked}/run"])
    assert str(err.value) == (f"out='{locked}/run': expected a writable output folder "
                              f"({problem})")
    assert sio.output_problem(tmp_path / "d.npz") is None  # the parent is writable


SETPRIV = shutil.which("setpriv")


@pytest.mark.skipif(SETPRIV is None or os.geteuid() != 0,
                    reason="needs root and setpriv to run as an unprivileged user")
def test_an_unprivileged_user_gets_one_line_for_a_read_only_folder():
    top = Path(tempfile.mkdtemp(dir="/tmp"))  # pytest's tmp_path is private to root
    try:
        locked = top / "locked"
        locked.mkdir()
        os.chmod(top, 0o755)
        os.chmod(locked, 0o555)  # root may write here anyway; user nobody may not
        env = {**os.environ, "PYTHONPATH": str(ROOT / "src"), "HOME": str(top),
               "TMPDIR": str(top), "MLFLOW_TRACKING_URI": f"sqlite:///{locked}/mlflow.db"}
        nobody = [SETPRIV, "--reuid=65534", "--regid=65534", "--clear-groups", sys.executable]
        probe = subprocess.run([*nobody, "-c", "import stackguide"], cwd=locked, env=env,
                               capture_output=True, timeout=60)
        if probe.returncode != 0:
            pytest.skip("user nobody cannot run this checkout's interpreter")
        res = subprocess.run([*nobody, str(ROOT / "stages" / "generate.py"), "data.n=5",
                              f"data.out={locked}/d.npz"], cwd=locked, env=env,
                             capture_output=True, text=True, timeout=300)
        assert res.returncode == 2, res.stderr
        assert res.stderr.strip() == (f"error: generate: data.out='{locked}/d.npz': expected "
                                      f"a writable output path ({locked} is not writable by "
                                      "this user)")
        assert list(locked.iterdir()) == []
    finally:
        os.chmod(top / "locked", 0o755)
        shutil.rmtree(top)
    assert res.stderr.strip() == (f"error: generate: data.out='{locked}/d.npz': expected a "
                                  f"writable output path ({locked} is not writable by this "
                                  "user)")


# ---------------------------------------------------------------- MLflow filter strings
def test_an_apostrophe_in_a_cell_finds_its_stale_run():
    """The cell is an output path; a quote in it broke the MLflow filter string."""
    exp = tracking.experiment_id("guide")
    client = mlflow.MlflowClient()
    cells = ["guide:/tmp/it's", "guide:/tmp/say \"hi\" it's", "guide:/tmp/other"]
    runs = [client.create_run(exp, tags={tracking.CELL_TAG: c}).info.run_id for c in cells]
    for i, cell in enumerate(cells[:2]):
        assert tracking.kill_stale_runs(exp, cell) == 1
        assert client.get_run(runs[i]).info.status == "KILLED"
    assert client.get_run(runs[2]).info.status == "RUNNING"  # another cell's run is left
