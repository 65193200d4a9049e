"""Linear mechanical systems with several degrees of freedom (paper Section 5.2.1, issue 20).

M q'' + D q' + K q = B u, y = C q: the state-space model (10) with state
(q, q'),

    A = [[0, I], [-M^-1 K, -M^-1 D]],  B_c = [[0], [M^-1 B]],  C_c = [C, 0],

sampled exactly with a zero-order hold (`rtcontrol.sampling.zoh_matrices`).

The built-in test case of issue 20 is the two-mass system `twomass_matrices`:
masses m1, m2; springs c1 (ground - m1), c12 (m1 - m2), c2 (m2 - ground);
dampers d1 (m1 - ground), d2 (m2 - ground); forces u1 on m1, u2 on m2;
positions y1, y2 sensed. `chain_matrices` builds any chain of masses and
springs.

Status (session 8): the models and the offline estimator
(`rtcontrol.estimators.mimo_arx`); the loop (plant block, observer,
controller, CLI, notebook) is issue 20's next step.
"""

from __future__ import annotations

import numpy as np

from ._validation import check_positive

__all__ = ["TWOMASS_PARAMETERS", "chain_matrices", "mechanical_state_space",
           "twomass_matrices", "twomass_parameters"]

#: The physical parameters of the two-mass system, in this order.
TWOMASS_PARAMETERS = ("m1", "m2", "c1", "c12", "c2", "d1", "d2")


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
