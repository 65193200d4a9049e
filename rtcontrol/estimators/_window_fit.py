"""The modulating-function window fit as compiled kernels (Section 4.2).

One solve of the newest M + N_rts samples per sample: the rows (7)-(9) of
the N_rts windows, the column-scaled least squares with the fading row
weights (``'ls'``) or, from that pilot, the generalised least squares with
the rows' first-order noise covariance (``'gls'``), and the covariance of
the estimate (`rtcontrol.estimators.modulating.modulating_fit` is its
reference in NumPy and states the formulas). Every family of weighting
functions runs here (the sliding kernel, `rtcontrol.estimators._sliding`,
covers Table 2's cosines with plain least squares by running sums).

The python-control block, the offline path and the compiled driver all call
`window_fit_step`, so the drivers agree bit for bit. Its state: the windows
of y and u (oldest first), the count of samples seen, the covariance of the
unknowns (row major), then the outputs theta, cond, valid, theta_se: the
same tail as the sliding kernel's, which `duffing_estimates` reads.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .._jit import HAVE_NUMBA, jit, jit_sums
from ._fading import jacobi_orthogonalize
from ._se import SE_UNBOUNDED, bounded_se
from ._sliding import noise_variance

__all__ = ["WindowFitPlan", "noise_gain_numpy", "polyval_rows_numpy", "rows_numpy",
           "window_fit", "window_fit_plan", "window_fit_state_size", "window_fit_step"]

_EPS = float(np.finfo(float).eps)


class WindowFitPlan(NamedTuple):
    """What the window kernels need of one `ModulatingPlan`: the window (M
    intervals, N_rts windows), the quadrature-weighted derivatives of the
    weighting functions per term K (n_w, n_terms, M + 1) and of the input
    Ku, the terms' polynomial coefficients and those of their derivatives,
    the selection of the unknowns S and the known coefficients, the row
    weights, and whether the solve is the generalised one."""

    M: int
    N_rts: int
    K: np.ndarray
    Ku: np.ndarray
    powers: np.ndarray
    dpowers: np.ndarray
    S: np.ndarray
    known: np.ndarray
    weights: np.ndarray
    gls: bool


def window_fit_plan(plan) -> WindowFitPlan:
    """The `WindowFitPlan` of a `ModulatingPlan`."""
    c = np.ascontiguousarray
    return WindowFitPlan(int(plan.M), int(plan.N_rts), c(plan.K, float), c(plan.Ku, float),
                         c(plan.powers, float), c(plan.dpowers, float), c(plan.S, float),
                         c(plan.known, float), c(plan.weights, float),
                         plan.solver == "gls")


def window_fit_state_size(p: WindowFitPlan) -> int:
    """Length of the block's state: 2 (M + N_rts) + 1 + n^2 + 2 n + 2."""
    n = p.S.shape[1]
    return 2 * (p.M + p.N_rts) + 1 + n * n + 2 * n + 2


def _polyval_rows_loops(coef, y):
    """out[t, j] = sum_p coef[t, p] y_j**p (Horner, highest power first)."""
    out = np.zeros((coef.shape[0], y.shape[0]))
    for t in range(coef.shape[0]):
        for q in range(coef.shape[1] - 1, -1, -1):
            c = coef[t, q]
            for j in range(y.shape[0]):
                out[t, j] = out[t, j] * y[j] + c
    return out


def _rows_loops(y, u, p, G):
    """Rows (A, b) of the N_rts windows of (y, u) (oldest first); `G` the
    terms' values g_t(y_j) over all samples (`_polyval_rows`)."""
    M, n_win, n_w, n_t = p.M, p.N_rts, p.K.shape[0], p.K.shape[1]
    n_p, n_u = p.S.shape[1], p.Ku.shape[1]
    A = np.zeros((n_win * n_w, n_p))
    b = np.zeros(n_win * n_w)
    for i in range(n_win):
        for w in range(n_w):
            r = i * n_w + w
            acc_b = 0.0
            for j in range(n_u):
                acc_b += p.Ku[w, j] * u[i + j]
            for t in range(n_t):
                It = 0.0
                for j in range(M + 1):
                    It += p.K[w, t, j] * G[t, i + j]
                for c in range(n_p):
                    A[r, c] += It * p.S[t, c]
                acc_b -= It * p.known[t]
            b[r] = acc_b
    return A, b


