"""Windowed output-error estimator of the linear oscillator (noise-robust).

Why (measured, README "Noise robustness"): the paper's ARX equation (4a) is
a second difference of a signal sampled ~100x faster than it oscillates,
so sensor noise of 1e-9 of the amplitude already breaks it; the
modulating-function rows of (1) cancel two large terms (m x'' and c x, Q
times the damping term) and leak their noise into d. The statistically
efficient fit under white sensor noise is the *output error*: find the
parameters whose exact ZOH response explains the window of sensed
positions::

    min over (m, d, c), s_0   sum_j (y_j - x_j(m, d, c, s_0, u))**2

over the last L samples, x_{j+1} = Phi x_j + Gamma u_j (the exact map of
`rtcontrol.sampling.oscillator_zoh`, eq. (5)), with the window's initial
state s_0 (and optionally a sensor offset) eliminated linearly (variable
projection). The parameters are (ln m, ln d, ln c): positive by
construction, relative steps.

One damped Gauss-Newton (Levenberg-Marquardt) step per sample, started
from the previous sample's estimate, tracks the minimum as the window
slides. The damping ``mu`` acts in the column-scaled system: directions
whose scaled singular value is far below sqrt(mu) keep their previous value.
That is how Section 5.1's limit shows here: in steady state at one
frequency the data give d and c - m Omega**2 (so omega_0 and d), not m and
c separately; that direction is held at its last identified value, and
`cond` (condition number of the scaled Jacobian) says how well it is
identified. m and c stay consistent with omega_0 = sqrt(c/m).

Trust: an estimate is flagged valid only if it explains the newest window
to the noise floor, ``rms <= (1 + kappa) sigma_hat``; sigma_hat follows the
fit residual down at once and up slowly (time constant L samples), so a
window straddling a parameter step (no single model fits it) is flagged
and held by the safety logic. Iterates are kept inside a box of a factor
`ratio` around the nominal parameters (no escape to d -> 0, where the
log-parametrised problem goes flat). After a run of valid estimates, a
failing window is answered by testing the last valid estimate until the
step has left the window (L samples), then iterating from it.
"""

from __future__ import annotations

import math

import control as ct
import numpy as np
import scipy.signal

from .._validation import (
    check_finite_array,
    check_integer,
    check_positive,
    check_same_length,
    check_sequence,
    check_uniform_grid,
)
from ..sampling import oscillator_zoh
from ._window import shift_in

__all__ = [
    "MC_COND",
    "OE_OUTPUTS",
    "mc_identified",
    "estimate_output_error",
    "oe_estimator",
    "oe_residual",
    "oe_step",
]

OE_OUTPUTS = ["m_hat", "d_hat", "c_hat", "cond", "valid"]

#: `cond` above which m and c are not separately identified, only omega_0 and
#: d (Section 5.1). Measured at 60 dB: 1.4e4-1.9e4 in steady resonance,
#: ~9e2 with the identifiability tone (README, tests/test_noise_robust.py).
MC_COND = 3e3


def mc_identified(cond) -> np.ndarray:
    """True where the estimator's `cond` says m and c are separately identified."""
    cond = np.asarray(cond, float)
    return np.isfinite(cond) & (cond > 0) & (cond <= MC_COND)

_IMPULSE_CACHE: dict = {}


def _impulse(L: int) -> np.ndarray:
    if L not in _IMPULSE_CACHE:
        e = np.zeros(L)
        e[0] = 1.0
        _IMPULSE_CACHE[L] = e
    return _IMPULSE_CACHE[L]


