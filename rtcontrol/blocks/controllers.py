"""Matching (resonant) excitation of Section 3.1, updated every N_exc samples.

At an update time t_a the controller takes the observed state (x_a, v_a)
and the current parameters, finds the harmonic x_p(t) = Re{xhat e^{j(Omega
(t - t_a) + phi_x)}} through that state (eq. (2), with atan2), and sends the
force that keeps it without transient (the control law after eq. (2))::

    u(t) = Re{(c - m Omega**2 + j d Omega) xhat e^{j(Omega (t - t_a) + phi_x)}}

with Omega = eta omega_0, omega_0 = sqrt(c/m).

Delay accounting (the paper is silent): the observer's output at sample k
estimates x(t_k), so the excitation is anchored at t_a = t_k and written as
a function of absolute time; no sample delay enters its phase. The new
excitation takes effect from sample k+1 on (no direct feedthrough). The
input is a zero-order-hold staircase, whose fundamental lags the samples by
dt/2 and is scaled by sinc(Omega dt / 2): the controller samples u at the
interval midpoint t_k + dt/2 and divides by that sinc, so that the held
staircase has exactly the designed fundamental.
"""

from __future__ import annotations

import cmath
import math
from dataclasses import dataclass

import control as ct
import numpy as np

from .._choices import AUX, FORMS
from .._jit import jit
from ..initial import declare_initial_state
from .._validation import (
    check_choice,
    check_integer,
    check_nonnegative,
    check_open_interval,
    check_positive,
)

__all__ = [
    "AUX",
    "DuffingControllerSettings",
    "FORMS",
    "MatchingSettings",
    "aux_eta",
    "controller",
    "controller_output",
    "controller_state",
    "duffing_force_bound",
    "force_bound",
    "duffing_controller",
    "duffing_controller_state",
    "duffing_excitation",
    "duffing_update",
    "excitation",
    "harmonic_sample",
    "harmonic_value",
    "matching_excitation",
    "free_excitation",
    "matching_update",
]


@jit
def matching_excitation(x_a: float, v_a: float, m: float, d: float, c: float,
                        eta: float = 1.0, x_set: float = 0.0, amp_gain: float = 0.0):
    """Return the force phasor F and frequency Omega of the matching excitation.

    Parameters
    ----------
    x_a, v_a : float
        State (m, m/s) at the anchor time t_a.
    m, d, c : float
        Mass, damping, stiffness; m and c positive.
    eta : float, optional
        Frequency ratio Omega / omega_0 (paper: 1).
    x_set, amp_gain : float, optional
        Amplitude set point (m) and gain of the amplitude regulation (0: the
        paper's law, which keeps whatever amplitude the state has).

    Returns
    -------
    F : complex
        Force phasor: u(t) = Re{F exp(j Omega (t - t_a))} in N.
    Omega : float
        Excitation frequency in rad/s.

    Notes
    -----
    Amplitude and phase by eq. (2a), (2b) with Omega in place of omega_0
    (identical for eta = 1; for eta != 1 it is the harmonic of frequency
    Omega through the state), phase by the quadrant-correct atan2.

    Amplitude regulation (ours): the paper's law keeps the amplitude the
    state has, so a jump that turns kinetic energy into amplitude (up to
    omega_0,old / omega_0,new) leaves it there. With `amp_gain` > 0 the
    damping term d of the law becomes ``d (1 + amp_gain (x_set/xhat - 1))``:
    an extra force ``amp_gain d Omega (x_set - xhat)`` in phase with the
    velocity, so that at resonance the envelope obeys
    ``dA/dt = amp_gain delta (x_set - A)`` (delta = d / 2m).
    """
    Omega = eta * math.sqrt(c / m)
    w = v_a / Omega
    xhat = math.sqrt(x_a * x_a + w * w)  # (2a)
    phi_x = math.atan2(-w, x_a)  # (2b), quadrant-correct
    # (c - m Omega**2 + j d Omega) xhat e^{j phi_x}, in real arithmetic
    target = xhat
    if amp_gain > 0.0 and x_set > 0.0:
        # bounded to [-2 xhat, xhat]: at most the resonant force again on
        # top, at most that force reversed as a brake (unbounded, the
        # correction acts on the observer's transient after a jump and
        # undershoots to 0.5 x0; measured, docs/linear.md, "Jumps")
        target = xhat + min(max(amp_gain * (x_set - xhat), -2.0 * xhat), xhat)
    re, im = (c - m * (Omega * Omega)) * xhat, d * Omega * target
    cs, sn = math.cos(phi_x), math.sin(phi_x)
    return complex(re * cs - im * sn, re * sn + im * cs), Omega


