"""Cramér–Rao bounds of the linear loop's parameters.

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

For the Duffing loop (`crlb_duffing_window`) the model is eq. (6) driven by
the window's force from an unknown initial state (x0, v0): the Fisher
information of (a2, a3, x0, v0) from the output sensitivities by central
differences of the plant's own RK4 kernel, inverted; the bound of a2, a3
is its (a2, a3) block. It is the bound of *any* unbiased estimator of the
window, so the modulating-function estimator (an equation-error method) may
stay above it.
"""

from __future__ import annotations

import math

import numpy as np

from .._validation import check_positive, check_record

__all__ = ["allan_bound", "crlb", "crlb_duffing_window", "crlb_window"]


def allan_bound(tau, dt: float, noise: float, amplitude: float, m: float, d: float,
                c: float):
    """Allan deviation of omega_0 an efficient estimator reaches at `tau`.

    A resonator held at resonance in steady state, y = X cos(omega_0 t +
    phi) + white noise of deviation sigma, the force known: the amplitude
    and phase of y carry the parameters, X through d (at resonance
    dX / d omega_0 = 0) and phi = arg H(j Omega) through omega_0 with
    d phi / d omega_0 = 1 / delta at Omega = omega_0 (delta = d / 2m; the
    same slope that makes Q a gain). The phase of a sinusoid of known
    frequency from N = tau / dt samples has the Cramér–Rao bound
    2 sigma**2 / (N X**2), so

        var(omega_0) >= delta**2 2 sigma**2 dt / (tau X**2).

    An estimator of consecutive, disjoint windows tau at this bound has
    independent successive estimates, so its Allan variance equals it:

        sigma_A(tau) = (delta / omega_0) sqrt(2 dt / tau) sigma / X,

    the white-frequency slope tau**-1/2. A tracker whose memory M spans
    windows correlates neighbouring averages; at tau >= M that changes its
    Allan variance by a term of order M / (3 tau), so below tau = M the
    comparison says nothing. tests/test_bounds.py checks the formula
    against the Fisher information of the sampled steady state.

    Parameters
    ----------
    tau : float or array_like
        Averaging time(s) in s.
    dt, noise, amplitude : float
        Sample time, sensor noise deviation, amplitude X of y.
    m, d, c : float
        The resonator (constant).

    Returns
    -------
    float or ndarray
        Relative Allan deviation of omega_0.
    """
    from .._validation import check_noise

    for name, v in (("dt", dt), ("amplitude", amplitude), ("m", m), ("d", d), ("c", c)):
        check_positive(name, v)
    check_noise(noise)
    tau = np.asarray(tau, float)
    if not np.all(tau > 0):
        raise ValueError(f"tau must be > 0; got tau={tau.tolist()!r}")
    w0, delta = math.sqrt(c / m), d / (2.0 * m)
    return (delta / w0) * np.sqrt(2.0 * dt / tau) * noise / amplitude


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
    from ..estimators._oe_fit import FitStep, fit_work, gauss_newton
    from ..estimators.output_error import FD_STEP

    t = np.arange(np.asarray(y).size) * check_positive("dt", dt)
    _, u, y, _ = check_record(t, u, y, min_samples=10)
    for name, v in (("m", m), ("d", d), ("c", c), ("noise", noise)):
        check_positive(name, v)
    n = y.size
    lt = np.log([m, d, c])
    wide = np.full(3, math.inf)
    step = FitStep(float(dt), bool(offset), -wide, wide, FD_STEP, math.inf)
    se = gauss_newton(lt, y, u, 0, n, 0.0, step, fit_work(n))[3]
    return {"w0": float(noise * se[0]), "d": float(noise * se[1])}


def _duffing_response(x0, u, D, eps, a2, a3, dt, substeps):
    from ..blocks.plants import duffing_rk4

    x = np.array(x0, float)
    y = np.empty(u.size)
    for k in range(u.size):
        y[k] = x[0]
        x = duffing_rk4(x, u[k], D, eps, a2, a3, dt, substeps)
    return y


