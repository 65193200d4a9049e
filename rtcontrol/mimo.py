"""Linear mechanical systems with several degrees of freedom (paper Section 5.2.1).

M q'' + D q' + K q = B u, y = C q: the state-space model (10) with state
(q, q'),

    A = [[0, I], [-M^-1 K, -M^-1 D]],  B_c = [[0], [M^-1 B]],  C_c = [C, 0],

sampled exactly with a zero-order hold (`rtcontrol.sampling.zoh_matrices`).

The built-in test case is the two-mass system `twomass_matrices`:
masses m1, m2; springs c1 (ground - m1), c12 (m1 - m2), c2 (m2 - ground);
dampers d1 (m1 - ground), d2 (m2 - ground); forces u1 on m1, u2 on m2;
positions y1, y2 sensed. `chain_matrices` builds any chain of masses and
springs.

Modes of any chain (`modal_analysis`: frequencies, damping ratios,
mass-normalised shapes); the two-mass loop's own kernels (the ZOH in the
eigenbasis, the observer gain with one pole pair per mode, the matching
excitation of one mode) are in `rtcontrol._modal`.

The loop built from these pieces: `rtcontrol.loops.twomass` (its blocks in
`rtcontrol.blocks.modal`, its estimator `rtcontrol.estimators.mimo_oe`).
"""

from __future__ import annotations

import functools

import numpy as np

from ._validation import check_positive

__all__ = ["TWOMASS_OUTPUTS", "TWOMASS_PARAMETERS", "chain_matrices", "check_modes",
           "initial_deflection", "mechanical_state_space", "modal_analysis",
           "twomass_matrices", "twomass_parameters"]

#: The physical parameters of the two-mass system, in this order.
TWOMASS_PARAMETERS = ("m1", "m2", "c1", "c12", "c2", "d1", "d2")
#: The two-mass plant's outputs: true positions, velocities and parameters.
TWOMASS_OUTPUTS = ["x1", "x2", "v1", "v2", *TWOMASS_PARAMETERS]


def chain_matrices(masses, springs, dampers):
    """M, D, K of a chain of masses between two walls.

    Parameters
    ----------
    masses : sequence of float, length n
    springs : sequence of float, length n + 1
        Wall - mass 1, mass 1 - mass 2, ..., mass n - wall (0: no spring).
    dampers : sequence of float, length n
        Each mass to ground.

    Returns
    -------
    M, D, K : ndarray, shape (n, n)
    """
    m = np.asarray(masses, float)
    k = np.asarray(springs, float)
    d = np.asarray(dampers, float)
    n = m.size
    if k.size != n + 1 or d.size != n:
        raise ValueError(f"a chain of {n} masses needs {n + 1} springs and {n} dampers; "
                         f"got {k.size} springs, {d.size} dampers")
    for name, v in (("masses", m),):
        if not np.all(v > 0):
            raise ValueError(f"{name} must be > 0; got {name}={v.tolist()!r}")
    for name, v in (("springs", k), ("dampers", d)):
        if not np.all(v >= 0):
            raise ValueError(f"{name} must be >= 0; got {name}={v.tolist()!r}")
    K = np.diag(k[:-1] + k[1:])
    for i in range(n - 1):
        K[i, i + 1] = K[i + 1, i] = -k[i + 1]
    return np.diag(m), np.diag(d), K


def twomass_matrices(m1, m2, c1, c12, c2, d1, d2):
    """M, D, K of the two-mass system (module docstring)."""
    for name, v in zip(TWOMASS_PARAMETERS, (m1, m2, c1, c12, c2, d1, d2)):
        check_positive(name, v)
    return chain_matrices((m1, m2), (c1, c12, c2), (d1, d2))


def twomass_parameters(M, D, K) -> dict:
    """The seven physical parameters from M, D, K of the two-mass structure
    (the inverse of `twomass_matrices`; symmetric parts averaged)."""
    c12 = -0.5 * (K[0, 1] + K[1, 0])
    return {"m1": M[0, 0], "m2": M[1, 1], "c1": K[0, 0] - c12, "c12": c12,
            "c2": K[1, 1] - c12, "d1": D[0, 0], "d2": D[1, 1]}