def duffing_excitation(x_a: float, v_a: float, a2: float, a3: float, D: float,
                       eps: float, eta: float = 1.0, form: str = "exact"):
    """Return the harmonic phasors of the Duffing excitation (Section 4.1).

    Parameters
    ----------
    x_a, v_a : float
        State at the anchor time t_a.
    a2, a3, D, eps : float
        Coefficients of (6).
    eta : float, optional
        Frequency ratio; Omega = eta * omega_0 with omega_0 = 1.
    form : {'exact', 'paper'}
        'exact' substitutes x = X cos(theta) into (6):
        u = X (1 - Omega**2) cos(theta) - 2 D Omega X sin(theta)
        + eps a2 X**2 cos(theta)**2 + eps a3 X**3 cos(theta)**3, expanded in
        harmonics (cos**2 = (1 + cos 2.)/2, cos**3 = (3 cos + cos 3.)/4).
        'paper' is the printed law, Re{2Dj X e^{j theta} + eps a2 X**2
        e^{2j theta} + eps a3 X**3 e^{3j theta}} (with the linear part for
        eta != 1), which leaves a residual in (6).

    Returns
    -------
    U : ndarray of complex, shape (4,)
        Phasors of harmonics 0 ... 3: u(t) = sum_n Re{U_n e^{j n Omega (t - t_a)}}.
    Omega : float
    """
    return _duffing_phasors(float(x_a), float(v_a), float(a2), float(a3), float(D),
                            float(eps), float(eta), form == "exact")


@jit
def _duffing_phasors(x_a, v_a, a2, a3, D, eps, eta, exact):
    """Kernel of `duffing_excitation` (``exact``: the 'exact' form)."""
    Omega = eta
    X = math.hypot(x_a, v_a / Omega)  # (2a)
    phi = math.atan2(-v_a / Omega, x_a)  # (2b)
    e = complex(math.cos(phi), math.sin(phi))  # e^{j phi_x}
    e2 = e * e
    X2 = X * X
    U = np.zeros(4, dtype=np.complex128)
    U[1] = complex(1.0 - Omega * Omega, 2.0 * D * Omega) * X * e
    if exact:
        U[0] = 0.5 * eps * a2 * X2
        U[2] = 0.5 * eps * a2 * X2 * e2
        U[1] += 0.75 * eps * a3 * (X2 * X) * e
        U[3] = 0.25 * eps * a3 * (X2 * X) * (e2 * e)
    else:
        U[2] = eps * a2 * X2 * e2
        U[3] = eps * a3 * (X2 * X) * (e2 * e)
    return U, Omega


@jit
def duffing_update(x, t: float, x_a: float, v_a: float, a2: float, a3: float,
                   D: float, eps: float, eta: float, exact: bool, N_exc: int):
    """Update kernel of `duffing_controller` (state: see `duffing_controller`)."""
    count = int(x[10])
    xn = x.copy()
    if count == 0:
        U, Omega = _duffing_phasors(x_a, v_a, a2, a3, D, eps, eta, exact)
        for n in range(4):
            xn[n], xn[4 + n] = U[n].real, U[n].imag
        xn[8], xn[9] = Omega, t
        xn[10] = 1 % N_exc
    else:
        xn[10] = (count + 1) % N_exc
    return xn


def excitation(F: complex, Omega: float, tau: float) -> float:
    """Return Re{F exp(j Omega tau)}, the excitation `tau` s after the anchor."""
    return F.real * math.cos(Omega * tau) - F.imag * math.sin(Omega * tau)


@jit
def harmonic_value(re, im, harmonics, Omega: float, tau: float, dt: float) -> float:
    """Kernel of `harmonic_sample` on phasor parts ``re``, ``im`` (arrays)."""
    total = 0.0
    for i in range(harmonics.shape[0]):
        w = harmonics[i] * Omega
        x = 0.5 * w * dt
        sinc = math.sin(x) / x if x != 0 else 1.0
        s = tau + 0.5 * dt
        total += (re[i] * math.cos(w * s) - im[i] * math.sin(w * s)) / sinc
    return total