def crlb_duffing_window(x0, u, dt: float, D: float, eps: float, a2: float, a3: float,
                        noise: float, *, substeps: int = 20) -> dict:
    """Cramér–Rao bound of a2 and a3 from one window of the Duffing loop.

    Parameters
    ----------
    x0 : (float, float)
        True state (x, v) at the window's first sample (unknown to the
        estimator: a nuisance parameter).
    u : array_like, shape (n,)
        Held force over the window.
    dt, D, eps, a2, a3 : float
        Sample time, the known and the true coefficients of eq. (6).
    noise : float
        Standard deviation of the white sensor noise.
    substeps : int
        RK4 sub-steps per sample (the plant's).

    Returns
    -------
    dict
        ``a2``, ``a3``: bounds of the standard deviations relative to
        |a2|, |a3| (absolute where the coefficient is 0).
    """
    u = np.asarray(u, float)
    check_positive("dt", dt)
    check_positive("noise", noise)
    theta = np.array([a2, a3, x0[0], x0[1]], float)
    scale = np.maximum(np.abs(theta), 1.0)
    J = np.empty((u.size, 4))
    for i in range(4):
        h = 1e-5 * scale[i]
        lo, hi = theta.copy(), theta.copy()
        lo[i] -= h
        hi[i] += h
        J[:, i] = (_duffing_response(hi[2:], u, D, eps, hi[0], hi[1], dt, substeps)
                   - _duffing_response(lo[2:], u, D, eps, lo[0], lo[1], dt, substeps)
                   ) / (2 * h)
    cov = np.linalg.pinv(J.T @ J) * noise**2
    sd = np.sqrt(np.diag(cov)[:2])
    ref = np.where(theta[:2] != 0, np.abs(theta[:2]), 1.0)
    return {"a2": float(sd[0] / ref[0]), "a3": float(sd[1] / ref[1])}


def crlb(result, noise: float, *, window: int | None = None, times=None) -> dict:
    """Cramér–Rao bound of a loop's identified parameters along a run.

    Parameters
    ----------
    result : TrackingResult
        A run of the linear or the Duffing loop; its true positions,
        velocities and forces are used, so a noisy run gives the same bound
        (the commanded force: with `u_hidden_max` the plant received less,
        and the bound is not the run's). With ``offset=1`` (linear) the
        offset is unknown too.
    noise : float
        Sensor noise standard deviation the bound is for.
    window : int, optional
        Samples per window (default: the estimator's memory: the
        output-error estimator's longest window ``scenario.oe_window``, or
        the modulating estimator's M + N_rts).
    times : array_like, optional
        Times of the windows' last samples (default: one per window, from
        the first full window on). A window across a parameter step is
        skipped (NaN).

    Returns
    -------
    dict of ndarray
        ``t`` and the relative bounds per window: ``w0``, ``d`` (linear) or
        ``a2``, ``a3`` (Duffing).
    """
    sc, t = result.scenario, result.t
    n = int(sc.memory if window is None else window)
    if times is None:
        ends = np.arange(n - 1, t.size, n)
    else:
        times = np.atleast_1d(np.asarray(times, float))
        if not np.all((times >= t[0]) & (times <= t[-1] + 1e-12)):
            raise ValueError(f"times must lie in the run, [{t[0]:g}, {t[-1]:g}]; got "
                             f"times from {times.min():g} to {times.max():g}")
        ends = np.minimum(np.searchsorted(t, times - 1e-12), t.size - 1)
    keys = sc.bounded
    out = {"t": t[ends], **{q: np.full(ends.size, np.nan) for q in keys}}
    p = {k: result[k] for k in sc.parameters}
    for i, k in enumerate(ends):
        sl = slice(k - n + 1, k + 1)
        if k - n + 1 < 0 or any(np.ptp(v[sl]) for v in p.values()):
            continue  # not a full window, or a step inside it
        b = sc.window_crlb(result["x"][sl], result["v"][sl], result["u"][sl],
                           {q: v[k] for q, v in p.items()}, noise)
        for q in keys:
            out[q][i] = b[q]
    return out
