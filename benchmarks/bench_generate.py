"""Full data set (N = 10000, S = 30) wall time and peak memory, against the authors' method.

    python benchmarks/bench_generate.py [--n 10000] [--length 30]

Runs the real `generate` stage in a child process (to a temporary file) and reports its wall
time, the in-stage generation time it logs, and the child's peak resident memory. The baseline
is the authors' per-call SLSQP multistart timed here on a few states, times the N x S calls a
data set needs.
"""

import argparse
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from bench_best_response import states
from common import slsqp_multistart

from stackguide.sim.follower import FollowerCost
from stackguide.sim.world import World

ROOT = Path(__file__).resolve().parents[1]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=10000)
    ap.add_argument("--length", type=int, default=30)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "interactions.npz"
        env_uri = f"sqlite:///{Path(tmp) / 'mlflow.db'}"
        start = time.perf_counter()
        res = subprocess.run(
            [sys.executable, str(ROOT / "stages" / "generate.py"), f"data.n={args.n}",
             f"data.length={args.length}", f"data.out={out}"],
            capture_output=True, text=True,
            env={"MLFLOW_TRACKING_URI": env_uri, "STACKGUIDE_ARTIFACT_ROOT": tmp,
                 "PATH": "/usr/bin:/bin"})
        wall = time.perf_counter() - start
        if res.returncode:
            sys.exit(res.stderr)
        peak_mb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
        logged = [line for line in res.stderr.splitlines() if "wrote" in line]
        print(f"generate stage N={args.n} S={args.length}: {wall:.1f} s wall (process start "
              f"included), peak RSS {peak_mb:.0f} MB, file {out.stat().st_size / 1e6:.1f} MB")
        print(logged[-1].split("] ", 1)[-1])
    world, cost = World(), FollowerCost()
    xf, xl = states(world, 3, np.random.default_rng(1))
    t = time.perf_counter()
    for i in range(3):
        slsqp_multistart(world, cost, xf[i], xl[i])
    per_call = (time.perf_counter() - t) / 3
    baseline = per_call * args.n * args.length
    print(f"authors' method: {per_call:.3f} s per best response x {args.n * args.length} calls "
          f"= {baseline / 3600:.1f} core-hours")
    print(f"ratio baseline / ours (stage wall time): {baseline / wall:,.0f}x  (target: <= 60 s)")


if __name__ == "__main__":
    main()
