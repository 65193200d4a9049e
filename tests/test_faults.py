"""Faults of the sensor and the actuator, and how the loop survives them (issue 17).

Conventions checked here:

- the faults are scenario settings (`rtcontrol.scenarios.Hardware`), drawn
  from the noise seed after the Gaussian noise (a fault-free run is
  unchanged), the same in every driver: python-control, compiled, Tracker;
- `sensor_output` is the ADC of its docstring (clip, mid-tread rounding),
  NaN for a lost sample; `applied_force` / `saturated` the actuator;
- the innovation gate uses a sample within `gate` RMS of the prediction,
  rejects a spike, accepts again after `gate_run` rejections;
- a NaN or inf sample never stops a run and never reaches the force;
- the fault campaign (`rtcontrol.campaign`) at 60 dB meets the issue's
  figures with the default estimator (seeds 1-2 here; seeds 1-5 in
  benchmarks/bench_faults.py and docs/faults.md, "Faults").
"""

import math

import numpy as np
import pytest

import rtcontrol as rt
from rtcontrol.actuator import applied_force, saturated
from rtcontrol.campaign import FAULT_T_SIM, fault_campaign, fault_metrics, linear_faults
from rtcontrol.gate import GateSettings, gate_output, gate_update
from rtcontrol.models import duffing_offset_physical
from rtcontrol.sampling import oscillator_zoh
from rtcontrol.sensor import SensorSettings, sensor_output

LINEAR = rt.LinearScenario()  # 1000 samples of Table 1
SIGMA = 2e-5  # 60 dB below x0 = 0.02 m


# -- the sensor --------------------------------------------------------------

def test_fault_free_disturbance_is_the_gaussian_noise():
    w, lost = SensorSettings.from_scenario(LINEAR).disturbance(500, SIGMA, 4)
    # the draws a fault-free run had before the faults existed
    np.testing.assert_array_equal(w, np.random.default_rng(4).standard_normal(500) * SIGMA)
    assert not lost.any()


def test_faults_are_drawn_from_the_seed_and_independent_of_each_other():
    n = 200_000
    both = SensorSettings.from_scenario(LINEAR.replace(y_dropout=0.05,
                                                       y_outlier=(0.001, 100.0)))
    w, lost = both.disturbance(n, 0.0, 7)
    # binomial counts: 5 standard deviations
    assert abs(lost.sum() - 0.05 * n) <= 5 * math.sqrt(0.05 * 0.95 * n)
    spikes = np.flatnonzero(w)
    assert abs(spikes.size - 0.001 * n) <= 5 * math.sqrt(0.001 * n)
    np.testing.assert_array_equal(np.abs(w[spikes]), 100.0 * LINEAR.x0)
    assert 0.3 < np.mean(w[spikes] > 0) < 0.7  # random sign
    # turning one fault off leaves the other where it was
    w1, lost1 = SensorSettings.from_scenario(LINEAR.replace(y_dropout=0.05)).disturbance(
        n, 0.0, 7)
    np.testing.assert_array_equal(lost1, lost)
    assert not w1.any()
    w2, _ = both.disturbance(n, 0.0, 7)
    np.testing.assert_array_equal(w2, w)  # reproducible


def test_offset_and_drift_add_to_y():
    s = LINEAR.replace(y_offset=2e-4, y_drift=0.1)
    w, _ = SensorSettings.from_scenario(s).disturbance(11, 0.0, None)
    np.testing.assert_allclose(w, 2e-4 + 0.1 * s.dt * np.arange(11), rtol=1e-15)


def test_adc_clips_and_rounds_to_its_resolution():
    s = SensorSettings.from_scenario(LINEAR.replace(y_bits=10))
    step = 2 * 2 * LINEAR.x0 / 2**10  # +-2 x0 in 1024 codes
    assert s.args() == (step, 2 * LINEAR.x0)
    for x in (0.0, 0.3 * step, 0.6 * step, -0.013, 0.0171):
        y = sensor_output(x, 0.0, False, *s.args())
        assert abs(y - x) <= step / 2 and abs(y / step - round(y / step)) < 1e-9
    # two's complement: codes -512 ... 511
    assert sensor_output(1.0, 0.0, False, *s.args()) == pytest.approx(2 * LINEAR.x0 - step)
    assert sensor_output(-1.0, 0.0, False, *s.args()) == pytest.approx(-2 * LINEAR.x0)
    assert math.isnan(sensor_output(0.01, 0.0, True, *s.args()))
    assert sensor_output(0.01, 1e-5, False, 0.0, math.inf) == 0.01 + 1e-5  # ideal


