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
log-parametrised problem goes flat).

Re-acquisition (`_tracker`): a run of valid fits that breaks means a jump
within the last few samples. Gauss-Newton from the old values on a window
that holds 1.5 periods converges to a wrong minimum once omega_0 moved by
more than ~15 %, so the fit restarts on the post-jump samples alone, from
a global start point (`oe_restart`: the ARX fit of that short window,
exact on noise-free data; a grid of omega_0 with the mass eliminated; the
anchor), and lets that window grow back to L. The start of a run is a
re-acquisition too (first fit after n_min = L/5 samples).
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
from ._fading import weighted_lstsq
from ._window import shift_in
from .arx import arx_regression, arx_to_physical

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
    z, X = _model_columns(log_theta, u, dt, offset)
    e = y - z
    G = X.T @ X
    return e - X @ np.linalg.solve(G, X.T @ e)


def _model_columns(log_theta, u, dt, offset):
    """Forced response z and the free-response columns X of a window.

    The model's response is ``z + X s`` over all initial states (and
    offsets) s; the columns of X are scaled to comparable norms.
    """
    m, d, c = (math.exp(v) for v in log_theta)
    Phi, Gamma = oscillator_zoh(m, d, c, dt)
    tr = Phi[0, 0] + Phi[1, 1]
    det = Phi[0, 0] * Phi[1, 1] - Phi[0, 1] * Phi[1, 0]
    a = [1.0, -tr, det]
    # x_j = [Phi^j]_0 s_0 + forced_j; [Phi^j]_0 from the AR impulse response h
    h = scipy.signal.lfilter([1.0], a, _impulse(u.size))
    f1 = h.copy()
    f1[1:] += (Phi[0, 0] - tr) * h[:-1]
    f2 = np.zeros_like(h)
    f2[1:] = h[:-1]  # times Phi[0, 1]: absorbed by the free coefficient
    z = scipy.signal.lfilter([0.0, Gamma[0], Phi[0, 1] * Gamma[1] - Phi[1, 1]
                              * Gamma[0]], a, u)
    cols = [f1, f2 * math.sqrt((f1 @ f1) / (f2 @ f2))]
    if offset:
        cols.append(np.full(u.size, math.sqrt((f1 @ f1) / u.size)))
    return z, np.column_stack(cols)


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
    new, rms, cond, _ = _gauss_newton(log_theta, y, u, dt, mu, h, offset,
                                      max_step, box)
    return new, rms, cond


def _gauss_newton(log_theta, y, u, dt, mu, h, offset, max_step, box):
    """`oe_step`, also returning the unit-noise standard errors of
    (ln omega_0, ln d) at the input point (inf where not identified)."""
    r0 = oe_residual(log_theta, y, u, dt, offset)
    J = np.empty((y.size, 3))
    for i in range(3):
        lt = log_theta.copy()
        lt[i] += h
        J[:, i] = (oe_residual(lt, y, u, dt, offset) - r0) / h
    scale = np.sqrt((J * J).sum(axis=0))
    rms = math.sqrt(float(r0 @ r0) / y.size)
    if not (np.all(scale > 0) and np.all(np.isfinite(scale))):
        return log_theta.copy(), rms, math.inf, np.full(2, math.inf)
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
    # covariance of ln theta per unit noise variance: (J^T J)^-1
    with np.errstate(divide="ignore", invalid="ignore"):
        w = (Vt @ (_SE_DIRECTIONS / scale).T) / s[:, None]
        se = np.sqrt((w * w).sum(axis=0))
    return new, rms, cond, np.where(np.isfinite(se), se, math.inf)


#: ln omega_0 = (ln c - ln m) / 2 and ln d as combinations of (ln m, ln d, ln c)
_SE_DIRECTIONS = np.array([[-0.5, 0.0, 0.5], [0.0, 1.0, 0.0]])

#: Re-acquisition after a failed fit (a parameter jump): a fit on the post-jump
#: samples only is accepted once its standard errors of omega_0 and d are below
#: these (a fifth of the 1 % / 5 % settling bands: the reported estimate
#: is then inside the band with a margin of 5 standard errors). Noise-free
#: data pass at once.
SE_W0_MAX, SE_D_MAX = 2e-3, 1e-2

#: A valid run broken by a window RMS above JUMP_RMS times the noise floor is
#: a jump (re-acquisition); a smaller misfit (noise, a small change) is
#: tracked on the full window. Under white noise a full window's RMS exceeds
#: 3 sigma with probability ~0 (chi-square with ~145 dof).
JUMP_RMS = 3.0