def harmonic_sample(U, harmonics, Omega: float, tau: float, dt: float) -> float:
    """Held value for [t, t+dt) whose harmonics are Re{U_n e^{j n Omega tau}}.

    Each harmonic n is sampled at the interval midpoint and divided by
    sinc(n Omega dt / 2), so the zero-order-hold staircase has exactly the
    designed phasors (up to aliases above the sampling frequency).
    """
    U = np.atleast_1d(np.asarray(U, complex))
    return harmonic_value(np.ascontiguousarray(U.real), np.ascontiguousarray(U.imag),
                          np.asarray(harmonics, float), float(Omega), float(tau),
                          float(dt))


@jit
def controller_output(x, t: float, harmonics, dt: float, u_max: float) -> float:
    """Output kernel of the controllers: the held sample at `t` from the state,
    bounded to [-u_max, u_max] (the actuator limit the controller knows).

    State layout ``[Re U (H), Im U (H), Omega, t_a, count]``.
    """
    H = harmonics.shape[0]
    u = harmonic_value(x[:H], x[H:2 * H], harmonics, x[2 * H], t - x[2 * H + 1], dt)
    return min(max(u, -u_max), u_max)


@jit
def free_excitation(F_re: float, F_im: float, Omega_old: float, t_a: float, t: float,
                    m: float, c: float, eta: float):
    """The observer-free drive of Section 6 at an update at `t`: (F, Omega).

    "A signal of constant amplitude with time-varying frequency according
    to the estimated system parameters": abs(F) stays that of the present
    phasor (the first design's), Omega = eta sqrt(c / m), and the phase
    continues the present drive's, arg F_old + Omega_old (t - t_a), so the
    force has no jump. No state estimate enters.
    """
    Omega = eta * math.sqrt(c / m)
    amp = math.hypot(F_re, F_im)
    phase = math.atan2(F_im, F_re) + Omega_old * (t - t_a)
    return complex(amp * math.cos(phase), amp * math.sin(phase)), Omega


@jit
def matching_update(x, t: float, x_a: float, v_a: float, m: float, d: float,
                    c: float, eta: float, N_exc: int, x_set: float = 0.0,
                    amp_gain: float = 0.0, free: bool = False):
    """Update kernel of `controller`: redesign when the count is 0, else count.

    State ``[F_re, F_im, Omega, t_a, count]``; see `controller_state`.
    `free`: the observer-free drive (`free_excitation`) in place of the
    matching law (x_a, v_a, d then unused).
    """
    count = int(x[4])
    xn = x.copy()
    if count == 0:
        if free:
            F, Omega = free_excitation(x[0], x[1], x[2], x[3], t, m, c, eta)
        else:
            F, Omega = matching_excitation(x_a, v_a, m, d, c, eta, x_set, amp_gain)
        xn[0], xn[1], xn[2], xn[3] = F.real, F.imag, Omega, t
        xn[4] = 1 % N_exc
    else:
        xn[4] = (count + 1) % N_exc
    return xn


def _zoh_sample(F: complex, Omega: float, tau: float, dt: float) -> float:
    """Held value for [t, t+dt) whose fundamental is Re{F e^{j Omega tau}}."""
    return harmonic_sample((F,), (1,), Omega, tau, dt)


#: Ports of the controllers: the observed state and the estimates in use.
MATCHING_INPUTS = ["xhat", "vhat", "m_f", "d_f", "c_f"]
DUFFING_CONTROLLER_INPUTS = ["xhat", "vhat", "a2_f", "a3_f"]


def _state(U, Omega, t_a, N_exc):
    U = np.atleast_1d(U)
    return np.concatenate([U.real, U.imag, [Omega, t_a, 1 % int(N_exc)]])


def controller_state(x_a, v_a, m, d, c, *, eta=1.0, N_exc=50, t_a=0.0,
                     aux="none", aux_step=0.005):
    """Return the controller state right after an update at `t_a`.

    The excitation is designed by `matching_excitation` from the state
    (x_a, v_a) at t_a; the next update follows N_exc samples later. With
    ``aux='tone'`` the tone's phasor starts at zero (it enters at the first
    update); with 'steps' the first frequency is eta (1 + aux_step).
    """
    if aux == "steps":
        eta = eta * (1.0 + aux_step)
    F, Omega = matching_excitation(x_a, v_a, m, d, c, eta)
    return _state([F, 0.0] if aux == "tone" else F, Omega, t_a, N_exc)


