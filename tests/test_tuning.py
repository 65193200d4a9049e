"""Observer tuning systems: placed polynomials, Bode data, simulated response.

References: characteristic polynomials from np.poly of independently built
matrices, `ct.frequency_response` of state-space models built here from
`scipy.signal.cont2discrete` and `ct.acker`, and a simulated sinusoidal
response of the discrete observer block itself.
"""

import math

import control as ct
import numpy as np
import pytest
import scipy.signal

from rtcontrol.observers import luenberger_observer
from rtcontrol.tuning import (
    continuous_gain,
    mismatch_system,
    observer_error_system,
    observer_filter,
    observer_poles,
    pole_sweep,
    velocity_noise_gain,
)

M, D, C, DT = 100e-9, 3e-5, 30.0, 3.6e-6
DELTA, W0 = D / (2 * M), math.sqrt(C / M)


def reference_discrete(m, d, c, dt, poles):
    A = np.array([[0, 1], [-c / m, -d / m]])
    B = np.array([[0], [1 / m]])
    Ad, Bd, *_ = scipy.signal.cont2discrete((A, B, np.eye(2), np.zeros((2, 1))), dt,
                                           "zoh")
    Cm = np.array([[1.0, 0.0]])
    L = np.atleast_2d(ct.acker(Ad.T, Cm.T, np.exp(np.asarray(poles) * dt))).T
    return Ad, Bd, Cm, L


@pytest.mark.parametrize("factor", [1.0, 10.0, 100.0], ids=["1", "10", "100"])
def test_aperiodic_limit_polynomials(factor):
    rate = factor * DELTA
    poles = observer_poles("aperiodic-delta", factor, m=M, d=D, c=C)
    cont = observer_error_system(M, D, C, poles)
    np.testing.assert_allclose(np.poly(cont.A), [1, 2 * rate, rate**2], rtol=1e-9)
    disc = observer_error_system(M, D, C, poles, DT)
    zp = math.exp(-rate * DT)
    np.testing.assert_allclose(np.poly(disc.A), [1, -2 * zp, zp**2], rtol=1e-9)
    assert disc.dt == DT and cont.dt == 0


def test_rules():
    np.testing.assert_allclose(observer_poles("aperiodic-omega", 2.0, m=M, d=D, c=C),
                               [-2 * W0, -2 * W0])
    b = observer_poles("butterworth", 1.0, m=M, d=D, c=C)
    np.testing.assert_allclose(np.abs(b), W0, rtol=1e-12)
    np.testing.assert_allclose(np.angle(b[0]), 3 * np.pi / 4, rtol=1e-12)
    with pytest.raises(ValueError, match="rule must be one of"):
        observer_poles("lqr", 1.0, m=M, d=D, c=C)


def test_continuous_gain_places_the_poles():
    poles = [-3e3 + 1e3j, -3e3 - 1e3j]
    L = continuous_gain(M, D, C, poles).reshape(2, 1)
    A = np.array([[0, 1], [-C / M, -D / M]])
    np.testing.assert_allclose(np.poly(A - L @ np.array([[1.0, 0.0]])),
                               np.real(np.poly(poles)), rtol=1e-12)


@pytest.mark.parametrize("dt", [None, DT], ids=["continuous", "discrete"])
def test_filter_bode_matches_independent_model(dt):
    poles = [-10 * DELTA] * 2
    sys = observer_filter(M, D, C, poles, dt)
    if dt is None:
        A = np.array([[0, 1], [-C / M, -D / M]])
        Cm = np.array([[1.0, 0.0]])
        L = np.atleast_2d(ct.acker(A.T, Cm.T, poles)).T
        ref = ct.ss(A - L @ Cm, np.hstack([L, [[0], [1 / M]]]), np.eye(2), 0)
    else:
        Ad, Bd, Cm, L = reference_discrete(M, D, C, DT, poles)
        ref = ct.ss(Ad - L @ Cm, np.hstack([L, Bd]), np.eye(2), 0, DT)
    omega = np.logspace(3, 5, 40)
    got = ct.frequency_response(sys, omega).complex
    want = ct.frequency_response(ref, omega).complex
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9 * np.abs(want).max())


def test_discrete_filter_matches_the_simulated_block():
    # y a sinusoid at 0.6 omega_0 with u = 0: the block's steady output
    # amplitude and phase equal the y -> vhat frequency response
    rate = 10 * W0  # fast observer: transients gone after a few hundred samples
    poles = [-rate] * 2
    block = luenberger_observer(DT, delta_obs=rate)
    n, w = 4000, 0.6 * W0
    t = np.arange(n) * DT
    y = np.cos(w * t)
    U = np.vstack([y, np.zeros(n), np.full(n, M), np.full(n, D), np.full(n, C)])
    vhat = ct.input_output_response(block, t, U).outputs[1]
    H = ct.frequency_response(observer_filter(M, D, C, poles, DT), [w]).complex
    Hv = complex(np.ravel(H[1, 0])[0])
    tail = slice(2000, n)
    expected = np.real(Hv * np.exp(1j * w * t[tail]))
    np.testing.assert_allclose(vhat[tail], expected, atol=1e-3 * abs(Hv))


