"""Every JSON file we write parses strictly (no NaN, no Infinity): a number that is not finite
is null, "no number" (undefined or unbounded). Checked on the writer with drawn documents and on
the guide stage in worlds where the old files held Infinity or crashed."""

import json
import math
import sys
from pathlib import Path

import forkserver
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stackguide.base.io import json_text

ROOT = Path(__file__).resolve().parents[1]


def strict_loads(text: str):
    """json.loads that refuses NaN, Infinity and -Infinity, as JSON itself does."""
    def refuse(constant):
        raise ValueError(f"not JSON: {constant}")
    return json.loads(text, parse_constant=refuse)


numbers = st.floats(allow_nan=True, allow_infinity=True) | st.integers(-10**6, 10**6)
documents = st.recursive(numbers | st.booleans() | st.none() | st.text(max_size=5),
                         lambda inner: st.lists(inner, max_size=4)
                         | st.dictionaries(st.text(max_size=5), inner, max_size=4),
                         max_leaves=30)


def _expected(node):
    if isinstance(node, dict):
        return {k: _expected(v) for k, v in node.items()}
    if isinstance(node, list):
        return [_expected(v) for v in node]
    return None if isinstance(node, float) and not math.isfinite(node) else node


@settings(max_examples=200, deadline=None)
@given(doc=documents)
def test_any_document_is_written_as_strict_json_with_null_for_no_number(doc):
    assert strict_loads(json_text(doc)) == _expected(doc)


def test_numpy_scalars_are_the_numbers_they_are():
    doc = {"a": np.float64(0.1), "b": np.int64(3), "c": np.float32(np.inf), "d": np.bool_(True)}
    assert strict_loads(json_text(doc)) == {"a": 0.1, "b": 3, "c": None, "d": True}


def _guide(tmp_path, *overrides):
    out = tmp_path / "run"
    res = forkserver.run([sys.executable, str(ROOT / "stages" / "guide.py"), "planner=model_based",
                          "leader=lead", "guidance.max_steps=3", f"out={out}", *overrides],
                         capture_output=True, text=True, cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    return {name: strict_loads((out / name).read_text()) for name in ("summary.json",
                                                                      "config.json")}


@pytest.mark.slow
def test_a_guide_run_without_obstacles_writes_strict_json(tmp_path):
    """No obstacle: the smallest clearance is unbounded, null (it was Infinity)."""
    files = _guide(tmp_path, "world.obstacles=[]", "start=B")
    clearance = [k for k in files["summary.json"] if "clearance" in k]
    assert clearance and all(files["summary.json"][k] is None for k in clearance)


@pytest.mark.slow
def test_a_guide_run_in_a_box_past_ten_metres_plans_toward_its_target(tmp_path):
    """A 20 m box: the lead planner's field covers it (it raised IndexError past 10 m), and the
    follower gets nearer the target in three steps."""
    files = _guide(tmp_path, "world.upper=20", "world.target=[15,15]", "start.name=far",
                   "start.leader=[11,11,0.7]", "start.follower=[10.5,10.5,0.7]")
    summary = files["summary.json"]
    assert summary["steps"] == 3 and files["config.json"]["world"]["upper"] == 20.0
    assert summary["final_distance"] < math.dist([10.5, 10.5], [15, 15])
