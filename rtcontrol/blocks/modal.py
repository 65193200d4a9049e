"""The two-mass loop's hold, observer and controller blocks.

Each block's settings object owns its kernel, state layout and
python-control block, as the SISO blocks do (`rtcontrol.blocks.safety`,
`rtcontrol.blocks.observers`, `rtcontrol.blocks.controllers`); `rtcontrol.loops.twomass`
joins them.

- `ModalHoldSettings`: the safety logic. The model in use (``<p>_f``) takes
  the estimate only while every tracked mode's frequency and damping ratio
  are identified (relative standard errors at most `w_se_max`,
  `zeta_se_max`) and the latest window is consistent (no misfit across a
  parameter step); otherwise it holds the last (``held`` = 1).
- `ModalObserverSettings`: the observer of the two-mass ZOH model rebuilt
  from the model in use, one pole pair placed per mode in closed form
  (`rtcontrol._modal.place_pole_pairs`).
- `ModalControllerSettings`: every N_exc samples the matching excitation of
  each tracked mode (`modal_excitation`, Section 3.1 in modal
  coordinates), superposed; each force component is held with the ZOH
  midpoint correction of `rtcontrol.blocks.controllers.harmonic_value`.

The kernels (``modal_*``) are what the python-control blocks and the compiled
driver (`rtcontrol.loops.twomass_fast`) both call.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from .._jit import jit
from .._modal import twomass_model
from .._validation import check_integer, check_nonnegative, check_positive
from ..initial import declare_initial_state
from .controllers import harmonic_value, matching_excitation
from ..mimo import TWOMASS_PARAMETERS, initial_deflection, twomass_parameters

__all__ = ["ModalControllerSettings", "ModalHoldSettings", "ModalObserverSettings",
           "modal_controller_output", "modal_controller_update", "modal_design",
           "modal_excitation", "modal_force", "modal_hold_update", "modal_observer_update",
           "model_in_use"]

_F = [f"{p}_f" for p in TWOMASS_PARAMETERS]


def _check_tracked(tracked) -> tuple:
    """The tracked mode indices: a non-empty set of 0 (lower), 1 (upper)."""
    t = tuple(tracked)
    if not t or len(set(t)) != len(t) or not set(t) <= {0, 1}:
        raise ValueError(f"tracked must be distinct mode indices from (0, 1); "
                         f"got tracked={tracked!r}")
    return t


@functools.lru_cache(maxsize=32)
def model_in_use(theta: tuple, dt: float, obs_ratio: float):
    """(Phi, Gamma, L_obs, omega, shapes) of parameters `theta`
    (`rtcontrol._modal.twomass_model`: the ZOH model, its observer gain with
    decay rate ``obs_ratio * omega_i`` per mode, its modes); cached, since
    the model changes only at a fit."""
    model = twomass_model(np.array(theta, float), float(dt), float(obs_ratio))
    for a in model:
        a.flags.writeable = False
    return model


@jit
def modal_force(q, v, theta, shapes, mode: int, x_set: float, eta: float,
                amp_gain: float):
    """The matching excitation of Section 3.1 for one mode: (F1, F2, Omega),
    force phasors u(t) = Re{F exp(j Omega (t - t_a))} on both masses.

    In mass-normalised modal coordinates mode i is eta'' + 2 zeta_i w_i
    eta' + w_i**2 eta = phi_i^T u; the force u = M phi_i f reaches mode i
    alone; the SISO law (`matching_excitation`, m = 1, d = phi_i^T D phi_i,
    c = phi_i^T K phi_i) on the modal state (phi_i^T M q, phi_i^T M v) gives
    f, the set point the mode's largest physical amplitude `x_set` (modal
    x_set / max |phi_i|)."""
    m1, m2, c1, c12, c2, d1, d2 = (theta[0], theta[1], theta[2], theta[3], theta[4],
                                   theta[5], theta[6])
    p0, p1 = shapes[0, mode], shapes[1, mode]
    Mp0, Mp1 = m1 * p0, m2 * p1
    eta_q = Mp0 * q[0] + Mp1 * q[1]
    eta_v = Mp0 * v[0] + Mp1 * v[1]
    d_i = d1 * p0 * p0 + d2 * p1 * p1
    c_i = (c1 + c12) * p0 * p0 - 2.0 * c12 * p0 * p1 + (c2 + c12) * p1 * p1
    f, Omega = matching_excitation(eta_q, eta_v, 1.0, d_i, c_i, eta,
                                   x_set / max(abs(p0), abs(p1)), amp_gain)
    return Mp0 * f, Mp1 * f, Omega


def modal_excitation(q, v, M, D, K, phi, mode: int, x_set: float, eta: float = 1.0,
                     amp_gain: float = 10.0):
    """The matching excitation of Section 3.1 for one mode: (F, Omega).

    In mass-normalised modal coordinates (`modal_analysis`'s shapes phi)
    mode i is the oscillator eta_i'' + 2 zeta_i w_i eta_i' + w_i**2 eta_i =
    phi_i^T u; the force u = M phi_i f reaches mode i alone (phi_j^T M phi_i
    = 0), so the SISO law (`rtcontrol.blocks.controllers.matching_excitation`,
    m = 1, d = phi_i^T D phi_i, c = phi_i^T K phi_i) on the modal state
    (phi_i^T M q, phi_i^T M v) gives f's phasor (`modal_force`).
    The set point `x_set` is the mode's largest physical amplitude (its modal
    amplitude x_set / max |phi_i|).

    Returns
    -------
    F : ndarray of complex, shape (2,)
        Force phasors: u(t) = Re{F exp(j Omega (t - t_a))}.
    Omega : float
    """
    check_integer("mode", mode, 0, np.asarray(phi).shape[1] - 1)
    theta = np.array([*twomass_parameters(M, D, K).values()], float)
    F1, F2, Omega = modal_force(np.asarray(q, float), np.asarray(v, float), theta,
                                np.ascontiguousarray(phi, float), int(mode), float(x_set),
                                float(eta), float(amp_gain))
    return np.array([F1, F2]), Omega


@jit
def modal_hold_update(x, fit, w_se, zeta_se, fitted: bool, consistent: bool, tracked,
                      w_se_max: float, zeta_se_max: float):
    """Update kernel of the safety block (`ModalHoldSettings`): the fit and
    ``held`` 0 where it is fitted, consistent and every tracked mode
    identified, else the last model and ``held`` 1."""
    ok = fitted and consistent
    for i in tracked:
        ok = ok and w_se[i] <= w_se_max and zeta_se[i] <= zeta_se_max
    out = np.empty(8)
    for j in range(7):
        out[j] = fit[j] if ok else x[j]
    out[7] = 0.0 if ok else 1.0
    return out


@jit
def modal_observer_update(x, y1: float, y2: float, u1: float, u2: float, Phi, Gam, Lo):
    """Update kernel of the observer (`ModalObserverSettings`): Phi x + Gamma
    u + L (y - C x) by explicit sums."""
    e1, e2 = y1 - x[0], y2 - x[1]
    xn = np.empty(4)
    for i in range(4):
        acc = 0.0
        for j in range(4):
            acc += Phi[i, j] * x[j]
        xn[i] = acc + Gam[i, 0] * u1 + Gam[i, 1] * u2 + Lo[i, 0] * e1 + Lo[i, 1] * e2
    return xn


@jit
def modal_design(q, v, theta, shapes, tracked, x_set: float, eta: float, amp_gain: float,
                 t: float, N_exc: int):
    """The controller's state right after an update at `t` from the state
    (q, v): per tracked mode (F1_re, F2_re, F1_im, F2_im, Omega)
    (`modal_force`), then t_a and the sample count."""
    x = np.empty(5 * len(tracked) + 2)
    for k in range(len(tracked)):
        F1, F2, Omega = modal_force(q, v, theta, shapes, tracked[k], x_set, eta, amp_gain)
        x[5 * k], x[5 * k + 1], x[5 * k + 2], x[5 * k + 3] = F1.real, F2.real, F1.imag, F2.imag
        x[5 * k + 4] = Omega
    x[-2], x[-1] = t, 1 % N_exc
    return x


@jit
def modal_controller_update(x, t: float, q, v, theta, shapes, tracked, x_set: float,
                            eta: float, amp_gain: float, N_exc: int):
    """Update kernel of the controller (`ModalControllerSettings`): a new
    design every N_exc samples, else the count advanced."""
    if int(x[-1]) == 0:
        return modal_design(q, v, theta, shapes, tracked, x_set, eta, amp_gain, t, N_exc)
    xn = x.copy()
    xn[-1] = (int(x[-1]) + 1) % N_exc
    return xn


@jit
def modal_controller_output(x, t: float, n_tracked: int, dt: float, u_max: float):
    """(u1, u2) held over [t, t + dt): each mode's phasors sampled with the
    ZOH midpoint correction (`harmonic_value`), superposed, each force
    clipped to +-`u_max` (the limit the controller knows)."""
    one = np.ones(1)
    re, im = np.empty(1), np.empty(1)
    tau = t - x[-2]
    u1 = u2 = 0.0
    for k in range(n_tracked):
        Omega = x[5 * k + 4]
        re[0], im[0] = x[5 * k], x[5 * k + 2]
        u1 += harmonic_value(re, im, one, Omega, tau, dt)
        re[0], im[0] = x[5 * k + 1], x[5 * k + 3]
        u2 += harmonic_value(re, im, one, Omega, tau, dt)
    return min(max(u1, -u_max), u_max), min(max(u2, -u_max), u_max)


def _state_block(settings, name: str, update):
    """The discrete python-control block of `settings` whose outputs are its
    state: ``update(x, u)`` the next state, its start the one the settings
    declare."""
    import control as ct

    block = ct.nlsys(lambda t, x, u, params: update(x, u),
                     lambda t, x, u, params: np.asarray(x, float),
                     inputs=settings.input_labels(), outputs=settings.output_labels(),
                     states=settings.state_labels(), dt=settings.dt, name=name)
    return declare_initial_state(block, settings.initial_state)

@dataclass(frozen=True)
class ModalHoldSettings:
    """The two-mass loop's safety block: which fit the model takes.

    Parameters
    ----------
    dt : float
    nominal : tuple of 7 float
        The model in use until the first accepted fit.
    tracked : tuple of int
        Modes (0: the lower) whose frequency and damping must be identified.
    w_se_max, zeta_se_max : float
        Largest relative standard errors (`rtcontrol.estimators.mimo_oe.
        standard_errors`) of a tracked mode's frequency and damping ratio at
        which the estimate is taken.

    Notes
    -----
    State: the model in use (7 parameters) and ``held``.
    """

    dt: float
    nominal: tuple
    tracked: tuple
    w_se_max: float
    zeta_se_max: float

    def __post_init__(self):
        check_positive("dt", self.dt)
        _check_tracked(self.tracked)
        check_positive("w_se_max", self.w_se_max)
        check_positive("zeta_se_max", self.zeta_se_max)

    @classmethod
    def from_scenario(cls, s) -> "ModalHoldSettings":
        return cls(s.dt, tuple(float(getattr(s, p)) for p in TWOMASS_PARAMETERS),
                   s.tracked_modes, s.w_se_max, s.zeta_se_max)

    def state_labels(self) -> list:
        return [*TWOMASS_PARAMETERS, "held"]

    def initial_state(self, scenario=None) -> np.ndarray:
        return np.array([*self.nominal, 1.0])

    def args(self) -> tuple:
        """`modal_hold_update`'s settings: tracked modes, w_se_max, zeta_se_max."""
        return (np.array(self.tracked, np.int64), float(self.w_se_max),
                float(self.zeta_se_max))

    def update(self, x, fit, w_se, zeta_se, fitted, consistent=True) -> np.ndarray:
        c = np.ascontiguousarray
        return modal_hold_update(c(x, float), c(fit, float), c(w_se, float), c(zeta_se, float),
                                 bool(fitted), bool(consistent), *self.args())

    def input_labels(self) -> list:
        """The fit's parameters, its modal standard errors, fitted, consistent."""
        from ..estimators.mimo_oe import MODAL

        return ([f"{p}_est" for p in TWOMASS_PARAMETERS]
                + [f"{q}_se" for q in MODAL] + ["fitted", "consistent"])

    def output_labels(self) -> list:
        return [*_F, "held"]

    def block(self, name: str = "safety"):
        return _state_block(self, name, lambda x, u: self.update(
            x, u[:7], u[7:9], u[9:11], u[11] > 0.5, u[12] > 0.5))