def _jacobi_svd(A):
    """Thin SVD of `A` (rows >= columns) by one-sided Jacobi
    (`jacobi_orthogonalize`): U, sv (descending), Vt."""
    n = A.shape[1]
    B = A.copy()
    V = np.eye(n)
    jacobi_orthogonalize(B, V)
    sv = np.sqrt((B * B).sum(axis=0))
    order = np.argsort(-sv)
    U = np.empty_like(B)
    Vt = np.empty((n, n))
    s = np.empty(n)
    for c in range(n):
        k = order[c]
        s[c] = sv[k]
        for r in range(B.shape[0]):
            U[r, c] = B[r, k] / sv[k] if sv[k] > 0 else 0.0
        for r in range(n):
            Vt[c, r] = V[r, k]
    return U, s, Vt


def _lapack_svd(A):
    """Thin SVD of `A` by LAPACK (numpy)."""
    return np.linalg.svd(A, full_matrices=False)


# Compiled, one-sided Jacobi: exact to rounding and ~0.3 us on these 10 x 2
# systems, where numba's np.linalg.svd costs ~2 us of workspace queries per
# call; interpreted, LAPACK. Both give the same solution to rounding.
_thin_svd = jit(_jacobi_svd) if HAVE_NUMBA else _lapack_svd


def polyval_rows_numpy(coef, y):
    """`_polyval_rows_loops` in NumPy."""
    return coef @ np.vander(y, coef.shape[1], increasing=True).T


def rows_numpy(y, u, p, G):
    """`_rows_loops` in NumPy: the rows (A, b) of the windows, G the terms'
    values (`_polyval_rows`); `rtcontrol.estimators.modulating.modulating_rows`
    is its one-window form."""
    M, n_u = p.M, p.Ku.shape[1]
    A, b = [], []
    for i in range(p.N_rts):
        I = np.einsum("ltj,tj->lt", p.K, G[:, i:i + M + 1])  # noqa: E741 - the paper's I
        A.append(I @ p.S)
        b.append(p.Ku @ u[i:i + n_u] - I @ p.known)
    return np.vstack(A), np.concatenate(b)


def noise_gain_numpy(y, p, theta):
    """`_noise_gain_loops` in NumPy (`rtcontrol.estimators.modulating.row_noise_gain`
    is its one-window form)."""
    M, n_w = p.M, p.K.shape[0]
    H = polyval_rows_numpy(p.dpowers, y) * (p.known + p.S @ theta)[:, None]
    G = np.zeros((p.N_rts * n_w, M + p.N_rts))
    for i in range(p.N_rts):
        G[i * n_w:(i + 1) * n_w, i:i + M + 1] = -np.einsum("ltj,tj->lj", p.K,
                                                           H[:, i:i + M + 1])
    return G


def _gram_numpy(G, M: int, n_w: int):
    """`_gram_loops` in NumPy."""
    return G @ G.T


@jit
def _scaled_svd(A):
    """Column norms of `A` and the thin SVD of the column-scaled `A`; ok
    False if a column is zero or not finite."""
    scale = np.sqrt((A * A).sum(axis=0))
    ok = True
    for c in range(scale.shape[0]):
        if not (scale[c] > 0 and math.isfinite(scale[c])):
            ok = False
    if not ok:
        return scale, np.zeros((0, 0)), np.zeros(0), np.zeros((0, 0)), False
    U, sv, Vt = _thin_svd(np.ascontiguousarray(A / scale))
    return scale, U, sv, Vt, True


