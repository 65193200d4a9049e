"""Issue 12: the default linear loop re-acquires after large parameter jumps.

The grid around Table 1 (m = 100 ng, d = 3e-5 Ns/m, c = 30 N/m): m and c
each -50, -20, +20, +50, +150 %, d -50 and +150 %, and two jumps at the
same instant, (m -50 %, c +150 %) and (m +150 %, c -50 %) (omega_0 x2.24
and x0.45). Each jump alone at mid-run of a 7.2 ms run and at 0.25 of
Table 1's 3.6 ms run, noise-free; m +150 % and c +150 % at mid-run of the
36 ms noise scenario at 60 dB (sigma = 2e-5 m), seeds 1-5.

Bounds are the issue's. Settling: omega_0 within 1 % and d within 5 % of
the truth and staying (`TrackingResult.resonance_settling_times`); steady
state: median over the last 0.5 ms of a segment noise-free, 2 ms at
60 dB. Noise-free, the exact ZOH plant makes the post-jump window exactly
fitted by one model, so the steady errors sit at rounding level
(measured <= 1e-11; the bound 1e-6 is the issue's); the settling times
measured are in docs/linear.md ("Jumps").
"""

import math

import numpy as np
import pytest

import rtcontrol as rt
from rtcontrol.analysis import steady_state_error

BASE = {"m": 100e-9, "d": 3e-5, "c": 30.0}
GRID = rt.JUMP_GRID
SIGMA = 2e-5  # 60 dB on x0 = 0.02 m


def jump_scenario(jump: str, fraction: float, t_sim: float) -> rt.LinearScenario:
    """Table 1's plant with the one jump `jump` at `fraction` of `t_sim`."""
    return rt.LinearScenario(t_sim=t_sim).with_jump(GRID[jump], at=fraction)


def _settle_bound(jump: str) -> float:
    if len(GRID[jump]) == 1:
        return 1.0e-3
    # combined jumps: three periods of the new resonance
    f = GRID[jump]
    w0 = math.sqrt(BASE["c"] * f["c"] / (BASE["m"] * f["m"]))
    return 3 * 2 * math.pi / w0


def _peaks(res):
    """Peak |x| / x0 per 100 samples, and per segment its last half."""
    peaks = res.peak_ratios(100)
    t_win = res.t[:peaks.size * 100:100]
    late = [peaks[(t_win >= (a + b) / 2) & (t_win + 100 * res.scenario.dt <= b)]
            for a, b in res.segments()]
    return peaks, np.concatenate(late)


CASES = [(j, 0.5, 0.0072) for j in GRID] + [(j, 0.25, 0.0036) for j in GRID]


@pytest.fixture(scope="module", params=CASES, ids=[f"{j}@{f}" for j, f, _ in CASES])
def noise_free(request):
    jump, fraction, t_sim = request.param
    return jump, fraction, rt.simulate_linear(jump_scenario(jump, fraction, t_sim),
                                              progress=False)


def test_noise_free_jump_settles_with_exact_steady_state(noise_free):
    jump, _, res = noise_free
    (settle,) = res.resonance_settling_times(0.01, 0.05, "_f")
    assert settle <= _settle_bound(jump)  # measured 0.15-0.19 ms
    errs = res.resonance_errors("_f")
    for a, b in res.segments():
        for name in ("w0", "d"):
            assert steady_state_error(res.t, errs[name], b, 0.5e-3) <= 1e-6, name
    assert np.all(np.isfinite(res["u"]))


def test_noise_free_jump_stays_near_resonance(noise_free):
    # a jump that lowers omega_0 turns the kinetic energy at that instant into
    # amplitude (up to omega_0,old / omega_0,new: 1.35 x0 for (m +150 %,
    # c -50 %) at mid-run); the amplitude regulation brings it back
    jump, fraction, res = noise_free
    peaks, late = _peaks(res)
    assert 0.5 <= peaks.min() and peaks.max() <= 1.5  # measured 0.86-1.35
    assert 0.8 <= late.min() and late.max() <= 1.2  # measured 0.86-1.07


NOISY = [(j, s) for j in ("m+150%", "c+150%") for s in range(1, 6)]


@pytest.fixture(scope="module", params=NOISY, ids=[f"{j}-seed{s}" for j, s in NOISY])
def noisy(request):
    jump, seed = request.param
    return jump, rt.simulate_linear(jump_scenario(jump, 0.5, 0.036), noise=SIGMA,
                                    seed=seed, progress=False)


def test_jump_at_60_db_settles_within_1p5_ms(noisy):
    jump, res = noisy
    (settle,) = res.resonance_settling_times(0.01, 0.05, "_f")
    assert settle <= 1.5e-3  # measured 0.63-0.94 ms
    errs = res.resonance_errors("_f")
    d_max = 1e-2  # measured 1.3e-3-4.7e-3 (the window grows to L_max = 2 L)
    for a, b in res.segments():
        assert steady_state_error(res.t, errs["w0"], b, 2e-3) <= 1e-3
        assert steady_state_error(res.t, errs["d"], b, 2e-3) <= d_max
    peaks, _ = _peaks(res)
    assert 0.5 <= peaks.min() and peaks.max() <= 1.5
    assert np.all(np.isfinite(res["u"]))


def test_reacquisition_from_the_window_alone():
    # offline, exact ZOH data of one plant after a jump the estimator has not
    # seen: m -50 % and c +150 % (omega_0 x 2.24) from a long-held anchor
    from rtcontrol.estimators.output_error import estimate_output_error
    from rtcontrol.sampling import oscillator_zoh

    dt, n, k_jump = 3.6e-6, 1200, 600
    rng = np.random.default_rng(7)
    t = np.arange(n) * dt
    u = 0.01 * np.sin(17320.5 * t) + 1e-3 * rng.standard_normal(n)
    x, y = np.zeros(2), np.empty(n)
    for k in range(n):
        m, d, c = (BASE["m"], BASE["d"], BASE["c"]) if k < k_jump else (
            0.5 * BASE["m"], BASE["d"], 2.5 * BASE["c"])
        Phi, Gamma = oscillator_zoh(m, d, c, dt)
        y[k] = x[0]
        x = Phi @ x + Gamma * u[k]
    est = estimate_output_error(t, u, y, nominal=(80e-9, 1.91e-5, 25.0))
    w0 = np.sqrt(est["c_hat"] / est["m_hat"])
    true_w0 = math.sqrt(2.5 * BASE["c"] / (0.5 * BASE["m"]))
    after = slice(k_jump + 60, n)  # n_min = 30 samples after the failure
    assert np.all(est["valid"][after] == 1)
    # exact data of one model: rounding level (cond <= 1e4 x eps x a factor)
    assert np.max(np.abs(w0[after] / true_w0 - 1)) <= 1e-9
    assert np.max(np.abs(est["d_hat"][after] / BASE["d"] - 1)) <= 1e-8
