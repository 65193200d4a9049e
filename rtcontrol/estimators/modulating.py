"""Modulating-function (variational) estimator of Section 4.2, for any `Model`.

The equation of motion is multiplied by weighting functions w and integrated
over a window of exactly M samples intervals, [t_e - M dt, t_e]; derivatives
are moved onto w by parts (the boundary terms vanish by (8)), so only the
sensed position enters (eqs. (7), (9))::

    sum_t coef_t (-1)**k_t  int w^(k_t)(t) g_t(x(t)) dt  =  int w(t) u(t) dt

Decisions that set the accuracy (each pinned in ``tests/test_modulating.py``):

- the window spans M dt, one full period of w; the printed window
  [t_{k-M+1}, t_k] spans (M-1) dt, where (8) fails at the far end;
- u is a zero-order-hold staircase, so int w u dt is computed exactly per
  sample interval (analytic integral of w times the held value);
- the x-integrals use composite Simpson (3/8 rule on the last three
  intervals when M is odd); the trapezoid rule is available for comparison
  (its error floor is orders of magnitude higher).

Rows: every weighting function on each of the `N_rts` newest windows (ending
at t_k, t_{k-1}, ...), the window i samples back weighted r**i; solved by
column-scaled least squares (`weighted_lstsq`, the Moore-Penrose solution).

Sliding evaluation: with Table 2's cosine weights the block and
`estimate_modulating` (zero-order-hold input) do not re-integrate the
window at every sample; `rtcontrol.estimators._sliding` carries the
integrals as running Fourier sums, re-anchored against drift every M
samples, and solves the rows by Givens QR: cost per sample independent of
M. `modulating_solve` (direct integration, SVD) is the reference it is
checked against (tests/test_fast.py); the 'smooth' weights and measured
('interpolate') inputs and ``solver='gls'`` use the direct window solve.

``solver='gls'`` replaces the fading weights by the rows' noise covariance
(generalised least squares, `gls_lstsq`): with y = x + n, a row's residual
b - A theta is, to first order, G n with G the quadrature-weighted adjoint
of (7), G_j = -sum_t coef_t (-1)**k_t q_j w^(k_t)(tau_j) g_t'(y_j)
(`row_noise_gain`), so its covariance is sigma**2 G G^T: rows of
overlapping windows are correlated, rows of fast weighting functions are
noisy. G is evaluated at the data and at the plain least-squares pilot
estimate (the unknown terms' g' depend on it); sigma cancels.

Standard errors (outputs ``<p>_se`` after ``valid``, `_se.py`'s convention;
`modulating_fit`): the same first-order noise model gives the covariance of
the estimate, with sigma**2 estimated from the window itself
(`noise_variance`, 4th differences of y): for 'ls' the sandwich
sigma**2 (A^T W A)^-1 A^T W C W A (A^T W A)^-1 (W the squared row weights,
C = G G^T at theta_hat), for 'gls' sigma**2 (A^T C^-1 A)^-1 (C at the
pilot, the one the estimate used).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import control as ct
import numpy as np
import scipy.linalg

from .._choices import INPUTS, QUADRATURES, SOLVERS
from .._jit import jit
from .._validation import (
    check_choice,
    check_integer,
    check_open_interval,
    check_positive,
    check_record,
    check_samples,
)
from ..models import Model, duffing_model
from ._fading import scaled_svd, weighted_lstsq
from . import _offset_fit
from ._offset_fit import (
    OFFSET_EVERY,
    OFFSET_OUTPUTS,
    OffsetFitPlan,
    offset_fit_initial_state,
    offset_fit_state_labels,
    offset_fit_step,
    with_ramp,
)
from ._se import SE_UNBOUNDED, bounded_se
from ._sliding import (
    noise_variance,
    sliding_plan,
    sliding_state_size,
    sliding_step,
    sliding_sweep,
)
from ._window import sliding_estimates
from ._window_fit import (
    noise_gain_numpy,
    polyval_rows_numpy,
    rows_numpy,
    window_fit,
    window_fit_plan,
    window_fit_state_size,
    window_fit_step,
)

__all__ = [
    "ModulatingSettings",
    "INPUTS",
    "QUADRATURES",
    "SOLVERS",
    "ModulatingPlan",
    "cosine_weights",
    "estimate_modulating",
    "gls_covariance",
    "gls_lstsq",
    "hann_weights",
    "ls_covariance",
    "modulating_covariance",
    "modulating_estimator",
    "modulating_fit",
    "modulating_plan",
    "modulating_rows",
    "modulating_solve",
    "noise_variance",
    "quadrature_weights",
    "row_noise_gain",
    "smooth_weights",
]


def quadrature_weights(n_points: int, h: float, rule: str = "simpson") -> np.ndarray:
    """Weights q with sum q_j f_j ~ integral of f over n_points samples h apart."""
    n = n_points - 1  # intervals
    q = np.zeros(n_points)
    if rule == "trapezoid" or n < 2:
        q[:-1] += 0.5 * h
        q[1:] += 0.5 * h
        return q
    n13 = n if n % 2 == 0 else n - 3  # Simpson 1/3 part
    if n13 > 0:
        q[0:n13 + 1:2] += 2 * h / 3
        q[1:n13:2] += 4 * h / 3
        q[0] -= h / 3
        q[n13] -= h / 3
    if n13 != n:  # Simpson 3/8 on the last three intervals
        q[n13:n13 + 4] += 3 * h / 8 * np.array([1.0, 3.0, 3.0, 1.0])
    return q


def cosine_weights(M: int, dt: float, n_w: int = 2):
    """Table 2's weighting functions w_i = cos(2 pi i tau / (M dt)) - 1.

    Evaluated at tau_j = (j - M) dt, j = 0 ... M (tau = t - t_e).

    Returns
    -------
    W : ndarray, shape (n_w, 3, M + 1)
        w_i, its first and second derivative at the samples.
    Wu : ndarray, shape (n_w, M)
        Exact integrals of w_i over each sample interval [tau_j, tau_{j+1}].
    """
    T = M * dt
    tau = (np.arange(M + 1) - M) * dt
    W = np.empty((n_w, 3, M + 1))
    Wu = np.empty((n_w, M))
    for i in range(1, n_w + 1):
        a = 2 * math.pi * i / T
        W[i - 1, 0] = np.cos(a * tau) - 1.0
        W[i - 1, 1] = -a * np.sin(a * tau)
        W[i - 1, 2] = -a * a * np.cos(a * tau)
        s = np.sin(a * tau) / a
        Wu[i - 1] = np.diff(s) - dt
    return W, Wu


def smooth_weights(M: int, dt: float, n_w: int = 5, power: int = 4):
    """Smooth weighting functions: Hann**power windows times harmonics.

    w_1 = h, w_2 = h cos(a tau), w_3 = h sin(a tau), w_4 = h cos(2 a tau), ...
    with h = sin(pi (tau + T)/T)**(2 power), a = 2 pi / T, T = M dt. w and
    its first 2 power - 1 derivatives vanish at both ends, so (8) holds and
    the trapezoid rule integrates band-limited integrands almost exactly
    (Euler-Maclaurin): the choice for few samples per period.

    Returns (W, Wu) as `cosine_weights`; Wu by 4-point Gauss-Legendre per
    interval.
    """
    cycles = power + n_w // 2  # of the fastest weighting function in the window
    if M < 2 * cycles + 2:
        raise ValueError(
            f"M must be >= {2 * cycles + 2} for {n_w} smooth weighting functions "
            f"(the last has {cycles} cycles per window); got M={M}")
    T = M * dt
    a = 2 * math.pi / T
    b = math.pi / T

    def parts(tau):
        th = b * (tau + T)
        s, c = np.sin(th), np.cos(th)
        n = 2 * power
        h = s**n
        h1 = n * s ** (n - 1) * c * b
        h2 = n * b * b * ((n - 1) * s ** (n - 2) * c * c - s**n)
        return h, h1, h2

    def carrier(i, tau):
        k, kind = (i + 1) // 2, "cos" if i % 2 == 1 else "sin"
        if i == 0:
            return np.ones_like(tau), np.zeros_like(tau), np.zeros_like(tau)
        w = k * a
        if kind == "cos":
            return np.cos(w * tau), -w * np.sin(w * tau), -w * w * np.cos(w * tau)
        return np.sin(w * tau), w * np.cos(w * tau), -w * w * np.sin(w * tau)

    tau = (np.arange(M + 1) - M) * dt
    h, h1, h2 = parts(tau)
    W = np.empty((n_w, 3, M + 1))
    for i in range(n_w):
        c0, c1, c2 = carrier(i, tau)
        W[i] = (h * c0, h1 * c0 + h * c1, h2 * c0 + 2 * h1 * c1 + h * c2)
    g, gw = np.polynomial.legendre.leggauss(4)
    nodes = tau[:-1, None] + 0.5 * dt * (g[None, :] + 1)
    hn = parts(nodes)[0]
    Wu = np.empty((n_w, M))
    for i in range(n_w):
        Wu[i] = (hn * carrier(i, nodes)[0]) @ gw * 0.5 * dt
    return W, Wu


def hann_weights(M: int, dt: float, n_w: int = 5):
    """`smooth_weights` with power 1: plain Hann window times harmonics.

    w and w' vanish at both ends, the least (8) asks for; the wider
    envelope keeps more of the window's data than Hann**4 (measured on the
    noisy Duffing loop with ``solver='gls'``: steady-state a3 errors about a
    third of Hann**4's). Returns (W, Wu) as `cosine_weights`.
    """
    return smooth_weights(M, dt, n_w, power=1)


WEIGHTS = {"cosine": cosine_weights, "smooth": smooth_weights, "hann": hann_weights}


@dataclass(frozen=True)
class ModulatingPlan:
    """Precomputed weights of one estimator configuration (see `modulating_plan`)."""

    model: Model
    M: int
    N_rts: int
    K: np.ndarray  # (n_w, n_terms, M + 1): (-1)**k q_j w^(k)(tau_j) per term
    Ku: np.ndarray  # (n_w, M) per held interval, or (n_w, M + 1) per sample
    powers: np.ndarray  # (n_terms, deg + 1) polynomial coefficients of g
    S: np.ndarray  # (n_terms, n_unknowns): known factor of each unknown
    known: np.ndarray  # (n_terms,): coefficient of known terms, 0 otherwise
    weights: np.ndarray  # (N_rts * n_w,) row weights, oldest window first
    dpowers: np.ndarray  # (n_terms, max(deg, 1)) coefficients of g'
    solver: str = "ls"  # 'ls' (fading weights) or 'gls' (row covariance)

    @property
    def window(self) -> int:
        """Samples of y and u the estimator needs: M + N_rts."""
        return self.M + self.N_rts

    @functools.cached_property
    def kernel(self):
        """The `WindowFitPlan` of the compiled window fit
        (`rtcontrol.estimators._window_fit`)."""
        return window_fit_plan(self)


def modulating_plan(model: Model, dt: float, *, M: int = 200, N_rts: int = 2,
                    r: float = 0.8, n_w: int = 2,
                    quadrature: str = "simpson", input: str = "zoh",
                    weights: str = "cosine", solver: str = "ls") -> ModulatingPlan:
    """Precompute the modulating-function weights for `model` (kernel setup).

    Parameters
    ----------
    model : Model
        Equation of motion, linear in its unknowns.
    dt : float
        Sample time.
    M : int
        Sample intervals per window; the window spans M dt (>= 4).
    N_rts : int
        Number of windows (ending at t_k, t_{k-1}, ...) whose rows are used.
    r : float
        Fading factor between windows, in (0, 1).
    n_w : int
        Number of cosine weighting functions.
    quadrature : {'simpson', 'trapezoid'}
        Rule for the x-integrals.
    weights : {'cosine', 'smooth', 'hann'}
        Weighting-function family: Table 2's cosines (`cosine_weights`),
        Hann**4-windowed harmonics (`smooth_weights`, for few samples per
        period, with ``quadrature='trapezoid'``) or Hann-windowed harmonics
        (`hann_weights`, with ``solver='gls'`` on noisy data).
    input : {'zoh', 'interpolate'}
        How u behaves between samples: 'zoh', a held staircase (simulated
        loops, the built-in ``estimate`` commands): int w u is exact per
        interval; 'interpolate', a band-limited measured signal: int w u by
        the same quadrature as the x-integrals (a staircase model would add
        an O(dt) error that is not the model's).
    solver : {'ls', 'gls'}
        'ls': the paper's least squares with fading weights r**i
        (Section 4.2); 'gls': generalised least squares with the rows'
        first-order noise covariance (`modulating_covariance`), for which
        the row weights, hence `r`, have no effect (a diagonal scaling of
        the rows cancels in GLS).
    """
    dt = check_positive("dt", dt)
    M = check_integer("M", M, 4)
    N_rts = check_integer("N_rts", N_rts, 1)
    n_w = check_integer("n_w", n_w, 1)
    r = check_open_interval("r", r, 0, 1)
    check_choice("quadrature", quadrature, QUADRATURES)
    check_choice("input", input, INPUTS)
    check_choice("weights", weights, tuple(WEIGHTS))
    check_choice("solver", solver, SOLVERS)
    W, Wu = WEIGHTS[weights](M, dt, n_w)
    q = quadrature_weights(M + 1, dt, quadrature)
    if input == "interpolate":
        Wu = W[:, 0, :] * q  # applied to all M + 1 samples of u
    g_index, g_factor = model.gain_split()
    if g_index < 0:  # a known input gain scales int w u; an unknown one is a column
        Wu = Wu * g_factor
    split = model.split()
    orders = np.array([t.order for t in model.terms])
    K = (W[:, orders, :] * q) * ((-1.0) ** orders)[None, :, None]
    deg = max(len(t.g) for t in model.terms)
    powers = np.zeros((len(model.terms), deg))
    for i, t in enumerate(model.terms):
        powers[i, :len(t.g)] = t.g
    S = np.zeros((len(model.terms), len(model.unknowns)))
    known = np.zeros(len(model.terms))
    for i, (idx, factor) in enumerate(split):
        if idx >= 0:
            S[i, idx] = factor
        else:
            known[i] = factor
    weights = np.repeat(r ** np.arange(N_rts - 1, -1, -1, dtype=float), n_w)
    dpowers = (powers[:, 1:] * np.arange(1, deg) if deg > 1
               else np.zeros((len(model.terms), 1)))
    return ModulatingPlan(model, M, N_rts, K, Wu, powers, S, known, weights, dpowers,
                          solver)


def _check_rows(plan: ModulatingPlan) -> ModulatingPlan:
    """A sliding estimate needs at least as many rows as unknowns, and u's
    coefficient 1 (the compiled window kernels put int w u on the
    right-hand side)."""
    n_rows, names = plan.weights.size, plan.model.unknowns
    g_index, g_factor = plan.model.gain_split()
    if g_index >= 0:
        raise ValueError(
            f"the sliding estimator needs u's coefficient known; the unknown input "
            f"gain {names[g_index]} is estimated from a whole recording "
            "(batch_estimate, refine; estimate --batch)")
    if g_factor != 1.0:  # the sliding kernel integrates u itself, with gain 1
        raise ValueError(f"the sliding estimator needs u's coefficient 1; got "
                         f"{g_factor:g}: divide the terms' coefficients by it")
    if n_rows < len(names):
        n_w = plan.K.shape[0]
        raise ValueError(
            f"N_rts * n_w rows must be >= the {len(names)} unknowns "
            f"({', '.join(names)}); got N_rts={plan.N_rts}, n_w={n_w}")
    return plan


def modulating_rows(y, u, plan: ModulatingPlan):
    """Rows (A, b) of one window: y, u of M + 1 samples, oldest first.

    With an unknown input gain b (`Model.gain`), int w u is b's column,
    -f int w u (f the gain's known factor), and the right-hand side holds
    the known terms only.
    """
    y, u = np.asarray(y, dtype=float), np.asarray(u, dtype=float)
    one = plan.kernel._replace(N_rts=1)  # the kernel's rows of one window
    A, b = rows_numpy(y, u, one, polyval_rows_numpy(plan.powers, y))
    g_index, g_factor = plan.model.gain_split()
    if g_index >= 0:
        bu = plan.Ku @ u[:plan.Ku.shape[1]]
        A[:, g_index] -= g_factor * bu  # b may also be a term's coefficient
        b = b - bu
    return A, b


def row_noise_gain(y, plan: ModulatingPlan, theta) -> np.ndarray:
    """First-order sensitivity G of one window's rows to the noise on y.

    The residual of a row of (7), b - A theta = int w u - sum_t coef_t
    int (-1)**k_t w^(k_t) g_t(y), changes by G @ n when y -> y + n, with
    ``G[l, j] = -sum_t coef_t K[l, t, j] g_t'(y_j)`` (K: the quadrature-
    weighted derivatives of w_l, eq. (9); coef_t from `theta` for the
    unknown terms).

    Parameters
    ----------
    y : ndarray, shape (M + 1,)
        Window of sensed positions, oldest first.
    plan : ModulatingPlan
    theta : ndarray
        Values of the unknowns at which g' is weighted.

    Returns
    -------
    G : ndarray, shape (n_w, M + 1)
    """
    return noise_gain_numpy(np.asarray(y, dtype=float), plan.kernel._replace(N_rts=1),
                            np.asarray(theta, dtype=float))


def modulating_covariance(y, plan: ModulatingPlan, theta) -> np.ndarray:
    """Row covariance G G^T (per unit noise variance) of the stacked windows.

    Parameters
    ----------
    y : ndarray, shape (plan.window,)
        Sensed positions, oldest first; window i uses y[i:i + M + 1].
    plan : ModulatingPlan
    theta : ndarray
        Values of the unknowns (see `row_noise_gain`).

    Returns
    -------
    C : ndarray, shape (N_rts * n_w, N_rts * n_w)
        Covariance of the rows of `modulating_solve`, in its order (oldest
        window first), for white noise of unit variance on y. Overlapping
        windows share samples, so their rows are correlated.
    """
    G = noise_gain_numpy(np.asarray(y, dtype=float), plan.kernel,
                         np.asarray(theta, dtype=float))
    return G @ G.T


def gls_lstsq(A, b, C):
    """Generalised least squares: min (A theta - b)^T C^-1 (A theta - b).

    The rows are whitened by the Cholesky factor C = L L^T and the result
    solved by `weighted_lstsq` with unit weights (column scaling, thin SVD),
    so ``C = I`` gives exactly the plain least-squares solution.

    Parameters
    ----------
    A : ndarray, shape (n_rows, n_par)
    b : ndarray, shape (n_rows,)
    C : ndarray, shape (n_rows, n_rows)
        Symmetric positive definite row covariance (any positive scale).

    Returns
    -------
    theta : ndarray, shape (n_par,)
        Solution; NaN if C is not positive definite or the whitened system
        is rank deficient.
    cond : float
        Condition number of the whitened, column-scaled matrix (inf if not
        determined).
    """
    try:
        Lc = scipy.linalg.cholesky(C, lower=True)
    except (np.linalg.LinAlgError, ValueError):
        return np.full(A.shape[1], np.nan), math.inf
    Aw = scipy.linalg.solve_triangular(Lc, A, lower=True)
    bw = scipy.linalg.solve_triangular(Lc, b, lower=True)
    return weighted_lstsq(Aw, bw, np.ones(b.shape[0]))


def modulating_solve(y, u, plan: ModulatingPlan):
    """Solve for the unknowns from the newest `plan.window` samples.

    Parameters
    ----------
    y, u : ndarray, shape (plan.window,)
        Sensed positions and held inputs, oldest first.
    plan : ModulatingPlan

    Returns
    -------
    theta : ndarray
        Estimates of ``plan.model.unknowns``; NaN if not determined.
    cond : float
        Condition number of the weighted (``'ls'``) or whitened (``'gls'``),
        column-scaled system.

    Notes
    -----
    ``plan.solver == 'gls'``: the least-squares estimate is the pilot at
    which the row covariance (`modulating_covariance`) is evaluated, then
    `gls_lstsq` gives the estimate (one step, no iteration).
    """
    theta, cond, _ = modulating_fit(y, u, plan)
    return theta, cond


def _pinv(svd):
    """Moore-Penrose inverse of A from ``svd = scaled_svd(A)`` (full rank)."""
    scale, U, sv, Vt = svd
    return (Vt.T / sv) @ U.T / scale[:, None]


def ls_covariance(A, weights, C):
    """Covariance of the row-weighted least-squares solution (sandwich).

    theta = pinv(diag(w) A) diag(w) b, so rows with covariance C give
    ``Cov = P C P^T`` with ``P = pinv(diag(w) A) diag(w)``: that is
    (A^T W A)^-1 A^T W C W A (A^T W A)^-1 with W = diag(w**2), computed
    from the column-scaled SVD (`scaled_svd`), not the normal equations.

    Parameters
    ----------
    A : ndarray, shape (n_rows, n_par)
    weights : ndarray, shape (n_rows,)
    C : ndarray, shape (n_rows, n_rows)
        Row covariance (any scale: the result has the same).

    Returns
    -------
    cov : ndarray, shape (n_par, n_par)
        NaN if the weighted matrix has a zero column or the SVD fails.
    """
    svd = scaled_svd(A * weights[:, None])
    if svd[1] is None:
        return np.full((A.shape[1], A.shape[1]), np.nan)
    P = _pinv(svd) * weights
    return P @ C @ P.T


def gls_covariance(A, C):
    """Covariance (A^T C^-1 A)^-1 of the GLS solution (`gls_lstsq`).

    From the whitened rows L^-1 A (C = L L^T): pinv(L^-1 A) pinv(L^-1 A)^T.
    NaN if C is not positive definite or the SVD fails.
    """
    nan = np.full((A.shape[1], A.shape[1]), np.nan)
    try:
        Lc = scipy.linalg.cholesky(C, lower=True)
    except (np.linalg.LinAlgError, ValueError):
        return nan
    svd = scaled_svd(scipy.linalg.solve_triangular(Lc, A, lower=True))
    if svd[1] is None:
        return nan
    P = _pinv(svd)
    return P @ P.T


def modulating_fit(y, u, plan: ModulatingPlan):
    """`modulating_solve` (same arguments) and the covariance of its estimate.

    Returns
    -------
    theta, cond
        As `modulating_solve` (the same values, bit for bit).
    cov : ndarray, shape (n_unknowns, n_unknowns)
        Covariance of `theta` (units of theta squared); NaN where `theta`
        is NaN or it cannot be computed.

    Notes
    -----
    With y = x + n, n white of variance sigma**2, the rows of (7)-(9) obey
    b - A theta = G n to first order in n (`row_noise_gain`), so the rows
    have covariance sigma**2 C, C = G G^T (`modulating_covariance`, at the
    estimate: the unknown terms' g' depend on theta), and

    - ``solver='ls'`` (row weights w): Cov = sigma**2 (A^T W A)^-1 A^T W C
      W A (A^T W A)^-1, W = diag(w**2) (`ls_covariance`), C at theta_hat;
    - ``solver='gls'``: Cov = sigma**2 (A^T C^-1 A)^-1 (`gls_covariance`),
      with the C of the estimate (at the least-squares pilot).

    First order in n: the errors in A (y enters A) are part of G; the
    O(sigma**2) bias of the x**2, x**3 integrals is not a spread and is
    left out. sigma**2 is estimated from the window, `noise_variance`
    (tests/test_se_modulating.py measures its bias and spread).

    The fit is the compiled kernel `rtcontrol.estimators._window_fit.window_fit`
    (the blocks and the compiled driver run the same); `modulating_rows`,
    `modulating_covariance`, `ls_covariance`, `gls_lstsq` and
    `gls_covariance` are its steps in NumPy.
    """
    return window_fit(np.ascontiguousarray(y, dtype=float),
                      np.ascontiguousarray(u, dtype=float), plan.kernel)[:3]


def _estimate(y, u, plan):
    """Kernel shared by block and offline path: (theta, cond, valid, se)."""
    theta, cond, cov = modulating_fit(y, u, plan)
    valid = bool(np.all(np.isfinite(theta)))
    if not valid:
        theta = np.zeros_like(theta)
        se = np.full(theta.shape, SE_UNBOUNDED)
    else:
        se = np.array([bounded_se(math.sqrt(v)) if v >= 0 else SE_UNBOUNDED
                       for v in np.diag(cov)])
    return theta, (cond if math.isfinite(cond) else 0.0), float(valid), se


def _outputs(y, u, plan):
    """Block / offline output vector (theta..., cond, valid, theta_se...)."""
    theta, cond, valid, se = _estimate(y, u, plan)
    return np.concatenate([theta, [cond, valid], se])


def _output_names(model: Model) -> list:
    """``[f'{p}_hat'...] + ['cond', 'valid'] + [f'{p}_se'...]``."""
    return ([f"{p}_hat" for p in model.unknowns] + ["cond", "valid"]
            + [f"{p}_se" for p in model.unknowns])


def _guard_se(out, n_p: int):
    """Outputs with theta_se = SE_UNBOUNDED where not valid (a zero state)."""
    if out[n_p + 1] == 0:
        out = np.array(out, dtype=float)
        out[n_p + 2:] = SE_UNBOUNDED
    return out


def modulating_estimator(
    dt: float,
    model: Model,
    *,
    M: int = 200,
    N_rts: int = 2,
    r: float = 0.8,
    n_w: int = 2,
    quadrature: str = "simpson",
    weights: str = "cosine",
    solver: str = "ls",
    se: bool = True,
    name: str = "estimator",
    **kwargs,
) -> ct.NonlinearIOSystem:
    """Create the modulating-function estimator of Section 4.2 as a block.

    Parameters
    ----------
    dt : float
        Sample time; must be positive.
    model : Model
        Equation of motion (e.g. `rtcontrol.models.duffing_model()`).
    M, N_rts, r, n_w, quadrature, weights, solver
        See `modulating_plan` (Table 2: M = 200, N_rts = 2, r = 0.8, w1, w2,
        least squares).
    se : bool, optional
        Compute the standard errors online (default). False, for the sliding
        kernel (cosine weights, least squares): they read `SE_UNBOUNDED` and
        each sample costs less (the estimates are the same); the window fit
        always computes them.
    name : str, optional
        System name.
    **kwargs
        Passed to `control.nlsys`.

    Returns
    -------
    est : `control.NonlinearIOSystem`
        Discrete-time system, inputs ``['y', 'u']``, outputs
        ``[f'{p}_hat' for p in model.unknowns] + ['cond', 'valid']
        + [f'{p}_se' for p in model.unknowns]``. The output at sample k uses
        the data up to k-1; `valid` is 0 (estimates and `cond` read 0, the
        standard errors `SE_UNBOUNDED`) until M + N_rts samples were seen.
        ``<p>_se`` is the standard error of ``<p>_hat`` (same units) from the
        first-order noise model of `modulating_fit`, with the noise level
        estimated from the window (`noise_variance`).
    """
    plan = _check_rows(modulating_plan(model, dt, M=M, N_rts=N_rts, r=r, n_w=n_w,
                                       quadrature=quadrature, weights=weights,
                                       solver=solver))
    outputs, n_p = _output_names(model), len(model.unknowns)
    if weights != "cosine" or solver != "ls":  # the sliding sums: cosine, ls
        wp = plan.kernel
        n_x, step, labels = (window_fit_state_size(wp), window_fit_step,
                             _window_state_labels(plan.window, outputs, n_p))
    else:
        wp = _sliding(plan, model, dt, quadrature, se)
        n_x, step = sliding_state_size(wp), sliding_step
        labels = _sliding_state_labels(plan.window, n_x, outputs, n_p)
    n_out = len(outputs)

    def updfcn(t, x, u, params):
        xn = np.array(x, dtype=float)
        step(xn, float(u[0]), float(u[1]), wp)
        return xn

    def outfcn(t, x, u, params):  # a zero initial state reads SE_UNBOUNDED
        return _guard_se(x[n_x - n_out:], n_p)

    kwargs.setdefault("inputs", ["y", "u"])
    kwargs.setdefault("outputs", outputs)
    return ct.nlsys(updfcn, outfcn, dt=dt, name=name, states=labels, **kwargs)


def _window_state_labels(L: int, outputs, n_p: int) -> list:
    """The window fit's state (`window_fit_step`): windows of y and u (L
    each, oldest first), count, cov (n_p x n_p, row major), outputs."""
    return ([f"y_win[{j}]" for j in range(L)] + [f"u_win[{j}]" for j in range(L)]
            + ["count"] + [f"cov[{j}]" for j in range(n_p * n_p)] + list(outputs))


def _sliding_state_labels(L: int, n_x: int, outputs, n_p: int) -> list:
    """Rings of y and u (L each), head, count, since_anchor, sums (and the
    rows register), sigma2, cov (n_p x n_p, row major), outputs."""
    n_sums = n_x - 2 * L - 3 - 1 - n_p * n_p - len(outputs)
    return ([f"y_ring[{j}]" for j in range(L)] + [f"u_ring[{j}]" for j in range(L)]
            + ["head", "count", "since_anchor"]
            + [f"sums[{j}]" for j in range(n_sums)]
            + ["sigma2"] + [f"cov[{j}]" for j in range(n_p * n_p)]
            + list(outputs))


def _sliding_initial_state(n_x: int, n_p: int) -> np.ndarray:
    """Zeros, with cov's diagonal and theta_se at SE_UNBOUNDED (not valid)."""
    x = np.zeros(n_x)
    ic = n_x - (2 * n_p + 2) - n_p * n_p
    x[ic + np.arange(n_p) * (n_p + 1)] = SE_UNBOUNDED
    x[n_x - n_p:] = SE_UNBOUNDED
    return x


