"""Build time of the jit-compiled planners on a cold jit cache (casadi's jit runs the compiler)
against a warm one (the compiled solver loaded from the cache), in one run on this machine.

    python benchmarks/bench_jit_cache.py [--skip-guide]

1. Builds. Each shipped jit planner that needs no trained model, ``model_based``
   (conf/planner/model_based.yaml, fatrop) and ``dmd`` (conf/planner/dmd.yaml, sqp_qpoases, on
   a DMD fitted here to 400 generated trajectories), built by ``make_planner`` twice in this
   process against a new, empty cache folder: cold, then warm; cold / warm is the ratio.
2. Start-up. ``stages/guide.py planner=model_based start=A`` run twice as a new process, cold
   then warm cache: seconds from launch to the progress bar "guide:" (the first planning step),
   and the stage's own build time (``build_seconds`` of summary.json). Outputs, the MLflow store
   and the cache live in a temporary folder. The load average is printed before and after.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from stackguide import models
from stackguide.control import jit_cache
from stackguide.control.planners import LeaderSpec, make_planner
from stackguide.data.config import LeaderDataConfig
from stackguide.data.trajectories import trajectories as datamod
from stackguide.sim.follower import FollowerCost
from stackguide.sim.world import World

sys.path.insert(0, str(Path(__file__).parent))
from bench_planners import ROOT, planner_config

BAR = re.compile(rb"(^|[\r\n])guide:")


def dmd_model():
    world = World()
    leader = LeaderDataConfig().generator(world)
    data = datamod.generate(world, FollowerCost(), 400, 30, 0, leader, 0.5, 2.0, progress=False)
    train, test = datamod.split(data, data.n, seed=0)
    model = models.create("dmd", {})
    model.fit(data.subset(train), data.subset(test), seed=0, progress=False)
    return model


def build_seconds(name: str, model) -> tuple[float, bool]:
    start = time.perf_counter()
    planner = make_planner(planner_config(name), World(), LeaderSpec(), FollowerCost(), model)
    return time.perf_counter() - start, planner.solver.cache_hit


def builds(folder: Path) -> None:
    print("\n| planner | cold build s | warm build s | cold / warm |\n|---|---|---|---|")
    for name, model in (("model_based", None), ("dmd", dmd_model())):
        os.environ[jit_cache.CACHE_ENV] = str(folder / name)
        (cold, cold_hit), (warm, warm_hit) = build_seconds(name, model), build_seconds(name, model)
        assert not cold_hit and warm_hit, "expected a miss, then a hit"
        print(f"| {name} | {cold:.2f} | {warm:.3f} | {cold / warm:.0f} |")


def guide_start(folder: Path, label: str) -> tuple[float, float]:
    """Seconds from launch to the progress bar, and the stage's build_seconds."""
    out = folder / f"out-{label}"
    env = {**os.environ, jit_cache.CACHE_ENV: str(folder / "guide-cache"),
           "MLFLOW_TRACKING_URI": f"sqlite:///{folder / 'mlflow.db'}",
           "STACKGUIDE_ARTIFACT_ROOT": str(folder / "mlartifacts")}
    start = time.perf_counter()
    proc = subprocess.Popen([sys.executable, str(ROOT / "stages" / "guide.py"),
                             "planner=model_based", "start=A", f"out={out}"], cwd=folder,
                            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    seen, to_bar = b"", None
    while chunk := os.read(proc.stderr.fileno(), 4096):
        seen += chunk
        if to_bar is None and BAR.search(seen):
            to_bar = time.perf_counter() - start
    if proc.wait() != 0 or to_bar is None:
        raise RuntimeError(f"guide failed:\n{seen.decode(errors='replace')[-2000:]}")
    return to_bar, json.loads((out / "summary.json").read_text())["build_seconds"]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--skip-guide", action="store_true", help="time the builds only")
    args = ap.parse_args()
    print(f"load average before: {os.getloadavg()}, cores: {os.cpu_count()}")
    with tempfile.TemporaryDirectory(prefix="bench-jit-cache-") as tmp:
        builds(Path(tmp))
        if not args.skip_guide:
            print("\n`python stages/guide.py planner=model_based start=A`, a new process each:\n")
            print("| cache | launch to first step s | of which the planner's build s |")
            print("|---|---|---|")
            for label in ("cold", "warm"):
                to_bar, build = guide_start(Path(tmp), label)
                print(f"| {label} | {to_bar:.2f} | {build:.2f} |")
    print(f"\nload average after: {os.getloadavg()}")


if __name__ == "__main__":
    main()
