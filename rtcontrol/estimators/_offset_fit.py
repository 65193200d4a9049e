"""The modulating-function window fit with a slow sensor offset (Section 5.1).

A sensor offset o (y = x + o) enters (6) as a constant p0 ~ -o and, through
x**2 and x**3, as changes of the lower coefficients. The constant is nearly
confounded with a2 while the amplitude is held (it competes with the
constant part of eps a2 x**2: an offset error delta moves a2 by about
2 delta / (eps A**2)), so a constant free in every short window costs a2
several per cent at 60 dB, and freeing the linear coefficient too
(`rtcontrol.models.duffing_offset_model`) leaves a3 120 % off at 80 dB. An
offset changes slowly, so here it has its own time scale:

- the windows hold y less the applied offset ``offset_hat`` (the loop's gate
  subtracts it; a stand-alone block does it itself), which follows its
  drift between updates;
- once there is a slow estimate, each window is fitted with eq. (6) alone,
  the offset known (`OffsetFitPlan.known`);
- every ``n_offset`` samples the window is fitted with an offset and a
  drift of its own (`OffsetFitPlan.free`: a2, a3, p0 and p1
  of a ramp, with the linear coefficient 1, `with_ramp`); where that fit
  is trusted (determined, and for GLS with a chi-square below
  `WINDOW_CHI2_MAX`: not across a step), -p0 (at the window's newest
  sample) and -p1 are the residual offset and drift to first order
  (p0 = -o - 2 D o' + eps (a2 o**2 - a3 o**3), and the linear coefficient's
  change eps (3 a3 o**2 - 2 a2 o) left out: all vanish with the residual,
  so the fixed point is exact); they enter fading averages
  weighted by their information (memory `OFFSET_MEMORY` windows, the
  drift's `DRIFT_MEMORY` times longer);
- the loop applies each slow estimate shrunk by its standard error
  (`shrunk`): an offset not significant against its own error is not
  applied, which keeps the offset-free loop's accuracy (a noisy offset
  would cost a2 more than it removes);
- before the first update every window eliminates its own offset and drift
  (the outputs come from the free fit).

State: the windows of y and u (oldest first), the count, the samples since
the last update, the offset's information, the slow drift, its information,
the slow offset, the applied drift, then the outputs a2_hat, a3_hat, cond,
valid, a2_se, a3_se, offset_hat (the applied offset), offset_se (the slow
offset's standard error).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .._jit import jit
from ._fading import fading_mean_update
from ._se import SE_UNBOUNDED, bounded_se
from ._window_fit import WINDOW_CHI2_MAX, WindowFitPlan, window_fit

__all__ = ["DRIFT_MEMORY", "OFFSET_EVERY", "OFFSET_OUTPUTS", "OffsetFitPlan",
           "offset_fit_initial_state", "offset_fit_state_labels", "offset_fit_state_size",
           "offset_fit_step", "with_ramp"]

#: Samples between two updates of the slow offset, per window sample: every
#: M / 4 samples (its memory is one window).
OFFSET_EVERY = 0.25

#: The block's outputs, the last entries of its state.
OFFSET_OUTPUTS = ("a2_hat", "a3_hat", "cond", "valid", "a2_se", "a3_se", "offset_hat",
                  "offset_se")

#: Relative floor of an offset's variance (noise-free windows estimate it
#: exactly: their information would be infinite).
VAR_FLOOR = 1e-24


class OffsetFitPlan(NamedTuple):
    """What `offset_fit_step` needs: the window fits of eq. (6) with the
    offset known (`known`: a2, a3) and with an offset of the window's own
    (`free`: a2, a3, p0, p1; the same weights and solver, `with_ramp`), the
    fit of the short window after a step (`short`, eq. (6) over the newest
    `n_short` samples; 0: none), the samples between offset updates, the
    fading rates per update of the offset and of its drift, the sample time,
    and whether the y it reads is already less the slow offset (the loop's
    gate subtracts it)."""

    known: WindowFitPlan
    free: WindowFitPlan
    short: WindowFitPlan
    n_short: int
    n_offset: int
    rate: float
    rate_drift: float
    dt: float
    corrected: bool


#: Memory of the slow offset, in windows (1, 4, 10 measured alike on the
#: Duffing defaults at 60 and 80 dB; benchmarks/README.md, "The Duffing
#: loop's sensor offset").
OFFSET_MEMORY = 4.0

#: Memory of the drift's estimate, in memories of the offset's: a drift is
#: slower still, and each window's own is noisy (a slope over one window).
DRIFT_MEMORY = 4.0

#: Standard errors by which the applied offset is shrunk (`shrunk`).
SHRINK = 2.0

#: The short window after a step, as a share of M: longer than one period
#: of the resonance (M dt = 10.5 time units in Table 2's timing: 7.9 here).
SHORT = 0.75

N_SLOW = 8  # count, since the last update, offset information, drift, its
#             information, the slow offset, the applied drift, the misfit run


def with_ramp(p: WindowFitPlan, dt: float) -> WindowFitPlan:
    """`p` (eq. (6) with a constant p0, its last term) with one more unknown,
    p1 of a ramp p1 tau, tau the time from each window's end: a drifting
    offset o + o' tau (x = y - o - o' tau) adds -o' tau, and -2 D o' to the
    constant, so p1 is -o' and p0 -(o + 2 D o') with o at the window's end
    (first order); with the drift applied the residual o' vanishes, and with
    it the difference."""
    tau = (np.arange(p.M + 1) - p.M) * dt
    K = np.concatenate([p.K, p.K[:, -1:, :] * tau], axis=1)
    S = np.zeros((p.S.shape[0] + 1, p.S.shape[1] + 1))
    S[:-1, :-1] = p.S
    S[-1, -1] = 1.0
    c = np.ascontiguousarray
    return p._replace(K=c(K), powers=c(np.vstack([p.powers, p.powers[-1:]])),
                      dpowers=c(np.vstack([p.dpowers, np.zeros_like(p.dpowers[-1:])])),
                      S=c(S), known=c(np.append(p.known, 0.0)))


def offset_fit_state_size(p: OffsetFitPlan) -> int:
    """Length of the block's state: 2 (M + N_rts) + 8 + 8."""
    return 2 * (p.known.M + p.known.N_rts) + N_SLOW + len(OFFSET_OUTPUTS)


