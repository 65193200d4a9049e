"""Phase-locked loop with amplitude control: the baseline users run today
(not in the paper).

A lock-in demodulates the sensed position against the drive, a PI
controller steers the drive frequency until the position lags the force by
90 degrees (resonance), a numerically controlled oscillator (NCO) integrates
the frequency into the drive phase, and a PI amplitude controller (AGC)
holds the amplitude at x0. The drive needed gives the damping.

Kernels (one sample each, plain floats, `rtcontrol._jit.jit`):

- `lockin_lowpass`: the lock-in's low-pass, ``order`` identical first-order
  sections at ``w_lp`` (rad/s), as second-order sections for
  `rtcontrol.blocks.safety.sos_step` (the filters' one kernel);
- `lockin_update`: mixer, sync filter (`sync_average` over one drive
  period) and low-pass, one sample; `lockin_phasor`: I, Q -> amplitude and
  phase of y relative to the drive;
- `pll_gains`: the documented tuning rule (below);
- `pll_output` / `pll_signals`: what the PLL puts out, from its state;
  `pll_update`: one sample of the whole PLL + AGC.

**Tuning rule.** Near resonance the phase e of the position relative to its
resonant value (-90 degrees, less the hold's half-sample lag) follows the
frequency offset dw = w - w0 with the envelope's time constant 1/delta
(delta = d / 2m, the half-bandwidth): e' = -delta e - dw. With the PI law
dw = dw_0 + Kp e + Ki int(e) the linearised loop is

    s^2 + (delta + Kp) s + Ki = 0,

so natural frequency ``w_n = pll_k * delta`` and damping ``zeta`` give
``Ki = w_n**2``, ``Kp = 2 zeta w_n - delta`` (0 if negative: then the
damping is delta / (2 w_n) > zeta). The amplitude loop is the same
envelope, X' = -delta (X - A / (d w0)): with A = g x0 (1 + kp_a e_a + ki_a
int(e_a)) (the nominal resonant force as feedforward, plus the PI
correction), e_a = 1 - X / x0 and g the nominal d w0, ``ki_a = w_n**2 /
delta``, ``kp_a = 2 zeta w_n / delta - 1`` (0 if negative). Both assume a
lock-in much faster than w_n. Its cut-off is ``pll_ratio * w_n``; with 10
and 4 sections (what the kernel tests use) the linearised loop's dominant
pair sits at 1.47 w_n with damping 0.53, plus a real pole at 2.1 w_n
(tests/test_pll.py). A PLL slower than the resonator (pll_k < 1) has a
time constant 1 / (zeta w_n) > 9 ms on Table 1.

**The sync filter.** Mixing a real signal leaves a term at 2 w of the size
of X, which the sections only attenuate, and which, times Kp, rectifies into
a frequency bias; a sensor offset o mixes into a term 2 o cos theta at w.
Averaging the mixer over one drive period first (`sync_average`,
2 pi / (w dt) samples, the oldest weighted by the fraction, as DSP lock-ins
do) nulls both. The choices (a full fractional period, the sections at
20 w_n) were measured on Table 1's steps: benchmarks/README.md, "The PLL's
lock-in".

**The loop.** `PLLSettings` builds the block of the linear loop
(``estimator='pll'``), which replaces estimator, safety logic, observer and
controller; every driver (python-control, compiled, Tracker) runs
`pll_signals` (outputs from the state) and `pll_update`.

**The hold.** The force is held over each sample, so its fundamental lags
the sampled drive cos(theta_k) by w dt / 2 and is sinc(w dt / 2) smaller:
resonance is at a measured phase of -pi/2 - w dt / 2 (on Table 1 that half
sample is 1.8 degrees, which uncorrected would put w0 2.7e-4 off), and
d = A sinc(w dt / 2) / (X w).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .._jit import jit
from ..initial import declare_initial_state
from .._validation import check_integer, check_positive
from ..estimators._se import SE_UNBOUNDED
from .safety import _sos_flat

__all__ = ["PLLSettings", "PLL_LOCK_TOL", "PLL_N_LOCK", "PLL_SIGNAL", "PLL_SIGNALS",
           "PLL_ZETA", "drive_damping", "lockin_lowpass", "lockin_phasor",
           "lockin_update", "pll_gains", "pll_initial_state", "pll_output",
           "PLLPlan", "pll_signals", "pll_update", "resonance_phase", "sync_average",
           "sync_capacity", "sync_length"]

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
def sync_average(ring, pos: int, mix, n: float):
    """Write the mixer pair `mix` into the ring buffer at `pos` and return
    (mean of the last `n` pairs, next position).

    The lock-in's sync filter: over n = one drive period (`sync_length`)
    it nulls the mixer's terms at w (a sensor offset) and 2 w (and their
    harmonics), which the low-pass sections alone only attenuate. A
    fractional `n` weights the oldest pair by its fraction, so the window
    is n samples long, not n rounded. `ring` holds pairs as rows
    (capacity, 2)."""
    cap = ring.shape[0]
    ring[pos, 0], ring[pos, 1] = mix[0], mix[1]
    n = min(max(n, 1.0), cap - 1.0)
    whole = int(n)
    frac = n - whole
    out = np.zeros(2)
    for j in range(whole):
        r = (pos - j) % cap
        out[0] += ring[r, 0]
        out[1] += ring[r, 1]
    if frac > 0.0:
        r = (pos - whole) % cap
        out[0] += frac * ring[r, 0]
        out[1] += frac * ring[r, 1]
    return out / n, (pos + 1) % cap


@jit
def sync_length(w: float, dt: float) -> float:
    """Samples in one drive period, 2 pi / (w dt) (fractional)."""
    return 2.0 * math.pi / (w * dt) if w > 0.0 else 1.0


@jit
def lockin_update(z, ring, pos: int, y: float, theta: float, n_sync: float, sos):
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


# state layout of `pll_update`: drive phase and frequency, the phase loop's
# integral, drive amplitude and the amplitude loop's integral, the lock-in's
# filtered I and Q, samples in lock, the sync filter's ring position, and the
# frequency and damping last measured in lock (held while unlocked)
THETA, OMEGA, INT_PHASE, AMP, INT_AMP, I_F, Q_F, N_LOCKED, SYNC_POS, W_F, D_F = range(11)
N_HEAD = 11

#: Lock detector: locked after `PLL_N_LOCK` samples in a row with the phase
#: error below `PLL_LOCK_TOL` rad and a signal (the lock-in's amplitude
#: above `PLL_SIGNAL` of the set point). 100 samples are one drive period
#: on Table 1. The phase, as a lock-in's detector: requiring the amplitude
#: within 10 % as well changed nothing measurable on Table 1's steps (the
#: phase error is the last to settle), and a force limit at half the needed
#: force (amplitude 0.45-0.62 x0) must not read as unlocked.
PLL_LOCK_TOL = 0.1
PLL_N_LOCK = 100
PLL_SIGNAL = 0.1


def sync_capacity(w_start: float, dt: float) -> int:
    """Ring-buffer rows of the sync filter: one drive period down to half the
    start frequency."""
    return 2 * int(sync_length(w_start, dt)) + 3


def pll_initial_state(order: int, w_start: float, force: float, dt: float,
                      d_start: float = math.nan, x_start: float | None = None,
                      sos=None) -> np.ndarray:
    """State at the start (layout: head, 4 `order` filter states, 2
    `sync_capacity` ring).

    The NCO at `w_start`, the drive amplitude `force`, the held damping
    `d_start`. With `x_start` None: drive phase 0, the lock-in and its sync
    filter empty. With `x_start` (the known initial deflection, the plant at
    rest): the drive phase and the lock-in (its sections `sos`) start where
    a resonator at resonance with amplitude `x_start` and y(0) = x_start
    would have them: the sync filter's ring holds the mixer's history of
    that resonance (a constant there would be averaged with the first real
    samples' 2 w ripple: omega off by 1.5 % in the first period), the
    sections its steady output. So the lock-in's prediction of y (the
    innovation gate's xhat) is right from the first sample -- the same
    knowledge the observer of the other estimators starts from.
    """
    cap = sync_capacity(w_start, dt)
    x = np.zeros(N_HEAD + 4 * int(order) + 2 * cap)
    x[OMEGA], x[AMP], x[INT_AMP] = w_start, force, 0.0
    x[W_F], x[D_F] = w_start, d_start
    if x_start is not None:
        phi = resonance_phase(w_start, dt)
        x[THETA] = -phi  # y = X cos(theta + phi) = x_start at k = 0
        i, q = x_start * math.cos(phi), x_start * math.sin(phi)
        x[I_F], x[Q_F] = i, q
        a = sos[0, 0]  # each section a / (1 - (1 - a) z^-1) in steady state
        for s in range(int(order)):  # z0 = (1 - a) * output, channels I, Q
            x[N_HEAD + 4 * s], x[N_HEAD + 4 * s + 1] = (1 - a) * i, (1 - a) * q
        ring = x[N_HEAD + 4 * int(order):].reshape(-1, 2)
        # ring[-j % cap] is sample -j (the first sample is written at 0)
        j = np.arange(cap)
        theta = x[THETA] - j * w_start * dt
        y = x_start * np.cos(theta + phi)
        ring[-j % cap, 0], ring[-j % cap, 1] = 2 * y * np.cos(theta), -2 * y * np.sin(theta)
    return x


@jit
def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


@jit
def drive_damping(amp: float, X: float, w: float, dt: float) -> float:
    """Damping from the drive at resonance, d = A sinc(w dt / 2) / (X w)
    (the held force's fundamental, module docstring); NaN without signal."""
    if not (X > 0.0 and w > 0.0):
        return math.nan
    half = 0.5 * w * dt
    return amp * (math.sin(half) / half) / (X * w)


@jit
def pll_output(x, dt: float, n_lock: float):
    """What the PLL puts out at sample k, from its state alone (as every
    block of the loop): (u, xhat, vhat, w_hat, d_hat, locked, w_f, d_f).

    u = A cos theta is the drive; xhat, vhat = X cos(theta + phi),
    -X w sin(theta + phi) the lock-in's model of the position (the
    innovation gate's prediction); w_hat the NCO frequency, d_hat
    `drive_damping`; w_f, d_f the raw values while locked, else the last
    ones measured in lock.
    """
    theta, w, amp = x[THETA], x[OMEGA], x[AMP]
    X, phi = lockin_phasor(x[I_F], x[Q_F])
    d_hat = drive_damping(amp, X, w, dt)
    locked = x[N_LOCKED] >= n_lock and math.isfinite(d_hat)
    w_f, d_f = (w, d_hat) if locked else (x[W_F], x[D_F])
    return (amp * math.cos(theta), X * math.cos(theta + phi),
            -X * w * math.sin(theta + phi), w, d_hat, 1.0 if locked else 0.0, w_f, d_f)


class PLLPlan(NamedTuple):
    """What `pll_update` needs (`PLLSettings.args`).

    sos: the lock-in's low-pass sections (`lockin_lowpass`); dt, x0: sample
    time, amplitude set point; w_start, gain, m_nom: the NCO's start
    frequency (the integrator's zero), the nominal plant gain d w0 (AGC
    scale) and mass (delta = d_nom / 2 m_nom); u_max: largest drive
    amplitude; pll_k, zeta: tuning rule; lock_tol, n_lock: locked after
    n_lock samples in a row with |phase error| < lock_tol rad and the
    lock-in's amplitude above `PLL_SIGNAL` x0; sync: 1 if the lock-in
    averages the mixer over one drive period first (`sync_average`), 0 for
    the low-pass sections only.
    """

    sos: np.ndarray
    dt: float
    x0: float
    w_start: float
    gain: float
    m_nom: float
    u_max: float
    pll_k: float
    zeta: float
    lock_tol: float
    n_lock: float
    sync: float


@jit
def pll_update(x, y: float, ok: float, p):
    """One sample of the PLL + AGC: the state at k + 1 from the state at k
    and the sensed position (outputs: `pll_output`).

    Parameters
    ----------
    x : ndarray
        State (`pll_initial_state`); x[THETA] is the drive phase of sample k.
    y : float
        Sensed position at t_k.
    ok : float
        1 if the sample is usable, 0 if lost (`y` is then not read): the
        lock-in takes its own model of y (its sync window, one drive
        period of consecutive samples, stays aligned: skipping the sample
        let the 2 w ripple through and moved omega_0 by 1e-3 at 5 %
        dropouts), the frequency and the amplitude coast (the NCO keeps
        turning).
    p : PLLPlan
        The PLL's settings (`PLLSettings.args`).
    """
    sos, dt, x0, w_start, gain = p.sos, p.dt, p.x0, p.w_start, p.gain
    xn = x.copy()
    theta, w = x[THETA], x[OMEGA]
    _, _, _, _, d_now, locked_now, _, _ = pll_output(x, dt, p.n_lock)
    if locked_now > 0.5:  # what was measured in lock, held while unlocked
        xn[W_F], xn[D_F] = w, d_now
    ns = sos.shape[0]
    z = x[N_HEAD:N_HEAD + 4 * ns]
    if not ok > 0.5:  # lost: the lock-in takes its own model of y, so the
        X0, phi0 = lockin_phasor(x[I_F], x[Q_F])  # sync window stays a period
        y = X0 * math.cos(theta + phi0)
    ring = xn[N_HEAD + 4 * ns:].copy().reshape(-1, 2)
    n_sync = sync_length(w, dt) if p.sync > 0.5 else 1.0
    i_f, q_f, zn, pos = lockin_update(z, ring, int(x[SYNC_POS]), y, theta, n_sync, sos)
    xn[N_HEAD:N_HEAD + 4 * ns] = zn
    xn[N_HEAD + 4 * ns:] = ring.ravel()
    xn[SYNC_POS] = pos
    xn[I_F], xn[Q_F] = i_f, q_f
    X, phi = lockin_phasor(xn[I_F], xn[Q_F])
    # gains from the nominal half-bandwidth: following d_hat once locked
    # (within 3x of nominal) made the loop wander by 1-7 % on Table 1 at
    # pll_k 5-8 (d_hat is biased while the amplitude moves) - open
    kp, ki, kp_a, ki_a = pll_gains(0.5 * gain / (w_start * p.m_nom), p.pll_k, p.zeta)
    e = _wrap(phi - resonance_phase(w, dt))
    e_a = 1.0 - X / x0
    if ok > 0.5:
        xn[INT_PHASE] = x[INT_PHASE] + e * dt
        xn[OMEGA] = max(w_start + kp * e + ki * xn[INT_PHASE], 0.0)
        # amplitude: PI in units of the nominal resonant force, within
        # [0, u_max] (a negative amplitude would flip the drive's phase); the
        # integrator stops while the output is at a limit (anti-windup)
        integ = x[INT_AMP] + e_a * dt
        a = gain * x0 * (1.0 + kp_a * e_a + ki_a * integ)
        if a < 0.0 or a > p.u_max:
            a = min(max(a, 0.0), p.u_max)
        else:
            xn[INT_AMP] = integ
        xn[AMP] = a
    in_tol = abs(e) < p.lock_tol and X > PLL_SIGNAL * x0  # in phase, with a signal
    if ok > 0.5:
        xn[N_LOCKED] = x[N_LOCKED] + 1.0 if in_tol else 0.0
    xn[THETA] = _wrap(theta + w * dt)
    return xn


#: The PLL block's outputs: the drive, the lock-in's model of the position,
#: then the linear loop's estimator and safety signals
#: (`rtcontrol.loops.registry.LOOP_SIGNALS`) as far as a PLL measures them.
PLL_SIGNALS = ["u", "xhat", "vhat", "m_hat", "d_hat", "c_hat", "cond", "valid",
               "m_se", "d_se", "c_se", "w0_se", "m_f", "d_f", "c_f", "held"]


@jit
def pll_signals(x, out, m_nom: float, d_nom: float, dt: float, n_lock: float) -> None:
    """Write the PLL's outputs (`PLL_SIGNALS`) of state `x` into `out`.

    The PLL measures omega_0 (the NCO frequency) and d (the drive at
    resonance); it does not separate m from c, so m stays at its nominal
    value and c = m_nom w_hat**2 (``cond`` 1: no regression to condition).
    ``valid`` is 1 once the lock-in sees a signal; ``held`` is 1 while the
    lock detector says unlocked (the ``*_f`` keep the last values measured
    in lock). It gives no standard errors (`SE_UNBOUNDED`).
    """
    u, xhat, vhat, w, d_hat, locked, w_f, d_f = pll_output(x, dt, n_lock)
    valid = math.isfinite(d_hat)
    out[0], out[1], out[2] = u, xhat, vhat
    out[3], out[4], out[5] = m_nom, d_hat if valid else d_nom, m_nom * w * w
    out[6], out[7] = 1.0, 1.0 if valid else 0.0
    for i in range(8, 12):
        out[i] = SE_UNBOUNDED
    out[12], out[13], out[14] = m_nom, d_f, m_nom * w_f * w_f
    out[15] = 1.0 - locked


def run_note(result) -> str:
    """What a run's summary says about the PLL: what it measures."""
    return ("the PLL measures omega_0 (its oscillator) and d (the drive at resonance) "
            "only: m_f stays at m_nom, c_f = m_nom omega_0**2; held while its lock "
            "detector says unlocked")


@dataclass(frozen=True)
class PLLSettings:
    """Settings of the PLL + AGC block of the linear loop (``estimator='pll'``),
    from the scenario's nominal parameters and ``pll_k``, ``pll_order``,
    ``pll_ratio``, ``pll_sync``.

    The NCO starts at the nominal omega_0, the gains follow the tuning rule
    at the nominal delta = d_nom / 2 m_nom, the lock-in's sections sit at
    ``pll_ratio * pll_k * delta``; the drive amplitude is bounded by the
    loop's force bound (`rtcontrol.blocks.controllers.force_bound`) and the AGC
    holds the scenario's amplitude.
    """

    dt: float
    x0: float
    m_nom: float
    d_nom: float
    w_start: float
    u_max: float
    pll_k: float
    order: int
    ratio: float
    sync: bool
    zeta: float = PLL_ZETA
    lock_tol: float = PLL_LOCK_TOL
    n_lock: int = PLL_N_LOCK

    #: Its sync filter's ring grows as 1 / dt: the loop's recorded states are
    #: bounded with it (`rtcontrol.loops.assembly.loop_parts`).
    memory_note = " (the PLL's sync filter)"

    @classmethod
    def from_scenario(cls, s) -> "PLLSettings":
        """Raises ValueError with ``observer='none'`` (the estimators'
        observer-free drive: the PLL has its own oscillator)."""
        from .controllers import force_bound

        if s.observer == "none":
            raise ValueError("observer='none' runs the estimators' observer-free drive; "
                             "the PLL has its own oscillator (got estimator='pll', "
                             "observer='none')")
        nom = s.nominal
        return cls(float(s.dt), float(s.amplitude), float(nom["m"]), float(nom["d"]),
                   math.sqrt(nom["c"] / nom["m"]), force_bound(s), float(s.pll_k),
                   int(s.pll_order), float(s.pll_ratio), bool(s.pll_sync))

    @property
    def gain(self) -> float:
        """Nominal plant gain d omega_0: the force per unit amplitude at
        resonance (the AGC's scale)."""
        return self.d_nom * self.w_start

    @property
    def delta(self) -> float:
        """Nominal half-bandwidth d / 2m in 1/s (the tuning rule's delta)."""
        return self.d_nom / (2.0 * self.m_nom)

    @property
    def sos(self) -> np.ndarray:
        return lockin_lowpass(self.order, self.ratio * self.pll_k * self.delta, self.dt)

    def args(self) -> tuple:
        """Arguments of `pll_update` after (x, y, ok): its `PLLPlan`."""
        return (PLLPlan(self.sos, self.dt, self.x0, self.w_start, self.gain,
                        self.m_nom, self.u_max, self.pll_k, self.zeta, self.lock_tol,
                        float(self.n_lock), 1.0 if self.sync else 0.0),)

    def output_args(self) -> tuple:
        """Arguments of `pll_signals` after (x, out)."""
        return (self.m_nom, self.d_nom, self.dt, float(self.n_lock))

    def initial_state(self, scenario=None) -> np.ndarray:
        """In lock with the nominal resonator at the known deflection
        (`pll_initial_state` with ``x_start``)."""
        return pll_initial_state(self.order, self.w_start, self.gain * self.x0, self.dt,
                                 self.d_nom, x_start=self.x0, sos=self.sos)

    def state_bounds(self, scenario=None) -> dict:
        """What a restored state may hold (`rtcontrol.loops.checkpoint`): the
        drive amplitude within [0, u_max] (as the AGC keeps it), the NCO
        frequency within [0, pi / dt]."""
        return {"amp": (0.0, self.u_max), "omega": (0.0, math.pi / self.dt)}

    def state_labels(self) -> list:
        head = ["theta", "omega", "int_phase", "amp", "int_amp", "I", "Q", "n_locked",
                "sync_pos", "w_f", "d_f"]
        filt = [f"lp{s}_{j}_{ch}" for s in range(self.order) for j in range(2)
                for ch in "IQ"]
        cap = sync_capacity(self.w_start, self.dt)
        ring = [f"ring{r}_{ch}" for r in range(cap) for ch in "IQ"]
        return head + filt + ring

    def input_labels(self) -> list:
        """The innovation gate's y_used and ok."""
        return ["y_used", "ok"]

    def output_labels(self) -> list:
        return list(PLL_SIGNALS)

    def block(self, name: str = "pll"):
        """The PLL + AGC as a discrete python-control block: inputs
        ``['y_used', 'ok']`` (the innovation gate's), outputs `PLL_SIGNALS`."""
        import control as ct

        args, out_args = self.args(), self.output_args()

        def outfcn(t, x, u, params):
            out = np.empty(len(PLL_SIGNALS))
            pll_signals(np.asarray(x, float), out, *out_args)
            return out

        def updfcn(t, x, u, params):
            return pll_update(np.asarray(x, float), float(u[0]), float(u[1]), *args)

        return declare_initial_state(
            ct.nlsys(updfcn, outfcn, inputs=self.input_labels(),
                     outputs=self.output_labels(), states=self.state_labels(),
                     dt=self.dt, name=name),
            self.initial_state())
