"""The PLL + AGC baseline's kernels against closed forms (issue 19)."""

import math

import control as ct
import numpy as np
import pytest

import rtcontrol
from rtcontrol import pll
from rtcontrol.sampling import oscillator_zoh

SC = rtcontrol.LinearScenario()
W0 = math.sqrt(SC.c / SC.m)
DELTA = SC.d / (2 * SC.m)


def _section(a, w, dt):
    """Frequency response of one lock-in section a / (1 - (1 - a) z^-1)."""
    return a / (1 - (1 - a) * np.exp(-1j * w * dt))


@pytest.mark.parametrize("order", [1, 2, 4])
@pytest.mark.parametrize("phi", [-2.5, -math.pi / 2, 0.3])
def test_lockin_reads_amplitude_and_phase_of_a_sinusoid(order, phi):
    dt, X, w_lp = SC.dt, 0.3, 3000.0
    sos = pll.lockin_lowpass(order, w_lp, dt)
    z, ring, pos = np.zeros(4 * order), np.zeros((8, 2)), 0
    n = int(40 / (w_lp * dt)) + 7  # 40 time constants: transient < e^-40 * order
    for k in range(n):
        theta = (W0 * k * dt) % (2 * math.pi)
        i, q, z, pos = pll.lockin_update(z, ring, pos, X * math.cos(theta + phi),
                                         theta, 1, sos)  # no sync filter
    a = 1 - math.exp(-w_lp * dt)
    ripple = X * abs(_section(a, 2 * W0, dt)) ** order  # the 2 w term's bound
    assert abs(i - X * math.cos(phi)) <= ripple * 1.0001 + 1e-12
    assert abs(q - X * math.sin(phi)) <= ripple * 1.0001 + 1e-12
    amp, ph = pll.lockin_phasor(i, q)
    assert amp == pytest.approx(X, abs=1.0001 * ripple)
    assert ph == pytest.approx(phi, abs=1.0001 * ripple / X)


def test_the_sync_filter_nulls_twice_the_reference_over_its_period():
    # 2 w period of exactly 40 samples: the mean of the mixer over it is
    # X cos phi, X sin phi to rounding, whatever the phase of the window
    dt, X, phi, n = 1e-3, 0.7, -1.1, 40
    w = math.pi / (n * dt)
    assert pll.sync_length(w, dt) == n
    ring, pos = np.zeros((pll.sync_capacity(w, dt), 2)), 0
    for k in range(3 * n + 5):
        theta = w * k * dt
        y = X * math.cos(theta + phi)
        mix = np.array([2 * y * math.cos(theta), -2 * y * math.sin(theta)])
        avg, pos = pll.sync_average(ring, pos, mix, n)
        if k >= n - 1:
            assert avg == pytest.approx([X * math.cos(phi), X * math.sin(phi)],
                                        abs=1e-12)
    assert ring.shape == (2 * n + 2, 2)


def test_lockin_lowpass_has_unit_dc_gain_and_checks_its_settings():
    sos = pll.lockin_lowpass(3, 1e4, SC.dt)
    assert np.prod(sos[:, :3].sum(1) / sos[:, 3:].sum(1)) == pytest.approx(1.0)
    with pytest.raises(ValueError, match="lp_order"):
        pll.lockin_lowpass(0, 1e4, SC.dt)
    with pytest.raises(ValueError, match="w_lp"):
        pll.lockin_lowpass(2, 1e7, SC.dt)  # above the Nyquist frequency


def test_the_hold_lags_the_fundamental_by_half_a_sample():
    # DFT of a held cosine over whole periods: phase -w dt / 2, gain sinc
    dt, per = 1e-3, 64
    w = 2 * math.pi / (per * dt)
    fine = 200
    t = (np.arange(per * fine) + 0.5) * dt / fine  # midpoints
    held = np.cos(w * dt * np.floor(t / dt))
    c1 = 2 * np.mean(held * np.exp(-1j * w * t))
    assert np.angle(c1) == pytest.approx(-w * dt / 2, abs=1e-3 * w * dt)
    assert abs(c1) == pytest.approx(math.sin(w * dt / 2) / (w * dt / 2), rel=1e-3)
    assert pll.resonance_phase(w, dt) == pytest.approx(-math.pi / 2 - w * dt / 2)