@jit
def _trusted(theta, chi2) -> bool:
    """A determined window fit that is not a misfit (GLS: chi-square)."""
    for j in range(theta.shape[0]):
        if not math.isfinite(theta[j]):
            return False
    return not chi2 > WINDOW_CHI2_MAX


@jit
def shrunk(o: float, se: float) -> float:
    """The offset the loop applies: the slow estimate `o` shrunk towards zero
    by its standard error `se`, o max(0, 1 - (SHRINK se / o)**2) (the
    positive-part James-Stein rule): an offset not significant against its
    error is not applied (a2 and an offset are nearly confounded, so a noisy
    offset would cost a2 more than the offset it removes), one far above it
    nearly whole."""
    if not (o != 0 and math.isfinite(se)):
        return 0.0
    return o * max(0.0, 1.0 - (SHRINK * se / o) ** 2)


@jit
def _fold(x, y, th, cv, ic: int, io: int, p) -> None:
    """Fold a window's own offset -p0 (at its newest sample) and drift -p1
    (the window holds y less the applied offset and drift) into the slow
    estimates, apply them shrunk (`shrunk`) and re-centre the window y on
    what is applied, in place."""
    L = y.shape[0]
    if not (math.isfinite(cv[2, 2]) and math.isfinite(cv[3, 3])):
        return
    peak = 0.0
    for j in range(L):
        peak = max(peak, abs(y[j]))
    floor = VAR_FLOOR * max(1.0, peak * peak)
    overlap = max(1.0, L / p.n_offset)  # windows an update's window overlaps
    # this window's offset and drift: the applied ones less its own p0, p1
    fading_mean_update(x, ic + 5, ic + 2, x[io + 6] - th[2] - x[ic + 5],
                       max(cv[2, 2], floor), p.rate)
    fading_mean_update(x, ic + 3, ic + 4, x[ic + 6] - th[3] - x[ic + 3],
                       max(cv[3, 3], floor / (L * p.dt) ** 2), p.rate_drift)
    se = bounded_se(math.sqrt(overlap / x[ic + 2]))
    applied = shrunk(x[ic + 5], se)
    drift = shrunk(x[ic + 3], math.sqrt(overlap / x[ic + 4]))
    shift, shift_d = applied - x[io + 6], drift - x[ic + 6]
    x[io + 6], x[io + 7], x[ic + 6] = applied, se, drift
    for j in range(L):
        y[j] -= shift + shift_d * (j - (L - 1)) * p.dt  # a lost sample stays NaN


