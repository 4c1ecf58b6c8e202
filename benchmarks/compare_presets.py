"""The measurements behind the shipped learner presets (conf/learner/*.yaml).

    python benchmarks/compare_presets.py [--n 10000] [--threads 1] [--skip-variants]

1. One loss + gradient evaluation of the koopman preset's rollout loss (windows from
   s = 0, 10, 20 to the end) computed from second moments (ours) against rolling every window
   out step by step in torch (the baseline, written here only for timing), same parameters,
   same run; both values are printed so their agreement is visible.
2. The authors' protocol with the squared lifted residual summed instead of averaged over
   the coordinates, for one epoch: does SGD at lr 1e-4 survive it?
3. Training variants at N (seed 0): each shipped preset and one change at a time. Prints CPU
   seconds of the fit (less sensitive than wall time to other jobs on a shared machine), the
   final loss of the variant's own objective and the held-out errors.
"""

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))
sys.path.insert(0, str(ROOT / "benchmarks"))

from bench_train import preset  # noqa: E402

from stackguide import models  # noqa: E402
from stackguide.data import trajectories as datamod  # noqa: E402
from stackguide.models.errors import rollout_errors  # noqa: E402
from stackguide.models.optim import TrainingDiverged  # noqa: E402

VARIANTS = {  # (learner, name) -> changes to the learner's preset
    ("koopman", "preset"): {},
    ("koopman", "windows from s = 0 only (stride 30)"): {"stride": 30},
    ("koopman", "stride 5 (6 windows)"): {"stride": 5},
    ("koopman", "30 L-BFGS epochs"): {"optim": {"epochs": 30}},
    ("koopman", "lift_dim 20"): {"lift_dim": 20},
    ("koopman", "Adam lr 1e-2, 300 epochs"): {
        "optim": {"optimizer": "adam", "lr": 1e-2, "epochs": 300, "eval_every": 50}},
    ("koopman", "lifted loss, Adam lr 1e-2, 300 epochs"): {
        "loss": "lifted", "optim": {"optimizer": "adam", "lr": 1e-2, "epochs": 300,
                                    "eval_every": 50}},
    ("nn", "preset"): {},
    ("nn", "predict x' itself (residual false)"): {"residual": False},
    ("nn", "batch 1024, lr 3e-3, 20 epochs"): {
        "optim": {"batch_size": 1024, "lr": 3e-3, "epochs": 20}},
    ("edmdc", "preset"): {},
    ("edmdc", "rbf bandwidth 0.5"): {"bandwidth": 0.5},
    ("edmdc", "50 rbf"): {"n_features": 50},
    ("edmdc", "100 random Fourier features"): {"features": "rff"},
}


def direct_rollout_loss(model, params, t):
    """The same loss by rolling every window out in torch (baseline for timing)."""
    theta = params[-1]
    nz = theta.shape[0]
    a, b = theta[:, :nz], theta[:, nz:]
    total, count = 0.0, 0
    for g in t["groups"]:
        y = model._lift_t(params, g["x0"].reshape(-1, 4))
        w = g["win_w"].reshape(len(y), -1, 6)
        x = g["win_x"].reshape(len(y), -1, 4)
        err = 0.0
        for k in range(w.shape[1]):
            y = y @ a.T + w[:, k] @ b.T
            err = err + g["discount"][k] * ((y[:, :4] - x[:, k]) ** 2).sum(-1)
        total, count = total + err.sum(), count + len(y)
    return total / count


def time_loss(train, repeats: int = 5) -> None:
    import torch

    from stackguide.models.mlp import MLP, standardiser

    m = models.create("koopman", preset("koopman"))
    rng = np.random.default_rng(0)
    mean, scale = standardiser(train.xf)
    m.h = MLP.init(m.sizes, rng, mean, scale)
    m.fit_theta(train, 0.9)
    params = [*m.h.torch_params(torch.float32), torch.tensor(m.theta, dtype=torch.float32,
                                                              requires_grad=True)]
    t = m._tensors(train, torch.float32)
    for name, fn in (("moments (ours)", lambda: m._rollout_loss(params, t, None)),
                     ("direct rollout", lambda: direct_rollout_loss(m, params, t))):
        best, value = np.inf, None
        for _ in range(repeats):
            for p in params:
                p.grad = None
            start = time.process_time()
            loss = fn()
            loss.backward()
            best = min(best, time.process_time() - start)
            value = float(loss.detach())
        print(f"  {name:>15}: {best * 1e3:6.1f} ms CPU per loss + gradient, loss {value:.6f}")


def merge(base: dict, change: dict) -> dict:
    out = json.loads(json.dumps(base))
    for k, v in change.items():
        out[k] = {**out[k], **v} if isinstance(v, dict) else v
    return out


def main():
    import torch

    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=10000)
    ap.add_argument("--data", default=str(ROOT / "data" / "interactions.npz"))
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--skip-variants", action="store_true")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    data = datamod.load(args.data)
    tr, te = datamod.split(data, args.n, seed=0)
    train, test = data.subset(tr), data.subset(te)
    print(f"N = {args.n} ({len(tr)} training trajectories), {args.threads} torch thread(s)")
    print("rollout loss of the preset's windows, best of 5:")
    time_loss(train)
    paper_sum = merge(preset("koopman_paper"), {"coord_mean": False, "optim": {"epochs": 1}})
    try:
        models.create("koopman_paper", paper_sum).fit(train, test, seed=0, progress=False)
        print("authors' protocol, residual summed over coordinates: survives one epoch")
    except TrainingDiverged as err:
        print(f"authors' protocol, residual summed over coordinates: {err}")
    if args.skip_variants:
        return
    print("training variants (seed 0):")
    for (learner, name), change in VARIANTS.items():
        m = models.create(learner, merge(preset(learner), change))
        start = time.process_time()
        fit = m.fit(train, test, seed=0, progress=False)
        cpu = time.process_time() - start
        e = rollout_errors(m, test)
        rho = fit.extras.get("spectral_radius", float("nan"))
        print(f"  {learner:>7} {name:>38}: {cpu:6.1f} s CPU  loss {fit.train_loss:.4f}  "
              f"10-step {e['err_pos_10']:.3f} m / {e['err_head_10']:.3f} rad  "
              f"30-step {e['err_pos_30']:.3f} m  |eig A|max {rho:.3f}")


if __name__ == "__main__":
    main()
