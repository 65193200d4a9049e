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
- `ModalObserverSettings`: the observer of the n-DOF ZOH model rebuilt from
  the model in use, poles placed per mode (`rtcontrol.mimo.observer_gain`).
- `ModalControllerSettings`: every N_exc samples the matching excitation of
  each tracked mode (`modal_excitation`, Section 3.1 in modal
  coordinates), superposed; each force component is held with the ZOH
  midpoint correction of `rtcontrol.blocks.controllers.harmonic_value`.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from .._validation import check_integer, check_nonnegative, check_positive
from ..initial import declare_initial_state
from .controllers import matching_excitation
from ..mimo import (TWOMASS_PARAMETERS, initial_deflection, mechanical_state_space,
                   modal_analysis, observer_gain, twomass_matrices)

__all__ = ["ModalControllerSettings", "ModalHoldSettings", "ModalObserverSettings",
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
    """(M, D, K, Phi, Gamma, L_obs, omega, shapes) of parameters `theta`: the
    ZOH model, its observer gain (decay rate ``obs_ratio * omega_i`` per
    mode) and its modes; cached, since the model changes only at a fit."""
    from ..sampling import zoh_matrices

    M, D, K = twomass_matrices(*theta)
    A, B, C = mechanical_state_space(M, D, K)
    Phi, Gam = zoh_matrices(A, B, dt)
    omega, _, phi = modal_analysis(M, D, K)
    L = observer_gain(Phi, C, omega, obs_ratio * omega, dt)
    return M, D, K, Phi, Gam, L, omega, phi



def modal_excitation(q, v, M, D, K, phi, mode: int, x_set: float, eta: float = 1.0,
                     amp_gain: float = 10.0):
    """The matching excitation of Section 3.1 for one mode: (F, Omega).

    In mass-normalised modal coordinates (`modal_analysis`'s shapes phi)
    mode i is the oscillator eta_i'' + 2 zeta_i w_i eta_i' + w_i**2 eta_i =
    phi_i^T u; the force u = M phi_i f reaches mode i alone (phi_j^T M phi_i
    = 0), so the SISO law (`rtcontrol.blocks.controllers.matching_excitation`,
    m = 1, d = phi_i^T D phi_i, c = phi_i^T K phi_i) on the modal state
    (phi_i^T M q, phi_i^T M v) gives f's phasor. The set point `x_set` is
    the mode's largest physical amplitude (its modal amplitude x_set /
    max |phi_i|).

    Returns
    -------
    F : ndarray of complex, shape (n,)
        Force phasors: u(t) = Re{F exp(j Omega (t - t_a))}.
    Omega : float
    """
    from .._validation import check_integer
    check_integer("mode", mode, 0, np.asarray(phi).shape[1] - 1)
    p = np.asarray(phi)[:, mode]
    Mp = np.asarray(M) @ p
    eta_q, eta_v = float(Mp @ np.asarray(q, float)), float(Mp @ np.asarray(v, float))
    d_i, c_i = float(p @ np.asarray(D) @ p), float(p @ np.asarray(K) @ p)
    f, Omega = matching_excitation(eta_q, eta_v, 1.0, d_i, c_i, eta,
                                   x_set / np.max(np.abs(p)), amp_gain)
    return Mp * f, Omega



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

    def accepts(self, w_se, zeta_se, fitted, consistent=True) -> bool:
        """Whether an estimate with these standard errors (per mode) is
        taken: fitted, its latest window consistent, every tracked mode
        identified."""
        return bool(fitted) and bool(consistent) and all(
            w_se[i] <= self.w_se_max and zeta_se[i] <= self.zeta_se_max
            for i in self.tracked)

    def update(self, x, fit, w_se, zeta_se, fitted, consistent=True) -> np.ndarray:
        if self.accepts(w_se, zeta_se, fitted, consistent):
            return np.array([*fit, 0.0])
        return np.array([*x[:7], 1.0])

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

    def update(self, x, y, u, theta) -> np.ndarray:
        *_, Phi, Gam, L, _, _ = model_in_use(tuple(theta), self.dt, self.obs_ratio)
        x = np.asarray(x, float)
        return Phi @ x + Gam @ u + L @ (y - x[:2])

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

    def __post_init__(self):
        check_positive("dt", self.dt)
        _check_tracked(self.tracked)
        check_integer("N_exc", self.N_exc, 1)
        check_positive("x_set", self.x_set)
        check_positive("eta", self.eta)
        check_nonnegative("amp_gain", self.amp_gain)

    @classmethod
    def from_scenario(cls, s) -> "ModalControllerSettings":
        return cls(s.dt, s.tracked_modes, s.N_exc, s.x0, s.eta, s.amp_gain, s.obs_ratio)

    def state_labels(self) -> list:
        per = [f"mode{i + 1}_{s}" for i in self.tracked
               for s in ("F1_re", "F2_re", "F1_im", "F2_im", "Omega")]
        return per + ["t_a", "count"]

    def design(self, q, v, theta, t: float) -> np.ndarray:
        """The state right after an update at `t` from the state (q, v)."""
        M, D, K, *_, phi = model_in_use(tuple(theta), self.dt, self.obs_ratio)
        x = []
        for i in self.tracked:
            F, Omega = modal_excitation(q, v, M, D, K, phi, i, self.x_set, self.eta,
                                        self.amp_gain)
            x += [F.real[0], F.real[1], F.imag[0], F.imag[1], Omega]
        return np.array([*x, t, 1 % self.N_exc])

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
        if int(x[-1]) == 0:
            return self.design(q, v, theta, t)
        x = np.array(x, float)
        x[-1] = (int(x[-1]) + 1) % self.N_exc
        return x

    def output(self, x, t: float) -> np.ndarray:
        """(u1, u2) held over [t, t + dt)."""
        from .controllers import harmonic_value

        one = np.ones(1)
        tau = t - x[-2]
        u = np.zeros(2)
        for k in range(len(self.tracked)):
            F1r, F2r, F1i, F2i, Omega = x[5 * k:5 * k + 5]
            u[0] += harmonic_value(np.array([F1r]), np.array([F1i]), one, Omega, tau, self.dt)
            u[1] += harmonic_value(np.array([F2r]), np.array([F2i]), one, Omega, tau, self.dt)
        return u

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
