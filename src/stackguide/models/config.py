"""Typed configs of the learners (the schemas of ``conf/learner/*.yaml``) and their validation.

Each learner's YAML file starts from its schema (``defaults: [<name>_schema]``), so Hydra
rejects unknown keys and wrong types when it composes; ``validate`` checks ranges and names
the full key (``learner.optim.lr=...: expected ...``). Models are built from plain dicts (as
stored in model.json) through :func:`from_dict`, which applies the same checks.
"""

from __future__ import annotations

import dataclasses
import itertools
from dataclasses import dataclass, field
from typing import Any, TypeVar

from stackguide.base.errors import ConfigError, require
from stackguide.models.mlp import ACTIVATIONS

LBFGS_ITERATIONS = 20  # one L-BFGS "epoch": an optimizer step of up to this many iterations
LBFGS_HISTORY = LBFGS_ITERATIONS  # pairs L-BFGS keeps (torch history_size)
# Upper bounds that keep a training run's time and memory sane (the presets are far below)
# a rate up to this ends in a clean TrainingDiverged when it is too large (the divergence
# guard, tested at 1e12); 1e300 overflowed torch's arithmetic into a traceback
MAX_LR = 1e12
MAX_EPOCHS = 100_000
MAX_BATCH = 10**7  # training items per batch (0: full batch)
MAX_EXPLODE = 1e12
# hidden layers of an MLP; their widths and EDMDc's features are bounded by the memory
# their training needs (TrainConfig.validate, each learner's memory_bytes)
MAX_LAYERS = 16
MIN_BANDWIDTH, MAX_BANDWIDTH = 1e-6, 1e3  # in standardised units (the states have std 1)
MAX_RIDGE = 1e3  # relative to the Gram matrix's mean diagonal
MAX_LIFT, MAX_STEPS = 1000, 1000  # Koopman's lifted dimension; its horizon and stride (steps)


def _at_most(key: str, value: float, top: float, what: str) -> None:
    """A ConfigError naming key unless value <= top (the lower bound is checked before)."""
    require(value <= top, key, value, what)


@dataclass
class OptimConfig:
    """Gradient training shared by the torch learners.

    ``batch_size`` counts training items (trajectories for Koopman, transitions for the NN);
    0 means full batch. ``schedule`` cosine anneals the learning rate to ``lr * final_lr``.
    Training stops with an error when the loss is not finite or an epoch's loss exceeds
    ``explode`` times the best epoch loss so far.
    """

    optimizer: str = "adam"  # adam | sgd | lbfgs
    lr: float = 1e-2
    momentum: float = 0.0  # sgd only
    epochs: int = 1000
    batch_size: int = 0
    schedule: str = "constant"  # constant | cosine
    final_lr: float = 0.01  # cosine: lr at the last epoch, as a fraction of lr
    eval_every: int = 10  # epochs between test-loss evaluations
    explode: float = 1e3

    def validate(self, key: str) -> None:
        require(self.optimizer in ("adam", "sgd", "lbfgs"), f"{key}.optimizer", self.optimizer,
                "one of adam, sgd, lbfgs")
        require(self.lr > 0, f"{key}.lr", self.lr, "a positive learning rate")
        _at_most(f"{key}.lr", self.lr, MAX_LR, f"a learning rate in (0, {MAX_LR:g}]")
        require(0 <= self.momentum < 1, f"{key}.momentum", self.momentum, "a number in [0, 1)")
        require(self.epochs >= 1, f"{key}.epochs", self.epochs, "at least 1")
        _at_most(f"{key}.epochs", self.epochs, MAX_EPOCHS, f"an integer in 1..{MAX_EPOCHS}")
        require(self.batch_size >= 0, f"{key}.batch_size", self.batch_size,
                "a batch size >= 0 (0 = full batch)")
        _at_most(f"{key}.batch_size", self.batch_size, MAX_BATCH,
                 f"a batch size in 0..{MAX_BATCH} (0 = full batch)")
        require(self.optimizer != "lbfgs" or self.batch_size == 0, f"{key}.batch_size",
                self.batch_size, "0 (full batch) with optimizer lbfgs")
        require(self.schedule in ("constant", "cosine"), f"{key}.schedule", self.schedule,
                "one of constant, cosine")
        require(0 < self.final_lr <= 1, f"{key}.final_lr", self.final_lr, "a fraction in (0, 1]")
        require(self.eval_every >= 1, f"{key}.eval_every", self.eval_every, "at least 1")
        _at_most(f"{key}.eval_every", self.eval_every, MAX_EPOCHS,
                 f"an integer in 1..{MAX_EPOCHS} (epochs between evaluations)")
        require(self.explode > 1, f"{key}.explode", self.explode, "a factor > 1")
        _at_most(f"{key}.explode", self.explode, MAX_EXPLODE,
                 f"a factor in (1, {MAX_EXPLODE:g}]")


