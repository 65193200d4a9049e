"""Kernels of the output-error fit of one window (`rtcontrol.estimators.output_error`).

The window is the last ``n`` samples of arrays ``y``, ``u`` held by the
caller, starting at index ``n0``; work arrays are passed in, so a compiled
caller allocates nothing per sample. The model's response to the window is
``z + X s`` over the window's initial state s (and a sensor offset): the
forced response z and the free-response columns X follow from the AR(2)
recursion of the exact ZOH map (5) (`oscillator_zoh`).

Each kernel exists twice, the same math: ``*_loops`` with explicit scalar
loops (compiled by numba when installed, `rtcontrol._jit`) and ``*_numpy``
with vector operations (scipy's `lfilter`, LAPACK's SVD), which run
interpreted about twenty times faster than the loops would. The module-level
names (`responses`, `residual`, `damped_step`, `lstsq`) are the loop
kernels when numba is installed and the NumPy ones otherwise, so within one
process every caller (block, offline path, compiled driver) runs the same
code; the two forms agree to rounding (tests/test_output_error.py runs the
loops interpreted against the NumPy forms).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import scipy.signal

from .._jit import HAVE_NUMBA, jit
from ..sampling import oscillator_zoh
from ._fading import jacobi_orthogonalize, scaled_solve, scaled_svd
from .arx import _to_physical

__all__ = ["FitStep", "FitWork", "damped_step", "fit_work", "gauss_newton", "lstsq",
           "residual", "responses", "restart", "restart_due", "window_count",
           "window_offset", "window_power"]

_EPS = float(np.finfo(float).eps)

#: ln omega_0 = (ln c - ln m) / 2, ln d, ln m, ln c as combinations of the
#: iterate (ln m, ln d, ln c): the rows of `gauss_newton`'s ``se``
_SE_DIRECTIONS = np.array([[-0.5, 0.0, 0.5], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0],
                           [0.0, 0.0, 1.0]])


def _ar_coefficients(lt0, lt1, lt2, dt):
    """(tr, det, k1, g0, g1) of the window recursion at (ln m, ln d, ln c)."""
    Phi, Gamma = oscillator_zoh(math.exp(lt0), math.exp(lt1), math.exp(lt2), dt)
    tr = Phi[0, 0] + Phi[1, 1]
    det = Phi[0, 0] * Phi[1, 1] - Phi[0, 1] * Phi[1, 0]
    return (tr, det, Phi[0, 0] - tr, Gamma[0],
            Phi[0, 1] * Gamma[1] - Phi[1, 1] * Gamma[0])


_ar_coefficients_jit = jit(_ar_coefficients)


# -- the window's responses ------------------------------------------------

@jit
def responses_loops(lt0, lt1, lt2, u, n0, n, dt, offset, z, X):
    """Forced response and free-response columns of the window (loops).

    Writes ``z[:n]`` (response to u[n0:n0+n] from rest) and ``X[:n, :p]``
    (p = 2, or 3 with `offset`): x_j = [Phi^j]_0 s_0 from the AR impulse
    response h (x_j = h_j x_0 + (Phi00 - tr) h_{j-1} x_0 + Phi01 h_{j-1}
    v_0), the second column scaled to the norm of the first, the offset
    column constant with that norm. u[n0+n-1] does not enter.
    """
    tr, det, k1, g0, g1 = _ar_coefficients_jit(lt0, lt1, lt2, dt)
    h1 = h2 = z1 = z2 = u1 = u2 = 0.0
    s11 = s22 = 0.0
    for j in range(n):
        h = 1.0 if j == 0 else tr * h1 - det * h2
        f1 = h + k1 * h1
        zj = (tr * z1 - det * z2) + (g0 * u1 + g1 * u2)
        X[j, 0], X[j, 1], z[j] = f1, h1, zj
        s11 += f1 * f1
        s22 += h1 * h1
        h2, h1, z2, z1, u2, u1 = h1, h, z1, zj, u1, u[n0 + j]
    sc = math.sqrt(s11 / s22)
    for j in range(n):
        X[j, 1] *= sc
    if offset:
        v = math.sqrt(s11 / n)
        for j in range(n):
            X[j, 2] = v


_IMPULSE: dict = {}


def responses_numpy(lt0, lt1, lt2, u, n0, n, dt, offset, z, X):
    """`responses_loops` with `scipy.signal.lfilter` (same recursion)."""
    tr, det, k1, g0, g1 = _ar_coefficients(lt0, lt1, lt2, dt)
    if n not in _IMPULSE:
        _IMPULSE[n] = np.eye(1, n)[0]
    a = [1.0, -tr, det]
    h = scipy.signal.lfilter([1.0], a, _IMPULSE[n])
    X[0, 1] = 0.0
    X[1:n, 1] = h[:-1]
    X[:n, 0] = h
    X[1:n, 0] += k1 * h[:-1]
    z[:n] = scipy.signal.lfilter([0.0, g0, g1], a, u[n0:n0 + n])
    s11 = float(X[:n, 0] @ X[:n, 0])
    X[:n, 1] *= math.sqrt(s11 / float(X[:n, 1] @ X[:n, 1]))
    if offset:
        X[:n, 2] = math.sqrt(s11 / n)


# -- the residual (initial state eliminated) --------------------------------

@jit
def _small_solve(G, g, p):
    """Solve the symmetric positive system G s = g (p <= 3, lower triangle of
    G) by Cholesky; s = 0 where G is not positive definite."""
    Lc = np.zeros((3, 3))
    s = np.zeros(3)
    for i in range(p):
        for j in range(i + 1):
            acc = G[i, j]
            for k in range(j):
                acc -= Lc[i, k] * Lc[j, k]
            if i == j:
                if not acc > 0:
                    return np.zeros(3)
                Lc[i, i] = math.sqrt(acc)
            else:
                Lc[i, j] = acc / Lc[j, j]
    for i in range(p):
        acc = g[i]
        for k in range(i):
            acc -= Lc[i, k] * s[k]
        s[i] = acc / Lc[i, i]
    for i in range(p - 1, -1, -1):
        acc = s[i]
        for k in range(i + 1, p):
            acc -= Lc[k, i] * s[k]
        s[i] = acc / Lc[i, i]
    return s


@jit
def residual_loops(lt0, lt1, lt2, y, u, n0, n, dt, offset, z, X, r):
    """Write the output-error residual of the window into ``r[:n]`` (loops).

    r = y - z - X s with s the least-squares initial state (and offset), by
    the normal equations of the two (three) well-conditioned columns;
    returns the sum of squares of r. A lost sample (y NaN) has weight 0:
    r = 0 there.
    """
    responses_loops(lt0, lt1, lt2, u, n0, n, dt, offset, z, X)
    G = np.zeros((3, 3))
    g = np.zeros(3)
    g0 = g1 = g2 = G00 = G10 = G11 = G20 = G21 = G22 = 0.0
    if offset:
        for j in range(n):
            e = y[n0 + j] - z[j]
            if math.isnan(e):  # a lost sample
                r[j] = math.nan
                continue
            r[j] = e
            x0, x1, x2 = X[j, 0], X[j, 1], X[j, 2]
            g0 += x0 * e
            g1 += x1 * e
            g2 += x2 * e
            G00 += x0 * x0
            G10 += x1 * x0
            G11 += x1 * x1
            G20 += x2 * x0
            G21 += x2 * x1
            G22 += x2 * x2
    else:
        for j in range(n):
            e = y[n0 + j] - z[j]
            if math.isnan(e):
                r[j] = math.nan
                continue
            r[j] = e
            x0, x1 = X[j, 0], X[j, 1]
            g0 += x0 * e
            g1 += x1 * e
            G00 += x0 * x0
            G10 += x1 * x0
            G11 += x1 * x1
    G[0, 0], G[1, 0], G[1, 1] = G00, G10, G11
    G[2, 0], G[2, 1], G[2, 2] = G20, G21, G22
    g[0], g[1], g[2] = g0, g1, g2
    s = _small_solve(G, g, 3 if offset else 2)
    s0, s1, s2 = s[0], s[1], s[2]
    ss = 0.0
    if offset:
        for j in range(n):
            v = r[j] - (X[j, 0] * s0 + X[j, 1] * s1 + X[j, 2] * s2)
            v = 0.0 if math.isnan(v) else v
            r[j] = v
            ss += v * v
    else:
        for j in range(n):
            v = r[j] - (X[j, 0] * s0 + X[j, 1] * s1)
            v = 0.0 if math.isnan(v) else v
            r[j] = v
            ss += v * v
    return ss


def residual_numpy(lt0, lt1, lt2, y, u, n0, n, dt, offset, z, X, r):
    """`residual_loops` with vector operations."""
    responses_numpy(lt0, lt1, lt2, u, n0, n, dt, offset, z, X)
    p = 3 if offset else 2
    e = y[n0:n0 + n] - z[:n]
    kept = ~np.isnan(e)  # a lost sample has weight 0
    if kept.all():
        Xw = X[:n, :p]
    else:
        Xw = X[:n, :p] * kept[:, np.newaxis]
        e = np.where(kept, e, 0.0)
    try:
        s = np.linalg.solve(Xw.T @ Xw, Xw.T @ e)
    except np.linalg.LinAlgError:
        s = np.zeros(p)
    r[:n] = e - Xw @ s
    return float(r[:n] @ r[:n])


# -- the damped (Levenberg-Marquardt) step in the column-scaled system -------

@jit
def damped_step_loops(J, b, n, mu):
    """Damped least-squares step of ``J[:n] dz = -b[:n]`` (loops).

    Householder QR of the (column-scaled) n x 3 Jacobian, then the SVD of
    its 3 x 3 factor by one-sided Jacobi: J = U diag(s) V^T. Returns
    ``dz = -V (s (U^T b) / (s**2 + mu))``, s and V (columns: right singular
    vectors). `J` and `b` are overwritten.
    """
    for k in range(3):
        acc = 0.0
        for j in range(k, n):
            acc += J[j, k] * J[j, k]
        norm = math.sqrt(acc)
        if norm == 0.0:
            continue
        alpha = -norm if J[k, k] >= 0 else norm
        J[k, k] -= alpha  # J[k:, k] is now the Householder vector v
        vv = 2.0 * norm * (norm + abs(J[k, k] + alpha))  # v . v
        d1 = d2 = db = 0.0
        for j in range(k, n):
            v = J[j, k]
            d1 += v * J[j, 1]
            d2 += v * J[j, 2]
            db += v * b[j]
        f1, f2, fb = 2.0 * d1 / vv, 2.0 * d2 / vv, 2.0 * db / vv
        for j in range(k, n):
            v = J[j, k]
            if k < 1:
                J[j, 1] -= f1 * v
            if k < 2:
                J[j, 2] -= f2 * v
            b[j] -= fb * v
        J[k, k] = alpha
    A = np.zeros((3, 3))
    for i in range(3):
        for j in range(i, 3):
            A[i, j] = J[i, j]
    V = np.eye(3)
    jacobi_orthogonalize(A, V)  # R V = A: columns orthogonal, norms s
    s = np.empty(3)
    coef = np.zeros(3)
    for j in range(3):
        acc = 0.0
        for k in range(3):
            acc += A[k, j] * A[k, j]
        s[j] = math.sqrt(acc)
        if s[j] > 0:
            ub = 0.0
            for k in range(3):
                ub += A[k, j] * b[k]
            coef[j] = ub / (s[j] * s[j] + mu)  # s (U^T b) / (s**2 + mu)
    dz = np.empty(3)
    for i in range(3):
        dz[i] = -(V[i, 0] * coef[0] + V[i, 1] * coef[1] + V[i, 2] * coef[2])
    return dz, s, V


def damped_step_numpy(J, b, n, mu):
    """`damped_step_loops` by the package's column-scaled SVD (LAPACK); the
    columns of J have unit norm already, so its scale is 1 to rounding."""
    scale, U, s, Vt = scaled_svd(J[:n])
    if U is None:  # a zero column: no step
        return np.zeros(3), np.zeros(3), np.eye(3)
    dz = -Vt.T @ (s * (U.T @ b[:n]) / (s * s + mu)) / scale
    return dz, s, (Vt / scale).T.copy()


# -- the Jacobian's columns ---------------------------------------------------

@jit
def difference_column_loops(r1, r0, h, J, i, n):
    """``J[:n, i] = (r1 - r0) / h``; returns the column's norm (loops)."""
    acc = 0.0
    for j in range(n):
        v = (r1[j] - r0[j]) / h
        J[j, i] = v
        acc += v * v
    return math.sqrt(acc)


