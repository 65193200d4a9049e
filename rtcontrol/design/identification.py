"""Identify a user's model from a whole recording, and validate it.

`batch_estimate` fits one parameter set to all windows of a recording with
the modulating-function rows of Section 4.2 (`modulating_rows`, the same
kernel as the online estimator) and reports standard errors that account for
the correlation of rows: rows from the same window share its noise samples,
so windows are the clusters of a cluster-robust (sandwich) covariance, and
the windows do not overlap (stride M + 1), so clusters are independent.
Treating the rows of overlapping windows as independent would make the
standard errors too small by about the square root of the window length.

`simulate_model` integrates the identified model with the recorded input to
check that it reproduces the data (`validate`; the compiled kernel of
`rtcontrol.design._simulation`, which `refine` also runs with the
sensitivities). For measured data the input
is interpolated band-limited (polyphase FIR resampling, `resample_poly`):
holding it (ZOH) or joining samples linearly both add an error of the order
of the sample time that is not the model's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import scipy.signal

from .._validation import (
    check_choice,
    check_integer,
    check_record,
)
from ..estimators._fading import scaled_solve, scaled_svd
from ..estimators.modulating import INPUTS, modulating_plan, modulating_rows
from ..models import Model
from ._simulation import fit_state, model_arrays, model_coefficients, simulate_kernel

__all__ = ["BatchEstimate", "auto_window", "band_limited", "batch_estimate",
           "input_grid", "recordings", "simulate_model", "validate"]


def auto_window(t, y, periods: float = 2.0) -> int:
    """Window M (samples, even) spanning `periods` of y's dominant frequency."""
    t, y = np.asarray(t, float), np.asarray(y, float)
    dt = (t[-1] - t[0]) / (t.size - 1)
    spec = np.abs(np.fft.rfft((y - y.mean()) * np.hanning(y.size)))
    spec[0] = 0.0
    f = np.fft.rfftfreq(y.size, dt)[int(np.argmax(spec))]
    if f <= 0:
        raise ValueError("cannot find a dominant frequency in y to size the window; "
                         "set the window length M")
    M = int(round(periods / (f * dt)))
    M += M % 2
    return max(M, 16)  # >= 2 (power + n_w // 2) + 2 of the default smooth weights


@dataclass
class BatchEstimate:
    """Result of `batch_estimate` and `refine` (learned values end in ``_``).

    Attributes
    ----------
    names : tuple of str
        Unknown parameters, in model order.
    params_ : dict
        Estimates by name.
    stderr_ : dict
        Cluster-robust standard errors by name.
    cov_ : ndarray
        Their covariance matrix.
    cond_ : float
        Condition number of the column-scaled stacked system (of the
        profiled Jacobian for `refine`).
    n_windows_ : int
        Number of clusters: windows (`batch_estimate`) or segments (`refine`).
    M_ : int
        Their length in sample intervals (windows) or samples (segments).
    method : str
        'modulating' (the equation-error fit) or 'refine' (simulation error).
    rms_ : float
        RMS of the simulation error over the segments (`refine`; NaN for
        the modulating fit, which does not simulate).
    start_ : dict or None
        The estimate `refine` started from.
    n_iter_ : int
        Levenberg-Marquardt iterations (`refine`).
    converged_ : bool
        Whether `refine` stopped before its iteration limit: the cost no
        longer fell, or no step lowered it.
    initial_ : list of (x0, v0)
        The initial state of every segment (`refine`).
    """

    names: tuple
    params_: dict
    stderr_: dict
    cov_: np.ndarray
    cond_: float
    n_windows_: int
    M_: int
    method: str = "modulating"
    rms_: float = math.nan
    start_: dict | None = None
    n_iter_: int = 0
    converged_: bool = True
    initial_: list = field(default_factory=list)

    def near_zero(self) -> tuple:
        """Names whose estimate lies within two standard errors of zero:
        the data do not show that the term is needed."""
        return tuple(n for n in self.names
                     if abs(self.params_[n]) <= 2 * self.stderr_[n])

    def table(self) -> str:
        """``name value stderr`` lines, a flag on the unknowns within two
        standard errors of zero, and how the estimate was made."""
        lines = [f"{'name':>10s} {'value':>14s} {'stderr':>12s}"]
        flagged = self.near_zero()
        for n in self.names:
            flag = "  within 2 stderr of 0" if n in flagged else ""
            lines.append(f"{n:>10s} {self.params_[n]:14.6g} "
                         f"{self.stderr_[n]:12.3g}{flag}")
        if self.method == "refine":
            state = "" if self.converged_ else ", not converged"
            lines.append(f"(simulation-error fit: cond {self.cond_:.3g}, "
                         f"{self.n_windows_} segments of {self.M_} samples, "
                         f"{self.n_iter_} iterations{state}; simulation RMS "
                         f"{self.rms_:.4g})")
        else:
            lines.append(f"(cond {self.cond_:.3g}, {self.n_windows_} windows of "
                         f"M = {self.M_} samples)")
        return "\n".join(lines)


