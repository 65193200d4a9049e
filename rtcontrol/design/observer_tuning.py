"""Observer tuning: python-control systems for Bode and pole plots.

Everything here returns `control.StateSpace` systems (continuous, or
discrete at `dt`), so `ct.bode_plot`, `ct.pole_zero_plot`, `ct.step_response`
and `ct.frequency_response` apply directly:

- `observer_error_system`: the error e = (x - xhat, v - vhat) driven by a
  force disturbance w on the plant and the sensor noise n;
- `observer_filter`: the observer as a filter, inputs (y, u), outputs
  (xhat, vhat): the transfer functions y -> vhat and u -> vhat;
- `mismatch_system`: plant and observer together when the observer's model
  parameters are wrong by given factors, input u, outputs the errors;
- `observer_poles`: pole placement rules a user can name; `pole_sweep` the
  poles as delta_obs sweeps (a root-locus-like map); `velocity_noise_gain`:
  the H2 norm of y -> vhat, the noise amplification of the velocity estimate.

The discrete systems use exactly the block's kernels (`oscillator_zoh`,
`luenberger_gain`); the continuous ones the observer of Section 3.3 with the
gain placing the same poles in s.
"""

from __future__ import annotations

import math

import control as ct
import numpy as np
import scipy.linalg

from .._validation import check_choice, check_positive
from ..blocks.observers import luenberger_gain
from ..sampling import oscillator_zoh

__all__ = [
    "RULES",
    "continuous_gain",
    "mismatch_system",
    "observer_error_system",
    "observer_filter",
    "observer_poles",
    "pole_sweep",
    "observer_report",
    "tracking_core",
    "update_map_eigenvalues",
    "velocity_noise_gain",
]

RULES = ("aperiodic-delta", "aperiodic-omega", "butterworth")


def observer_poles(rule: str, factor: float, *, m: float, d: float, c: float):
    """Return the two continuous observer poles of a named rule.

    Parameters
    ----------
    rule : {'aperiodic-delta', 'aperiodic-omega', 'butterworth'}
        'aperiodic-delta': double real pole at -factor * delta (Table 1 and
        2: factor 10); 'aperiodic-omega': double real pole at
        -factor * omega_0; 'butterworth': factor * omega_0 * exp(+-3j pi/4).
    factor : float
        Positive multiple.
    m, d, c : float
        Plant (model) parameters; delta = d/(2m), omega_0 = sqrt(c/m).

    Returns
    -------
    ndarray of complex, shape (2,)
    """
    check_choice("rule", rule, RULES)
    check_positive("factor", factor)
    delta, w0 = d / (2 * m), math.sqrt(c / m)
    if rule == "aperiodic-delta":
        return np.array([-factor * delta] * 2, dtype=complex)
    if rule == "aperiodic-omega":
        return np.array([-factor * w0] * 2, dtype=complex)
    p = factor * w0 * np.exp(3j * np.pi / 4)
    return np.array([p, p.conjugate()])


def _char(poles):
    """(p1, p0) of s**2 + p1 s + p0 with the given roots (real coefficients)."""
    a, b = poles
    return float(np.real(-(a + b))), float(np.real(a * b))


def _model(m, d, c):
    A = np.array([[0.0, 1.0], [-c / m, -d / m]])
    B = np.array([[0.0], [1.0 / m]])
    return A, B, np.array([[1.0, 0.0]])


def continuous_gain(m: float, d: float, c: float, poles) -> np.ndarray:
    """Gain L = (s1, s2) of Section 3.3 placing the continuous poles.

    Closed form for C = [1, 0]: det(sI - A + L C) = s**2 + (s1 + d/m) s
    + (s1 d/m + c/m + s2).
    """
    p1, p0 = _char(poles)
    s1 = p1 - d / m
    return np.array([s1, p0 - c / m - s1 * d / m])


def _discrete(m, d, c, poles, dt):
    Phi, Gamma = oscillator_zoh(m, d, c, dt)
    z = np.exp(np.asarray(poles) * dt)
    p1, p0 = _char(z)
    return Phi, Gamma.reshape(2, 1), luenberger_gain(Phi, p1, p0).reshape(2, 1)


