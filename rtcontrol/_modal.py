"""Kernels of the two-mass model (paper Section 5.2.1): one place for its math.

The state-space model (10) of the two-mass chain (`twomass_state_space`), its
exact ZOH in the eigenbasis (`eigen_zoh`, `twomass_zoh`), its modes
(`modal_quantities`, `mode_shapes`), the observer gain with one pole pair per
mode in closed form (`place_pole_pairs`) and the model in use built from them
(`twomass_model`, `model_refresh`). The python-control blocks (`rtcontrol.blocks.modal`),
the offline fit (`rtcontrol.estimators.mimo_oe`) and the compiled driver
(`rtcontrol.loops.twomass_fast`) call these, so every engine computes the same
numbers (`rtcontrol._jit`: compiled when numba is installed).

numba has no real-input `eig` for complex eigenvalues, no `expm` and no
`place_poles`: the eigenvalues are taken of the complex128 copy, the ZOH is
the modal closed form (four distinct eigenvalues for oscillating modes), the
placement the block-companion form below (checked against
`scipy.signal.place_poles` and `scipy.linalg.expm` in tests/test_modal_kernels.py).
"""

from __future__ import annotations

import math

import numpy as np

from ._jit import jit

__all__ = ["MODEL_SIZE", "eigen_zoh", "modal_quantities", "mode_shapes",
           "model_refresh", "place_pole_pairs", "twomass_model", "twomass_state_space",
           "twomass_zoh"]


#: A root s of det(M s**2 + D s + K) is an oscillating mode where Im s >
#: OSCILLATES |s| (damping ratio below 1 - 5e-13): a real root found in
#: complex arithmetic keeps an imaginary part of rounding size.
OSCILLATES = 1e-6


@jit
def twomass_state_space(theta):
    """Continuous (A, B) of the two-mass chain, state (q1, q2, v1, v2), at
    `theta` = (m1, m2, c1, c12, c2, d1, d2) (unchecked)."""
    m1, m2, c1, c12, c2, d1, d2 = (theta[0], theta[1], theta[2], theta[3], theta[4],
                                   theta[5], theta[6])
    A = np.zeros((4, 4))
    A[0, 2] = A[1, 3] = 1.0
    A[2, 0], A[2, 1], A[2, 2] = -(c1 + c12) / m1, c12 / m1, -d1 / m1
    A[3, 0], A[3, 1], A[3, 3] = c12 / m2, -(c2 + c12) / m2, -d2 / m2
    B = np.zeros((4, 2))
    B[2, 0], B[3, 1] = 1.0 / m1, 1.0 / m2
    return A, B


@jit
def _poly(s, m1, m2, k11, k22, c12, d1, d2):
    """det(M s**2 + D s + K) of the chain and its derivative in s."""
    a = (m1 * s + d1) * s + k11
    b = (m2 * s + d2) * s + k22
    da, db = 2.0 * m1 * s + d1, 2.0 * m2 * s + d2
    return a * b - c12 * c12, da * b + a * db


@jit
def _upper_roots(theta):
    """The two roots of det(M s**2 + D s + K) = 0 with positive imaginary
    part, lowest |s| first, by Newton from the undamped frequencies (the
    second deflated by the first and its conjugate, then polished), and
    whether they are trustworthy (converged, oscillating, distinct); else
    the caller takes LAPACK's eigenvalues."""
    m1, m2, c1, c12, c2, d1, d2 = (theta[0], theta[1], theta[2], theta[3], theta[4],
                                   theta[5], theta[6])
    k11, k22 = c1 + c12, c2 + c12
    # undamped: m1 m2 w**4 - (k11 m2 + k22 m1) w**2 + k11 k22 - c12**2 = 0
    b = k11 * m2 + k22 * m1
    disc = math.sqrt(max(b * b - 4.0 * m1 * m2 * (k11 * k22 - c12 * c12), 0.0))
    w2 = np.array([2.0 * (k11 * k22 - c12 * c12) / (b + disc), (b + disc) / (2.0 * m1 * m2)])
    roots = np.empty(2, np.complex128)
    ok = w2[0] > 0
    for i in range(2):
        s = complex(0.0, math.sqrt(max(w2[i], 0.0)))
        for _ in range(30):
            p, dp = _poly(s, m1, m2, k11, k22, c12, d1, d2)
            if p == 0 or dp == 0:
                break  # a root (or a flat point: the check below tells)
            if i == 0:
                step = p / dp
            else:  # deflated: the roots found (s1 and its conjugate) taken out
                s1 = roots[0]
                step = 1.0 / (dp / p - 1.0 / (s - s1) - 1.0 / (s - s1.conjugate()))
            s -= step
            if abs(step) <= 1e-15 * abs(s):
                break
        p, dp = _poly(s, m1, m2, k11, k22, c12, d1, d2)
        if dp == 0:
            return roots, False
        s -= p / dp  # polish on the full polynomial
        roots[i] = s
        ok = ok and s.imag > OSCILLATES * abs(s) and abs(p / dp) <= 1e-12 * abs(s)
    if abs(roots[1]) < abs(roots[0]):
        roots[0], roots[1] = roots[1], roots[0]
    ok = ok and abs(roots[1] - roots[0]) > 1e-9 * abs(roots[1])
    return roots, ok


