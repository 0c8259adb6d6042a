"""Radial basis function features Φ_k for the uncertainty term U_k = W_φk*ᵀ Φ_k.

The paper (``eqn:actual_model``) approximates the unmodelled nonlinearity of each robot's
channel with an RBF network plus an output bias, but gives neither the network's input nor its
centres and widths. Here the input is (a selection of) the measured object velocity ẋ_o and

    Φ(z) = [exp(−‖z − c_1‖² / (2 σ_1²)), …, exp(−‖z − c_p‖² / (2 σ_p²)), 1]

(the trailing 1 is the output bias; ``bias=False`` drops it).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from da3c_opt._validate import (
    FloatArray,
    as_array,
    as_positive_scalar,
    as_positive_vector,
    as_vector,
)
from da3c_opt.errors import InvalidInputError


@dataclass(frozen=True)
class RBFConfig:
    """Gaussian RBF features.

    Attributes:
        centres: (p, q) centres c_i in the input space (units of the input, e.g. m/s).
        widths: σ_i (p,) or a scalar, > 0 (same units).
        bias: append the constant output-bias feature 1.
        input_indices: which components of ẋ_o form the input z (q of them; default all, which
            requires q = d).
    """

    centres: Any
    widths: Any
    bias: bool = True
    input_indices: tuple[int, ...] | None = None

    def __post_init__(self) -> None:
        c = as_array(self.centres, "rbf.centres", ndim=2)
        p, q = c.shape
        if np.ndim(self.widths) == 0:
            w = np.full(p, as_positive_scalar(self.widths, "rbf.widths"))
        else:
            w = as_positive_vector(self.widths, "rbf.widths", p)
        object.__setattr__(self, "centres", c)
        object.__setattr__(self, "widths", w)
        if self.input_indices is not None:
            idx = tuple(int(i) for i in self.input_indices)
            if len(idx) != q or any(i < 0 for i in idx):
                raise InvalidInputError(
                    "rbf.input_indices", f"{q} non-negative indices (one per centre column)", idx
                )
            object.__setattr__(self, "input_indices", idx)

    @property
    def n_features(self) -> int:
        """Length of Φ: p centres (+1 for the bias)."""
        return int(self.centres.shape[0]) + (1 if self.bias else 0)

    @property
    def input_dim(self) -> int:
        """q, the dimension of the RBF input z."""
        return int(self.centres.shape[1])

    @staticmethod
    def grid(
        lows: Any,
        highs: Any,
        counts: Any,
        width: float | None = None,
        bias: bool = True,
        input_indices: tuple[int, ...] | None = None,
    ) -> RBFConfig:
        """Centres on a regular grid (counts[j] points over [lows[j], highs[j]] per input axis);
        width defaults to the largest grid spacing."""
        lo = as_vector(lows, "lows")
        hi = as_vector(highs, "highs", lo.shape[0])
        n = [int(c) for c in np.atleast_1d(counts)]
        if len(n) != lo.shape[0] or any(c < 1 for c in n):
            raise InvalidInputError("counts", f"{lo.shape[0]} positive integers", counts)
        axes = [np.linspace(a, b, c) for a, b, c in zip(lo, hi, n, strict=True)]
        mesh = np.meshgrid(*axes, indexing="ij")
        centres = np.stack([m.ravel() for m in mesh], axis=1)
        if width is None:
            spacing = [
                (b - a) / (c - 1) if c > 1 else 0.0 for a, b, c in zip(lo, hi, n, strict=True)
            ]
            width = max(max(spacing), 1e-3)
        return RBFConfig(centres=centres, widths=width, bias=bias, input_indices=input_indices)


class RBFFeatures:
    """Precomputed evaluator of Φ for one :class:`RBFConfig` and state dimension d."""

    __slots__ = ("_c", "_inv2s2", "_idx", "_bias", "n_features")

    def __init__(self, config: RBFConfig, d: int) -> None:
        idx = config.input_indices
        if idx is None:
            if config.input_dim != d:
                raise InvalidInputError(
                    "rbf.centres",
                    f"{d} columns (one per state component) or explicit input_indices",
                    config.centres.shape,
                )
            self._idx: np.ndarray | None = None
        else:
            if max(idx) >= d:
                raise InvalidInputError("rbf.input_indices", f"indices < {d}", idx)
            self._idx = np.array(idx, dtype=np.intp)
        self._c = np.array(config.centres, dtype=float)
        self._inv2s2 = 1.0 / (2.0 * np.asarray(config.widths, dtype=float) ** 2)
        self._bias = config.bias
        self.n_features = config.n_features

    def __call__(self, xdot: FloatArray) -> FloatArray:
        """Φ (n_features,) at the object velocity ẋ_o (d,)."""
        z = xdot if self._idx is None else xdot[self._idx]
        diff = self._c - z
        phi = np.exp(-np.einsum("pq,pq->p", diff, diff) * self._inv2s2)
        if self._bias:
            return np.append(phi, 1.0)
        return phi


def rbf_features(config: RBFConfig, xdot: Any) -> FloatArray:
    """Φ (n_features,) of ``config`` at ẋ_o (d,) (validating convenience wrapper)."""
    x = as_vector(xdot, "xdot")
    return RBFFeatures(config, x.shape[0])(x)


__all__ = ["RBFConfig", "RBFFeatures", "rbf_features"]