def difference_column_numpy(r1, r0, h, J, i, n):
    """`difference_column_loops` with vector operations."""
    col = (r1[:n] - r0[:n]) / h
    J[:n, i] = col
    return math.sqrt(float(col @ col))


@jit
def scale_columns_loops(J, scale, n):
    """Divide the columns of ``J[:n]`` by `scale` (loops)."""
    a, b, c = 1.0 / scale[0], 1.0 / scale[1], 1.0 / scale[2]
    for j in range(n):
        J[j, 0] *= a
        J[j, 1] *= b
        J[j, 2] *= c


def scale_columns_numpy(J, scale, n):
    """`scale_columns_loops` with vector operations."""
    J[:n] *= 1.0 / scale


# -- small least squares (start points) -------------------------------------

@jit
def lstsq_loops(A, b, n, p):
    """Least squares ``A[:n, :p] x = b[:n]`` with column scaling (loops).

    Householder QR; returns (x, ok), ok False (x zero) where a scaled column
    is zero or the triangular factor is rank deficient to rounding.
    """
    W = np.empty((n, p))
    c = np.empty(n)
    scale = np.zeros(p)
    for k in range(p):
        acc = 0.0
        for j in range(n):
            acc += A[j, k] * A[j, k]
        scale[k] = math.sqrt(acc)
        if not (scale[k] > 0 and math.isfinite(scale[k])):
            return np.zeros(p), False
    for j in range(n):
        for k in range(p):
            W[j, k] = A[j, k] / scale[k]
        c[j] = b[j]
    for k in range(p):
        acc = 0.0
        for j in range(k, n):
            acc += W[j, k] * W[j, k]
        norm = math.sqrt(acc)
        if not norm > max(n, p) * _EPS:
            return np.zeros(p), False
        alpha = -norm if W[k, k] >= 0 else norm
        W[k, k] -= alpha
        vv = 0.0
        for j in range(k, n):
            vv += W[j, k] * W[j, k]
        for col in range(k + 1, p + 1):
            acc = 0.0
            for j in range(k, n):
                acc += W[j, k] * (W[j, col] if col < p else c[j])
            f = 2.0 * acc / vv
            for j in range(k, n):
                if col < p:
                    W[j, col] -= f * W[j, k]
                else:
                    c[j] -= f * W[j, k]
        W[k, k] = alpha
    x = np.zeros(p)
    for i in range(p - 1, -1, -1):
        acc = c[i]
        for k in range(i + 1, p):
            acc -= W[i, k] * x[k]
        x[i] = acc / W[i, i]
    for k in range(p):
        x[k] /= scale[k]
    return x, True