def observer_error_system(m: float, d: float, c: float, poles, dt: float | None = None,
                          *, name: str = "observer_error") -> ct.StateSpace:
    """Observer error dynamics, continuous (dt=None) or discrete at `dt`.

    e = (x - xhat, v - vhat); inputs ``['w', 'n']`` (force disturbance on the
    plant in N, sensor noise in m), outputs ``['e_x', 'e_v']``. Continuous:
    e' = (A - L C) e + B w - L n; discrete: e[k+1] = (Phi - L C) e[k]
    + Gamma w[k] - L n[k], with the block's ZOH model and gain.
    """
    A, B, C = _model(m, d, c)
    if dt is None:
        L = continuous_gain(m, d, c, poles).reshape(2, 1)
        Ae, Be, dt_sys = A - L @ C, np.hstack([B, -L]), 0
    else:
        check_positive("dt", dt)
        Phi, Gamma, L = _discrete(m, d, c, poles, dt)
        Ae, Be, dt_sys = Phi - L @ C, np.hstack([Gamma, -L]), dt
    return ct.ss(Ae, Be, np.eye(2), np.zeros((2, 2)), dt_sys, name=name,
                 inputs=["w", "n"], outputs=["e_x", "e_v"], states=["e_x", "e_v"])


def observer_filter(m: float, d: float, c: float, poles, dt: float | None = None,
                    *, name: str = "observer") -> ct.StateSpace:
    """The observer as a filter: inputs ``['y', 'u']``, outputs ``['xhat', 'vhat']``.

    Continuous: xhat' = (A - L C) xhat + L y + B u. Discrete (the block):
    xhat[k+1] = (Phi - L C) xhat[k] + L y[k] + Gamma u[k]; its output at k is
    the prediction of x(t_k) from y up to k-1.
    """
    A, B, C = _model(m, d, c)
    if dt is None:
        L = continuous_gain(m, d, c, poles).reshape(2, 1)
        Ao, Bo, dt_sys = A - L @ C, np.hstack([L, B]), 0
    else:
        check_positive("dt", dt)
        Phi, Gamma, L = _discrete(m, d, c, poles, dt)
        Ao, Bo, dt_sys = Phi - L @ C, np.hstack([L, Gamma]), dt
    return ct.ss(Ao, Bo, np.eye(2), np.zeros((2, 2)), dt_sys, name=name,
                 inputs=["y", "u"], outputs=["xhat", "vhat"], states=["xhat", "vhat"])


def mismatch_system(m: float, d: float, c: float, factors, poles,
                    dt: float | None = None, *,
                    name: str = "mismatch") -> ct.StateSpace:
    """Plant (m, d, c) observed with a model wrong by `factors`.

    The observer uses (m, d, c) * factors (e.g. (1.2, 1, 1): mass 20 % too
    large) and places `poles` for its own model. States: plant (x, v), then
    observer (xhat, vhat); input ``['u']``; outputs ``['e_x', 'e_v']``.
    With factors (1, 1, 1) the error is unobservable from u (transfer 0).
    """
    fm, fd, fc = factors
    A, B, C = _model(m, d, c)
    Am, Bm, _ = _model(m * fm, d * fd, c * fc)
    if dt is None:
        L = continuous_gain(m * fm, d * fd, c * fc, poles).reshape(2, 1)
        P, G, Po, Go, dt_sys = A, B, Am - L @ C, Bm, 0
    else:
        check_positive("dt", dt)
        P, G = oscillator_zoh(m, d, c, dt)
        Phi_o, Gamma_o, L = _discrete(m * fm, d * fd, c * fc, poles, dt)
        G, Po, Go, dt_sys = G.reshape(2, 1), Phi_o - L @ C, Gamma_o, dt
    Abig = np.block([[P, np.zeros((2, 2))], [L @ C, Po]])
    Bbig = np.vstack([G, Go])
    Cbig = np.hstack([np.eye(2), -np.eye(2)])
    return ct.ss(Abig, Bbig, Cbig, np.zeros((2, 1)), dt_sys, name=name,
                 inputs=["u"], outputs=["e_x", "e_v"],
                 states=["x", "v", "xhat", "vhat"])


