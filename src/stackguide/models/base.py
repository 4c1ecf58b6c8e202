"""The learned model of the follower's feedback dynamics, as the leader sees it.

Every learner predicts x^F' = f~(x^F, x^L, u^L) through a state z ("lifted" for Koopman and
EDMDc, z = x^F for the NN and DMD):

    z_0 = lift(x^F_0),   z_{k+1} = step(z_k, x^L_k, u^L_k),   x^F_k = observe(z_k) = z_k[:4]

``rollout`` runs that open-loop; ``step_sym`` is the same step in casadi for the planners, and
models that are linear in z, x^L and u^L expose their matrices through ``linear()`` so planners
can condense the prediction. A model is saved as ``model.safetensors`` (tensors only) plus
``model.json``: schema_version, learner, config, the time step ``dt`` [s] of the data it was
fit on, the state ``layout``, the ``world`` it was fit in (``World.fingerprint``: obstacles,
margin, box, target, dt, control bounds) with its sha256 ``world_sha256``, the tensors'
``dtype``, the data file's ``data_md5``, and ``meta`` (the MLflow run id, the metrics, ...).
Loading never executes code, reads regular files of bounded size only, and checks every field
of model.json (``read_header``: no field unknown, none missing) and every tensor's dtype,
shape and finiteness; a planner refuses a loaded model of another learner or world
(``ModelHeader.check_fits``), naming the first field that differs.
"""

from __future__ import annotations

import json
import logging
import re
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from stackguide.base.errors import ConfigError, ModelFileError
from stackguide.base.io import atomic_dir, json_floats, parse_json, read_input
from stackguide.base.paths import MODEL_FOLDERS, parse_model_folder
from stackguide.data.trajectories import Interactions
from stackguide.sim.world import World, fingerprint_sha256

if TYPE_CHECKING:
    from stackguide.sim.backend import Sym

log = logging.getLogger(__name__)

SCHEMA_VERSION = 3  # 2: dt, layout and data_md5 recorded; 3: the world and the dtype
STAGE = "train"  # model folders are outputs of the train stage (their marker names it)
WEIGHTS_FILE = "model.safetensors"
META_FILE = "model.json"
# What x^F, x^L and u^L hold, in order; a model of another layout cannot be planned with.
LAYOUT = {"state": ["px", "py", "cos", "sin"], "control": ["v", "w"]}
# Bounds of the files read: model.json holds configs, metrics and nz eigenvalues (kilobytes);
# 1 GiB of weights is 1.3e8 float64 parameters, 10^4 times the study's largest model.
MAX_META_BYTES = 16 << 20
MAX_WEIGHTS_BYTES = 1 << 30
_MD5 = re.compile(r"[0-9a-f]{32}")
_SHA256 = re.compile(r"[0-9a-f]{64}")
DTYPE = "float64"  # every tensor is saved, and must load, as this
FIELDS = ("config", "data_md5", "dtype", "layout", "learner", "meta", "schema_version", "world",
          "world_sha256")


@dataclass(frozen=True)
class ModelHeader:
    """The checked contents of a model folder's model.json."""

    folder: Path
    learner: str
    world: dict[str, Any]  # World.fingerprint of the world it was fit in
    world_sha256: str
    data_md5: str
    config: dict[str, Any]
    meta: dict[str, Any]

    @property
    def dt(self) -> float:
        """The time step [s] of the world the model was fit in."""
        return float(self.world["dt"])

    def check_fits(self, learner: str, world: World, who: str) -> None:
        """ModelFileError naming the file unless the model is of ``learner`` and was fit in
        ``world`` (its fingerprint's sha256); ``who`` names the planner in the message, and
        the first field that differs is named."""
        where = self.folder / META_FILE
        if self.learner != learner:
            raise ModelFileError(f"{where}: a model of learner {self.learner}, but {who} plans "
                                 f"with {learner} models; give it a {learner} model folder")
        mine = world.fingerprint()
        if fingerprint_sha256(mine) != self.world_sha256:
            name = next(k for k in sorted(mine) if mine[k] != self.world.get(k))
            raise ModelFileError(f"{where}: a model of another world (world.{name}="
                                 f"{self.world.get(name)!r}), but {who} plans in world.{name}="
                                 f"{mine[name]!r}; train a model in this world or plan in its")


@dataclass(frozen=True)
class LinearLift:
    """z' = A z + B1 x^L + B2 u^L and x^F = z[:4]; A (nz, nz), B1 (nz, 4), B2 (nz, 2)."""

    A: np.ndarray
    B1: np.ndarray
    B2: np.ndarray


