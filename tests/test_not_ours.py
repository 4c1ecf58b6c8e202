"""No stage touches what it did not write itself.

Nothing is written inside a folder output of any stage (a model folder, a guide run, a study),
whichever write helper and path lead there; a folder output is replaced only if it holds no
file but those its marker lists; the tracking store is never someone else's SQLite database.
Each refusal is one line naming the path, exit 2, and leaves everything as it was.
"""

import fcntl
import json
import os
import shutil
import sqlite3
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import forkserver
import numpy as np
import pytest
import test_bad_input as bad
from hypothesis import given, settings
from hypothesis import strategies as st
from planning_helpers import FIT_DATA, dmd_model
from test_output_safety import (
    FILES,
    SCHEMAS,
    base_args,
    refused,
    schemas,  # noqa: F401  (autouse: the stages' schemas)
    state,
)

from stackguide.base import io as sio
from stackguide.base.errors import ConfigError
from stackguide.base.io import MARKER
from stackguide.pipeline import cli, tracking


def inside(folder: Path, stage: str) -> str:
    return (f"{folder.resolve()} is an output of stage {stage}, nothing may be written inside "
            "it; choose a path outside it")


def not_written(stage: str, names: str) -> str:
    return f"it holds files stage {stage} did not write: {names}; move them or choose another out"


def write_output(out: Path, stage: str, *names: str) -> Path:
    """A folder output of ``stage`` as atomic_dir writes it, holding the files ``names``."""
    with sio.atomic_dir(out, stage=stage) as tmp:
        for name in names:
            (tmp / name).parent.mkdir(parents=True, exist_ok=True)
            (tmp / name).write_text(f"{name} as {stage} wrote it\n")
    return out


def preflight(stage: str, data: Path, out: Path) -> None:
    args, _ = base_args(stage, data)
    cli.preflight(stage, SCHEMAS[stage], [*args, f"out={out}"])


# ---------------------------------------------------------------- inside another's output
@pytest.fixture()
def outputs(tmp_path):
    """A model folder (train's output) and a guide run, as the stages write them, and a link
    to each (to-model, to-run)."""
    model = tmp_path / "model"
    dmd_model().save(model, **FIT_DATA)
    run = write_output(tmp_path / "run", "guide", "summary.json")
    for folder in (model, run):
        (tmp_path / f"to-{folder.name}").symlink_to(folder)
    return {"train": model, "guide": run}


def _write_files(path: Path) -> None:
    with sio.atomic_files(path.parent) as tmp:
        (tmp / path.name).write_text("never")


def _write_dir(path: Path) -> None:
    with sio.atomic_dir(path, stage="no_guidance") as tmp:
        (tmp / "x").write_text("never")


# each writer, and the path its refusal names
WRITERS = {
    "write_text": (lambda p: sio.write_text(p, "never"), lambda p: p),
    "write_json": (lambda p: sio.write_json(p, {"never": 1}), lambda p: p),
    "save_npz": (lambda p: sio.save_npz(p, {"a": np.zeros(2)}), lambda p: p),
    "atomic_files": (_write_files, lambda p: p.parent),
    "atomic_dir": (_write_dir, lambda p: p),
}


@pytest.mark.parametrize("where", ["{out}/x.json", "{out}/new/deeper/x.json", "{link}/x.json"])
@pytest.mark.parametrize("stage", ["train", "guide"])
@pytest.mark.parametrize("writer", sorted(WRITERS))
def test_nothing_is_written_inside_a_folder_output(tmp_path, outputs, writer, stage, where):
    out = outputs[stage]
    path = Path(where.format(out=out, link=tmp_path / f"to-{out.name}"))
    write, named = WRITERS[writer]
    before = state(tmp_path)
    with pytest.raises(sio.OutputError) as err:
        write(path)
    assert str(err.value) == f"cannot write {named(path)}: {inside(out, stage)}"
    assert state(tmp_path) == before