def velocity_noise_gain(m: float, d: float, c: float, poles, dt: float) -> float:
    """H2 norm of y -> vhat of the discrete observer (white sensor noise).

    The standard deviation of vhat per unit standard deviation of white
    noise on y: sqrt(trace(C_v P C_v^T)) with P the solution of
    P = A P A^T + B_y B_y^T (discrete Lyapunov equation).
    """
    sys = observer_filter(m, d, c, poles, dt)
    A, B = sys.A, sys.B[:, :1]
    # bilinear: the direct Kronecker solve is ill-conditioned for poles near 1
    P = scipy.linalg.solve_discrete_lyapunov(A, B @ B.T, method="bilinear")
    return float(math.sqrt(P[1, 1]))


def pole_sweep(m: float, d: float, c: float, delta_obs, dt: float | None = None):
    """Observer poles for each aperiodic-limit rate in `delta_obs`.

    Returns an array of shape (len(delta_obs), 2): the eigenvalues of A - L C
    (continuous) or Phi - L C (discrete). Eigenvalues of a double pole are
    accurate to ~sqrt(eps) only; compare characteristic polynomials for
    accuracy tests.
    """
    out = []
    for rate in np.atleast_1d(delta_obs):
        poles = [-float(rate)] * 2
        sys = observer_error_system(m, d, c, poles, dt)
        out.append(np.linalg.eigvals(sys.A))
    return np.array(out)


def _central_jacobian(fun, x0, h: float) -> np.ndarray:
    """Central-difference Jacobian of `fun` at `x0` with step `h`."""
    J = np.empty((len(fun(x0)), len(x0)))
    for i in range(len(x0)):
        xp, xm = x0.copy(), x0.copy()
        xp[i] += h
        xm[i] -= h
        J[:, i] = (fun(xp) - fun(xm)) / (2 * h)
    return J


def tracking_core(scenario) -> ct.InterconnectedSystem:
    """Plant, sensor, observer and controller with the estimates as inputs.

    The linear loop of `rtcontrol.loops.python_control.linear_loop` with estimator and
    safety logic cut out: inputs ``['noise', 'm_f', 'd_f', 'c_f']`` (held
    constant: the converged estimates), outputs ``['x', 'v', 'xhat', 'vhat',
    'u']``. Its N_exc-sample map is smooth, unlike the loop's (the safety
    logic switches), so it can be linearised.
    """
    from ..blocks.controllers import controller
    from ..blocks.observers import luenberger_observer
    from ..blocks.plants import spring_mass_damper
    from ..sampling import sampled_plant

    s = scenario
    plant = sampled_plant(spring_mass_damper(None, m=s.m, d=s.d, c=s.c), s.dt)
    sensor = ct.summing_junction(["x", "noise"], "y", name="sensor")
    obs = luenberger_observer(s.dt, delta_obs=s.delta_obs, obs_factor=s.obs_factor,
                              obs_ratio=s.obs_ratio)
    ctrl = controller(s.dt, N_exc=s.N_exc, eta=s.eta)
    sig = ["x", "v", "xhat", "vhat", "u"]
    return ct.interconnect([plant, sensor, obs, ctrl],
                           inplist=["noise", "m_f", "d_f", "c_f"], outlist=sig,
                           inputs=["noise", "m_f", "d_f", "c_f"], outputs=sig,
                           check_unused=False, name="tracking_core")


def _slow(x, t, Omega):
    """Core state at time t -> rotating-frame coordinates (6 reals)."""
    rot = np.exp(-1j * Omega * t)
    X = (x[0] - 1j * x[1] / Omega) * rot  # plant complex amplitude
    Xh = (x[2] - 1j * x[3] / Omega) * rot  # observer
    F = complex(x[4], x[5]) * np.exp(-1j * Omega * x[7])  # phasor at its anchor
    return np.array([X.real, X.imag, Xh.real, Xh.imag, F.real, F.imag])


