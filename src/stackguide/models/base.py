"""The learned model of the follower's feedback dynamics, as the leader sees it.

Every learner predicts x^F' = f~(x^F, x^L, u^L) through a state z ("lifted" for Koopman and
EDMDc, z = x^F for the NN and DMD):

    z_0 = lift(x^F_0),   z_{k+1} = step(z_k, x^L_k, u^L_k),   x^F_k = observe(z_k) = z_k[:4]

``rollout`` runs that open-loop; ``step_sym`` is the same step in casadi for the planners, and
models that are linear in z, x^L and u^L expose their matrices through ``linear()`` so planners
can condense the prediction. A model is saved as ``model.safetensors`` (tensors only) plus
``model.json`` (schema_version, learner, config, metadata such as the MLflow run id and the md5
of the training data); loading never executes code and checks every tensor's shape.
"""

from __future__ import annotations

import json
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from stackguide.base.errors import ModelFileError
from stackguide.base.io import atomic_dir
from stackguide.data.trajectories import Interactions

SCHEMA_VERSION = 1
STAGE = "train"  # model folders are outputs of the train stage (their marker names it)
WEIGHTS_FILE = "model.safetensors"
META_FILE = "model.json"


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

    def __init__(self, config: dict[str, Any]):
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
    def step_sym(self, z, xl, ul):
        """casadi: z (nz, 1), x^L (4, 1), u^L (2, 1) -> z' (nz, 1)."""

    def linear(self) -> LinearLift | None:
        """The matrices of a model linear in (z, x^L, u^L), else None."""
        return None

    # ------------------------------------------------------------------ persistence
    @abstractmethod
    def tensors(self) -> dict[str, np.ndarray]:
        """Every parameter as a named float array."""

    @abstractmethod
    def expected_shapes(self) -> dict[str, tuple[int, ...]]:
        """The shape each tensor must have for this model's config."""

    @abstractmethod
    def load_tensors(self, tensors: dict[str, np.ndarray]) -> None:
        """Set the parameters from tensors already checked against ``expected_shapes``."""

    def save(self, folder: str | Path, meta: dict[str, Any] | None = None) -> None:
        """Write model.safetensors + model.json into folder, atomically as a whole (an existing
        folder only if it is an earlier model folder or empty, see ``io.atomic_dir``)."""
        from safetensors.numpy import save_file

        tensors = {k: np.ascontiguousarray(v, dtype=np.float64) for k, v in self.tensors().items()}
        record = {"schema_version": SCHEMA_VERSION, "learner": self.learner,
                  "config": self.config, "meta": meta or {}}
        with atomic_dir(folder, stage=STAGE) as tmp:
            save_file(tensors, str(tmp / WEIGHTS_FILE))
            (tmp / META_FILE).write_text(json.dumps(record, indent=2, sort_keys=True) + "\n")


def read_model(folder: str | Path, registry: dict[str, type[FollowerModel]]) -> FollowerModel:
    """Open a saved model of any registered learner, checking kind, schema and shapes."""
    from safetensors import SafetensorError
    from safetensors.numpy import load_file

    folder = Path(folder)
    meta_path, weights_path = folder / META_FILE, folder / WEIGHTS_FILE
    if not meta_path.is_file() or not weights_path.is_file():
        raise ModelFileError(f"{folder}: not a model folder (needs {META_FILE} and {WEIGHTS_FILE})")
    try:
        record = json.loads(meta_path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise ModelFileError(f"{meta_path}: not valid JSON ({err})") from err
    if not isinstance(record, dict) or record.get("schema_version") != SCHEMA_VERSION:
        version = record.get("schema_version") if isinstance(record, dict) else None
        raise ModelFileError(f"{meta_path}: schema_version {version!r}, expected "
                             f"{SCHEMA_VERSION}")
    learner = record.get("learner")
    if learner not in registry:
        raise ModelFileError(f"{meta_path}: unknown learner {learner!r}, expected one of "
                             f"{sorted(registry)}")
    model = registry[learner](record.get("config") or {})
    try:
        tensors = load_file(str(weights_path))
    except (SafetensorError, OSError, ValueError) as err:
        raise ModelFileError(f"{weights_path}: not a readable safetensors file ({err})") from err
    expected = model.expected_shapes()
    if set(tensors) != set(expected):
        raise ModelFileError(f"{weights_path}: tensors {sorted(tensors)}, expected "
                             f"{sorted(expected)} for learner {learner}")
    for name, shape in expected.items():
        if tuple(tensors[name].shape) != tuple(shape):
            raise ModelFileError(f"{weights_path}: tensor {name} has shape "
                                 f"{tuple(tensors[name].shape)}, expected {tuple(shape)}")
        if not np.isfinite(tensors[name]).all():
            raise ModelFileError(f"{weights_path}: tensor {name} holds non-finite values")
    model.load_tensors({k: np.asarray(v, dtype=np.float64) for k, v in tensors.items()})
    model.meta = record.get("meta") or {}
    return model


def discount_weights(length: int, gamma: float) -> np.ndarray:
    """gamma^k for k = 0..length-1: (length,)."""
    return gamma ** np.arange(length)


def transitions(data: Interactions) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Flatten trajectories to one-step samples: xf, xl, ul, xf_next each (N*S, dim)."""
    n, s = data.uf.shape[:2]
    return (data.xf[:, :-1].reshape(n * s, 4), data.xl[:, :-1].reshape(n * s, 4),
            data.ul.reshape(n * s, 2), data.xf[:, 1:].reshape(n * s, 4))
