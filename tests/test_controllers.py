"""Tests of the matching (resonant) excitation of Section 3.1.

Conventions checked here:

- ``matching_excitation(x_a, v_a, m, d, c, eta)`` returns (F, Omega) with
  u(t) = Re{F exp(j Omega (t - t_a))}, Omega = eta sqrt(c/m);
- the block ``controller`` has inputs ``['xhat', 'vhat', 'm_f', 'd_f',
  'c_f']``, output ``['u']`` and state ``['F_re', 'F_im', 'Omega', 't_a',
  'count']``; it redesigns at samples k = 0, N_exc, 2 N_exc, ... from its
  inputs at k, anchored at t_a = t_k, and the new phasor is in its state from
  sample k+1 on (no feedthrough);
- the held value for [t_k, t_k + dt) is the excitation at the interval
  midpoint divided by sinc(Omega dt / 2), so that the staircase's
  fundamental is the designed phasor.

References: the harmonic through (x_a, v_a), X = x_a - j v_a/Omega, and its
particular-solution force (c - m Omega^2 + j d Omega) X (derived without any
angle), ``solve_ivp`` (DOP853) of eq. (1), and the exact Fourier coefficient
of a held staircase.
"""

import cmath
import math

import control as ct
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from rtcontrol.controllers import _zoh_sample, controller, matching_excitation

M1, D1, C1, DT1 = 1e-7, 3e-5, 30.0, 3.6e-6
W0_1 = math.sqrt(C1 / M1)


def _phasor_reference(x_a, v_a, m, d, c, eta):
    """(F, Omega, X) from X = x_a - j v_a / Omega, no arctan involved.

    x_p(t) = Re{X e^{j Omega tau}} has x_p(0) = Re X = x_a and
    v_p(0) = Re{j Omega X} = -Omega Im X = v_a; inserting x_p into eq. (1)
    gives the force phasor F = (c - m Omega^2 + j d Omega) X.
    """
    Omega = eta * math.sqrt(c / m)
    X = complex(x_a, -v_a / Omega)
    return complex(c - m * Omega**2, d * Omega) * X, Omega, X


def _max_transient(F, Omega, X, m, d, c, x_a, v_a, t_a, periods=4):
    """Max |x(t) - x_p(t)| / |X| of eq. (1) driven by Re{F e^{j Omega (t - t_a)}}."""
    def f(t, z):
        u = (F * cmath.exp(1j * Omega * (t - t_a))).real  # smooth, no hold
        return [z[1], (u - d * z[1] - c * z[0]) / m]

    t_eval = t_a + np.linspace(0.0, periods * 2 * math.pi / Omega, 401)
    sol = solve_ivp(f, (t_eval[0], t_eval[-1]), [x_a, v_a], method="DOP853",
                    rtol=1e-11, atol=[1e-14 * abs(X), 1e-14 * abs(X) * Omega],
                    t_eval=t_eval)
    assert sol.success, sol.message
    x_p = (X * np.exp(1j * Omega * (t_eval - t_a))).real
    return np.max(np.abs(sol.y[0] - x_p)) / abs(X)


EXC_CASES = [
    #  x_a      v_a      m     d     c     eta
    (0.02,     0.0,     M1,   D1,   C1,   1.0),    # Table 1 initial state
    (0.013,   -150.0,   M1,   D1,   C1,   1.0),    # 4th quadrant
    (-0.015,   120.0,   M1,   D1,   C1,   1.0),    # x_a < 0, v_a > 0: arctan off by pi
    (-0.01,   -300.0,   M1,   D1,   C1,   1.0),    # x_a < 0, v_a < 0: arctan off by pi
    (0.0,      200.0,   M1,   D1,   C1,   1.0),    # x_a = 0: arctan undefined
    (0.01,     200.0,   M1,   D1,   C1,   0.8),    # below resonance
    (-0.01,    50.0,    1.0,  0.2,  1.0,  1.3),    # Table 2 linear, above resonance
]
EXC_IDS = ["table1-x0", "q4", "xneg-vpos", "xneg-vneg", "x0-zero", "eta0.8",
           "table2-eta1.3"]