@pytest.mark.parametrize("pll_k", [0.3, 1.0, 5.0, 20.0])
def test_gains_place_the_linearised_loops_at_the_rule(pll_k):
    kp, ki, kp_a, ki_a = pll.pll_gains(DELTA, pll_k, pll.PLL_ZETA)
    wn = pll_k * DELTA
    for b, c in ((DELTA + kp, ki), (DELTA * (1 + kp_a), DELTA * ki_a)):
        roots = np.roots([1, b, c])
        assert np.prod(roots).real == pytest.approx(wn ** 2, rel=1e-9)
        zeta = -np.sum(roots).real / (2 * wn)
        if 2 * pll.PLL_ZETA * wn >= DELTA:  # the rule reachable with Kp >= 0
            assert zeta == pytest.approx(pll.PLL_ZETA, rel=1e-9)
            assert np.abs(roots) == pytest.approx([wn, wn], rel=1e-9)
        else:  # Kp = 0: the resonator's own damping (over-damped here)
            assert zeta == pytest.approx(DELTA / (2 * wn), rel=1e-9)


def _phase_loop(pll_k, order=None, lp_ratio=10.0):
    """Linearised phase loop: E = -dW / (s + delta), measured through the
    lock-in's low-pass, dW = (Kp + Ki / s) E_m (module docstring)."""
    kp, ki, _, _ = pll.pll_gains(DELTA, pll_k, pll.PLL_ZETA)
    plant = ct.tf([1], [1, DELTA])
    pi = ct.tf([kp, ki], [1, 0])
    lp = ct.tf([1], [1]) if order is None else ct.tf([1], [1 / (lp_ratio * pll_k
                                                                * DELTA), 1]) ** order
    return ct.feedback(plant * pi * lp, 1)


def test_the_linearised_loop_with_an_ideal_lockin_is_the_rule():
    poles = _phase_loop(5.0).poles()
    wn = 5.0 * DELTA
    assert np.abs(poles) == pytest.approx([wn, wn], rel=1e-9)
    assert -poles.real / np.abs(poles) == pytest.approx([pll.PLL_ZETA] * 2, rel=1e-9)


def test_the_default_lockin_detunes_the_rule_by_what_its_lag_costs():
    # 4 sections at 10 w_n (the roots of the linearised loop, python-control):
    # the dominant pair moves to 1.47 w_n with damping 0.53, plus a real pole
    # at 2.1 w_n; the sections' own poles stay beyond 10 w_n
    poles = sorted(_phase_loop(5.0, order=4).poles(), key=abs)
    wn = 5.0 * DELTA
    assert [abs(p) / wn for p in poles[:3]] == pytest.approx([1.47, 1.47, 2.11],
                                                             abs=0.01)
    assert -poles[0].real / abs(poles[0]) == pytest.approx(0.53, abs=0.01)
    assert all(abs(p) > 10 * wn for p in poles[3:])


def test_the_kernel_follows_the_linearised_loop_after_a_small_step():
    # lock on the true resonator, then step omega_0 by +0.05 % (c +0.1 %):
    # the NCO frequency (mean over each drive period, removing the 2 w
    # ripple) follows omega_0 + dw0 * step(T) of the linearised loop
    dt, x0, pll_k, order = SC.dt, SC.x0, 5.0, 4
    gain = SC.d * W0
    sos = pll.lockin_lowpass(order, 10 * pll_k * DELTA, dt)
    x = pll.pll_initial_state(order, W0, gain * x0, dt)
    plant = np.array([x0, 0.0])
    c2 = SC.c * 1.001
    n0, n1 = 30000, 6000
    w = np.empty(n0 + n1)
    for k in range(n0 + n1):
        Phi, Gam = oscillator_zoh(SC.m, SC.d, SC.c if k < n0 else c2, dt)
        x, u, w[k], _, _ = pll.pll_update(
            x, plant[0], 1.0, sos, dt, x0, W0, gain, SC.m, 10 * gain * x0, pll_k,
            pll.PLL_ZETA, 0.1, 100, 0.0)
        plant = Phi @ plant + Gam.ravel() * u
    per = int(round(2 * math.pi / (W0 * dt)))
    before = np.mean(w[n0 - per:n0])
    dw0 = math.sqrt(c2 / SC.m) - W0
    t = np.arange(n1) * dt
    _, lin = ct.step_response(_phase_loop(pll_k, order=order), t)
    sim = np.convolve(w[n0:] - before, np.ones(per) / per, mode="same") / dw0
    core = slice(per, n1 - per)
    # measured 2.0 % of the step; 6 %: the averaging window smears the rise,
    # and the AGC's small dip off resonance is not in the linear model
    assert np.max(np.abs(sim[core] - lin[core])) < 0.06
    assert sim[-2 * per] == pytest.approx(1.0, abs=0.02)


