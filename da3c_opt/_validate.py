"""Validation helpers used at the public boundary (raise :class:`InvalidInputError`)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from da3c_opt.errors import InvalidInputError

FloatArray = NDArray[np.float64]


def as_array(
    value: Any,
    name: str,
    ndim: int | None = None,
    shape: Sequence[int | None] | None = None,
    allow_empty: bool = False,
) -> FloatArray:
    """Convert ``value`` to a finite float64 array, checking its dimension and shape.

    ``shape`` entries that are ``None`` match any length.
    """
    if type(value) is np.ndarray and value.dtype == np.float64:
        arr = value  # fast path: already a float array
    else:
        if isinstance(value, (str, bytes)):
            raise InvalidInputError(name, "a numeric array", value)
        try:
            raw = np.asarray(value)
            # complex parts would be dropped and strings parsed by a float cast: reject them
            if raw.dtype.kind in "cUSVM" or (
                raw.dtype.kind == "O"
                and any(isinstance(x, (complex, str, bytes)) for x in raw.flat)
            ):
                raise TypeError(f"dtype {raw.dtype} is not real numeric")
            arr = raw.astype(np.float64, copy=False)
        except (TypeError, ValueError) as exc:
            raise InvalidInputError(name, f"a real numeric array ({exc})", value) from None
    if ndim is not None and arr.ndim != ndim:
        raise InvalidInputError(name, f"a {ndim}-D array, got shape {arr.shape}", value)
    if shape is not None:
        if arr.ndim != len(shape) or any(
            s is not None and s != a for s, a in zip(shape, arr.shape, strict=False)
        ):
            want = "(" + ", ".join("*" if s is None else str(s) for s in shape) + ")"
            raise InvalidInputError(name, f"shape {want}, got {arr.shape}", value)
    if arr.size == 0 and not allow_empty:
        raise InvalidInputError(name, "a non-empty array", value)
    # one reduction instead of isfinite + all: any NaN/inf makes the sum non-finite
    # (finite values above ~1e308 that overflow the sum are rejected too)
    if not math.isfinite(float(np.add.reduce(arr, axis=None))):
        raise InvalidInputError(name, "finite values (no NaN or inf)", value)
    return arr


def as_vector(value: Any, name: str, size: int | None = None) -> FloatArray:
    """A finite 1-D float vector of the given size."""
    return as_array(value, name, ndim=1, shape=None if size is None else (size,))


def as_positive_vector(value: Any, name: str, size: int | None = None) -> FloatArray:
    """A finite 1-D float vector with every entry strictly positive."""
    arr = as_vector(value, name, size)
    if arr.min() <= 0.0:
        raise InvalidInputError(name, "strictly positive entries", value)
    return arr


def as_positive_scalar(value: Any, name: str, allow_zero: bool = False) -> float:
    """A finite float > 0 (or >= 0 with ``allow_zero``)."""
    if isinstance(value, bool):
        raise InvalidInputError(name, "a number", value)
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise InvalidInputError(name, "a number", value) from None
    if not np.isfinite(x):
        raise InvalidInputError(name, "a finite number", value)
    if x < 0.0 or (x == 0.0 and not allow_zero):
        raise InvalidInputError(
            name, "a non-negative number" if allow_zero else "a positive number", value
        )
    return x


def as_direction(value: Any, name: str, size: int | None = None, tol: float = 1e-12) -> FloatArray:
    """A finite non-zero vector, returned normalised to unit length."""
    arr = as_vector(value, name, size)
    norm = math.sqrt(float(arr @ arr))
    if norm <= tol:
        raise InvalidInputError(name, "a non-zero direction", value)
    return arr / norm


def as_spd(value: Any, name: str, size: int | None = None, tol: float = 1e-12) -> FloatArray:
    """A finite symmetric positive-definite matrix (symmetry to 1e-9 relative)."""
    arr = as_array(value, name, ndim=2)
    if arr.shape[0] != arr.shape[1] or (size is not None and arr.shape[0] != size):
        want = f"({size}, {size})" if size is not None else "a square matrix"
        raise InvalidInputError(name, f"shape {want}, got {arr.shape}", value)
    scale = max(1.0, float(np.max(np.abs(arr))))
    if not np.allclose(arr, arr.T, atol=1e-9 * scale, rtol=0.0):
        raise InvalidInputError(name, "a symmetric matrix", value)
    sym = 0.5 * (arr + arr.T)
    eig = np.linalg.eigvalsh(sym)
    if eig[0] <= tol * scale:
        raise InvalidInputError(
            name, f"a positive-definite matrix (smallest eigenvalue {eig[0]:.3g})", value
        )
    return sym