@pytest.mark.parametrize("x_a, v_a, m, d, c, eta", EXC_CASES, ids=EXC_IDS)
def test_matching_excitation_phasor(x_a, v_a, m, d, c, eta):
    F, Omega = matching_excitation(x_a, v_a, m, d, c, eta)
    F_ref, Omega_ref, _ = _phasor_reference(x_a, v_a, m, d, c, eta)
    # polar (2a)/(2b) vs Cartesian phasor: algebraic identity, rtol 1e-12
    np.testing.assert_allclose(Omega, Omega_ref, rtol=1e-14)
    np.testing.assert_allclose(F, F_ref, rtol=1e-12, atol=1e-12 * abs(F_ref))


@pytest.mark.parametrize("x_a, v_a, m, d, c, eta", EXC_CASES, ids=EXC_IDS)
def test_matching_excitation_has_no_transient(x_a, v_a, m, d, c, eta):
    F, Omega = matching_excitation(x_a, v_a, m, d, c, eta)
    _, _, X = _phasor_reference(x_a, v_a, m, d, c, eta)
    t_a = 1.234e-5 if m < 1 else 3.0  # anchor away from t = 0
    dev = _max_transient(F, Omega, X, m, d, c, x_a, v_a, t_a)
    # DOP853 at rtol 1e-11 over 4 periods (measured ~2e-11 to 7e-11): ~1e-7
    assert dev < 1e-7, dev


def test_quadrant_plain_arctan_is_wrong_by_pi():
    # x_a < 0: arctan(-v_a / (Omega x_a)) of (2b) lands in the wrong half plane
    x_a, v_a = -0.015, 120.0
    F, Omega = matching_excitation(x_a, v_a, M1, D1, C1)
    x_hat = math.sqrt(x_a**2 + (v_a / Omega) ** 2)
    phi_arctan = math.atan(-v_a / (Omega * x_a))
    F_arctan = (complex(C1 - M1 * Omega**2, D1 * Omega) * x_hat
                * cmath.exp(1j * phi_arctan))
    # arctan phase is off by exactly pi: F_arctan = -F (algebraic, rtol 1e-12)
    np.testing.assert_allclose(F_arctan, -F, rtol=1e-12, atol=1e-12 * abs(F))
    # and with that force the plant is far from the harmonic through its state
    X = complex(x_a, -v_a / Omega)
    dev = _max_transient(F_arctan, Omega, X, M1, D1, C1, x_a, v_a, 0.0)
    assert dev > 0.1, dev  # an O(1) transient, not a tolerance question


def test_eta_changes_frequency_and_force():
    F1, Om1 = matching_excitation(0.01, 200.0, M1, D1, C1, 1.0)
    F2, Om2 = matching_excitation(0.01, 200.0, M1, D1, C1, 0.8)
    np.testing.assert_allclose(Om2, 0.8 * Om1, rtol=1e-15)  # one multiplication
    # at resonance the force is purely the damping term: Re{F/X} = c - m Omega^2 = 0
    X1 = complex(0.01, -200.0 / Om1)
    assert abs((F1 / X1).real) < 1e-9 * abs(F1 / X1)  # c - m (c/m): cancellation only
    X2 = complex(0.01, -200.0 / Om2)
    # Re{F/X} = c - m (eta w0)^2 = c (1 - eta^2): algebraic, rtol 1e-12
    np.testing.assert_allclose((F2 / X2).real, C1 * (1 - 0.8**2), rtol=1e-12)


# ---------------------------------------------------------------------------
# ZOH sampling of the excitation
# ---------------------------------------------------------------------------
def _held_fundamental(u_held, t_k, Omega, dt):
    """Fourier coefficient at Omega of the staircase u(t) = u_k on [t_k, t_k+dt).

    Over T = K dt spanning an integer number of periods,
    c1 = (2/T) int_0^T u(t) e^{-j Omega t} dt
       = (2/T) sum_k u_k e^{-j Omega t_k} (1 - e^{-j Omega dt}) / (j Omega),
    exact per hold interval. For u(t) = Re{G e^{j Omega t}}, c1 = G.
    """
    T = t_k.size * dt
    return (2 / T) * np.sum(u_held * np.exp(-1j * Omega * t_k)) * \
        (1 - np.exp(-1j * Omega * dt)) / (1j * Omega)