def lstsq_numpy(A, b, n, p):
    """`lstsq_loops` by the package's column-scaled SVD (numpy's rank cut-off)."""
    x, _ = scaled_solve(scaled_svd(A[:n, :p]), b[:n])
    if not np.all(np.isfinite(x)):
        return np.zeros(p), False
    return x, True


if HAVE_NUMBA:  # pragma: no cover - depends on the environment
    responses, residual = responses_loops, residual_loops
    damped_step, lstsq = damped_step_loops, lstsq_loops
    difference_column, scale_columns = difference_column_loops, scale_columns_loops
else:
    difference_column, scale_columns = difference_column_numpy, scale_columns_numpy
    responses, residual = responses_numpy, residual_numpy
    damped_step, lstsq = damped_step_numpy, lstsq_numpy


@jit
def window_offset(lt0, lt1, lt2, y, u, n0, n, dt, z, X):
    """The least-squares sensor offset of the window at fixed (ln m, ln d, ln c),
    the initial state eliminated: ``(offset, variance per unit noise
    variance)``; (0, inf) where the window does not separate them (or no
    sample arrived). The offset is in the units of y: the coefficient of the
    constant column of `responses` times that column's value."""
    responses(lt0, lt1, lt2, u, n0, n, dt, True, z, X)
    G = np.zeros((3, 3))
    g = np.zeros(3)
    for j in range(n):
        e = y[n0 + j] - z[j]
        if math.isnan(e):  # a lost sample: weight 0
            continue
        for a in range(3):
            g[a] += X[j, a] * e
            for b in range(a + 1):
                G[a, b] += X[j, a] * X[j, b]
    s = _small_solve(G, g, 3)
    e2 = np.zeros(3)
    e2[2] = 1.0
    col = _small_solve(G, e2, 3)  # the last column of G^-1
    v = X[0, 2] if n > 0 else 0.0
    if not (col[2] > 0 and v > 0):
        return 0.0, math.inf
    return s[2] * v, col[2] * v * v