def test_a_b_bit_adc_has_2_to_the_b_codes():
    s = SensorSettings.from_scenario(LINEAR.replace(y_bits=2))
    codes = {sensor_output(x, 0.0, False, *s.args())
             for x in np.linspace(-0.1, 0.1, 2001)}
    assert len(codes) == 4


def test_full_scale_clips_without_an_adc():
    s = SensorSettings.from_scenario(LINEAR.replace(y_range=1e-3))
    assert s.args() == (0.0, 1e-3)
    assert sensor_output(0.01, 0.0, False, *s.args()) == 1e-3
    assert SensorSettings.from_scenario(LINEAR).args() == (0.0, math.inf)


# -- the actuator ------------------------------------------------------------

def test_actuator_clips_the_hidden_limit_and_flags_both():
    assert applied_force(0.3, math.inf) == 0.3
    assert applied_force(0.3, 0.1) == 0.1 and applied_force(-0.3, 0.1) == -0.1
    assert saturated(0.05, 0.2, 0.1) == 0.0
    assert saturated(0.2, 0.2, math.inf) == 1.0  # at the controller's own bound
    assert saturated(0.15, 0.2, 0.1) == 1.0  # beyond the hidden limit


# -- the gate ----------------------------------------------------------------

def test_gate_uses_a_normal_sample_rejects_a_spike_and_releases():
    g = GateSettings.from_scenario(LINEAR)  # gate 8, gate_run 1, span 4 x0
    x = np.array([1e-10, 0.0, 0.0, 0.0])  # tracked innovation RMS 1e-5
    assert gate_output(x, 0.01 + 5e-5, False, 0.01, *g.output_args(), 0.0) == (0.01 + 5e-5,
                                                                           1.0)
    # a spike: the prediction instead, the run of rejections counted
    assert gate_output(x, 0.05, False, 0.01, *g.output_args(), 0.0) == (0.01, 0.0)
    gate_update(x, 0.05, False, 0.01, *g.args(), 0.0)
    assert x[1] == 1.0 and x[0] == 1e-10
    # after gate_run rejections the gate accepts; this innovation then sits
    # at the threshold
    assert gate_output(x, 0.05, False, 0.01, *g.output_args(), 0.0) == (0.05, 1.0)
    gate_update(x, 0.05, False, 0.01, *g.args(), 0.0)
    assert x[1] == 0.0 and x[0] == pytest.approx(0.04**2 / 64)
    # a lost sample: the prediction, nothing counted
    y_used, ok = gate_output(x, math.nan, False, 0.01, *g.output_args(), 0.0)
    assert (y_used, ok) == (0.01, 0.0)
    assert gate_output(x, 0.02, True, 0.01, *g.output_args(), 0.0) == (0.01, 0.0)


def test_gate_never_uses_a_sample_beyond_its_span():
    g = GateSettings.from_scenario(LINEAR)
    x = np.array([1e-10, 0.0, 0.0, 0.0])
    for _ in range(5):  # spikes in a row: never released
        assert gate_output(x, 1e300, False, 0.01, *g.output_args(), 0.0) == (0.01, 0.0)
        gate_update(x, 1e300, False, 0.01, *g.args(), 0.0)
    assert x[0] == 1e-10


def test_gate_tracks_the_innovation_power():
    g = GateSettings.from_scenario(LINEAR.replace(N_gate=10))
    x = g.initial_state()
    for k in range(400):  # innovation +-1e-4 (a constant y would be a frozen sensor)
        gate_update(x, 1e-4 if k % 2 else -1e-4, False, 0.0, *g.args(), 0.0)
    assert x[0] == pytest.approx(1e-8, rel=1e-12)  # forgetting 1/10 per sample