@pytest.mark.parametrize("samples_per_period, periods, t_a_samples", [
    (115, 2, 0.0),    # ~Table 1: omega_0 dt ~ 0.055
    (115, 2, 7.0),    # anchor at a later sample
    (115, 2, 0.3),    # anchor between samples
    (12, 1, 3.0),     # coarse sampling: sinc(pi/12) = 0.989
], ids=["table1", "t_a=7dt", "t_a=0.3dt", "coarse"])
def test_zoh_sample_fundamental_equals_designed_phasor(samples_per_period, periods,
                                                       t_a_samples):
    F, Omega = matching_excitation(0.013, -150.0, M1, D1, C1)
    K = samples_per_period * periods
    dt = 2 * math.pi * periods / (Omega * K)  # K samples span exactly `periods` periods
    t_k = np.arange(K) * dt
    t_a = t_a_samples * dt
    u_held = np.array([_zoh_sample(F, Omega, t - t_a, dt) for t in t_k])
    designed = F * cmath.exp(-1j * Omega * t_a)  # Re{F e^{j Omega (t - t_a)}}
    # exact Fourier sum over K samples: rounding only, ~K eps
    np.testing.assert_allclose(_held_fundamental(u_held, t_k, Omega, dt), designed,
                               rtol=1e-9, atol=1e-9 * abs(F))
    # the compensation matters: plain samples at t_k miss by ~Omega dt / 2
    u_plain = np.array([(F * cmath.exp(1j * Omega * (t - t_a))).real for t in t_k])
    assert abs(_held_fundamental(u_plain, t_k, Omega, dt) - designed) > 1e-3 * abs(F)


# ---------------------------------------------------------------------------
# The controller block
# ---------------------------------------------------------------------------
def test_controller_signal_names():
    ctrl = controller(DT1)
    assert ctrl.dt == DT1
    assert ctrl.input_labels == ["xhat", "vhat", "m_f", "d_f", "c_f"]
    assert ctrl.output_labels == ["u"]
    assert ctrl.state_labels == ["F_re", "F_im", "Omega", "t_a", "count"]
    # documented params keys
    assert ctrl.params["N_exc"] == 50 and ctrl.params["eta"] == 1.0


@pytest.mark.parametrize("N_exc, eta", [(5, 1.0), (7, 0.9), (1, 1.0)],
                         ids=["N5", "N7-eta0.9", "N1"])