@dataclass(frozen=True)
class ModalObserverSettings:
    """The Luenberger observer of the two-mass ZOH model in use.

    x_(k+1) = Phi x_k + Gamma u_k + L (y_k - C x_k), (Phi, Gamma, L) from
    the model in use (`model_in_use`); output x_k (the prediction from
    y up to k - 1), state (q1, q2, v1, v2).
    """

    dt: float
    obs_ratio: float

    def __post_init__(self):
        check_positive("dt", self.dt)
        check_positive("obs_ratio", self.obs_ratio)

    @classmethod
    def from_scenario(cls, s) -> "ModalObserverSettings":
        return cls(s.dt, s.obs_ratio)

    def state_labels(self) -> list:
        return ["qhat1", "qhat2", "vhat1", "vhat2"]

    def input_labels(self) -> list:
        return ["y1", "y2", "u1", "u2", *_F]

    def output_labels(self) -> list:
        """Its state: the observed modal coordinates and velocities."""
        return self.state_labels()

    def initial_state(self, scenario) -> np.ndarray:
        """At the known initial deflection (`initial_deflection`), velocity
        unknown (zero)."""
        return np.array([*initial_deflection(scenario), 0.0, 0.0])

    def args(self) -> tuple:
        """What the model in use is built with besides theta: (dt, obs_ratio)."""
        return (float(self.dt), float(self.obs_ratio))

    def update(self, x, y, u, theta) -> np.ndarray:
        Phi, Gam, L, _, _ = model_in_use(tuple(float(v) for v in theta), *self.args())
        return modal_observer_update(np.asarray(x, float), float(y[0]), float(y[1]),
                                     float(u[0]), float(u[1]), Phi, Gam, L)

    def block(self, name: str = "observer"):
        return _state_block(self, name, lambda x, u: self.update(x, u[:2], u[2:4], u[4:11]))


