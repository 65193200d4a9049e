"""A user's model simulated with its recorded input, and its sensitivities.

The model (`rtcontrol.models.Model`) written as an oscillator,

    c2 x'' + P0(x) + P1(x) x' = G u,

has coefficients linear in the unknowns theta: with theta~ = (theta, 1),
c2 = theta~ . Q2, P0 = theta~ . Q0, P1 = theta~ . Q1, G = theta~ . Qu
(`model_arrays`: one row per unknown, the last row the known terms; P1
holds g' of the first-order terms d/dt g(x) = g'(x) x'). The kernel
integrates the state and, when asked, the sensitivities of the state to the
unknowns and to the initial state, S = d(x, x')/d(theta, x0, v0), from

    S' = [[0, 1], [F_x, F_v]] S + [0, dF/dtheta]

with F = (G u - P0 - P1 x') / c2 and dF/dtheta_i = (Qu_i u - Q0_i(x)
- Q1_i(x) x' - Q2_i F) / c2: one simulation gives the output error's
residuals and its exact Jacobian (to the integrator's error), where finite
differences would need one simulation per unknown.

RK4 (`rtcontrol.sampling.rk4_pair`, the package's one RK4) with K
sub-steps per sample; the input at the stage times from a grid 2 K times
finer (band-limited interpolation) or held over each sample.
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import interpreted, jit, jit_inline
from ..sampling import rk4_pair

# rk4_pair inlined: numba 0.68 refuses to cache a kernel that passes an
# array state and a function to the separately compiled rk4_pair ("dynamic
# globals"); inlined, the same code caches.
_rk4 = jit_inline(interpreted(rk4_pair))

__all__ = ["fit_state", "model_arrays", "model_coefficients", "simulate_from",
           "simulate_kernel"]


def model_arrays(model):
    """(Q0, Q1, Q2, Qu) of `model`: rows per unknown, then the known row.

    Raises ValueError if a second-order term is not ddx or the model has no
    ddx term (it is then no oscillator).
    """
    p = len(model.unknowns)
    deg = max(len(t.g) for t in model.terms)
    Q0, Q1 = np.zeros((p + 1, deg)), np.zeros((p + 1, deg))
    Q2, Qu = np.zeros(p + 1), np.zeros(p + 1)
    for term, (i, factor) in zip(model.terms, model.split()):
        g = np.zeros(deg)
        g[:len(term.g)] = term.g
        if term.order == 2:
            if tuple(term.g) != (0.0, 1.0):
                raise ValueError(f"term {term} of order 2 must be ddx to simulate")
            Q2[i] += factor
        elif term.order == 1:
            Q1[i, :deg - 1] += factor * np.polynomial.polynomial.polyder(g)
        else:
            Q0[i] += factor * g
    i, factor = model.gain_split()
    Qu[i] += factor
    if not np.any(Q2):
        raise ValueError("the model has no ddx term: it cannot be simulated as "
                         "an oscillator")
    return Q0, Q1, Q2, Qu


def model_coefficients(arrays, theta):
    """The kernel's parameter tuple at `theta` (see `simulate_kernel`).

    Raises ValueError if the ddx coefficient c2 is 0 at `theta`.
    """
    Q0, Q1, Q2, Qu = arrays
    th = np.append(np.asarray(theta, float), 1.0)
    c2, P0, P1, G = th @ Q2, th @ Q0, th @ Q1, th @ Qu
    if not (c2 != 0 and math.isfinite(c2)):
        raise ValueError(f"the ddx coefficient of the model is {c2:g} at these "
                         "parameters: it cannot be simulated as an oscillator")
    dP0 = np.append(P0[1:] * np.arange(1, P0.size), 0.0)
    dP1 = np.append(P1[1:] * np.arange(1, P1.size), 0.0)
    return (float(c2), P0, P1, dP0, dP1, float(G), Q0, Q1, Q2, Qu)


@jit
def _horner(c, x):
    r = 0.0
    for k in range(c.shape[0] - 1, -1, -1):
        r = r * x + c[k]
    return r


@jit
def _model_rhs(z, _, u, p):
    """d/dt of z = (x, x', then per sensitivity dx, dx'): `rk4_pair`'s f."""
    c2, P0, P1, dP0, dP1, G, Q0, Q1, Q2, Qu = p
    x, v = z[0], z[1]
    p1 = _horner(P1, x)
    F = (G * u - _horner(P0, x) - p1 * v) / c2
    dz = np.empty_like(z)
    dz[0] = v
    dz[1] = F
    n_s = (z.shape[0] - 2) // 2
    if n_s > 0:
        Fx = -(_horner(dP0, x) + _horner(dP1, x) * v) / c2
        Fv = -p1 / c2
        n_theta = Q2.shape[0] - 1
        for j in range(n_s):
            sx, sv = z[2 + 2 * j], z[3 + 2 * j]
            dz[2 + 2 * j] = sv
            a = Fx * sx + Fv * sv
            if j < n_theta:
                a += (Qu[j] * u - _horner(Q0[j], x) - _horner(Q1[j], x) * v
                      - Q2[j] * F) / c2
            dz[3 + 2 * j] = a
    return dz, 0.0


