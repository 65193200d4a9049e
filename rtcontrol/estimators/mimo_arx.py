"""The paper's way for several degrees of freedom: a MIMO difference equation
from the ZOH transfer matrix, solved by least squares (Section 5.2.1).

With positions of every mass sensed (C = [I, 0]) the sampled model of
M q'' + D q' + K q = u has observability index 2, so its transfer matrix is
a left matrix fraction of degree 2: the ARX model

    y_k = -A1 y_(k-1) - A2 y_(k-2) + B1 u_(k-1) + B2 u_(k-2)

(2 x 2 blocks for two masses), exact for the ZOH plant, linear in its 16
coefficients, solved over a window of L samples (`arx_window`). Back to
the physics (`arx_to_mechanical`), without approximation: the ARX's
observer form (Phi = [[-A1, I], [-A2, 0]], Gamma = [B1; B2], C = [I, 0]) is
a realisation of the sampled plant, so A_c = logm(Phi) / dt (principal
logarithm: |omega dt| < pi) and B_c = (Phi - I)^-1 A_c Gamma; its transfer
matrix G(s) = C (s I - A_c)^-1 B_c inverts to the polynomial matrix
M s**2 + D s + K, linear in the physical parameters, which least squares
over four frequencies around the modes returns. What A_Z, B_Z, C_Z carry of
the known structure (the question Section 5.2.1 leaves open) enters here:
C = [I, 0] fixes the realisation, the chain structure (diagonal M and D,
K of springs) the final fit.

The offline path on exact and noisy records (tests/test_mimo.py); the loop
uses the output error (`rtcontrol.estimators.mimo_oe`), which sensor noise
does not bias.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

from .._validation import (check_finite_array, check_integer, check_positive,
                           check_samples, check_uniform_grid)
from ..mimo import TWOMASS_PARAMETERS, twomass_parameters
from ._fading import scaled_solve, scaled_svd

__all__ = ["COND_MAX", "arx_to_mechanical", "arx_window",
           "check_twomass_record", "estimate_twomass", "sliding_fits"]

#: Largest condition number of a window's column-scaled regression that is
#: trusted: exact multisine records give ~3e2, forces that do not excite the
#: two masses independently (u1 = u2, a constant) 1e16 and more.
COND_MAX = 1e10


def arx_window(y, u):
    """Least-squares ARX coefficients (A1, A2, B1, B2) of one window.

    Parameters
    ----------
    y, u : ndarray, shape (L, p), (L, q)
        Positions and held forces (u[k] over [t_k, t_(k+1))), oldest first;
        rows 2 ... L - 1 are equations.

    Returns
    -------
    (A1, A2, B1, B2), cond
        The blocks, and the condition number of the column-scaled regression.
    """
    y, u = np.asarray(y, float), np.asarray(u, float)
    p = y.shape[1]
    Phi = np.hstack([y[1:-1], y[:-2], u[1:-1], u[:-2]])
    svd = scaled_svd(Phi)  # NaN on rank loss (a force that excites nothing)
    cols = [scaled_solve(svd, y[2:, j]) for j in range(p)]
    theta = np.column_stack([c[0] for c in cols])
    cond = max(c[1] for c in cols)
    q = u.shape[1]
    A1, A2 = -theta[:p].T, -theta[p:2 * p].T
    B1, B2 = theta[2 * p:2 * p + q].T, theta[2 * p + q:].T
    return (A1, A2, B1, B2), float(cond)


def arx_to_mechanical(A1, A2, B1, B2, dt: float, omega_ref: float):
    """(M, D, K) of a mechanical chain from its ZOH ARX (module docstring),
    or None where the ARX is no sampled oscillator: an eigenvalue of Phi on
    the negative real axis or at an angle of pi (sampled too slowly: the
    principal logarithm would alias), or a fit that fails.

    `omega_ref`: the frequencies of the final fit are 0.5, 0.8, 1.2 and 2
    times it (around the modes)."""
    p = A1.shape[0]
    I, Z = np.eye(p), np.zeros((p, p))
    Phi = np.block([[-A1, I], [-A2, Z]])
    if not np.all(np.isfinite(Phi)):
        return None
    ev = np.linalg.eigvals(Phi)
    if np.any(np.abs(np.angle(ev)) > np.pi * (1 - 1e-6)) or np.any(np.abs(ev) == 0):
        return None
    Gam = np.vstack([B1, B2])
    try:
        Ac = scipy.linalg.logm(Phi).real / dt
        Bc = np.linalg.solve(Phi - np.eye(2 * p), Ac @ Gam)
    except (np.linalg.LinAlgError, ValueError):
        return None
    Cc = np.hstack([I, Z])
    rows, rhs = [], []
    for f in (0.5, 0.8, 1.2, 2.0):
        s = 1j * f * omega_ref
        try:
            G = Cc @ np.linalg.solve(s * np.eye(2 * p) - Ac, Bc)
            Gi = np.linalg.inv(G)
        except np.linalg.LinAlgError:
            return None
        # unknowns m1, m2, c1, c12, c2, d1, d2 of the two-mass chain
        eqs = [([s * s, 0, 1, 1, 0, s, 0], Gi[0, 0]), ([0, 0, 0, -1, 0, 0, 0], Gi[0, 1]),
               ([0, 0, 0, -1, 0, 0, 0], Gi[1, 0]), ([0, s * s, 0, 1, 1, 0, s], Gi[1, 1])]
        for coef, value in eqs:
            coef = np.asarray(coef, complex)
            rows += [coef.real, coef.imag]
            rhs += [value.real, value.imag]
    x, _ = scaled_solve(scaled_svd(np.array(rows)), np.array(rhs))
    if not np.all(np.isfinite(x)):
        return None
    m1, m2, c1, c12, c2, d1, d2 = x
    M = np.diag([m1, m2])
    D = np.diag([d1, d2])
    K = np.array([[c1 + c12, -c12], [-c12, c2 + c12]])
    return M, D, K


def estimate_twomass(t, u, y, *, L: int = 300, every: int = 1,
                     omega_ref: float | None = None) -> dict:
    """Sliding-window estimates of the two-mass system's seven parameters.

    The record must be sampled faster than its modes (omega dt < pi): the
    sampled model of a slower record is that of the modes' aliases, and no
    record can tell them apart (`TwoMassScenario` checks its own dt).

    Parameters
    ----------
    t : array_like, shape (n,)
        Uniform sample times in s.
    u, y : array_like, shape (n, 2)
        Forces u1, u2 (held over each sample) and positions y1, y2.
    L : int
        Window length in samples (>= 20).
    every : int
        Estimate at every `every`-th sample (the others hold the last).
    omega_ref : float, optional
        Centre of the final fit's frequencies (default: the largest
        modulus of the first window's continuous eigenvalues).

    Returns
    -------
    dict
        ``t``, ``m1_hat, m2_hat, c1_hat, c12_hat, c2_hat, d1_hat, d2_hat``
        (NaN before the first window is full, at sample L - 1) and
        ``cond`` of each window's regression.
    """
    t, u, y, dt = check_twomass_record(t, u, y, L)
    every = check_integer("every", every, 1)
    if omega_ref is not None:
        check_positive("omega_ref", omega_ref)
    n = t.size
    out = {f"{p}_hat": np.full(n, np.nan) for p in TWOMASS_PARAMETERS}
    out["cond"] = np.full(n, np.nan)
    nan = {f"{p}_hat": np.nan for p in TWOMASS_PARAMETERS}

    def fit(yw, uw):
        (A1, A2, B1, B2), cond = arx_window(yw, uw)
        mech = None
        if cond <= COND_MAX:
            w_ref = omega_ref
            if w_ref is None:
                Phi = np.block([[-A1, np.eye(2)], [-A2, np.zeros((2, 2))]])
                w_ref = float(np.max(np.abs(np.log(np.linalg.eigvals(Phi + 0j)))) / dt)
            mech = arx_to_mechanical(A1, A2, B1, B2, dt, w_ref)
        est = nan if mech is None else {f"{k}_hat": v
                                        for k, v in twomass_parameters(*mech).items()}
        return {**est, "cond": cond}

    sliding_fits(out, y, u, L, every, fit)
    if np.all(np.isnan(out["m1_hat"])):
        raise ValueError(
            f"no window of L = {L} samples identifies the two masses (condition number "
            f"of every window's regression above {COND_MAX:g}, or no sampled "
            "oscillator): u1 and u2 must excite both masses independently, and dt "
            "must resolve the modes (omega dt < pi)")
    out["t"] = t
    return out


def sliding_fits(out: dict, y, u, L: int, every: int, fit) -> None:
    """The sliding window of both two-mass estimators: at samples L - 1,
    L - 1 + every, ... ``fit(y_window, u_window) -> {column: value}``; the
    samples between hold the last fit; columns of `out` (NaN-filled,
    length len(y)) are written in place."""
    last = None
    for k in range(L - 1, y.shape[0]):
        if (k - (L - 1)) % every == 0:
            last = fit(y[k - L + 1:k + 1], u[k - L + 1:k + 1])
        for name, v in last.items():
            out[name][k] = v


def check_twomass_record(t, u, y, L: int):
    """Check a two-mass record; return (t, u, y, dt) as float arrays.

    Raises ValueError naming what is wrong: u, y without two columns,
    unequal lengths, a non-finite value (column and row), a non-uniform
    time grid, fewer than L samples, L < 20."""
    t = check_finite_array("t", t)
    u, y = np.asarray(u, float), np.asarray(y, float)
    if u.ndim != 2 or y.ndim != 2 or u.shape[1] != 2 or y.shape[1] != 2:
        raise ValueError(f"u and y must have two columns (u1, u2 and y1, y2); got "
                         f"u of shape {u.shape}, y of shape {y.shape}")
    if not (t.size == u.shape[0] == y.shape[0]):
        raise ValueError(f"arrays must have equal lengths; got len(t)={t.size}, "
                         f"len(u)={u.shape[0]}, len(y)={y.shape[0]}")
    for name, a in (("u", u), ("y", y)):
        for j in range(2):
            check_finite_array(f"{name}{j + 1}", a[:, j])
    L = check_integer("L", L, 20)
    check_samples(t.size, L, "L")
    dt = check_uniform_grid("t", t)
    return t, u, y, dt
