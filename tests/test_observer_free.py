"""The paper's observer-free variant (Section 6; ``observer='none'``, issue 19).

"A signal of constant amplitude with time-varying frequency according to
the estimated system parameters": checked against that definition itself
(the drive's phasor and frequency at every update), on both drivers.
"""

import math

import numpy as np
import pytest

import rtcontrol as rt
from rtcontrol.controllers import controller_output, free_excitation, matching_update


def test_free_excitation_keeps_the_amplitude_and_continues_the_phase():
    F_old, Omega_old, t_a, t = complex(0.3, -0.4), 17000.0, 1e-4, 1.36e-4
    m, c, eta = 1.2e-7, 30.0, 1.0
    F, Omega = free_excitation(F_old.real, F_old.imag, Omega_old, t_a, t, m, c, eta)
    assert Omega == pytest.approx(math.sqrt(c / m), rel=1e-15)
    assert abs(F) == pytest.approx(abs(F_old), rel=1e-15)
    # the drive's phase at t: that of the old phasor advanced by Omega_old (t - t_a)
    expected = F_old * np.exp(1j * Omega_old * (t - t_a))
    assert F == pytest.approx(expected, rel=1e-12)


def test_the_update_ignores_the_state_estimate():
    x = np.array([0.3, -0.4, 17000.0, 0.0, 0.0])
    a = matching_update(x, 1e-4, 0.02, 5.0, 1e-7, 3e-5, 30.0, 1.0, 50, 0.02, 10.0, True)
    b = matching_update(x, 1e-4, -7.0, 1e3, 1e-7, 9e-5, 30.0, 1.0, 50, 0.02, 10.0, True)
    np.testing.assert_array_equal(a, b)  # neither x_a, v_a nor d enter


@pytest.fixture(scope="module")
def free_run():
    sc = rt.LinearScenario(observer="none")
    return rt.simulate_run(sc, estimator="oe", noise=1e-3 * sc.amplitude, seed=3,
                           progress=False)


def test_the_loop_drives_at_constant_amplitude_and_the_estimated_frequency(free_run):
    r, sc = free_run, free_run.scenario
    labels = r.response.state_labels
    X = r.response.states
    F = X[labels.index("controller_F_re")] + 1j * X[labels.index("controller_F_im")]
    Omega = X[labels.index("controller_Omega")]
    # |F| is the first design's (the matching law at t = 0: nominal
    # resonance at x0, |F| = d_nom omega_nom x0), to rounding
    nom = sc.nominal
    F0 = nom["d"] * math.sqrt(nom["c"] / nom["m"]) * sc.x0
    np.testing.assert_allclose(np.abs(F), F0, rtol=1e-12)
    # at each update k (every N_exc samples: the state starts at count 1,
    # so at k = N_exc - 1, 2 N_exc - 1, ...) the new frequency is
    # eta sqrt(c_f / m_f) of the estimates at k
    k = np.arange(sc.N_exc - 1, r.t.size - 1, sc.N_exc)
    w_f = np.sqrt(r["c_f"] / r["m_f"])
    np.testing.assert_allclose(Omega[k + 1], sc.eta * w_f[k], rtol=1e-12)
    assert np.ptp(Omega) > 0.01 * Omega[0]  # it did follow the estimates
    assert np.all(np.isfinite(r["u"]))


def test_the_force_has_no_jump_at_an_update(free_run):
    r, sc = free_run, free_run.scenario
    labels = r.response.state_labels
    X = r.response.states
    x_c = X[[i for i, s in enumerate(labels) if s.startswith("controller_")]]
    harm, u_max = np.array([1.0]), math.inf
    # the force just after each update against the old phasor continued
    for k in range(sc.N_exc - 1, r.t.size - 1, sc.N_exc):
        new = controller_output(x_c[:, k + 1], r.t[k + 1], harm, sc.dt, u_max)
        old = controller_output(x_c[:, k], r.t[k + 1], harm, sc.dt, u_max)
        # the held sample is the phasor at the interval's midpoint over
        # sinc(Omega dt / 2): after the update (anchor t_k) the two differ in
        # phase by (Omega_new - Omega_old) 1.5 dt and in the sinc by
        # Omega dt**2 / 12 per unit of Omega; a jump would be ~|F|
        dOmega = abs(x_c[2, k + 1] - x_c[2, k])
        bound = abs(complex(*x_c[:2, k])) * dOmega * sc.dt * (1.5 + x_c[2, k] * sc.dt / 12)
        assert abs(new - old) <= 1.01 * bound + 1e-15


def test_both_drivers_run_the_observer_free_loop_alike():
    sc = rt.LinearScenario(observer="none", t_sim=1.5e-3)
    a = rt.simulate_run(sc, estimator="arx", engine="python-control", progress=False)
    b = rt.simulate_run(sc, estimator="arx", engine="fast", progress=False)
    for name in a.columns()[1:]:
        np.testing.assert_array_equal(b[name], a[name], err_msg=name)


@pytest.mark.parametrize("kw, estimator, message", [
    ({"observer": "none", "aux": "tone"}, "oe",
     r"^observer='none' \(the observer-free drive\) needs aux='none'; got aux='tone'$"),
    ({"observer": "none"}, "pll", r"the PLL has its own oscillator \(got "
                                  r"estimator='pll', observer='none'\)"),
    ({"observer": "kalman"}, "oe", r"^observer must be one of"),
], ids=["aux", "pll", "unknown"])
def test_observer_free_refusals_name_the_setting(kw, estimator, message):
    with pytest.raises(ValueError, match=message):
        rt.simulate_run(rt.LinearScenario(t_sim=1e-3, **kw), estimator=estimator,
                        progress=False)