def test_a_path_that_only_reads_as_inside_an_output_is_written(tmp_path, outputs):
    """`model/../x` lies beside the model folder, not in it."""
    sio.write_json(outputs["train"] / ".." / "x.json", {})
    write_output(outputs["train"] / ".." / "new-run", "guide", "summary.json")
    assert (tmp_path / "x.json").is_file() and (tmp_path / "new-run" / "summary.json").is_file()


def test_a_folder_that_becomes_an_output_during_the_write_is_not_written_into(tmp_path):
    """The check again just before the rename: here the parent became a model folder."""
    parent = tmp_path / "p"
    with pytest.raises(sio.OutputError) as err, sio.atomic_dir(parent / "run",
                                                               stage="guide") as tmp:
        (tmp / "summary.json").write_text("{}\n")
        (parent / MARKER).write_bytes(sio.marker_bytes("train", []))
    assert str(err.value) == f"cannot write {parent / 'run'}: {inside(parent, 'train')}"
    assert state(tmp_path) == {"p": "folder", f"p/{MARKER}": sio.marker_bytes("train", [])}


@pytest.mark.parametrize("stage, out, marked", [
    ("guide", "model/run", "train"),
    ("guide", "run/sub/run", "guide"),
    ("train", "run/model", "guide"),
    ("no_guidance", "to-model/study", "train"),
])
def test_a_folder_stage_refuses_an_out_inside_a_folder_output(tmp_path, interactions_file,
                                                               outputs, stage, out, marked):
    out = tmp_path / out
    before = state(tmp_path)
    with pytest.raises(ConfigError) as err:
        preflight(stage, interactions_file, out)
    what = base_args(stage)[1]
    assert str(err.value) == refused(what, out, inside(outputs[marked], marked))
    assert state(tmp_path) == before


def test_a_file_output_inside_a_folder_output_is_refused_by_its_check(tmp_path, outputs):
    out = outputs["train"] / "d.npz"
    with pytest.raises(ConfigError) as err:
        cli.preflight("generate", SCHEMAS["generate"], ["data.n=5", f"data.out={out}"])
    assert str(err.value) == (f"data.out={str(out)!r}: expected a writable output path "
                              f"({inside(outputs['train'], 'train')})")
    assert sio.output_problem(tmp_path / "to-run" / "a" / "b.json") == inside(outputs["guide"],
                                                                               "guide")


def test_guide_into_a_model_folder_exits_2_and_writes_nothing(tmp_path, outputs):
    before = state(tmp_path)
    out = outputs["train"] / "run"
    res = bad.stage("guide", "planner=model_based", "start=C", f"out={out}", cwd=tmp_path)
    bad.assert_one_line(res, "guide", refused("output folder", out,
                                              inside(outputs["train"], "train")))
    assert state(tmp_path) == before  # no run, no MLflow store


# ---------------------------------------------------------------- files the stage did not write
def test_the_marker_lists_the_files_the_stage_wrote_sorted(tmp_path):
    out = write_output(tmp_path / "run", "guide", "z.txt", "sub/b.txt", "a.txt")
    assert json.loads((out / MARKER).read_text()) == {
        "files": ["a.txt", "sub/b.txt", "z.txt"], "stage": "guide"}
    assert (out / MARKER).read_bytes() == sio.marker_bytes("guide", ["z.txt", "sub/b.txt",
                                                                     "a.txt"])


def _link_to_elsewhere(out: Path) -> None:
    (out.parent / "elsewhere").mkdir()
    (out / "data").symlink_to(out.parent / "elsewhere")


EXTRAS = [  # what a user added, and how the refusal names it
    (lambda out: (out / "notes.txt").write_text("someone's notes"), "notes.txt"),
    (lambda out: (out / "sub").mkdir() or (out / "sub" / "d.bin").write_bytes(b"\0"),
     "sub/d.bin"),
    (_link_to_elsewhere, "data"),
    (lambda out: [(out / f"n{i}.txt").write_text("") for i in range(5)],
     "n0.txt, n1.txt, n2.txt and 2 more"),
]


