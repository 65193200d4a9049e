"""Luenberger velocity observer of Section 3.3, discretised at `dt`.

Only the position is sensed; the observer reconstructs (x, v) from y and u
with the model m x'' + d x' + c x = u rebuilt from the current estimates at
every sample. It is the discrete (predictor) observer of the ZOH model::

    xhat[k+1] = Phi xhat[k] + Gamma u[k] + L (y[k] - xhat_1[k])

with both eigenvalues of Phi - L C at exp(-delta_obs dt): the aperiodic
limit (double real pole at -delta_obs) of the continuous observer of
Section 3.3, mapped by z = exp(s dt). The output at sample k is the estimate
of x(t_k) from y up to k-1 (no direct feedthrough).
"""

from __future__ import annotations

import math

import control as ct
from dataclasses import dataclass

import numpy as np

from .._jit import jit
from .._validation import check_positive
from ..initial import declare_initial_state
from ..models import duffing_force
from ..sampling import oscillator_zoh

__all__ = ["HighGainSettings", "LuenbergerSettings", "RATE_PRECEDENCE", "delta_obs_of",
           "high_gain_observer", "high_gain_update", "luenberger_gain",
           "luenberger_observer", "luenberger_update", "observer_step", "overridden_by"]


@jit
def luenberger_gain(Phi, p1: float, p0: float) -> np.ndarray:
    """Return L so that det(zI - (Phi - L C)) = z**2 + p1 z + p0, C = [1, 0].

    Closed-form Ackermann formula for the 2x2 case; requires Phi[0, 1] != 0
    (observability from the position).
    """
    l1 = Phi[0, 0] + Phi[1, 1] + p1
    l2 = (p0 - (Phi[0, 0] - l1) * Phi[1, 1] + Phi[0, 1] * Phi[1, 0]) / Phi[0, 1]
    L = np.empty(2)
    L[0], L[1] = l1, l2
    return L


#: Ports of the observers: the sensed y, the force, the estimates in use.
LUENBERGER_INPUTS = ["y", "u", "m_f", "d_f", "c_f"]
HIGH_GAIN_INPUTS = ["y", "u", "a2_f", "a3_f"]
OBSERVER_OUTPUTS = ["xhat", "vhat"]

#: The observer's rate settings in their precedence (`observer_rate`): each
#: is used only while every setting before it is None, so a setting is
#: overridden by those before it.
RATE_PRECEDENCE = ("delta_obs", "obs_ratio", "obs_factor")


def overridden_by(name: str, scenario) -> list:
    """The (setting, value) pairs of `scenario` that override the observer
    rate setting `name` (empty if it acts, or is no rate setting)."""
    if name not in RATE_PRECEDENCE:
        return []
    before = RATE_PRECEDENCE[:RATE_PRECEDENCE.index(name)]
    return [(k, getattr(scenario, k)) for k in before
            if getattr(scenario, k, None) is not None]


@jit
def observer_rate(m: float, d: float, delta_obs: float, obs_factor: float,
                  c: float = 0.0, obs_ratio: float = 0.0) -> float:
    """Kernel of `delta_obs_of`; ``delta_obs <= 0`` and ``obs_ratio <= 0``
    mean "not set"."""
    if delta_obs > 0:
        return delta_obs
    if obs_ratio > 0:
        return obs_ratio * math.sqrt(c / m)
    return obs_factor * d / (2.0 * m)


def delta_obs_of(m: float, d: float, delta_obs, obs_factor: float,
                 c: float = 0.0, obs_ratio=None) -> float:
    """Observer decay rate: `delta_obs` if set, else ``obs_ratio * omega_0``
    (omega_0 = sqrt(c/m)) if `obs_ratio` is set, else obs_factor d/(2m)."""
    return observer_rate(float(m), float(d),
                         0.0 if delta_obs is None else float(delta_obs),
                         float(obs_factor), float(c),
                         0.0 if obs_ratio is None else float(obs_ratio))


@jit
def observer_step(xhat, y: float, u: float, m: float, d: float, c: float,
                  dt: float, delta_obs: float):
    """Advance the observer state by one sample (kernel of the block).

    Parameters
    ----------
    xhat : ndarray, shape (2,)
        Current estimate of (x, v) at t_k.
    y, u : float
        Sensed position at t_k and input held over [t_k, t_{k+1}).
    m, d, c : float
        Model parameters (current estimates), positive.
    dt : float
        Sample time in s.
    delta_obs : float
        Decay rate in 1/s of the double observer pole.

    Returns
    -------
    ndarray, shape (2,)
        Estimate of (x, v) at t_{k+1}.
    """
    Phi, Gamma = oscillator_zoh(m, d, c, dt)
    zp = math.exp(-delta_obs * dt)
    L = luenberger_gain(Phi, -2.0 * zp, zp * zp)
    e = y - xhat[0]
    xn = np.empty(2)  # Phi @ xhat + Gamma u + L e, written out (see zoh_step)
    for i in range(2):
        xn[i] = Phi[i, 0] * xhat[0] + Phi[i, 1] * xhat[1] + Gamma[i] * u + L[i] * e
    return xn


