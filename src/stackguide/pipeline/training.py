"""The train stage: its config schema, one tracked training run, and the sweep's parent run.

One run (``stages/train.py learner=<name> train.n=<N> seed=<s>``) loads and validates the data
file, takes the paper's 80/20 split at size N (``stackguide.data.split``), fits the learner,
measures held-out 1/10/30-step rollout errors and saves the model folder with its MLflow run
id, the data md5 and every metric in model.json. MLflow (experiment ``train``) gets the
flattened config as params, the loss curves (streamed in batches), the final metrics and the
model folder as an artifact. A multirun (``-m``) gets a parent run from
:class:`ParentRunCallback`; each job's run is its child, also under the joblib launcher, whose
worker processes inherit the parent's id through the environment.
"""

from __future__ import annotations

import atexit
import dataclasses
import logging
import os
import time
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from hydra.core.config_store import ConfigStore
from hydra.experimental.callback import Callback
from omegaconf import MISSING

from stackguide.base.errors import ConfigError, require, require_memory
from stackguide.base.io import check_output_dir
from stackguide.models.base import STAGE
from stackguide.models.config import DMDConfig, EDMDcConfig, KoopmanConfig, NNConfig, to_dict

if TYPE_CHECKING:
    from omegaconf import DictConfig

    from stackguide.data.trajectories import Interactions

log = logging.getLogger(__name__)

EXPERIMENT = "train"
PARENT_ENV = "STACKGUIDE_PARENT_RUN_ID"
SWEEP_JOBS_ENV = "STACKGUIDE_SWEEP_JOBS"  # the multirun's job count, for its jobs' thread share
# learner name -> schema; koopman_paper is the koopman schema with other values
SCHEMAS: dict[str, type] = {"koopman": KoopmanConfig, "koopman_paper": KoopmanConfig,
                            "nn": NNConfig, "dmd": DMDConfig, "edmdc": EDMDcConfig}


@dataclass
class TrainSettings:
    n: int = 10000  # data size N: trains on 0.8 N trajectories (see stackguide.data.split)
    threads: int = 2  # torch threads in all; parallel jobs of a multirun share them
    progress: bool = True


@dataclass
class TrainDataConfig:
    path: str = "data/interactions.npz"


@dataclass
class TrainConfig:
    learner: Any = MISSING
    train: TrainSettings = field(default_factory=TrainSettings)
    data: TrainDataConfig = field(default_factory=TrainDataConfig)
    seed: int = 0
    models_dir: str = "models"
    out: str = MISSING

    def validate(self) -> None:
        name = getattr(self.learner, "name", None)
        require(name in SCHEMAS and isinstance(self.learner, SCHEMAS[name]), "learner.name",
                name, f"one of {sorted(SCHEMAS)} with its schema")
        self.learner.validate("learner")
        from stackguide.data.config import check_seed
        from stackguide.data.trajectories import MIN_TRAJECTORIES, TEST_FRACTION
        from stackguide.models.config import min_trajectories

        check_seed("seed", self.seed)
        require(self.train.threads >= 1, "train.threads", self.train.threads, "at least 1")
        max_threads = max(256, os.cpu_count() or 1)
        require(self.train.threads <= max_threads, "train.threads", self.train.threads,
                f"an integer in 1..{max_threads} (torch threads in all)")
        check_output_dir(self.out, "out", STAGE, "model folder")
        total, steps = data_shape(self.data.path)
        require(total >= MIN_TRAJECTORIES, "data.path", self.data.path,
                f"a data file of at least {MIN_TRAJECTORIES} trajectories (it holds {total}: "
                "its 20% test set would be empty)")
        require(1 <= self.train.n <= total, "train.n", self.train.n,
                f"1..{total}, the trajectories in {self.data.path}")

        def n_train(n: int) -> int:  # the training set's size at N = n (data.split's rule)
            return min(round((1 - TEST_FRACTION) * n), total - round(TEST_FRACTION * total))

        need, why, blame = min_trajectories(self.learner, steps)
        if n_train(self.train.n) < need:  # e.g. fewer training states than RBF centres
            least = next((n for n in range(self.train.n, total + 1) if n_train(n) >= need), None)
            require(least is not None, blame, getattr(self.learner, blame.split(".")[-1]),
                    f"a learner that fits on the {n_train(total)} training trajectories of "
                    f"{steps} steps in {self.data.path} (it needs {need}: {why})")
            require(False, "train.n", self.train.n,
                    f"{least}..{total} for learner {name}: it trains on "
                    f"{n_train(self.train.n)} trajectories of {steps} steps and needs at "
                    f"least {need} ({why})")
        nbytes, key, value = self.learner.memory_bytes(self.train.n, steps)
        require_memory(nbytes, key, value, f"training on train.n={self.train.n} trajectories "
                       f"of {steps} steps would")