@pytest.mark.parametrize("add, names", EXTRAS, ids=[e[1] for e in EXTRAS])
@pytest.mark.parametrize("stage", ["guide", "train", "no_guidance"])
def test_files_the_stage_did_not_write_are_named_and_kept(tmp_path, interactions_file, stage,
                                                          add, names):
    out = tmp_path / "out"
    if stage == "train":
        dmd_model().save(out, **FIT_DATA)
    else:
        write_output(out, stage, "summary.json", "trajectory.npz")
    add(out)
    before = state(tmp_path)
    problem = not_written(stage, names)
    assert sio.output_dir_problem(out, stage) == problem
    with pytest.raises(ConfigError) as err:
        preflight(stage, interactions_file, out)
    assert str(err.value) == refused(base_args(stage)[1], out, problem)
    with pytest.raises(sio.OutputError) as err, sio.atomic_dir(out, stage=stage) as tmp:
        (tmp / "summary.json").write_text("never")
    assert str(err.value) == f"cannot write {out}: {problem}"
    assert state(tmp_path) == before


def test_a_file_added_while_the_stage_writes_is_kept(tmp_path):
    out = write_output(tmp_path / "run", "guide", "summary.json")
    with pytest.raises(sio.OutputError) as err, sio.atomic_dir(out, stage="guide") as tmp:
        (tmp / "summary.json").write_text("never")
        (out / "notes.txt").write_text("made meanwhile")
    assert str(err.value) == f"cannot write {out}: {not_written('guide', 'notes.txt')}"
    assert (out / "notes.txt").read_text() == "made meanwhile"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


def test_an_output_holding_only_some_of_its_files_is_replaced(tmp_path):
    out = write_output(tmp_path / "run", "guide", "summary.json", "sub/trajectory.npz")
    (out / "sub" / "trajectory.npz").unlink()
    write_output(out, "guide", "summary.json")
    assert state(tmp_path) == {"run": "folder", f"run/{MARKER}": sio.marker_bytes(
        "guide", ["summary.json"]), "run/summary.json": b"summary.json as guide wrote it\n"}


def test_a_marker_of_an_older_version_replaces_nothing_but_itself(tmp_path):
    """An older version's marker ({"stage": ...}, no list) cannot tell the stage's files from
    anyone else's: its folder is replaced only if it holds nothing else."""
    out = tmp_path / "run"
    out.mkdir()
    (out / MARKER).write_text('{"stage": "guide"}\n')
    (out / "summary.json").write_text("{}\n")
    before = state(tmp_path)
    assert sio.output_dir_problem(out, "guide") == (
        f"its {MARKER} is from an older version and lists no files, so what stage guide wrote "
        "cannot be told from anything else it holds (summary.json); remove it yourself or "
        "choose another out")
    with pytest.raises(sio.OutputError), sio.atomic_dir(out, stage="guide") as tmp:
        (tmp / "summary.json").write_text("never")
    assert state(tmp_path) == before
    (out / "summary.json").unlink()
    write_output(out, "guide", "summary.json")
    assert (out / MARKER).read_bytes() == sio.marker_bytes("guide", ["summary.json"])


@settings(max_examples=60, deadline=None)
@given(files=FILES.filter(bool), data=st.data())
def test_an_own_output_is_replaced_only_if_the_marker_lists_all_it_holds(files, data):
    listed = data.draw(st.sets(st.sampled_from(sorted(files))))
    with tempfile.TemporaryDirectory() as base:
        folder = Path(base) / "out"
        for name, content in files.items():
            (folder / name).parent.mkdir(parents=True, exist_ok=True)
            (folder / name).write_bytes(content)
        (folder / MARKER).write_bytes(sio.marker_bytes("guide", listed))
        foreign = sorted(set(files) - listed)
        problem = sio.output_dir_problem(folder, "guide")
        if not foreign:
            assert problem is None
            return
        assert problem == not_written("guide", sio.name_few(foreign))
        before = state(Path(base))
        with pytest.raises(sio.OutputError), sio.atomic_dir(folder, stage="guide") as tmp:
            (tmp / "new.txt").write_text("never")
        assert state(Path(base)) == before