def oe_restart(log_theta, y, u, dt: float, *, offset: bool = False, box=None,
               candidates=(), span: float = 3.0, spacing: float = 0.05):
    """Global start point of the output-error fit on one window.

    Tried, and the one with the smallest residual returned: `log_theta`,
    the `candidates`, the ARX fit of the window ((4a) by least squares and
    the exact inverse of (5); exact on noise-free data of one model, so a
    start point that cannot be far off), and a grid of omega_0 over
    [omega_0 / span, omega_0 * span] at ratio spacing ``exp(spacing)`` with
    delta = d / 2m of `log_theta` and, per grid point, the mass that fits
    best (the response is linear in 1/m at fixed omega_0 and delta, and in
    the window's initial state: both are eliminated by least squares, so
    the grid is a search over omega_0 alone).

    Returns
    -------
    log_theta : ndarray, shape (3,)
        Best start point (inside `box` if given).
    rms : float
        Its RMS residual on the window.
    """
    trial = [np.asarray(log_theta, float)] + [np.asarray(c, float)
                                               for c in candidates]
    with np.errstate(all="ignore"):  # absurd data give no candidate, no warning
        A, b = arx_regression(y, u)
        theta, _ = weighted_lstsq(A, b, np.ones(b.size))
        p = np.asarray(arx_to_physical(theta, dt), float)
    if np.all(np.isfinite(p)) and np.all(p > 0):
        trial.append(np.log(p))
    lm, ld, lc = trial[0]
    l2delta = ld - lm  # ln(2 delta) = ln(d / m)
    for dw in np.arange(-math.log(span), math.log(span) + 1e-12, spacing):
        lw2 = lc - lm + 2 * dw  # ln omega_0**2 on the grid
        z, X = _model_columns((0.0, l2delta, lw2), u, dt, offset)  # m = 1
        coef = np.linalg.lstsq(np.column_stack([z, X]), y, rcond=None)[0]
        if coef[0] > 0:  # coef[0] = 1 / m
            lm_g = -math.log(coef[0])
            trial.append(np.array([lm_g, lm_g + l2delta, lm_g + lw2]))
    best, best_rms = trial[0], math.inf
    for lt in trial:
        if box is not None:
            lt = np.clip(lt, box[0], box[1])
        r = oe_residual(lt, y, u, dt, offset)
        rms = math.sqrt(float(r @ r) / y.size)
        if rms < best_rms:
            best, best_rms = lt, rms
    return best.copy(), best_rms


def _restart_due(n: int, n_min: int, L: int) -> bool:
    """True if a window of `n` samples in re-acquisition gets a global start:
    at n = n_min, 2 n_min, 4 n_min, ... < L - 1, at L - 1 (the last short
    window), and every L samples after that while the fit fails."""
    if n >= L - 1:  # the last short window, then every L samples
        return (n - L + 1) % L == 0
    while n_min < n:
        n_min *= 2
    return n == n_min


