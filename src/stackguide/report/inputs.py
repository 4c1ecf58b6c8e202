"""The report's config and the stage outputs it reads (tables, metrics/, runs/), loaded once."""

from __future__ import annotations

import itertools
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from stackguide.base.errors import require
from stackguide.base.io import check_output
from stackguide.base.settings import load_settings
from stackguide.sim.world import World

LEARNERS = ("koopman", "nn", "dmd", "edmdc")
PAPER_RS, GEODESIC_RS = "random_starts", "random_starts_geodesic"
LEAD_RS, LEAD_PAPER_LIKE = "random_starts_lead", "random_starts_lead_paper_like"
NO_GUIDANCE, ROBUST, ROBUST_LEAD = "no_guidance", "robustness", "robustness_lead"
STUDIES = (PAPER_RS, GEODESIC_RS, NO_GUIDANCE, ROBUST, LEAD_RS, LEAD_PAPER_LIKE, ROBUST_LEAD)
CLUTTERED = "cluttered"  # runs/cluttered/: our cluttered world's bounds and lead studies
CLUTTERED_STUDIES = (LEAD_RS, LEAD_PAPER_LIKE)
MULTI_FOLLOWER = "multi_follower"  # runs/multi_follower/: one leader and groups of k followers
PEER = "peer_mppi"  # runs/peer_mppi/<kind>/k<K>/: the MPPI peer per start set and samples K
PEER_KINDS = ("hard", "paper_like")
TRAJECTORY_STUDIES = (PAPER_RS, NO_GUIDANCE, LEAD_RS)  # the ones it measures
LEADERS = ("paper", "geodesic", "lead")


@dataclass
class GifConfig:
    planner: str = "koopman"
    start: str = "A"


@dataclass
class ReportConfig:
    """Stage `report` (conf/report.yaml): where the inputs are and what to show."""

    world: World = field(default_factory=World)
    profile: str = "full"
    tables: str = "reports/tables"
    metrics: str = "metrics"
    runs: str = "runs"
    planners: list[str] = field(default_factory=lambda: [*LEARNERS, "model_based"])
    starts: list[str] = field(default_factory=lambda: ["A", "B", "C"])
    # leader problems (conf/leader/<name>): the paper's first (judged against its claims), then
    # ours: geodesic (the target term along the shortest free path) and lead (the headline)
    leaders: list[str] = field(default_factory=lambda: list(LEADERS))
    detail_start: str = "C"  # the paper's Fig. 5 start
    speedup_rule: float = 0.5  # Koopman's median planning time at most this x the baseline's
    gif: GifConfig = field(default_factory=GifConfig)
    out: str = "reports"

    def validate(self) -> None:
        self.world.check()
        require(self.detail_start in self.starts, "detail_start", self.detail_start,
                f"one of starts={list(self.starts)}")
        require(0 < self.speedup_rule <= 1, "speedup_rule", self.speedup_rule, "in (0, 1]")
        require("koopman" in self.planners and "model_based" in self.planners, "planners",
                list(self.planners), "a list including koopman and model_based")
        require(len(self.leaders) >= 1 and self.leaders[0] == "paper"
                and set(LEADERS) <= set(self.leaders), "leaders", list(self.leaders),
                f"a list starting with paper (the paper's leader problem) and holding "
                f"{', '.join(LEADERS)}")
        check_output(str(Path(self.out) / "study.md"), "out")