@jit
def high_gain_update(x, y: float, uk: float, a2: float, a3: float, D: float,
                     eps: float, delta_obs: float, obs_factor: float, dt: float):
    """Update kernel of `high_gain_observer` (``delta_obs <= 0``: follow D)."""
    # 2D = d/m with m = 1: observer_rate(1, 2D, ...) = obs_factor * D
    rate = observer_rate(1.0, 2.0 * D, delta_obs, obs_factor)
    force = uk - duffing_force(x[0], a2, a3, eps)
    if not math.isfinite(force):  # guard: fall back to the linear part
        force = uk
    return observer_step(x, y, force, 1.0, 2.0 * D, 1.0, dt, rate)


def observer_initial_state(scenario) -> np.ndarray:
    """The state an observer starts from: at the known initial deflection
    x0, the velocity unknown (0)."""
    return np.array([float(scenario.x0), 0.0])


def luenberger_observer(
    dt: float,
    *,
    delta_obs: float | None = None,
    obs_factor: float = 10.0,
    obs_ratio: float | None = None,
    name: str = "observer",
    **kwargs,
) -> ct.NonlinearIOSystem:
    """Create the Luenberger velocity observer of Section 3.3.

    Parameters
    ----------
    dt : float
        Sample time in s; must be positive.
    delta_obs : float, optional
        Observer decay rate in 1/s; both poles at the aperiodic limit
        -delta_obs. None (default) follows ``obs_factor`` times the current
        estimate of delta = d_f / (2 m_f) (Table 1: 10 delta). Also a
        ``params`` key, so it can be changed per simulation.
    obs_factor : float, optional
        Multiple of delta used when `delta_obs` and `obs_ratio` are None
        (``params`` key).
    obs_ratio : float, optional
        If set (and `delta_obs` is None): the decay rate is obs_ratio times
        the current omega_0 = sqrt(c_f / m_f) (``params`` key).
    name : str, optional
        System name used in specs such as ``'observer.xhat'``.
    **kwargs
        Passed to `control.nlsys`.

    Returns
    -------
    obs : `control.NonlinearIOSystem`
        Discrete-time system, inputs ``['y', 'u', 'm_f', 'd_f', 'c_f']``,
        outputs ``['xhat', 'vhat']``, states ``['xhat', 'vhat']``.

    Raises
    ------
    ValueError
        If `dt`, `delta_obs` or `obs_factor` is not positive and finite.

    Notes
    -----
    The gain is recomputed at every sample in closed form
    (`luenberger_gain`), which equals ``ct.acker`` for the same poles.

    Examples
    --------
    >>> obs = luenberger_observer(dt=3.6e-6, delta_obs=1.5e3)
    >>> obs.output_labels
    ['xhat', 'vhat']
    """
    dt = check_positive("dt", dt)
    if delta_obs is not None:
        check_positive("delta_obs", delta_obs)
    check_positive("obs_factor", obs_factor)
    if obs_ratio is not None:
        check_positive("obs_ratio", obs_ratio)

    def updfcn(t, x, u, params):
        y, uk, m, d, c = (float(v) for v in u)
        rate = delta_obs_of(m, d, params.get("delta_obs"), params["obs_factor"], c,
                            params.get("obs_ratio"))
        return observer_step(np.asarray(x, float), y, uk, m, d, c, dt, rate)

    def outfcn(t, x, u, params):
        return x

    kwargs.setdefault("inputs", LUENBERGER_INPUTS)
    kwargs.setdefault("outputs", OBSERVER_OUTPUTS)
    kwargs.setdefault("states", ["xhat", "vhat"])
    params = {"delta_obs": delta_obs, "obs_factor": obs_factor,
              "obs_ratio": obs_ratio}
    return declare_initial_state(
        ct.nlsys(updfcn, outfcn, dt=dt, name=name, params=params, **kwargs),
        observer_initial_state)