def _closed_loop(n, w_start, pll_k=5.0, order=4, lost=(), sync=0.0):
    dt, x0 = SC.dt, SC.x0
    gain = SC.d * W0
    sos = pll.lockin_lowpass(order, 10 * pll_k * DELTA, dt)
    x = pll.pll_initial_state(order, w_start, gain * x0, dt)
    plant = np.array([x0, 0.0])
    Phi, Gam = oscillator_zoh(SC.m, SC.d, SC.c, dt)
    out = np.empty((n, 4))
    for k in range(n):
        ok = 0.0 if k in lost else 1.0
        x, u, w, d_hat, locked = pll.pll_update(
            x, plant[0], ok, sos, dt, x0, w_start, gain, SC.m, 10 * gain * x0, pll_k,
            pll.PLL_ZETA, 0.1, 100, sync)
        out[k] = w, d_hat, plant[0], locked
        plant = Phi @ plant + Gam.ravel() * u
    return out


def test_the_pll_locks_on_the_sampled_resonator():
    out = _closed_loop(30000, W0 * 1.005)  # 108 ms: 16 time constants
    per = int(round(2 * math.pi / (W0 * SC.dt)))
    w, d_hat, y, locked = out[-per:].T
    # noise-free: the mean over a period within 1e-4 of omega_0 (measured
    # 4.1e-5: the 2 w ripple through 4 sections, 2e-4 peak to peak, is not
    # symmetric) and d within 1 % (measured -0.38 %); amplitude x0
    assert np.mean(w) / W0 - 1 == pytest.approx(0, abs=1e-4)
    assert np.mean(d_hat) / SC.d - 1 == pytest.approx(0, abs=1e-2)
    assert np.max(np.abs(y)) / SC.x0 == pytest.approx(1, abs=1e-2)
    assert np.all(locked == 1.0)


def test_the_sync_filter_removes_the_ripple_bias():
    # pll_k 8, 4 sections: the 2 w ripple times Kp biases the frequency;
    # averaging over a 2 w period first removes most of it (noise-free)
    per = int(round(2 * math.pi / (W0 * SC.dt)))
    plain = _closed_loop(20000, W0 * 1.005, pll_k=8.0)[-per:, 0]
    synced = _closed_loop(20000, W0 * 1.005, pll_k=8.0, sync=1.0)[-per:, 0]
    bias_plain = abs(np.mean(plain) / W0 - 1)
    bias_sync = abs(np.mean(synced) / W0 - 1)
    # measured: bias 5.0e-4 -> 3.9e-6, ripple 2.1e-3 -> 1.6e-5 peak to peak
    assert bias_sync < 0.05 * bias_plain and bias_sync < 1e-5
    assert np.ptp(synced) < 0.05 * np.ptp(plain)


def test_lost_samples_let_the_pll_coast():
    n = 3000
    ref = _closed_loop(n, W0 * 1.005)
    gap = set(range(2000, 2010))
    out = _closed_loop(n, W0 * 1.005, lost=gap)
    # during the gap the NCO keeps the last frequency, and the run goes on
    assert np.all(out[2000:2011, 0] == out[2000, 0])
    assert np.all(np.isfinite(out))
    assert np.array_equal(out[:2000], ref[:2000])
