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
    "MAX_FILTER_ORDER",
    "MAX_N_W",
    "MAX_RIPPLE_DB",
    "MIN_RIPPLE_DB",
    "MAX_SAMPLES",
    "MAX_STATE_BYTES",
    "MAX_SUBSTEPS",
    "MAX_UNKNOWNS",
    "check_choice",
    "check_noise",
    "check_finite_array",
    "check_integer",
    "check_nonnegative",
    "check_open_interval",
    "check_positive",
    "check_record",
    "check_samples",
    "check_run_length",
    "check_state_memory",
    "check_same_length",
    "check_sequence",
    "check_uniform_grid",
]


#: Limits of what a run or an estimate may ask for (docs/command-line.md, "Limits"): beyond
#: them a run does not fit in memory or time, or the numerics overflow.
MAX_SAMPLES = 10_000_000  # samples per run
MAX_SEEDS = 10_000  # seeds per study (compare, sweep, tune)
MAX_STATE_BYTES = 4e9  # every engine records the loop state at every sample
MAX_SUBSTEPS = 1000  # RK4 sub-steps per sample
# Chebyshev pass-band ripple: 10 dB already lets the gain vary by a factor
# 3.2 in the pass band; scipy's cheby1 overflows at ~3e3 dB
MAX_RIPPLE_DB = 10.0
MIN_RIPPLE_DB = 0.01  # below, cheby1's ripple factor sqrt(10**(r/10) - 1) -> 0
MAX_FILTER_ORDER = 10  # Chebyshev order
MAX_UNKNOWNS = 50  # unknowns of a model
MAX_N_W = 50  # weighting functions of the modulating estimator
# integers beyond 2**53 are not exact in float64, and the blocks keep their
# counters in float64 state vectors (numba's int64 fails at 2**63)
_MAX_INT = 2**53


def _show(value) -> str:
    """Text of a value in messages: plain Python numbers, no numpy reprs."""
    if isinstance(value, Integral) and not isinstance(value, bool):
        return repr(int(value)) if abs(value) <= 2**53 else f"{float(value):g}"
    if isinstance(value, Real) and not isinstance(value, bool):
        return repr(float(value))
    return repr(value)


def _as_real(name: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, Real):
        raise TypeError(f"{name} must be a real number; got {name}={_show(value)}")
    return float(value)


def check_positive(name: str, value, maximum: float | None = None,
                   unit: str = "", minimum: float = 0.0) -> float:
    """Return `value` as float; raise unless it is finite and > 0.

    With `maximum`, also unless ``minimum <= value <= maximum`` (in `unit`,
    for the message; ``minimum`` 0 means > 0).
    """
    v = _as_real(name, value)
    if maximum is not None and not ((0 < v if minimum == 0 else minimum <= v)
                                    and v <= maximum):
        unit = f" {unit}" if unit else ""
        low = "(0" if minimum == 0 else f"[{minimum:g}"
        raise ValueError(
            f"{name} must be in {low}, {maximum:g}]{unit}; got {name}={_show(value)}")
    if not (math.isfinite(v) and v > 0):
        raise ValueError(
            f"{name} must be positive and finite; got {name}={_show(value)}")
    return v


def check_nonnegative(name: str, value) -> float:
    """Return `value` as float; raise unless it is finite and >= 0."""
    v = _as_real(name, value)
    if not (math.isfinite(v) and v >= 0):
        raise ValueError(
            f"{name} must be finite and >= 0; got {name}={_show(value)}")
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


def check_unit_interval(name: str, value) -> float:
    """Return `value` as float; raise unless ``0 <= value < 1`` (a rate)."""
    v = _as_real(name, value)
    if not 0 <= v < 1:
        raise ValueError(f"{name} must be in [0, 1); got {name}={_show(value)}")
    return v


def check_integer(name: str, value, minimum: int, maximum: int | None = None,
                  why: str = "", *, flag: bool = False) -> int:
    """Return `value` as int; raise unless it is an integer >= `minimum`.

    With `maximum`, also unless it is <= `maximum`; `why` says where the
    maximum comes from (e.g. "the run's samples"). A bool is refused
    (TypeError) unless the setting is a `flag` (0 or 1, True or False).
    """
    shown = _show(value)
    if isinstance(value, bool) and not flag:
        raise TypeError(f"{name} must be an integer, not a bool; got {name}={shown}")
    if isinstance(value, bool) or not isinstance(value, Integral):
        if isinstance(value, Real) and float(value).is_integer():
            value = int(value)
        else:
            raise TypeError(f"{name} must be an integer; got {name}={shown}")
    if maximum is None and value > _MAX_INT:
        maximum, why = _MAX_INT, why or "exact in float64"
    if value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}; got {name}={shown}")
    if maximum is not None and value > maximum:
        reason = f" ({why})" if why else ""
        raise ValueError(f"{name} must be an integer in [{minimum}, {maximum}]"
                         f"{reason}; got {name}={shown}")
    return int(value)


