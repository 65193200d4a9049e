"""Phase-locked loop with amplitude control: the baseline users run today
(issue 19; not in the paper).

A lock-in demodulates the sensed position against the drive, a PI
controller steers the drive frequency until the position lags the force by
90 degrees (resonance), a numerically controlled oscillator (NCO) integrates
the frequency into the drive phase, and a PI amplitude controller (AGC)
holds the amplitude at x0. The drive needed gives the damping.

Kernels (one sample each, plain floats, `rtcontrol._jit.jit`):

- `lockin_lowpass`: the lock-in's low-pass, ``order`` identical first-order
  sections at ``w_lp`` (rad/s), as second-order sections for
  `rtcontrol.safety.sos_step` (the filters' one kernel);
- `lockin_update`: mixer, sync filter (`sync_average` over one 2 w period)
  and low-pass, one sample; `lockin_phasor`: I, Q -> amplitude and phase of
  y relative to the drive;
- `pll_gains`: the documented tuning rule (below);
- `pll_update`: one sample of the whole PLL + AGC.

**Tuning rule.** Near resonance the phase e of the position relative to its
resonant value (-90 degrees, less the hold's half-sample lag) follows the
frequency offset dw = w - w0 with the envelope's time constant 1/delta
(delta = d / 2m, the half-bandwidth): e' = -delta e - dw. With the PI law
dw = dw_0 + Kp e + Ki int(e) the linearised loop is

    s^2 + (delta + Kp) s + Ki = 0,

so natural frequency ``w_n = pll_k * delta`` and damping ``zeta`` give
``Ki = w_n**2``, ``Kp = 2 zeta w_n - delta`` (0 if negative: then the
damping is delta / (2 w_n) > zeta). The amplitude loop is the same
envelope, X' = -delta (X - A / (d w0)): with A = g x0 (kp_a e_a + ki_a
int(e_a)), e_a = 1 - X / x0 and g the nominal d w0, ``ki_a = w_n**2 /
delta``, ``kp_a = 2 zeta w_n / delta - 1`` (0 if negative). Both assume a
lock-in much faster than w_n. Its cut-off is ``lp_ratio * w_n``; with 10
and 4 sections (what the tests use) the linearised loop's dominant pair sits
at 1.47 w_n with damping 0.53, plus a real pole at 2.1 w_n
(tests/test_pll.py; the kernel follows that linear model after a small step
within 6 %). Fewer sections pass the mixer's 2 w ripple: 2 sections let
through 5 % of X, and the loop wandered by 2e-3 in frequency on Table 1. A PLL slower than the resonator
(pll_k < 1) has a time constant 1 / (zeta w_n) > 9 ms on Table 1.

**The sync filter.** Mixing a real signal leaves a term at 2 w of the size
of X, which the sections only attenuate, and which, times Kp, rectifies into
a frequency bias (measured, Table 1 with true != nominal, noise-free,
4 sections at 10 w_n: 1.3e-4 at pll_k 8). Averaging the mixer over one 2 w
period first (`sync_average`, n = round(pi / (w dt)) samples, as DSP
lock-ins do) nulls it up to the rounding of n. Measured on Table 1's three
steps (``t_sim`` 36 ms, 60 dB, worst of seeds 1-5, 2 sections at 10 w_n,
``benchmarks/bench_pll_kernels.py``): pll_k 10 steady omega_0 3.1e-5 -
7.9e-5, d 0.24 - 0.65 %; without the sync filter (4 sections) 5.8e-4 -
1.3e-3 and 7 - 13 %.

Status (session 7): kernels and their closed-form tests only; the loop's
blocks (registry, python-control, compiled, Tracker) are issue 19's next
step.

**The hold.** The force is held over each sample, so its fundamental lags
the sampled drive cos(theta_k) by w dt / 2 and is sinc(w dt / 2) smaller:
resonance is at a measured phase of -pi/2 - w dt / 2 (on Table 1 that half
sample is 1.8 degrees, which uncorrected would put w0 2.7e-4 off), and
d = A sinc(w dt / 2) / (X w).
"""

from __future__ import annotations

import math

import numpy as np

from ._jit import jit
from ._validation import check_integer, check_positive
from .safety import _sos_flat

__all__ = ["PLL_ZETA", "lockin_lowpass", "lockin_phasor", "lockin_update", "pll_gains",
           "pll_initial_state", "sync_average", "sync_capacity", "sync_length",
           "pll_update", "resonance_phase"]

