"""Outputs never replace what the project did not write itself.

A folder output carries `.stackguide-output.json` naming the stage that wrote it. An existing
`out` is replaced only if it is an earlier output of the same stage or an empty folder; `/`,
the current folder, `$HOME`, the project checkout and their ancestors are refused whatever they
hold. Bad input is one line naming `out`, exit 2, before any work, and the folder is unchanged.
Generate's single-file output replaces an earlier data file only.
"""

import json
import os
import tempfile
import zipfile
from pathlib import Path

import numpy as np
import pytest
import test_bad_input as bad
from hypothesis import given, settings
from hypothesis import strategies as st
from planning_helpers import FIT_DATA, dmd_model

from stackguide.analysis.study_config import StudyConfig
from stackguide.base import io as sio
from stackguide.base.errors import ConfigError
from stackguide.base.io import MARKER, check_output_dir
from stackguide.pipeline import cli, training

ROOT = bad.ROOT
SCHEMAS = {**bad.SCHEMAS, "no_guidance": StudyConfig}

# a stage, the overrides that make its pre-flight check pass, how its error names the folder
STAGES = {
    "guide": (["planner=model_based", "start=C"], "output folder"),
    "no_guidance": (["starts.count=1", "guidance.max_steps=3"], "output folder"),
    "train": (["learner=dmd", "train.n=100", "data.path={data}"], "model folder"),
}


@pytest.fixture(scope="module", autouse=True)
def schemas():
    """What importing stages/<name>.py does: the primary configs' schemas in the store."""
    training.register_configs()
    for name, schema in SCHEMAS.items():
        cli.register_schema(name, schema)
    cli.register_schema("study", StudyConfig)  # as stages/study.py


def state(folder: Path) -> dict[str, object]:
    """Every entry under folder: a file's bytes, a link's target, or 'folder'."""
    out: dict[str, object] = {}
    for p in sorted(folder.rglob("*")):
        key = str(p.relative_to(folder))
        out[key] = (f"-> {os.readlink(p)}" if p.is_symlink() else
                    "folder" if p.is_dir() else p.read_bytes())
    return out


def base_args(name, data=None):
    args, what = STAGES[name]
    return [a.format(data=data) for a in args], what


def foreign(stage: str, why: str = f"it holds no valid {MARKER}") -> str:
    return (f"it exists and is not an earlier output of stage {stage}: {why}; remove it "
            "yourself or choose another out")


def refused(what: str, path, problem: str) -> str:
    return f"out={str(path)!r}: expected a writable {what} ({problem})"


# ---------------------------------------------------------------- folders no output may be
@pytest.fixture()
def places(tmp_path, monkeypatch):
    """A current folder and a $HOME of their own (neither inside the other), with files."""
    cwd, home = tmp_path / "cwd", tmp_path / "users" / "me"
    for folder in (cwd, home):
        folder.mkdir(parents=True)
        (folder / "keep.txt").write_text("not the project's")
    (cwd / "to-home").symlink_to(home)
    monkeypatch.chdir(cwd)
    # the stages' matplotlib keeps its font cache where it was, not in the new $HOME
    monkeypatch.setenv("MPLCONFIGDIR", os.environ.get("MPLCONFIGDIR")
                       or str(Path.home() / ".cache" / "matplotlib"))
    monkeypatch.setenv("HOME", str(home))
    return cwd, home


CWD = "it is the current folder or one of its ancestors"
HOME = "it is $HOME or one of its ancestors"
PROTECTED_IN_TMP = [  # (out, reason); {cwd}, {home} filled in by the test
    (".", CWD), ("..", CWD), ("{cwd}", CWD), ("{cwd}/../cwd", CWD), ("{home}", HOME),
    ("{home}/..", HOME), ("to-home", HOME),
]


@pytest.mark.parametrize("out, reason", [
    ("/", "it is the root of the file system"),
    (str(ROOT), f"it is the project checkout {ROOT} or one of its ancestors"),
    (str(ROOT.parent), f"it is the project checkout {ROOT} or one of its ancestors"),
    *PROTECTED_IN_TMP,
])
@pytest.mark.parametrize("name", sorted(STAGES))
def test_protected_folders_are_refused_at_validation(places, interactions_file, name, out, reason):
    cwd, home = places
    out = out.format(cwd=cwd, home=home)
    if out in (str(ROOT), str(ROOT.parent)):
        # wherever the checkout lies (a clone under /tmp holds the test's folders too), the
        # first rule that applies names the folder, in the order root, current folder,
        # $HOME, checkout
        target = Path(out).resolve()
        if target == Path(target.anchor):
            reason = "it is the root of the file system"
        elif cwd.resolve().is_relative_to(target):
            reason = "it is the current folder or one of its ancestors"
        elif home.resolve().is_relative_to(target):
            reason = "it is $HOME or one of its ancestors"
    before = state(cwd.parent)
    args, what = base_args(name, interactions_file)
    with pytest.raises(ConfigError) as err:
        cli.preflight(name, SCHEMAS[name], [*args, f"out={out}"])
    assert str(err.value) == refused(what, out, reason)
    assert state(cwd.parent) == before


