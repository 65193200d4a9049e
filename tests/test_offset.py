"""The linear loop's slow sensor offset (`offset`, on by default): the
output-error estimator's ``offset_hat``, subtracted by the gate."""

import numpy as np
import pytest

import rtcontrol as rt
from rtcontrol.estimators.output_error import estimate_output_error
from rtcontrol.fast import simulate_run
from rtcontrol.sampling import oscillator_zoh

O = 2e-4  # 1 % x0
SHORT = rt.LinearScenario(t_sim=0.0036, y_offset=O)


@pytest.mark.parametrize("engine", ["fast", "python-control"])
def test_a_noise_free_offset_is_found_exactly_and_the_drivers_agree(engine):
    """Noise-free, the first trusted full window gives the offset exactly
    (its fit is exact, the constant one of its columns) and the fading
    average starts at it: offset_hat = y_offset to the rounding of the
    window's sums of samples the size of x0 (1e-12 x0: 1e4 ulp of margin);
    both drivers run the same kernels."""
    r = simulate_run(SHORT, engine=engine, progress=False)
    o = r["offset_hat"]
    first = int(np.argmax(o != 0))
    assert 0 < first < 2 * SHORT.L  # after the first full window
    assert np.all(o[:first] == 0)
    tol = 1e-12 * SHORT.amplitude
    np.testing.assert_allclose(o[first:], O, rtol=0, atol=tol)
    assert r.columns()[-1] == "offset_hat" and r.offset_estimated
    ref = simulate_run(SHORT, engine="fast", progress=False)
    np.testing.assert_allclose(r["offset_hat"], ref["offset_hat"], rtol=0, atol=tol)
    np.testing.assert_allclose(r["d_f"], ref["d_f"], rtol=1e-9)


@pytest.mark.parametrize("seed", [1, 2])
@pytest.mark.parametrize("y_offset, y_drift", [(O, 0.0), (10 * O, 0.0), (0.0, 5.56e-3)])
def test_the_offset_estimate_is_within_its_standard_error(seed, y_offset, y_drift):
    """At 60 dB the offset at the end of each segment is within 4 of its
    standard errors (one longest window's; the fading average over about one
    such window is no better). A drift it follows with a lag: a window's
    constant is the offset at its middle (Lb / 2 samples ago) and the
    average remembers one window more (Lb), so 1.5 Lb samples of drift (1 %
    x0 over the run: 9e-6 m, half the noise's standard deviation: d 0.28 %
    against 0.21 % without the drift, benchmarks/README.md)."""
    sc = rt.LinearScenario(t_sim=0.036, y_offset=y_offset, y_drift=y_drift)
    r = simulate_run(sc, noise=2e-5, seed=seed, progress=False)
    true = y_offset + y_drift * r.t
    lag = 1.5 * sc.oe_window * sc.dt * abs(y_drift)
    for _, b in r.segments():
        k = int(np.searchsorted(r.t, b - 1e-12)) - 1
        assert abs(r["offset_hat"][k] - true[k]) <= 4 * r["offset_se"][k] + lag
        # sigma / sqrt(300) = 1.15e-6, raised by the constant's correlation with
        # the window's free response
        assert r["offset_se"][k] < 2e-6


def test_offset_0_is_the_loop_without_it():
    """``offset=0``: no offset estimated, no column, the gate reads no offset."""
    sc = SHORT.replace(offset=0)
    r = simulate_run(sc, progress=False)
    assert not r.offset_estimated and "offset_hat" not in r.columns()
    assert np.all(r["offset_hat"] == 0)
    assert rt.loop_parts(sc).settings["gate"].offsets == ()
    assert rt.loop_parts(SHORT).settings["gate"].offsets == ("offset_hat",)


def test_the_offline_estimate_subtracts_its_own_offset():
    """`estimate_output_error` reads y as recorded (no gate in front): the
    estimator subtracts its offset itself and finds it, and the parameters,
    exactly on an exact recording."""
    m, d, c, dt, n = 1e-7, 3e-5, 30.0, 3.6e-6, 1500
    Phi, Gamma = oscillator_zoh(m, d, c, dt)
    rng = np.random.default_rng(0)
    u = 5e-3 * np.cos(np.sqrt(c / m) * dt * np.arange(n)) + 1e-4 * rng.standard_normal(n)
    x, xs = np.zeros(2), np.empty(n)
    for k in range(n):
        xs[k] = x[0]
        x = Phi @ x + Gamma * u[k]
    t = dt * np.arange(n)
    est = estimate_output_error(t, u, xs + O, nominal=(m, d, c), offset=True)
    np.testing.assert_allclose(est["offset_hat"][-1], O, rtol=1e-9)
    np.testing.assert_allclose([est["m_hat"][-1], est["d_hat"][-1], est["c_hat"][-1]],
                               [m, d, c], rtol=1e-6)
    assert "offset_hat" not in estimate_output_error(t, u, xs, nominal=(m, d, c))