# -- one Gauss-Newton step and the global start point -------------------------

class FitStep(NamedTuple):
    """The model and the step rules of the window fit: sample time, sensor
    offset eliminated or not, the box ``lo`` ... ``hi`` of the ln-iterate,
    the forward-difference step ``h`` (ln units) and the largest change of
    an ln-parameter per step."""

    dt: float
    offset: bool
    lo: np.ndarray
    hi: np.ndarray
    h: float
    max_step: float


class FitWork(NamedTuple):
    """Scratch arrays of the window fit for windows of up to n samples
    (`fit_work`): the responses z (n) and X (n, 3), residuals r0, r1, the
    Jacobian J and its scaled copy Js (n, 3), the restart's rows A (n, 4) and
    the noise maps (3, 3, n)."""

    z: np.ndarray
    X: np.ndarray
    r0: np.ndarray
    r1: np.ndarray
    J: np.ndarray
    Js: np.ndarray
    A: np.ndarray
    maps: np.ndarray


@jit
def fit_work(n: int) -> FitWork:
    """`FitWork` for windows of up to `n` samples."""
    return FitWork(np.empty(n), np.empty((n, 3)), np.empty(n), np.empty(n),
                   np.empty((n, 3)), np.empty((n, 3)), np.empty((n, 4)),
                   np.empty((3, 3, n)))