@jit
def eigen_zoh(theta, dt: float):
    """The ZOH model of `theta` in the eigenbasis of A = V diag(mu) V^-1.

    Returns (mu, e, V, Vi, W): Phi = V diag(e) Vi with e = exp(mu dt), Vi =
    V^-1, and Gamma = V W with W = diag((e - 1) / mu) Vi B (the exact ZOH
    of each modal state: its eigenvalues are distinct and nonzero for a
    chain whose modes oscillate). ``z = Vi x`` then obeys z_(k+1) = e z_k +
    W u_k.

    For oscillating modes in closed form: mu = (s1, s2, conj s1, conj s2),
    the roots of det(M s**2 + D s + K) (`_upper_roots`); V's column of root s
    is (phi, s phi) with phi a null vector of M s**2 + D s + K, Vi's row
    (((s M + D) phi)^T, (M phi)^T) / (phi^T (2 s M + D) phi) (the left
    eigenvector: M, D, K symmetric). Else LAPACK's `eig`.
    """
    m1, m2, c1, c12, c2, d1, d2 = (theta[0], theta[1], theta[2], theta[3], theta[4],
                                   theta[5], theta[6])
    up, ok = _upper_roots(theta)
    mu = np.empty(4, np.complex128)
    V = np.empty((4, 4), np.complex128)
    Vi = np.empty((4, 4), np.complex128)
    if ok:
        for i in range(2):
            for conj in range(2):
                s = up[i] if conj == 0 else up[i].conjugate()
                col = i + 2 * conj
                a = (m1 * s + d1) * s + c1 + c12
                b = (m2 * s + d2) * s + c2 + c12
                if abs(a) >= abs(b):
                    p0, p1 = complex(c12, 0.0), a
                else:
                    p0, p1 = b, complex(c12, 0.0)
                norm = math.sqrt(abs(p0) ** 2 + abs(p1) ** 2)
                p0, p1 = p0 / norm, p1 / norm
                mu[col] = s
                V[0, col], V[1, col], V[2, col], V[3, col] = p0, p1, s * p0, s * p1
                scale = 1.0 / (p0 * p0 * (2.0 * s * m1 + d1) + p1 * p1 * (2.0 * s * m2 + d2))
                Vi[col, 0] = (s * m1 + d1) * p0 * scale
                Vi[col, 1] = (s * m2 + d2) * p1 * scale
                Vi[col, 2] = m1 * p0 * scale
                Vi[col, 3] = m2 * p1 * scale
    else:
        A, _ = twomass_state_space(theta)
        mu, Vf = np.linalg.eig(A.astype(np.complex128))
        V = np.ascontiguousarray(Vf)
        Vi = np.ascontiguousarray(np.linalg.inv(V))
    e = np.exp(mu * dt)
    W = np.empty((4, 2), np.complex128)
    for i in range(4):
        g = (e[i] - 1.0) / mu[i]
        W[i, 0] = g * Vi[i, 2] / m1  # B = [0; 0; diag(1 / m1, 1 / m2)]
        W[i, 1] = g * Vi[i, 3] / m2
    return mu, e, V, Vi, W


@jit
def twomass_zoh(theta, dt: float):
    """(Phi, Gamma) of the exact ZOH of the two-mass chain at `theta`: the
    modal closed form of `eigen_zoh` (expm(A dt) and its integral times B;
    rounding ~1e-13 relative for well-separated modes)."""
    mu, e, V, Vi, W = eigen_zoh(theta, dt)
    Ve = V.copy()
    for i in range(4):
        Ve[:, i] *= e[i]
    return np.ascontiguousarray((Ve @ Vi).real), np.ascontiguousarray((V @ W).real)


@jit
def modal_quantities(theta):
    """(omega_1, omega_2, zeta_1, zeta_2) of `theta`, lowest mode first:
    |lambda| and -Re(lambda) / |lambda| of the eigenvalues of A with positive
    imaginary part (`_upper_roots`, else LAPACK's); NaN where a mode does not
    oscillate."""
    up, ok = _upper_roots(theta)
    out = np.full(4, np.nan)
    if not ok:
        A, _ = twomass_state_space(theta)
        lam = np.linalg.eigvals(A.astype(np.complex128))
        n = 0
        for i in range(4):
            if lam[i].imag > OSCILLATES * abs(lam[i]):
                if n == 2:
                    return out
                up[n] = lam[i]
                n += 1
        if n != 2:
            return out
        if abs(up[1]) < abs(up[0]):
            up[0], up[1] = up[1], up[0]
    for i in range(2):
        out[i] = abs(up[i])
        out[2 + i] = -up[i].real / abs(up[i])
    return out


