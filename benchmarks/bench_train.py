"""Training wall time of every learner at N = 10000, against the authors' protocol.

    python benchmarks/bench_train.py [--n 10000] [--paper-epochs 5] [--threads 1]

Fits each shipped preset (conf/learner/*.yaml) once on the study's data file (seed 0) in this
process and prints its training time (as Table 1 reports it: initialisation and optimisation,
not the final evaluation) and held-out 10-step position error. The baseline is the
koopman_paper preset (the authors' protocol, vectorised) timed for a few epochs in the same
run and extrapolated to its 1000 epochs; the ratio is that against the fast koopman preset.
"""

import argparse
import sys
import time
from pathlib import Path

from omegaconf import OmegaConf

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from stackguide import models  # noqa: E402
from stackguide.data import trajectories as datamod  # noqa: E402
from stackguide.models.errors import rollout_errors  # noqa: E402
from stackguide.pipeline.cli import compose  # noqa: E402
from stackguide.pipeline.training import register_configs  # noqa: E402


def preset(learner: str) -> dict:
    register_configs()
    return OmegaConf.to_container(compose("train", [f"learner={learner}"]).learner)


def fit(learner: str, cfg: dict, train, test) -> tuple[float, float, dict]:
    """Wall seconds of training (FitResult.seconds, as Table 1 reports it), of the whole
    fit() call (plus the final float64 losses and diagnostics), and the held-out errors."""
    model = models.create(learner, cfg)
    start = time.perf_counter()
    result = model.fit(train, test, seed=0, progress=False)
    return result.seconds, time.perf_counter() - start, rollout_errors(model, test)


def main():
    import torch

    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=10000)
    ap.add_argument("--data", default=str(ROOT / "data" / "interactions.npz"))
    ap.add_argument("--paper-epochs", type=int, default=5)
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    data = datamod.load(args.data)
    tr, te = datamod.split(data, args.n, seed=0)
    train, test = data.subset(tr), data.subset(te)
    print(f"N = {args.n} ({len(tr)} training trajectories), {args.threads} torch thread(s)")
    times = {}
    for learner in ("koopman", "nn", "dmd", "edmdc"):
        seconds, call, err = fit(learner, preset(learner), train, test)
        times[learner] = seconds
        print(f"{learner:>14}: {seconds:7.1f} s training ({call:5.1f} s with final losses and "
              f"diagnostics)   10-step position error {err['err_pos_10']:.3f} m")
    paper = preset("koopman_paper")
    full_epochs = paper["optim"]["epochs"]
    paper["optim"]["epochs"] = args.paper_epochs
    seconds, _, _ = fit("koopman_paper", paper, train, test)
    per_epoch = seconds / args.paper_epochs
    print(f"{'koopman_paper':>14}: {per_epoch:7.3f} s/epoch over {args.paper_epochs} epochs "
          f"-> {per_epoch * full_epochs / 60:.1f} min for {full_epochs} epochs")
    print(f"ratio koopman_paper ({full_epochs} epochs, extrapolated) / koopman: "
          f"{per_epoch * full_epochs / times['koopman']:.0f}x   (target: koopman <= 30 s)")


if __name__ == "__main__":
    main()