def recordings(t, u, y) -> list:
    """[(t, u, y, dt)] of one recording (arrays) or several (sequences of
    arrays, one per recording), each checked by `check_record`."""
    several = isinstance(t, (list, tuple)) and len(t) > 0 and np.ndim(t[0]) > 0
    if not several:
        return [check_record(t, u, y)]
    if not (isinstance(u, (list, tuple)) and isinstance(y, (list, tuple))
            and len(u) == len(t) == len(y)):
        raise ValueError(f"t, u and y must hold the same number of recordings; got "
                         f"{len(t)} t, {_count(u)} u, {_count(y)} y")
    out = []
    for i, rec in enumerate(zip(t, u, y)):
        try:
            out.append(check_record(*rec))
        except ValueError as e:
            raise ValueError(f"recording {i + 1}: {e}") from None
    return out


def _count(a) -> str:
    return str(len(a)) if isinstance(a, (list, tuple)) else "one array of"


def batch_estimate(model: Model, t, u, y, *, M: int | None = None, n_w: int = 5,
                   weights: str = "smooth", quadrature: str = "trapezoid",
                   input: str = "interpolate") -> BatchEstimate:
    """Fit `model` to a whole recording; estimates with standard errors.

    Parameters
    ----------
    model : Model
        Equation of motion linear in its unknowns.
    t, u, y : array_like, or sequences of them
        Uniform time grid, input, sensed position; or several recordings
        (lists of arrays, one per recording), whose windows are stacked.
    M : int, optional
        Window length in sample intervals (default: `auto_window`, two
        periods of y's dominant frequency in the first recording).
    n_w : int, optional
        Weighting functions per window (rows per window).
    weights, quadrature : str, optional
        Weighting-function family and x-integral rule (see
        `modulating_plan`); the defaults, Hann-windowed harmonics with the
        trapezoid rule, were chosen by measurement (``tests/test_identification.py``):
        they hold at 10 samples per period, where Table 2's cosines with
        Simpson's rule err by percents.
    input : {'interpolate', 'zoh'}
        'interpolate' for measured inputs (band-limited), 'zoh' for inputs
        that were really held over each sample.

    Returns
    -------
    BatchEstimate
        The standard errors describe the sensor noise only, not the
        method's own error (quadrature, interpolation), which grows at few
        samples per period and dominates on long, clean records.

    Raises
    ------
    ValueError
        On bad data (lengths, NaN, grid), settings, or fewer windows than
        needed for standard errors (at least unknowns + 2).
    """
    recs = recordings(t, u, y)
    check_choice("input", input, INPUTS)
    M = auto_window(recs[0][0], recs[0][2]) if M is None else check_integer("M", M, 4)
    p = len(model.unknowns)
    starts = [range(0, r[0].size - M, M + 1) for r in recs]
    G = sum(len(s) for s in starts)
    if G < p + 2:  # before the plan's tables (M + 1 per weight) are allocated
        n = sum(r[0].size for r in recs)
        raise ValueError(
            f"data must hold at least {p + 2} windows of M + 1 = {M + 1} samples "
            f"for {p} unknowns; got {n} samples ({G} windows)")
    rows = []
    for (t_, u_, y_, dt), js in zip(recs, starts):
        plan = modulating_plan(model, dt, M=M, N_rts=1, n_w=n_w, quadrature=quadrature,
                               input=input, weights=weights)
        rows += [modulating_rows(y_[j:j + M + 1], u_[j:j + M + 1], plan) for j in js]
    A = np.vstack([a for a, _ in rows])
    b = np.concatenate([r for _, r in rows])
    if not (np.all(np.isfinite(A)) and np.all(np.isfinite(b))):
        raise ValueError("the weighted integrals overflow (powers of y too large): "
                         "rescale y")
    if not np.linalg.norm(b) > 0:
        raise ValueError("u does not excite the windows (all its integrals are 0, "
                         "and u fixes the scale of the model)")
    svd = scaled_svd(A)
    scale, U, sv, Vt = svd
    if not np.all(scale > 0):
        raise ValueError("the data do not excite every term of the model "
                         "(a column of the system is zero)")
    if U is None:  # a column norm overflows, or LAPACK failed
        raise ValueError("the stacked system cannot be factored (a column norm "
                         "overflows or the SVD fails): rescale y")
    # rank cut-off: 1e3 times numpy.linalg.lstsq's
    rcond = max(A.shape) * np.finfo(float).eps * 1e3
    theta, cond = scaled_solve(svd, b, rcond)
    if not math.isfinite(cond):
        v = np.abs(Vt[-1])
        names = [model.unknowns[i] for i in np.flatnonzero(v > 0.1 * v.max())]
        raise ValueError(f"the unknowns {', '.join(names)} are not separately "
                         f"identifiable from these data (cond {sv[0] / sv[-1]:.2g}); "
                         "merge them or excite the system differently")
    e = b - A @ theta
    # cluster-robust covariance, clusters = windows (n_w rows each)
    bread = (Vt.T / sv**2) @ Vt  # (As^T As)^-1
    meat = np.zeros((p, p))
    for g in range(G):
        sl = slice(g * n_w, (g + 1) * n_w)
        s_g = (A[sl] / scale).T @ e[sl]
        meat += np.outer(s_g, s_g)
    cov_s = bread @ meat @ bread * G / (G - p)
    cov = cov_s / np.outer(scale, scale)
    se = np.sqrt(np.diag(cov))
    names = model.unknowns
    return BatchEstimate(names, dict(zip(names, theta.tolist())),
                         dict(zip(names, se.tolist())), cov, cond, G, M)