def _sliding(plan, model, dt, quadrature, se: bool = True):
    """`SlidingPlan` of a cosine-weight plan (its quadrature and term orders;
    `se`: with the standard errors)."""
    q = quadrature_weights(plan.M + 1, dt, quadrature)
    return sliding_plan(plan, dt, q, [t.order for t in model.terms], se)


@dataclass(frozen=True)
class ModulatingSettings:
    """Settings of `modulating_estimator` (Section 4.2) for the Duffing model
    with known D, eps; the sliding kernel (`args`) needs cosine weights and
    plain least squares; with `offset` the window fit with a slow sensor
    offset (`rtcontrol.estimators._offset_fit`) runs instead, for every
    family."""

    dt: float
    D: float
    eps: float
    M: int
    N_rts: int
    r: float
    n_w: int
    quadrature: str
    weights: str
    solver: str
    offset: bool = False
    se: bool = True
    corrected: bool = False

    @classmethod
    def from_scenario(cls, s) -> "ModulatingSettings":
        return cls(s.dt, s.D, s.eps, **s.estimator_settings, offset=bool(s.offset),
                   se=s.online_se)

    @property
    def model(self) -> Model:
        """Eq. (6), the model whose a2, a3 the block reports."""
        return duffing_model(self.D, self.eps)

    def output_args(self) -> tuple:
        """Arguments of `duffing_estimates` after the state."""
        return (bool(self.offset),)

    def _options(self) -> dict:
        return {"M": self.M, "N_rts": self.N_rts, "r": self.r, "n_w": self.n_w,
                "quadrature": self.quadrature, "weights": self.weights,
                "solver": self.solver}

    @functools.cached_property
    def sliding(self):
        """The `SlidingPlan` of the sliding kernel (cosine weights, plain least
        squares)."""
        model = self.model
        plan = _check_rows(modulating_plan(model, self.dt, **self._options()))
        return _sliding(plan, model, self.dt, self.quadrature, self.se)

    @functools.cached_property
    def window(self):
        """The `WindowFitPlan` of the window fit (every other family and solver)."""
        return _check_rows(modulating_plan(self.model, self.dt, **self._options())).kernel

    @functools.cached_property
    def offset_plan(self) -> OffsetFitPlan:
        """The `OffsetFitPlan` of the window fit with a slow sensor offset: eq.
        (6) with the offset known, and with a constant of each window's own."""
        free = _check_rows(modulating_plan(duffing_model(self.D, self.eps, offset=True),
                                           self.dt, **self._options())).kernel
        every = max(1, int(OFFSET_EVERY * self.M))
        rate = every / (_offset_fit.OFFSET_MEMORY * (self.M + self.N_rts))
        short, n_short = self.window, 0  # no short window where M is too small
        M_short = int(_offset_fit.SHORT * self.M)
        try:
            short = _check_rows(modulating_plan(self.model, self.dt, **{
                **self._options(), "M": M_short})).kernel
            n_short = M_short + self.N_rts
        except ValueError:
            pass
        return OffsetFitPlan(self.window, with_ramp(free, self.dt), short, n_short, every,
                             rate, rate / _offset_fit.DRIFT_MEMORY, float(self.dt),
                             bool(self.corrected))

    @property
    def plan(self):
        """The kernel plan the block runs: `offset_plan`, `sliding`, or `window`."""
        if self.offset:
            return self.offset_plan
        return self.sliding if self.sliding_kernel else self.window

    def args(self) -> tuple:
        """Arguments of the update kernel after (x, y, u): its plan
        (`offset_fit_step`, `sliding_step` or `window_fit_step`, in place)."""
        return (self.plan,)

    @property
    def sliding_kernel(self) -> bool:
        """Whether the block runs the sliding kernel (cosine weights, plain
        least squares, no offset), else a solve of the window per sample."""
        return (self.weights, self.solver) == ("cosine", "ls") and not self.offset

    @property
    def state_size(self) -> int:
        return len(self.state_labels())

    @property
    def n_outputs(self) -> int:
        """Outputs (theta..., cond, valid, theta_se...) of the model's
        unknowns, with `offset` also offset_hat, offset_se: the last entries
        of the state (`sliding_step`, `window_fit_step`, `offset_fit_step`)."""
        return len(self.output_labels())

    def input_labels(self) -> list:
        """The sensed y and the force u."""
        return ["y", "u"]

    def output_labels(self) -> list:
        """a2_hat, a3_hat, cond, valid, a2_se, a3_se (with `offset` also
        offset_hat, offset_se)."""
        if self.offset:
            return list(OFFSET_OUTPUTS)
        return _output_names(self.model)

    def initial_state(self, scenario=None) -> np.ndarray:
        """Zeros, with the covariance's diagonal and the SEs at SE_UNBOUNDED
        (not valid yet)."""
        if self.offset:
            return offset_fit_initial_state(self.offset_plan)
        return _sliding_initial_state(self.state_size, len(self.model.unknowns))

    def state_labels(self) -> list:
        """The sliding kernel's layout (`sliding_step`), the window fit's
        (`window_fit_step`: the windows of y and u, the count, cov, the
        outputs) or the offset fit's (`offset_fit_step`)."""
        if self.offset:
            return offset_fit_state_labels(self.offset_plan)
        outputs, n_p = _output_names(self.model), len(self.model.unknowns)
        if not self.sliding_kernel:
            return _window_state_labels(self.M + self.N_rts, outputs, n_p)
        sp = self.sliding
        return _sliding_state_labels(sp.M + sp.N_rts, sliding_state_size(sp),
                                     _output_names(self.model), sp.n_unk)

    def block(self, name: str = "estimator"):
        """The python-control block; outputs `output_labels`."""
        if not self.offset:
            return modulating_estimator(self.dt, self.model, name=name, se=self.se,
                                        **self._options())
        plan, n_out = self.offset_plan, len(OFFSET_OUTPUTS)

        def updfcn(t, x, u, params):
            xn = np.array(x, dtype=float)
            offset_fit_step(xn, float(u[0]), float(u[1]), plan)
            return xn

        return ct.nlsys(updfcn, lambda t, x, u, p: np.asarray(x[-n_out:], float),
                        inputs=self.input_labels(), outputs=self.output_labels(),
                        states=self.state_labels(), dt=self.dt, name=name)