@dataclass(frozen=True)
class ModalControllerSettings:
    """The matching excitation of each tracked mode, superposed.

    Parameters
    ----------
    dt : float
    tracked : tuple of int
    N_exc : int
        Update interval in samples.
    x_set : float
        Set point of each tracked mode's largest physical amplitude in m.
    eta, amp_gain : float
        As `rtcontrol.blocks.controllers.matching_excitation`.
    obs_ratio : float
        The observer's (the model in use is shared, `model_in_use`).
    u_max : float
        Each force is clipped to +-u_max (the limit the controller knows;
        inf: none).

    Notes
    -----
    State: per tracked mode (F1_re, F2_re, F1_im, F2_im, Omega), then the
    anchor time t_a and the samples since the last update.
    """

    dt: float
    tracked: tuple
    N_exc: int
    x_set: float
    eta: float
    amp_gain: float
    obs_ratio: float
    u_max: float = math.inf

    def __post_init__(self):
        check_positive("dt", self.dt)
        _check_tracked(self.tracked)
        check_integer("N_exc", self.N_exc, 1)
        check_positive("x_set", self.x_set)
        check_positive("eta", self.eta)
        check_nonnegative("amp_gain", self.amp_gain)
        if self.u_max != math.inf:
            check_positive("u_max", self.u_max)

    @classmethod
    def from_scenario(cls, s) -> "ModalControllerSettings":
        u_max = math.inf if s.u_max is None else float(s.u_max)
        return cls(s.dt, s.tracked_modes, s.N_exc, s.x0, s.eta, s.amp_gain, s.obs_ratio,
                   u_max)

    def state_labels(self) -> list:
        per = [f"mode{i + 1}_{s}" for i in self.tracked
               for s in ("F1_re", "F2_re", "F1_im", "F2_im", "Omega")]
        return per + ["t_a", "count"]

    def args(self) -> tuple:
        """`modal_controller_update`'s settings after the shapes: tracked
        modes, x_set, eta, amp_gain, N_exc."""
        return (np.array(self.tracked, np.int64), float(self.x_set), float(self.eta),
                float(self.amp_gain), int(self.N_exc))

    def output_args(self) -> tuple:
        """`modal_controller_output`'s settings: (number of tracked modes, dt,
        u_max)."""
        return (len(self.tracked), float(self.dt), float(self.u_max))

    def design(self, q, v, theta, t: float) -> np.ndarray:
        """The state right after an update at `t` from the state (q, v)."""
        theta = tuple(float(p) for p in theta)
        shapes = model_in_use(theta, self.dt, self.obs_ratio)[4]
        tracked, x_set, eta, amp_gain, N_exc = self.args()
        return modal_design(np.asarray(q, float), np.asarray(v, float), np.array(theta),
                            shapes, tracked, x_set, eta, amp_gain, float(t), N_exc)

    def input_labels(self) -> list:
        return ["qhat1", "qhat2", "vhat1", "vhat2", *_F]

    def output_labels(self) -> list:
        return ["u1", "u2"]

    def initial_state(self, scenario) -> np.ndarray:
        """Designed at t = 0 at `initial_deflection`, at rest, from the
        scenario's (nominal) parameters."""
        theta = [float(getattr(scenario, p)) for p in TWOMASS_PARAMETERS]
        return self.design(initial_deflection(scenario), np.zeros(2), theta, 0.0)

    def update(self, x, t: float, q, v, theta) -> np.ndarray:
        theta = tuple(float(p) for p in theta)
        shapes = model_in_use(theta, self.dt, self.obs_ratio)[4]
        return modal_controller_update(np.asarray(x, float), float(t), np.asarray(q, float),
                                       np.asarray(v, float), np.array(theta), shapes,
                                       *self.args())

    def output(self, x, t: float) -> np.ndarray:
        """(u1, u2) held over [t, t + dt)."""
        return np.array(modal_controller_output(np.asarray(x, float), float(t),
                                                *self.output_args()))

    def block(self, name: str = "controller"):
        import control as ct

        def updfcn(t, x, u, params):
            return self.update(x, float(t), u[:2], u[2:4], u[4:11])

        def outfcn(t, x, u, params):
            return self.output(np.asarray(x, float), float(t))

        block = ct.nlsys(updfcn, outfcn, inputs=self.input_labels(),
                         outputs=self.output_labels(), states=self.state_labels(),
                         dt=self.dt, name=name)
        return declare_initial_state(block, self.initial_state)
