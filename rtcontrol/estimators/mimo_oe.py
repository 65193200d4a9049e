"""Windowed output error for the two-mass system (issue 20, item 3).

The SISO default (`rtcontrol.estimators.output_error`) generalised to the
MIMO ZOH model: over a window of L samples, the model output is the free
response of an unknown initial state (4 numbers, eliminated by linear least
squares: the residual is projected off the span of the observability
matrix) plus the forced response of the exact ZOH plant
(`rtcontrol.sampling.zoh_matrices`) to the recorded forces; Levenberg-
damped Gauss-Newton on the seven log-parameters, the Jacobian by central
differences, warm-started from the previous window. Unlike the ARX
(`rtcontrol.estimators.mimo_arx`), whose equation error makes sensor noise
a regressor error (biased: d off by 900 % at 60 dB, tests/test_mimo.py),
the output error is the maximum-likelihood fit under white sensor noise.

Status (session 8): offline, numpy (about 0.7 s for 20 steps on a
300-sample window); the loop's
per-sample kernel is issue 20's next step.
"""

from __future__ import annotations

import numpy as np

from .._validation import check_integer, check_positive
from ..mimo import TWOMASS_PARAMETERS, mechanical_state_space, twomass_matrices
from ..sampling import zoh_matrices

__all__ = ["estimate_twomass_oe", "oe_window_residual", "oe_window_fit"]

FD_STEP = 1e-6  # relative step of the central differences (ln parameters)


def _response(lt, u, dt):
    """(forced response (L, 2) from zero state, observability (2L, 4))."""
    A, B, C = mechanical_state_space(*twomass_matrices(*np.exp(lt)))
    Phi, Gam = zoh_matrices(A, B, dt)
    L = u.shape[0]
    x = np.zeros(4)
    y = np.empty((L, 2))
    O = np.empty((L, 2, 4))
    Ck = C.copy()
    for k in range(L):
        y[k] = C @ x
        O[k] = Ck
        x = Phi @ x + Gam @ u[k]
        Ck = Ck @ Phi
    return y, O.reshape(2 * L, 4)


def oe_window_residual(lt, y, u, dt: float):
    """Residual of one window with the initial state eliminated (flattened,
    both outputs), for ln-parameters `lt` (order `TWOMASS_PARAMETERS`)."""
    yf, O = _response(np.asarray(lt, float), u, dt)
    r = (y - yf).ravel()
    x0, *_ = np.linalg.lstsq(O, r, rcond=None)
    return r - O @ x0


def oe_window_fit(lt0, y, u, dt: float, *, iters: int = 20, tol: float = 1e-12):
    """Levenberg-Gauss-Newton fit of one window from `lt0`; returns
    (ln-parameters, residual RMS)."""
    lt = np.array(lt0, float)
    r = oe_window_residual(lt, y, u, dt)
    cost = r @ r
    lam = 1e-6
    for _ in range(iters):
        J = np.empty((r.size, lt.size))
        for j in range(lt.size):
            h = np.zeros(lt.size)
            h[j] = FD_STEP
            J[:, j] = (oe_window_residual(lt + h, y, u, dt)
                       - oe_window_residual(lt - h, y, u, dt)) / (2 * FD_STEP)
        JtJ, g = J.T @ J, J.T @ r
        while True:
            step = np.linalg.solve(JtJ + lam * np.diag(np.diag(JtJ)), -g)
            new = lt + step
            r_new = oe_window_residual(new, y, u, dt)
            if r_new @ r_new <= cost:
                lt, r, cost = new, r_new, r_new @ r_new
                lam = max(lam / 10, 1e-12)
                break
            lam *= 10
            if lam > 1e8:
                return lt, float(np.sqrt(cost / r.size))
        if np.max(np.abs(step)) < tol:
            break
    return lt, float(np.sqrt(cost / r.size))


def estimate_twomass_oe(t, u, y, *, nominal: dict, L: int = 300, every: int = 25,
                        iters: int = 20) -> dict:
    """Sliding-window output-error estimates of the two-mass parameters.

    Parameters
    ----------
    t, u, y
        As `rtcontrol.estimators.mimo_arx.estimate_twomass`.
    nominal : dict
        Start of the first fit (``m1 ... d2``); later fits start from the
        previous window's.
    L, every, iters : int
        Window, estimate interval (the others hold), Gauss-Newton steps.

    Returns
    -------
    dict
        ``t``, the ``*_hat`` columns (NaN before the first full window) and
        ``rms`` (each fit's residual RMS).
    """
    from .mimo_arx import check_twomass_record, sliding_fits

    t, u, y, dt = check_twomass_record(t, u, y, L)
    every = check_integer("every", every, 1)
    iters = check_integer("iters", iters, 1)
    missing = [p for p in TWOMASS_PARAMETERS if p not in nominal]
    if missing:
        raise ValueError(f"nominal must give {', '.join(TWOMASS_PARAMETERS)}; "
                         f"missing {', '.join(missing)}")
    lt = np.log([check_positive(f"nominal {p}", nominal[p]) for p in TWOMASS_PARAMETERS])
    out = {f"{p}_hat": np.full(t.size, np.nan) for p in TWOMASS_PARAMETERS}
    out["rms"] = np.full(t.size, np.nan)
    start = [lt]  # warm start: each window from the previous fit

    def fit(yw, uw):
        start[0], rms = oe_window_fit(start[0], yw, uw, dt, iters=iters)
        return {**{f"{p}_hat": v for p, v in zip(TWOMASS_PARAMETERS, np.exp(start[0]))},
                "rms": rms}

    sliding_fits(out, y, u, L, every, fit)
    out["t"] = t
    return out