# -- every driver survives a lost sample ---------------------------------------

FAULTY = LINEAR.replace(y_dropout=0.05, y_outlier=(0.01, 100.0), y_bits=12,
                        y_offset=2e-4, u_hidden_max=8e-3)


@pytest.mark.parametrize("estimator", ["oe", "arx"])
def test_python_control_and_compiled_loops_agree_under_faults(estimator):
    a = rt.simulate_linear(FAULTY, estimator=estimator, noise=SIGMA, seed=3,
                           progress=False)
    b = rt.simulate_run(FAULTY, estimator=estimator, engine="fast", noise=SIGMA,
                        seed=3)
    for name in ("u", "y", "x", "m_f", "d_f", "c_f", "held", "sat", "ok"):
        np.testing.assert_array_equal(b[name], a[name], err_msg=name)
    lost = np.isnan(a["y"])
    assert 0 < lost.sum() and np.all(a["ok"][lost] == 0)
    assert np.all(np.isfinite(a["u"])) and a["sat"].any()
    # the applied force is the commanded one clipped (the plant's ZOH step)
    assert np.max(np.abs(a["u"])) > 8e-3


def test_ekf_loop_runs_through_lost_samples():
    r = rt.simulate_linear(LINEAR.replace(y_dropout=0.05), estimator="ekf",
                           noise=SIGMA, seed=1, progress=False)
    assert np.isnan(r["y"]).any() and np.all(np.isfinite(r["u"]))


def test_duffing_loops_agree_under_faults_and_with_the_offset_model():
    s = rt.DuffingScenario.table_2(t_sim=33.6, y_dropout=0.05, y_outlier=(0.01, 10.0),
                                   y_offset=0.01, offset=1)
    a = rt.simulate_duffing(s, noise=1e-3, seed=2, progress=False)
    b = rt.simulate_run(s, engine="fast", noise=1e-3, seed=2)
    for name in ("u", "y", "a2_hat", "a3_hat", "a2_f", "a3_f", "held", "ok"):
        np.testing.assert_array_equal(b[name], a[name], err_msg=name)
    assert np.all(np.isfinite(a["u"]))


def test_tracker_fed_a_faulty_sensor_equals_the_compiled_run():
    s = FAULTY.replace(u_hidden_max=None)  # the Tracker has no plant
    ref = rt.simulate_run(s, estimator="oe", engine="fast", noise=SIGMA, seed=5)
    tr = rt.Tracker(s, estimator="oe")
    us = [tr.step(y) for y in ref["y"]]  # the recorded faulty y, NaN included
    np.testing.assert_array_equal(us, ref["u"])
    assert tr.columns[-4:] == ["held", "sat", "lost", "fault"]


def test_offset_model_recovers_a2_a3_and_the_offset():
    a2, a3, o, eps = 3.0, 4.5, 0.01, 0.01
    b2, p0 = a2 - 3 * a3 * o, -o + eps * (a2 * o**2 - a3 * o**3)
    # a contraction of rate ~ 2 eps |a2| |o| = 6e-4 per iteration: 8 give
    # rounding
    np.testing.assert_allclose(duffing_offset_physical(b2, a3, p0, eps), (a2, a3, o),
                               rtol=1e-13)


def test_duffing_offset_noise_free_costs_nothing():
    """y_offset = 0.01 noise-free with the defaults (the slow offset): steady
    a2, a3 within 1e-4 (the offset-free loop's criterion; measured 1e-6 and
    8e-7); with offset=0 no estimate is ever trusted."""
    r = rt.simulate_run(rt.DuffingScenario(y_offset=0.01))
    for err in r.steady_state_errors(r.scenario.steady_window, "_f"):
        assert err["a2"] <= 1e-4 and err["a3"] <= 1e-4
    assert abs(r["offset_hat"][-1] - 0.01) <= 1e-6