@jit
def offset_fit_step(x, yk: float, uk: float, p) -> None:
    """Advance the block's state by one sample, in place (see the module):
    shift (yk, uk) into the windows (yk less the slow offset unless
    `p.corrected`), fit the window, every ``p.n_offset`` samples fold a
    trusted window's own offset and drift into the slow estimates, advance
    the offset by its drift, write the outputs (zeros, valid 0 and the SEs
    `SE_UNBOUNDED` before a full window and where the fit is not trusted;
    offset_se `SE_UNBOUNDED` before the first update)."""
    L = p.known.M + p.known.N_rts
    ic = 2 * L
    io = ic + N_SLOW
    for j in range(L - 1):
        x[j] = x[j + 1]
        x[L + j] = x[L + j + 1]
    x[L - 1] = yk if p.corrected else yk - x[io + 6]
    x[2 * L - 1] = uk
    count = min(x[ic] + 1.0, float(L))
    x[ic] = count
    for j in range(6):
        x[io + j] = 0.0
    x[io + 4], x[io + 5] = SE_UNBOUNDED, SE_UNBOUNDED
    if count == L:
        _fit_window(x, ic, io, L, p)
    # the next sample's offsets, the applied and the slow one, both by the
    # applied drift (an insignificant drift is no more extrapolated than applied)
    x[io + 6] += x[ic + 6] * p.dt
    x[ic + 5] += x[ic + 6] * p.dt


@jit
def _fit_window(x, ic: int, io: int, L: int, p) -> None:
    """The full window's fit, the offset update, the outputs (see
    `offset_fit_step`); while the full window is a misfit (a step inside
    it), from `n_short` samples after the misfit began the short window's
    fit, which holds only samples after the step."""
    x[ic + 1] += 1.0
    y, u = x[:L], x[L:2 * L]
    have = x[ic + 2] > 0
    fit = window_fit(y, u, p.known if have else p.free)
    theta, cond, cov, chi2 = fit
    trusted = _trusted(theta, chi2)
    if x[ic + 1] >= p.n_offset:  # (also where the known fit is not trusted: an
        x[ic + 1] = 0.0          # offset still off makes it a misfit)
        th, _, cv, c2 = window_fit(y, u, p.free) if have else fit
        # (noise-free, the first-order model of a large offset or a drift is
        # itself a misfit against the window's tiny noise: not trusted)
        if _trusted(th, c2):
            _fold(x, y, th, cv, ic, io, p)
    if trusted:
        x[ic + 7] = 0.0
    else:  # a misfit: a step entered the window (or the offset is off)
        x[ic + 7] += 1.0
        Ls = p.n_short
        if have and Ls > 0 and x[ic + 7] >= Ls:  # the short window is past it
            theta, cond, cov, chi2 = window_fit(y[L - Ls:], u[L - Ls:], p.short)
            trusted = _trusted(theta, chi2)
    if not trusted:
        return
    x[io], x[io + 1] = theta[0], theta[1]
    x[io + 2] = cond if math.isfinite(cond) else 0.0
    x[io + 3] = 1.0
    for a in range(2):
        d = cov[a, a]
        x[io + 4 + a] = bounded_se(math.sqrt(d)) if d >= 0 else SE_UNBOUNDED


OffsetFitPlan.kernel = offset_fit_step  # the in-place update `plan_update` runs


def offset_fit_state_labels(p: OffsetFitPlan) -> list:
    """Names of the state entries (`offset_fit_step`'s layout)."""
    L = p.known.M + p.known.N_rts
    return ([f"y_win[{j}]" for j in range(L)] + [f"u_win[{j}]" for j in range(L)]
            + ["count", "since_offset", "offset_info", "drift", "drift_info", "offset_slow",
               "drift_applied", "misfit_run"]
            + list(OFFSET_OUTPUTS))


def offset_fit_initial_state(p: OffsetFitPlan) -> np.ndarray:
    """Empty windows, no estimate, no offset (its SE unbounded)."""
    x = np.zeros(offset_fit_state_size(p))
    n = x.shape[0]
    x[n - 4], x[n - 3], x[n - 1] = SE_UNBOUNDED, SE_UNBOUNDED, SE_UNBOUNDED
    return x