@pytest.mark.parametrize("out, reason", PROTECTED_IN_TMP)
def test_protected_folders_are_refused_at_write(places, out, reason):
    """The write's own check (never tried on / or the checkout: only folders of the test)."""
    cwd, home = places
    out = out.format(cwd=cwd, home=home)
    before = state(cwd.parent)
    with pytest.raises(sio.OutputError) as err, sio.atomic_dir(out, stage="guide") as tmp:
        (tmp / "x").write_text("never")
    assert str(err.value) == f"cannot write {out}: {reason}"
    assert state(cwd.parent) == before


@pytest.mark.parametrize("out", [".", "$HOME"])
def test_guide_with_out_the_current_folder_or_home_exits_2(places, out):
    cwd, home = places
    before = state(cwd.parent)
    target = str(home) if out == "$HOME" else out
    res = bad.stage("guide", "planner=model_based", "start=C", f"out={target}", cwd=cwd)
    bad.assert_one_line(res, "guide", refused("output folder", target,
                                              HOME if out == "$HOME" else CWD))
    assert state(cwd.parent) == before  # no output, no MLflow store


def test_a_symlink_as_out_is_refused(tmp_path):
    real = tmp_path / "real"
    with sio.atomic_dir(real, stage="guide") as tmp:  # even to an earlier output of the stage
        (tmp / "summary.json").write_text("{}\n")
    (tmp_path / "link").symlink_to(real)
    before = state(tmp_path)
    assert sio.output_dir_problem(tmp_path / "link", "guide") == (
        "it is a symbolic link; give the folder it points to, or another out")
    with pytest.raises(sio.OutputError), sio.atomic_dir(tmp_path / "link", stage="guide"):
        pass
    assert state(tmp_path) == before


# ---------------------------------------------------------------- folders of others
@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(STAGES))
def test_a_folder_with_a_foreign_file_is_refused_by_every_folder_stage(tmp_path, interactions_file,
                                                                        name):
    out = tmp_path / "project"
    out.mkdir()
    (out / "notes.txt").write_text("someone's notes")
    (out / "sub").mkdir()
    (out / "sub" / "data.bin").write_bytes(bytes(range(256)))
    before = state(tmp_path)
    args, what = base_args(name, interactions_file)
    res = bad.stage(name, *args, f"out={out}", cwd=tmp_path)
    bad.assert_one_line(res, name, refused(what, out, foreign(name)))
    assert state(tmp_path) == before  # byte-identical, and no MLflow store was created


@pytest.mark.slow
def test_train_with_out_the_folder_of_its_data_keeps_the_data(tmp_path, interactions_file):
    """`train data.path=x/d.npz out=x` used to replace x, the data with it."""
    x = tmp_path / "x"
    x.mkdir()
    (x / "d.npz").write_bytes(interactions_file.read_bytes())
    before = state(tmp_path)
    res = bad.stage("train", "learner=dmd", "train.n=100", "data.path=x/d.npz", "out=x",
                    cwd=tmp_path)
    bad.assert_one_line(res, "train", refused("model folder", "x", foreign("train")))
    assert state(tmp_path) == before
    assert (x / "d.npz").read_bytes() == interactions_file.read_bytes()


def test_an_output_of_another_stage_is_refused(tmp_path, interactions_file):
    model = tmp_path / "model"
    dmd_model().save(model, **FIT_DATA)  # a model folder: an output of train
    run = tmp_path / "run"
    with sio.atomic_dir(run, stage="guide") as tmp:
        (tmp / "summary.json").write_text("{}\n")
    before = state(tmp_path)
    for name, folder, other in (("guide", model, "train"), ("no_guidance", run, "guide"),
                                ("train", run, "guide")):
        args, what = base_args(name, interactions_file)
        problem = foreign(name, f"its {MARKER} names stage {other}")
        with pytest.raises(ConfigError) as err:
            cli.preflight(name, SCHEMAS[name], [*args, f"out={folder}"])
        assert str(err.value) == refused(what, folder, problem)
        with pytest.raises(sio.OutputError) as err, sio.atomic_dir(folder, stage=name) as tmp:
            (tmp / "x").write_text("never")
        assert str(err.value) == f"cannot write {folder}: {problem}"
    assert state(tmp_path) == before