#: Damping of the phase and amplitude loops (Butterworth-like).
PLL_ZETA = 1 / math.sqrt(2)


def lockin_lowpass(order: int, w_lp: float, dt: float) -> np.ndarray:
    """Second-order sections of `order` identical first-order low-passes.

    Each section is y_k = a x_k + (1 - a) y_(k-1), a = 1 - exp(-w_lp dt)
    (the pole of the continuous section 1 / (1 + s / w_lp) mapped exactly);
    unit DC gain.

    Parameters
    ----------
    order : int
        Number of sections, 1 ... 8 (6 dB per octave each, as a lock-in's).
    w_lp : float
        Cut-off of each section in rad/s, below the Nyquist frequency.
    dt : float

    Returns
    -------
    ndarray, shape (order, 6)
    """
    check_integer("lp_order", order, 1, 8)
    check_positive("dt", dt)
    check_positive("w_lp", w_lp, math.pi / dt, "rad/s (the Nyquist frequency)")
    a = 1.0 - math.exp(-w_lp * dt)
    return np.tile([a, 0.0, 0.0, 1.0, a - 1.0, 0.0], (int(order), 1))


@jit
def sync_average(ring, pos: int, mix, n: int):
    """Write the mixer pair `mix` into the ring buffer at `pos` and return
    (mean of the last `n` pairs, next position).

    The lock-in's sync filter: over n = one period of 2 w (half a drive
    period, `sync_length`) it nulls the mixer's 2 w term (and its
    harmonics), which the low-pass sections alone only attenuate. `ring`
    holds pairs as rows (capacity, 2)."""
    cap = ring.shape[0]
    ring[pos, 0], ring[pos, 1] = mix[0], mix[1]
    n = min(max(n, 1), cap)
    out = np.zeros(2)
    for j in range(n):
        r = (pos - j) % cap
        out[0] += ring[r, 0]
        out[1] += ring[r, 1]
    return out / n, (pos + 1) % cap


@jit
def sync_length(w: float, dt: float) -> int:
    """Samples in one period of 2 w: round(pi / (w dt))."""
    return int(round(math.pi / (w * dt))) if w > 0.0 else 1


@jit
def lockin_update(z, ring, pos: int, y: float, theta: float, n_sync: int, sos):
    """One lock-in sample: mix y with the reference (2 cos theta, -2 sin
    theta), average over `n_sync` samples (`sync_average`; 1: none) and
    low-pass both; returns (I, Q, new filter state, next ring position).
    On y = X cos(theta + phi), I -> X cos phi, Q -> X sin phi."""
    mix = np.empty(2)
    mix[0] = 2.0 * y * math.cos(theta)
    mix[1] = -2.0 * y * math.sin(theta)
    avg, pos_new = sync_average(ring, pos, mix, n_sync)
    out, zn = _sos_flat(sos, z, avg)
    return out[0], out[1], zn, pos_new


@jit
def lockin_phasor(i: float, q: float):
    """Amplitude and phase of y ~ X cos(theta + phi) from the filtered mixer
    outputs I = LP(2 y cos theta) -> X cos phi, Q = LP(-2 y sin theta) ->
    X sin phi."""
    return math.hypot(i, q), math.atan2(q, i)


@jit
def resonance_phase(w: float, dt: float) -> float:
    """Phase of the sampled position against the sampled drive at resonance:
    -pi/2 less the hold's half-sample lag w dt / 2."""
    return -0.5 * math.pi - 0.5 * w * dt


@jit
def pll_gains(delta: float, pll_k: float, zeta: float):
    """PI gains (phase Kp, Ki; amplitude kp_a, ki_a) of the tuning rule
    (module docstring) for half-bandwidth `delta` (1/s)."""
    wn = pll_k * delta
    kp = max(2.0 * zeta * wn - delta, 0.0)
    ki = wn * wn
    kp_a = max(2.0 * zeta * wn / delta - 1.0, 0.0)
    ki_a = wn * wn / delta
    return kp, ki, kp_a, ki_a


# state layout of `pll_update`
THETA, OMEGA, INT_PHASE, AMP, INT_AMP, I_F, Q_F, N_LOCKED, SYNC_POS = range(9)
N_HEAD = 9


def sync_capacity(w_start: float, dt: float) -> int:
    """Ring-buffer rows of the sync filter: one 2 w period down to half the
    start frequency."""
    return 2 * sync_length(w_start, dt) + 2