def _predicted(seg, n: int, order: int = 16):
    """n samples after `seg` by least-squares linear prediction of `order`
    (exact for a sum of up to order / 2 sinusoids), or None where the
    prediction leaves twice the range of `seg` (a record that is not a sum
    of a few tones: a step, noise)."""
    if seg.size < 4 * order:
        return None
    rows = np.lib.stride_tricks.sliding_window_view(seg, order + 1)
    a = np.linalg.lstsq(rows[:, :-1], rows[:, -1], rcond=None)[0]
    out = np.empty(order + n)
    out[:order] = seg[-order:]
    for k in range(n):
        out[order + k] = out[k:order + k] @ a
    mid, half = 0.5 * (seg.max() + seg.min()), 0.5 * (seg.max() - seg.min())
    pred = out[order:]
    if not (np.all(np.isfinite(pred)) and np.abs(pred - mid).max() <= 2 * half + 1e-300):
        return None
    return pred


def band_limited(t, u, factor: int):
    """u resampled `factor` times finer by polyphase FIR (band-limited).

    The record is extended at both ends before filtering, so the filter's
    start-up does not distort the first and last samples: by linear
    prediction from the nearest 256 samples (`_predicted`; a multisine is
    continued exactly), or, where that prediction runs away, by odd
    reflection (continuous value and slope, but the curvature flips: at few
    samples per period the first and last intervals then err by a fraction
    of u's curvature). A Kaiser window
    with beta 12 keeps the pass band flat to ~1e-6 (scipy's default beta 5
    leaves ~5e-4). Returns (tf, uf) with uf[factor * k] at t[k].
    """
    pad = 64
    u = np.asarray(u, float)
    ext = np.pad(u, pad, mode="reflect", reflect_type="odd")
    head = _predicted(u[:256][::-1], pad)
    tail = _predicted(u[-256:], pad)
    if head is not None:
        ext[:pad] = head[::-1]
    if tail is not None:
        ext[-pad:] = tail
    uf = scipy.signal.resample_poly(ext, factor, 1, window=("kaiser", 12.0))
    uf = uf[pad * factor:-pad * factor]
    dt = (t[-1] - t[0]) / (len(t) - 1)
    tf = t[0] + np.arange(uf.size) * dt / factor
    return tf, uf