def duffing_controller_state(x_a, v_a, a2, a3, *, D=0.1, eps=0.01, eta=1.0,
                             form="exact", N_exc=100, t_a=0.0):
    """Return the Duffing controller state right after an update at `t_a`."""
    U, Omega = duffing_excitation(x_a, v_a, a2, a3, D, eps, eta, form)
    return _state(U, Omega, t_a, N_exc)


def matching_start(scenario, **design) -> np.ndarray:
    """The state a linear loop's controller starts from: the excitation
    designed at t = 0 from (x0, 0) and the scenario's nominal parameters
    (`controller_state` with `design`: eta, N_exc, aux, aux_step)."""
    nom = scenario.nominal
    return controller_state(scenario.x0, 0.0, nom["m"], nom["d"], nom["c"], **design)


def duffing_start(scenario, **design) -> np.ndarray:
    """The state the Duffing loop's controller starts from: the excitation
    designed at t = 0 from (x0, 0) with the estimates at zero (Section 4.4;
    `duffing_controller_state` with `design`: D, eps, eta, form, N_exc)."""
    return duffing_controller_state(scenario.x0, 0.0, 0.0, 0.0, **design)


def _check_u_max(u_max) -> float:
    """The force bound: positive, or inf (none)."""
    u_max = float(u_max)
    return u_max if u_max == math.inf else check_positive("u_max", u_max)


def _controller_state_labels(harmonics) -> list:
    """[Re U..., Im U..., Omega, t_a, count]; F for the single harmonic 1."""
    states = [f"U{n}_{p}" for p in ("re", "im") for n in harmonics] + ["Omega", "t_a",
                                                                     "count"]
    if tuple(harmonics) == (1,):
        states[:2] = ["F_re", "F_im"]
    return states


def _harmonic_controller(dt, design, harmonics, *, N_exc, inputs, params, name,
                         kwargs, start, update=None, u_max=math.inf):
    """Block: redesign every N_exc samples, output the ZOH-compensated sample.

    `design(u, params) -> (U, Omega)` from the block inputs at an update.
    State: [Re U, Im U, Omega, t_a, count] (count: samples since update).
    `update(t, x, u, params)`, if given, replaces the update function (a
    compiled kernel doing the same). `start(scenario)`: the declared
    initial state (`rtcontrol.initial`).
    """
    H = len(harmonics)
    harm = np.asarray(harmonics, float)

    def updfcn(t, x, u, params):
        count = int(x[2 * H + 2])
        if count == 0:
            U, Omega = design(u, params, t)
            return _state(U, Omega, t, params["N_exc"])
        x = x.copy()
        x[2 * H + 2] = (count + 1) % int(params["N_exc"])
        return x

    def outfcn(t, x, u, params):
        return controller_output(np.asarray(x, float), float(t), harm, dt, u_max)

    kwargs.setdefault("inputs", inputs)
    kwargs.setdefault("outputs", ["u"])
    kwargs.setdefault("states", _controller_state_labels(harmonics))
    return declare_initial_state(
        ct.nlsys(updfcn if update is None else update, outfcn, dt=dt, name=name,
                 params={"N_exc": N_exc, **params}, **kwargs), start)


def aux_eta(t: float, eta: float, aux: str, aux_step: float, period: float) -> float:
    """Frequency ratio of the update at time `t` with identifiability steps.

    ``aux='steps'`` (the paper's outlook, Section 6): the excitation
    frequency alternates between eta (1 + aux_step) and eta (1 - aux_step)
    every `period` seconds, so the data see c - m Omega**2 at two
    frequencies and m, c become separately identifiable (Section 5.1). The
    matching law keeps the amplitude; the cost is force (docs/linear.md).
    """
    if aux != "steps":
        return eta
    sign = 1.0 if int(math.floor(t / period + 1e-9)) % 2 == 0 else -1.0
    return eta * (1.0 + sign * aux_step)


