"""Table 1 aggregates what the saved models' model.json say, nothing else."""

import numpy as np
from planning_helpers import FIT_DATA
from test_models_dmd import linear_system_data

from stackguide import models
from stackguide.analysis import tables
from stackguide.models.errors import rollout_errors


def test_table1_is_mean_and_std_over_seeds_of_the_saved_metrics(tmp_path):
    saved, moduli = [], []
    for seed in range(3):
        data, _ = linear_system_data(n=60, noise=0.2, seed=seed)
        m = models.create("dmd", {})
        fit = m.fit(data, data, seed=seed, progress=False)
        metrics = {"train_loss_final": fit.train_loss, "test_loss_final": fit.test_loss,
                   "train_seconds": fit.seconds, **fit.extras, **rollout_errors(m, data)}
        m.save(tmp_path / "dmd" / "n75" / f"s{seed}", meta={
            "n": 75, "seed": seed, "metrics": metrics,
            "spectrum": [[z.real, z.imag] for z in m.spectrum()]}, **FIT_DATA)
        saved.append(metrics)
        moduli.append(np.abs(m.spectrum()))
    records = tables.collect(tmp_path)
    table = tables.table1(records)
    (row,) = table.to_dict("records")
    assert (row["learner"], row["n"], row["seeds"]) == ("dmd", 75, 3)
    pos10 = [s["err_pos_10"] for s in saved]
    assert row["err_pos_10_mean"] == np.mean(pos10)
    assert row["err_pos_10_std"] == np.std(pos10, ddof=1)
    assert row["lifted_train_mean"] == np.mean([s["lifted_train"] for s in saved])
    assert "| dmd | 75 | 3 | lifted loss, nz = 4 |" in tables.markdown(table)
    spectra = tables.spectra(records)
    # one row per eigenvalue of each saved model, its modulus that of the model's spectrum
    np.testing.assert_allclose(np.sort(spectra["modulus"]), np.sort(np.concatenate(moduli)))



def test_one_seed_has_no_spread_in_table1_the_ablation_and_the_report():
    # the convention of analysis.spread: NaN for one seed (never 0), the mean shown alone
    from stackguide.report.formatting import mean_std

    metrics = {"train_loss_final": 1.0, "test_loss_final": 2.0, "train_seconds": 3.0,
               "lifted_train": 0.5, "lifted_test": 0.25, "err_pos_1": 0.1, "err_pos_10": 0.2,
               "err_pos_30": 0.3, "err_head_10": 0.4, "spectral_radius": 0.9, "h_scale": 1.5}
    records = [{"learner": name, "label": name, "n": 10, "seed": 0, **metrics}
               for name in ("koopman", "koopman_paper")]
    (row,) = tables.table1(records[:1]).to_dict("records")
    assert row["err_pos_10_mean"] == 0.2 and np.isnan(row["err_pos_10_std"])
    assert "| 0.200 |" in tables.markdown(tables.table1(records[:1]))
    ab = tables.ablation(records, ["koopman", "koopman_paper"], 10, [0])
    assert (ab.err_pos_10_mean == 0.2).all() and ab.filter(like="_std").isna().all().all()
    assert mean_std(0.2, float("nan")) == "0.2" and mean_std(0.2, 0.01) == "0.2 (0.01)"
    # two seeds: the sample std
    two = [records[0], {**records[0], "seed": 1, "err_pos_10": 0.4}]
    (row,) = tables.table1(two).to_dict("records")
    assert row["err_pos_10_std"] == np.std([0.2, 0.4], ddof=1)
