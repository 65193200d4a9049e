"""Fading memory (Section 3.2): weights r**n and the weighted least squares.

The n-th equation (n = 0 the newest) is multiplied by r**n; N is the
smallest integer N > 4 with r**N < tau, and rows n = 0 ... N are kept.
The least-squares problem is solved with column scaling and a thin SVD
(the Moore-Penrose solution): the raw matrices are badly conditioned
(1e4-1e7) and normal equations would square that.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg.lapack import dgesdd as _dgesdd

from .._validation import check_open_interval

__all__ = ["fading_weights", "weighted_lstsq", "window_rows"]

_EPS = float(np.finfo(float).eps)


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
    Aw = A * weights[:, None]
    bw = b * weights
    scale = np.sqrt((Aw * Aw).sum(axis=0))
    if not np.all(scale > 0) or not np.all(np.isfinite(scale)):
        return np.full(A.shape[1], np.nan), math.inf
    # thin SVD (LAPACK dgesdd, called directly: a third of numpy's call
    # overhead on these small systems): the Moore-Penrose solution, with
    # numpy.linalg.lstsq's rank cut-off
    U, sv, Vt, info = _dgesdd(Aw / scale, compute_uv=1, full_matrices=0)
    if info != 0 or not sv[-1] > sv[0] * max(A.shape) * _EPS:
        return np.full(A.shape[1], np.nan), math.inf
    return (Vt.T @ ((U.T @ bw) / sv)) / scale, float(sv[0] / sv[-1])