def test_a_folder_that_appears_during_the_write_is_not_replaced(tmp_path):
    out = tmp_path / "run"
    with pytest.raises(sio.OutputError) as err, sio.atomic_dir(out, stage="guide") as tmp:
        (tmp / "summary.json").write_text("{}\n")
        out.mkdir()  # after the pre-flight check and the check on entry
        (out / "theirs.txt").write_text("made meanwhile")
    assert str(err.value) == f"cannot write {out}: {foreign('guide')}"
    assert state(tmp_path) == {"run": "folder", "run/theirs.txt": b"made meanwhile"}


# ---------------------------------------------------------------- what may be replaced
def test_an_empty_folder_is_accepted(tmp_path, interactions_file):
    out = tmp_path / "empty"
    out.mkdir()
    for name in sorted(STAGES):
        args, _ = base_args(name, interactions_file)
        cli.preflight(name, SCHEMAS[name], [*args, f"out={out}"])
    with sio.atomic_dir(out, stage="guide") as tmp:
        (tmp / "summary.json").write_text("{}\n")
    assert state(tmp_path) == {"empty": "folder", "empty/summary.json": b"{}\n",
                               f"empty/{MARKER}": sio.marker_bytes("guide", ["summary.json"])}


def test_an_earlier_output_of_the_same_stage_is_replaced_atomically(tmp_path, interactions_file):
    out = tmp_path / "runs" / "C"
    with sio.atomic_dir(out, stage="guide") as tmp:
        (tmp / "summary.json").write_text('{"run": 1}\n')
        (tmp / "old-only.txt").write_text("gone with the old run")
    first = state(tmp_path)
    assert first[f"runs/C/{MARKER}"] == sio.marker_bytes("guide", ["old-only.txt",
                                                                   "summary.json"])
    args, _ = base_args("guide")
    cli.preflight("guide", SCHEMAS["guide"], [*args, f"out={out}"])  # accepted up front
    for failure in (RuntimeError("boom"), KeyboardInterrupt(), OSError(28, "No space left")):
        with pytest.raises(type(failure) if not isinstance(failure, OSError)
                           else sio.OutputError), sio.atomic_dir(out, stage="guide") as tmp:
            (tmp / "summary.json").write_text('{"run": "half"}\n')
            raise failure
        assert state(tmp_path) == first  # the old run whole, no temporary folder beside it
    with sio.atomic_dir(out, stage="guide") as tmp:
        (tmp / "summary.json").write_text('{"run": 2}\n')
    assert state(tmp_path) == {"runs": "folder", "runs/C": "folder",
                               f"runs/C/{MARKER}": sio.marker_bytes("guide", ["summary.json"]),
                               "runs/C/summary.json": b'{"run": 2}\n'}


@pytest.mark.slow
def test_a_study_rerun_replaces_its_own_output(tmp_path):
    out = tmp_path / "runs" / "alone"
    for count in (1, 2):
        res = bad.stage("no_guidance", f"starts.count={count}", "guidance.max_steps=3",
                        f"out={out}", cwd=tmp_path)
        assert res.returncode == 0, res.stderr
        assert sorted(p.name for p in out.iterdir()) == [
            MARKER, "config.json", "results.csv", "summary.csv", "summary.json",
            "trajectories.npz"]
        assert len((out / "results.csv").read_text().splitlines()) == 1 + count
    assert json.loads((out / MARKER).read_text()) == {
        "files": ["config.json", "results.csv", "summary.csv", "summary.json",
                  "trajectories.npz"], "stage": "no_guidance"}
    assert sorted(p.name for p in out.parent.iterdir()) == ["alone"]  # nothing left beside


def test_a_model_folder_is_byte_deterministic(tmp_path):
    """DVC hashes model folders: the marker adds a fixed file (the stage and the names of the
    files it wrote), nothing run-specific."""
    for name in ("a", "b"):
        dmd_model().save(tmp_path / name, meta={"note": "same"}, **FIT_DATA)
    assert state(tmp_path / "a") == state(tmp_path / "b")
    assert (tmp_path / "a" / MARKER).read_bytes() == (
        b'{\n  "files": [\n    "model.json",\n    "model.safetensors"\n  ],\n'
        b'  "stage": "train"\n}\n')


# ---------------------------------------------------------------- any foreign content
NAMES = st.text(st.sampled_from("abz09._-"), min_size=1, max_size=6).filter(
    lambda n: n not in (".", "..", MARKER))
FILES = st.dictionaries(st.lists(NAMES, min_size=1, max_size=3).map("/".join),
                        st.binary(max_size=40), max_size=6).filter(
    lambda fs: not any(b.startswith(a + "/") for a in fs for b in fs))
STAGE = st.sampled_from(["guide", "train", "no_guidance"])
OTHER_MARKER = st.one_of(st.none(),
                         st.sampled_from(["guide", "train", "no_guidance", "generate"]).map(
                             lambda stage: sio.marker_bytes(stage, [])),
                         st.binary(max_size=40))