@jit
def duffing_estimates(x, offset: bool):
    """(a2_hat, a3_hat, cond, valid, a2_se, a3_se), with `offset` also
    (offset_hat, offset_se), from the Duffing estimator's state: its last
    entries (`sliding_step`, `window_fit_step`: theta, cond, valid,
    theta_se; `offset_fit_step`: its eight outputs). The SEs read
    SE_UNBOUNDED while not valid (a zero state)."""
    n = x.shape[0]
    if offset:
        return x[n - 8:].copy()
    out = np.zeros(6)
    out[4], out[5] = SE_UNBOUNDED, SE_UNBOUNDED
    io = n - 6
    for i in range(4):
        out[i] = x[io + i]
    if out[3] != 0:  # the zero initial state has no SE yet
        out[4], out[5] = x[io + 4], x[io + 5]
    return out


def estimate_modulating(model: Model, t, u, y, *, M: int = 200, N_rts: int = 2,
                        r: float = 0.8, n_w: int = 2, quadrature: str = "simpson",
                        input: str = "zoh", weights: str = "cosine",
                        solver: str = "ls") -> dict:
    """Estimate the unknowns of `model` offline, sample by sample.

    Parameters
    ----------
    model : Model
    t, u, y : array_like, shape (n,)
        Uniform time grid, input held over [t_k, t_{k+1}), sensed position.
    M, N_rts, r, n_w, quadrature, input, weights, solver
        See `modulating_plan` (``input='interpolate'`` for measured inputs;
        ``weights='smooth', quadrature='trapezoid'`` for few samples per
        period).

    Returns
    -------
    dict of ndarray
        ``t``, ``f'{p}_hat'`` per unknown, ``cond``, ``valid`` (1 where
        the block would flag the estimate valid) and ``f'{p}_se'`` per
        unknown (standard error of ``{p}_hat``, `modulating_fit`; inf where
        the block writes SE_UNBOUNDED); row k uses samples up to k (NaN
        before the first full set of windows and wherever ``{p}_hat`` is).
    """
    t, u, y, dt = check_record(t, u, y)
    # the window must fit the record before the plan's tables (M + 1 per
    # weight and term) are allocated
    check_samples(t.size, check_integer("M", M, 1) + check_integer("N_rts", N_rts, 1),
                  "M + N_rts")
    plan = _check_rows(modulating_plan(model, dt, M=M, N_rts=N_rts, r=r, n_w=n_w,
                                       quadrature=quadrature, input=input,
                                       weights=weights, solver=solver))
    L = plan.window
    n_p = len(model.unknowns)
    if weights == "cosine" and input == "zoh" and solver == "ls":  # as the block
        sp = _sliding(plan, model, dt, quadrature)
        out = sliding_sweep(y, u, sliding_state_size(sp), *sp.args())
    else:
        out = sliding_estimates(y, u, L, lambda yw, uw: _outputs(yw, uw, plan),
                                2 * n_p + 2)
    se = out[:, n_p + 2:]
    se[se >= SE_UNBOUNDED] = np.inf
    no_estimate = ~(out[:, n_p + 1] > 0)  # not valid, or NaN: no row yet
    out[no_estimate, :n_p + 1] = np.nan
    se[no_estimate] = np.nan
    res = {"t": t}
    res.update({f"{p}_hat": out[:, i] for i, p in enumerate(model.unknowns)})
    res["cond"] = out[:, n_p]
    res["valid"] = (out[:, n_p + 1] > 0).astype(float)  # NaN rows: no estimate
    res.update({f"{p}_se": se[:, i] for i, p in enumerate(model.unknowns)})
    return res
