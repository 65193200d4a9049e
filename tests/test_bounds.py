"""Cramér–Rao bounds (issue 18, item 2): `rtcontrol.bounds`.

Checked against the closed form of the frequency of one real sinusoid in
white noise (Rife & Boorstyn 1974): var(omega dt) >= 24 sigma**2 /
(A**2 N (N**2 - 1)) with amplitude, phase and frequency unknown. The
loop's model with u = 0 and a negligible damping is that sinusoid (its
initial state is the unknown amplitude and phase; the decay rate is a 4th
unknown, orthogonal to the frequency to O(1/N)); the gain 1/m is then
unidentified, which leaves omega_0 = sqrt(c/m) untouched. The closed form
drops the terms sum cos(2 omega t_n + 2 phi) / N, of order 1/(N omega dt);
measured deviation 2.5/N at 1008 samples, 4.5/N at 403 (worst of three
phases): tolerance 8/N.
"""

import math

import numpy as np
import pytest

import rtcontrol as rt
from rtcontrol.bounds import crlb, crlb_window
from rtcontrol.sampling import oscillator_zoh, zoh_step

M, C, DT, A, SIGMA = 1e-7, 30.0, 3.6e-6, 0.02, 2e-5
W0 = math.sqrt(C / M)


def _free(n, d, phase):
    Phi, G = oscillator_zoh(M, d, C, DT)
    x = np.array([A * math.cos(phase), -A * W0 * math.sin(phase)])
    y = np.empty(n)
    for k in range(n):
        y[k] = x[0]
        x = zoh_step(Phi, G, x, 0.0)
    return y


@pytest.mark.parametrize("n", [403, 1008, 2015])
@pytest.mark.parametrize("phase", [0.0, 0.7, 1.9])
def test_bound_of_a_sinusoids_frequency_is_the_closed_form(n, phase):
    b = crlb_window(_free(n, 1e-9, phase), np.zeros(n), DT, M, 1e-9, C, SIGMA)
    closed = math.sqrt(24 * SIGMA**2 / (A**2 * n * (n**2 - 1))) / (W0 * DT)
    assert b["w0"] == pytest.approx(closed, rel=8 / n)


def test_bound_scales_with_the_noise_and_shrinks_with_the_window():
    y = _free(1000, 3e-5, 0.3)
    b1 = crlb_window(y, np.zeros(1000), DT, M, 3e-5, C, SIGMA)
    b2 = crlb_window(y, np.zeros(1000), DT, M, 3e-5, C, 2 * SIGMA)
    assert b2["w0"] == pytest.approx(2 * b1["w0"], rel=1e-9)
    short = crlb_window(y[:300], np.zeros(300), DT, M, 3e-5, C, SIGMA)
    assert short["w0"] > 5 * b1["w0"]  # ~ N**-1.5


def test_loop_bound_along_a_run():
    res = rt.simulate_run(rt.LinearScenario(t_sim=0.0072))
    b = crlb(res, SIGMA)
    assert b["t"].size == res.t.size // res.scenario.oe_window
    ok = np.isfinite(b["w0"])
    assert ok.sum() >= 0.6 * ok.size  # windows across the 3 steps are skipped
    # steady resonance at 60 dB over 300 samples: omega_0 to ~1e-5, d to ~1e-3
    assert np.all(b["w0"][ok] < 1e-3) and np.all(b["d"][ok] < 1e-1)
    assert np.all(b["d"][ok] > b["w0"][ok])  # d is the weaker direction


def test_bad_input_names_the_setting():
    with pytest.raises(ValueError, match="noise must be positive"):
        crlb_window(np.ones(20), np.zeros(20), DT, M, 3e-5, C, 0.0)
    with pytest.raises(ValueError, match="dt must be positive"):
        crlb_window(np.ones(20), np.zeros(20), -1.0, M, 3e-5, C, SIGMA)


# -- the Duffing loop -------------------------------------------------------------

def _duffing_bound_scipy(x0, u, dt, D, eps, a2, a3, noise):
    """The same Fisher information with scipy's solve_ivp (an independent
    integrator, tolerances 1e-11) and central differences."""
    from scipy.integrate import solve_ivp

    def response(th):
        def rhs(t, z):
            k = min(int(t / dt), u.size - 1)
            x, v = z
            return [v, u[k] - 2 * D * v - x - eps * (th[0] * x**2 + th[1] * x**3)]
        y = [th[2]]
        z = np.array(th[2:], float)
        for k in range(u.size - 1):
            sol = solve_ivp(rhs, (k * dt, (k + 1) * dt), z, rtol=1e-11, atol=1e-13)
            z = sol.y[:, -1]
            y.append(z[0])
        return np.array(y)

    th = np.array([a2, a3, *x0])
    J = np.empty((u.size, 4))
    for i in range(4):
        h = 1e-5 * max(abs(th[i]), 1.0)
        hi, lo = th.copy(), th.copy()
        hi[i] += h
        lo[i] -= h
        J[:, i] = (response(hi) - response(lo)) / (2 * h)
    cov = np.linalg.inv(J.T @ J) * noise**2
    return np.sqrt(np.diag(cov)[:2]) / np.abs(th[:2])