@pytest.mark.parametrize("value, message", [
    ({"y_dropout": 1.0}, r"y_dropout must be in \[0, 1\); got y_dropout=1.0"),
    ({"y_outlier": (0.1, -1.0)}, "y_outlier scale must be positive"),
    ({"y_outlier": (0.1,)}, "y_outlier must be"),
    ({"y_bits": 0}, "y_bits must be an integer >= 1"),
    ({"y_range": 0.0}, "y_range must be positive"),
    ({"y_offset": math.nan}, "y_offset must be finite"),
    ({"u_hidden_max": -1.0}, "u_hidden_max must be positive"),
    ({"gate": 0.5}, r"gate must be in \[1, 1e\+06\]"),
    ({"N_gate": 0}, "N_gate must be an integer >= 1"),
    ({"offset": 2}, r"offset must be an integer in \[0, 1\]"),
])
def test_bad_fault_settings_name_the_setting(value, message):
    with pytest.raises(ValueError, match=message):
        rt.LinearScenario(**value)


def test_cli_injects_faults_and_writes_sat(tmp_path):
    from rtcontrol.cli import main

    out = tmp_path / "run.csv"
    assert main(["run", "linear", "--quiet", "--set", "y_dropout=0.05",
                 "--set", "y_outlier=0.01,100", "--set", "u_max=8e-3",
                 "--noise", "2e-5", "--seed", "1", "--out", str(out)]) == 0
    header = out.read_text().splitlines()[0].split(",")
    # the health flags after the contract's, then the offset the default estimates
    assert header[-4:] == ["held", "sat", "fault", "offset_hat"]
    data = np.genfromtxt(out, delimiter=",", skip_header=1)
    assert np.isnan(data[:, header.index("y")]).any()
    assert np.all(np.isfinite(data[:, header.index("u")]))
    assert np.max(np.abs(data[:, header.index("u")])) <= 8e-3
    assert data[:, header.index("sat")].max() == 1.0


# -- the campaign (the issue's figures) -----------------------------------------

@pytest.fixture(scope="module")
def campaign():
    faults = ["none", "y_dropout", "y_outlier", "y_offset", "y_offset 10 %",
              "y_drift", "y_bits", "u_max"]
    return {r["fault"]: r for r in fault_campaign(("oe",), seeds=(1, 2),
                                                  noise=SIGMA, faults=faults)}


@pytest.mark.parametrize("fault", ["none", "y_dropout", "y_outlier", "y_offset",
                                   "y_offset 10 %", "y_drift", "y_bits"])
def test_sensor_fault_at_60_db_keeps_the_estimates_and_the_resonance(campaign, fault):
    r = campaign[fault]
    assert r["finite"] and r["force"] <= 3.0
    assert r["w0"] <= 2e-3 and r["d"] <= 2e-2
    assert 0.8 <= r["amp_min"] and r["amp_max"] <= 1.2


@pytest.mark.parametrize("fault, w0, d", [("none", 3e-5, 5e-3), ("y_offset", 3e-5, 5e-3),
                                          ("y_drift", 3e-5, 5e-3),
                                          ("y_offset 10 %", 1e-4, 2e-2)])
def test_a_sensor_offset_costs_nothing_with_the_defaults(campaign, fault, w0, d):
    """The default output-error estimator estimates the sensor offset on its
    own slow scale and the gate subtracts it: an offset of 1 % x0, a drift of
    1 % x0 over the run, and an offset of 10 % x0 leave omega_0 and d at their
    fault-free figures (measured, seeds 1-5, worst segment: omega_0 2.1e-5,
    2.3e-5, 2.0e-5; d 0.21, 0.20, 0.22 %; 60 dB, where one window's omega_0
    has a standard error of ~1e-5) and the amplitude at x0."""
    r = campaign[fault]
    assert r["w0"] <= w0 and r["d"] <= d
    assert 0.9 <= r["amp_min"] and r["amp_max"] <= 1.1


def test_without_the_offset_estimation_an_offset_moves_d():
    """``offset=0`` keeps the loop as it was: a 1 % x0 offset moves d by tens
    of percent (measured 36 % seeds 1-5; the window fit has no term for it)."""
    r = fault_campaign(("oe",), seeds=(1,), noise=SIGMA, faults=["y_offset, offset=0"])[0]
    assert r["d"] > 0.1