@dataclass
class Inputs:
    """Everything the report reads, loaded once."""

    table1: pd.DataFrame
    spectrum: pd.DataFrame
    steps: pd.DataFrame  # evaluate: per learner, n, k over seeds
    per_model: pd.DataFrame  # evaluate: one row per model
    single: pd.DataFrame  # evaluate: one trajectory step by step
    # leader -> (planner, start) -> {"summary": dict, "traj": dict of arrays, "settings": dict}
    guide: dict
    # name -> {"summary", "results": DataFrame, "settings": dict, "traj": arrays or None}
    studies: dict
    ablation: pd.DataFrame
    bounds: dict  # world label -> learner -> its calibration.json (stage calibrate)
    cluttered: dict  # name -> {"results": DataFrame, "settings": dict}: runs/cluttered/<name>
    bench: dict  # stage bench: metrics/bench.json (stackguide.bench.timing.summarize)
    bench_steps: pd.DataFrame  # stage bench: one row per timed step (metrics/bench_steps.csv)
    # stage multi_follower: {"summary", "results": DataFrame, "settings": dict, "traj": arrays}
    multi_follower: dict
    # stage peer_mppi: start kind -> K -> {"summary", "results": DataFrame, "settings": dict}
    peer: dict

    @property
    def n_max(self) -> int:
        """The largest data size N of the evaluated models (the claims and Fig. 3 judge it)."""
        return int(self.per_model.n.max())

    @classmethod
    def load(cls, cfg: ReportConfig) -> Inputs:
        tables, metrics, runs = Path(cfg.tables), Path(cfg.metrics), Path(cfg.runs)
        guide: dict = {leader: {} for leader in cfg.leaders}
        for leader, planner, start in itertools.product(cfg.leaders, cfg.planners, cfg.starts):
            folder = runs / "guide" / planner / leader / start
            guide[leader][(planner, start)] = {
                "summary": json.loads((folder / "summary.json").read_text()),
                "traj": _load_npz(folder / "trajectory.npz"),
                "settings": load_settings(folder)}
        studies = {name: {"summary": pd.read_csv(runs / name / "summary.csv"),
                          "results": pd.read_csv(runs / name / "results.csv"),
                          "settings": load_settings(runs / name),
                          "traj": (_load_npz(runs / name / "trajectories.npz")
                                   if name in TRAJECTORY_STUDIES else None)}
                   for name in STUDIES}
        return cls(pd.read_csv(tables / "table1.csv"), pd.read_csv(tables / "spectrum.csv"),
                   pd.read_csv(metrics / "prediction_steps.csv"),
                   pd.read_csv(metrics / "prediction_models.csv"),
                   pd.read_csv(metrics / "prediction_single.csv"), guide, studies,
                   pd.read_csv(metrics / "ablation.csv"),
                   {world: {learner: json.loads((folder / "calibrate" / learner
                                                 / "calibration.json").read_text())
                            for learner in cfg.planners if learner in LEARNERS}
                    for world, folder in (("paper world", runs),
                                          ("cluttered world", runs / CLUTTERED))},
                   {name: {"results": pd.read_csv(runs / CLUTTERED / name / "results.csv"),
                           "settings": load_settings(runs / CLUTTERED / name)}
                    for name in CLUTTERED_STUDIES},
                   json.loads((metrics / "bench.json").read_text()),
                   pd.read_csv(metrics / "bench_steps.csv"),
                   {"summary": pd.read_csv(runs / MULTI_FOLLOWER / "summary.csv"),
                    "results": pd.read_csv(runs / MULTI_FOLLOWER / "results.csv"),
                    "settings": load_settings(runs / MULTI_FOLLOWER),
                    "traj": _load_npz(runs / MULTI_FOLLOWER / "trajectories.npz")},
                   {kind: _peer_cells(runs / PEER / kind) for kind in PEER_KINDS})


def _peer_cells(folder: Path) -> dict:
    """K -> the study at ``folder``/k<K> (its summary, results and settings), K ascending;
    FileNotFoundError naming the folder when it holds none."""
    cells = {int(sub.name[1:]): {"summary": pd.read_csv(sub / "summary.csv"),
                                 "results": pd.read_csv(sub / "results.csv"),
                                 "settings": load_settings(sub)}
             for sub in folder.glob("k*") if sub.name[1:].isdigit()}
    if not cells:
        raise FileNotFoundError(f"{folder}: no study k<K> of the MPPI peer (stage peer_mppi)")
    return dict(sorted(cells.items()))


def _load_npz(path: Path) -> dict:
    with np.load(path) as z:
        return {k: z[k] for k in z.files}
