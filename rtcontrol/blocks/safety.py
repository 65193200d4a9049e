"""Safety logic between estimator and observer/controller (Section 3.4).

Per sample, a candidate estimate (m_hat, d_hat, c_hat) is *trusted* when

1. the estimator flags it valid and it is *plausible* (`plausible`): finite,
   within a factor `trust_ratio` of the nominal values, and an underdamped
   oscillator (d**2 < 4 m c; the loop tracks a resonance), and
2. its energy balance over the last `N_energy` samples is consistent
   (`energy_residual` <= `energy_tol`) **or** it explains that window
   better than the values currently trusted.

Rule 2's second half is our decision: the paper's "if the fluctuations of
energy are too high, the controller continues with previous values", read
literally, can lock the loop on stale values after a parameter step (the
old values then fail the balance for ever); comparing with the held values
lets a correct new estimate in as soon as it is better.

Trusted values pass a Chebyshev type-I low-pass filter (normalised to unit
DC gain: an even-order Chebyshev-I has DC gain 10**(-ripple/20)); a rejected
candidate feeds the last trusted value instead, and `held` is 1.0. The
filter runs on relative deviations from the nominal parameters, so the zero
state means "at nominal, nothing trusted yet". A filtered value set that is
not plausible (filter overshoot on a large jump can leave the underdamped
region) is replaced by the trusted values themselves: nothing NaN, inf,
non-positive or overdamped leaves this block.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import NamedTuple

import control as ct
import numpy as np
import scipy.signal

from .._jit import jit, jit_inline
from .._validation import (
    MAX_FILTER_ORDER,
    MAX_RIPPLE_DB,
    MIN_RIPPLE_DB,
    check_integer,
    check_open_interval,
    check_positive,
)

__all__ = [
    "EnergyPlan",
    "HoldSettings",
    "RatePlan",
    "chebyshev_lowpass",
    "energy_hold_update",
    "energy_residual",
    "plausible",
    "rate_hold_update",
    "rate_limited_filter",
    "rate_ok",
    "safety_filter",
    "sos_step",
    "tracked_se",
]


def chebyshev_lowpass(order: int = 2, ripple: float = 0.5,
                      cutoff: float = 0.075) -> np.ndarray:
    """Return second-order sections of a unit-DC-gain Chebyshev-I low-pass.

    Parameters
    ----------
    order : int
        Filter order.
    ripple : float
        Pass-band ripple in dB.
    cutoff : float
        Cut-off as a fraction of the Nyquist frequency, in (0, 1).
    """
    check_integer("filter_order", order, 1, MAX_FILTER_ORDER)
    check_positive("ripple", ripple, MAX_RIPPLE_DB, "dB", MIN_RIPPLE_DB)
    check_open_interval("cutoff", cutoff, 0, 1)
    sos = scipy.signal.cheby1(order, ripple, cutoff, output="sos")
    dc = np.prod(sos[:, :3].sum(axis=1) / sos[:, 3:].sum(axis=1))
    sos[0, :3] /= dc
    return sos


@jit
def _sos_flat(sos, z, x):
    """`sos_step` on a flat state ``z`` (layout (n_sections, 2, n_channels))."""
    ns, nc = sos.shape[0], x.shape[0]
    zn = np.empty_like(z)
    y = np.empty(nc)
    for ch in range(nc):
        xc = x[ch]
        for s in range(ns):
            b0, b1, b2, a1, a2 = sos[s, 0], sos[s, 1], sos[s, 2], sos[s, 4], sos[s, 5]
            i0, i1 = (2 * s) * nc + ch, (2 * s + 1) * nc + ch
            yc = b0 * xc + z[i0]
            zn[i0] = b1 * xc - a1 * yc + z[i1]
            zn[i1] = b2 * xc - a2 * yc
            xc = yc
        y[ch] = xc
    return y, zn


@jit
def _sos_rest(sos, x):
    """The flat state of `_sos_flat` at rest under the constant input `x`
    (each section at its DC response: the next output is the DC gain times
    x, which `chebyshev_lowpass` makes 1)."""
    ns, nc = sos.shape[0], x.shape[0]
    z = np.empty(2 * ns * nc)
    for ch in range(nc):
        xc = x[ch]
        for s in range(ns):
            b0, b1, b2, a1, a2 = sos[s, 0], sos[s, 1], sos[s, 2], sos[s, 4], sos[s, 5]
            yc = xc * (b0 + b1 + b2) / (1.0 + a1 + a2)
            z[(2 * s) * nc + ch] = yc - b0 * xc
            z[(2 * s + 1) * nc + ch] = b2 * xc - a2 * yc
            xc = yc
    return z


def sos_step(sos, zi, x):
    """Filter one sample through second-order sections (transposed DF-II).

    Same recursion as `scipy.signal.sosfilt`; works on vectors of channels.

    Parameters
    ----------
    sos : ndarray, shape (n_sections, 6)
    zi : ndarray, shape (n_sections, 2, n_channels)
    x : ndarray, shape (n_channels,)

    Returns
    -------
    y : ndarray, shape (n_channels,)
    zi_new : ndarray, shape (n_sections, 2, n_channels)
    """
    zi = np.asarray(zi, float)
    x = np.atleast_1d(np.asarray(x, float))
    y, zn = _sos_flat(np.ascontiguousarray(sos, float), zi.ravel(), x)
    return y, zn.reshape(zi.shape)


@jit
def energy_residual(y, u, m: float, d: float, c: float, dt: float) -> float:
    """Relative energy-balance residual of (m, d, c) on a window of samples.

    Parameters
    ----------
    y, u : ndarray, shape (W + 1,)
        Sensed positions and held inputs, oldest first.
    m, d, c : float
        Candidate parameters.
    dt : float
        Sample time in s.

    Returns
    -------
    rho : float
        ``max_j |E(j) - E(j0) - W_in(j0, j) + W_diss(j0, j)| / mean(E)`` over
        j = j0 + 1 ... W-1, j0 = 1: the balance checked on every prefix of the
        window, so a wrong m shows wherever the kinetic energy changes inside
        the window (a check at the two ends only is blind when v is about
        the same there). E = m v**2/2 + c x**2/2 (v by central differences),
        input work W_in = sum u_j (y_{j+1} - y_j) (exact for a held input),
        dissipation W_diss = d sum (y_{j+1} - y_j)**2 / dt. About
        (omega_0 dt)**2 for the true parameters on noise-free data; inf if
        the window holds no energy. A window with a lost sample (y NaN) is
        checked on its samples after the last one lost (inf if fewer than
        4: no verdict, the trusted values are held).

    Notes
    -----
    Explicit loops (sequential sums) so that the compiled and the
    interpreted kernel agree (see `rtcontrol._jit`).
    """
    start = 0
    for i in range(y.shape[0]):
        if math.isnan(y[i]):
            start = i + 1
    if start:
        y, u = y[start:], u[start:]
        if y.shape[0] < 4:
            return math.inf
    nv = y.shape[0] - 2  # velocities at j = 1 ... W-1
    if nv < 1:
        return math.inf
    E = np.empty(nv)
    total = 0.0
    for i in range(nv):
        v = (y[i + 2] - y[i]) / (2.0 * dt)
        E[i] = 0.5 * m * v * v + 0.5 * c * (y[i + 1] * y[i + 1])
        total += E[i]
    scale = total / nv
    if not scale > 0:
        return math.inf
    balance, worst = 0.0, 0.0
    for i in range(1, nv):
        dy = y[i + 1] - y[i]
        balance += u[i] * dy - d * dy * dy / dt  # W_in - W_diss
        gap = abs(E[i] - E[0] - balance)
        if gap != gap:  # NaN, as numpy's max would give
            return math.nan
        worst = max(worst, gap)
    return worst / scale


@jit
def _plausible(p, p_nom, ratio: float) -> bool:
    for i in range(p.shape[0]):
        if not (p_nom[i] / ratio <= p[i] <= p_nom[i] * ratio):  # False for NaN
            return False
    return p[1] * p[1] < 4.0 * p[0] * p[2]


def plausible(p, p_nom, ratio: float) -> bool:
    """Return True if (m, d, c) = `p` is a usable oscillator estimate.

    Finite, within ``[p_nom / ratio, p_nom * ratio]`` elementwise, and
    underdamped (d**2 < 4 m c).
    """
    return bool(_plausible(np.asarray(p, float), np.asarray(p_nom, float),
                           float(ratio)))


@jit
def _rate_ok(cand, trusted, rate_max: float, dt: float, since: float) -> bool:
    bound = rate_max * dt * since
    for i in range(cand.shape[0]):
        if not abs(cand[i] - trusted[i]) <= bound:
            return False
    return True


def rate_ok(cand, trusted, rate_max, dt: float, since: int) -> bool:
    """Return True if every abs(cand - trusted) <= rate_max * dt * since.

    `since` is the number of samples since `trusted` was accepted, so that
    after a hold the bound grows with the time the estimate had to move.
    """
    return bool(_rate_ok(np.atleast_1d(np.asarray(cand, float)),
                         np.atleast_1d(np.asarray(trusted, float)),
                         float(rate_max), float(dt), float(since)))


@jit
def _bounded(p, limit: float) -> bool:
    for i in range(p.shape[0]):
        if not abs(p[i]) <= limit:  # False for NaN
            return False
    return True


ENERGY, RATE = 0, 1  # trust rules (`energy_hold_update`, `rate_hold_update`)


def rule_inputs(rule: int, names, se_names=()) -> list:
    """The inputs of a safety block: y, u, the raw estimates ``<p>_hat``,
    ``cond`` (the rate rule's conditioning test), ``valid``, then the
    standard errors ``<q>_se`` it tests against ``se_max``."""
    cond = ["cond"] if rule == RATE else []
    return (["y", "u", *[f"{k}_hat" for k in names], *cond, "valid"]
            + [f"{q}_se" for q in se_names])


@jit
def tracked_se(cand, se) -> float:
    """Largest relative standard error of the quantities the loop tracks.

    Linear loop (`cand` = m, d, c; `se` = m_se, d_se, c_se, w0_se): those of
    omega_0 = sqrt(c/m) and d, which steady resonance identifies (Section
    5.1; m and c alone are not, and their errors are large by nature);
    Duffing loop (a2, a3 and their errors): both. inf if not finite (no
    estimate, an unbounded error).
    """
    worst = 0.0
    if cand.shape[0] == 3:
        ratio = cand[2] / cand[0] if cand[0] != 0 else 0.0
        rel0 = se[3] / math.sqrt(ratio) if ratio > 0 else math.inf
        worst = max(rel0, se[1] / abs(cand[1]) if cand[1] != 0 else math.inf)
    else:
        for i in range(cand.shape[0]):
            rel = se[i] / abs(cand[i]) if cand[i] != 0 else math.inf
            worst = max(worst, rel)
    return worst if math.isfinite(worst) else math.inf


class EnergyPlan(NamedTuple):
    """What `energy_hold_update` needs (`safety_filter`, the linear loop):
    nominal parameters and their scale, the low-pass sections, the energy
    window of L samples, its tolerance, the plausibility ratio, the
    standard-error bound (inf: none) and dt."""

    p_nom: np.ndarray
    scale: np.ndarray
    sos: np.ndarray
    L: int
    energy_tol: float
    ratio: float
    se_max: float
    dt: float


class RatePlan(NamedTuple):
    """What `rate_hold_update` needs (`rate_limited_filter`, the Duffing
    loop): nominal parameters and their scale, the low-pass sections, the
    bound on abs(p), the critical rate, the conditioning bound, the
    standard-error bound (inf: none), dt, and the hold (in samples) after
    which an accepted candidate restarts the low-pass at itself (inf:
    never)."""

    p_nom: np.ndarray
    scale: np.ndarray
    sos: np.ndarray
    limit: float
    rate_max: float
    cond_max: float
    se_max: float
    dt: float
    restart: float = math.inf


@jit_inline
def _hold_shift(x, yk: float, uk: float, L: int):
    """The shared start of both safety updates: a copy of the state with
    the windows of y and u shifted by one sample (L > 0) and the sample
    count advanced. State layout: see `_hold_filter`."""
    ic = 2 * L  # count, since, any accepted
    xn = x.copy()
    if L > 0:  # shift registers of y and u, oldest first
        xn[0:L - 1] = x[1:L]
        xn[L - 1] = yk
        xn[L:2 * L - 1] = x[L + 1:2 * L]
        xn[2 * L - 1] = uk
    xn[ic] = min(x[ic] + 1.0, float(max(L, 1)))
    return xn


@jit_inline
def _hold_filter_step(x, xn, cand, ok: bool, trusted, L: int, p_nom, scale, sos,
                      restart: bool):
    """The shared end: take the candidate if `ok` (else keep `trusted`),
    low-pass the trusted values (in `xn`); returns the filtered values p_f
    (the caller checks them, `_hold_write`) and the trusted ones. With
    `restart` an accepted candidate restarts the low-pass at rest at itself
    (`_sos_rest`): after a long hold the filter would only delay the jump."""
    n_p, ns = cand.shape[0], sos.shape[0]
    ic = 2 * L
    iz = ic + 3
    it = iz + 2 * ns * n_p
    since = x[ic + 1] + 1.0
    if ok:
        trusted, since = cand.copy(), 0.0
        xn[ic + 2] = 1.0
    xn[ic + 1] = since
    e_in = (trusted - p_nom) / scale
    z = _sos_rest(sos, e_in) if ok and restart else x[iz:it]
    e_f, zn = _sos_flat(sos, z, e_in)
    xn[iz:it] = zn
    xn[it:it + n_p] = e_in
    return p_nom + scale * e_f, trusted


@jit_inline
def _hold_write(xn, p_f, trusted, fine: bool, ok: bool, p_nom, scale) -> None:
    """Store the filtered values (the trusted ones where not `fine`) and
    the held flag."""
    n_p = p_f.shape[0]
    io = xn.shape[0] - n_p - 1
    if not fine:
        p_f = trusted
    xn[io:io + n_p] = (p_f - p_nom) / scale
    xn[io + n_p] = 1.0 if ok else 0.0


@jit
def energy_hold_update(x, yk: float, uk: float, cand, valid: float, se_rel: float,
                       plan):
    """Update kernel of `safety_filter` (`plan`: an `EnergyPlan`).

    Trusts a valid, `plausible` candidate whose relative standard error
    `se_rel` (`tracked_se`) is at most ``se_max`` and whose energy residual on
    the window of L samples is <= ``energy_tol`` or below that of the
    trusted values; otherwise the trusted values are held. The filtered
    values must be plausible. State layout: see `_hold_filter`.
    """
    L, p_nom, scale = plan.L, plan.p_nom, plan.scale
    n_p, ns = cand.shape[0], plan.sos.shape[0]
    xn = _hold_shift(x, yk, uk, L)
    it = 2 * L + 3 + 2 * ns * n_p
    trusted = p_nom + scale * x[it:it + n_p]
    ok = False
    if xn[2 * L] >= L and se_rel <= plan.se_max:
        if valid != 0 and _plausible(cand, p_nom, plan.ratio):
            yw, uw = xn[:L], xn[L:2 * L]
            rho = energy_residual(yw, uw, cand[0], cand[1], cand[2], plan.dt)
            ok = rho <= plan.energy_tol or rho < energy_residual(
                yw, uw, trusted[0], trusted[1], trusted[2], plan.dt)
    p_f, trusted = _hold_filter_step(x, xn, cand, ok, trusted, L, p_nom, scale, plan.sos,
                                     False)
    _hold_write(xn, p_f, trusted, _plausible(p_f, p_nom, plan.ratio), ok, p_nom, scale)
    return xn


@jit
def rate_hold_update(x, yk: float, uk: float, cand, valid: float, cond: float,
                     se_rel: float, plan):
    """Update kernel of `rate_limited_filter` (`plan`: a `RatePlan`; no
    window).

    Trusts a valid candidate with relative standard error `se_rel` at most
    ``se_max``, 0 < cond <= ``cond_max``, all abs(p) <= ``limit`` and, after
    the first, a rate within ``rate_max``; otherwise the trusted values are
    held. The filtered values must be bounded.
    """
    p_nom, scale = plan.p_nom, plan.scale
    n_p, ns = cand.shape[0], plan.sos.shape[0]
    xn = _hold_shift(x, yk, uk, 0)
    it = 3 + 2 * ns * n_p
    trusted = p_nom + scale * x[it:it + n_p]
    since, first = x[1] + 1.0, x[2] == 0
    ok = False
    if se_rel <= plan.se_max:
        if valid != 0 and 0 < cond <= plan.cond_max and _bounded(cand, plan.limit):
            ok = first or _rate_ok(cand, trusted, plan.rate_max, plan.dt, since)
    p_f, trusted = _hold_filter_step(x, xn, cand, ok, trusted, 0, p_nom, scale,
                                     plan.sos, ok and since >= plan.restart)
    _hold_write(xn, p_f, trusted, _bounded(p_f, plan.limit), ok, p_nom, scale)
    return xn


@jit
def hold_output(x, n_p: int, p_nom, scale):
    """Output kernel of the safety blocks: (p_f..., held) from the state."""
    io = x.shape[0] - n_p - 1
    out = x[io:].copy()
    out[:n_p] = p_nom + scale * out[:n_p]
    out[n_p] = 1.0 - out[n_p]
    return out


def _hold_state_labels(names, L: int, ns: int) -> list:
    """State names of a safety block: windows of L samples, counters, the
    filter's ns sections per parameter, trusted and filtered values."""
    return ([f"y_win[{j}]" for j in range(L)] + [f"u_win[{j}]" for j in range(L)]
            + ["count", "since", "accepted"]
            + [f"z[{j}]" for j in range(2 * ns * len(names))]
            + [f"{k}_trusted_rel" for k in names]
            + [f"{k}_f_rel" for k in names] + ["fresh"])


def _hold_filter(dt, names, p_nom, sos, window, rule, settings, *, inputs,
                 params, name, kwargs, se_names=(), restart=math.inf):
    """Shared block around the rule's kernel (`energy_hold_update` or
    `rate_hold_update`): windows, trust, hold, `held` flag.

    `settings(params)` gives the rule's run-time settings: (energy_tol,
    ratio, se_max) or (limit, rate_max, cond_max, se_max), the rest of its
    plan (`EnergyPlan`, `RatePlan`). The filter runs on e = (p - p_nom) / scale, scale =
    abs(p_nom) or 1 where p_nom is 0, so the zero state means "at nominal".
    With `se_names` the block also reads those standard errors (inputs
    ``f'{q}_se'``, last) for the `se_max` test.
    """
    n_p, ns, W = len(names), sos.shape[0], window
    scale = np.where(p_nom != 0, np.abs(p_nom), 1.0)
    L = W + 1 if W else 0
    sos = np.ascontiguousarray(sos, float)

    n_se = len(se_names)
    i_valid = list(inputs).index("valid")  # the rule's inputs by name
    i_cond = list(inputs).index("cond") if "cond" in inputs else None

    def updfcn(t, x, u, params):
        cand = np.array(u[2:2 + n_p], float)
        valid = float(u[i_valid])
        se_rel = tracked_se(cand, np.array(u[len(u) - n_se:], float)) if n_se else 0.0
        x, y, uk = np.asarray(x, float), float(u[0]), float(u[1])
        if rule == ENERGY:
            plan = EnergyPlan(p_nom, scale, sos, L, *settings(params), dt)
            return energy_hold_update(x, y, uk, cand, valid, se_rel, plan)
        plan = RatePlan(p_nom, scale, sos, *settings(params), dt, restart)
        return rate_hold_update(x, y, uk, cand, valid, float(u[i_cond]), se_rel, plan)

    def outfcn(t, x, u, params):
        return hold_output(np.asarray(x, float), n_p, p_nom, scale)

    kwargs.setdefault("inputs", list(inputs) + [f"{q}_se" for q in se_names])
    kwargs.setdefault("outputs", [f"{k}_f" for k in names] + ["held"])  # output_labels
    return ct.nlsys(updfcn, outfcn, dt=dt, name=name,
                    states=_hold_state_labels(names, L, ns),
                    params=params, **kwargs)


def safety_filter(
    dt: float,
    nominal: dict,
    *,
    cutoff: float = 0.075,
    ripple: float = 0.5,
    filter_order: int = 2,
    energy_tol: float = 0.05,
    N_energy: int = 25,
    trust_ratio: float = 10.0,
    se_max: float | None = None,
    name: str = "safety",
    **kwargs,
) -> ct.NonlinearIOSystem:
    """Create the linear loop's safety block: trust check, hold, low-pass.

    Parameters
    ----------
    dt : float
        Sample time in s; must be positive.
    nominal : dict
        Nominal ``{'m': ..., 'd': ..., 'c': ...}`` (positive), used until the
        first trusted estimate.
    cutoff, ripple, filter_order
        Chebyshev type-I low-pass, see `chebyshev_lowpass` (defaults: 0.075
        of Nyquist, 0.5 dB, order 2).
    energy_tol : float, optional
        Largest relative energy-balance residual of a trusted estimate.
        A ``params`` key.
    N_energy : int, optional
        Window of the energy check in samples (>= 4).
    trust_ratio : float, optional
        Estimates outside a factor `trust_ratio` (> 1) of the nominal values
        are not trusted (an outlier guard, not a tuning knob).
    se_max : float, optional
        Largest relative standard error of omega_0 and d of a trusted
        estimate (`tracked_se`); the block then also reads ``m_se, d_se,
        c_se, w0_se``. None: no such test.
    name : str, optional
        System name, used in specs such as ``'safety.held'``.
    **kwargs
        Passed to `control.nlsys`.

    Returns
    -------
    safety : `control.NonlinearIOSystem`
        Discrete-time system, inputs ``['y', 'u', 'm_hat', 'd_hat', 'c_hat',
        'valid']`` (and the standard errors with `se_max`), outputs ``['m_f',
        'd_f', 'c_f', 'held']``. Outputs lag the inputs by one sample (they
        are read from the state).

    Raises
    ------
    ValueError
        On non-positive `dt`, nominal values or `energy_tol`, a `cutoff`
        outside (0, 1), `N_energy` < 4 or `trust_ratio` <= 1.
    """
    dt = check_positive("dt", dt)
    missing = [k for k in "mdc" if k not in nominal]
    if missing:
        raise ValueError(f"nominal must give m, d and c; missing {', '.join(missing)}")
    p_nom = np.array([check_positive(f"{k}_nom", nominal[k]) for k in "mdc"])
    if not p_nom[1] ** 2 < 4 * p_nom[0] * p_nom[2]:
        raise ValueError(
            "nominal (m, d, c) must be an underdamped oscillator, d**2 < 4 m c; "
            f"got m={p_nom[0]:g}, d={p_nom[1]:g}, c={p_nom[2]:g}")
    check_positive("energy_tol", energy_tol)
    W = check_integer("N_energy", N_energy, 4)
    ratio = check_positive("trust_ratio", trust_ratio)
    if ratio <= 1:
        raise ValueError(f"trust_ratio must be > 1; got trust_ratio={trust_ratio!r}")
    sos = chebyshev_lowpass(filter_order, ripple, cutoff)
    se_limit = _se_limit(se_max)

    def settings(params):
        return float(params["energy_tol"]), ratio, se_limit

    return _hold_filter(
        dt, ("m", "d", "c"), p_nom, sos, W, ENERGY, settings,
        inputs=rule_inputs(ENERGY, ("m", "d", "c")),
        params={"energy_tol": energy_tol}, name=name, kwargs=kwargs,
        se_names=("m", "d", "c", "w0") if se_max is not None else ())


def _se_limit(se_max) -> float:
    """`se_max` as the hold kernels take it (None: inf, no test)."""
    return math.inf if se_max is None else check_positive("se_max", se_max)


def rate_limited_filter(
    dt: float,
    names,
    *,
    nominal: dict | None = None,
    rate_max: float = 1.0,
    cond_max: float = 1e6,
    limit: float = math.inf,
    cutoff: float = 0.075,
    ripple: float = 0.5,
    filter_order: int = 2,
    se_max: float | None = None,
    restart: float = math.inf,
    name: str = "safety",
    **kwargs,
) -> ct.NonlinearIOSystem:
    """Create the Duffing loop's safety block (Sections 4.1, 4.2, 5.1).

    A candidate is trusted when the estimator flags it valid, its condition
    number is at most `cond_max` and it is finite; after the first trusted
    estimate (estimates start at `nominal`, zero by default), also when it
    moved at most `rate_max` per time unit from the trusted values (the
    paper's critical rate of change). Trusted values pass the Chebyshev
    low-pass; otherwise the last trusted values are held.

    Parameters
    ----------
    dt : float
        Sample time; must be positive.
    names : sequence of str
        Parameter names; inputs ``[f'{n}_hat' ...]``, outputs ``[f'{n}_f' ...]``.
    nominal : dict, optional
        Values used until the first trusted estimate (default 0).
    rate_max : float, optional
        Critical rate of change per unit time (``params`` key).
    cond_max : float, optional
        Largest accepted condition number (``params`` key).
    limit : float, optional
        Largest accepted magnitude of any estimate (an outlier guard that
        also applies to the first estimate; the Duffing loop uses the weak
        nonlinearity bound eps abs(a) x0**2 <= 1/2).
    cutoff, ripple, filter_order
        Chebyshev type-I low-pass, see `chebyshev_lowpass`.
    se_max : float, optional
        Largest relative standard error of a trusted estimate (`tracked_se`);
        the block then also reads ``[f'{n}_se']``. None: no such test.
    restart : float, optional
        A candidate trusted after a hold of at least this many samples
        restarts the low-pass at itself (inf: never): after the estimator
        held a window across a parameter step as a misfit, the filter would
        only delay the new value.
    name : str, optional
        System name.
    **kwargs
        Passed to `control.nlsys`.

    Returns
    -------
    safety : `control.NonlinearIOSystem`
        Inputs ``['y', 'u', *[f'{n}_hat'], 'cond', 'valid']`` (and
        ``[f'{n}_se']`` with `se_max`), outputs ``[*[f'{n}_f'], 'held']``.
    """
    dt = check_positive("dt", dt)
    names = tuple(names)
    nominal = {} if nominal is None else nominal
    unknown = sorted(set(nominal) - set(names))
    if unknown:
        raise ValueError(f"nominal has unknown parameter(s) {', '.join(unknown)}; "
                         f"the parameters are {', '.join(names)}")
    p_nom = np.array([float(nominal.get(k, 0.0)) for k in names])
    check_positive("rate_max", rate_max)
    check_positive("cond_max", cond_max)
    limit = check_positive("limit", limit) if math.isfinite(limit) else math.inf
    sos = chebyshev_lowpass(filter_order, ripple, cutoff)
    se_limit = _se_limit(se_max)

    def settings(params):
        return limit, float(params["rate_max"]), float(params["cond_max"]), se_limit

    return _hold_filter(
        dt, names, p_nom, sos, 0, RATE, settings,
        inputs=rule_inputs(RATE, names),
        params={"rate_max": rate_max, "cond_max": cond_max}, name=name,
        kwargs=kwargs, se_names=names if se_max is not None else (),
        restart=float(restart))


@dataclass(frozen=True)
class HoldSettings:
    """Settings of a safety block (`safety_filter` or `rate_limited_filter`)
    and the arguments of its kernels (`energy_hold_update` or `rate_hold_update`, `hold_output`).

    Build with `energy_rule` (linear loop) or `rate_rule` (Duffing loop).
    """

    dt: float
    names: tuple
    nominal: tuple
    rule: int
    cutoff: float
    ripple: float
    filter_order: int
    energy_tol: float
    N_energy: int
    trust_ratio: float
    rate_max: float
    cond_max: float
    limit: float
    se_max: float | None = None
    restart: float = math.inf

    #: State slots that hold the sensed position's window: NaN there marks a
    #: lost sample (`rtcontrol.loops.checkpoint`), anywhere else no number is.
    lost_slots = ("y_win",)

    @classmethod
    def energy_rule(cls, s) -> "HoldSettings":
        """The linear loop's block (plausibility, energy balance) of scenario `s`."""
        nom = s.nominal
        # the rate rule's settings at values that never reject
        return cls(s.dt, ("m", "d", "c"), tuple(float(nom[k]) for k in "mdc"),
                   ENERGY, cutoff=s.cutoff, ripple=s.ripple,
                   filter_order=s.filter_order, energy_tol=s.energy_tol,
                   N_energy=s.N_energy, trust_ratio=s.trust_ratio, rate_max=1.0,
                   cond_max=1.0, limit=math.inf, se_max=s.se_max)

    @classmethod
    def rate_rule(cls, s) -> "HoldSettings":
        """The Duffing loop's block (conditioning, critical rate, bound)."""
        names = tuple(s.parameters)
        # no energy window; the energy rule's settings unused
        # the GLS window fit holds a window across a step as a misfit
        # (`rtcontrol.estimators._window_fit.WINDOW_CHI2_MAX`): the value
        # trusted after such a hold (a window's length or more) restarts the
        # low-pass, which would only delay it
        restart = 0.5 * s.memory if s.solver == "gls" else math.inf
        return cls(s.dt, names, tuple(0.0 for _ in names), RATE, cutoff=s.cutoff,
                   ripple=s.ripple, filter_order=s.filter_order, energy_tol=1.0,
                   N_energy=0, trust_ratio=2.0, rate_max=s.rate_max,
                   cond_max=s.cond_max, limit=s.limit, se_max=s.se_max,
                   restart=restart)

    @property
    def p_nom(self) -> np.ndarray:
        return np.array(self.nominal, float)

    @property
    def scale(self) -> np.ndarray:
        p = self.p_nom
        return np.where(p != 0, np.abs(p), 1.0)

    @property
    def window(self) -> int:
        """Samples of the energy window (0: none)."""
        return int(self.N_energy) + 1 if self.rule == ENERGY else 0

    @functools.cached_property
    def sos(self) -> np.ndarray:
        """The Chebyshev low-pass sections (computed once per settings)."""
        return np.ascontiguousarray(
            chebyshev_lowpass(self.filter_order, self.ripple, self.cutoff), float)

    @property
    def state_size(self) -> int:
        """Windows, count/since/accepted, filter states, trusted and filtered
        values, fresh (layout of `_hold_filter`)."""
        n_p = len(self.names)
        return 2 * self.window + 3 + 2 * self.sos.shape[0] * n_p + 2 * n_p + 1

    def state_labels(self) -> list:
        return _hold_state_labels(self.names, self.window, self.sos.shape[0])

    def input_labels(self) -> list:
        """The block's inputs (`rule_inputs`; the standard errors with
        ``se_max``)."""
        se = () if self.se_max is None else (
            ("m", "d", "c", "w0") if self.rule == ENERGY else self.names)
        return rule_inputs(self.rule, self.names, se)

    def output_labels(self) -> list:
        return [f"{k}_f" for k in self.names] + ["held"]

    def initial_state(self, scenario=None) -> np.ndarray:
        """Nothing trusted yet: the filter at nominal."""
        return np.zeros(self.state_size)

    def args(self):
        """The plan of the rule's kernel: an `EnergyPlan` (`energy_hold_update`)
        or a `RatePlan` (`rate_hold_update`)."""
        p_nom = np.asarray(self.p_nom, float)
        if self.rule == ENERGY:
            return EnergyPlan(p_nom, self.scale, self.sos, self.window,
                              float(self.energy_tol), float(self.trust_ratio),
                              _se_limit(self.se_max), float(self.dt))
        return RatePlan(p_nom, self.scale, self.sos, float(self.limit),
                        float(self.rate_max), float(self.cond_max),
                        _se_limit(self.se_max), float(self.dt), float(self.restart))

    def output_args(self) -> tuple:
        """Arguments of `hold_output` after x."""
        return (len(self.names), self.p_nom, self.scale)

    def block(self, name: str = "safety"):
        if self.rule == ENERGY:
            return safety_filter(self.dt, dict(zip(self.names, self.nominal)),
                                 cutoff=self.cutoff, ripple=self.ripple,
                                 filter_order=self.filter_order,
                                 energy_tol=self.energy_tol, N_energy=self.N_energy,
                                 trust_ratio=self.trust_ratio, se_max=self.se_max,
                                 name=name)
        return rate_limited_filter(self.dt, self.names, rate_max=self.rate_max,
                                   cond_max=self.cond_max, limit=self.limit,
                                   cutoff=self.cutoff, ripple=self.ripple,
                                   filter_order=self.filter_order,
                                   se_max=self.se_max, restart=self.restart, name=name)
