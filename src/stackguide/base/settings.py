"""The resolved settings an output carries: ``<out>/config.json`` beside the files of a guide
run or a study, so the report takes every setting it prints (steps, radii, start sets, seeds,
conditions, horizons) from the outputs it reports on, never from ``conf/`` or typed-in numbers.

The file is the stage's validated config as JSON (``dataclasses.asdict``), without the keys that
do not change what the stage computes (``out``, ``workers``), the model of a planner that has
none, and the lead planner's and the MPPI peer's knobs for a leader problem that does not use
them.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

from stackguide.base.io import json_text

SETTINGS_FILE = "config.json"


def drop_unused_leader_knobs(leader: dict) -> None:
    """Remove from a leader problem's settings (a LeaderSpec as a dict, in place) the knobs of
    the planners it does not use: ``lead`` unless it is the lead planner or the MPPI peer,
    ``mppi`` unless it is the MPPI peer."""
    if leader.get("problem") not in ("lead", "mppi"):
        leader.pop("lead", None)
    if leader.get("problem") != "mppi":
        leader.pop("mppi", None)


def guide_settings(cfg: Any) -> dict:
    """The settings of one `guide` run (a ``GuideConfig``) as a JSON-ready dict."""
    record = dataclasses.asdict(cfg)
    record.pop("out", None)
    if cfg.planner.kind != "learned":
        record.pop("model", None)
    # the followers' starts: ``follower`` or ``followers``, whichever the run used; the group
    # terms only where a group is guided
    record["start"].pop("follower" if cfg.start.followers is not None else "followers")
    if not cfg.start.group:
        record.pop("group")
        record["guidance"].pop("steps_per_follower")
    drop_unused_leader_knobs(record["leader"])
    return record


def study_settings(cfg: Any) -> dict:
    """The settings of one study (an ``analysis.study_config.StudyConfig``) as a JSON-ready
    dict: name, world, follower, leader, planners, starts, spread, conditions, models,
    guidance, seed; the keys of groups (``group``, ``starts.min_apart``, each condition's
    ``followers``, ``guidance.steps_per_follower``) only for start sets of groups."""
    record = dataclasses.asdict(cfg)
    for key in ("out", "workers"):
        record.pop(key, None)
    if record["starts"]["kind"] != "group":  # the keys of groups only where a group is guided
        record.pop("group")
        record["starts"].pop("min_apart")
        record["guidance"].pop("steps_per_follower")
        for condition in record["conditions"]:
            condition.pop("followers")
    drop_unused_leader_knobs(record["leader"])
    return record


def settings_text(settings: dict) -> str:
    """The JSON text of ``settings`` (``io.json_text``: key-sorted, indented, strict)."""
    return json_text(settings)


def load_settings(folder: str | Path) -> dict:
    """The settings written beside an output folder's files (FileNotFoundError if none)."""
    return json.loads((Path(folder) / SETTINGS_FILE).read_text())