def high_gain_observer(
    dt: float,
    *,
    D: float = 0.1,
    eps: float = 0.01,
    delta_obs: float | None = None,
    obs_factor: float = 10.0,
    name: str = "observer",
    **kwargs,
) -> ct.NonlinearIOSystem:
    """Create the high-gain observer of Section 4.3 for the Duffing model (6).

    The observer carries the nonlinear model with the current estimates;
    for weak nonlinearity (eps << 1) its error dynamics are those of the
    linear part, so it is tuned like the Luenberger observer: a double pole
    at -delta_obs, by default obs_factor * D * omega_0 (Table 2: 10 D omega_0
    = 1). Discretised as the ZOH observer of the linear part (m = 1, d = 2D,
    c = 1) with the nonlinear force -eps (a2 xhat**2 + a3 xhat**3) held over
    the sample as an additional input: the same kernel, `observer_step`.

    Parameters
    ----------
    dt : float
        Sample time; must be positive.
    D, eps : float, optional
        Known coefficients of (6) (``params`` keys shared with the plant).
    delta_obs : float, optional
        Observer decay rate; None follows ``obs_factor * D`` (omega_0 = 1).
    obs_factor : float, optional
        Multiple of D omega_0 used when `delta_obs` is None.
    name : str, optional
        System name.
    **kwargs
        Passed to `control.nlsys`.

    Returns
    -------
    obs : `control.NonlinearIOSystem`
        Inputs ``['y', 'u', 'a2_f', 'a3_f']``, outputs and states
        ``['xhat', 'vhat']``.
    """
    dt = check_positive("dt", dt)
    check_positive("D", D)
    check_positive("eps", eps)
    if delta_obs is not None:
        check_positive("delta_obs", delta_obs)
    check_positive("obs_factor", obs_factor)

    def updfcn(t, x, u, params):
        y, uk, a2, a3 = (float(v) for v in u)
        delta = params.get("delta_obs")
        return high_gain_update(np.asarray(x, float), y, uk, a2, a3,
                                float(params["D"]), float(params["eps"]),
                                0.0 if delta is None else float(delta),
                                float(params["obs_factor"]), dt)

    def outfcn(t, x, u, params):
        return x

    kwargs.setdefault("inputs", HIGH_GAIN_INPUTS)
    kwargs.setdefault("outputs", OBSERVER_OUTPUTS)
    kwargs.setdefault("states", ["xhat", "vhat"])
    params = {"D": D, "eps": eps, "delta_obs": delta_obs, "obs_factor": obs_factor}
    return declare_initial_state(
        ct.nlsys(updfcn, outfcn, dt=dt, name=name, params=params, **kwargs),
        observer_initial_state)


@jit
def luenberger_update(x, y: float, u: float, m: float, d: float, c: float,
                      delta_obs: float, obs_factor: float, obs_ratio: float,
                      dt: float):
    """Update kernel of `luenberger_observer`: the decay rate of the current
    estimates (`observer_rate`; 0 = not set), then `observer_step`."""
    return observer_step(x, y, u, m, d, c, dt,
                         observer_rate(m, d, delta_obs, obs_factor, c, obs_ratio))


class _ObserverState:
    """What both observers' settings share: the state (xhat, vhat), its start
    and bounds, the outputs (the state)."""

    n_state = 2

    def initial_state(self, scenario) -> np.ndarray:
        return observer_initial_state(scenario)

    def state_bounds(self, scenario) -> dict:
        """What a restored state may hold (`rtcontrol.loops.checkpoint`):
        xhat within 1e3 amplitudes, vhat within 1e3 amplitudes per sample
        at the Nyquist rate (no real estimate comes near either)."""
        a = 1e3 * float(scenario.amplitude)
        return {"xhat": (-a, a), "vhat": (-a * math.pi / self.dt, a * math.pi / self.dt)}

    def state_labels(self) -> list:
        return ["xhat", "vhat"]

    def output_labels(self) -> list:
        return list(OBSERVER_OUTPUTS)


@dataclass(frozen=True)
class LuenbergerSettings(_ObserverState):
    """Settings of `luenberger_observer` (Section 3.3); state (xhat, vhat)."""

    dt: float
    delta_obs: float | None
    obs_factor: float
    obs_ratio: float | None

    @classmethod
    def from_scenario(cls, s) -> "LuenbergerSettings":
        return cls(s.dt, s.delta_obs, s.obs_factor, s.obs_ratio)

    def args(self) -> tuple:
        """Arguments of `luenberger_update` after (x, y, u, m, d, c)."""
        return (0.0 if self.delta_obs is None else float(self.delta_obs),
                float(self.obs_factor),
                0.0 if self.obs_ratio is None else float(self.obs_ratio),
                float(self.dt))


    def input_labels(self) -> list:
        return list(LUENBERGER_INPUTS)


    def block(self, name: str = "observer"):
        return luenberger_observer(self.dt, delta_obs=self.delta_obs,
                                   obs_factor=self.obs_factor,
                                   obs_ratio=self.obs_ratio, name=name)


@dataclass(frozen=True)
class HighGainSettings(_ObserverState):
    """Settings of `high_gain_observer` (Section 4.3); state (xhat, vhat)."""

    dt: float
    D: float
    eps: float
    delta_obs: float | None
    obs_factor: float

    @classmethod
    def from_scenario(cls, s) -> "HighGainSettings":
        return cls(s.dt, s.D, s.eps, s.delta_obs, s.obs_factor)

    def args(self) -> tuple:
        """Arguments of `high_gain_update` after (x, y, u, a2, a3)."""
        return (float(self.D), float(self.eps),
                0.0 if self.delta_obs is None else float(self.delta_obs),
                float(self.obs_factor), float(self.dt))


    def input_labels(self) -> list:
        return list(HIGH_GAIN_INPUTS)


    def block(self, name: str = "observer"):
        return high_gain_observer(self.dt, D=self.D, eps=self.eps,
                                  delta_obs=self.delta_obs,
                                  obs_factor=self.obs_factor, name=name)