def check_run_length(t_sim, dt) -> int:
    """Return the number of samples ``round(t_sim / dt) + 1`` of a run.

    Raise unless it is at most `MAX_SAMPLES`. Checked in floating point
    first: ``t_sim / dt`` may be too large for an integer.
    """
    ratio = float(t_sim) / float(dt)
    if not ratio + 1 <= MAX_SAMPLES:
        raise ValueError(
            f"t_sim must give at most {MAX_SAMPLES} samples of dt={_show(dt)} "
            f"(t_sim <= {(MAX_SAMPLES - 1) * float(dt):g}); got t_sim={_show(t_sim)}"
            f" ({ratio + 1:.3g} samples)")
    return int(round(ratio)) + 1


def check_state_memory(t_sim, dt, n_samples: int, n_states: int,
                       states: str = "") -> None:
    """Raise unless the recorded state, samples x `n_states` x 8 bytes, is at
    most `MAX_STATE_BYTES`; `states` names what sets `n_states`."""
    need = 8.0 * n_samples * n_states
    if need > MAX_STATE_BYTES:
        most = max(int(MAX_STATE_BYTES // (8 * n_states)) - 1, 0) * float(dt)
        raise ValueError(
            f"t_sim must keep the recorded loop state within "
            f"{MAX_STATE_BYTES / 1e9:g} GB ({n_states} states{states} x 8 B per "
            f"sample: t_sim <= {most:g} for dt={_show(dt)}); got "
            f"t_sim={_show(t_sim)} ({n_samples} samples, {need / 1e9:.3g} GB)")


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


def check_sequence(name: str, values, names) -> list:
    """Return `values` as a list; raise unless it holds one value per name."""
    try:
        items = list(values)
    except TypeError:
        items = None
    if items is None or len(items) != len(names):
        raise ValueError(f"{name} must hold {len(names)} values ({', '.join(names)}); "
                         f"got {name}={_show(values)}")
    return items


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


def check_record(t, u, y, *, min_samples: int = 2, name_of_min: str | None = None):
    """Return a recording as float arrays and its time step; raise if it is bad.

    The data check of every offline path: `t`, `u`, `y` of equal length,
    one-dimensional and finite, `t` a uniform grid (`check_uniform_grid`),
    and at least `min_samples` samples. `name_of_min` says which setting
    sets `min_samples`, for the message: ``'M + N_rts'`` gives "data must
    have at least M + N_rts = 202 samples; got 100".

    Returns
    -------
    t, u, y : ndarray
    dt : float
        The mean step of `t`.
    """
    check_same_length(t=t, u=u, y=y)
    t = check_finite_array("t", t)
    u = check_finite_array("u", u)
    y = check_finite_array("y", y)
    dt = check_uniform_grid("t", t)
    check_samples(t.size, min_samples, name_of_min)
    return t, u, y, dt


def check_samples(n: int, min_samples: int, name_of_min: str | None = None) -> None:
    """Raise unless a recording's `n` samples are at least `min_samples`.

    For a minimum known only after `check_record` (it depends on the time
    step); `name_of_min` as there.
    """
    if n < min_samples:
        what = f"{name_of_min} = {min_samples}" if name_of_min else f"{min_samples}"
        raise ValueError(f"data must have at least {what} samples; got {n}")


def check_seed(seed) -> None:
    """Raise unless `seed` is None or an integer >= 0 (`numpy.random.default_rng`)."""
    if seed is not None and not (isinstance(seed, (Integral, np.integer))
                                 and not isinstance(seed, bool) and seed >= 0):
        raise ValueError(f"seed must be an integer >= 0; got seed={seed!r}")


def check_noise(noise) -> float:
    """Return the sensor noise level; raise unless it is finite and >= 0."""
    v = _as_real("noise", noise)
    if not (math.isfinite(v) and v >= 0):
        raise ValueError(f"noise must be >= 0 and finite; got noise={_show(noise)}")
    return v


def check_seeds(seeds, name: str = "seeds") -> list:
    """The seeds of a study as a list of ints: ``N`` (an integer: 1 ... N) or
    a sequence of integers, at most `MAX_SEEDS` of them, no repeats; checked
    before any list is built."""
    import itertools

    if isinstance(seeds, Integral) and not isinstance(seeds, bool):
        n = check_integer(name, seeds, 1, MAX_SEEDS, "seeds per study")
        return list(range(1, n + 1))
    try:
        head = list(itertools.islice(iter(seeds), MAX_SEEDS + 1))
    except TypeError:
        raise TypeError(f"{name} must be an integer or a sequence of integers; "
                        f"got {name}={_show(seeds)}") from None
    if not head:
        raise ValueError(f"{name} must not be empty")
    if len(head) > MAX_SEEDS:
        got = f"{len(seeds)}" if hasattr(seeds, "__len__") else "more"
        raise ValueError(f"{name} must hold at most {MAX_SEEDS} seeds (seeds per "
                         f"study); got {got}")
    out = [check_integer(f"{name} entry", v, 0) for v in head]
    if len(set(out)) != len(out):
        dup = next(v for i, v in enumerate(out) if v in out[:i])
        raise ValueError(f"{name} must not repeat a seed; got {dup} twice")
    return out
