"""Sensor and actuator health of the linear loop (`rtcontrol.blocks.health`):
a stuck sensor, an amplitude collapse and a hidden force limit are flagged
(``fault`` bits 1, 2, 4), the estimates held while a fault stands, and a
healthy loop is not flagged."""

import math

import numpy as np
import pytest

import rtcontrol as rt
from rtcontrol.blocks.gate import GateSettings
from rtcontrol.blocks.health import (
    COLLAPSE,
    HealthSettings,
    SensorHealthSettings,
    health_output,
    health_update,
    sensor_health_update,
)
from rtcontrol.campaign import amplitude_settled, frozen_sensor_run, outside_steps
from rtcontrol.fast import simulate_run

SIGMA = 2e-5  # 60 dB below x0
T1 = rt.LinearScenario(t_sim=0.036)


@pytest.mark.parametrize("freeze_at", [1200, 3700])  # 50 samples before a step of m / c
def test_a_frozen_sensor_is_flagged_within_two_windows_and_the_estimates_held(freeze_at):
    """y frozen at its last value (a Tracker fed the plant, `frozen_sensor_run`):
    the gate stops using it after a tenth of a window (the run of equal
    samples a live sensor never gives at this amplitude), flags it stuck at
    two longest windows (2 L_max samples) and the flag stands; the used
    parameters stay where they were (within 1e-3: nothing enters the fits;
    the low-pass settles what it had), the force within 1.5x its pre-fault
    peak (the observer predicts the plant it knows; the plant steps while
    the sensor is frozen: measured 1.00x and 1.07x)."""
    sc = rt.LinearScenario(t_sim=0.018)
    r = frozen_sensor_run(sc, freeze_at, freeze_at + 1500, noise=SIGMA, seed=1)
    assert r["delay"] is not None and r["delay"] < 2 * sc.oe_window
    assert r["standing"] and not r["early"]
    assert r["moved"] <= 1e-3
    assert r["force"] <= 1.5