def _check_hidden(key: str, hidden: list[int]) -> None:
    require(len(hidden) >= 1 and all(h >= 1 for h in hidden), key, list(hidden),
            "a non-empty list of positive layer widths")
    require(len(hidden) <= MAX_LAYERS, key, list(hidden), f"1 to {MAX_LAYERS} layer widths")


def _check_gamma(key: str, gamma: float) -> None:
    require(0 < gamma <= 1, key, gamma, "a discount in (0, 1]")


FLOAT_BYTES = {"float32": 4, "float64": 8}
STATE, INPUTS = 4, 7  # x^F; [x^L, u^L]


def _mlp_bytes(widths: list[int], rows: int, dtype: str, optimizer: str) -> float:
    """Peak bytes of training an MLP of layer ``widths`` on ``rows`` rows at once: activations
    kept for the backward pass (x3: values, gradients, temporaries) and the parameters with
    their gradients and optimizer state (Adam's two moments; L-BFGS's history of pairs)."""
    b = FLOAT_BYTES[dtype]
    params = sum((a + 1) * c for a, c in itertools.pairwise(widths))
    history = {"adam": 2, "sgd": 1, "lbfgs": 2 * LBFGS_HISTORY}[optimizer]
    return 3.0 * rows * sum(widths) * b + (2 + history) * params * b


@dataclass
class DMDConfig:
    """DMD with control: gamma-discounted least squares, closed form."""

    name: str = "dmd"
    gamma: float = 0.9

    def validate(self, key: str = "learner") -> None:
        _check_gamma(f"{key}.gamma", self.gamma)

    def memory_bytes(self, trajectories: int, steps: int) -> tuple[float, str, Any]:
        """(peak bytes of fitting on ``trajectories`` x ``steps`` transitions, the key that
        sets them and its value): the regression's rows of [x, w] and weighted copies."""
        return 4.0 * trajectories * steps * (STATE + INPUTS) * 8, "train.n", trajectories


@dataclass
class EDMDcConfig:
    """EDMD with control on fixed features h(x^F) of the follower's state, closed form.

    ``features``: ``rff`` random Fourier features sqrt(2/D) cos(W s + b), or ``rbf`` Gaussian
    bumps exp(-||s - c||^2 / (2 bandwidth^2)) at centres drawn from the training states; s is
    the standardised state and ``bandwidth`` the length scale in its units.
    """

    name: str = "edmdc"
    features: str = "rbf"
    n_features: int = 100
    bandwidth: float = 1.0
    gamma: float = 0.9
    ridge: float = 1e-8  # Tikhonov weight, relative to the mean diagonal of the Gram matrix

    def validate(self, key: str = "learner") -> None:
        require(self.features in ("rff", "rbf"), f"{key}.features", self.features,
                "one of rff, rbf")
        require(self.n_features >= 1, f"{key}.n_features", self.n_features, "at least 1")
        require(self.bandwidth > 0, f"{key}.bandwidth", self.bandwidth, "a positive length")
        require(MIN_BANDWIDTH <= self.bandwidth <= MAX_BANDWIDTH, f"{key}.bandwidth",
                self.bandwidth, f"a length in [{MIN_BANDWIDTH:g}, {MAX_BANDWIDTH:g}] (in units "
                "of the standardised state: finer or coarser features are 0 or constant)")
        _check_gamma(f"{key}.gamma", self.gamma)
        require(self.ridge >= 0, f"{key}.ridge", self.ridge, "a number >= 0")
        _at_most(f"{key}.ridge", self.ridge, MAX_RIDGE,
                 f"a number in [0, {MAX_RIDGE:g}] (relative to the Gram matrix's mean diagonal)")

    def memory_bytes(self, trajectories: int, steps: int) -> tuple[float, str, Any]:
        """(peak bytes of the fit, the key that sets it and its value): six float64 arrays of
        the lifted states of every transition (states, successors, their distances to the
        centres, weighted copies: tracemalloc measured 4.2 at 200 features), and the Gram
        matrix with its factor."""
        lifted = STATE + self.n_features
        rows = trajectories * steps
        return (6.0 * rows * lifted * 8 + 2.0 * (lifted + INPUTS) ** 2 * 8,
                "learner.n_features", self.n_features)