@jit
def _lstsq(A, b, w):
    """min || diag(w) (A theta - b) || by the column-scaled SVD: theta,
    cond, and P = pinv(diag(w) A) diag(w) (theta = P b); NaN and inf if
    a column is zero or the system rank deficient (numpy.lstsq's cut-off)."""
    n_p = A.shape[1]
    Aw = A * w.reshape((-1, 1))
    scale, U, sv, Vt, ok = _scaled_svd(Aw)
    if not ok or not sv[-1] > sv[0] * max(A.shape[0], n_p) * _EPS:
        return np.full(n_p, np.nan), math.inf, np.zeros((n_p, A.shape[0]))
    P = np.ascontiguousarray(Vt.T / sv) @ np.ascontiguousarray(U.T)  # pinv of the rows
    P = P / scale.reshape((-1, 1)) * w.reshape((1, -1))
    return P @ b, float(sv[0] / sv[-1]), P


def _noise_gain_loops(y, p, theta):
    """G (N_rts * n_w, M + N_rts): the rows' first-order sensitivity to the
    noise on y at `theta` (`rtcontrol.estimators.modulating.row_noise_gain`
    per window, placed at the window's samples)."""
    M, n_win, n_w, n_t = p.M, p.N_rts, p.K.shape[0], p.K.shape[1]
    H = _polyval_rows(p.dpowers, y)  # g_t'(y_j), then times coef_t
    for t in range(n_t):
        coef = p.known[t]
        for c in range(theta.shape[0]):
            coef += p.S[t, c] * theta[c]
        h = H[t]
        for j in range(y.shape[0]):
            h[j] *= coef
    G = np.zeros((n_win * n_w, M + n_win))
    for i in range(n_win):
        for w in range(n_w):
            g = G[i * n_w + w, i:i + M + 1]
            for t in range(n_t):
                k, h = p.K[w, t], H[t, i:i + M + 1]
                for j in range(M + 1):
                    g[j] -= k[j] * h[j]
    return G


def _gram_loops(G, M: int, n_w: int):
    """G G^T of the noise gains: row r of window i is zero outside samples
    i ... i + M, so each pair sums over the samples both windows hold."""
    n = G.shape[0]
    C = np.empty((n, n))
    for r1 in range(n):
        i1 = r1 // n_w
        for r2 in range(r1, n):
            i2 = r2 // n_w
            lo, hi = max(i1, i2), min(i1, i2) + M + 1
            g1, g2 = G[r1, lo:hi], G[r2, lo:hi]
            acc = 0.0
            for j in range(hi - lo):
                acc += g1[j] * g2[j]
            C[r1, r2] = acc
            C[r2, r1] = acc
    return C