def test_mismatch_vanishes_for_an_exact_model_and_not_otherwise():
    poles = [-10 * DELTA] * 2
    exact = mismatch_system(M, D, C, (1, 1, 1), poles, DT)
    wrong = mismatch_system(M, D, C, (1.2, 1, 1), poles, DT)
    w = np.array([W0])
    assert np.abs(ct.frequency_response(exact, w).complex).max() < 1e-9
    assert np.abs(ct.frequency_response(wrong, w).complex[0]).max() > 0.1


def test_velocity_noise_gain_is_smallest_near_omega_0():
    # a slow observer (delta_obs << omega_0) must cancel the plant's stiffness
    # with its gain (s2 ~ -omega_0**2), a fast one has s2 ~ delta_obs**2: both
    # amplify sensor noise into vhat; measured minimum near 1-1.5 omega_0
    rates = [10 * DELTA, W0, 10 * W0]
    gains = [velocity_noise_gain(M, D, C, [-r] * 2, DT) for r in rates]
    assert gains[1] < gains[0] and gains[1] < gains[2]
    # cross-check: energy of the unit-pulse response h_k = C_v A**(k-1) B_y
    sys = observer_filter(M, D, C, [-W0] * 2, DT)
    x, energy = sys.B[:, 0].copy(), 0.0
    for _ in range(20000):  # |pole| = exp(-omega_0 dt) = 0.94: converged
        energy += x[1] ** 2
        x = sys.A @ x
    np.testing.assert_allclose(math.sqrt(energy), gains[1], rtol=1e-9)


def test_pole_sweep_shapes():
    sweep = pole_sweep(M, D, C, [DELTA, 10 * DELTA], DT)
    assert sweep.shape == (2, 2)
    np.testing.assert_allclose(np.abs(sweep), np.exp(-np.array([[DELTA], [10 * DELTA]])
                                                     * DT) * np.ones((2, 2)), rtol=1e-6)


@pytest.mark.parametrize("delta_obs, obs_ratio, rate", [
    (None, None, 10 * DELTA), (17320.0, 0.43, 17320.0),
    (None, 0.43, 0.43 * math.sqrt(C / M))],
    ids=["paper-10-delta", "set", "default-ratio"])
def test_update_map_eigenvalues(delta_obs, obs_ratio, rate):
    from rtcontrol.scenarios import LinearScenario
    from rtcontrol.tuning import update_map_eigenvalues

    sc = LinearScenario(delta_obs=delta_obs, obs_ratio=obs_ratio)
    ev = np.sort(np.abs(update_map_eigenvalues(sc)))[::-1]
    # neutral amplitude and phase: the controller keeps what it finds
    np.testing.assert_allclose(ev[:2], 1.0, atol=1e-5)
    # the observer error decays by its double pole over N_exc samples
    np.testing.assert_allclose(ev[2:4], math.exp(-rate * sc.N_exc * DT), rtol=1e-4)
    assert ev[4] < 0.01


def test_excitation_level_separates_one_harmonic_from_two():
    from rtcontrol.analysis import excitation_level

    t = np.arange(400) * DT
    one = 0.02 * np.cos(W0 * t + 0.3)
    two = one + 1e-3 * np.cos(1.7 * W0 * t)
    lvl1 = excitation_level(t, one, W0, 100)
    lvl2 = excitation_level(t, two, W0, 100)
    assert np.all(np.isnan(lvl1[:99])) and np.nanmax(lvl1) < 1e-10
    # a second tone of 5 % amplitude: residual ~ 0.05 / sqrt(1 + 0.05**2)
    assert 0.02 < np.nanmin(lvl2) and np.nanmax(lvl2) < 0.08


def test_analyze_observer_cli(tmp_path, capsys):
    from rtcontrol.cli import main

    png = tmp_path / "obs.png"
    assert main(["analyze", "observer", "linear", "--set", "delta_obs=17320",
                 "--plot", str(png)]) == 0
    out = capsys.readouterr().out
    assert "continuous poles: -17320, -17320" in out
    assert f"exp(-delta_obs dt) = {math.exp(-17320 * DT):.8g}" in out
    assert png.stat().st_size > 10_000
    assert main(["analyze", "observer", "duffing"]) == 0
    assert "delta_obs = 1 (obs_factor * D * omega_0)" in capsys.readouterr().out
    assert main(["analyze", "observer", "duffing", "--set", "delta_obs=-1"]) == 2