def oe_residual(log_theta, y, u, dt: float, offset: bool = False):
    """Output-error residual of one window, initial state eliminated.

    Parameters
    ----------
    log_theta : array_like, shape (3,)
        (ln m, ln d, ln c).
    y, u : ndarray, shape (L,)
        Sensed positions and held inputs (u[j] over [t_j, t_{j+1})), oldest
        first; u[L-1] does not enter.
    dt : float
        Sample time in s.
    offset : bool
        Also eliminate a constant sensor offset.

    Returns
    -------
    r : ndarray, shape (L,)
        y minus the best response of the model (ZOH-exact, eq. (5)) over
        all initial states (x_0, v_0) (and offsets).
    """
    m, d, c = (math.exp(v) for v in log_theta)
    Phi, Gamma = oscillator_zoh(m, d, c, dt)
    tr = Phi[0, 0] + Phi[1, 1]
    det = Phi[0, 0] * Phi[1, 1] - Phi[0, 1] * Phi[1, 0]
    a = [1.0, -tr, det]
    # x_j = [Phi^j]_0 s_0 + forced_j; [Phi^j]_0 from the AR impulse response h
    h = scipy.signal.lfilter([1.0], a, _impulse(y.size))
    f1 = h.copy()
    f1[1:] += (Phi[0, 0] - tr) * h[:-1]
    f2 = np.zeros_like(h)
    f2[1:] = h[:-1]  # times Phi[0, 1]: absorbed by the free coefficient
    z = scipy.signal.lfilter([0.0, Gamma[0], Phi[0, 1] * Gamma[1] - Phi[1, 1]
                              * Gamma[0]], a, u)
    e = y - z
    cols = [f1, f2 * math.sqrt((f1 @ f1) / (f2 @ f2))]
    if offset:
        cols.append(np.full(y.size, math.sqrt((f1 @ f1) / y.size)))
    X = np.column_stack(cols)
    G = X.T @ X
    return e - X @ np.linalg.solve(G, X.T @ e)


def oe_step(log_theta, y, u, dt: float, *, mu: float = 1e-6, h: float = 1e-6,
            offset: bool = False, max_step: float = 0.2, box=None):
    """One damped Gauss-Newton step of the windowed output-error fit.

    Parameters
    ----------
    log_theta : ndarray, shape (3,)
        Current (ln m, ln d, ln c).
    y, u : ndarray, shape (L,)
        Window, oldest first.
    dt : float
    mu : float
        Damping in the column-scaled system (Levenberg-Marquardt): scaled
        directions with singular value s move by s**2 / (s**2 + mu) of the
        Gauss-Newton step.
    h : float
        Forward-difference step of the Jacobian in ln-units.
    offset : bool
        Eliminate a sensor offset too.
    max_step : float
        Largest change of any ln-parameter per step.
    box : (ndarray, ndarray), optional
        Lower and upper bounds of the ln-parameters.

    Returns
    -------
    log_theta_new : ndarray, shape (3,)
    rms : float
        RMS residual at the *input* `log_theta` on this window.
    cond : float
        Condition number of the column-scaled Jacobian (inf if singular).
    """
    r0 = oe_residual(log_theta, y, u, dt, offset)
    J = np.empty((y.size, 3))
    for i in range(3):
        lt = log_theta.copy()
        lt[i] += h
        J[:, i] = (oe_residual(lt, y, u, dt, offset) - r0) / h
    scale = np.sqrt((J * J).sum(axis=0))
    rms = math.sqrt(float(r0 @ r0) / y.size)
    if not (np.all(scale > 0) and np.all(np.isfinite(scale))):
        return log_theta.copy(), rms, math.inf
    U, s, Vt = np.linalg.svd(J / scale, full_matrices=False)
    dz = -Vt.T @ (s * (U.T @ r0) / (s * s + mu))
    step = dz / scale
    big = float(np.max(np.abs(step)))
    if big > max_step:
        step *= max_step / big
    new = log_theta + step
    if box is not None:
        new = np.clip(new, box[0], box[1])
    cond = float(s[0] / s[-1]) if s[-1] > 0 else math.inf
    return new, rms, cond


