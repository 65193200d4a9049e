"""Input checks with one message format.

Every check raises ``ValueError`` naming the setting, its value and the
allowed range, e.g. ``r must be in the open interval (0, 1); got r=1.2``.
A wrong type raises ``TypeError``. The CLI prints these messages as they are.
"""

from __future__ import annotations

import math
from numbers import Integral, Real

import numpy as np

__all__ = [
    "check_choice",
    "check_noise",
    "check_finite_array",
    "check_integer",
    "check_open_interval",
    "check_positive",
    "check_same_length",
    "check_uniform_grid",
]


def _show(value) -> str:
    """Text of a value in messages: plain Python numbers, no numpy reprs."""
    if isinstance(value, Integral) and not isinstance(value, bool):
        return repr(int(value))
    if isinstance(value, Real) and not isinstance(value, bool):
        return repr(float(value))
    return repr(value)


def _as_real(name: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, Real):
        raise TypeError(f"{name} must be a real number; got {name}={_show(value)}")
    return float(value)


def check_positive(name: str, value) -> float:
    """Return `value` as float; raise unless it is finite and > 0."""
    v = _as_real(name, value)
    if not (math.isfinite(v) and v > 0):
        raise ValueError(
            f"{name} must be positive and finite; got {name}={_show(value)}")
    return v


def check_open_interval(name: str, value, low: float, high: float) -> float:
    """Return `value` as float; raise unless ``low < value < high``."""
    v = _as_real(name, value)
    if not (low < v < high):
        raise ValueError(
            f"{name} must be in the open interval ({low:g}, {high:g}); "
            f"got {name}={_show(value)}"
        )
    return v


def check_integer(name: str, value, minimum: int) -> int:
    """Return `value` as int; raise unless it is an integer >= `minimum`."""
    if isinstance(value, bool) or not isinstance(value, Integral):
        if isinstance(value, Real) and float(value).is_integer():
            value = int(value)
        else:
            raise TypeError(f"{name} must be an integer; got {name}={_show(value)}")
    if value < minimum:
        raise ValueError(
            f"{name} must be an integer >= {minimum}; got {name}={_show(value)}")
    return int(value)


def check_choice(name: str, value, choices) -> str:
    """Return `value`; raise unless it is one of `choices`."""
    if value not in choices:
        listed = ", ".join(repr(c) for c in choices)
        raise ValueError(f"{name} must be one of {listed}; got {name}={_show(value)}")
    return value


def check_finite_array(name: str, values) -> np.ndarray:
    """Return `values` as a 1-D float array; raise on NaN/inf, naming the row."""
    a = np.asarray(values, dtype=float)
    if a.ndim != 1:
        raise ValueError(f"{name} must be one-dimensional; got shape {a.shape}")
    bad = np.flatnonzero(~np.isfinite(a))
    if bad.size:
        i = int(bad[0])
        raise ValueError(
            f"{name} must be finite; got {name}[{i}]={float(a[i])!r} "
            f"(row {i}, {bad.size} non-finite value(s) in all)"
        )
    return a


def check_same_length(**arrays) -> int:
    """Return the common length of the given arrays; raise if they differ."""
    lengths = {k: len(v) for k, v in arrays.items()}
    if len(set(lengths.values())) > 1:
        listed = ", ".join(f"len({k})={n}" for k, n in lengths.items())
        raise ValueError(f"arrays must have equal lengths; got {listed}")
    return next(iter(lengths.values()))


def check_uniform_grid(name: str, t, rtol: float = 1e-2, row_offset: int = 0) -> float:
    """Return the step of the time vector `t`; raise if it is not uniform.

    Every step must be within `rtol` of the median step (1 %: time columns
    of real recordings are printed with few digits, e.g. 0.000333 and
    0.000334 at 3 kHz; a missing sample doubles a step). The step returned
    is the mean over the record. Rows in messages are array indices plus
    `row_offset` (1 for data files, whose first data row is row 1).
    """
    t = np.asarray(t, dtype=float)
    if t.size < 2:
        raise ValueError(f"{name} must have at least 2 samples; got {t.size}")
    steps = np.diff(t)
    # checked against the median step, so one shifted sample is reported
    # where it is; the grid's step is the mean (most accurate for uniform t)
    ref = float(np.median(steps))
    dt = (t[-1] - t[0]) / (t.size - 1)
    if not dt > 0:
        raise ValueError(f"{name} must be increasing; got step {_show(dt)}")
    bad = np.flatnonzero(np.abs(steps - ref) > rtol * abs(ref))
    if bad.size:
        i = int(bad[0])
        raise ValueError(
            f"{name} must be a uniform grid (step {ref:.6g} within rtol {rtol:g}); "
            f"got step {steps[i]:.6g} between rows {i + row_offset} and "
            f"{i + 1 + row_offset}"
        )
    return float(dt)


def check_noise(noise) -> float:
    """Return the sensor noise level; raise unless it is finite and >= 0."""
    v = _as_real("noise", noise)
    if not (math.isfinite(v) and v >= 0):
        raise ValueError(f"noise must be >= 0 and finite; got noise={_show(noise)}")
    return v