def _fast(sv, t, Omega, t_a, count):
    """Inverse of `_slow`: state at time t, controller anchored at t_a."""
    rot = np.exp(1j * Omega * t)
    X, Xh = complex(sv[0], sv[1]) * rot, complex(sv[2], sv[3]) * rot
    F = complex(sv[4], sv[5]) * np.exp(1j * Omega * t_a)
    return np.array([X.real, -Omega * X.imag, Xh.real, -Omega * Xh.imag,
                     F.real, F.imag, Omega, t_a, count])


def update_map_eigenvalues(scenario, *, rel: float = 1e-6) -> np.ndarray:
    """Eigenvalues of the linearised update-period map of the tracking core.

    The core (`tracking_core`, estimates equal to the true initial
    parameters) runs at resonance; its state right after an excitation
    update is written in coordinates rotating with Omega (complex amplitudes
    of plant and observer, the force phasor at its anchor), where the
    resonant orbit is a fixed point, and the map over N_exc samples to the
    next update is linearised by central differences (python-control 0.10.2's
    `linearize` fails on systems without inputs, upstream #1176). The full
    loop's map is not linearised: its safety logic switches, so it is not
    smooth; here the estimates are constant inputs.

    Returns
    -------
    ndarray of complex, shape (6,)
        Modulus 1: neutral (the controller keeps the present amplitude and
        phase, by design); the observer error contributes about
        exp(-delta_obs N_exc dt); < 1 elsewhere means locally stable.
    """
    from ..blocks.controllers import controller_state

    s = scenario
    core = tracking_core(s)
    Omega = s.eta * math.sqrt(s.c / s.m)
    N = int(s.N_exc)
    U = np.outer([0.0, s.m, s.d, s.c], np.ones(N + 1))
    start = np.concatenate([[s.x0, s.v0, s.x0, s.v0],
                            controller_state(s.x0, s.v0, s.m, s.d, s.c, eta=s.eta,
                                             N_exc=N)])
    # the first redesign is at sample N - 1; the state at t_s = N dt is the
    # state right after it, and so is the state N samples later
    t_s = N * s.dt
    resp = ct.input_output_response(core, np.arange(N + 1) * s.dt, U,
                                    initial_state=start)
    s0 = _slow(resp.states[:, -1], t_s, Omega)
    timepts = t_s + np.arange(N + 1) * s.dt

    def phi(sv):
        x = _fast(sv, t_s, Omega, t_s - s.dt, 1 % N)
        r = ct.input_output_response(core, timepts, U, initial_state=x)
        return _slow(r.states[:, -1], t_s + N * s.dt, Omega)

    J = _central_jacobian(phi, s0, rel * np.abs(s0).max())
    return np.linalg.eigvals(J)


def observer_report(scenario) -> dict:
    """Observer design of a scenario: poles, polynomials, gain, noise gain.

    Linear scenario: the model (m, d, c) of the initial true parameters;
    Duffing: its linear part (1, 2D, 1). delta_obs is the scenario's, or
    its rule (`rtcontrol.blocks.observers.delta_obs_of`).

    Returns
    -------
    dict
        ``model, m, d, c, delta_obs, rule, omega_0, poles_continuous,
        poles_discrete, poly_continuous, poly_discrete, gain_continuous,
        noise_gain``.
    """
    from ..blocks.observers import delta_obs_of

    s = scenario
    model, ((m, d, c), rule) = s.kind, s.observed_model
    rate = delta_obs_of(m, d, s.delta_obs, s.obs_factor, c,
                        getattr(s, "obs_ratio", None))
    poles = [-rate, -rate]
    cont = observer_error_system(m, d, c, poles)
    disc = observer_error_system(m, d, c, poles, s.dt)
    return {
        "model": model, "m": m, "d": d, "c": c, "delta_obs": rate,
        "rule": "set" if s.delta_obs is not None else rule,
        "omega_0": math.sqrt(c / m),
        "poles_continuous": np.linalg.eigvals(cont.A),
        "poles_discrete": np.linalg.eigvals(disc.A),
        "poly_continuous": np.poly(cont.A), "poly_discrete": np.poly(disc.A),
        "gain_continuous": continuous_gain(m, d, c, poles),
        "noise_gain": velocity_noise_gain(m, d, c, poles, s.dt),
    }
