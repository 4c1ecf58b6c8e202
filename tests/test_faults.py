"""Faults: kills at any moment leave no output a later stage could take for a good one, MLflow
runs never stay RUNNING, and failed writes fail cleanly."""

import errno
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import mlflow
import numpy as np
import pytest

from stackguide import io as sio

ROOT = Path(__file__).resolve().parents[1]


def start_generate(tmp_path, out, n):
    return subprocess.Popen(
        [sys.executable, str(ROOT / "stages" / "generate.py"), f"data.n={n}", f"data.out={out}"],
        cwd=tmp_path, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True)


def wait_for(proc, marker, timeout=60.0):
    """Read the child's stderr until marker appears (the stage is past start-up)."""
    seen, start = "", time.time()
    while marker not in seen:
        ch = proc.stderr.read(1)
        if not ch or time.time() - start > timeout:
            raise AssertionError(f"{marker!r} never appeared: {seen[-500:]}")
        seen += ch


def runs(tmp_path):
    mlflow.set_tracking_uri(os.environ["MLFLOW_TRACKING_URI"])
    return mlflow.search_runs(experiment_names=["generate"], order_by=["start_time ASC"])


@pytest.mark.slow
@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_interrupted_generate_writes_nothing_and_ends_its_run_killed(tmp_path, sig, code):
    out = tmp_path / "data" / "d.npz"
    proc = start_generate(tmp_path, out, 300_000)
    wait_for(proc, "generate:")
    proc.send_signal(sig)
    rest = proc.communicate(timeout=60)[1]
    assert proc.returncode == code, rest
    assert "outputs not written" in rest.strip().splitlines()[-1]
    assert not (tmp_path / "data").exists()
    assert list(runs(tmp_path)["status"]) == ["KILLED"]


@pytest.mark.slow
def test_sigkill_leaves_no_output_and_the_next_run_marks_the_stale_run_killed(tmp_path):
    out = tmp_path / "d.npz"
    out.write_bytes(b"previous good output")
    proc = start_generate(tmp_path, out, 300_000)
    wait_for(proc, "generate:")
    proc.kill()
    proc.wait(timeout=30)
    assert out.read_bytes() == b"previous good output"
    assert list(runs(tmp_path)["status"]) == ["RUNNING"]
    again = start_generate(tmp_path, out, 30)
    assert again.wait(timeout=120) == 0, again.stderr.read()
    assert list(runs(tmp_path)["status"]) == ["KILLED", "FINISHED"]
    assert out.read_bytes() != b"previous good output"


def test_atomic_write_failure_keeps_the_old_file(tmp_path, monkeypatch):
    target = tmp_path / "d.npz"
    target.write_bytes(b"old")

    def disk_full(*args, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(sio.zipfile.ZipFile, "writestr", disk_full)
    with pytest.raises(sio.OutputError, match=r"cannot write .*d\.npz: No space left on device"):
        sio.save_npz(target, {"a": np.zeros(3)})
    assert target.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["d.npz"]  # no temporary file left


def test_exception_inside_an_atomic_block_leaves_no_trace(tmp_path):
    with pytest.raises(RuntimeError), sio.atomic_path(tmp_path / "x.json") as tmp:
        tmp.write_text("half")
        raise RuntimeError("boom")
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(KeyboardInterrupt), sio.atomic_dir(tmp_path / "model") as tmp:
        (tmp / "w").write_text("half")
        raise KeyboardInterrupt
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("out, message", [
    ("/dev/full", "data.out='/dev/full': expected a writable output path (it exists and is "
                  "not a regular file)"),
    ("{tmp}/plain.txt/d.npz", "data.out='{tmp}/plain.txt/d.npz': expected a writable output "
                              "path ({tmp}/plain.txt is not a folder)"),
    ("{tmp}", "data.out='{tmp}': expected a writable output path (it exists and is not a "
              "regular file)"),
])
def test_generate_fails_cleanly_on_unwritable_outputs(tmp_path, out, message):
    (tmp_path / "plain.txt").write_text("a regular file, not a folder")
    out = out.format(tmp=tmp_path)
    res = subprocess.run([sys.executable, str(ROOT / "stages" / "generate.py"), "data.n=20",
                          "data.length=2", f"data.out={out}"], cwd=tmp_path,
                         capture_output=True, text=True)
    assert res.returncode == 2, res.stderr
    last = res.stderr.strip().splitlines()[-1]
    assert last.startswith("error: generate: ") and message.format(tmp=tmp_path) in last, last
    assert Path("/dev/full").is_char_device()
    assert (tmp_path / "plain.txt").read_text() == "a regular file, not a folder"
    assert not (tmp_path / "mlflow.db").exists()  # rejected before any work or tracking