@settings(max_examples=60, deadline=None)
@given(stage=STAGE, files=FILES, marker=OTHER_MARKER)
def test_a_folder_without_the_stages_marker_is_never_changed(stage, files, marker):
    """Any files without our marker, or with a marker that does not name the stage: refused
    by the pre-flight rule and by the write, and the folder is left byte for byte."""
    if not files and marker is None:
        files = {"a": b""}  # an empty folder is the other accepted case
    with tempfile.TemporaryDirectory() as base:
        folder = Path(base) / "out"
        folder.mkdir()
        for name, content in files.items():
            (folder / name).parent.mkdir(parents=True, exist_ok=True)
            (folder / name).write_bytes(content)
        if marker is not None:
            (folder / MARKER).write_bytes(marker)
            if sio.marker_stage(folder) == stage:  # the stage's own marker: the accepted case
                (folder / MARKER).write_bytes(sio.marker_bytes("generate", files))
        before = state(Path(base))
        problem = sio.output_dir_problem(folder, stage)
        found = sio.marker_stage(folder)
        assert found != stage
        assert problem == foreign(stage, f"it holds no valid {MARKER}" if found is None
                                  else f"its {MARKER} names stage {found}")
        with pytest.raises(ConfigError) as err:
            check_output_dir(str(folder), "out", stage)
        assert str(err.value) == refused("output folder", folder, problem)
        with pytest.raises(sio.OutputError) as err, sio.atomic_dir(folder, stage=stage) as tmp:
            (tmp / "new.txt").write_text("never")
        assert str(err.value) == f"cannot write {folder}: {problem}"
        assert state(Path(base)) == before


# ---------------------------------------------------------------- generate's data file
def _text(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def _zip(path: Path, entries: dict[str, bytes]) -> Path:
    with zipfile.ZipFile(path, "w") as zf:
        for name, content in entries.items():
            zf.writestr(name, content)
    return path


def _meta_npz(path: Path, meta: str) -> Path:
    sio.save_npz(path, {"xf": np.zeros((1, 2, 4)), "meta": np.array(meta)})
    return path


NOT_DATA = [
    ("notes.txt", lambda p: _text(p, "someone's notes"),
     "it is not a readable .npz file: File is not a zip file"),
    ("other.zip", lambda p: _zip(p, {"report.txt": b"x"}), "it has no meta entry"),
    ("old.npz", lambda p: _meta_npz(p, json.dumps({"schema_version": 0})),
     "its meta has schema_version 0, not 1"),
    ("plain.npz", lambda p: _meta_npz(p, "[]"), "its meta has schema_version None, not 1"),
]


@pytest.mark.parametrize("name, make, problem", NOT_DATA, ids=[c[0] for c in NOT_DATA])
def test_generate_refuses_to_replace_a_file_that_is_not_a_data_file(tmp_path, name, make,
                                                                    problem):
    path = make(tmp_path / name)
    before = state(tmp_path)
    with pytest.raises(ConfigError) as err:
        cli.preflight("generate", SCHEMAS["generate"], ["data.n=5", f"data.out={path}"])
    assert str(err.value) == (
        f"data.out={str(path)!r}: expected a new path or an earlier data file of this project "
        f"({problem}); remove it yourself or choose another data.out")
    assert state(tmp_path) == before


def test_generate_replaces_an_earlier_data_file_and_writes_a_new_one(tmp_path, interactions_file):
    old = tmp_path / "old.npz"
    old.write_bytes(interactions_file.read_bytes())
    for path in (old, tmp_path / "new.npz"):
        cli.preflight("generate", SCHEMAS["generate"], ["data.n=5", f"data.out={path}"])


@pytest.mark.slow
def test_generate_over_someones_file_exits_2_and_keeps_it(tmp_path):
    notes = tmp_path / "notes.txt"
    notes.write_text("someone's notes")
    res = bad.stage("generate", "data.n=5", "data.length=2", f"data.out={notes}", cwd=tmp_path)
    bad.assert_one_line(res, "generate", (
        f"data.out={str(notes)!r}: expected a new path or an earlier data file of this project "
        "(it is not a readable .npz file: File is not a zip file); remove it yourself or "
        "choose another data.out"))
    assert state(tmp_path) == {"notes.txt": b"someone's notes"}


@pytest.mark.parametrize("out", ["/", ".", "$HOME"])
def test_generate_refuses_a_protected_folder_as_its_file(places, out):
    """A file output cannot be a folder at all, so the protected folders are refused by the
    rule that was already there."""
    _, home = places
    out = str(home) if out == "$HOME" else out
    with pytest.raises(ConfigError) as err:
        cli.preflight("generate", SCHEMAS["generate"], ["data.n=5", f"data.out={out}"])
    assert str(err.value) == (f"data.out={out!r}: expected a writable output path (it exists "
                              "and is not a regular file)")
