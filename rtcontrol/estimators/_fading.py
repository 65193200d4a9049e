"""Fading memory (Section 3.2): weights r**n and the weighted least squares.

The n-th equation (n = 0 the newest) is multiplied by r**n; N is the
smallest integer N > 4 with r**N < tau, and rows n = 0 ... N are kept.
The least-squares problem is solved with column scaling and a thin SVD
(the Moore-Penrose solution): the raw matrices are badly conditioned
(1e4-1e7) and normal equations would square that. `scaled_svd` (the
factors) and `scaled_solve` (the solution) are that solver for every batch
least-squares problem of the package: `weighted_lstsq` here, the batch
identification of `rtcontrol.design.identification`.

The recursive form (`qr_update`, `qr_solve`) keeps the triangular factor
R and Q^T b of the weighted problem instead of the rows: each new row enters
after R and Q^T b are multiplied by r (every older row then carries one
more factor r), by Givens rotations (orthogonal, so the condition number
is that of the data, not its square). Cost per sample O(p**2), independent
of the memory length. `qr_solve` scales the columns of R to unit norm (the
column norms of R are those of the weighted matrix), takes the condition
number from the singular values of that p x p factor (one-sided Jacobi when
compiled, LAPACK when interpreted) and back-substitutes: the solution
never goes through the SVD.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg.lapack import dgesdd as _dgesdd

from .._jit import HAVE_NUMBA, jit
from .._validation import check_open_interval

__all__ = ["fading_mean_update", "fading_weights", "qr_solve", "qr_update",
           "scaled_solve", "scaled_svd", "weighted_lstsq", "window_rows"]

_EPS = float(np.finfo(float).eps)


@jit
def fading_mean_update(x, i_value: int, i_info: int, d: float, var: float,
                       rate: float) -> float:
    """Fold a measurement ``x[i_value] + d`` of variance `var` into the
    fading mean ``x[i_value]`` weighted by information (``x[i_info]``, the
    older information fading by exp(-rate) per update), in place; returns
    the mean's change. The slow sensor offsets of both loops' estimators."""
    info = 1.0 / var
    x[i_info] = math.exp(-rate) * x[i_info] + info
    shift = d * info / x[i_info]
    x[i_value] += shift
    return shift


def window_rows(r: float, tau: float) -> int:
    """Return the number of rows N + 1 kept for fading factor `r`, tolerance `tau`.

    Examples
    --------
    >>> window_rows(0.8, 2e-5)   # Table 1: r**49 = 1.8e-5 < 2e-5
    50
    """
    r = check_open_interval("r", r, 0, 1)
    tau = check_open_interval("tau", tau, 0, 1)
    N = math.floor(math.log(tau) / math.log(r)) + 1  # smallest N with r**N < tau
    while r ** (N - 1) < tau:  # guard against rounding in the log ratio
        N -= 1
    while not r**N < tau:
        N += 1
    return max(N, 5) + 1


def fading_weights(r: float, n_rows: int) -> np.ndarray:
    """Return the row weights r**n, oldest row first (n = n_rows-1 ... 0)."""
    return r ** np.arange(n_rows - 1, -1, -1, dtype=float)


def scaled_svd(A):
    """Return the column norms of `A` and the thin SVD of `A` scaled by them.

    The one column-scaled SVD of the package: `weighted_lstsq`, the batch
    identification (`rtcontrol.design.identification.batch_estimate`) and the
    output-error steps factor their systems here.

    Parameters
    ----------
    A : ndarray, shape (n_rows, n_par)

    Returns
    -------
    scale : ndarray, shape (n_par,)
        2-norms of the columns of `A`.
    U, sv, Vt : ndarray or None
        ``A / scale = U @ diag(sv) @ Vt``, `sv` descending, shapes
        (n_rows, k), (k,), (k, n_par) with k = min(n_rows, n_par); all three
        None if a column is zero or not finite, or the SVD fails.
    """
    scale = np.sqrt((A * A).sum(axis=0))
    if not np.all(scale > 0) or not np.all(np.isfinite(scale)):
        return scale, None, None, None
    # thin SVD (LAPACK dgesdd, called directly: a third of numpy's call
    # overhead on these small systems)
    U, sv, Vt, info = _dgesdd(A / scale, compute_uv=1, full_matrices=0)
    if info != 0:
        return scale, None, None, None
    return scale, U, sv, Vt


def scaled_solve(svd, b, rcond: float | None = None):
    """Solve min || A theta - b || from ``svd = scaled_svd(A)``.

    Parameters
    ----------
    svd : tuple
        ``(scale, U, sv, Vt)`` as returned by `scaled_svd`.
    b : ndarray, shape (n_rows,)
    rcond : float, optional
        Singular values at or below ``rcond * sv[0]`` mean rank loss;
        default ``max(n_rows, n_par) * eps``, numpy.linalg.lstsq's cut-off.

    Returns
    -------
    theta : ndarray, shape (n_par,)
        The Moore-Penrose solution; NaN if `A` has a zero column or is rank
        deficient.
    cond : float
        2-norm condition number of the column-scaled `A` (inf if rank
        deficient).
    """
    scale, U, sv, Vt = svd
    if U is None:
        return np.full(scale.shape[0], np.nan), math.inf
    if rcond is None:
        rcond = max(U.shape[0], Vt.shape[1]) * _EPS
    if not sv[-1] > sv[0] * rcond:
        return np.full(scale.shape[0], np.nan), math.inf
    return (Vt.T @ ((U.T @ b) / sv)) / scale, float(sv[0] / sv[-1])


def weighted_lstsq(A, b, weights):
    """Solve min || diag(weights) (A theta - b) || with column scaling.

    Parameters
    ----------
    A : ndarray, shape (n_rows, n_par)
    b : ndarray, shape (n_rows,)
    weights : ndarray, shape (n_rows,)

    Returns
    -------
    theta : ndarray, shape (n_par,)
        Solution; NaN if a column is identically zero.
    cond : float
        2-norm condition number of the weighted, column-scaled matrix
        (inf if it is rank deficient).
    """
    return scaled_solve(scaled_svd(A * weights[:, None]), b * weights)


@jit
def qr_update(Rz, row, r: float) -> float:
    """Fade and update a triangular least-squares factor in place.

    Parameters
    ----------
    Rz : ndarray, shape (p, p + 1)
        ``[R | Q^T b]`` of the rows so far (upper triangular R); replaced by
        the factor of the rows multiplied by `r` with `row` appended.
    row : ndarray, shape (p + 1,)
        New row ``[a | b]`` with weight 1.
    r : float
        Fading factor; a row n samples old carries the weight r**n.

    Returns
    -------
    float
        What is left of the row's right-hand side after the rotations: the
        residual sum of squares of the problem grows by its square (rotations
        keep norms), ``RSS_new = r**2 RSS + e**2``.

    Notes
    -----
    Givens rotations zero `row` against the diagonal of R one column at a
    time, with the diagonal kept non-negative.
    """
    p = Rz.shape[0]
    for i in range(p):
        for j in range(i, p + 1):
            Rz[i, j] *= r
    a = row.copy()
    for i in range(p):
        if a[i] == 0.0:
            continue
        h = math.hypot(Rz[i, i], a[i])
        cs, sn = Rz[i, i] / h, a[i] / h
        Rz[i, i], a[i] = h, 0.0
        for j in range(i + 1, p + 1):
            t1, t2 = Rz[i, j], a[j]
            Rz[i, j] = cs * t1 + sn * t2
            a[j] = cs * t2 - sn * t1
    return a[p]


@jit
def jacobi_orthogonalize(A, V) -> None:
    """One-sided (Hestenes) Jacobi, in place: rotate pairs of columns of `A`
    until they are orthogonal, applying the same rotations to the columns of
    `V`. Then ``A_in @ V_in = A @ V^T``-wise: A_in = (A / s) diag(s) (V_in^T
    V)^T with s the column norms of A, the singular values (small ones to high
    relative accuracy on a column-scaled matrix)."""
    n = A.shape[1]
    for sweep in range(60):
        rotated = False
        for i in range(n - 1):
            for j in range(i + 1, n):
                alpha = beta = gamma = 0.0
                for k in range(A.shape[0]):
                    alpha += A[k, i] * A[k, i]
                    beta += A[k, j] * A[k, j]
                    gamma += A[k, i] * A[k, j]
                if gamma == 0.0 or abs(gamma) <= _EPS * math.sqrt(alpha * beta):
                    continue
                rotated = True
                zeta = (beta - alpha) / (2.0 * gamma)
                t = math.copysign(1.0, zeta) / (
                    abs(zeta) + math.sqrt(1.0 + zeta * zeta))
                cs = 1.0 / math.sqrt(1.0 + t * t)
                sn = cs * t
                for k in range(A.shape[0]):
                    ai, aj = A[k, i], A[k, j]
                    A[k, i] = cs * ai - sn * aj
                    A[k, j] = sn * ai + cs * aj
                for k in range(V.shape[0]):
                    vi, vj = V[k, i], V[k, j]
                    V[k, i] = cs * vi - sn * vj
                    V[k, j] = sn * vi + cs * vj
        if not rotated:
            break


def jacobi_extreme_sv(S):
    """Largest and smallest singular value of a small square matrix
    (`jacobi_orthogonalize`: the column norms after the rotations)."""
    A = S.copy()
    n = A.shape[1]
    jacobi_orthogonalize(A, np.zeros((0, n)))
    smax, smin = 0.0, math.inf
    for j in range(n):
        acc = 0.0
        for k in range(A.shape[0]):
            acc += A[k, j] * A[k, j]
        sv = math.sqrt(acc)
        smax, smin = max(smax, sv), min(smin, sv)
    return smax, smin


def _lapack_extreme_sv(S):
    """Largest and smallest singular value by LAPACK (numpy)."""
    sv = np.linalg.svd(S, compute_uv=False)
    return sv[0], sv[-1]


# Compiled, one-sided Jacobi is exact and cheap (~0.1 us for 4 x 4; numba's
# np.linalg.svd costs ~5 us of allocation and workspace queries per call);
# interpreted, Jacobi costs ~400 us and LAPACK ~10 us. Both give the singular
# values to ~1e-13 relative (tests/test_fast.py); only `cond` (and the rank
# cut-off at its edge) can see the difference, never the solution, which
# is back-substituted in both.
_extreme_sv = jit(jacobi_extreme_sv) if HAVE_NUMBA else _lapack_extreme_sv


@jit
def column_norms(Rz):
    """Norms of the first p columns of the upper triangular ``Rz`` (p x p+1):
    those of the matrix it factors."""
    p = Rz.shape[0]
    scale = np.empty(p)
    for j in range(p):
        acc = 0.0
        for i in range(j + 1):
            acc += Rz[i, j] * Rz[i, j]
        scale[j] = math.sqrt(acc)
    return scale


@jit
def qr_solve(Rz, n_rows: int):
    """Solve the least-squares problem held in ``[R | Q^T b]``.

    Parameters
    ----------
    Rz : ndarray, shape (p, p + 1)
    n_rows : int
        Number of rows the rank cut-off is scaled with (as numpy's lstsq:
        singular values below sv_max * max(n_rows, p) * eps mean rank loss).

    Returns
    -------
    theta : ndarray, shape (p,)
        Solution; NaN if a column is zero or the system is rank deficient.
    cond : float
        2-norm condition number of the column-scaled R (inf if rank
        deficient): that of the weighted, column-scaled matrix.
    """
    p = Rz.shape[0]
    theta = np.full(p, np.nan)
    scale = column_norms(Rz)
    for j in range(p):
        if not (scale[j] > 0 and math.isfinite(scale[j])):
            return theta, math.inf
    S = np.zeros((p, p))
    for i in range(p):
        for j in range(i, p):
            S[i, j] = Rz[i, j] / scale[j]
    smax, smin = _extreme_sv(S)
    if not smin > smax * max(n_rows, p) * _EPS:
        return theta, math.inf
    w = np.empty(p)
    for i in range(p - 1, -1, -1):
        acc = Rz[i, p]
        for j in range(i + 1, p):
            acc -= S[i, j] * w[j]
        w[i] = acc / S[i, i]
    for j in range(p):
        theta[j] = w[j] / scale[j]
    return theta, smax / smin