def test_guide_rerun_into_a_run_with_someones_notes_exits_2_and_keeps_them(tmp_path):
    out = write_output(tmp_path / "run", "guide", "summary.json")
    (out / "notes.txt").write_text("someone's notes")
    before = state(tmp_path)
    res = bad.stage("guide", "planner=model_based", "start=C", f"out={out}", cwd=tmp_path)
    bad.assert_one_line(res, "guide", refused("output folder", out,
                                              not_written("guide", "notes.txt")))
    assert state(tmp_path) == before


# ---------------------------------------------------------------- someone else's database
def database(path: Path, *tables: str) -> Path:
    with sqlite3.connect(path) as con:
        for table in tables:
            con.execute(f"CREATE TABLE {table} (id INTEGER PRIMARY KEY, name TEXT)")
            con.execute(f"INSERT INTO {table} (name) VALUES ('theirs')")
    con.close()
    return path


def check_store(monkeypatch, db: Path) -> None:
    monkeypatch.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{db}")
    tracking.check_tracking()


def store_refused(db: Path, problem: str) -> str:
    return f"MLFLOW_TRACKING_URI='sqlite:///{db}': {db} {problem}"


@pytest.mark.parametrize("tables, named", [
    (["customers"], "customers"),
    (["orders", "customers", "invoices", "stock"], "customers, invoices, orders and 1 more"),
])
def test_someone_elses_database_is_refused_and_left_as_it_was(tmp_path, monkeypatch, tables,
                                                              named):
    db = database(tmp_path / "their.db", *tables)
    before = state(tmp_path)
    with pytest.raises(ConfigError) as err:
        check_store(monkeypatch, db)
    assert str(err.value) == store_refused(db, f"holds tables MLflow did not create ({named}), "
                                           "so it is not an MLflow store; choose another file")
    assert state(tmp_path) == before  # read only: no journal, no lock file


def test_an_mlflow_store_with_a_table_of_someone_else_is_refused(tmp_path, monkeypatch,
                                                                  mlflow_template):
    db = tmp_path / "mlflow.db"
    shutil.copyfile(mlflow_template, db)
    database(db, "customers")
    with pytest.raises(ConfigError, match=r"holds tables MLflow did not create \(customers\)"):
        check_store(monkeypatch, db)


@pytest.mark.parametrize("content, problem", [
    (b"", "is an empty file, not an MLflow store; remove it or choose another file"),
    (b"someone's notes\n", "cannot be read as an SQLite database (file is not a database)"),
])
def test_an_empty_or_non_sqlite_file_is_refused(tmp_path, monkeypatch, content, problem):
    db = tmp_path / "notes.db"
    db.write_bytes(content)
    with pytest.raises(ConfigError) as err:
        check_store(monkeypatch, db)
    assert str(err.value) == store_refused(db, problem)
    assert state(tmp_path) == {"notes.db": content}


def test_mlflows_own_tables_are_those_of_a_fresh_store(mlflow_template):
    """The set comes from MLflow's models; a store MLflow just made holds exactly those (and
    alembic's version table), none left out, none extra."""
    with sqlite3.connect(f"{mlflow_template.as_uri()}?mode=ro", uri=True) as con:
        made = {r[0] for r in con.execute("SELECT name FROM sqlite_master WHERE type='table'")}
    con.close()
    assert "alembic_version" in made and "experiments" in made
    assert made == {t for t in tracking.mlflow_tables() if not t.startswith("_alembic_tmp_")}