@dataclass
class KoopmanConfig:
    """Deep Koopman: y = [x^F; h(x^F)], y' = A y + B1 x^L + B2 u^L, x^F = y[:4]. The defaults
    are the fast preset (conf/learner/koopman.yaml).

    ``loss``: ``rollout``, the state-space multi-step loss: from y_0 = g(x^F_s) at the window
    starts s = 0, stride, 2 stride, ... < S the model runs open loop for L = min(horizon,
    S - s) steps, and sum_k gamma^(k-1) ||x^F_{s+k} - C y_k||^2 is averaged over windows;
    ``lifted``, the paper's loss sum_k gamma^k ||g(x_{k+1}) - A g(x_k) - B w_k||^2 with every
    g from the true state (``coord_mean``: the squared residual averaged over the nz
    coordinates instead of summed, as torch's MSELoss does). ``init``: ``lstsq`` sets A, B by
    least squares on the lifted one-step residual given the initial h; ``uniform`` draws them
    from U[0, 1) as the authors did.
    """

    name: str = "koopman"
    hidden: list[int] = field(default_factory=lambda: [40, 40])
    lift_dim: int = 10
    loss: str = "rollout"
    coord_mean: bool = False
    gamma: float = 0.9
    horizon: int = 30
    stride: int = 10
    init: str = "lstsq"
    standardize: bool = True
    dtype: str = "float32"
    optim: OptimConfig = field(default_factory=lambda: OptimConfig(
        optimizer="lbfgs", lr=1.0, epochs=15, eval_every=5))

    def validate(self, key: str = "learner") -> None:
        _check_hidden(f"{key}.hidden", self.hidden)
        require(self.lift_dim >= 0, f"{key}.lift_dim", self.lift_dim, "a dimension >= 0")
        _at_most(f"{key}.lift_dim", self.lift_dim, MAX_LIFT, f"a dimension in 0..{MAX_LIFT}")
        require(self.loss in ("rollout", "lifted"), f"{key}.loss", self.loss,
                "one of rollout, lifted")
        _check_gamma(f"{key}.gamma", self.gamma)
        require(self.horizon >= 1, f"{key}.horizon", self.horizon, "at least 1 step")
        _at_most(f"{key}.horizon", self.horizon, MAX_STEPS, f"1..{MAX_STEPS} steps")
        require(self.stride >= 1, f"{key}.stride", self.stride, "at least 1")
        _at_most(f"{key}.stride", self.stride, MAX_STEPS, f"1..{MAX_STEPS} steps")
        require(self.init in ("lstsq", "uniform"), f"{key}.init", self.init,
                "one of lstsq, uniform")
        require(self.dtype in ("float32", "float64"), f"{key}.dtype", self.dtype,
                "one of float32, float64")
        self.optim.validate(f"{key}.optim")

    def memory_bytes(self, trajectories: int, steps: int) -> tuple[float, str, Any]:
        """(peak bytes of training, the keys that set them and their values): the lift h over
        every state of a batch of trajectories, and the lifted states of its rollouts."""
        batch = min(self.optim.batch_size or trajectories, trajectories)
        rows = batch * (steps + 1)
        widths = [STATE, *self.hidden, self.lift_dim]
        lifted = 3.0 * rows * (STATE + self.lift_dim) * FLOAT_BYTES[self.dtype]
        return (_mlp_bytes(widths, rows, self.dtype, self.optim.optimizer) + lifted,
                "learner.hidden, learner.lift_dim", [list(self.hidden), self.lift_dim])


