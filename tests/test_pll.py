"""The PLL + AGC baseline's kernels against closed forms (issue 19)."""

import math

import control as ct
import numpy as np
import pytest

import rtcontrol
from rtcontrol import pll
from rtcontrol.controllers import force_bound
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


def test_the_sync_filter_nulls_the_offset_and_twice_the_reference_over_a_period():
    # a drive period of exactly 40 samples: the mean of the mixer over it is
    # X cos phi, X sin phi to rounding, whatever the phase of the window,
    # with a sensor offset o (mixed to w) and the 2 w term both nulled
    dt, X, phi, o, n = 1e-3, 0.7, -1.1, 0.05, 40
    w = 2 * math.pi / (n * dt)
    assert pll.sync_length(w, dt) == n
    ring, pos = np.zeros((pll.sync_capacity(w, dt), 2)), 0
    for k in range(3 * n + 5):
        theta = w * k * dt
        y = o + X * math.cos(theta + phi)
        mix = np.array([2 * y * math.cos(theta), -2 * y * math.sin(theta)])
        avg, pos = pll.sync_average(ring, pos, mix, n)
        if k >= n - 1:
            assert avg == pytest.approx([X * math.cos(phi), X * math.sin(phi)],
                                        abs=1e-12)
    assert ring.shape == (2 * n + 3, 2)


def test_a_fractional_sync_window_weights_the_oldest_sample():
    # 2.5 samples: the two newest in full, the third at half weight
    ring, pos = np.zeros((6, 2)), 0
    for v in (1.0, 2.0, 3.0, 4.0):
        avg, pos = pll.sync_average(ring, pos, np.array([v, -v]), 2.5)
    assert avg == pytest.approx([(4 + 3 + 0.5 * 2) / 2.5, -(4 + 3 + 0.5 * 2) / 2.5],
                                rel=1e-15)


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


def _default_phase_loop(pll_k):
    """Open phase loop of the default lock-in (tests' DELTA, `LinearScenario`'s
    pll_order 2 at pll_ratio 20 w_n, the sync filter's moving average over
    one period T as its delay T / 2, 6th-order Pade; its gain at w_n is
    sinc(w_n T / 2) = 1 - 2e-3 at pll_k 10)."""
    kp, ki, _, _ = pll.pll_gains(DELTA, pll_k, pll.PLL_ZETA)
    sc = rtcontrol.LinearScenario()
    lp = ct.tf([1], [1 / (sc.pll_ratio * pll_k * DELTA), 1]) ** sc.pll_order
    sync = ct.tf(*ct.pade(math.pi / W0, 6))
    return ct.tf([1], [1, DELTA]) * ct.tf([kp, ki], [1, 0]) * lp * sync


def test_the_default_lockin_leaves_the_loop_its_margin():
    # pll_k 10 (default): dominant pair at 1.56 w_n, damping 0.61, phase
    # margin 35 degrees; at pll_k 20 the same lags (fixed in time: the sync
    # filter's T / 2) leave 10 degrees and a pair damped 0.12, at pll_k 40
    # the loop is unstable -- why the speed-accuracy benchmark finds pll_k
    # 20 four times noisier and pll_k 40 losing lock (README)
    wn = 10.0 * DELTA
    loop = _default_phase_loop(10.0)
    poles = sorted(ct.feedback(loop, 1).poles(), key=abs)
    assert abs(poles[0]) / wn == pytest.approx(1.56, abs=0.02)
    assert -poles[0].real / abs(poles[0]) == pytest.approx(0.61, abs=0.02)
    assert ct.stability_margins(loop)[1] == pytest.approx(35.2, abs=1.0)
    assert ct.stability_margins(_default_phase_loop(20.0))[1] < 15.0
    assert np.max(ct.feedback(_default_phase_loop(40.0), 1).poles().real) > 0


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
        u, _, _, w[k], _, _, _, _ = pll.pll_output(x, dt, 100)
        x = pll.pll_update(x, plant[0], 1.0, pll.PLLPlan(
            sos, dt, x0, W0, gain, SC.m, 10 * gain * x0, pll_k, pll.PLL_ZETA, 0.1,
            100.0, 0.0))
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
        u, _, _, w, d_hat, locked, _, _ = pll.pll_output(x, dt, 100)
        x = pll.pll_update(x, plant[0], ok, pll.PLLPlan(
            sos, dt, x0, w_start, gain, SC.m, 10 * gain * x0, pll_k, pll.PLL_ZETA, 0.1,
            100.0, sync))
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
    # averaging over a drive period first removes most of it (noise-free)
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
    assert np.all(np.isfinite(out[1:]))  # d_hat: NaN before the lock-in's first sample
    assert np.array_equal(out[:2000], ref[:2000], equal_nan=True)