def controller(
    dt: float,
    *,
    N_exc: int = 50,
    eta: float = 1.0,
    aux: str = "none",
    aux_level: float = 0.5,
    aux_ratio: float = 0.8,
    aux_step: float = 0.005,
    N_aux: int = 1,
    x_set: float = 0.0,
    amp_gain: float = 0.0,
    u_max: float = math.inf,
    free: bool = False,
    name: str = "controller",
    **kwargs,
) -> ct.NonlinearIOSystem:
    """Create the matching-excitation controller of Section 3.1.

    Parameters
    ----------
    dt : float
        Sample time in s; must be positive.
    N_exc : int, optional
        Excitation update interval in samples (Table 1: 50); ``params`` key.
    eta : float, optional
        Frequency ratio Omega / omega_0 (paper: 1); ``params`` key.
    aux : {'none', 'steps', 'tone'}, optional
        Identifiability excitation (Sections 5.1, 6): 'tone' adds a force
        Re{aux_level abs(F) e^{j aux_ratio Omega t}} (abs(F) the resonant force
        amplitude, phase continuous in absolute time; its steady response
        is taken out of the observed state before the resonant harmonic is
        anchored); 'steps' alternates the frequency ratio by +-`aux_step`
        every `N_aux` updates (`aux_eta`).
    aux_level, aux_ratio : float, optional
        Tone amplitude relative to abs(F) and its frequency ratio (measured
        choice: 0.5 at 0.8 Omega, docs/linear.md).
    aux_step, N_aux : float, int, optional
        Relative frequency step and step period in updates.
    x_set, amp_gain : float, optional
        Amplitude set point in m and gain of the amplitude regulation
        (`matching_excitation`); ``params`` keys. 0: the paper's law.
    u_max : float, optional
        The commanded force is bounded to [-u_max, u_max] (default: not).
    free : bool, optional
        The observer-free drive of Section 6 (`free_excitation`): constant
        amplitude, frequency from the estimates; xhat, vhat are not used.
        Needs ``aux='none'``.
    name : str, optional
        System name used in specs such as ``'controller.u'``.
    **kwargs
        Passed to `control.nlsys`.

    Returns
    -------
    ctrl : `control.NonlinearIOSystem`
        Discrete-time system, inputs ``['xhat', 'vhat', 'm_f', 'd_f',
        'c_f']``, output ``['u']``; state ``[F_re, F_im, Omega, t_a,
        count]`` (phasor, frequency, anchor time, samples since the last
        update). A zero state means no excitation until the first update,
        which happens at the first sample; `controller_state` gives the state
        for an excitation designed at t = 0.

    Raises
    ------
    ValueError
        If `dt` or `eta` is not positive or `N_exc` < 1.

    Examples
    --------
    >>> ctrl = controller(dt=3.6e-6)
    >>> ctrl.output_labels
    ['u']
    """
    dt = check_positive("dt", dt)
    check_integer("N_exc", N_exc, 1)
    check_positive("eta", eta)
    x_set = check_nonnegative("x_set", x_set)
    amp_gain = check_nonnegative("amp_gain", amp_gain)
    u_max = _check_u_max(u_max)
    check_choice("aux", aux, AUX)
    if free and aux != "none":
        raise ValueError(f"free=True (the observer-free drive) needs aux='none'; "
                         f"got aux={aux!r}")
    if aux != "none":
        check_positive("aux_level", aux_level)
        check_positive("aux_ratio", aux_ratio)
        check_open_interval("aux_step", aux_step, 0, 1)
        check_integer("N_aux", N_aux, 1)
    period = N_aux * N_exc * dt
    harmonics = (1, aux_ratio) if aux == "tone" else (1,)

    def design(u, params, t=0.0):
        xa, va, m, d, c = u
        eta_k = aux_eta(t, params["eta"], aux, aux_step, period)
        x_set, gain = params["x_set"], params["amp_gain"]
        F, Omega = matching_excitation(xa, va, m, d, c, eta_k, x_set, gain)
        if aux != "tone":
            return F, Omega
        # the tone's steady response is part of the observed state: take it
        # out before the resonant harmonic is anchored (else the tone biases
        # the amplitude the loop keeps)
        w2 = aux_ratio * Omega
        tone = aux_level * abs(F) * cmath.exp(1j * w2 * t)
        X2 = tone / complex(c - m * w2 * w2, d * w2)
        F, Omega = matching_excitation(xa - X2.real, va - (1j * w2 * X2).real,
                                       m, d, c, eta_k, x_set, gain)
        return np.array([F, tone]), Omega

    def update(t, x, u, params):
        xa, va, m, d, c = (float(v) for v in u)
        return matching_update(np.asarray(x, float), float(t), xa, va, m, d, c,
                               float(params["eta"]), int(params["N_exc"]),
                               float(params["x_set"]), float(params["amp_gain"]),
                               bool(free))

    # the compiled kernel covers the paper's law; the identifiability
    # excitations ('steps', 'tone') keep the generic update
    return _harmonic_controller(
        dt, design, harmonics, N_exc=N_exc,
        inputs=MATCHING_INPUTS,
        params={"eta": eta, "x_set": float(x_set), "amp_gain": float(amp_gain)},
        name=name, kwargs=kwargs, update=update if aux == "none" else None,
        u_max=u_max, start=lambda s: matching_start(s, eta=eta, N_exc=N_exc, aux=aux,
                                                    aux_step=aux_step))