def _tracker(dt, L, nominal, *, mu, kappa, ratio, offset, n_min=None, L_max=None):
    """Per-sample update shared by block and offline path.

    Returns ``update(mem, y_window, u_window) -> (mem, theta, cond, valid)``
    and ``initial() -> mem``. `mem` holds the iterate, the last valid
    iterate (the anchor), the noise floor sigma2, `failed`, a flag set once
    an estimate was valid, the streak of valid samples and `n_win`. The
    windows hold the last L_max samples (zeros before the first sample).

    `failed` is the mode. 0: tracking, one Gauss-Newton step per sample on
    the last `n_win` samples, `n_win` growing from L to `L_max` while the
    fit stays valid (the steady state uses more information than the
    window that re-acquires). 1 ... L-1: re-acquiring, from the start or after a run
    of valid fits broke (a parameter jump at most `failed` samples ago): the
    fit runs on the last `failed` samples only (all after the jump), from a
    global start point (`oe_restart`) when that window is n_min, 2 n_min,
    4 n_min ... samples long, and its estimate is valid once it fits to the
    noise floor with standard errors of omega_0 and d below `SE_W0_MAX`,
    `SE_D_MAX` (so noise-free data are re-acquired within n_min samples,
    noisy ones once the window holds enough information); a noise-caused
    false alarm ends when the anchor fits the full window again. >= L: the
    full window, with a global start point every L samples while it fails.
    """
    lt_nom = np.log(np.asarray(nominal, float))
    box = (lt_nom - math.log(ratio), lt_nom + math.log(ratio))
    n_min = max(10, L // 5) if n_min is None else n_min
    L_max = L if L_max is None else L_max
    tol2 = (1 + kappa) ** 2

    def fit(lt, y, u, sigma2, anchored):
        power = float(y @ y) / y.size
        # damping scales with the noise-to-signal power ratio: noise-free
        # data identify every direction, noisy data only the strong ones
        damping = 1e-14
        if anchored and 0 < power < math.inf:
            damping = max(mu * sigma2 / power, 1e-14)
        new, rms, cond, se = _gauss_newton(lt, y, u, dt, damping, 1e-6, offset,
                                           0.2, box)
        # converged: the step is below 1 % or within the noise of the
        # estimate (3 standard errors of omega_0 and d)
        step = new - lt
        noise = 3 * math.sqrt(sigma2) * se if sigma2 > 0 else np.zeros(2)
        moved = max(abs(0.5 * (step[2] - step[0])) - noise[0],
                    abs(step[1]) - noise[1])
        converged = (math.isfinite(rms) and bool(np.all(np.isfinite(new)))
                     and moved <= 1e-2)
        return new, rms, (cond if math.isfinite(cond) else 0.0), se, converged

    def fits(rms, sigma2, y):
        # to the noise floor, and explaining most of the signal: a window
        # that does not excite the model (y = 0, noise alone) fits its floor
        power = float(y @ y) / y.size
        r2 = rms * rms
        return r2 <= tol2 * sigma2 and 0 < power and r2 <= 0.25 * power

    def track_floor(sigma2, rms, y, anchored):
        # noise floor: follows the residual down at once, up by at most a
        # factor e per 5 L samples (a mismatch lasts about L samples)
        r2 = rms * rms
        if anchored or sigma2 > 0:
            r2 = min(r2, sigma2 * (1.0 + 1.0 / (5 * L)))
        return max(r2, 1e-18 * float(y @ y) / y.size)

    def update(mem, yw, uw):
        lt, lt_ok = mem[0:3].copy(), mem[3:6].copy()
        sigma2, failed, anchored, streak = mem[6], int(mem[7]), mem[8] > 0, mem[9]
        n_win = int(mem[10])
        reacquiring = 0 < failed < L
        n = n_win if failed == 0 else L
        if reacquiring:
            if anchored:
                # a false alarm (noise) ends when the anchor fits the window
                _, rms, cond, _, _ = fit(lt_ok, yw[-L:], uw[-L:], sigma2, True)
                if fits(rms, sigma2, yw[-L:]):
                    mem = np.concatenate([lt_ok, lt_ok, [sigma2, 0, 1, streak + 1, L]])
                    return mem, np.exp(lt_ok), cond, 1.0
            n = failed
            if n < n_min:  # too few samples since the jump (or the start)
                mem = np.concatenate([lt, lt_ok, [sigma2, failed + 1, anchored, 0, L]])
                return mem, (np.exp(lt_ok) if anchored else np.zeros(3)), 0.0, 0.0
        y, u = yw[-n:], uw[-n:]
        if failed and _restart_due(n if failed < L else failed, n_min, L):
            lt, _ = oe_restart(lt, y, u, dt, offset=offset, box=box,
                               candidates=(lt_ok,))
        new, rms, cond, se, ok = fit(lt, y, u, sigma2, anchored)
        if not reacquiring or not anchored:
            sigma2 = track_floor(sigma2, rms, y, anchored)
        ok = ok and fits(rms, sigma2, y)
        if reacquiring:
            sigma = math.sqrt(sigma2)
            ok = ok and se[0] * sigma <= SE_W0_MAX and se[1] * sigma <= SE_D_MAX
        streak = streak + 1 if ok else 0.0
        if ok:
            lt_ok, anchored = lt.copy(), True
        if reacquiring:
            # the post-jump window grows; at L samples tracking resumes
            failed += 1
            if failed == L and ok:
                failed = 0
        elif ok:
            # tracking: the window keeps growing up to L_max (more
            # information in steady state; a jump restarts it short)
            n_win = min(n_win + 1, L_max) if failed == 0 else L
            failed = 0
        elif failed:
            failed += 1
        elif mem[9] >= L // 2 and rms * rms > JUMP_RMS ** 2 * sigma2:
            # a run of valid fits (a single pass while converging is no
            # anchor) broken by a misfit well above the noise: a jump
            failed, n_win = 1, L
        elif mem[9] < L // 2:
            failed, n_win = L, L
        if not np.all(np.isfinite(new)):
            new = lt_ok.copy()
        mem = np.concatenate([new, lt_ok, [sigma2, failed, anchored, streak, n_win]])
        return mem, np.exp(lt), cond, float(ok)

    def initial():
        # the start is a re-acquisition without anchor: fits from n_min samples
        return np.concatenate([lt_nom, lt_nom, [0.0, 1.0, 0.0, 0.0, L]])

    return update, initial


def _window_max(L: int, L_max) -> int:
    """Validated longest window: `L_max` (>= L), or 2 L if None."""
    if L_max is None:
        return 2 * L
    L_max = check_integer("L_max", L_max, L)
    return L_max


def oe_estimator(dt: float, nominal, *, L: int = 150, mu: float = 500.0,
                 kappa: float = 0.25, ratio: float = 10.0, offset: bool = False,
                 L_max: int | None = None,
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
        Window length in samples (>= 10): the window after a jump grows
        back to L before tracking resumes.
    L_max : int, optional
        Longest window (>= L; default 2 L): while the fit stays valid the
        window keeps growing up to L_max, so the steady state uses more
        information than the window that re-acquires (a jump restarts it).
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
    Lb = _window_max(L, L_max)
    update, initial = _tracker(dt, L, nominal, mu=mu, kappa=kappa, ratio=ratio,
                               offset=offset, L_max=Lb)
    ic = 2 * Lb
    im = slice(ic + 1, ic + 12)
    io = slice(ic + 12, ic + 17)

    def updfcn(t, x, u, params):
        xn = np.empty_like(x)
        shift_in(x, xn, Lb, u[0], u[1])
        xn[ic] = min(x[ic] + 1, Lb)  # samples in the window
        mem = x[im] if x[ic] else initial()
        mem, theta, cond, ok = update(mem, xn[:Lb], xn[Lb:2 * Lb])
        xn[im] = mem
        xn[io] = (*theta, cond, ok) if np.all(np.isfinite(theta)) else 0.0
        return xn

    def outfcn(t, x, u, params):
        return x[io]

    kwargs.setdefault("inputs", ["y", "u"])
    kwargs.setdefault("outputs", list(OE_OUTPUTS))
    states = ([f"y_win[{j}]" for j in range(Lb)] + [f"u_win[{j}]" for j in range(Lb)]
              + ["count", "ln_m", "ln_d", "ln_c", "ln_m_ok", "ln_d_ok", "ln_c_ok",
                 "sigma2", "failed", "anchored", "streak", "n_win"]
              + list(OE_OUTPUTS))
    return ct.nlsys(updfcn, outfcn, dt=dt, name=name, states=states, **kwargs)


def estimate_output_error(t, u, y, *, nominal, L: int = 150, mu: float = 500.0,
                          kappa: float = 0.25, ratio: float = 10.0,
                          offset: bool = False, L_max: int | None = None) -> dict:
    """Estimate (m, d, c) offline, sample by sample (same kernel as the block).

    Parameters
    ----------
    t, u, y : array_like, shape (n,)
        Uniform time grid in s, input held over [t_k, t_{k+1}) in N, sensed
        position in m.
    nominal : sequence of 3 float
        Start values (m, d, c) of the first iteration.
    L, mu, kappa, ratio, offset, L_max
        As in `oe_estimator`.

    Returns
    -------
    dict of ndarray
        ``t, m_hat, d_hat, c_hat, cond, valid``; row k is the estimate
        tested on samples k-L+1 ... k (fewer while re-acquiring, see
        `_tracker`; NaN before the first fit, after n_min samples).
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
    Lb = _window_max(L, L_max)
    update, initial = _tracker(dt, L, nominal, mu=mu, kappa=kappa, ratio=ratio,
                               offset=offset, L_max=Lb)
    out = np.full((t.size, 5), np.nan)
    mem = initial()
    yp, up = np.r_[np.zeros(Lb - 1), y], np.r_[np.zeros(Lb - 1), u]  # as the block
    for k in range(t.size):
        mem, theta, cond, ok = update(mem, yp[k:k + Lb], up[k:k + Lb])
        if np.any(theta):
            out[k] = (*theta, cond, ok)
    return {"t": t, "m_hat": out[:, 0], "d_hat": out[:, 1], "c_hat": out[:, 2],
            "cond": out[:, 3], "valid": out[:, 4]}