@jit
def mode_shapes(theta):
    """Undamped mode shapes of `theta` (columns, lowest mode first), mass-
    normalised (phi^T M phi = 1), the largest entry of each positive: K phi =
    w**2 M phi solved as the symmetric M^-1/2 K M^-1/2 (M diagonal)."""
    m1, m2, c1, c12, c2 = theta[0], theta[1], theta[2], theta[3], theta[4]
    s = np.array([1.0 / math.sqrt(m1), 1.0 / math.sqrt(m2)])
    Ks = np.empty((2, 2))
    Ks[0, 0] = (c1 + c12) * s[0] * s[0]
    Ks[1, 1] = (c2 + c12) * s[1] * s[1]
    Ks[0, 1] = Ks[1, 0] = -c12 * s[0] * s[1]
    _, Q = np.linalg.eigh(Ks)  # ascending
    phi = np.empty((2, 2))
    for i in range(2):
        j = 0 if abs(Q[0, i] * s[0]) >= abs(Q[1, i] * s[1]) else 1
        sign = 1.0 if Q[j, i] > 0 else -1.0
        phi[0, i] = sign * Q[0, i] * s[0]
        phi[1, i] = sign * Q[1, i] * s[1]
    return phi


@jit
def place_pole_pairs(Phi, omega, rate, shapes, dt: float):
    """Observer gain L (4 x 2) placing one pole pair per mode, in closed form.

    The error e_(k+1) = (Phi - L C) e_k, C = [I, 0], gets the poles
    exp((-rate_i +- j omega_i) dt). With Phi = [[P11, P12], [P21, P22]] (2 x 2
    blocks, P12 invertible: dt resolves the modes) and R = P12 P22 P12^-1,
    Phi - L C is similar to the block companion [[A1, I], [A0, 0]] with
    A1 = P11 - L1 + R, A0 = P12 (P21 - L2) - R (P11 - L1); its
    characteristic polynomial is det(z**2 I - A1 z - A0). Choosing A1 = T
    diag(a1) T^-1, A0 = T diag(a0) T^-1 with a1_i = 2 exp(-rate_i dt)
    cos(omega_i dt), a0_i = -exp(-2 rate_i dt) and T the mode `shapes` gives
    pair i to mode i (the error's position part of pair i lies along shape
    i), and L1 = P11 + R - A1, L2 = P21 - P12^-1 (A0 + R (P11 - L1)).
    """
    P11, P12 = Phi[:2, :2].copy(), Phi[:2, 2:].copy()
    P21, P22 = Phi[2:, :2].copy(), Phi[2:, 2:].copy()
    P12i = np.linalg.inv(P12)
    R = P12 @ P22 @ P12i
    T = np.ascontiguousarray(shapes)
    Ti = np.linalg.inv(T)
    D1, D0 = np.zeros((2, 2)), np.zeros((2, 2))
    for i in range(2):
        r = math.exp(-rate[i] * dt)
        D1[i, i] = 2.0 * r * math.cos(omega[i] * dt)
        D0[i, i] = -r * r
    A1 = T @ D1 @ Ti
    A0 = T @ D0 @ Ti
    P = A1 - R  # = P11 - L1
    L = np.empty((4, 2))
    L[:2] = P11 - P
    L[2:] = P21 - P12i @ (A0 + R @ P)
    return L


#: Length of a flat model in use (`model_refresh`): theta (7), Phi (16),
#: Gamma (8), the observer gain (8), the modal frequencies (2), the shapes (4).
MODEL_SIZE = 45


@jit
def twomass_model(theta, dt: float, obs_ratio: float):
    """(Phi, Gamma, L_obs, omega, shapes) of parameters `theta`: the ZOH
    model, its observer gain (decay rate ``obs_ratio * omega_i`` per mode,
    `place_pole_pairs`), the modal frequencies and the mode shapes."""
    Phi, Gam = twomass_zoh(theta, dt)
    omega = modal_quantities(theta)[:2].copy()
    shapes = mode_shapes(theta)
    return Phi, Gam, place_pole_pairs(Phi, omega, obs_ratio * omega, shapes, dt), omega, shapes


@jit
def model_refresh(xm, theta, dt: float, obs_ratio: float) -> None:
    """The flat model in use `xm` (`MODEL_SIZE`) rebuilt in place where
    `theta` differs from the one it was built for (the model changes only at
    an accepted fit: one `twomass_model` per change)."""
    same = True
    for i in range(7):
        if xm[i] != theta[i]:
            same = False
    if same:
        return
    Phi, Gam, Lo, omega, shapes = twomass_model(theta, dt, obs_ratio)
    xm[:7] = theta
    xm[7:23] = Phi.ravel()
    xm[23:31] = Gam.ravel()
    xm[31:39] = Lo.ravel()
    xm[39:41] = omega
    xm[41:45] = shapes.ravel()