def duffing_controller(
    dt: float,
    *,
    D: float = 0.1,
    eps: float = 0.01,
    N_exc: int = 100,
    eta: float = 1.0,
    form: str = "exact",
    u_max: float = math.inf,
    name: str = "controller",
    **kwargs,
) -> ct.NonlinearIOSystem:
    """Create the multi-harmonic controller of Section 4.1.

    Parameters
    ----------
    dt : float
        Sample time; must be positive.
    D, eps : float, optional
        Known coefficients of (6) (``params`` keys).
    N_exc : int, optional
        Excitation update interval in samples (Table 2: 100).
    eta : float, optional
        Frequency ratio; Omega = eta (omega_0 = 1).
    form : {'exact', 'paper'}, optional
        Excitation law, see `duffing_excitation`.
    u_max : float, optional
        The commanded force is bounded to [-u_max, u_max] (default: not).
    name : str, optional
        System name.
    **kwargs
        Passed to `control.nlsys`.

    Returns
    -------
    ctrl : `control.NonlinearIOSystem`
        Inputs ``['xhat', 'vhat', 'a2_f', 'a3_f']``, output ``['u']``; state
        ``[Re U_0..3, Im U_0..3, Omega, t_a, count]``.
    """
    dt = check_positive("dt", dt)
    check_positive("D", D)
    check_positive("eps", eps)
    check_integer("N_exc", N_exc, 1)
    check_positive("eta", eta)
    check_choice("form", form, FORMS)
    u_max = _check_u_max(u_max)

    def design(u, params, t=0.0):
        xa, va, a2, a3 = u
        return duffing_excitation(xa, va, a2, a3, params["D"], params["eps"],
                                  params["eta"], form)

    exact = form == "exact"

    def update(t, x, u, params):
        xa, va, a2, a3 = (float(v) for v in u)
        return duffing_update(np.asarray(x, float), float(t), xa, va, a2, a3,
                              float(params["D"]), float(params["eps"]),
                              float(params["eta"]), exact, int(params["N_exc"]))

    return _harmonic_controller(
        dt, design, (0, 1, 2, 3), N_exc=N_exc,
        inputs=DUFFING_CONTROLLER_INPUTS,
        params={"eta": eta, "D": D, "eps": eps}, name=name, kwargs=kwargs,
        update=update, u_max=u_max,
        start=lambda s: duffing_start(s, D=D, eps=eps, eta=eta, form=form, N_exc=N_exc))


def duffing_force_bound(s) -> float:
    """The Duffing loop's force bound: the scenario's `u_max`, unbounded
    (inf) by default (the multi-harmonic law of Section 4.1 as printed)."""
    return math.inf if s.u_max is None else float(s.u_max)


def force_bound(s) -> float:
    """The linear loop's force bound: the scenario's `u_max`, by default 10 x
    the nominal resonant force d_nom omega_0 x0 (covers the jump grid)."""
    if s.u_max is not None:
        return float(s.u_max)
    nom = s.nominal
    return 10.0 * nom["d"] * math.sqrt(nom["c"] / nom["m"]) * s.amplitude


class _ControllerState:
    """What both controllers' settings share: the bounds of a restored state
    (`rtcontrol.loops.checkpoint`) and the output u."""

    def state_bounds(self, scenario) -> dict:
        """What a restored state may hold (`rtcontrol.loops.checkpoint`): the
        frequency in (0, pi / dt], the count within one update interval;
        the phasors and anchor time any finite number (the output is
        bounded to u_max)."""
        return {"Omega": (0.0, math.pi / self.dt), "count": (0.0, self.N_exc - 1.0)}

    def output_labels(self) -> list:
        return ["u"]