def test_controller_block_updates_every_N_exc_samples(N_exc, eta):
    n = 4 * N_exc + 3
    k = np.arange(n)
    t = k * DT1
    # inputs that differ at every sample, so every redesign is visible
    xh = 0.01 * np.cos(0.3 * k) + 0.005
    vh = 100.0 * np.sin(0.5 * k)
    m_f = M1 * (1 + 0.01 * k)
    d_f = D1 * np.ones(n)
    c_f = C1 * (1 - 0.005 * k)
    ctrl = controller(DT1, N_exc=N_exc, eta=eta)
    resp = ct.input_output_response(ctrl, t, np.vstack([xh, vh, m_f, d_f, c_f]),
                                    np.zeros(5), return_states=True)
    S = resp.states
    updates = np.arange(0, n - 1, N_exc)  # designs at k = 0, N_exc, 2 N_exc, ...
    changed = np.flatnonzero(np.any(np.diff(S[:4], axis=1) != 0, axis=0)) + 1
    np.testing.assert_array_equal(changed, updates + 1)  # state changes at k + 1 only
    for ku in updates:
        F_ref, Om_ref, _ = _phasor_reference(xh[ku], vh[ku], m_f[ku], d_f[ku],
                                             c_f[ku], eta)
        # designed from the inputs at the update sample: algebraic, rtol 1e-12
        np.testing.assert_allclose(S[0, ku + 1] + 1j * S[1, ku + 1], F_ref,
                                   rtol=1e-12, atol=1e-12 * abs(F_ref))
        np.testing.assert_allclose(S[2, ku + 1], Om_ref, rtol=1e-14)
        np.testing.assert_allclose(S[3, ku + 1], t[ku], rtol=1e-15)  # anchor t_a = t_k
    # output at k: held value from the phasor in the state at k, midpoint + sinc
    u_ref = np.zeros(n)
    for j in range(1, n):
        F = S[0, j] + 1j * S[1, j]
        Om, t_a = S[2, j], S[3, j]
        x = Om * DT1 / 2
        mid = (F * cmath.exp(1j * Om * (t[j] + DT1 / 2 - t_a))).real
        u_ref[j] = mid * x / math.sin(x)
    # same formula on the same state: rtol 1e-12 (zero state at k = 0 gives u = 0)
    u_out = np.asarray(resp.outputs).reshape(-1)  # one output, n samples
    np.testing.assert_allclose(u_out, u_ref, rtol=1e-12, atol=1e-15)
    assert u_out[0] == 0.0


def test_controller_N_exc_is_a_params_key():
    n, N_exc = 14, 3
    t = np.arange(n) * DT1
    U = np.vstack([0.01 * np.cos(np.arange(n)), 50.0 * np.ones(n),
                   M1 * np.ones(n), D1 * np.ones(n), C1 * np.ones(n)])
    resp = ct.input_output_response(controller(DT1, N_exc=50), t, U, np.zeros(5),
                                    params={"N_exc": N_exc}, return_states=True)
    changed = np.flatnonzero(np.any(np.diff(resp.states[:4], axis=1) != 0, axis=0)) + 1
    np.testing.assert_array_equal(changed, np.arange(0, n - 1, N_exc) + 1)


@pytest.mark.parametrize("bad, message", [
    ({"dt": 0.0},    r"dt must be positive and finite; got dt=0.0"),
    ({"N_exc": 0},   r"N_exc must be an integer >= 1; got N_exc=0"),
    ({"eta": -1.0},  r"eta must be positive and finite; got eta=-1.0"),
], ids=["dt", "N_exc", "eta"])
def test_controller_rejects_bad_settings(bad, message):
    kwargs = {"dt": DT1, **bad}
    with pytest.raises(ValueError, match=message):
        controller(kwargs.pop("dt"), **kwargs)


# -- amplitude regulation (issue 12): an extra force in phase with the velocity

@pytest.mark.parametrize("x_a, v_a", [(0.02, 0.0), (0.01, 250.0), (-0.013, -150.0)])
@pytest.mark.parametrize("x_set", [0.02, 0.015, 0.03, 0.2, 0.0])
def test_amplitude_regulation_adds_a_bounded_velocity_phase_force(x_a, v_a, x_set):
    gain = 10.0
    F0, Om = matching_excitation(x_a, v_a, M1, D1, C1)  # the paper's law
    F, Om2 = matching_excitation(x_a, v_a, M1, D1, C1, 1.0, x_set, gain)
    assert Om2 == Om
    xhat = math.hypot(x_a, v_a / Om)
    # independent form: the state's phasor X = x_a - j v_a / Omega; at
    # resonance the law's force is j d Omega X, the regulation adds
    # j d Omega (target - xhat) X / xhat with target - xhat bounded to
    # [-2 xhat, xhat] (0 with x_set = 0: regulation off)
    X = complex(x_a, -v_a / Om)
    extra = 0.0 if x_set == 0 else min(max(gain * (x_set - xhat), -2 * xhat), xhat)
    expected = F0 + 1j * D1 * Om * extra * X / xhat
    assert abs(F - expected) <= 1e-12 * abs(F0)  # a few roundings of |F0|
    assert abs(F - F0) <= 2 * abs(F0) * (1 + 1e-12)  # never more than twice


