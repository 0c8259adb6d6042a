"""Validation helpers used at the public boundary (raise :class:`InvalidInputError`)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from da3c_opt.errors import InvalidInputError

FloatArray = NDArray[np.float64]


#: dtype kinds that are not real numbers: complex, strings, void, booleans, datetimes, timedeltas
_NOT_NUMERIC = "cUSVbMm"
#: what a finite value too large for the computation gets told
OUT_OF_RANGE = "values in range (finite, but so large that the computation overflows)"
#: element types refused inside object arrays and nested sequences
_NOT_NUMBER_TYPES = (complex, str, bytes, bool, np.bool_, np.datetime64, np.timedelta64)


def not_finite_error(arr: Any, name: str, value: Any) -> InvalidInputError:
    """The error for an array whose sum is not finite: NaN/inf entries, or finite entries so
    large that sums over them overflow float64 ("out of range")."""
    if bool(np.isfinite(np.asarray(arr, dtype=float)).all()):
        return InvalidInputError(name, OUT_OF_RANGE, value)
    return InvalidInputError(name, "finite values (no NaN or inf)", value)


def _to_float_array(value: Any, name: str) -> FloatArray:
    if isinstance(value, (str, bytes, bool, np.bool_)):
        raise InvalidInputError(name, "a numeric array", value)
    try:
        raw = np.asarray(value)
        # complex parts would be dropped, strings parsed, booleans and datetimes counted by a
        # float cast: reject them
        if raw.dtype.kind in _NOT_NUMERIC or (
            raw.dtype.kind == "O" and any(isinstance(x, _NOT_NUMBER_TYPES) for x in raw.flat)
        ):
            raise TypeError(f"dtype {raw.dtype} is not real numeric")
        if raw.dtype.kind in "fiu" and isinstance(value, (list, tuple)) and _has_bool(value):
            raise TypeError("booleans are not numbers")
        return raw.astype(np.float64, copy=False)
    except (TypeError, ValueError, OverflowError) as exc:
        raise InvalidInputError(name, f"a real numeric array ({exc})", value) from None


def _has_bool(seq: Any) -> bool:
    """Whether a nested list/tuple holds a bool (numpy casts [True, 2.0] to floats silently)."""
    for x in seq:
        if isinstance(x, (bool, np.bool_)) or (isinstance(x, (list, tuple)) and _has_bool(x)):
            return True
    return False


def as_array(
    value: Any,
    name: str,
    ndim: int | None = None,
    shape: Sequence[int | None] | None = None,
    allow_empty: bool = False,
) -> FloatArray:
    """Convert ``value`` to a finite float64 array, checking its dimension and shape.

    ``shape`` entries that are ``None`` match any length. Booleans, complex numbers, strings and
    datetimes/timedeltas are not numbers and are refused.
    """
    if type(value) is np.ndarray and value.dtype == np.float64:
        arr = value  # fast path: already a float array
    else:
        arr = _to_float_array(value, name)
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
    # one reduction instead of isfinite + all: any NaN/inf makes the sum non-finite (finite
    # values whose sum overflows are refused too, as out of range)
    if not math.isfinite(float(np.add.reduce(arr, axis=None))):
        raise not_finite_error(arr, name, value)
    return arr


def as_flag(value: Any, name: str) -> bool:
    """A real boolean (``bool`` or ``numpy.bool_``); 0/1, strings and arrays are refused."""
    if type(value) is bool:
        return value
    if isinstance(value, np.bool_):
        return bool(value)
    raise InvalidInputError(name, f"a boolean (True or False), got {type(value).__name__}", value)


def float_list(
    value: Any, name: str, size: int, column: bool = False, huge_ok: bool = False
) -> list[float]:
    """A finite vector of ``size`` entries as a list of Python floats, with the checks and
    messages of :func:`as_vector` at the cost of a few Python operations for small vectors.

    With ``column``, an (size, 1) column is accepted too and flattened (pycapacity's convention
    for limits). Finite entries whose sum overflows are refused as out of range, unless
    ``huge_ok`` (for values that are only rescaled, such as directions).
    """
    if type(value) is np.ndarray and value.dtype == np.float64 and value.ndim == 1:
        lst = value.tolist()
    elif type(value) is list and all(type(x) is float or type(x) is int for x in value):
        try:
            lst = [float(x) for x in value]
        except OverflowError:
            raise InvalidInputError(name, OUT_OF_RANGE, value) from None
    else:
        arr = _to_float_array(value, name)
        if column and arr.ndim == 2 and arr.shape[1] == 1:
            arr = arr[:, 0]
        lst = as_array(arr, name, ndim=1, shape=(size,)).tolist()
    if len(lst) != size:
        raise InvalidInputError(name, f"shape ({size},), got {np.shape(value)}", value)
    if not math.isfinite(sum(lst)) and not (huge_ok and all(map(math.isfinite, lst))):
        raise not_finite_error(lst, name, value)
    return lst


def unit_floats(value: Any, name: str, size: int, tol: float = 1e-12) -> list[float]:
    """A finite non-zero direction of ``size`` entries, normalised to unit length, as floats.

    The norm is :func:`math.hypot`, which scales by the largest |entry| first, so no square
    overflows or underflows (``[1e200, 1e200]`` is a valid direction). Norm <= ``tol`` is refused
    as zero.
    """
    lst = float_list(value, name, size, huge_ok=True)
    norm = math.hypot(*lst)  # scaled internally: neither overflows nor underflows
    if norm > tol:
        return [x / norm for x in lst]
    raise InvalidInputError(name, "a non-zero direction", value)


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
    if isinstance(value, (bool, np.bool_, np.datetime64, np.timedelta64)):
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
    """A finite non-zero vector, returned normalised to unit length (overflow-free, see
    :func:`unit_floats`)."""
    arr = as_vector(value, name, size)
    return np.array(unit_floats(arr, name, arr.shape[0], tol))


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
