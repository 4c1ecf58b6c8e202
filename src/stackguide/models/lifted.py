"""Models linear in a lifted state: the common part of DMD, EDMDc and the Koopman learners.

    y = g(x^F) = [x^F; h(x^F)]           (nz = 4 + nh; DMD has no h)
    y' = A y + B1 x^L + B2 u^L = Theta [y; x^L; u^L],   Theta = [A B1 B2]  (nz, nz + 6)
    x^F = C y = y[:4]

Subclasses define the observables h (``features``) and how Theta and h are fitted; lifting,
stepping (numpy and casadi), the matrices for the planners, the paper's lifted loss and the
closed-form discounted least squares for Theta are shared here.
"""

from __future__ import annotations

from abc import abstractmethod
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from stackguide.data.trajectories import Interactions
from stackguide.models.base import FollowerModel, LinearLift, discount_weights

if TYPE_CHECKING:
    from stackguide.sim.backend import Sym

N_INPUTS = 6  # x^L (4) and u^L (2)
PAPER_GAMMA = 0.9  # the discount of the lifted loss whose values the paper's Table 1 lists


class LiftedLinear(FollowerModel):
    """A FollowerModel whose state is y = [x^F; h(x^F)] and whose step is linear."""

    theta: np.ndarray  # (nz, nz + 6)

    @property
    @abstractmethod
    def n_features(self) -> int:
        """nh, the number of observables beyond x^F."""

    @abstractmethod
    def features(self, xf: np.ndarray) -> np.ndarray:
        """h: follower states (..., 4) -> observables (..., nh), float64."""

    @property
    def state_dim(self) -> int:
        return 4 + self.n_features

    def lift(self, xf: np.ndarray) -> np.ndarray:
        """g(x^F) = [x^F; h(x^F)]: (..., 4) -> (..., nz)."""
        xf = np.asarray(xf, dtype=float)
        return np.concatenate([xf, self.features(xf)], axis=-1)

    def step(self, z: np.ndarray, xl: np.ndarray, ul: np.ndarray) -> np.ndarray:
        return np.concatenate([z, xl, ul], axis=-1) @ self.theta.T

    def step_sym(self, z: Sym, xl: Sym, ul: Sym) -> Sym:
        return ca.mtimes(ca.DM(self.theta), ca.vertcat(z, xl, ul))

    def linear(self) -> LinearLift:
        nz = self.state_dim
        return LinearLift(self.theta[:, :nz].copy(), self.theta[:, nz:nz + 4].copy(),
                          self.theta[:, nz + 4:].copy())

    def spectrum(self) -> np.ndarray:
        """Eigenvalues of A (nz,), complex, sorted by decreasing modulus."""
        eig = np.linalg.eigvals(self.theta[:, :self.state_dim])
        return eig[np.argsort(-np.abs(eig))]

    def diagnostics(self, train: Interactions, test: Interactions) -> dict[str, float]:
        """The paper's lifted loss (gamma 0.9, squared residual averaged over the nz lifted
        coordinates as in the paper preset) on train and test, two collapse measures of h over
        the training states and the spectral radius of A.

        ``h_scale`` is the RMS of h (0 for an embedding shrunk to nothing); ``h_nonaffine`` is
        the share of h's variance that no affine function of x^F explains (near 0 for an
        embedding that is only a linear copy of the state: the lifted states then span no more
        than [x^F; 1] and A is unconstrained off that span). Both are 0 without an h.
        """
        y = self.lift(train.xf)
        x = train.xf.reshape(-1, 4)
        h = y[..., 4:].reshape(len(x), self.n_features)
        nonaffine = 0.0
        if h.size:
            design = np.concatenate([x, np.ones((len(x), 1))], axis=1)
            coef, *_ = np.linalg.lstsq(design, h, rcond=None)
            nonaffine = float((h - design @ coef).var(0).sum() / max(h.var(0).sum(), 1e-300))
        return {"lifted_train": self.lifted_loss(train, PAPER_GAMMA, y=y, coord_mean=True),
                "lifted_test": self.lifted_loss(test, PAPER_GAMMA, coord_mean=True),
                "h_scale": float(np.sqrt(np.mean(h**2))) if h.size else 0.0,
                "h_nonaffine": nonaffine,
                "spectral_radius": float(np.abs(self.spectrum()).max())}

    def lifted_loss(self, data: Interactions, gamma: float, y: np.ndarray | None = None,
                    coord_mean: bool = False) -> float:
        """The paper's loss: mean over trajectories of sum_{k=0}^{S-1} gamma^k
        ||g(x_{k+1}) - A g(x_k) - B1 x^L_k - B2 u^L_k||^2, every g from the true state;
        with ``coord_mean`` the squared norm is divided by nz (a per-coordinate mean).
        ``y`` = lift(data.xf) (N, S+1, nz) if already computed."""
        y = self.lift(data.xf) if y is None else y
        res = y[:, 1:] - lifted_regressors(y, data) @ self.theta.T
        sq = (res**2).mean(-1) if coord_mean else (res**2).sum(-1)
        return float(np.mean(sq @ discount_weights(data.length, gamma)))

    def fit_theta(self, data: Interactions, gamma: float, ridge: float = 0.0) -> np.ndarray:
        """Set Theta to the minimiser of the lifted loss for the current h (closed form);
        returns the lifted training states y (N, S+1, nz)."""
        y = self.lift(data.xf)
        self.theta = discounted_least_squares(lifted_regressors(y, data), y[:, 1:], gamma, ridge)
        return y


def lifted_regressors(y: np.ndarray, data: Interactions) -> np.ndarray:
    """[y_k, x^L_k, u^L_k] for k = 0..S-1 from lifted states y (N, S+1, nz): (N, S, nz + 6)."""
    return np.concatenate([y[:, :-1], data.xl[:, :-1], data.ul], axis=-1)


def discounted_least_squares(phi: np.ndarray, target: np.ndarray, gamma: float,
                             ridge: float = 0.0) -> np.ndarray:
    """argmin_Theta sum_{i,k} gamma^k ||target[i,k] - Theta phi[i,k]||^2
    + ridge * mean(diag G) ||Theta||^2 for phi (N, S, p), target (N, S, q): Theta (q, p).

    Without ridge: lstsq on sqrt-weighted rows (exact, also when phi is rank deficient). With
    ridge: the regularised normal equations, G = sum gamma^k phi phi^T.
    """
    w = np.sqrt(discount_weights(phi.shape[1], gamma))[None, :, None]
    a = (phi * w).reshape(-1, phi.shape[-1])
    b = (target * w).reshape(-1, target.shape[-1])
    if ridge == 0:
        sol, *_ = np.linalg.lstsq(a, b, rcond=None)
        return sol.T
    gram = a.T @ a
    gram[np.diag_indices_from(gram)] += ridge * np.trace(gram) / len(gram)
    return np.linalg.solve(gram, a.T @ b).T
