"""Sensor and actuator health: the ``fault`` flags.

``fault`` is a sum of bits, each a fault that stands at this sample:

- 1, **stuck sensor**: the gate's ``stuck`` (`rtcontrol.blocks.gate`: equal
  samples, within the ADC's step, for two longest windows; the gate stops
  using such samples after a tenth of a window already);
- 2, **amplitude collapse**: the used position's amplitude (sqrt(2 <y**2>),
  a fading mean over one longest window, `N`) below `COLLAPSE` x0 while
  the commanded force is not at its bound (fewer than half of the window's
  samples at ``u_max``);
- 4, **distortion**: the third harmonic of y where a linear plant driven by
  a sine has none (a force that clips where the controller does not know:
  ``u_hidden_max``). A fading-memory least-squares fit of y over cos, sin
  of the oscillation's own phase phi = atan2(-vhat / Omega, xhat) (the
  observer's state, Omega = eta sqrt(c_f / m_f): the controller re-anchors
  the excitation's phase, so a clock's phase would drift from it), of 3 phi
  and a constant (memory `N3` samples; the fundamental fitted jointly, so
  that it does not leak into the harmonic) gives the harmonic's amplitude;
  its covariance takes the noise variance from the second differences of
  the innovation y - xhat (6 sigma**2 for white noise; the fit's own
  residual also holds the amplitude's wander, which the force limit makes
  large). The flag stands once the chi-square (2 degrees of freedom) has
  exceeded `DISTORTION_CHI2` for `PERSIST` samples in a row (tested every
  `CHECK` samples). The fit
  restarts where Omega moves by more than `RESTART_SHIFT` (a jump
  re-acquired, or a raw estimate that has moved away from it), where d_f
  moves (the excitation's force changes) and while the
  amplitude moves (its means over a window and over `N3` samples differ by
  more than `SETTLED`: the excitation's updates then carry harmonics of their
  own, measured up to a chi-square of 1e2 after a jump); it takes
  no sample for `SETTLE` memories after a restart (the loop's transient:
  the amplitude settles) and is tested once it has had one memory since.

The linear loop has all three (`HealthSettings`); the Duffing loop the
first two (`SensorHealthSettings`: its plant's own harmonics are the model's,
eq. (6)). The safety logic holds the estimates while any bit is set
(`held_on_fault`). Measured in docs/faults.md, "Health".
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .._jit import interpreted, jit
from ..estimators._window_fit import _cholesky, _forward
from ..initial import declare_initial_state, declared_initial_state

__all__ = ["COLLAPSE", "DISTORTION_CHI2", "FAULTS", "HealthPlan", "HealthSettings",
           "SensorHealthSettings", "fault_text", "health_output", "health_update",
           "held_on_fault", "sensor_health_update"]

#: The ``fault`` bits, by value.
FAULTS = {1: "stuck sensor", 2: "amplitude collapse", 4: "distortion: a hidden force limit?"}


def fault_text(fault: int) -> str:
    """The faults of the bits `fault`, in words (``'stuck sensor,
    amplitude collapse'``)."""
    return ", ".join(text for bit, text in FAULTS.items() if int(fault) & bit)


#: Amplitude below which (in x0) an unbounded force has lost the resonance.
COLLAPSE = 0.3
#: Settled amplitude: its means over a window and over `N3` within this
#: (relative; the mean squares within twice it).
SETTLED = 0.1
#: Floor of the noise's standard deviation, in x0 (noise-free runs).
FLOOR = 1e-6
#: Chi-square (2 dof) of the third harmonic above which it is a distortion:
#: white noise exceeds it with probability exp(-25 / 2) = 4e-6 per memory.
DISTORTION_CHI2 = 25.0
#: Memory of the harmonic fit (samples), the memories it waits after a
#: restart before it takes samples, the relative move of Omega that restarts
#: it, and the samples in a row over the threshold that make a distortion.
N3, SETTLE, RESTART_SHIFT, PERSIST = 1000, 1.0, 5e-3, 100
#: Samples between two tests of the harmonic (each solves the 5 x 5 fit).
CHECK = 25

# state layout: the fading mean square of y, the share of samples at the
# force bound, the flags, Omega of the fit, samples since its restart, the
# last two innovations, the fading mean of their second difference squared,
# samples in a row over the threshold, then the fit's normal equations
# (5 x 5 lower triangle, 15 numbers) and right-hand side (5)
_P2, _SAT, _FLAGS, _OMEGA, _N, _E1, _E2, _D2, _OVER, _BAD, _P2S, _DREF, _G, _B = \
    range(14)
_B = _G + 15
N_STATE = _B + 5
_NB = 5  # cos, sin of the fundamental, 1, cos, sin of the third harmonic


@jit
def health_output(xh, stuck: float) -> float:
    """The ``fault`` bits at this sample: the gate's `stuck` (1) and the
    standing collapse (2) and distortion (4) of the state."""
    return (1.0 if stuck > 0.5 else 0.0) + xh[_FLAGS]


@jit
def _third_harmonic_chi2(xh, floor2: float) -> float:
    """Chi-square of the fit's third harmonic against its covariance (0
    where the normal equations are not positive definite); the noise
    variance at least `floor2` (noise-free runs).

    With the harmonic's columns last, the Cholesky factor L of the normal
    equations G gives it at once: the fit's explained sum of squares is
    |L^-1 b|**2 and the fit without the harmonic explains the leading
    entries' part, so the harmonic's chi-square (its coefficients against
    their covariance block) is the last two entries' squares over the noise.
    """
    G = np.zeros((_NB, _NB))
    k = _G
    for i in range(_NB):
        for j in range(i + 1):
            G[i, j] = G[j, i] = xh[k]
            k += 1
    n_eff = G[2, 2]  # the sum of the weights (the constant's column)
    sigma2 = max(xh[_D2] / 6.0, floor2)  # white: E (second difference)**2 = 6 sigma**2
    L, ok = _cholesky(G)
    if not (ok and n_eff > _NB):
        return 0.0
    z = _forward(L, xh[_B:_B + _NB].reshape((_NB, 1)))
    # exponential weights: cov = sigma2 G^-1 (sum w**2 x x^T) G^-1 ~ sigma2 G^-1 / (2 - a)
    return (z[3, 0] ** 2 + z[4, 0] ** 2) * (2.0 - 1.0 / N3) / sigma2


class HealthPlan(NamedTuple):
    """What `health_update` needs (`HealthSettings.args`): eta, the
    amplitude set point x0, the force bound u_max and the collapse's memory
    n (a longest window)."""

    eta: float
    x0: float
    u_max: float
    n: int


@jit
def _force_at_bound(xh, u: float, u_max: float, alpha: float) -> None:
    """The share of samples with the commanded force at its bound (fading
    mean, weight `alpha`), in place."""
    at_bound = 1.0 if abs(u) >= u_max * (1.0 - 1e-12) else 0.0
    xh[_SAT] += alpha * (at_bound - xh[_SAT])


@jit
def _power_update(xh, y: float, alpha: float) -> None:
    """The fading mean <y**2> (weight `alpha`) of the collapse, in place."""
    xh[_P2] += alpha * (y * y - xh[_P2])


@jit
def _collapse_flag(xh, x0: float) -> float:
    """2.0 where the amplitude sqrt(2 <y**2>) is below `COLLAPSE` x0 while
    the force is not at its bound (fewer than half the samples), else 0."""
    if math.sqrt(2.0 * max(xh[_P2], 0.0)) < COLLAPSE * x0 and xh[_SAT] < 0.5:
        return 2.0
    return 0.0


@jit
def health_update(xh, y: float, u: float, xhat: float, vhat: float, m_f: float,
                  d_f: float, c_f: float, m_hat: float, c_hat: float, valid: float,
                  p) -> None:
    """Advance the health state by one sample in place: `y` the used
    position (NaN where the gate used none: no update of the fits), `u` the
    commanded force, (`xhat`, `vhat`) the observer's state, (m_f, d_f, c_f)
    the parameters in use, (m_hat, c_hat, valid) the estimator's raw ones, `p`
    its `HealthPlan`. The harmonic fit restarts
    where Omega or d_f moves (the excitation changes: a transient), or where a valid raw estimate puts omega_0 more than
    `RESTART_SHIFT` from it (the plant changed, the loop has not followed
    yet: the observer's phase is then not the oscillation's); while the raw
    estimate has not been valid for less than 2 `n` samples (a jump being
    re-acquired) its test waits and the distortion flag stays as it was."""
    eta, x0, u_max, n = p.eta, p.x0, p.u_max, p.n
    alpha = 1.0 / n
    _force_at_bound(xh, u, u_max, alpha)
    omega = eta * math.sqrt(c_f / m_f) if m_f > 0 and c_f > 0 else 0.0
    trusted = valid > 0.5 and m_hat > 0 and c_hat > 0 and omega > 0
    moved = trusted and abs(eta * math.sqrt(c_hat / m_hat) - omega) > RESTART_SHIFT * omega
    # the amplitude still moving (its means over a window and over the fit's
    # memory differ): the excitation's updates then carry harmonics of their own
    moved = moved or abs(xh[_P2] - xh[_P2S]) > 2.0 * SETTLED * xh[_P2S]
    moved = moved or abs(d_f - xh[_DREF]) > RESTART_SHIFT * xh[_DREF]
    if moved or xh[_OMEGA] <= 0 or \
            abs(omega - xh[_OMEGA]) > RESTART_SHIFT * xh[_OMEGA]:
        xh[_OMEGA], xh[_DREF] = omega, d_f  # a new excitation: the fit restarts
        xh[_N] = xh[_OVER] = 0.0
        xh[_G:_B + _NB] = 0.0
    if math.isfinite(y) and omega > 0:
        _power_update(xh, y, alpha)
        lam = 1.0 - 1.0 / N3
        xh[_P2S] = lam * xh[_P2S] + (1.0 - lam) * y * y
        e = y - xhat
        if xh[_N] >= 2:
            d2 = e - 2.0 * xh[_E1] + xh[_E2]
            xh[_D2] = lam * xh[_D2] + (1.0 - lam) * d2 * d2
        xh[_E2], xh[_E1] = xh[_E1], e
        if xh[_N] >= SETTLE * N3:  # the transient of a restart has passed
            q = -vhat / omega
            r = math.sqrt(xhat * xhat + q * q)
            if r > 0:  # cos, sin of the phase atan2(q, xhat), and of three times it
                c, sn = xhat / r, q / r
                phi = (c, sn, 1.0, c * (4.0 * c * c - 3.0), sn * (3.0 - 4.0 * sn * sn))
                k = _G
                for i in range(_NB):
                    for j in range(i + 1):
                        xh[k] = lam * xh[k] + phi[i] * phi[j]
                        k += 1
                    xh[_B + i] = lam * xh[_B + i] + phi[i] * y
        xh[_N] += 1.0
    flags = _collapse_flag(xh, x0)
    xh[_BAD] = 0.0 if trusted else xh[_BAD] + 1.0
    if 0 < xh[_BAD] < 2 * n:  # no raw estimate explains the window (a jump?): wait
        flags += 4.0 if xh[_FLAGS] >= 4.0 else 0.0
    else:
        if xh[_N] < (SETTLE + 1.0) * N3:
            xh[_OVER] = 0.0
        elif int(xh[_N]) % CHECK == 0:  # the test every CHECK samples
            if _third_harmonic_chi2(xh, (FLOOR * x0) ** 2) > DISTORTION_CHI2:
                xh[_OVER] += CHECK
            else:
                xh[_OVER] = 0.0
        if xh[_OVER] >= PERSIST:
            flags += 4.0
    xh[_FLAGS] = flags


@dataclass(frozen=True)
class HealthSettings:
    """Settings of the linear loop's health block (see the module)."""

    dt: float
    eta: float
    x0: float
    u_max: float
    n: int  # the collapse's memory: a longest window

    #: Its output reads the gate's ``stuck`` of this sample.
    feedthrough = True

    @classmethod
    def from_scenario(cls, s) -> "HealthSettings":
        from .controllers import force_bound

        return cls(float(s.dt), float(s.eta), float(s.amplitude), force_bound(s),
                   int(s.longest_window))

    def state_labels(self) -> list:
        g = [f"G[{i}][{j}]" for i in range(_NB) for j in range(i + 1)]
        return (["y2_mean", "at_bound", "flags", "Omega", "n_fit", "e[1]", "e[2]",
                 "d2_mean", "over", "untrusted", "y2_slow", "d_fit"] + g
                + [f"b[{i}]" for i in range(_NB)])

    def initial_state(self, scenario=None) -> np.ndarray:
        x = np.zeros(N_STATE)
        x[_P2] = x[_P2S] = 0.5 * self.x0 ** 2  # started at the amplitude
        return x

    def state_bounds(self, scenario=None) -> dict:
        return {"y2_mean": (0.0, math.inf), "at_bound": (0.0, 1.0), "flags": (0.0, 6.0),
                "n_fit": (0.0, math.inf), "Omega": (0.0, math.inf),
                "d2_mean": (0.0, math.inf), "over": (0.0, math.inf),
                "untrusted": (0.0, math.inf), "y2_slow": (0.0, math.inf),
                "d_fit": (0.0, math.inf)}

    def input_labels(self) -> list:
        """The used position, the commanded force, the observer's state, the
        parameters in use, the estimator's raw ones and the gate's stuck
        flag."""
        return ["y", "u", "xhat", "vhat", "m_f", "d_f", "c_f", "m_hat", "c_hat", "valid",
                "stuck"]

    def output_labels(self) -> list:
        return ["fault"]

    def args(self) -> tuple:
        """Arguments of `health_update` after (x, y, u, xhat, vhat, m_f, d_f,
        c_f, m_hat, c_hat, valid): its `HealthPlan`."""
        return (HealthPlan(self.eta, self.x0, self.u_max, self.n),)

    def block(self, name: str = "health"):
        """The block on python-control: inputs `input_labels`, output ``fault``."""
        return _health_block(self, health_update, name)


def _health_block(settings, update, name: str):
    """The python-control face of a health block's `settings`: `update`
    (compiled where numba is: its loops cost ~30 us per sample interpreted, a
    call ~1 us) reads every input but the last, the gate's ``stuck``, which
    the output (one addition) reads."""
    import control as ct

    args, out = settings.args(), interpreted(health_output)
    n = len(settings.input_labels()) - 1

    def updfcn(t, x, u, params):
        xn = np.array(x, float)
        update(xn, *(float(v) for v in u[:n]), *args)
        return xn

    return declare_initial_state(
        ct.nlsys(updfcn, lambda t, x, u, p: np.array([out(x, float(u[n]))]),
                 inputs=settings.input_labels(), outputs=settings.output_labels(),
                 states=settings.state_labels(), dt=settings.dt, name=name),
        settings.initial_state())


@jit
def sensor_health_update(xh, y: float, u: float, p) -> None:
    """Advance the state of a loop without the distortion monitor (its
    model's own harmonics are not a fault: the Duffing loop) by one sample,
    in place: the collapse's means (`y` the used position; NaN: none), the
    standing flags. `p`: its `HealthPlan` (eta unused)."""
    alpha = 1.0 / p.n
    _force_at_bound(xh, u, p.u_max, alpha)
    if math.isfinite(y):
        _power_update(xh, y, alpha)
    xh[_FLAGS] = _collapse_flag(xh, p.x0)


@dataclass(frozen=True)
class SensorHealthSettings:
    """Settings of the health block of a loop whose plant makes harmonics of
    its own (the Duffing loop, eq. (6)): ``fault`` with the stuck sensor (1)
    and the amplitude collapse (2) of `HealthSettings`, no distortion
    monitor (a third harmonic of y is the model's there, not a clipped
    force's). The same state's first three entries."""

    dt: float
    x0: float
    u_max: float
    n: int  # the collapse's memory: a longest window

    feedthrough = True

    @classmethod
    def from_scenario(cls, s) -> "SensorHealthSettings":
        from .controllers import duffing_force_bound

        return cls(float(s.dt), float(s.amplitude), duffing_force_bound(s),
                   int(s.longest_window))

    def state_labels(self) -> list:
        return ["y2_mean", "at_bound", "flags"]

    def initial_state(self, scenario=None) -> np.ndarray:
        return np.array([0.5 * self.x0 ** 2, 0.0, 0.0])  # started at the amplitude

    def state_bounds(self, scenario=None) -> dict:
        return {"y2_mean": (0.0, math.inf), "at_bound": (0.0, 1.0), "flags": (0.0, 2.0)}

    def input_labels(self) -> list:
        """The used position, the commanded force and the gate's stuck flag."""
        return ["y", "u", "stuck"]

    def output_labels(self) -> list:
        return ["fault"]

    def args(self) -> tuple:
        """Arguments of `sensor_health_update` after (x, y, u): its `HealthPlan`."""
        return (HealthPlan(0.0, self.x0, self.u_max, self.n),)

    def block(self, name: str = "health"):
        """The block on python-control: inputs `input_labels`, output ``fault``."""
        return _health_block(self, sensor_health_update, name)


def held_on_fault(block):
    """`block` (the safety logic) reading the loop's ``fault`` too (its last
    input): where a fault stands, its ``valid`` input reads 0, so it holds
    the values it trusts."""
    import control as ct

    declared = declared_initial_state(block)
    inputs = list(block.input_labels)
    i_valid, n_in = inputs.index("valid"), len(inputs)

    def signals(u):
        v = np.array(u[:n_in], float)
        if u[n_in] != 0:
            v[i_valid] = 0.0
        return v

    wrapped = ct.nlsys(lambda t, x, u, p: block.updfcn(t, x, signals(u), p),
                       lambda t, x, u, p: block.outfcn(t, x, signals(u), p),
                       inputs=inputs + ["fault"], outputs=block.output_labels,
                       states=block.state_labels, dt=block.dt, params=block.params,
                       name=block.name)
    return wrapped if declared is None else declare_initial_state(wrapped, declared)