def register_configs() -> None:
    """Store the stage's schema and the learner schemas, so ``conf/train.yaml`` and
    ``conf/learner/<name>.yaml`` can start from them (also for ``cli.compose`` in tests)."""
    cs = ConfigStore.instance()
    cs.store(name="train_schema", node=TrainConfig)
    for name, schema in (("koopman", KoopmanConfig), ("nn", NNConfig), ("dmd", DMDConfig),
                         ("edmdc", EDMDcConfig)):
        cs.store(group="learner", name=f"{name}_schema", node=schema)


def data_shape(path: str) -> tuple[int, int]:
    """(N trajectories, S steps) of a data file from the header of its ``xf`` array (N, S+1,
    4) alone (no data read).

    Raises ConfigError naming ``data.path`` if the file is missing or not a data file; the
    full validation happens when the stage loads it.
    """
    from stackguide.data.trajectories import DataFileError, open_data_file

    try:
        with open_data_file(path) as raw, zipfile.ZipFile(raw) as zf, zf.open("xf.npy") as f:
            version = np.lib.format.read_magic(f)
            read_header = (np.lib.format.read_array_header_1_0 if version == (1, 0)
                           else np.lib.format.read_array_header_2_0)
            shape, _, _ = read_header(f)
    except DataFileError as err:
        raise ConfigError(f"data.path={path!r}: {str(err).removeprefix(f'{path}: ')}") from None
    except (OSError, KeyError, ValueError, zipfile.BadZipFile) as err:
        raise ConfigError(f"data.path={path!r}: not a data file ({err})") from None
    if len(shape) != 3:
        raise ConfigError(f"data.path={path!r}: not a data file (xf has shape {shape})")
    return int(shape[0]), int(shape[1]) - 1


