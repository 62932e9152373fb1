"""Conversions of user input to the arrays the extension reads, and the checks numpy makes
cheap. Every failure is a :class:`PredictiveProjectionError` whose message names the argument."""

from __future__ import annotations

import numbers
from typing import Any

import numpy as np

from ._native import PredictiveProjectionError


def matrix(x: Any, name: str, *, allow_1d_column: bool = False) -> np.ndarray:
    """``x`` as a C-contiguous float64 ``(n, D)`` array; no copy when it already is one."""
    return _two_d(floats(x, name), name, allow_1d_column)


def _two_d(arr: np.ndarray, name: str, allow_1d_column: bool) -> np.ndarray:
    """``arr`` as a C-contiguous ``(n, D)`` array (a 1-D one as a column where allowed)."""
    if arr.ndim == 1 and allow_1d_column:
        arr = arr.reshape(-1, 1)
    if arr.ndim != 2:
        raise PredictiveProjectionError(
            f"{name}: expected a 2-D array (n, D), got shape {arr.shape}; flatten each observation "
            "(for frames: x.reshape(len(x), -1))"
        )
    return np.ascontiguousarray(arr)


#: The element types the fit and the state map read in place (anything else is converted to
#: float64 once): camera frames stay uint8, float32 stays float32.
FRAME_DTYPES = (np.dtype(np.float64), np.dtype(np.float32), np.dtype(np.uint8))


def frames(x: Any, name: str, *, allow_1d_column: bool = False) -> np.ndarray:
    """``x`` as a C-contiguous ``(n, D)`` array of float64, float32 or uint8, kept in its own
    dtype and not copied when it already is one (a memory-mapped ``np.load(...,
    mmap_mode="r")`` array is read in place); any other dtype becomes float64."""
    arr = np.asarray(x)
    return _two_d(arr if arr.dtype in FRAME_DTYPES else floats(arr, name), name, allow_1d_column)


def vector(x: Any, name: str) -> np.ndarray:
    """``x`` as a C-contiguous float64 1-D array."""
    arr = floats(x, name)
    if arr.ndim == 2 and arr.shape[1] == 1:
        arr = arr[:, 0]
    if arr.ndim != 1:
        raise PredictiveProjectionError(f"{name}: expected a 1-D array, got shape {arr.shape}")
    return np.ascontiguousarray(arr)


def floats(x: Any, name: str) -> np.ndarray:
    arr = np.asarray(x)
    if arr.dtype.kind == "c":
        raise PredictiveProjectionError(f"{name}: complex numbers are not states; pass real float64 values")
    if arr.dtype.kind not in "biuf":
        try:
            arr = arr.astype(np.float64)
        except (TypeError, ValueError) as e:
            raise PredictiveProjectionError(f"{name}: cannot read as float64 numbers ({e})") from None
    return np.asarray(arr, dtype=np.float64)


def actions(a: Any, name: str = "actions") -> np.ndarray:
    """Action ids as C-contiguous int64: integers, or floats with integral values (as the
    ``pp`` command accepts); negative ids are rejected by the extension."""
    arr = np.asarray(a)
    if arr.ndim == 2 and arr.shape[1] == 1:
        arr = arr[:, 0]
    if arr.ndim != 1:
        raise PredictiveProjectionError(f"{name}: expected a 1-D array of action ids, got shape {arr.shape}")
    if arr.size == 0:
        return np.zeros(0, dtype=np.int64)
    kind = arr.dtype.kind
    if kind == "b":
        raise PredictiveProjectionError(f"{name}: booleans are not action ids; pass integers 0, 1, 2, ...")
    if kind == "u":
        if int(arr.max()) >= 2**62:
            i = int(np.argmax(arr))
            raise PredictiveProjectionError(f"{name}: element [{i}] is {arr[i]}, implausibly large for an action id")
        return np.ascontiguousarray(arr, dtype=np.int64)
    if kind == "i":
        return np.ascontiguousarray(arr, dtype=np.int64)
    if kind == "f":
        bad = np.flatnonzero(~np.isfinite(arr))
        if bad.size:
            i = int(bad[0])
            raise PredictiveProjectionError(f"{name}: element [{i}] is {arr[i]}, not a finite number")
        frac = np.flatnonzero(arr != np.floor(arr))
        if frac.size:
            i = int(frac[0])
            raise PredictiveProjectionError(
                f"{name}: element [{i}] is {arr[i]}, not an integer; action ids are 0, 1, 2, ..."
            )
        big = np.flatnonzero(np.abs(arr) >= 2.0**62)
        if big.size:
            i = int(big[0])
            raise PredictiveProjectionError(f"{name}: element [{i}] is {arr[i]}, implausibly large for an action id")
        return np.ascontiguousarray(arr, dtype=np.int64)
    raise PredictiveProjectionError(f"{name}: expected integer action ids, got dtype {arr.dtype}")


def flags(t: Any, n: int, name: str = "terminal") -> np.ndarray:
    """Terminal flags as C-contiguous booleans (0/1 and True/False accepted)."""
    arr = np.asarray(t)
    if arr.ndim == 2 and arr.shape[1] == 1:
        arr = arr[:, 0]
    if arr.ndim != 1:
        raise PredictiveProjectionError(f"{name}: expected a 1-D array of flags, got shape {arr.shape}")
    if arr.dtype.kind != "b":
        if arr.dtype.kind not in "iuf" or not np.all((arr == 0) | (arr == 1)):
            raise PredictiveProjectionError(f"{name}: expected booleans (or 0/1), got {arr.dtype} values")
        arr = arr != 0
    if arr.shape[0] != n:
        raise PredictiveProjectionError(f"{name}: {arr.shape[0]} flags for {n} samples; give one per sample")
    return np.ascontiguousarray(arr, dtype=np.bool_)


def count(x: Any, name: str, *, minimum: int = 0) -> int:
    """A non-negative integer setting (numpy integers accepted; bools and floats are not)."""
    if isinstance(x, bool) or not isinstance(x, numbers.Integral):
        raise PredictiveProjectionError(f"{name}: expected an integer, got {x!r}")
    v = int(x)
    if v < minimum:
        raise PredictiveProjectionError(f"{name}: must be at least {minimum}, got {v}")
    if v >= 2**63:
        raise PredictiveProjectionError(f"{name}: must be below 2^63, got {v}")
    return v


def flag(x: Any, name: str) -> bool:
    """A yes/no setting (numpy bools accepted; integers, strings and None are not)."""
    if not isinstance(x, (bool, np.bool_)):
        raise PredictiveProjectionError(f"{name}: expected True or False, got {x!r}")
    return bool(x)


def real(x: Any, name: str) -> float:
    """A real-valued setting (the extension checks its range)."""
    if isinstance(x, bool) or not isinstance(x, numbers.Real):
        raise PredictiveProjectionError(f"{name}: expected a number, got {x!r}")
    return float(x)