def pll_initial_state(order: int, w_start: float, force: float, dt: float) -> np.ndarray:
    """State at the start: phase 0, the NCO at `w_start`, the drive amplitude
    `force` (the integrators hold it), the lock-in and its sync filter empty
    (layout: head, 4 order filter states, 2 `sync_capacity` ring)."""
    x = np.zeros(N_HEAD + 4 * int(order) + 2 * sync_capacity(w_start, dt))
    x[OMEGA], x[AMP], x[INT_AMP] = w_start, force, 0.0
    return x


@jit
def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


@jit
def pll_update(x, y: float, ok: float, sos, dt: float, x0: float, w_start: float,
               gain: float, m_nom: float, u_max: float, pll_k: float, zeta: float,
               lock_tol: float, n_lock: float, sync: float):
    """One sample of the PLL + AGC; returns (new state, force u_k, w_hat,
    d_hat, locked).

    Parameters
    ----------
    x : ndarray
        State (`pll_initial_state`); x[THETA] is the drive phase of sample k.
    y : float
        Sensed position at t_k.
    ok : float
        1 if the sample is usable, 0 if lost: the lock-in, the frequency
        and the amplitude then coast (the NCO keeps turning).
    sos : ndarray
        `lockin_lowpass`.
    dt, x0 : float
        Sample time, amplitude set point.
    w_start, gain, m_nom : float
        The NCO's start frequency (the integrator's zero), the nominal
        plant gain d w0 (AGC scale) and mass (delta = d_hat / 2 m_nom).
    u_max : float
        Largest drive amplitude.
    pll_k, zeta : float
        Tuning rule.
    lock_tol, n_lock : float
        Locked after `n_lock` samples in a row with |phase error| <
        `lock_tol` rad and |1 - X / x0| < `lock_tol`.
    sync : float
        1: the lock-in averages the mixer over one 2 w period first
        (`sync_average`), 0: low-pass sections only.
    """
    xn = x.copy()
    theta, w = x[THETA], x[OMEGA]
    amp = x[AMP]
    ns = sos.shape[0]
    z = x[N_HEAD:N_HEAD + 4 * ns]
    if ok > 0.5:
        ring = xn[N_HEAD + 4 * ns:].copy().reshape(-1, 2)
        n_sync = sync_length(w, dt) if sync > 0.5 else 1
        i_f, q_f, zn, pos = lockin_update(z, ring, int(x[SYNC_POS]), y, theta, n_sync,
                                          sos)
        xn[N_HEAD:N_HEAD + 4 * ns] = zn
        xn[N_HEAD + 4 * ns:] = ring.ravel()
        xn[SYNC_POS] = pos
        xn[I_F], xn[Q_F] = i_f, q_f
    X, phi = lockin_phasor(xn[I_F], xn[Q_F])
    half = 0.5 * w * dt
    sinc = math.sin(half) / half if half > 0.0 else 1.0
    d_hat = amp * sinc / (X * w) if X > 0.0 and w > 0.0 else math.nan
    # gains from the nominal half-bandwidth: following d_hat once locked
    # (within 3x of nominal) made the loop wander by 1-7 % on Table 1 at
    # pll_k 5-8 (d_hat is biased while the amplitude moves) - open
    kp, ki, kp_a, ki_a = pll_gains(0.5 * gain / (w_start * m_nom), pll_k, zeta)
    e = _wrap(phi - resonance_phase(w, dt))
    e_a = 1.0 - X / x0
    if ok > 0.5:
        xn[INT_PHASE] = x[INT_PHASE] + e * dt
    if ok > 0.5:
        xn[OMEGA] = max(w_start + kp * e + ki * xn[INT_PHASE], 0.0)
    # amplitude: PI in units of the nominal resonant force, within
    # [0, u_max] (a negative amplitude would flip the drive's phase); the
    # integrator stops while the output is at a limit (anti-windup)
    if ok > 0.5:
        integ = x[INT_AMP] + e_a * dt
        a = gain * x0 * (1.0 + kp_a * e_a + ki_a * integ)
        if a < 0.0 or a > u_max:
            a = min(max(a, 0.0), u_max)
        else:
            xn[INT_AMP] = integ
        xn[AMP] = a
    locked = abs(e) < lock_tol and abs(e_a) < lock_tol
    xn[N_LOCKED] = x[N_LOCKED] + 1.0 if locked else 0.0
    u = amp * math.cos(theta)
    xn[THETA] = _wrap(theta + w * dt)
    return xn, u, w, d_hat, 1.0 if xn[N_LOCKED] >= n_lock else 0.0