def check_modes(M, D, K, dt: float, what: str = "") -> None:
    """Raise ValueError unless every mode of (M, D, K) oscillates (damping
    ratio < 1) and is resolved by the sample time (omega dt < pi, the
    Nyquist limit of the ZOH model and of its principal logarithm). numpy
    only (scenarios check with it before python-control loads)."""
    A, _, _ = mechanical_state_space(M, D, K)
    lam = np.linalg.eigvals(A)
    lam = lam[lam.imag > 0]
    n = np.atleast_2d(M).shape[0]
    if lam.size != n:
        raise ValueError(f"every mode must oscillate (damping ratio < 1){what}: "
                         f"{n - lam.size} of {n} modes are overdamped")
    w = float(np.max(np.abs(lam)))
    if not w * dt < np.pi:
        raise ValueError(f"dt must resolve every mode (omega dt < pi){what}: the "
                         f"fastest mode has omega = {w:.4g} rad/s, so dt < {np.pi / w:.4g} "
                         f"s; got dt={dt!r}")


def mechanical_state_space(M, D, K, B=None, C=None):
    """Continuous (A, B, C) of M q'' + D q' + K q = B u, y = C q, state (q, q').

    B, C default to the identity (a force on and a sensor at every mass).
    """
    M, D, K = (np.atleast_2d(np.asarray(a, float)) for a in (M, D, K))
    n = M.shape[0]
    B = np.eye(n) if B is None else np.asarray(B, float).reshape(n, -1)
    C = np.eye(n) if C is None else np.asarray(C, float).reshape(-1, n)
    Minv = np.linalg.inv(M)
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-Minv @ K, -Minv @ D]])
    Bc = np.vstack([np.zeros((n, B.shape[1])), Minv @ B])
    Cc = np.hstack([C, np.zeros((C.shape[0], n))])
    return A, Bc, Cc


@functools.lru_cache(maxsize=64)
def _twomass_zoh(values: tuple, dt: float):
    from .sampling import zoh_matrices

    A, B, _ = mechanical_state_space(*twomass_matrices(*values))
    return zoh_matrices(A, B, dt)


def initial_deflection(s) -> np.ndarray:
    """q at t = 0 of a `TwoMassScenario`: each tracked mode at its set point
    (the nominal shapes, largest entry x0), at rest, as the SISO loop starts
    at (x0, 0)."""
    M, D, K = twomass_matrices(*(getattr(s, p) for p in TWOMASS_PARAMETERS))
    _, _, phi = modal_analysis(M, D, K)
    return sum(s.x0 * phi[:, i] / np.max(np.abs(phi[:, i])) for i in s.tracked_modes)


def modal_analysis(M, D, K):
    """Modes of M q'' + D q' + K q = 0, lowest first.

    Returns
    -------
    omega, zeta : ndarray, shape (n,)
        Modal angular frequency |lambda| and damping ratio -Re(lambda) /
        |lambda| of each pair of eigenvalues of (10)'s state matrix (the
        estimator's CSV columns ``w<i>``, ``zeta<i>``).
    shapes : ndarray, shape (n, n)
        Column i: the undamped mode shape of mode i (K phi = w**2 M phi),
        mass-normalised (phi^T M phi = 1), largest entry positive. A force
        M phi_i excites mode i alone where the damping is proportional
        (phi_j^T M phi_i = 0 for j != i).
    """
    import scipy.linalg

    M, D, K = (np.atleast_2d(np.asarray(a, float)) for a in (M, D, K))
    A, _, _ = mechanical_state_space(M, D, K)
    lam = np.linalg.eigvals(A)
    lam = np.sort_complex(lam[lam.imag > 0])
    lam = lam[np.argsort(np.abs(lam))]
    n = M.shape[0]
    if lam.size != n:
        raise ValueError(f"every mode must oscillate (damping ratio < 1): {n - lam.size} "
                         f"of {n} are overdamped with these M, D, K")
    w2, phi = scipy.linalg.eigh(K, M)
    order = np.argsort(w2)
    phi = phi[:, order]
    for i in range(phi.shape[1]):
        j = np.argmax(np.abs(phi[:, i]))
        phi[:, i] *= np.sign(phi[j, i]) / np.sqrt(phi[:, i] @ M @ phi[:, i])
    return np.abs(lam), -lam.real / np.abs(lam), phi