def test_duffing_bound_equals_an_independent_integration():
    """Forced response over 60 samples of Table 2's dt: the plant's RK4 (20
    sub-steps, local error ~(dt/20)**5) and solve_ivp agree to ~1e-9 in y,
    the sensitivities by central differences (step 1e-5) to ~1e-6; the
    bound, a smooth function of them, to 1e-3 (measured 2e-6)."""
    from rtcontrol.bounds import crlb_duffing_window

    s = rt.DuffingScenario()
    u = 0.2 * np.cos(np.arange(60) * s.dt)
    b = crlb_duffing_window((1.0, 0.0), u, s.dt, s.D, s.eps, 1.0, 1.5, 1e-3)
    ref = _duffing_bound_scipy((1.0, 0.0), u, s.dt, s.D, s.eps, 1.0, 1.5, 1e-3)
    np.testing.assert_allclose([b["a2"], b["a3"]], ref, rtol=1e-3)


def test_duffing_loop_bound_along_a_run():
    res = rt.simulate_run(rt.DuffingScenario.table_2())
    b = crlb(res, 1e-3)
    ok = np.isfinite(b["a2"])
    assert b["t"].size == 11 and ok.sum() == 9  # 2 windows hold a step
    # Table 2 at 60 dB over one memory (202 samples): a2 ~1.5 %, a3 ~0.8 %
    # (benchmarks/bench_efficiency.py)
    assert np.all((0.002 < b["a2"][ok]) & (b["a2"][ok] < 0.05))
    assert np.all((0.001 < b["a3"][ok]) & (b["a3"][ok] < 0.05))
    b2 = crlb(res, 2e-3)
    np.testing.assert_allclose(b2["a2"][ok], 2 * b["a2"][ok], rtol=1e-9)


def test_times_outside_the_run_are_refused():
    res = rt.simulate_run(rt.LinearScenario())
    with pytest.raises(ValueError, match="times must lie in the run"):
        crlb(res, SIGMA, times=[1.0])


# -- Allan deviation and its efficient-estimator bound (issue 19) -------------

def test_allan_deviation_of_white_frequency_noise_and_of_a_drift():
    from rtcontrol.metrics import allan_deviation

    rng = np.random.default_rng(11)
    s, dt, n = 1e-3, 1e-3, 200_000
    taus = np.array([1, 10, 100]) * dt
    adev = allan_deviation(s * rng.standard_normal(n), dt, taus)
    # white FM: s sqrt(dt / tau); the overlapping estimate at n_avg = tau/dt
    # has about (N / n_avg) * 0.75 degrees of freedom (>= 1500 here), so its
    # relative spread is below 1 / sqrt(2 * 1500) = 1.8 %: 6 %
    np.testing.assert_allclose(adev, s * np.sqrt(dt / taus), rtol=0.06)
    # a drift a t: every second difference is a tau**2, so exactly a tau / sqrt(2)
    a = 0.3
    t = np.arange(5000) * dt
    np.testing.assert_allclose(allan_deviation(a * t, dt, taus), a * taus / math.sqrt(2),
                               rtol=1e-9)
    assert np.isnan(allan_deviation(np.zeros(10), dt, [6 * dt]))[0]


def test_allan_bound_is_the_fisher_information_of_the_sampled_steady_state():
    import scipy.signal

    from rtcontrol.bounds import allan_bound

    m, d, c, dt, sigma, X = 1e-7, 3e-5, 30.0, 3.6e-6, 2e-5, 0.02
    w0 = math.sqrt(c / m)
    n = 4000  # 40 periods, 2 / delta
    t = np.arange(n) * dt

    def steady(omega_0, dd):  # y of the ZOH plant driven at w0 in steady state
        cc = m * omega_0 ** 2
        A = np.array([[0, 1], [-cc / m, -dd / m]])
        B = np.array([[0], [1 / m]])
        Ad, Bd, Cd, _, _ = scipy.signal.cont2discrete(
            (A, B, np.array([[1.0, 0.0]]), np.zeros((1, 1))), dt, "zoh")
        z = np.exp(1j * w0 * dt)
        H = (Cd @ np.linalg.solve(z * np.eye(2) - Ad, Bd))[0, 0]
        F = X * d * w0  # the force that gives amplitude X at the truth
        return np.real(F * H * np.exp(1j * w0 * t))

    J = np.empty((n, 2))
    for j, (p, h) in enumerate(((w0, 1e-6 * w0), (d, 1e-6 * d))):
        up = steady(p + h, d) if j == 0 else steady(w0, p + h)
        dn = steady(p - h, d) if j == 0 else steady(w0, p - h)
        J[:, j] = (up - dn) / (2 * h)
    cov = sigma ** 2 * np.linalg.inv(J.T @ J)
    # the closed form assumes the continuous phase slope 1/delta and drops
    # sum cos(2 w0 t) / N terms: O(1/(Q^2)) and O(1/(N w0 dt)) = 1e-4 apart
    assert math.sqrt(cov[0, 0]) / w0 == pytest.approx(
        allan_bound(n * dt, dt, sigma, X, m, d, c), rel=2e-3)