# ---------------------------------------------------------------------------- one run
def run(cfg: TrainConfig) -> dict[str, float]:
    """Train one model as ``cfg`` says, tracked in MLflow; returns its metrics."""
    import mlflow
    import torch

    from stackguide import models
    from stackguide.base.errors import StageError
    from stackguide.base.io import md5
    from stackguide.data import trajectories as datamod
    from stackguide.models.errors import rollout_errors
    from stackguide.models.lifted import LiftedLinear
    from stackguide.models.optim import TrainingDiverged
    from stackguide.pipeline.tracking import MetricBatch, flatten, tracked_run

    torch.set_num_threads(threads_per_job(cfg.train.threads))
    name, n, seed = cfg.learner.name, cfg.train.n, cfg.seed
    try:
        data = datamod.load(cfg.data.path)
        train_idx, test_idx = datamod.split(data, n, seed)
    except (datamod.DataFileError, datamod.SplitError) as err:
        raise StageError(str(err)) from err
    digest = md5(cfg.data.path)
    train, test = data.subset(train_idx), data.subset(test_idx)
    model = models.create(name, to_dict(cfg.learner))
    record = dataclasses.asdict(cfg)
    del record["out"], record["data"]  # where things are is not what they are
    tags = {"learner": name, "n": n, "seed": seed, "data_md5": digest, "out": cfg.out,
            "torch_threads": torch.get_num_threads()}
    with tracked_run(EXPERIMENT, cell=f"train:{Path(cfg.out).resolve()}",
                     run_name=f"{name}-n{n}-s{seed}", tags=tags, params=flatten(record),
                     parent_run_id=parent_run_id()) as active:
        run_id = active.info.run_id
        log_data_input(cfg.data.path, data, digest)
        curves = MetricBatch(run_id)
        try:
            fit = model.fit(train, test, seed, progress=cfg.train.progress, log=curves)
        except TrainingDiverged as err:
            raise StageError(str(err)) from err
        finally:
            curves.flush()
        start = time.perf_counter()
        errors = rollout_errors(model, test)
        metrics = {"train_loss_final": fit.train_loss, "test_loss_final": fit.test_loss,
                   "train_seconds": fit.seconds, **fit.extras, **errors,
                   "eval_seconds": time.perf_counter() - start}
        useless = sorted(k for k, v in metrics.items() if not np.isfinite(v))
        if useless:  # nothing useless is saved: the run fails, no model folder is written
            raise StageError(f"{name} on {cfg.data.path}: metrics {useless} are not finite; "
                             f"no model saved to {cfg.out}")
        meta: dict[str, Any] = {"mlflow_run_id": run_id, "data_md5": digest, "n": n,
                                "seed": seed, "n_train": len(train_idx),
                                "n_test": len(test_idx), "metrics": metrics}
        if isinstance(model, LiftedLinear):
            meta["spectrum"] = [[float(z.real), float(z.imag)] for z in model.spectrum()]
        try:
            model.save(cfg.out, meta, world=datamod.world_of(data), data_md5=digest)
        except models.ModelFileError as err:
            raise StageError(str(err)) from err
        mlflow.log_metrics(metrics)
        mlflow.log_artifacts(cfg.out, artifact_path="model")
    log.info("%s n=%d seed=%d: %.1f s, loss %.4g/%.4g, 10-step position error %.3f m -> %s",
             name, n, seed, fit.seconds, fit.train_loss, fit.test_loss,
             errors.get("err_pos_10", float("nan")), cfg.out)
    return metrics


def log_data_input(path: str, data: Interactions, digest: str) -> None:
    """Log the data file as the active run's training dataset: its file name, md5 digest, the
    arrays' shapes (schema and profile), and tags N (trajectories) and S (steps)."""
    import warnings

    import mlflow

    with warnings.catch_warnings():  # MLflow registers its local source twice and says so
        warnings.filterwarnings("ignore", message="The specified dataset source can be "
                                "interpreted in multiple ways")
        dataset = mlflow.data.from_numpy(data.arrays(), source=str(Path(path).resolve()),
                                         name=Path(path).name, digest=digest)
    mlflow.log_input(dataset, context="training", tags={"N": str(data.n),
                                                        "S": str(data.length)})


# ---------------------------------------------------------------------------- the sweep
def parent_run_id() -> str | None:
    """The parent run of this job when it runs inside a multirun, else None."""
    from hydra.core.hydra_config import HydraConfig
    from hydra.types import RunMode

    if HydraConfig.initialized() and HydraConfig.get().mode == RunMode.MULTIRUN:
        return os.environ.get(PARENT_ENV)
    return None


def parallel_jobs() -> int:
    """How many jobs of this multirun run at once: the launcher's ``n_jobs`` (joblib's
    convention: -1 = all cores, -2 = all but one, ...), but no more than the sweep has jobs
    (its parent says how many); 1 for a single run or the basic launcher."""
    from hydra.core.hydra_config import HydraConfig
    from hydra.types import RunMode

    if not HydraConfig.initialized() or HydraConfig.get().mode != RunMode.MULTIRUN:
        return 1
    n = int(HydraConfig.get().launcher.get("n_jobs", 1) or 1)
    n = n if n > 0 else max(1, (os.cpu_count() or 1) + 1 + n)
    return min(n, int(os.environ.get(SWEEP_JOBS_ENV, n)))


