"""Section "Table 1: learning statistics", from reports/tables/ (stage table1)."""

from __future__ import annotations

from stackguide.report import claims as cl
from stackguide.report.document import Heading, Paragraph, Table
from stackguide.report.formatting import mean_std, num
from stackguide.report.inputs import Inputs


def section(inp: Inputs) -> tuple[list, dict]:
    """Table 1 and the spectrum of Koopman's A: the blocks, and each cell's 10-step error and
    training time."""
    t1 = inp.table1
    blocks: list = [Heading("Table 1: learning statistics"), Paragraph(
        "Per learner and data size N (trained on 0.8 N trajectories, tested on the fixed 20% of "
        "the data file), mean (std) over seeds. `train loss` is the loss each learner "
        "optimises; the lifted loss is the paper's Koopman loss (its Table 1: train "
        + " / ".join(str(v) for v in cl.PAPER_TABLE1_TRAIN) + ", test 0.188 / 0.228 / 0.182 / "
        "0.183 on a GPU, 18-71 min per run). The 10-step error (all 10-step windows of the test "
        "set) is the measure that compares learners. Source: `reports/tables/table1.csv` "
        "(stage `table1`)."),
        Table(["learner", "N", "seeds", "loss optimised", "train loss", "test loss",
               "lifted loss train", "lifted loss test", "10-step position error",
               "train time [s]"],
              [[r.learner, str(r.n), str(r.seeds), r.loss,
                mean_std(r.train_loss_mean, r.train_loss_std),
                mean_std(r.test_loss_mean, r.test_loss_std),
                mean_std(r.lifted_train_mean, r.lifted_train_std),
                mean_std(r.lifted_test_mean, r.lifted_test_std),
                mean_std(r.err_pos_10_mean, r.err_pos_10_std),
                mean_std(r.train_seconds_mean, r.train_seconds_std)]
               for r in t1.itertuples()])]
    numbers = {"table1": {f"{r.learner}/n{r.n}": {"err_pos_10": r.err_pos_10_mean,
                                                  "train_seconds": r.train_seconds_mean}
                          for r in t1.itertuples()}}
    sp = inp.spectrum[inp.spectrum.learner == "koopman"]
    sp = sp[sp.seed == sp.seed.min()] if len(sp) else sp
    if len(sp):
        top = sp[sp.n == sp.n.max()].sort_values("modulus", ascending=False)
        blocks.append(Paragraph(
            f"Spectrum of A (koopman, largest N, seed {int(sp.seed.min())}), largest moduli: "
            + ", ".join(num(m, 4) for m in top.modulus.head(6))
            + ". Source: `reports/tables/spectrum.csv`."))
    return blocks, numbers
