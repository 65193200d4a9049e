"""ARX estimator of the linear oscillator (Section 3.2, eqs. (4)-(5)).

Difference equation (4a), normalised on the *oldest* sample::

    x[k-2] + a1 x[k-1] + a0 x[k] = b2 u[k-2] + b1 u[k-1]

is fitted over rows n = 0 ... N with fading weights r**n, and the ARX
coefficients are converted to (m, d, c) either exactly (inverting the ZOH
map (5)) or by the paper's Tustin approximation.

Paper erratum, decided here and pinned by ``tests/test_arx.py``: with this
normalisation E = exp(+delta dt) in (5) and (5a), (5b), (5d) agree with
`scipy.signal.cont2discrete` (method 'zoh'); (5c) as printed is
dimensionally wrong, its bracket must read (delta/omega_d) S - C + 1/E.

Alignment: the block's output at sample k is the estimate from the data up
to sample k-1 (one sample of delay, no direct feedthrough); the offline
path `estimate_linear` returns at row k the estimate from the data up to k.
Both call the same kernel, `arx_update`.

Recursive memory. The block and `estimate_linear` do not re-solve a window
of N + 1 rows per sample; they keep the exponentially weighted QR factor of
*all* rows so far (weights r**n, n = 0 the newest; `qr_update`, Givens) and
back-substitute (`qr_solve`): cost per sample independent of N. The first
estimate (after L = N + 3 samples) uses exactly the window's rows
n = 0 ... N; later ones also keep rows older than N, with weights below
r**(N+1) < tau (Table 1: < 1.5e-5; squared, in the objective, < 2e-10),
and the loop tests of the window version (tests/test_loop.py) hold
unchanged (the comparison with the window solve: docs/performance.md).
The alternative, a sliding-window QR with a hyperbolic downdate of the row
leaving the window, is not backward stable and needs the window in the
state again.
`arx_solve` (the batch solve of one window, SVD) remains the reference:
recursive and batch solve over the same rows and weights agree to 1e-9
(tests/test_fast.py).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import control as ct
import numpy as np

from .._choices import CONVERSIONS
from .._jit import jit
from .._validation import (
    check_choice,
    check_positive,
    check_record,
    check_samples,
)
from ._fading import fading_weights, qr_solve, qr_update, weighted_lstsq, window_rows
from ._se import SE_UNBOUNDED, bounded_se, read_se

__all__ = [
    "ArxSettings",
    "CONVERSIONS",
    "arx_estimator",
    "arx_from_physical",
    "arx_solve",
    "arx_to_physical",
    "ArxPlan",
    "arx_update",
    "estimate_linear",
]


def arx_from_physical(m: float, d: float, c: float, dt: float) -> np.ndarray:
    """Return (a1, a0, b2, b1) of (4a) for a ZOH-sampled oscillator, eq. (5).

    Notes
    -----
    Eq. (5) of the paper with E = exp(delta dt), C = cos(omega_d dt),
    S = sin(omega_d dt); (5c) corrected to
    b2 = E/(m omega_0**2) ((delta/omega_d) S - C + 1/E).
    Underdamped only (omega_0 > delta).
    """
    delta = d / (2 * m)
    w02 = c / m
    wd = math.sqrt(w02 - delta**2)
    E = math.exp(delta * dt)
    C, S = math.cos(wd * dt), math.sin(wd * dt)
    a1 = -2 * E * C  # (5a)
    a0 = E**2  # (5b)
    b2 = E / (m * w02) * (delta / wd * S - C + 1 / E)  # (5c), corrected
    b1 = E / (m * w02) * (E - delta / wd * S - C)  # (5d)
    return np.array([a1, a0, b2, b1])


def arx_regression(y: np.ndarray, u: np.ndarray):
    """Return (A, b) of (4a) for a window, rows oldest first.

    `y` and `u` hold samples j = 0 ... L-1 of the window (u[j] held over
    [t_j, t_{j+1})); row i = 2 ... L-1 is
    ``a1 y[i-1] + a0 y[i] - b2 u[i-2] - b1 u[i-1] = -y[i-2]``.
    The newest input u[L-1] does not enter.
    """
    A = np.column_stack((y[1:-1], y[2:], -u[:-2], -u[1:-1]))
    return A, -y[:-2]


def arx_solve(y, u, r: float):
    """Fit (4a) with fading memory over one window.

    Parameters
    ----------
    y, u : ndarray, shape (L,)
        Sensed positions and held inputs, oldest first; L = rows + 2.
    r : float
        Fading-memory factor in (0, 1); the newest row has weight 1.

    Returns
    -------
    theta : ndarray, shape (4,)
        (a1, a0, b2, b1); NaN if the window does not determine them.
    cond : float
        Condition number of the weighted, column-scaled system.
    """
    A, b = arx_regression(y, u)
    return weighted_lstsq(A, b, fading_weights(r, A.shape[0]))


def arx_to_physical(theta, dt: float, conversion: str = "zoh"):
    """Convert ARX coefficients (a1, a0, b2, b1) to (m, d, c).

    Parameters
    ----------
    theta : array_like, shape (4,)
        (a1, a0, b2, b1) of (4a).
    dt : float
        Sample time in s.
    conversion : {'zoh', 'tustin'}
        'zoh' inverts the exact map (5): delta = ln(a0)/(2 dt),
        omega_d = arccos(-a1/(2 sqrt(a0)))/dt, c from the DC gain
        (1 + a1 + a0)/(b1 + b2) (ZOH keeps the DC gain), m = c/omega_0**2,
        d = 2 delta m. 'tustin' substitutes s = (2/dt)(z-1)/(z+1) into
        (4b), drops the second-order numerator and keeps its DC gain:
        m = dt**2 (1 - a1 + a0) / (4 (b1 + b2)), d = dt (a0 - 1)/(b1 + b2),
        c = (1 + a1 + a0)/(b1 + b2).

    Returns
    -------
    m, d, c : float
        NaN where the coefficients have no continuous-time equivalent
        (a0 <= 0, real negative poles, b1 + b2 = 0).
    """
    a1, a0, b2, b1 = (float(v) for v in theta)
    return _to_physical(a1, a0, b2, b1, float(dt), conversion == "tustin")


@jit
def _to_physical(a1: float, a0: float, b2: float, b1: float, dt: float,
                 tustin: bool):
    """Kernel of `arx_to_physical`."""
    nan = math.nan
    gain = b1 + b2
    if not (math.isfinite(a1 + a0 + gain) and gain != 0):
        return nan, nan, nan
    c = (1 + a1 + a0) / gain
    if tustin:
        m = dt * dt * (1 - a1 + a0) / (4 * gain)
        d = dt * (a0 - 1) / gain
        return m, d, c
    if a0 <= 0:
        return nan, nan, nan
    delta = math.log(a0) / (2 * dt)
    cos_wd = -a1 / (2 * math.sqrt(a0))
    if cos_wd < -1:  # negative real discrete poles: no continuous equivalent
        return nan, nan, nan
    if cos_wd <= 1:
        wd = math.acos(cos_wd) / dt
        wd2 = wd * wd
    else:  # real positive poles: overdamped
        wd = math.acosh(cos_wd) / dt
        wd2 = -(wd * wd)
    w02 = wd2 + delta * delta
    if w02 == 0:
        return nan, nan, nan
    m = c / w02
    return m, 2 * delta * m, c


@jit
def _outputs(theta, cond: float, dt: float, tustin: bool, out) -> None:
    """Write (m, d, c, cond, valid) of a fit into `out[:5]` (finite always)."""
    m, d, c = _to_physical(theta[0], theta[1], theta[2], theta[3], dt, tustin)
    valid = math.isfinite(m) and math.isfinite(d) and math.isfinite(c)
    if not valid:
        m = d = c = 0.0
    # signals must be finite: python-control multiplies every output by its
    # connection weight (inf * 0 = NaN) and reports NaN as an algebraic loop
    out[0], out[1], out[2] = m, d, c
    out[3] = cond if math.isfinite(cond) else 0.0
    out[4] = 1.0 if valid else 0.0


@jit
def _physical_se(theta, R, R2, var_e: float, dt: float, tustin: bool, out) -> None:
    """Write the standard errors of (m, d, c, omega_0) into ``out[:4]``.

    Weighted least squares with weights W and white equation errors of
    variance `var_e`: Cov(theta) = var_e (A^T W A)^-1 A^T W**2 A (A^T W A)^-1
    with A^T W A = R^T R and A^T W**2 A = R2^T R2, so for a gradient g
    var = var_e ||R2 (R^T R)^-1 g||**2 (two triangular solves). The
    gradients of m, d, c, omega_0 = sqrt(c/m) (`_to_physical`) by central
    differences (step 1e-7 of |theta_i|: the sensitive quantity, 1 - cos
    omega_d dt ~ 2e-3 at Table 1's sampling, moves by ~1e-4 of itself, so
    the truncation error is ~1e-8 relative). `SE_UNBOUNDED` if R is
    singular or a gradient is not finite.
    """
    p = theta.shape[0]
    G = np.empty((4, p))
    for i in range(p):
        h = 1e-7 * max(abs(theta[i]), 1e-300)
        tp, tm = theta.copy(), theta.copy()
        tp[i] += h
        tm[i] -= h
        mp, dp, cp = _to_physical(tp[0], tp[1], tp[2], tp[3], dt, tustin)
        mm, dm, cm = _to_physical(tm[0], tm[1], tm[2], tm[3], dt, tustin)
        G[0, i], G[1, i], G[2, i] = (mp - mm) / (2 * h), (dp - dm) / (2 * h), \
            (cp - cm) / (2 * h)
        w0p = math.sqrt(cp / mp) if mp != 0 and cp / mp > 0 else math.nan
        w0m = math.sqrt(cm / mm) if mm != 0 and cm / mm > 0 else math.nan
        G[3, i] = (w0p - w0m) / (2 * h)
    for k in range(4):
        _, acc = _sandwich(R, R2, G[k])
        out[k] = bounded_se(math.sqrt(var_e * acc) if var_e >= 0 else math.inf)


@jit
def _sandwich(R, R2, g):
    """(||R^-T g||**2, ||R2 (R^T R)^-1 g||**2) for upper triangular R, R2: the
    quadratic forms of (A^T W A)^-1 and of the sandwich covariance; inf if R
    is singular."""
    p = g.shape[0]
    w = np.empty(p)
    plain = 0.0
    for i in range(p):  # R^T w = g
        if R[i, i] == 0:
            return math.inf, math.inf
        v = g[i]
        for j in range(i):
            v -= R[j, i] * w[j]
        w[i] = v / R[i, i]
        plain += w[i] * w[i]
    for i in range(p - 1, -1, -1):  # R x = w (in place)
        v = w[i]
        for j in range(i + 1, p):
            v -= R[i, j] * w[j]
        w[i] = v / R[i, i]
    acc = 0.0
    for i in range(p):  # ||R2 x||**2
        v = 0.0
        for j in range(i, p):
            v += R2[i, j] * w[j]
        acc += v * v
    return plain, acc


def _physical_estimate(y, u, r, dt, conversion):
    """Batch window estimate (SVD): (m, d, c, cond, valid); the reference."""
    theta, cond = arx_solve(y, u, r)
    out = np.empty(5)
    _outputs(np.asarray(theta, float), float(cond), float(dt),
             conversion == "tustin", out)
    return tuple(out)


#: State: y[k-2], y[k-1], u[k-2], u[k-1], [R | Q^T b] (4 x 5), count, the
#: factor of the rows weighted twice (4 x 5), the faded sum and count of the
#: squared innovations, outputs `_OUTPUTS` (9)
N_STATE = 56
_IO = 47  # first output

#: Memory of the equation-error variance, in windows: the innovations are
#: independent, so their faded mean over 10 windows has ~5 % spread
SIGMA_WINDOWS = 10

#: An innovation above OUTLIER times the estimated equation-error level counts
#: as OUTLIER times it (a step's mismatch; a real rise of the noise is
#: followed within a few windows)
OUTLIER = 5.0

#: A row this many times larger (max-norm) than everything the factor holds is
#: a glitch, not the oscillator: in steady tracking the factor's entries are
#: ~1.7 x the row's (fading sum of 50 similar rows, 1/sqrt(1 - r**2)), and a
#: parameter step changes the amplitude by a few times, so 1e8 leaves seven
#: orders of margin. One such sample (e.g. 1e308 in a record of 1e-5 m) would
#: otherwise dominate the fading factor for thousands of samples (r**n decays
#: it by 0.8 per sample) or overflow it.
GLITCH_RATIO = 1e8


@jit
def _is_glitch(row, Rz) -> bool:
    """True if `row` dwarfs the factor `Rz` (see `GLITCH_RATIO`); never while
    the factor is empty."""
    big = 0.0
    for v in row:
        big = max(big, abs(v))
    ref = 0.0
    for i in range(Rz.shape[0]):
        for j in range(Rz.shape[1]):
            ref = max(ref, abs(Rz[i, j]))
    return ref > 0.0 and not big <= GLITCH_RATIO * ref


class ArxPlan(NamedTuple):
    """What `arx_update` needs (`ArxSettings.args`): the fading factor r,
    the sample time, Tustin (else exact ZOH) conversion, L, the samples of
    the paper's window (rows + 2), and whether to compute the standard
    errors (else they read `SE_UNBOUNDED`, the estimates unchanged)."""

    r: float
    dt: float
    tustin: bool
    L: int
    se: bool = True


@jit
def arx_update(x, yk: float, uk: float, p):
    """Update kernel of the ARX block: one sample into the recursive fit.

    Parameters
    ----------
    x : ndarray, shape (56,)
        State: y[k-2], y[k-1], u[k-2], u[k-1] (the two previous samples),
        ``[R | Q^T b]`` (4 x 5, row-major) of the weighted rows so far, the
        number of samples seen (saturating at L), the factor of the rows
        weighted r**(2n) (4 x 5, last column 0), the faded sum and count of
        the squared innovations, and the outputs (m, d, c, cond, valid,
        m_se, d_se, c_se, w0_se).
    yk, uk : float
        New sample: sensed position and held input.
    p : ArxPlan
        Fading factor r, sample time, Tustin (else exact ZOH) conversion, and
        L, the samples of the paper's window (rows + 2): estimates from
        then on (`ArxSettings.args`).

    Returns
    -------
    ndarray, shape (56,)
        The next state. Row added at sample k (from the third sample on):
        ``a1 y[k-1] + a0 y[k] - b2 u[k-2] - b1 u[k-1] = -y[k-2]``; a row
        `GLITCH_RATIO` times larger than the factor (or NaN) is left out and
        the outputs keep their values.

    Notes
    -----
    Standard errors (`_physical_se`): weighted least squares with weights
    w_n = r**(2n) (row n samples old) and white equation errors of variance
    s**2 has Cov(theta) = s**2 (A^T W A)^-1 A^T W**2 A (A^T W A)^-1; the
    state carries both factors (the second faded by r**2). s**2: what is
    left of each new row after the rotations (`qr_update`) is its a-priori
    error times the square root of the conversion factor, an innovation of
    variance s**2 independent of the earlier ones (QR-RLS), so their faded
    mean over `SIGMA_WINDOWS` windows estimates s**2, each scaled by its
    variance relative to s**2 (1 for plain least squares; the window's own
    residual has ~0.3 degrees of freedom at Table 1's r = 0.8). The
    equation error of (4a) under sensor noise is not white (a second
    difference of the noise, and the regressors hold noise too: the
    estimate is biased, docs/linear.md, "Noise robustness"), so these are the
    errors of the fit as least squares sees it.
    """
    r, dt, tustin, L = p.r, p.dt, p.tustin, p.L
    xn = x.copy()
    count = min(x[24] + 1.0, float(L))
    xn[24] = count
    xn[0], xn[1], xn[2], xn[3] = x[1], yk, x[3], uk
    if count >= 3:
        Rz = x[4:24].copy().reshape((4, 5))
        row = np.empty(5)
        row[0], row[1], row[2], row[3], row[4] = x[1], yk, -x[2], -x[3], -x[0]
        if _is_glitch(row, Rz):
            return xn  # the fit and its outputs as they were
        R2z = x[25:45].copy().reshape((4, 5))
        ss, ns = x[45], x[46]
        if p.se:
            # the innovation's variance relative to the equation error's:
            # (1 + a Cov(theta) a^T / s**2) / (1 + a (r**2 R^T R)^-1 a^T) before
            # this row (with fading, Cov is the sandwich, not (R^T R)^-1)
            q, c_a = _sandwich(Rz[:, :4], R2z[:, :4], row[:4])
            gain = (1.0 + c_a) / (1.0 + q / (r * r))
            e = qr_update(Rz, row, r)
            row[4] = 0.0
            qr_update(R2z, row, r * r)
            lam = 1.0 - 1.0 / (SIGMA_WINDOWS * L)
            if count >= 7 and gain > 0 and math.isfinite(gain):
                # (the first four rows are absorbed whole, e = 0); a parameter
                # step makes ~L innovations of the model's mismatch, not of the
                # noise: each counts at most OUTLIER**2 times the estimate so far
                contrib = e * e / gain
                if ns > 0:
                    contrib = min(contrib, OUTLIER ** 2 * ss / ns)
                ss, ns = lam * ss + contrib, lam * ns + 1.0
        else:  # the estimates only: the second factor and s**2 stay 0
            qr_update(Rz, row, r)
        if not (np.all(np.isfinite(Rz)) and np.all(np.isfinite(R2z))
                and math.isfinite(ss)):
            # a sample too large for the rotations (|y| near 1e308) made the
            # factor inf or NaN, which fading never removes: start the fit
            # again; the rows refill once the sample has left the two-sample
            # history, and estimates return L samples later
            xn[4:N_STATE] = 0.0
            xn[_IO + 5:N_STATE] = SE_UNBOUNDED
            return xn
        xn[4:24] = Rz.ravel()
        xn[25:45] = R2z.ravel()
        xn[45], xn[46] = ss, ns
        if count >= L:
            theta, cond = qr_solve(Rz, L - 2)
            _outputs(theta, cond, dt, tustin, xn[_IO:_IO + 5])
            var = ss / ns if ns > 0 else math.inf
            if xn[_IO + 4] != 0 and p.se:
                _physical_se(theta, Rz[:, :4], R2z[:, :4], var, dt, tustin,
                             xn[_IO + 5:N_STATE])
            else:
                xn[_IO + 5:N_STATE] = SE_UNBOUNDED
            return xn
    xn[_IO:_IO + 5] = 0.0
    xn[_IO + 5:N_STATE] = SE_UNBOUNDED
    return xn


ArxPlan.kernel = arx_update


@jit
def _arx_sweep(y, u, p):
    """Offline: the outputs `_OUTPUTS` after each sample (`p`: `ArxPlan`)."""
    out = np.empty((y.shape[0], N_STATE - _IO))
    x = np.zeros(N_STATE)
    for k in range(y.shape[0]):
        x = arx_update(x, y[k], u[k], p)
        out[k] = x[_IO:]
    return out


_OUTPUTS = ("m_hat", "d_hat", "c_hat", "cond", "valid", "m_se", "d_se", "c_se",
            "w0_se")
_STATE_LABELS = (["y_prev[0]", "y_prev[1]", "u_prev[0]", "u_prev[1]"]
                 + [f"Rz[{i}][{j}]" for i in range(4) for j in range(5)]
                 + ["count"] + [f"R2z[{i}][{j}]" for i in range(4) for j in range(5)]
                 + ["innovation_ss", "innovation_n", *_OUTPUTS])


@dataclass(frozen=True)
class ArxSettings:
    """Settings of `arx_estimator` (Section 3.2) and its state layout
    (`N_STATE` numbers, the outputs `_OUTPUTS` last)."""

    dt: float
    r: float
    tau: float
    conversion: str
    se: bool = True

    state_size = N_STATE
    outputs = slice(_IO, N_STATE)

    #: State slots that hold the sensed position's window: NaN there marks a
    #: lost sample (`rtcontrol.loops.checkpoint`), anywhere else no number is.
    lost_slots = ("y_prev",)

    @classmethod
    def from_scenario(cls, s) -> "ArxSettings":
        return cls(s.dt, r=s.r, tau=s.tau, conversion=s.conversion, se=s.online_se)

    def initial_state(self, scenario=None) -> np.ndarray:
        return np.zeros(N_STATE)

    def state_labels(self) -> list:
        return list(_STATE_LABELS)

    def input_labels(self) -> list:
        """The sensed y and the force u."""
        return ["y", "u"]

    def output_labels(self) -> list:
        return list(_OUTPUTS)

    def args(self) -> tuple:
        """Arguments of `arx_update` after (x, y, u): its `ArxPlan`."""
        return (ArxPlan(float(self.r), float(self.dt), self.conversion == "tustin",
                        window_rows(self.r, self.tau) + 2, bool(self.se)),)

    def block(self, name: str = "estimator"):
        return arx_estimator(self.dt, r=self.r, tau=self.tau,
                             conversion=self.conversion, se=self.se, name=name)


def arx_estimator(
    dt: float,
    *,
    r: float = 0.8,
    tau: float = 2e-5,
    conversion: str = "zoh",
    se: bool = True,
    name: str = "estimator",
    **kwargs,
) -> ct.NonlinearIOSystem:
    """Create the fading-memory ARX estimator of Section 3.2.

    Parameters
    ----------
    dt : float
        Sample time in s; must be positive.
    r : float, optional
        Fading-memory factor in (0, 1) (Table 1: 0.8).
    tau : float, optional
        Tolerance in (0, 1) that sets the number of rows (default 2e-5 gives
        Table 1's 50 rows n = 0 ... 49).
    conversion : {'zoh', 'tustin'}, optional
        ARX → (m, d, c) conversion, see `arx_to_physical`.
    se : bool, optional
        Compute the standard errors online (default); False: they read
        `SE_UNBOUNDED` and each sample costs less (the estimates are the
        same).
    name : str, optional
        System name, used in specs such as ``'estimator.m_hat'``.
    **kwargs
        Passed to `control.nlsys`.

    Returns
    -------
    est : `control.NonlinearIOSystem`
        Discrete-time system, inputs ``['y', 'u']``, outputs
        ``['m_hat', 'd_hat', 'c_hat', 'cond', 'valid', 'm_se', 'd_se', 'c_se',
        'w0_se']``. `valid` is 1.0 once
        the window is full and the fit converts to finite (m, d, c); while it
        is 0.0 the estimates read 0 and `cond` reads 0 where it is undefined
        (python-control turns a NaN or inf signal into an "algebraic loop"
        error, so "no estimate" is a flag; `TrackingResult` shows NaN).

    Raises
    ------
    ValueError
        If `dt` is not positive, `r` or `tau` is outside (0, 1), or
        `conversion` is not 'zoh' or 'tustin'.

    Notes
    -----
    State (56 values, see `arx_update`): the two previous samples of y and
    u, the exponentially weighted QR factor of all rows so far, the number
    of samples seen, the factor of the rows weighted twice, the innovations'
    faded sum of squares and count, and the outputs
    (m, d, c, cond, valid, m_se, d_se, c_se, w0_se: the standard errors of
    the least-squares fit, `arx_update`). The fit is
    updated once per sample, in the update function (`arx_update`, the
    kernel the fast driver calls too); the output function only reads the
    state. Estimates start once L = rows + 2 samples were seen.

    Examples
    --------
    >>> est = arx_estimator(dt=3.6e-6)
    >>> est.nstates, est.output_labels[:3]
    (56, ['m_hat', 'd_hat', 'c_hat'])
    """
    dt = check_positive("dt", dt)
    L = window_rows(r, tau) + 2
    check_choice("conversion", conversion, CONVERSIONS)
    plan = ArxPlan(float(r), dt, conversion == "tustin", L, bool(se))

    def updfcn(t, x, u, params):
        return arx_update(np.asarray(x, float), float(u[0]), float(u[1]), plan)

    def outfcn(t, x, u, params):
        return x[_IO:N_STATE]

    kwargs.setdefault("inputs", ["y", "u"])
    kwargs.setdefault("outputs", list(_OUTPUTS))
    return ct.nlsys(updfcn, outfcn, dt=dt, name=name, states=_STATE_LABELS, **kwargs)


def estimate_linear(
    t,
    u,
    y,
    *,
    r: float = 0.8,
    tau: float = 2e-5,
    conversion: str = "zoh",
) -> dict:
    """Estimate (m, d, c) offline from a recording, sample by sample.

    Parameters
    ----------
    t, u, y : array_like, shape (n,)
        Uniform time grid in s, input held over [t_k, t_{k+1}) in N, sensed
        position in m.
    r, tau, conversion
        As in `arx_estimator`.

    Returns
    -------
    result : dict of ndarray
        ``t, m_hat, d_hat, c_hat, cond, valid, m_se, d_se, c_se, w0_se``;
        row k uses samples up to k (NaN where no estimate exists yet or the
        fit is not convertible; `valid` 1 where the block's `valid` is, else
        0); the standard errors as in `arx_update`.

    Raises
    ------
    ValueError
        On unequal lengths, NaN/inf, a non-uniform time grid, too few
        samples for one window, or invalid settings.
    """
    t, u, y, dt = check_record(t, u, y)
    check_choice("conversion", conversion, CONVERSIONS)
    L = window_rows(r, tau) + 2
    check_samples(t.size, L, f"window_rows(r={r}, tau={tau}) + 2")
    out = _arx_sweep(y, u, ArxPlan(float(r), dt, conversion == "tustin", L))
    out[out[:, 4] == 0, :4] = np.nan  # no estimate: no estimate, no cond
    est = {"t": t, "m_hat": out[:, 0], "d_hat": out[:, 1], "c_hat": out[:, 2],
           "cond": out[:, 3], "valid": out[:, 4]}
    for i, name in enumerate(_OUTPUTS[5:]):
        est[name] = read_se(out[:, 5 + i])
        est[name][out[:, 4] == 0] = np.nan
    return est