@jit
def gauss_newton(lt, y, u, n0, n, mu, step, w):
    """One damped Gauss-Newton step of the window fit at ``lt`` = (ln m, ln d,
    ln c); `step` (`FitStep`) bounds the iterate, `w` (`FitWork`) is scratch.

    The Jacobian by forward differences (step ``step.h`` in ln units),
    columns scaled to unit norm; `mu` damps the scaled directions (singular
    value s moves by s**2 / (s**2 + mu) of the Gauss-Newton step); no
    ln-parameter moves by more than ``step.max_step``.

    Returns
    -------
    new : ndarray, shape (3,)
    rms : float
        RMS residual at `lt`.
    cond : float
        Condition number of the scaled Jacobian (inf if singular).
    se : ndarray, shape (4,)
        Standard errors per unit noise standard deviation of (ln omega_0,
        ln d, ln m, ln c) from (J^T J)^-1 of the profiled residual (the
        window's initial state eliminated: variable projection gives the
        same covariance of the parameters as the full problem); inf where
        not identified. The window's own information, undamped (the
        tracker's errors: `rtcontrol.estimators.output_error`).
    V, s, scale : ndarray
        The scaled Jacobian's right singular vectors (columns), singular
        values and column scales (J = Js diag(scale), Js = U diag(s) V^T,
        written into ``Js[:n]``; I, 0, 1 and Js = 0 where a column vanishes
        or is not finite).
    """
    dt, offset, lo, hi, h = step.dt, step.offset, step.lo, step.hi, step.h
    z, X, r0, r1, J, Js = w.z, w.X, w.r0, w.r1, w.J, w.Js
    ss = residual(lt[0], lt[1], lt[2], y, u, n0, n, dt, offset, z, X, r0)
    rms = math.sqrt(ss / max(window_count(y, n0, n), 1))  # lost samples: weight 0
    scale = np.empty(3)
    for i in range(3):
        p = lt.copy()
        p[i] += h
        residual(p[0], p[1], p[2], y, u, n0, n, dt, offset, z, X, r1)
        scale[i] = difference_column(r1, r0, h, J, i, n)
    se = np.full(4, math.inf)
    for i in range(3):
        if not (scale[i] > 0 and math.isfinite(scale[i])):
            Js[:n] = 0.0  # no direction identified: the step does not move
            return lt.copy(), rms, math.inf, se, np.eye(3), np.zeros(3), np.ones(3)
    scale_columns(J, scale, n)
    Js[:n] = J[:n]  # damped_step overwrites J
    dz, s, V = damped_step(J, r0, n, mu)
    move = dz / scale
    big = max(abs(move[0]), abs(move[1]), abs(move[2]))
    if big > step.max_step:
        move *= step.max_step / big
    new = np.empty(3)
    for i in range(3):
        new[i] = min(max(lt[i] + move[i], lo[i]), hi[i])
    smax, smin = max(s[0], s[1], s[2]), min(s[0], s[1], s[2])
    cond = smax / smin if smin > 0 else math.inf
    # covariance of ln theta per unit noise variance: (J^T J)^-1
    for k in range(4):
        acc = 0.0
        for j in range(3):
            w = 0.0
            for i in range(3):
                w += V[i, j] * _SE_DIRECTIONS[k, i] / scale[i]
            if s[j] > 0:
                acc += (w / s[j]) ** 2
            elif w != 0.0:
                acc = math.inf
        if math.isfinite(acc):
            se[k] = math.sqrt(acc)
    return new, rms, cond, se, V, s, scale