def sweep_jobs(overrides: list[str]) -> int:
    """The number of jobs Hydra's basic sweeper makes of these command-line overrides: the
    product of the lengths of their sweeps (``a=1,2 b=range(3)`` -> 6; a ``glob`` over a
    config group needs the running Hydra's config loader)."""
    from hydra.core.global_hydra import GlobalHydra
    from hydra.core.override_parser.overrides_parser import OverridesParser

    hydra = GlobalHydra.instance()
    parser = OverridesParser.create(hydra.config_loader() if hydra.is_initialized() else None)
    jobs = 1
    for override in parser.parse_overrides(overrides):
        if override.is_sweep_override():
            jobs *= sum(1 for _ in override.sweep_string_iterator())
    return jobs


def threads_per_job(total: int) -> int:
    """Torch threads of this job: the ``cpus_per_task`` a submitit launcher (SLURM, or its
    local stand-in) gave the job, else an even share of ``total`` among the jobs running at
    once (a one-job sweep, such as the full study's koopman_paper cell, gets all of it)."""
    from hydra.core.hydra_config import HydraConfig
    from hydra.types import RunMode

    if HydraConfig.initialized() and HydraConfig.get().mode == RunMode.MULTIRUN:
        cpus = HydraConfig.get().launcher.get("cpus_per_task")
        if cpus:
            return int(cpus)
    return max(1, total // parallel_jobs())


class ParentRunCallback(Callback):
    """A parent MLflow run per multirun: FINISHED when every job succeeded, FAILED when one
    failed (the others still run: ``pipeline.sweeps``), KILLED on Ctrl-C / SIGTERM. Creating it
    also creates the SQLite store before any parallel job starts. When the sweep stops early,
    its children still RUNNING are marked KILLED: their jobs went down with the sweep (joblib's
    workers are stopped at exit)."""

    def __init__(self) -> None:
        self.run_id: str | None = None
        self.exp_id: str | None = None
        self.status = "FAILED"  # unless the sweep ends or is interrupted

    def on_multirun_start(self, config: DictConfig, **kwargs: Any) -> None:
        import mlflow

        from stackguide.pipeline.tracking import CELL_TAG, experiment_id, kill_stale_runs, run_tags

        overrides = " ".join(config.hydra.overrides.task)
        cell = f"train-sweep:{Path.cwd()}:{overrides}"
        self.exp_id = experiment_id(EXPERIMENT)
        kill_stale_runs(self.exp_id, cell)
        run = mlflow.MlflowClient().create_run(
            self.exp_id, run_name=f"sweep {overrides}",
            tags={CELL_TAG: cell, **run_tags(), "sweep": overrides})
        self.run_id = run.info.run_id
        os.environ[PARENT_ENV] = self.run_id  # inherited by joblib's worker processes
        os.environ[SWEEP_JOBS_ENV] = str(sweep_jobs(list(config.hydra.overrides.task)))
        atexit.register(self._end)

    def on_multirun_end(self, config: DictConfig, **kwargs: Any) -> None:
        from stackguide.pipeline.sweeps import failed_jobs

        self.status = "FAILED" if failed_jobs() else "FINISHED"
        self._end()

    def _end(self) -> None:
        import mlflow

        from stackguide.base.interrupts import was_interrupted

        if self.run_id is None:
            return
        client = mlflow.MlflowClient()
        status = "KILLED" if was_interrupted() else self.status
        if status != "FINISHED":
            for child in client.search_runs([self.exp_id], filter_string=(
                    f"tags.`mlflow.parentRunId` = '{self.run_id}' "
                    "and attributes.status = 'RUNNING'")):
                client.set_terminated(child.info.run_id, status="KILLED")
        client.set_terminated(self.run_id, status=status)
        log.info("sweep parent run %s %s", self.run_id, status)
        self.run_id = None
        os.environ.pop(PARENT_ENV, None)
        os.environ.pop(SWEEP_JOBS_ENV, None)