def test_known_force_limit_keeps_omega_0_in_the_stepped_campaign(campaign):
    r = campaign["u_max"]
    assert r["finite"] and r["w0"] <= 2e-3 and r["force"] <= 0.5 * 1.1


@pytest.mark.parametrize("seed", [1, 2])
def test_known_force_limit_gives_the_amplitude_the_force_allows(seed):
    """u_max at 50 % of the resonant force, constant plant (36 ms, 5.4 decay
    times 2m/d: steady): the estimator uses the applied force, so the
    estimates hold (measured d 0.26-0.39 %, seeds 1-3), and the amplitude is
    what the bounded force allows: at most a square wave's, 4/pi u_max /
    (d omega_0) = 0.637 x0 (measured 0.621 x0, a clipped sine)."""
    base = rt.LinearScenario(t_sim=FAULT_T_SIM)
    u_max = linear_faults(base)["u_max"]["u_max"]
    s = base.replace(m_step=(1.0, base.m), d_step=(1.0, base.d),
                     c_step=(1.0, base.c), u_max=u_max)
    m = fault_metrics(rt.simulate_run(s, noise=SIGMA, seed=seed))
    allowed = 4 / math.pi * u_max / (base.d * math.sqrt(base.c / base.m) * base.x0)
    assert m["w0"] <= 2e-3 and m["d"] <= 2e-2
    assert 0.95 * allowed <= m["amp_min"] and m["amp_max"] <= allowed
    assert m["force"] <= 0.5 * (1 + 1e-12) and m["sat"] > 0.5


def test_a_force_limit_leaves_d_at_the_information_limit_of_the_window():
    """Why issue 17's d <= 2 % under a known 50 % force limit in the stepped
    campaign is not met (docs/faults.md, "Faults"): the Cramér-Rao bound of d from
    the output-error estimator's longest window (2 L = 300 samples) at
    60 dB, at the end of each segment, seed 1. Fault-free the bound is
    0.18-0.42 % (the amplitude regulation's transients identify d); at half
    the force it is 0.33-3.2 % (measured), so a 2 % criterion sits at one
    standard deviation of the best unbiased estimate from that window. A
    window of 2000 samples would bring it to 0.07-0.14 %, which the jump
    re-acquisition (issue 12) does not allow the default."""
    from rtcontrol.bounds import crlb

    # a known sensor offset (offset=0): the figures above are the bounds without one
    base = rt.LinearScenario(t_sim=FAULT_T_SIM, offset=0)
    times = [0.0085, 0.0175, 0.0265, 0.0355]
    bounds = {}
    for name in ("none", "u_max"):
        r = rt.simulate_run(base.replace(**linear_faults(base)[name]), noise=SIGMA,
                            seed=1, progress=False)
        bounds[name] = crlb(r, SIGMA, times=times)["d"]
        if name == "u_max":
            long = crlb(r, SIGMA, window=2000, times=times)["d"]
    assert np.max(bounds["none"]) < 0.005
    assert np.max(bounds["u_max"]) > 0.02  # measured 3.2e-2 in segment 1
    assert np.max(long) < 0.002


def test_fault_metrics_of_a_clean_run():
    r = rt.simulate_run(LINEAR)
    m = fault_metrics(r, steady=2e-4)
    assert m["finite"] and m["sat"] == 0.0 and m["w0"] <= 1e-6


def test_a_wild_sample_is_gated_and_the_force_stays_bounded():
    """The issue's y = 1e6: one sample gave u = 1.35e5 N. Now the gate drops it
    (lost) and the force stays within u_max (10 x the nominal resonant force)."""
    sc = rt.LinearScenario()
    ref = rt.simulate_run(sc, estimator="oe", engine="fast")
    tr = rt.Tracker(sc, estimator="oe")
    u_max = tr.parts.settings["actuator"].u_max
    for k, y in enumerate(ref["y"][:400]):
        u = tr.step(1e6 if k == 300 else y)
        assert abs(u) <= u_max
        if k == 300:
            assert tr.row["lost"] == 1.0
    assert tr.row["lost"] == 0.0