def test_an_mlflow_store_is_accepted_even_with_a_killed_writers_journal(tmp_path, monkeypatch,
                                                                         mlflow_template):
    """A writer killed mid-transaction leaves a journal only a writer may roll back; the check
    reads the names anyway and leaves the journal for MLflow."""
    db = tmp_path / "mlflow.db"
    shutil.copyfile(mlflow_template, db)
    check_store(monkeypatch, db)
    killed = ("import os, sqlite3, sys\n"
              "con = sqlite3.connect(sys.argv[1], isolation_level=None)\n"
              "con.execute('PRAGMA cache_size=1')\n"
              "con.execute('BEGIN')\n"
              "con.execute(\"INSERT INTO alembic_version SELECT hex(randomblob(500)) FROM (WITH "
              "RECURSIVE r(i) AS (SELECT 1 UNION ALL SELECT i + 1 FROM r WHERE i < 2000) "
              "SELECT i FROM r)\")\n"
              "os._exit(9)\n")
    subprocess.run([sys.executable, "-c", killed, str(db)], check=False)
    assert (tmp_path / "mlflow.db-journal").stat().st_size > 0
    before = state(tmp_path)
    check_store(monkeypatch, db)
    assert state(tmp_path) == before


def test_an_empty_file_a_parallel_stage_is_making_a_store_is_waited_for(tmp_path, monkeypatch,
                                                                       mlflow_template):
    """SQLite creates the file empty, then MLflow fills it, under the lock beside it
    (``tracking._open_store``): a check meanwhile waits for the lock instead of refusing."""
    db = tmp_path / "mlflow.db"
    db.touch()
    with open(tmp_path / "mlflow.db.lock", "a") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)

        def create() -> None:
            time.sleep(0.5)
            shutil.copyfile(mlflow_template, db)
            fcntl.flock(lock, fcntl.LOCK_UN)

        maker = threading.Thread(target=create)
        maker.start()
        check_store(monkeypatch, db)
        maker.join()


def test_a_stage_pointed_at_someone_elses_database_exits_2_and_keeps_it(tmp_path):
    db = database(tmp_path / "their.db", "customers")
    before = state(tmp_path)
    env = {**os.environ, "PYTHONPATH": str(bad.ROOT / "src"),
           "MLFLOW_TRACKING_URI": f"sqlite:///{db}"}
    res = forkserver.run([*bad.stage_argv("generate"), "data.n=5", "data.out=d.npz"],
                         cwd=tmp_path, capture_output=True, text=True, env=env, timeout=300)
    bad.assert_one_line(res, "generate", store_refused(
        db, "holds tables MLflow did not create (customers), so it is not an MLflow store; "
        "choose another file"))
    assert state(tmp_path) == before


@pytest.mark.parametrize("marker", [b'{"stage": "study"}\n',
                                    sio.marker_bytes("study", ["results.csv"])],
                         ids=["older version", "listing its files"])
def test_dvcs_gitignore_in_an_output_is_kept_and_does_not_block_the_rerun(tmp_path, marker):
    """`dvc repro` deletes a stage's declared outputs before running it and leaves the folder's
    .gitignore, DVC's own list of its cached outputs (/trajectories.npz): the rerun replaces
    the folder and keeps that file byte for byte. A .gitignore with anything else in it (a
    pattern, a path below the folder) is not DVC's and still blocks the replace."""
    out = tmp_path / "run"
    out.mkdir()
    (out / MARKER).write_bytes(marker)
    (out / ".gitignore").write_bytes(b"/trajectories.npz\n")
    assert sio.output_dir_problem(out, "study") is None
    write_output(out, "study", "results.csv")
    assert (out / ".gitignore").read_bytes() == b"/trajectories.npz\n"
    assert (out / MARKER).read_bytes() == sio.marker_bytes("study", ["results.csv"])
    for theirs in (b"*.log\n", b"/trajectories.npz\n/sub/notes.txt\n", b"/keep!\n"):
        (out / ".gitignore").write_bytes(theirs)
        before = state(tmp_path)
        assert ".gitignore" in sio.output_dir_problem(out, "study")
        with pytest.raises(sio.OutputError), sio.atomic_dir(out, stage="study") as tmp:
            (tmp / "results.csv").write_text("never")
        assert state(tmp_path) == before
