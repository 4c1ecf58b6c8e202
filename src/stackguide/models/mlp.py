"""Multilayer perceptrons shared by the learners: trained in torch, evaluated in numpy and casadi.

An MLP is a list of layers (W (out, in), b (out,)) with an activation between layers (ReLU or
tanh) and a linear output layer, applied to standardised inputs (x - mean) / scale. tanh makes
the net smooth, which a Newton-type planner needs: with ReLU its Hessian is zero almost
everywhere and undefined at the kinks. The same weights run in three
places: torch (training, float32 or float64), numpy (float64 prediction) and casadi (the
symbolic step the planners use), so all three compute the same function.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    import torch

    from stackguide.sim.backend import Sym

ACTIVATIONS = ("relu", "tanh")


@dataclass
class MLP:
    """Weights of an MLP with sizes [n_in, h_1, ..., n_out] (numpy float64).

    ``weights[i]`` is (sizes[i+1], sizes[i]), ``biases[i]`` is (sizes[i+1],); ``mean`` and
    ``scale`` (n_in,) standardise the input; ``activation`` is one of ``ACTIVATIONS``.
    """

    weights: list[np.ndarray]
    biases: list[np.ndarray]
    mean: np.ndarray
    scale: np.ndarray
    activation: str = "relu"

    @staticmethod
    def shapes(sizes: list[int], prefix: str) -> dict[str, tuple[int, ...]]:
        """The tensor shapes of an MLP of these sizes, named ``<prefix>.w<i>`` etc."""
        out: dict[str, tuple[int, ...]] = {f"{prefix}.mean": (sizes[0],),
                                           f"{prefix}.scale": (sizes[0],)}
        for i in range(len(sizes) - 1):
            out[f"{prefix}.w{i}"] = (sizes[i + 1], sizes[i])
            out[f"{prefix}.b{i}"] = (sizes[i + 1],)
        return out

    def tensors(self, prefix: str) -> dict[str, np.ndarray]:
        out = {f"{prefix}.mean": self.mean, f"{prefix}.scale": self.scale}
        for i, (w, b) in enumerate(zip(self.weights, self.biases, strict=True)):
            out[f"{prefix}.w{i}"], out[f"{prefix}.b{i}"] = w, b
        return out

    @classmethod
    def from_tensors(cls, tensors: dict[str, np.ndarray], prefix: str, n_layers: int,
                     activation: str = "relu") -> MLP:
        return cls([tensors[f"{prefix}.w{i}"] for i in range(n_layers)],
                   [tensors[f"{prefix}.b{i}"] for i in range(n_layers)],
                   tensors[f"{prefix}.mean"], tensors[f"{prefix}.scale"], activation)

    @classmethod
    def init(cls, sizes: list[int], rng: np.random.Generator, mean: np.ndarray | None = None,
             scale: np.ndarray | None = None, activation: str = "relu") -> MLP:
        """torch.nn.Linear's default initialisation, U(-1/sqrt(fan_in), 1/sqrt(fan_in)) for
        weights and biases, drawn from ``rng`` (so a seed fixes the net)."""
        weights, biases = [], []
        for n_in, n_out in itertools.pairwise(sizes):
            bound = 1.0 / np.sqrt(n_in)
            weights.append(rng.uniform(-bound, bound, (n_out, n_in)))
            biases.append(rng.uniform(-bound, bound, n_out))
        mean = np.zeros(sizes[0]) if mean is None else np.asarray(mean, dtype=float)
        scale = np.ones(sizes[0]) if scale is None else np.asarray(scale, dtype=float)
        return cls(weights, biases, mean, scale, activation)

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """Inputs (..., n_in) -> outputs (..., n_out), float64."""
        a = (np.asarray(x, dtype=float) - self.mean) / self.scale
        for i, (w, b) in enumerate(zip(self.weights, self.biases, strict=True)):
            a = a @ w.T + b
            if i < len(self.weights) - 1:
                a = np.maximum(a, 0.0) if self.activation == "relu" else np.tanh(a)
        return a

    def sym(self, x: Sym) -> Sym:
        """casadi: input column (n_in, 1) -> output column (n_out, 1)."""
        import casadi as ca

        a = (x - ca.DM(self.mean)) / ca.DM(self.scale)
        for i, (w, b) in enumerate(zip(self.weights, self.biases, strict=True)):
            a = ca.mtimes(ca.DM(w), a) + ca.DM(b)
            if i < len(self.weights) - 1:
                a = ca.fmax(a, 0) if self.activation == "relu" else ca.tanh(a)
        return a

    # ------------------------------------------------------------------ torch
    def torch_params(self, dtype: torch.dtype) -> list:
        """Trainable torch copies [w0, b0, w1, b1, ...] (requires_grad)."""
        import torch

        out = []
        for w, b in zip(self.weights, self.biases, strict=True):
            out += [torch.tensor(w, dtype=dtype, requires_grad=True),
                    torch.tensor(b, dtype=dtype, requires_grad=True)]
        return out

    def torch_forward(self, params: list, x: torch.Tensor) -> torch.Tensor:
        """torch: inputs (..., n_in) -> outputs (..., n_out) with the given trainable params."""
        import torch

        a = (x - torch.as_tensor(self.mean, dtype=x.dtype)) / torch.as_tensor(self.scale,
                                                                               dtype=x.dtype)
        n = len(params) // 2
        for i in range(n):
            a = torch.nn.functional.linear(a, params[2 * i], params[2 * i + 1])
            if i < n - 1:
                a = torch.relu(a) if self.activation == "relu" else torch.tanh(a)
        return a

    def set_from_torch(self, params: list) -> None:
        """Copy trained torch params back as float64 numpy arrays."""
        self.weights = [p.detach().cpu().double().numpy() for p in params[0::2]]
        self.biases = [p.detach().cpu().double().numpy() for p in params[1::2]]


def standardiser(x: np.ndarray, eps: float = 1e-8) -> tuple[np.ndarray, np.ndarray]:
    """Mean and standard deviation over all leading axes of x (..., d): two (d,) arrays."""
    flat = np.asarray(x, dtype=float).reshape(-1, x.shape[-1])
    return flat.mean(0), np.maximum(flat.std(0), eps)