@jit
def _cholesky(C):
    """Lower Cholesky factor of `C`; ok False if C is not positive definite."""
    n = C.shape[0]
    L = np.zeros((n, n))
    for j in range(n):
        d = C[j, j]
        for k in range(j):
            d -= L[j, k] * L[j, k]
        if not d > 0:
            return L, False
        L[j, j] = math.sqrt(d)
        for i in range(j + 1, n):
            s = C[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            L[i, j] = s / L[j, j]
    return L, True


@jit
def _forward(L, B):
    """L^-1 B (L lower triangular), B (n,) or (n, m) as 2-D."""
    n, m = B.shape[0], B.shape[1]
    X = np.zeros((n, m))
    for c in range(m):
        for i in range(n):
            s = B[i, c]
            for k in range(i):
                s -= L[i, k] * X[k, c]
            X[i, c] = s / L[i, i]
    return X


# compiled: the loops (vectorised sums); interpreted: NumPy (~100x faster there)
if HAVE_NUMBA:
    _polyval_rows, _rows = jit_sums(_polyval_rows_loops), jit_sums(_rows_loops)
    _noise_gain, _gram = jit_sums(_noise_gain_loops), jit_sums(_gram_loops)
else:
    _polyval_rows, _rows = polyval_rows_numpy, rows_numpy
    _noise_gain, _gram = noise_gain_numpy, _gram_numpy


#: A GLS window whose whitened residual exceeds this many noise variances
#: is a misfit (`window_fit_step`: not valid): a window across a parameter
#: step holds two plants, which no constant parameters explain. Its
#: chi-square has rows - unknowns degrees of freedom (8 for the Duffing
#: default: upper 1e-6 quantile 42.7); measured in steady state 4-7
#: noise-free and 1-15 at 60 dB, across the a2 and a3 steps 4e2-1e11
#: (benchmarks/README.md, "The Duffing window's consistency").
WINDOW_CHI2_MAX = 50.0


@jit
def window_fit(y, u, p):
    """theta, cond, the covariance of the unknowns and the chi-square of the
    whitened residual (GLS; NaN with least squares) from one window of y and
    u (`p.M + p.N_rts` samples each, oldest first); NaN theta (and
    covariance) where the system does not determine them."""
    n_p = p.S.shape[1]
    nan_cov = np.full((n_p, n_p), np.nan)
    A, b = _rows(y, u, p, _polyval_rows(p.powers, y))
    theta, cond, P = _lstsq(A, b, p.weights)
    for c in range(n_p):
        if not math.isfinite(theta[c]):
            return theta, cond, nan_cov, math.nan
    sigma2 = noise_variance(y)
    Gn = _noise_gain(y, p, theta)
    C = _gram(Gn, p.M, p.K.shape[0])
    if not p.gls:
        return theta, cond, sigma2 * (P @ C @ np.ascontiguousarray(P.T)), math.nan
    L, ok = _cholesky(C)
    if not ok:
        return np.full(n_p, np.nan), math.inf, nan_cov, math.nan
    Aw = _forward(L, A)
    bw = np.ascontiguousarray(_forward(L, b.reshape((-1, 1)))[:, 0])
    theta, cond, P = _lstsq(Aw, bw, np.ones(b.shape[0]))
    for c in range(n_p):
        if not math.isfinite(theta[c]):
            return theta, cond, nan_cov, math.nan
    chi2 = 0.0
    for i in range(bw.shape[0]):
        e = bw[i]
        for c in range(n_p):
            e -= Aw[i, c] * theta[c]
        chi2 += e * e
    chi2 = chi2 / sigma2 if sigma2 > 0 else math.inf
    return theta, cond, sigma2 * (P @ np.ascontiguousarray(P.T)), chi2


@jit
def window_fit_step(x, yk: float, uk: float, p) -> None:
    """Advance the window block's state by one sample, in place: shift
    (yk, uk) into the windows, count, and once the windows are full write
    the covariance and the outputs (theta, cond, valid, theta_se) of
    `window_fit`; before that and where the fit is not determined theta
    and cond 0, valid 0, the SEs and the covariance's diagonal
    `SE_UNBOUNDED`; so too where a GLS window is a misfit (its chi-square
    above `WINDOW_CHI2_MAX`: a window across a parameter step), which the
    safety logic then holds over."""
    L = p.M + p.N_rts
    n_p = p.S.shape[1]
    for j in range(L - 1):
        x[j] = x[j + 1]
        x[L + j] = x[L + j + 1]
    x[L - 1], x[2 * L - 1] = yk, uk
    ic = 2 * L
    count = min(x[ic] + 1.0, float(L))
    x[ic] = count
    icov = ic + 1
    io = icov + n_p * n_p
    for j in range(icov, x.shape[0]):
        x[j] = 0.0
    for j in range(n_p):
        x[icov + j * n_p + j] = SE_UNBOUNDED
        x[io + n_p + 2 + j] = SE_UNBOUNDED
    if count < L:
        return
    theta, cond, cov, chi2 = window_fit(x[:L], x[L:2 * L], p)
    for j in range(n_p):
        if not math.isfinite(theta[j]):
            return
    if chi2 > WINDOW_CHI2_MAX:
        return
    for a in range(n_p):
        for c in range(n_p):
            v = cov[a, c]
            x[icov + a * n_p + c] = v if math.isfinite(v) else SE_UNBOUNDED
        x[io + a] = theta[a]
        d = cov[a, a]
        x[io + n_p + 2 + a] = bounded_se(math.sqrt(d)) if d >= 0 else SE_UNBOUNDED
    x[io + n_p] = cond if math.isfinite(cond) else 0.0
    x[io + n_p + 1] = 1.0


WindowFitPlan.kernel = window_fit_step  # the in-place update `plan_update` runs
