"""Input checks shared by the public entry points.

Every check raises :class:`ValueError` whose message names the argument, the value it got, and
what was expected, so that a user (or the CLI, which prints it on one line) can fix the call.
"""

from __future__ import annotations

import numbers

import numpy as np

__all__ = [
    "as_float_array",
    "check_last_axis",
    "check_positive",
    "check_finite",
    "describe",
]


def describe(value: object, limit: int = 60) -> str:
    """Short printable form of ``value`` for an error message."""
    if isinstance(value, np.ndarray):
        if value.size <= 6:
            text = np.array2string(value, precision=6, separator=", ")
        else:
            text = f"array of shape {value.shape}"
    else:
        text = repr(value)
    text = " ".join(text.split())
    return text if len(text) <= limit else text[: limit - 3] + "..."


def as_float_array(name: str, value: object) -> np.ndarray:
    """``value`` as a float64 array, or a ValueError naming ``name``."""
    if isinstance(value, (str, bytes)):
        raise ValueError(f"{name} must be numeric, got the string {value!r}")
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a numeric array, got {describe(value)} ({exc})") from None
    return arr


def check_finite(name: str, arr: np.ndarray) -> np.ndarray:
    """Raise if ``arr`` has NaN or infinite entries (names the first bad index)."""
    bad = ~np.isfinite(arr)
    if bad.any():
        idx = tuple(int(i) for i in np.argwhere(bad)[0])
        where = idx if arr.ndim > 1 else idx[0]
        raise ValueError(f"{name} must be finite, got {float(arr[idx])} at index {where}")
    return arr


def check_last_axis(name: str, arr: np.ndarray, size: int, what: str) -> np.ndarray:
    """Raise unless ``arr`` has at least one axis and its last axis has ``size`` entries."""
    if arr.ndim == 0 or arr.shape[-1] != size:
        raise ValueError(
            f"{name} must have shape (..., {size}) ({what}), got shape {arr.shape}"
        )
    return arr


def check_positive(name: str, value: object, *, allow_zero: bool = False) -> float:
    """``value`` as a finite positive float (or non-negative with ``allow_zero``)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValueError(f"{name} must be a real number, got {describe(value)}")
    v = float(value)
    ok = np.isfinite(v) and (v >= 0 if allow_zero else v > 0)
    if not ok:
        expect = "a finite number >= 0" if allow_zero else "a finite number > 0"
        raise ValueError(f"{name} must be {expect}, got {v!r}")
    return v