def test_the_stuck_test_counts_equal_samples_within_the_adc_step():
    """With an ADC, equal codes are equal samples; without, equality is exact."""
    g = GateSettings.from_scenario(rt.LinearScenario(y_bits=10))
    assert g.q == 2 * 2 * rt.LinearScenario().amplitude / 2 ** 10
    assert GateSettings.from_scenario(rt.LinearScenario()).q == 0.0
    assert g.n_suspect == max(10, rt.LinearScenario().oe_window // 10)  # a tenth
    assert g.n_stuck == 2 * rt.LinearScenario().oe_window


def test_an_amplitude_collapse_with_the_force_free_is_flagged():
    """The used position's amplitude below 0.3 x0 for a window, the force not
    at its bound: bit 2; at its bound the small amplitude is what the force
    allows: no flag."""
    sc = rt.LinearScenario()
    hs = HealthSettings.from_scenario(sc)
    x = hs.initial_state()
    a, w = 0.2 * sc.x0, math.sqrt(sc.c / sc.m)
    for k in range(3 * hs.n):
        y = a * math.cos(w * sc.dt * k)
        health_update(x, y, 0.0, y, -a * w * math.sin(w * sc.dt * k), sc.m, sc.d, sc.c,
                      sc.m, sc.c, 1.0, *hs.args())
    assert health_output(x, 0.0) == 2.0 and 0.2 < COLLAPSE
    x = hs.initial_state()
    for k in range(3 * hs.n):
        y = a * math.cos(w * sc.dt * k)
        health_update(x, y, hs.u_max, y, -a * w * math.sin(w * sc.dt * k), sc.m, sc.d,
                      sc.c, sc.m, sc.c, 1.0, *hs.args())
    assert health_output(x, 0.0) == 0.0


@pytest.mark.parametrize("seed", [1, 2])
def test_a_hidden_force_limit_is_flagged_and_held(seed):
    """The force clipped at half the resonant force where the controller does
    not know it (``u_hidden_max=5.2e-3``, a constant plant): the third
    harmonic of y, fitted with the fundamental over 1000 samples once the
    loop's excitation has stood for as long, is flagged (bit 4) within 2000
    samples after the amplitude has settled (to 5 % of its end value;
    measured seeds 1-5: at most 48 samples after, most before), and the
    estimates are held while it stands."""
    base = T1.replace(u_hidden_max=5.2e-3)
    sc = base.replace(m_step=(1.0, base.m), d_step=(1.0, base.d), c_step=(1.0, base.c))
    r = simulate_run(sc, noise=SIGMA, seed=seed, progress=False)
    flagged = np.flatnonzero(r["fault"].astype(int) & 4)
    assert flagged.size and flagged[0] <= amplitude_settled(r) + 2000
    # held from the sample after the flag on (the safety's output is its state)
    assert np.all(r["held"][flagged[1:]] == 1)


@pytest.mark.parametrize("seed", [1, 2])
def test_a_healthy_loop_is_not_flagged(seed):
    """Table 1 at 60 dB: no sample flagged outside the 1000 samples after each
    step (the issue allows 1 %)."""
    r = simulate_run(T1, noise=SIGMA, seed=seed, progress=False)
    assert np.mean(r["fault"][outside_steps(r)] > 0) <= 0.01


@pytest.mark.parametrize("jump", ["m+150%", "c+150%", "d+150%", "m-50%,c+150%",
                                  "m+150%,c-50%"])
def test_the_jump_grid_at_60_db_is_not_flagged(jump):
    """Jumps of the grid at 60 dB (seed 1; the whole grid over seeds 1-5 in
    benchmarks/bench_faults.py): at most 1 % of the samples outside the 1000
    after the jump flagged."""
    sc = T1.with_jump(rt.JUMP_GRID[jump], 0.5)
    r = simulate_run(sc, noise=SIGMA, seed=1, progress=False)
    assert np.mean(r["fault"][outside_steps(r)] > 0) <= 0.01


def test_the_noise_free_jump_grid_is_not_flagged():
    for factors in rt.JUMP_GRID.values():
        r = simulate_run(rt.LinearScenario(t_sim=0.0072).with_jump(factors, 0.5),
                         progress=False)
        assert not np.any(r["fault"][outside_steps(r)] > 0)


def test_estimate_marks_the_windows_of_a_frozen_sensor_not_valid(tmp_path):
    """``estimate``: a record whose y freezes for a while gives valid 0 on
    every row whose window holds the frozen samples, and valid estimates
    again a window after."""
    from rtcontrol.cli import main
    from rtcontrol.io import write_columns

    sc = rt.LinearScenario(t_sim=0.0072)
    r = simulate_run(sc, noise=SIGMA, seed=1, progress=False)
    y = np.array(r["y"])
    a, b = 800, 1000
    y[a:b] = y[a - 1]
    data, out = tmp_path / "rec.csv", tmp_path / "est.csv"
    write_columns(data, {"t": r.t, "u": r["u"], "y": y})
    assert main(["estimate", "linear", "--data", str(data), "--out", str(out)]) == 0
    est = np.genfromtxt(out, delimiter=",", names=True)
    W = sc.oe_window
    n_suspect = max(10, W // 10)
    first = a + n_suspect - 2  # the sample that makes the run n_suspect long
    assert np.all(est["valid"][first:b + W - 1] == 0)
    assert np.any(est["valid"][b + W:] == 1) and np.any(est["valid"][W:a] == 1)


def test_the_harmonic_test_equals_a_weighted_least_squares_fit():
    """The distortion's chi-square from the state's Cholesky form against
    numpy's weighted least squares over the same samples (the fit's
    exponential weights, the harmonic's covariance block inverted): equal to
    rounding (1e-9 relative: normal equations of ~1e3 weighted samples)."""
    from rtcontrol.blocks.health import _D2, N3, SETTLE, _third_harmonic_chi2

    sc = rt.LinearScenario()
    hs = HealthSettings.from_scenario(sc)
    x = hs.initial_state()
    w, dt, a = math.sqrt(sc.c / sc.m), sc.dt, sc.x0
    rng = np.random.default_rng(3)
    n = int((SETTLE + 1.5) * N3)
    k = np.arange(n)
    th = w * dt * k
    y = a * np.cos(th) + 6e-6 * np.cos(3 * th + 0.4) + SIGMA * rng.standard_normal(n)
    for j in range(n):
        health_update(x, y[j], 0.0, a * math.cos(th[j]), -a * w * math.sin(th[j]), sc.m,
                      sc.d, sc.c, sc.m, sc.c, 1.0, *hs.args())
    start = int(SETTLE * N3)  # the fit takes samples from here on
    lam = 1.0 - 1.0 / N3
    wts = lam ** (n - 1 - k[start:])
    ph = th[start:]
    A = np.column_stack([np.cos(ph), np.sin(ph), np.ones(ph.size), np.cos(3 * ph),
                         np.sin(3 * ph)])
    G = A.T @ (A * wts[:, None])
    coef = np.linalg.solve(G, A.T @ (wts * y[start:]))
    V = np.linalg.inv(G)[3:, 3:]
    sigma2 = x[_D2] / 6.0  # the state's noise variance (its second differences)
    ref = coef[3:] @ np.linalg.solve(V, coef[3:]) * (2.0 - 1.0 / N3) / sigma2
    got = _third_harmonic_chi2(x, 0.0)
    np.testing.assert_allclose(got, ref, rtol=1e-9)
    assert got > 25  # 6e-6 against 2e-5 noise over ~1e3 weighted samples: ~50
    assert sigma2 == pytest.approx(SIGMA ** 2, rel=0.1)  # 6 sigma**2 in expectation


# -- the Duffing loop: the stuck sensor and the collapse (no distortion monitor:
#    its plant's third harmonic is the model's, eq. (6))

DUFFING = rt.DuffingScenario(a2_step=(1.0, 3.0), a3_step=(1.0, 4.5))  # no step


@pytest.mark.parametrize("noise, seed", [(1e-3, 1), (0.0, None)])
def test_a_frozen_duffing_sensor_is_flagged_within_two_windows(noise, seed):
    """The gate flags it stuck at two windows (2 M samples; measured 498) and
    the flag stands; the force within 1.5x its pre-fault peak (measured
    1.08-1.09x). Not asserted: the used parameters before the flag (the
    Duffing windows take the observer's predictions for the unused samples,
    and those fits move a2_f, a3_f: measured up to 0.96 relative)."""
    r = frozen_sensor_run(DUFFING, 1200, 2000, noise=noise, seed=1 if seed is None else seed)
    assert r["delay"] is not None and r["delay"] <= 2 * DUFFING.M
    assert r["standing"] and not r["early"]
    assert r["force"] <= 1.5


def test_a_duffing_amplitude_collapse_is_flagged_and_a_healthy_run_is_not():
    hs = SensorHealthSettings.from_scenario(DUFFING)
    assert hs.state_labels() == HealthSettings.from_scenario(T1).state_labels()[:3]
    x = hs.initial_state()
    for k in range(3 * hs.n):
        sensor_health_update(x, 0.2 * math.cos(DUFFING.dt * k), 0.0, *hs.args())
    assert health_output(x, 0.0) == 2.0
    assert health_output(x, 1.0) == 3.0  # with the gate's stuck flag
    for seed in (1, 2):
        r = simulate_run(rt.DuffingScenario(), noise=1e-3, seed=seed, progress=False)
        assert np.all(r["fault"] == 0)