@dataclass(frozen=True)
class MatchingSettings(_ControllerState):
    """Settings of `controller` (Section 3.1) and its state layout.

    State: [F_re, F_im, Omega, t_a, count] (with ``aux='tone'`` the phasors
    of both harmonics first). The kernel `matching_update` runs the law
    without identifiability excitation (``aux='none'``).
    """

    dt: float
    N_exc: int
    eta: float
    x_set: float
    amp_gain: float
    aux: str
    aux_level: float
    aux_ratio: float
    aux_step: float
    N_aux: int
    u_max: float
    free: bool = False

    @classmethod
    def from_scenario(cls, s) -> "MatchingSettings":
        """The amplitude set point is the scenario's amplitude; the force bound
        its `u_max`, by default 10 x the nominal resonant force (`force_bound`)."""
        return cls(s.dt, N_exc=s.N_exc, eta=s.eta, x_set=s.amplitude,
                   amp_gain=s.amp_gain, aux=s.aux, aux_level=s.aux_level,
                   aux_ratio=s.aux_ratio, aux_step=s.aux_step, N_aux=s.N_aux,
                   u_max=force_bound(s), free=s.observer == "none")

    @property
    def harmonics(self) -> np.ndarray:
        return np.array([1.0, self.aux_ratio] if self.aux == "tone" else [1.0])

    def args(self) -> tuple:
        """Arguments of `matching_update` after (x, t, x_a, v_a, m, d, c)."""
        return (float(self.eta), int(self.N_exc), float(self.x_set),
                float(self.amp_gain), bool(self.free))

    def output_args(self) -> tuple:
        """Arguments of `controller_output` after (x, t)."""
        return (np.ascontiguousarray(self.harmonics, float), float(self.dt),
                float(self.u_max))

    def initial_state(self, scenario) -> np.ndarray:
        """Excitation designed at t = 0 (`matching_start`)."""
        return matching_start(scenario, eta=self.eta, N_exc=self.N_exc, aux=self.aux,
                              aux_step=self.aux_step)

    def state_labels(self) -> list:
        return _controller_state_labels((1, self.aux_ratio) if self.aux == "tone"
                                        else (1,))

    def input_labels(self) -> list:
        return list(MATCHING_INPUTS)


    def block(self, name: str = "controller"):
        return controller(self.dt, N_exc=self.N_exc, eta=self.eta, aux=self.aux,
                          aux_level=self.aux_level, aux_ratio=self.aux_ratio,
                          aux_step=self.aux_step, N_aux=self.N_aux,
                          x_set=self.x_set, amp_gain=self.amp_gain,
                          u_max=self.u_max, free=self.free, name=name)


@dataclass(frozen=True)
class DuffingControllerSettings(_ControllerState):
    """Settings of `duffing_controller` (Section 4.1); state [Re U_0..3,
    Im U_0..3, Omega, t_a, count]."""

    dt: float
    D: float
    eps: float
    N_exc: int
    eta: float
    form: str
    u_max: float

    harmonics = np.arange(4.0)

    @classmethod
    def from_scenario(cls, s) -> "DuffingControllerSettings":
        return cls(s.dt, D=s.D, eps=s.eps, N_exc=s.N_exc, eta=s.eta,
                   form=s.excitation, u_max=duffing_force_bound(s))

    def output_args(self) -> tuple:
        """Arguments of `controller_output` after (x, t)."""
        return self.harmonics, float(self.dt), float(self.u_max)

    def args(self) -> tuple:
        """Arguments of `duffing_update` after (x, t, x_a, v_a, a2, a3)."""
        return (float(self.D), float(self.eps), float(self.eta),
                self.form == "exact", int(self.N_exc))

    def initial_state(self, scenario) -> np.ndarray:
        """Excitation designed at t = 0, the estimates at zero (`duffing_start`)."""
        return duffing_start(scenario, D=self.D, eps=self.eps, eta=self.eta,
                             form=self.form, N_exc=self.N_exc)

    def state_labels(self) -> list:
        return _controller_state_labels((0, 1, 2, 3))

    def input_labels(self) -> list:
        return list(DUFFING_CONTROLLER_INPUTS)


    def block(self, name: str = "controller"):
        return duffing_controller(self.dt, D=self.D, eps=self.eps, N_exc=self.N_exc,
                                  eta=self.eta, form=self.form, u_max=self.u_max,
                                  name=name)