def simulate_model(model: Model, theta, t, u, x0: float, v0: float, *,
                   input: str = "interpolate", oversample: int = 8,
                   bound: float | None = None) -> np.ndarray:
    """Integrate the model with the recorded input; x at the samples.

    RK4 (`rtcontrol.sampling.rk4_pair`) with `oversample` sub-steps per
    sample. With 'interpolate', u is the band-limited interpolation of the
    samples at the RK4 stage times (`band_limited` at twice the sub-step
    rate); with 'zoh', u is held over each sample. A trajectory that leaves
    ``|x| <= bound`` (default: 1e6 times the largest |x0|, |u|) is NaN from
    there on: the model diverges.
    """
    check_choice("input", input, INPUTS)
    t, u = np.asarray(t, float), np.asarray(u, float)
    coefficients = model_coefficients(model_arrays(model), theta)
    dt = (t[-1] - t[0]) / (t.size - 1)
    K = check_integer("oversample", oversample, 1)
    uf = input_grid(t, u, input, K)
    if bound is None:
        bound = 1e6 * max(abs(x0), float(np.abs(u).max()), 1e-300)
    x = np.full(t.size, np.nan)
    simulate_kernel(x, np.zeros((t.size, 0)), np.array([x0, v0], float), uf, dt / K, K,
                    input == "zoh", float(bound), coefficients)
    return x


def input_grid(t, u, input: str, K: int) -> np.ndarray:
    """u as `simulate_kernel` reads it: held per sample ('zoh') or
    band-limited on the grid 2 K times finer ('interpolate'), one value
    appended."""
    uf = u if input == "zoh" else band_limited(t, u, 2 * K)[1]
    return np.ascontiguousarray(np.append(uf, uf[-1]), dtype=float)


def _initial_state(t, y, n: int = 9):
    """(x0, v0) from a cubic fit to the first `n` samples."""
    c = np.polynomial.polynomial.polyfit(t[:n] - t[0], y[:n], 3)
    return float(c[0]), float(c[1])


def validate(model: Model, theta, t, u, y, *, input: str = "interpolate",
             warmup: int = 0, fit_initial: bool = True) -> dict:
    """Simulate the identified model on a recording; RMS error vs y.

    The initial state (x0, v0) starts from a cubic fit to the first samples
    and, with `fit_initial`, is then refined by least squares on the first
    1500 samples (`fit_state`, with the simulation's exact sensitivities;
    a lightly damped oscillator remembers a wrong initial velocity for many
    periods, and at 10 samples per period the cubic fit is rough). The first `warmup` samples are left out of the RMS.

    Returns
    -------
    dict
        ``x_sim`` (simulated position), ``rms`` (RMS of y - x_sim),
        ``rel_rms`` (relative to the RMS of y) and the initial state used.
    """
    t, u, y, _ = check_record(t, u, y)
    check_integer("warmup", warmup, 0)
    if warmup >= t.size - 1:
        raise ValueError(
            f"warmup must be below the {t.size} samples; got warmup={warmup}")
    if len(theta) != len(model.unknowns):
        raise ValueError(f"theta must hold {len(model.unknowns)} values "
                         f"({', '.join(model.unknowns)}); got {len(theta)}")
    if not np.any(y):
        raise ValueError("y is zero everywhere: nothing to validate against")
    x0, v0 = _initial_state(t, y)
    if fit_initial:  # the start holds the information on (x0, v0)
        n_fit, K = min(t.size, 1500), 8
        coef = model_coefficients(model_arrays(model), theta)
        bound = 1e6 * max(float(np.abs(y).max()), float(np.abs(u).max()))
        dt = (t[-1] - t[0]) / (t.size - 1)
        x0, v0 = fit_state(y[:n_fit], (x0, v0), input_grid(t, u, input, K), dt / K, K,
                           input == "zoh", bound, coef)
    x_sim = simulate_model(model, theta, t, u, x0, v0, input=input)
    sel = slice(warmup, None)
    rms = float(np.sqrt(np.mean((y[sel] - x_sim[sel]) ** 2)))
    rel = rms / float(np.sqrt(np.mean(y[sel] ** 2)))
    return {"x_sim": x_sim, "rms": rms, "x0": float(x0), "v0": float(v0),
            "rel_rms": rel if math.isfinite(rel) else math.inf}