@jit
def simulate_kernel(X, S, z0, uf, h, K, held, bound, p):
    """Integrate from `z0` over the samples of `X`; fill X and S in place.

    Parameters
    ----------
    X : ndarray, shape (n,)
        Position at the samples (out).
    S : ndarray, shape (n, n_s)
        Sensitivities of the position to the unknowns, then x0, v0 (out;
        n_s = 0 for none).
    z0 : ndarray, shape (2 + 2 n_s,)
        Initial x, x' and the initial sensitivities (dx, dx') of each.
    uf : ndarray
        Input: per sample if `held`, else on the grid 2 K times finer
        (one value more than the stages need).
    h : float
        Sub-step, the sample time / K.
    K : int
    held : bool
    bound : float
        Largest |x| of a trajectory that has not diverged.
    p : tuple
        `model_coefficients`.

    Returns
    -------
    filled : int
        Samples filled: n, or fewer where the trajectory left the bound
        or stopped being finite.
    z : ndarray
        The state (with the sensitivities) at the last sample, or where the
        trajectory left the bound.
    """
    n, n_s = X.shape[0], S.shape[1]
    z = z0.copy()
    X[0] = z[0]
    for j in range(n_s):
        S[0, j] = z[2 + 2 * j]
    for k in range(n - 1):
        for s in range(K):
            if held:  # the value of the whole interval, its end included
                u0 = um = u1 = uf[k]
            else:  # stage times t_k + s h, + h/2, + h on the 2K-times grid
                i = 2 * (k * K + s)
                u0, um, u1 = uf[i], uf[i + 1], uf[i + 2]
            z, _ = _rk4(_model_rhs, z, 0.0, u0, um, u1, h, p)
        if not (abs(z[0]) <= bound and math.isfinite(z[1])):
            return k + 1, z
        X[k + 1] = z[0]
        for j in range(n_s):
            S[k + 1, j] = z[2 + 2 * j]
    return n, z


def simulate_from(z, n: int, uf, h: float, K: int, held: bool, bound: float, coef,
                  sens: bool = True):
    """(X, S, final state) of `n` samples from the state `z` = (x0, v0), the
    sensitivities S to the unknowns, x0 and v0 (none without `sens`); None
    if the trajectory diverges (see `simulate_kernel`)."""
    n_s = coef[8].shape[0] + 1 if sens else 0  # unknowns (rows of Q2 less 1) + 2
    X, S = np.empty(n), np.empty((n, n_s))
    z0 = np.zeros(2 + 2 * n_s)
    z0[:2] = z
    if sens:
        z0[2 + 2 * (n_s - 2)] = 1.0  # d x / d x0
        z0[3 + 2 * (n_s - 1)] = 1.0  # d x' / d v0
    filled, zf = simulate_kernel(X, S, z0, uf, h, K, held, bound, coef)
    return None if filled < n else (X, S, zf[:2])


def fit_state(y, z, uf, h: float, K: int, held: bool, bound: float, coef,
              iterations: int = 20) -> np.ndarray:
    """The initial state (x0, v0) whose simulation fits `y` in least squares,
    from `z` (Levenberg-Marquardt with the exact sensitivities); `z` itself
    if its simulation diverges."""
    from ._lm import levenberg_marquardt

    def evaluate(z_):
        sim = simulate_from(z_, y.size, uf, h, K, held, bound, coef)
        if sim is None:
            return math.inf, None
        r, Jz = y - sim[0], sim[1][:, -2:]
        return float(r @ r), (Jz.T @ Jz, Jz.T @ r)

    def step(parts, lam):
        C, g = parts
        return np.linalg.solve(C + lam * np.diag(np.diag(C)) + 1e-300 * np.eye(2), g)

    z = np.asarray(z, float)
    if not math.isfinite(evaluate(z)[0]):
        return z
    return levenberg_marquardt(z, evaluate, step, max_iter=iterations)[0]