@dataclass
class FitResult:
    """What training reports: the loss the learner optimises on train and held-out data,
    loss curves (epoch -> value), wall time, and learner-specific extras (e.g. collapse)."""

    train_loss: float
    test_loss: float
    seconds: float
    curves: dict[str, list[float]] = field(default_factory=dict)
    extras: dict[str, float] = field(default_factory=dict)


# Called as log(metrics: dict[str, float], step: int) to stream training curves in batches.
MetricLogger = Callable[[dict[str, float], int], None]


class FollowerModel(ABC):
    """Common interface of all learners (see the module docstring)."""

    learner: ClassVar[str]
    header: ModelHeader | None = None  # set when loaded from a folder

    def __init__(self, config: dict[str, Any]) -> None:
        self.config = dict(config)

    # ------------------------------------------------------------------ training
    @abstractmethod
    def fit(self, train: Interactions, test: Interactions, seed: int, progress: bool = True,
            log: MetricLogger | None = None) -> FitResult:
        """Fit to the training trajectories; report the optimised loss on train and test."""

    def label(self, train: Interactions, seed: int) -> str:
        """How progress bars and errors name a training run."""
        return f"{self.learner} on {train.n} trajectories, seed {seed}"

    # ------------------------------------------------------------------ prediction (numpy)
    @property
    @abstractmethod
    def state_dim(self) -> int:
        """Dimension nz of the model state z (4 when z = x^F)."""

    @abstractmethod
    def lift(self, xf: np.ndarray) -> np.ndarray:
        """Follower states (B, 4) -> model states z (B, nz)."""

    @abstractmethod
    def step(self, z: np.ndarray, xl: np.ndarray, ul: np.ndarray) -> np.ndarray:
        """One step of the model: z (B, nz), x^L (B, 4), u^L (B, 2) -> z' (B, nz)."""

    def observe(self, z: np.ndarray) -> np.ndarray:
        """Model states (..., nz) -> predicted follower states (..., 4)."""
        return z[..., :4]

    def rollout(self, xf0: np.ndarray, xl: np.ndarray, ul: np.ndarray) -> np.ndarray:
        """Open-loop prediction of x^F_1..x^F_K from x^F_0 (B, 4), x^L_0..x^L_{K-1} (B, K, 4)
        and u^L_0..u^L_{K-1} (B, K, 2): (B, K, 4)."""
        z = self.lift(np.asarray(xf0, dtype=float))
        out = np.empty((*xl.shape[:2], 4))
        for k in range(xl.shape[1]):
            z = self.step(z, xl[:, k], ul[:, k])
            out[:, k] = self.observe(z)
        return out

    # ------------------------------------------------------------------ planning (casadi)
    @abstractmethod
    def step_sym(self, z: Sym, xl: Sym, ul: Sym) -> Sym:
        """casadi: z (nz, 1), x^L (4, 1), u^L (2, 1) -> z' (nz, 1)."""

    def linear(self) -> LinearLift | None:
        """The matrices of a model linear in (z, x^L, u^L), else None."""
        return None

    # ------------------------------------------------------------------ persistence
    @abstractmethod
    def tensors(self) -> dict[str, np.ndarray]:
        """Every parameter as a named float array."""

    @classmethod
    def parameter_shapes(cls, config: dict[str, Any]) -> dict[str, tuple[int, ...]]:
        """The shape each tensor must have for a model of this learner with ``config`` (as
        model.json records it; ConfigError if it is not one), from the config alone: nothing
        is allocated, so a loader checks a file's tensors before building the model. Every
        learner of the registry defines it (a view of another model need not)."""
        raise NotImplementedError(f"learner {cls.learner!r} cannot be loaded from a file")

    def expected_shapes(self) -> dict[str, tuple[int, ...]]:
        """The shape each tensor must have for this model's config."""
        return self.parameter_shapes(self.config)

    @abstractmethod
    def load_tensors(self, tensors: dict[str, np.ndarray]) -> None:
        """Set the parameters from tensors already checked against ``expected_shapes``."""

    def save(self, folder: str | Path, meta: dict[str, Any] | None = None, *, world: World,
             data_md5: str) -> None:
        """Write model.safetensors + model.json into folder, atomically as a whole (an existing
        folder only if it is an earlier model folder or empty, see ``io.atomic_dir``);
        ``world`` and ``data_md5`` describe the data it was fit on.

        A model with a non-finite parameter or meta number is useless: ModelFileError naming
        it, and nothing is written.
        """
        from safetensors.numpy import save

        folder = Path(folder)
        tensors = {k: np.ascontiguousarray(v, dtype=DTYPE) for k, v in self.tensors().items()}
        for name, t in tensors.items():
            if not np.isfinite(t).all():
                raise ModelFileError(f"{folder}: not saved: tensor {name} holds non-finite "
                                     "values (training gave no usable model)")
        fingerprint = world.fingerprint()
        record = {"schema_version": SCHEMA_VERSION, "learner": self.learner,
                  "config": self.config, "world": fingerprint,
                  "world_sha256": fingerprint_sha256(fingerprint), "dtype": DTYPE,
                  "layout": LAYOUT, "data_md5": data_md5, "meta": meta or {}}
        problem = _record_problem(record)
        if problem is not None:
            raise ModelFileError(f"{folder}: not saved: {problem}")
        with atomic_dir(folder, stage=STAGE) as tmp:
            # serialized here and written by Python: a failed write (a full disk, a file size
            # limit) is then an OSError, which atomic_dir reports on one line; safetensors'
            # own file writer raises SafetensorError instead
            (tmp / WEIGHTS_FILE).write_bytes(save(tensors))
            (tmp / META_FILE).write_text(json.dumps(record, indent=2, sort_keys=True,
                                                    allow_nan=False) + "\n")


