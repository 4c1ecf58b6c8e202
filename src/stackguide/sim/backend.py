"""The two array backends of the formulas written once: numpy and casadi.

A formula (the unicycle step, the clearance, the follower's cost, the leader's control cost)
is one Python function over the *components* of its vectors, using only + - * / ** and the
functions of a :class:`Backend`. With ``NUMPY`` a component is an array batched over leading
axes (``x[..., i]``); with ``CASADI`` it is an SX/MX scalar of a column vector (``x[i]``).
``split`` and ``stack`` convert between a vector and its components.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TypeAlias

import casadi as ca
import numpy as np

# A casadi expression of the ``*_sym`` functions (the planners build SX; MX works alike).
Sym: TypeAlias = ca.SX | ca.MX
# A vector or component of a formula written once: a numpy array or a casadi expression.
Value: TypeAlias = np.ndarray | ca.SX | ca.MX


@dataclass(frozen=True)
class Backend:
    """Elementwise functions and the vector <-> components conversion of one array library."""

    name: str
    sqrt: Callable
    cos: Callable
    sin: Callable
    abs: Callable
    maximum: Callable
    split: Callable  # vector (..., n) or (n, 1) -> list of its n components
    stack: Callable  # list of components -> vector (..., n) or (n, 1)


NUMPY = Backend("numpy", np.sqrt, np.cos, np.sin, np.abs, np.maximum,
                split=lambda x: [x[..., i] for i in range(x.shape[-1])],
                stack=lambda parts: np.stack(parts, axis=-1))
CASADI = Backend("casadi", ca.sqrt, ca.cos, ca.sin, ca.fabs, ca.fmax,
                 split=lambda x: [x[i] for i in range(x.shape[0])],
                 stack=lambda parts: ca.vertcat(*parts))
