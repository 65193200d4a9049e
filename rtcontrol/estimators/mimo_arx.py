"""The paper's way for several degrees of freedom: a MIMO difference equation
from the ZOH transfer matrix, solved by least squares (Section 5.2.1, issue 20).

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

Status (session 8): the offline path on exact and noisy records
(tests/test_mimo.py); the output-error alternative and the loop are issue
20's next steps.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from .._validation import check_finite_array, check_integer, check_positive
from ..mimo import TWOMASS_PARAMETERS, twomass_parameters

__all__ = ["MimoArxSettings", "arx_to_mechanical", "arx_window", "estimate_twomass"]


@dataclass(frozen=True)
class MimoArxSettings:
    """Settings of `estimate_twomass` (``rtcontrol estimate twomass --set``):
    window `L` in samples, and an estimate every `every` samples."""

    L: int = 300
    every: int = 1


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
    Y = y[2:]
    scale = np.sqrt(np.mean(Phi * Phi, axis=0))
    scale[scale == 0] = 1.0
    sol, _, _, sv = np.linalg.lstsq(Phi / scale, Y, rcond=None)
    theta = sol / scale[:, None]
    q = u.shape[1]
    A1, A2 = -theta[:p].T, -theta[p:2 * p].T
    B1, B2 = theta[2 * p:2 * p + q].T, theta[2 * p + q:].T
    cond = sv[0] / sv[-1] if sv[-1] > 0 else np.inf
    return (A1, A2, B1, B2), float(cond)


def arx_to_mechanical(A1, A2, B1, B2, dt: float, omega_ref: float):
    """(M, D, K) of a mechanical chain from its ZOH ARX (module docstring).

    `omega_ref`: the frequencies of the final fit are 0.5, 0.8, 1.2 and 2
    times it (around the modes)."""
    p = A1.shape[0]
    I, Z = np.eye(p), np.zeros((p, p))
    Phi = np.block([[-A1, I], [-A2, Z]])
    Gam = np.vstack([B1, B2])
    Ac = scipy.linalg.logm(Phi).real / dt
    Bc = np.linalg.solve(Phi - np.eye(2 * p), Ac @ Gam)
    Cc = np.hstack([I, Z])
    rows, rhs = [], []
    for f in (0.5, 0.8, 1.2, 2.0):
        s = 1j * f * omega_ref
        G = Cc @ np.linalg.solve(s * np.eye(2 * p) - Ac, Bc)
        Gi = np.linalg.inv(G)
        # unknowns m1, m2, c1, c12, c2, d1, d2 of the two-mass chain
        eqs = [([s * s, 0, 1, 1, 0, s, 0], Gi[0, 0]), ([0, 0, 0, -1, 0, 0, 0], Gi[0, 1]),
               ([0, 0, 0, -1, 0, 0, 0], Gi[1, 0]), ([0, s * s, 0, 1, 1, 0, s], Gi[1, 1])]
        for coef, value in eqs:
            coef = np.asarray(coef, complex)
            rows += [coef.real, coef.imag]
            rhs += [value.real, value.imag]
    A, b = np.array(rows), np.array(rhs)
    scale = np.sqrt(np.mean(A * A, axis=0))
    x = np.linalg.lstsq(A / scale, b, rcond=None)[0] / scale
    m1, m2, c1, c12, c2, d1, d2 = x
    M = np.diag([m1, m2])
    D = np.diag([d1, d2])
    K = np.array([[c1 + c12, -c12], [-c12, c2 + c12]])
    return M, D, K


def estimate_twomass(t, u, y, *, L: int = 300, every: int = 1,
                     omega_ref: float | None = None) -> dict:
    """Sliding-window estimates of the two-mass system's seven parameters.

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
    L = check_integer("L", L, 20, t.size, "at most the record's samples")
    every = check_integer("every", every, 1)
    dt = float(np.median(np.diff(t))) if t.size > 1 else 0.0
    check_positive("dt", dt)
    n = t.size
    out = {f"{p}_hat": np.full(n, np.nan) for p in TWOMASS_PARAMETERS}
    out["cond"] = np.full(n, np.nan)
    last = None
    for k in range(L - 1, n):
        if (k - (L - 1)) % every == 0:
            (A1, A2, B1, B2), cond = arx_window(y[k - L + 1:k + 1], u[k - L + 1:k + 1])
            if omega_ref is None:
                Phi = np.block([[-A1, np.eye(2)], [-A2, np.zeros((2, 2))]])
                omega_ref = float(np.max(np.abs(np.log(np.linalg.eigvals(Phi + 0j))))
                                  / dt)
            M, D, K = arx_to_mechanical(A1, A2, B1, B2, dt, omega_ref)
            last = twomass_parameters(M, D, K), cond
        for p_name, v in last[0].items():
            out[f"{p_name}_hat"][k] = v
        out["cond"][k] = last[1]
    out["t"] = t
    return out