def _tracker(dt, L, nominal, *, mu, kappa, ratio, offset):
    """Per-sample update shared by block and offline path.

    Returns ``update(mem, y_window, u_window) -> (mem, theta, cond, valid)``
    and ``initial() -> mem``; `mem` holds the iterate, the last valid
    iterate, the noise floor, the count of failed tests and a started flag.
    """
    lt_nom = np.log(np.asarray(nominal, float))
    box = (lt_nom - math.log(ratio), lt_nom + math.log(ratio))

    def update(mem, yw, uw):
        # mem: [ln theta iterate (3), last valid (3), sigma2, failed, started,
        #       streak of valid samples]
        lt, lt_ok = mem[0:3], mem[3:6]
        sigma2, failed, started, streak = mem[6], mem[7], mem[8], mem[9]
        if 0 < failed <= L:
            # the window may straddle a parameter step: no single model fits
            # it, and iterating on it drifts along weakly identified
            # directions; test the last valid estimate until the step has
            # left the window, then iterate from it
            lt = lt_ok
        power = float(yw @ yw) / yw.size
        # damping scales with the noise-to-signal power ratio: noise-free
        # data identify every direction, noisy data only the strong ones
        damping = max(mu * sigma2 / power, 1e-14) if started and power > 0 else 1e-14
        new, rms, cond = oe_step(lt, yw, uw, dt, mu=damping, offset=offset, box=box)
        r2 = rms * rms
        floor2 = 1e-18 * power
        # noise floor: follows the residual down at once, up by at most a
        # factor e per 5 L samples (a mismatch lasts about L samples)
        sigma2 = r2 if not started else min(r2, sigma2 * (1.0 + 1.0 / (5 * L)))
        sigma2 = max(sigma2, floor2)
        converged = float(np.max(np.abs(new - lt))) <= 1e-2
        # and it must explain most of the signal: a window that does not
        # excite the model (y = 0, or noise alone) fits its own floor too
        ok = (math.isfinite(rms) and r2 <= (1 + kappa) ** 2 * sigma2 and converged
              and 0 < power and r2 <= 0.25 * power
              and bool(np.all(np.isfinite(new))))
        if ok:
            lt_ok, failed, streak = lt.copy(), 0.0, streak + 1
        else:
            # the fall-back needs an estimate that held for a while (a single
            # pass while converging from the start is no anchor)
            failed = failed + 1 if failed else (1.0 if streak >= L // 2 else L + 1.0)
            streak = 0.0
        out = np.exp(lt)
        if not np.all(np.isfinite(new)):
            new = lt_ok.copy()
        mem_new = np.concatenate([new, lt_ok, [sigma2, failed, 1.0, streak]])
        return mem_new, out, (cond if math.isfinite(cond) else 0.0), float(ok)

    def initial():
        # failed > L: iterate from the start (no valid estimate to fall back on)
        return np.concatenate([lt_nom, lt_nom, [0.0, L + 1.0, 0.0, 0.0]])

    return update, initial


def oe_estimator(dt: float, nominal, *, L: int = 150, mu: float = 500.0,
                 kappa: float = 0.25, ratio: float = 10.0, offset: bool = False,
                 name: str = "estimator", **kwargs) -> ct.NonlinearIOSystem:
    """Create the windowed output-error estimator as a python-control block.

    Parameters
    ----------
    dt : float
        Sample time in s; must be positive.
    nominal : sequence of 3 float
        (m, d, c) the first iteration starts from (and the centre of the
        box of iterates).
    L : int
        Window length in samples (>= 10).
    mu : float
        Damping per unit noise-to-signal power ratio: each step uses
        `oe_step`'s ``mu = mu * sigma_hat**2 / mean(y**2)`` (at least 1e-14),
        so noise-free data are fitted exactly and, under noise, directions
        the window does not identify above the noise keep their values.
    kappa : float
        Trust test: valid if the fit RMS <= (1 + kappa) times the tracked
        noise floor.
    ratio : float
        Iterates stay within a factor `ratio` (> 1) of `nominal`.
    offset : bool
        Also eliminate a constant sensor offset in each window.
    name : str
        System name.
    **kwargs
        Passed to `control.nlsys`.

    Returns
    -------
    est : `control.NonlinearIOSystem`
        Inputs ``['y', 'u']``, outputs ``['m_hat', 'd_hat', 'c_hat', 'cond',
        'valid']`` (same as `arx_estimator`): the estimate tested on the
        window up to sample k-1, valid 0 while the window fills or the fit
        does not reach the noise floor or explains less than 3/4 of the
        window's power (a window that does not excite the model).
    """
    dt = check_positive("dt", dt)
    L = check_integer("L", L, 10)
    nominal = [check_positive(f"{k}_nom", v)
               for k, v in zip("mdc", check_sequence("nominal", nominal, "mdc"))]
    check_positive("mu", mu)
    check_positive("kappa", kappa)
    if not float(ratio) > 1:
        raise ValueError(f"ratio must be > 1; got ratio={ratio!r}")
    update, initial = _tracker(dt, L, nominal, mu=mu, kappa=kappa, ratio=ratio,
                               offset=offset)
    ic = 2 * L
    im = slice(ic + 1, ic + 11)
    io = slice(ic + 11, ic + 16)

    def updfcn(t, x, u, params):
        xn = np.empty_like(x)
        shift_in(x, xn, L, u[0], u[1])
        xn[ic] = count = min(x[ic] + 1, L)
        if count < L:
            xn[im], xn[io] = x[im], 0.0
            return xn
        mem = x[im] if x[ic + 9] else initial()
        mem, theta, cond, ok = update(mem, xn[:L], xn[L:2 * L])
        xn[im] = mem
        xn[io] = (*theta, cond, ok) if ok or np.all(np.isfinite(theta)) else 0.0
        return xn

    def outfcn(t, x, u, params):
        return x[io]

    kwargs.setdefault("inputs", ["y", "u"])
    kwargs.setdefault("outputs", list(OE_OUTPUTS))
    states = ([f"y_win[{j}]" for j in range(L)] + [f"u_win[{j}]" for j in range(L)]
              + ["count", "ln_m", "ln_d", "ln_c", "ln_m_ok", "ln_d_ok", "ln_c_ok",
                 "sigma2", "failed", "started", "streak"] + list(OE_OUTPUTS))
    return ct.nlsys(updfcn, outfcn, dt=dt, name=name, states=states, **kwargs)


def estimate_output_error(t, u, y, *, nominal, L: int = 150, mu: float = 500.0,
                          kappa: float = 0.25, ratio: float = 10.0,
                          offset: bool = False) -> dict:
    """Estimate (m, d, c) offline, sample by sample (same kernel as the block).

    Parameters
    ----------
    t, u, y : array_like, shape (n,)
        Uniform time grid in s, input held over [t_k, t_{k+1}) in N, sensed
        position in m.
    nominal : sequence of 3 float
        Start values (m, d, c) of the first iteration.
    L, mu, kappa, ratio, offset
        As in `oe_estimator`.

    Returns
    -------
    dict of ndarray
        ``t, m_hat, d_hat, c_hat, cond, valid``; row k is the estimate
        tested on samples k-L+1 ... k (NaN before the first full window).
    """
    check_same_length(t=t, u=u, y=y)
    t = check_finite_array("t", t)
    u = check_finite_array("u", u)
    y = check_finite_array("y", y)
    dt = check_uniform_grid("t", t)
    L = check_integer("L", L, 10)
    if t.size < L:
        raise ValueError(f"data must have at least L = {L} samples; got {t.size}")
    nominal = [check_positive(f"{k}_nom", v)
               for k, v in zip("mdc", check_sequence("nominal", nominal, "mdc"))]
    update, initial = _tracker(dt, L, nominal, mu=mu, kappa=kappa, ratio=ratio,
                               offset=offset)
    out = np.full((t.size, 5), np.nan)
    mem = initial()
    for k in range(L - 1, t.size):
        mem, theta, cond, ok = update(mem, y[k - L + 1:k + 1], u[k - L + 1:k + 1])
        out[k] = (*theta, cond, ok)
    return {"t": t, "m_hat": out[:, 0], "d_hat": out[:, 1], "c_hat": out[:, 2],
            "cond": out[:, 3], "valid": out[:, 4]}