def _record_problem(record: Any) -> str | None:
    """Why a parsed model.json breaks the schema (the field and what it should be), or None.
    Leaves the learner's config to its schema (``models.config.from_dict``)."""
    if not isinstance(record, dict):
        return f"the record is {type(record).__name__}, expected a mapping"
    unknown = sorted(set(record) - set(FIELDS))
    if unknown:
        return f"fields {unknown}: unknown (a model.json holds {', '.join(FIELDS)})"
    for key, value in json_floats(record):
        if not np.isfinite(value):
            return f"field {key}={value!r}: expected a finite number"
    problem = _world_problem(record.get("world"), record.get("world_sha256"))
    if problem is not None:
        return problem
    if record.get("dtype") != DTYPE:
        return f"field dtype={record.get('dtype')!r}: expected {DTYPE!r}"
    if record.get("layout") != LAYOUT:
        return f"field layout={record.get('layout')!r}: expected {LAYOUT}"
    md5 = record.get("data_md5")
    if not isinstance(md5, str) or not _MD5.fullmatch(md5):
        return f"field data_md5={md5!r}: expected the md5 of its data file, 32 hex digits"
    for key in ("config", "meta"):
        if not isinstance(record.get(key), dict):
            return f"field {key}={record.get(key)!r}: expected a mapping"
    meta = record["meta"]
    for key in ("n", "seed", "n_train", "n_test"):
        value = meta.get(key, 0)
        if not isinstance(value, int) or isinstance(value, bool) or value < 0:
            return f"field meta.{key}={value!r}: expected an integer >= 0"
    metrics = meta.get("metrics", {})
    if not isinstance(metrics, dict) or not all(
            isinstance(v, int | float) and not isinstance(v, bool) for v in metrics.values()):
        return f"field meta.metrics={metrics!r}: expected a mapping of names to numbers"
    spectrum = meta.get("spectrum", [])
    if not isinstance(spectrum, list) or not all(
            isinstance(z, list) and len(z) == 2 and all(isinstance(v, int | float) for v in z)
            for z in spectrum):
        return f"field meta.spectrum={spectrum!r}: expected a list of [real, imag] pairs"
    return None


def _world_problem(world: Any, sha256: Any) -> str | None:
    """Why a recorded world and its hash are not a world's fingerprint, or None."""
    if not isinstance(sha256, str) or not _SHA256.fullmatch(sha256):
        return (f"field world_sha256={sha256!r}: expected the sha256 of its world, 64 hex "
                "digits")
    fields = sorted(World().fingerprint())
    if not isinstance(world, dict) or sorted(world) != fields:
        return f"field world={world!r}: expected a world's fields {fields}"
    dt = world["dt"]
    if not isinstance(dt, int | float) or isinstance(dt, bool) or not dt > 0:
        return f"field world.dt={dt!r}: expected the time step of its data, a positive number [s]"
    if fingerprint_sha256(world) != sha256:
        return "field world_sha256: not the sha256 of field world (the file was edited)"
    return None


