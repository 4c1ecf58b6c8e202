"""Table 1 aggregates what the saved models' model.json say, nothing else."""

import numpy as np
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
            "spectrum": [[z.real, z.imag] for z in m.spectrum()]})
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