# -- the PLL as a block of the linear loop (estimator 'pll') -----------------

NOISE_SC = rtcontrol.LinearScenario(t_sim=0.036)  # Table 1's steps, 9 ms segments
SEGMENTS = (0.0, 0.009, 0.018, 0.027, 0.036)


def _segment_errors(r):
    """Per segment: (median |w_f / omega_0 - 1| and |d_f / d - 1| over its
    last 2 ms, time after the segment's start from which w_f stays within
    1 % of omega_0, held share in the last 2 ms)."""
    t = r.t
    w_err = np.abs(r.quantity("w0", "_f") / r.quantity("w0") - 1)
    d_err = np.abs(r["d_f"] / r["d"] - 1)
    out = []
    for a, b in zip(SEGMENTS[:-1], SEGMENTS[1:]):
        seg = (t >= a) & (t < b)
        last = (t >= b - 2e-3) & (t < b)
        outside = np.flatnonzero(w_err[seg] >= 0.01)
        settle = 0.0 if outside.size == 0 else t[seg][outside[-1]] + NOISE_SC.dt - a
        out.append((np.median(w_err[last]), np.median(d_err[last]), settle,
                    np.mean(r["held"][last])))
    return out


@pytest.mark.parametrize("seed", [1, 2, 3, 4, 5])
def test_the_pll_tracks_the_noise_scenario(seed):
    # issue 19: 60 dB (2e-5 m), from the nominal start (omega_0 2 % and
    # delta 21 % off the true values)
    r = rtcontrol.simulate_run(NOISE_SC, estimator="pll", noise=2e-5, seed=seed,
                               progress=False)
    for w_err, d_err, settle, held in _segment_errors(r):
        # measured on seeds 1-5: omega_0 7e-6 - 3.1e-5, d 0.08 - 0.35 %
        # (the issue asks 1e-4 and 2 %)
        assert w_err < 1e-4 and d_err < 0.02
        # within 1 % and staying before the last 2 ms of the 9 ms segment
        # (the steady window); measured 2.3 ms from the start, 2.8-2.9 ms
        # after the m and c steps, 0 after the d step
        assert settle < 7e-3
        assert held == 0.0  # locked
    u = r["u"]
    assert np.all(np.isfinite(u))
    assert np.max(np.abs(u)) <= force_bound(NOISE_SC)
    per = int(round(2 * math.pi / (W0 * NOISE_SC.dt)))
    n = r.t.size // per * per
    peaks = np.max(np.abs(r["x"][:n]).reshape(-1, per), axis=1) / NOISE_SC.x0
    assert 0.8 <= peaks.min() and peaks.max() <= 1.2
    # what a PLL measures: omega_0 and d; m stays nominal, c = m w**2
    m_nom = NOISE_SC.nominal["m"]
    assert np.all(r["m_f"] == m_nom)
    np.testing.assert_allclose(r["c_f"], m_nom * (r.quantity("w0", "_f")) ** 2,
                               rtol=1e-12)


@pytest.mark.parametrize("setting, message", [
    ({"pll_k": 0.0}, r"^pll_k must be positive and finite; got pll_k=0.0"),
    ({"pll_order": 9}, r"^pll_order must be an integer in \[1, 8\]; got pll_order=9"),
    ({"pll_ratio": -1.0}, r"^pll_ratio must be positive and finite; got pll_ratio=-1.0"),
    ({"pll_sync": 2}, r"^pll_sync must be an integer in \[0, 1\]; got pll_sync=2"),
    # 20 x 1e4 x d_nom / 2 m_nom = 20 x 1e4 x 119.4 1/s
    ({"pll_k": 1e4}, r"the lock-in's cut-off\) must be below the Nyquist frequency "
                     r"pi / dt = 8.727e\+05 rad/s; got 2.388e\+07 rad/s \(pll_k=10000.0"),
], ids=["pll_k", "pll_order", "pll_ratio", "pll_sync", "nyquist"])
def test_pll_settings_out_of_range_are_refused(setting, message):
    with pytest.raises(ValueError, match=message):
        rtcontrol.LinearScenario(**setting)


