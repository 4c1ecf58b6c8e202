"""The authors' Koopman protocol (koopman_paper, 1000 epochs) per epoch, as the study ran it
before and as it runs it now.

    python benchmarks/bench_koopman_paper.py [--n 10000] [--epochs 30]

The baseline is the preset on one torch thread, evaluated every epoch: a one-job sweep used to
get train.threads // n_jobs = 1 thread, and the preset evaluated the held-out loss and h's scale
(over all training states) each epoch. The shipped run gets both threads (the sweep has one job)
and evaluates every 10 epochs. Both fit the same data in this process (seed 0); the script
prints seconds per epoch, the 1000-epoch extrapolation and the ratio, and checks that the
evaluation interval leaves the trained model unchanged.
"""

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))
sys.path.insert(0, str(Path(__file__).parent))

from bench_train import preset  # noqa: E402

from stackguide import models  # noqa: E402
from stackguide.data import trajectories as datamod  # noqa: E402


def per_epoch(cfg: dict, threads: int, eval_every: int, epochs: int, train, test):
    """Seconds per epoch of fit() (final losses included) and the trained theta."""
    import torch

    torch.set_num_threads(threads)
    cfg = {**cfg, "optim": {**cfg["optim"], "epochs": epochs, "eval_every": eval_every}}
    model = models.create("koopman_paper", cfg)
    start = time.perf_counter()
    model.fit(train, test, seed=0, progress=False)
    return (time.perf_counter() - start) / epochs, model.theta


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=10000)
    ap.add_argument("--data", default=str(ROOT / "data" / "interactions.npz"))
    ap.add_argument("--epochs", type=int, default=30)
    args = ap.parse_args()
    data = datamod.load(args.data)
    tr, te = datamod.split(data, args.n, seed=0)
    train, test = data.subset(tr), data.subset(te)
    cfg = preset("koopman_paper")
    full = cfg["optim"]["epochs"]
    print(f"koopman_paper, N = {args.n} ({len(tr)} training trajectories), {args.epochs} epochs")
    shipped = cfg["optim"]["eval_every"]
    rows = {}
    for label, threads, every in (("before: 1 thread, eval every epoch", 1, 1),
                                  ("1 thread, shipped eval interval", 1, shipped),
                                  ("now: 2 threads, shipped eval interval", 2, shipped)):
        seconds, theta = per_epoch(cfg, threads, every, args.epochs, train, test)
        rows[label] = seconds, theta
        print(f"{label:>40}: {seconds:.3f} s/epoch -> {seconds * full / 60:.1f} min for {full}")
    (before, theta_before), (_, theta_one), (now, _) = rows.values()
    print(f"ratio before / now: {before / now:.2f}x")
    print("eval interval leaves the model unchanged (1 thread):",
          bool(np.array_equal(theta_before, theta_one)))


if __name__ == "__main__":
    main()
