"""Cramér–Rao bounds of the linear loop's parameters (issue 18, item 2).

White Gaussian sensor noise of standard deviation sigma on y: the Fisher
information of the output-error model of a window (eq. (5) driven by the
window's force, the initial state (and an offset) unknown, eliminated) is
``J^T J / sigma**2`` with J the sensitivity of the model output to
(ln m, ln d, ln c) at the truth. With the nuisance parameters eliminated
linearly (variable projection), the Jacobian of the projected residual at
zero residual is exactly the profiled sensitivity, so the output-error
kernel's own Gauss-Newton step (`rtcontrol.estimators._oe_fit.gauss_newton`,
applied to noise-free data at the true parameters) gives the bound. It is
reported for omega_0 = sqrt(c/m) and d, the quantities a steady resonance
identifies (Section 5.1); m and c alone are not identified there.
"""

from __future__ import annotations

import math

import numpy as np

from ._validation import check_positive, check_record

__all__ = ["crlb", "crlb_window"]


def crlb_window(y, u, dt: float, m: float, d: float, c: float, noise: float, *,
                offset: bool = False) -> dict:
    """Cramér–Rao bound of omega_0 and d from one window.

    Parameters
    ----------
    y, u : array_like, shape (n,)
        Noise-free positions and the held force over the window, oldest
        first (the force acts on the plant as in the loop's CSV).
    dt : float
        Sample time.
    m, d, c : float
        True parameters (constant over the window).
    noise : float
        Standard deviation of the white sensor noise.
    offset : bool
        A sensor offset is unknown too.

    Returns
    -------
    dict
        ``w0``, ``d``: the bounds of the relative standard deviations
        sd(omega_0)/omega_0 and sd(d)/d (inf where not identified).
    """
    from .estimators._oe_fit import gauss_newton
    from .estimators.output_error import FD_STEP, _work

    t = np.arange(np.asarray(y).size) * check_positive("dt", dt)
    _, u, y, _ = check_record(t, u, y, min_samples=10)
    for name, v in (("m", m), ("d", d), ("c", c), ("noise", noise)):
        check_positive(name, v)
    n = y.size
    z, X, r0 = _work(n)
    lt = np.log([m, d, c])
    wide = np.full(3, math.inf)
    _, _, _, se = gauss_newton(lt, y, u, 0, n, dt, 0.0, FD_STEP, bool(offset), math.inf,
                               -wide, wide, z, X, r0, np.empty(n), np.empty((n, 3)))
    return {"w0": float(noise * se[0]), "d": float(noise * se[1])}


def crlb(result, noise: float, *, window: int | None = None, times=None) -> dict:
    """Cramér–Rao bound of the linear loop's omega_0 and d along a run.

    Parameters
    ----------
    result : TrackingResult
        A linear-loop run; its true positions ``x`` (noise-free) and forces
        ``u`` are used, so a noisy run gives the same bound.
    noise : float
        Sensor noise standard deviation the bound is for.
    window : int, optional
        Samples per window (default: the output-error estimator's longest
        window, ``scenario.oe_window``).
    times : array_like, optional
        Times of the windows' last samples (default: one per window, from
        the first full window on). A window across a parameter step is
        skipped (NaN).

    Returns
    -------
    dict of ndarray
        ``t`` and the relative bounds ``w0``, ``d`` per window.
    """
    t = result.t
    n = int(result.scenario.oe_window if window is None else window)
    if times is None:
        ends = np.arange(n - 1, t.size, n)
    else:
        ends = np.searchsorted(t, np.asarray(times, float) - 1e-12)
    out = {"t": t[ends], "w0": np.full(ends.size, np.nan), "d": np.full(ends.size,
                                                                        np.nan)}
    p = {k: result[k] for k in ("m", "d", "c")}
    for i, k in enumerate(ends):
        sl = slice(k - n + 1, k + 1)
        if k - n + 1 < 0 or any(np.ptp(v[sl]) for v in p.values()):
            continue  # not a full window, or a step inside it
        b = crlb_window(result["x"][sl], result["u"][sl], result.scenario.dt,
                        p["m"][k], p["d"][k], p["c"][k], noise)
        out["w0"][i], out["d"][i] = b["w0"], b["d"]
    return out