def test_amplitude_regulation_moves_the_envelope_at_gain_times_delta():
    # the resonant plant driven by the regulated law from 1.2 x_set: over one
    # update interval the amplitude moves by gain * delta * (x_set - A) * T
    # (first order in delta T = 0.027), the envelope equation of the docstring
    from rtcontrol.sampling import oscillator_zoh

    dt, N, gain, x_set = 3.6e-6, 50, 2.0, 0.02
    Om = math.sqrt(C1 / M1)
    x = np.array([1.2 * x_set, 0.0])
    F, _ = matching_excitation(x[0], x[1], M1, D1, C1, 1.0, x_set, gain)
    Phi, Gamma = oscillator_zoh(M1, D1, C1, dt)
    for k in range(N):
        tau = (k + 0.5) * dt  # ZOH midpoint sample of the designed force
        x = Phi @ x + Gamma * (F * np.exp(1j * Om * tau)).real
    change = math.hypot(x[0], x[1] / Om) - 1.2 * x_set
    delta = D1 / (2 * M1)
    expected = gain * delta * (x_set - 1.2 * x_set) * N * dt  # -0.9 % of A
    # the envelope equation is first order in gain * delta * N dt = 0.054:
    # the second-order term is below half of that, 3 % of the change
    # (measured 0.6 %); the paper's law (gain 0) changes A by 2e-5 of it
    assert change == pytest.approx(expected, rel=3e-2)


@pytest.mark.parametrize("kw, message", [
    ({"x_set": -1.0}, r"x_set must be finite and >= 0; got x_set=-1.0"),
    ({"amp_gain": math.inf}, r"amp_gain must be finite and >= 0; got amp_gain=inf")])
def test_amplitude_regulation_settings_are_checked(kw, message):
    with pytest.raises(ValueError, match=message):
        controller(DT1, **kw)


# -- the force bound u_max (issue 17): one setting, every driver ----------------

def test_default_force_bound_is_ten_resonant_forces_and_holds_on_a_spike():
    import math

    import rtcontrol as rt
    from rtcontrol.controllers import MatchingSettings

    sc = rt.LinearScenario()
    nom = sc.nominal
    bound = MatchingSettings.from_scenario(sc).u_max
    assert bound == pytest.approx(10 * nom["d"] * math.sqrt(nom["c"] / nom["m"])
                                  * sc.amplitude, rel=1e-15)
    ref = rt.simulate_run(sc, progress=False)
    assert np.max(np.abs(ref["u"])) < 0.5 * bound  # Table 1 never meets it
    tr = rt.Tracker(sc)
    us = [tr.step(sc.amplitude * math.cos(0.063 * k)) for k in range(300)]
    us += [tr.step(1e6 * sc.amplitude)]  # one absurd sample
    us += [tr.step(sc.amplitude * math.cos(0.063 * k)) for k in range(301, 600)]
    assert np.all(np.isfinite(us)) and np.max(np.abs(us)) <= bound


@pytest.mark.parametrize("loop", ["linear", "duffing"])
def test_a_force_bound_binds_the_same_on_both_engines(loop):
    import rtcontrol as rt

    sc = (rt.LinearScenario(t_sim=0.4e-3, u_max=2e-3) if loop == "linear"
          else rt.DuffingScenario.table_2(t_sim=20.0, u_max=0.1))  # forces reach ~0.2
    a = rt.simulate_run(sc, engine="python-control", progress=False)
    b = rt.simulate_run(sc, engine="fast", progress=False)
    np.testing.assert_array_equal(a["u"], b["u"])
    assert np.max(np.abs(a["u"])) == sc.u_max  # it binds, at the bound exactly


def test_force_bound_must_be_positive():
    import rtcontrol as rt

    with pytest.raises(ValueError, match="u_max must be positive"):
        rt.LinearScenario(u_max=0.0)
    with pytest.raises(ValueError, match="u_max must be positive"):
        rt.DuffingScenario(u_max=-1.0)