def read_header(folder: str | Path, registry: dict[str, type[FollowerModel]]) -> ModelHeader:
    """The checked model.json of a model folder (every field, see ``_record_problem``), read
    as a regular file of at most ``MAX_META_BYTES``; ModelFileError naming the file."""
    folder = Path(folder)
    meta_path = folder / META_FILE
    if not folder.is_dir() or not meta_path.exists():
        raise ModelFileError(f"{folder}: not a model folder (needs {META_FILE} and {WEIGHTS_FILE})")
    text = read_input(meta_path, MAX_META_BYTES, ModelFileError, "model.json")
    record = parse_json(text, ModelFileError, f"{meta_path}: ")
    if not isinstance(record, dict) or record.get("schema_version") != SCHEMA_VERSION:
        version = record.get("schema_version") if isinstance(record, dict) else None
        raise ModelFileError(f"{meta_path}: schema_version {version!r}, expected "
                             f"{SCHEMA_VERSION}" + (" (an older model folder: retrain it)"
                                                    if version == 1 else ""))
    learner = record.get("learner")
    if not isinstance(learner, str) or learner not in registry:
        raise ModelFileError(f"{meta_path}: unknown learner {learner!r}, expected one of "
                             f"{sorted(registry)}")
    problem = _record_problem(record)
    if problem is not None:
        raise ModelFileError(f"{meta_path}: {problem}")
    return ModelHeader(folder, learner, record["world"], record["world_sha256"],
                       record["data_md5"], record["config"], record["meta"])


def read_model(folder: str | Path, registry: dict[str, type[FollowerModel]]) -> FollowerModel:
    """Open a saved model of any registered learner, checking every field, schema and shapes."""
    from safetensors import SafetensorError
    from safetensors.numpy import load

    header = read_header(folder, registry)
    weights_path = header.folder / WEIGHTS_FILE
    if not weights_path.exists():
        raise ModelFileError(f"{header.folder}: not a model folder (needs {META_FILE} and "
                             f"{WEIGHTS_FILE})")
    learner = registry[header.learner]
    try:
        expected = learner.parameter_shapes(header.config)
    except ConfigError as err:
        raise ModelFileError(f"{header.folder / META_FILE}: config {err}") from None
    blob = read_input(weights_path, MAX_WEIGHTS_BYTES, ModelFileError, WEIGHTS_FILE)
    try:
        tensors = load(blob)
    except (SafetensorError, OSError, ValueError) as err:
        raise ModelFileError(f"{weights_path}: not a readable safetensors file ({err})") from err
    if set(tensors) != set(expected):
        raise ModelFileError(f"{weights_path}: tensors {sorted(tensors)}, expected "
                             f"{sorted(expected)} for learner {header.learner}")
    for name, shape in expected.items():
        if tensors[name].dtype != np.dtype(DTYPE):
            raise ModelFileError(f"{weights_path}: tensor {name} is {tensors[name].dtype}, "
                                 f"but model.json records {DTYPE}")
        if tuple(tensors[name].shape) != tuple(shape):
            raise ModelFileError(f"{weights_path}: tensor {name} has shape "
                                 f"{tuple(tensors[name].shape)}, expected {tuple(shape)}")
        if not np.isfinite(tensors[name]).all():
            raise ModelFileError(f"{weights_path}: tensor {name} holds non-finite values")
    # built only now: a config is checked for its values, not its size (hidden=[100000,
    # 100000] would allocate 80 GB); its tensors are those of the file, which is bounded
    model = learner(header.config)
    model.load_tensors(tensors)
    model.header, model.meta = header, header.meta
    return model


def model_folders(root: str | Path, label: str = "*") -> list[tuple[str, int, int, Path]]:
    """(label, N, seed, folder) of every model folder root/<label>/n<N>/s<seed> (one holding
    model.json), sorted; any other folder there (``s0.bak``, ``n10k/s0``) is skipped with a
    warning naming it, never taken for a model."""
    found = []
    for folder in sorted(Path(root).glob(MODEL_FOLDERS.format(learner=label))):
        if not folder.is_dir():
            continue
        parsed = parse_model_folder(folder)
        if parsed is None:
            log.warning("skipping %s: not a model folder name (<learner>/n<N>/s<seed>)", folder)
        elif (folder / META_FILE).exists():
            found.append((*parsed, folder))
    return sorted(found)


def discount_weights(length: int, gamma: float) -> np.ndarray:
    """gamma^k for k = 0..length-1: (length,)."""
    return gamma ** np.arange(length)


def transitions(data: Interactions) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Flatten trajectories to one-step samples: xf, xl, ul, xf_next each (N*S, dim)."""
    n, s = data.uf.shape[:2]
    return (data.xf[:, :-1].reshape(n * s, 4), data.xl[:, :-1].reshape(n * s, 4),
            data.ul.reshape(n * s, 2), data.xf[:, 1:].reshape(n * s, 4))