@pytest.mark.parametrize("seed", [2, 3])
def test_spikes_in_a_row_never_open_the_gate(seed):
    """1 % spikes of 100 x0 (10x the campaign's rate): two in a row happen
    (seed 2: samples 6494, 6495). A gate that released the second and restarted
    its RMS at it let later spikes through (force 5.3x, amplitude 0.897); the
    span GATE_SPAN keeps every spike out (measured force 1.64-1.78x, seeds 1-5)."""
    s = rt.LinearScenario(t_sim=FAULT_T_SIM, y_outlier=(0.01, 100.0))
    r = rt.simulate_run(s, noise=SIGMA, seed=seed)
    m = fault_metrics(r)
    assert m["force"] <= 3.0 and 0.8 <= m["amp_min"] and m["amp_max"] <= 1.2
    spikes = np.abs(r["y"] - r["x"]) > 10 * LINEAR.x0
    assert spikes.sum() > 50 and np.all(r["ok"][spikes] == 0)


def test_huge_finite_samples_never_reach_the_force():
    sc = rt.LinearScenario()
    ref = rt.simulate_run(sc, estimator="oe", engine="fast")
    tr = rt.Tracker(sc, estimator="oe")
    us = [tr.step(1e300 if k in (300, 301) else y) for k, y in enumerate(ref["y"][:600])]
    assert np.all(np.isfinite(us))


def test_a_sensor_of_pure_noise_is_ridden_out_on_predictions():
    """Noise of 1e300 m: the gate loses every sample; the loop runs on the
    observer's predictions, the estimates held at nominal, the force finite."""
    r = rt.simulate_run(LINEAR, estimator="arx", engine="fast", noise=1e300, seed=0)
    assert np.all(r["ok"] == 0) and np.all(np.isfinite(r["u"]))
    assert np.all(r["held"] == 1.0)


@pytest.mark.parametrize("fault", [{"y_dropout": 0.2}, {"y_dropout": 0.5},
                                   {"y_outlier": (0.05, 100.0)}, {"y_bits": 8}],
                         ids=["dropout-20%", "dropout-50%", "spikes-5%", "8-bit"])
def test_beyond_the_issues_levels_the_loop_still_holds(fault):
    """A grid past the issue's levels (seed 1; measured seeds 1-2: w0 <= 5.5e-5,
    d <= 9.7e-3, amplitude 1.00, force <= 1.87x)."""
    s = rt.LinearScenario(t_sim=FAULT_T_SIM, **fault)
    m = fault_metrics(rt.simulate_run(s, noise=SIGMA, seed=1))
    assert m["finite"] and m["force"] <= 3.0
    assert m["w0"] <= 2e-3 and m["d"] <= 2e-2
    assert 0.8 <= m["amp_min"] and m["amp_max"] <= 1.2


def test_a_dropout_longer_than_the_window_is_ridden_out():
    # 400 samples lost (the oe window holds 300): the estimator must come back
    # once samples arrive again (a window without residual once set its noise
    # floor to 0, and no fit was valid for the rest of the record)
    sc = rt.LinearScenario(t_sim=0.009, m_step=(2.0, 1e-7), d_step=(2.0, 3e-5),
                           c_step=(2.0, 30.0))
    Phi, Gamma = oscillator_zoh(sc.m, sc.d, sc.c, sc.dt)
    tr = rt.Tracker(sc, estimator="oe")
    x, rng, hats = np.array([sc.x0, sc.v0]), np.random.default_rng(0), []
    for k in range(2500):
        y = x[0] + rng.normal(0, 2e-5) if not 1000 <= k < 1400 else math.nan
        u = tr.step(y)
        hats.append(tr.row["d_hat"])
        x = Phi @ x + np.ravel(Gamma) * u
    hats = np.array(hats)
    assert np.isfinite(hats[500:1000]).all()
    assert np.isfinite(hats[1800:]).all()  # valid again
    np.testing.assert_allclose(hats[-1], sc.d, rtol=0.02)  # ~10 standard errors
