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

import control as ct
import numpy as np

from ._validation import check_integer, check_positive

__all__ = ["controller", "controller_state", "excitation", "matching_excitation"]


def matching_excitation(x_a: float, v_a: float, m: float, d: float, c: float,
                        eta: float = 1.0):
    """Return the force phasor F and frequency Omega of the matching excitation.

    Parameters
    ----------
    x_a, v_a : float
        State (m, m/s) at the anchor time t_a.
    m, d, c : float
        Mass, damping, stiffness; m and c positive.
    eta : float, optional
        Frequency ratio Omega / omega_0 (paper: 1).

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
    """
    Omega = eta * math.sqrt(c / m)
    xhat = math.sqrt(x_a * x_a + (v_a / Omega) ** 2)  # (2a)
    phi_x = math.atan2(-v_a / Omega, x_a)  # (2b), quadrant-correct
    F = complex(c - m * Omega**2, d * Omega) * xhat * cmath.exp(1j * phi_x)
    return F, Omega


def excitation(F: complex, Omega: float, tau: float) -> float:
    """Return Re{F exp(j Omega tau)}, the excitation `tau` s after the anchor."""
    return F.real * math.cos(Omega * tau) - F.imag * math.sin(Omega * tau)


def _zoh_sample(F: complex, Omega: float, tau: float, dt: float) -> float:
    """Held value for [t, t+dt) whose fundamental is Re{F e^{j Omega tau}}."""
    x = 0.5 * Omega * dt
    sinc = math.sin(x) / x if x != 0 else 1.0
    return excitation(F, Omega, tau + 0.5 * dt) / sinc


def controller_state(x_a, v_a, m, d, c, *, eta=1.0, N_exc=50, t_a=0.0):
    """Return the controller state right after an update at `t_a`.

    The excitation is designed by `matching_excitation` from the state
    (x_a, v_a) at t_a; the next update follows N_exc samples later.
    """
    F, Omega = matching_excitation(x_a, v_a, m, d, c, eta)
    return np.array([F.real, F.imag, Omega, t_a, 1 % int(N_exc)])


def controller(
    dt: float,
    *,
    N_exc: int = 50,
    eta: float = 1.0,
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

    def updfcn(t, x, u, params):
        count = int(x[4])
        if count == 0:
            xa, va, m, d, c = u
            return controller_state(xa, va, m, d, c, eta=params["eta"],
                                    N_exc=params["N_exc"], t_a=t)
        x = x.copy()
        x[4] = (count + 1) % int(params["N_exc"])
        return x

    def outfcn(t, x, u, params):
        return _zoh_sample(complex(x[0], x[1]), x[2], t - x[3], dt)

    kwargs.setdefault("inputs", ["xhat", "vhat", "m_f", "d_f", "c_f"])
    kwargs.setdefault("outputs", ["u"])
    kwargs.setdefault("states", ["F_re", "F_im", "Omega", "t_a", "count"])
    params = {"N_exc": N_exc, "eta": eta}
    return ct.nlsys(updfcn, outfcn, dt=dt, name=name, params=params, **kwargs)