@jit
def _drop_lost_rows(A, b, n, p):
    """Zero the rows of ``A[:n, :p] x = b[:n]`` that hold a lost sample (NaN)."""
    for j in range(n):
        bad = math.isnan(b[j])
        for k in range(p):
            bad = bad or math.isnan(A[j, k])
        if bad:
            b[j] = 0.0
            for k in range(p):
                A[j, k] = 0.0


@jit
def window_count(y, n0, n):
    """Samples of the window ``y[n0:n0+n]`` that arrived (not NaN)."""
    count = 0
    for j in range(n0, n0 + n):
        if not math.isnan(y[j]):
            count += 1
    return count


@jit
def window_power(y, n0, n):
    """Mean square of the window's samples ``y[n0:n0+n]`` that arrived (NaN:
    lost; 0 if none did)."""
    acc = 0.0
    for j in range(n0, n0 + n):
        if not math.isnan(y[j]):
            acc += y[j] * y[j]
    count = window_count(y, n0, n)
    return acc / count if count else 0.0


@jit
def restart(lt, anchor, y, u, n0, n, step, span, spacing, w):
    """Global start point of the window fit: the best of `lt`, `anchor`, the
    ARX fit of the window and a grid of omega_0.

    The ARX fit solves (4a) over the window by least squares and inverts
    (5) (exact on noise-free data of one model). The grid spans omega_0 in
    [omega_0 / span, omega_0 * span] at ratio steps exp(spacing), with
    delta = d / 2m of `lt`; per point the response is linear in 1/m and in
    the initial state, so both are fitted by least squares (a search over
    omega_0 alone). Each candidate, clipped to [lo, hi], is judged by its
    residual on the window; the first of equal ones wins. `step`
    (`FitStep`): model and box; `w` (`FitWork`): scratch.

    Returns
    -------
    best : ndarray, shape (3,)
    rms : float
        Its RMS residual.
    """
    dt, offset, lo, hi = step.dt, step.offset, step.lo, step.hi
    z, X, r, A = w.z, w.X, w.r0, w.A
    lm, ld, lc = lt[0], lt[1], lt[2]
    l2delta = ld - lm  # ln(2 delta) = ln(d / m)
    w_span = math.log(span)
    n_grid = int(math.floor((2 * w_span + 1e-12) / spacing)) + 1
    cand = np.empty((3 + n_grid, 3))
    ok = np.zeros(3 + n_grid, np.bool_)
    cand[0], cand[1] = lt, anchor
    ok[0] = ok[1] = True
    # the ARX fit: rows of (4a), oldest first
    m_rows = n - 2
    A[:m_rows, 0] = y[n0 + 1:n0 + n - 1]
    A[:m_rows, 1] = y[n0 + 2:n0 + n]
    A[:m_rows, 2] = -u[n0:n0 + n - 2]
    A[:m_rows, 3] = -u[n0 + 1:n0 + n - 1]
    r[:m_rows] = -y[n0:n0 + n - 2]
    _drop_lost_rows(A, r, m_rows, 4)
    theta, solved = lstsq(A, r, m_rows, 4)
    if solved:
        m, d, c = _to_physical(theta[0], theta[1], theta[2], theta[3], dt, False)
        if (math.isfinite(m) and math.isfinite(d) and math.isfinite(c)
                and m > 0 and d > 0 and c > 0):
            cand[2, 0], cand[2, 1], cand[2, 2] = math.log(m), math.log(d), math.log(c)
            ok[2] = True
    # the grid of omega_0, 1/m and the initial state by least squares
    p = 4 if offset else 3
    for g in range(n_grid):
        lw2 = lc - lm + 2 * (-w_span + g * spacing)  # ln omega_0**2
        responses(0.0, l2delta, lw2, u, n0, n, dt, offset, z, X)  # m = 1
        A[:n, 0] = z[:n]
        A[:n, 1:p] = X[:n, :p - 1]
        r[:n] = y[n0:n0 + n]
        _drop_lost_rows(A, r, n, p)
        coef, solved = lstsq(A, r, n, p)
        if solved and coef[0] > 0:  # coef[0] = 1 / m
            lm_g = -math.log(coef[0])
            cand[3 + g, 0], cand[3 + g, 1] = lm_g, lm_g + l2delta
            cand[3 + g, 2] = lm_g + lw2
            ok[3 + g] = True
    best = lt.copy()
    best_ss = math.inf
    for i in range(3 + n_grid):
        if ok[i]:
            for j in range(3):
                cand[i, j] = min(max(cand[i, j], lo[j]), hi[j])
            ss = residual(cand[i, 0], cand[i, 1], cand[i, 2], y, u, n0, n, dt, offset,
                          z, X, r)
            if ss < best_ss:
                best[:] = cand[i]
                best_ss = ss
    # nothing evaluable: the iterate, inf
    return best, math.sqrt(best_ss / max(window_count(y, n0, n), 1))


@jit
def restart_due(n: int, n_min: int, L: int) -> bool:
    """True if a window of `n` samples in re-acquisition gets a global start:
    at n = n_min, 2 n_min, 4 n_min, ... < L - 1, at L - 1 (the last short
    window), and every L samples after that while the fit fails."""
    if n >= L - 1:
        return (n - L + 1) % L == 0
    k = n_min
    while k < n:
        k *= 2
    return n == k