@dataclass
class NNConfig:
    """One-step MLP [x^F, x^L, u^L] (10) -> x^F' (4) on all transitions; ``residual`` predicts
    x^F' - x^F instead of x^F'. ``activation`` is tanh by default: the planner's Newton-type
    solver needs a smooth model (with ReLU it stalls; docs/results.md). The defaults are
    conf/learner/nn.yaml."""

    name: str = "nn"
    hidden: list[int] = field(default_factory=lambda: [30, 30])
    activation: str = "tanh"
    residual: bool = True
    standardize: bool = True
    dtype: str = "float32"
    optim: OptimConfig = field(default_factory=lambda: OptimConfig(
        lr=1e-2, epochs=40, batch_size=4096, schedule="cosine", eval_every=5))

    def validate(self, key: str = "learner") -> None:
        _check_hidden(f"{key}.hidden", self.hidden)
        require(self.activation in ACTIVATIONS, f"{key}.activation", self.activation,
                f"one of {', '.join(ACTIVATIONS)}")
        require(self.dtype in ("float32", "float64"), f"{key}.dtype", self.dtype,
                "one of float32, float64")
        self.optim.validate(f"{key}.optim")

    def memory_bytes(self, trajectories: int, steps: int) -> tuple[float, str, Any]:
        """(peak bytes of training, the key that sets them and its value): the MLP on a batch
        of transitions."""
        transitions = trajectories * steps
        rows = min(self.optim.batch_size or transitions, transitions)
        widths = [STATE + INPUTS, *self.hidden, STATE]
        return (_mlp_bytes(widths, rows, self.dtype, self.optim.optimizer),
                "learner.hidden", list(self.hidden))


def min_trajectories(cfg: DMDConfig | EDMDcConfig | KoopmanConfig | NNConfig,
                     steps: int) -> tuple[int, str, str]:
    """(the fewest training trajectories of ``steps`` steps the learner ``cfg`` can be fitted
    on, why, the learner key that sets it): a closed-form learner needs a determined least
    squares (at least as many transitions as unknowns per output: the lifted state and the 7
    inputs), EDMDc's RBF centres are drawn without replacement from the training states
    (``steps + 1`` per trajectory); a gradient learner needs one trajectory."""
    if isinstance(cfg, DMDConfig):
        rows = STATE + INPUTS
        return (-(-rows // steps), f"its least squares has {rows} unknowns per output",
                "learner.name")
    if isinstance(cfg, EDMDcConfig):
        rows = STATE + cfg.n_features + INPUTS
        need, why = -(-rows // steps), f"its least squares has {rows} unknowns per output"
        centres = -(-cfg.n_features // (steps + 1))
        if cfg.features == "rbf" and centres > need:
            need, why = centres, (f"its {cfg.n_features} RBF centres are distinct training "
                                  f"states, {steps + 1} per trajectory")
        return need, why, "learner.n_features"
    return 1, "it needs a trajectory", "learner.name"


# One of the learners' schemas: ``from_dict`` returns an instance of the one it is given.
_Schema = TypeVar("_Schema", DMDConfig, EDMDcConfig, KoopmanConfig, NNConfig)


def from_dict(schema: type[_Schema], config: dict[str, Any], learner: str,
              key: str = "learner") -> _Schema:
    """A validated ``schema`` instance from a plain dict (defaults fill missing keys, the
    name defaults to ``learner``).

    Raises ConfigError naming the key for unknown keys, wrong types, bad ranges, or a
    ``name`` that is not ``learner``.
    """
    from omegaconf import OmegaConf
    from omegaconf.errors import OmegaConfBaseException

    try:
        merged = OmegaConf.merge(OmegaConf.structured(schema), {"name": learner, **config})
        obj = OmegaConf.to_object(merged)
    except OmegaConfBaseException as err:
        where = getattr(err, "full_key", None) or getattr(err, "key", None)
        first = str(err).strip().splitlines()[0]
        raise ConfigError(f"{key}.{where}: {first}" if where else first) from None
    require(obj.name == learner, f"{key}.name", obj.name, f"{learner!r} for this learner")
    obj.validate(key)
    return obj


def to_dict(cfg: DMDConfig | EDMDcConfig | KoopmanConfig | NNConfig) -> dict[str, Any]:
    """A learner config as the plain dict stored in model.json."""
    return dataclasses.asdict(cfg)