def test_cli_refuses_a_bad_pll_setting_with_exit_2(tmp_path, capsys):
    from rtcontrol.cli import main

    code = main(["run", "linear", "--estimator", "pll", "--set", "pll_order=9",
                 "--quiet", "--out", str(tmp_path / "o.csv")])
    assert code == 2
    assert "pll_order must be an integer in [1, 8]" in capsys.readouterr().err
    assert not (tmp_path / "o.csv").exists()


def test_unlocked_the_pll_holds_what_it_measured_in_lock():
    # a 30 % drop of omega_0 (c halved) is far outside the lock-in's phase
    # range: the detector unlocks, held goes to 1 and the used estimates
    # keep the last locked values until the loop has pulled in again
    sc = rtcontrol.LinearScenario(t_sim=0.018).with_jump({"c": 0.5})
    r = rtcontrol.simulate_run(sc, estimator="pll", progress=False)
    held, w_f, c_f = r["held"], r.quantity("w0", "_f"), r["c_f"]
    t_jump = 0.5 * sc.t_sim
    before = (r.t < t_jump) & (r.t > t_jump - 1e-3)
    assert np.all(held[before] == 0)
    unlocked = np.flatnonzero((held == 1) & (r.t >= t_jump))
    assert unlocked.size > 0
    a, b = unlocked[0], unlocked[-1]
    # held: constant over each unlocked run; locked again at the end
    runs = np.split(unlocked, np.flatnonzero(np.diff(unlocked) > 1) + 1)
    for run in runs:
        assert np.all(w_f[run] == w_f[run[0]])
        assert np.all(c_f[run] == c_f[run[0]])
    assert held[-1] == 0 and b < r.t.size - 1
    assert abs(w_f[-1] / r.quantity("w0")[-1] - 1) < 1e-3
    assert r.t[a] - t_jump < 1e-3  # the detector sees the jump within 1 ms


def test_cli_runs_the_pll_and_says_what_it_measures(tmp_path, capsys):
    from rtcontrol.analysis import CSV_COLUMNS
    from rtcontrol.cli import main

    out = tmp_path / "pll.csv"
    assert main(["run", "linear", "--estimator", "pll", "--noise", "2e-5", "--seed", "1",
                 "--out", str(out)]) == 0
    err = capsys.readouterr()
    assert "m_f stays at m_nom, c_f = m_nom omega_0**2" in err.out + err.err
    data = np.genfromtxt(out, delimiter=",", names=True)
    assert list(data.dtype.names) == CSV_COLUMNS
    assert np.all(np.isfinite(data["u"]))
    assert np.all(data["m_f"] == rtcontrol.LinearScenario().nominal["m"])


@pytest.mark.parametrize("jump, relocks", [
    ("m-20%", True), ("c+20%", True), ("d+150%", True), ("c-50%", True),
    ("c+150%", False), ("m+150%,c-50%", False)])
def test_the_pll_relocks_within_its_pull_in_range_only(jump, relocks):
    # the jump grid of issue 12 at mid-run of 18 ms, noise-free: within
    # ~30 % of omega_0 the PLL pulls in again (measured 3.2-5.6 ms for
    # these; oe: 0.6-0.9 ms); beyond (x1.58, x0.45) it locks on nothing
    # within the 9 ms and holds: the > 100 % jumps the adaptive loop
    # re-acquires are outside a PLL's reach (README)
    sc = rtcontrol.LinearScenario(t_sim=0.018).with_jump(rtcontrol.JUMP_GRID[jump], at=0.5)
    r = rtcontrol.simulate_run(sc, estimator="pll", progress=False)
    (settle,) = r.resonance_settling_times(0.01, 0.05, "_f")
    err = abs(r.quantity("w0", "_f")[-1] / r.quantity("w0")[-1] - 1)
    assert np.all(np.isfinite(r["u"]))
    if relocks:
        assert settle < 6e-3 and err < 2e-4 and r["held"][-1] == 0
    else:
        assert math.isinf(settle) and err > 0.1 and r["held"][-1] == 1
