"""The Tracker (issue 15): the loop without its plant, sample by sample.

References: the simulated loop (`simulate_run`, either engine) driven by the
same plant; an independent plant (scipy's ZOH of eq. (1)); the uninterrupted
Tracker for checkpoints.

Tolerances. Fed the package's own plant kernels the Tracker runs the
simulator's per-sample kernel in the same order: bit-identical. Fed an
independent plant (scipy's expm-based ZOH, which differs from eq. (5) by
~2e-15 of the position per sample) the loop amplifies that difference
through the estimators' conditioning (scaled Jacobian ~1e4, ARX ~1e6-1e7):
measured 5e-10 (oe) and 1.3e-8 (arx) of the force amplitude noise-free
(docs/instrument.md, "Tracker"), so that comparison asserts 1e-6 and the resonance.
"""

import json
import math
import os
import subprocess
import tempfile
import sys
import textwrap

import numpy as np
import pytest
import scipy.signal

import rtcontrol as rt
from rtcontrol.controllers import MatchingSettings
from rtcontrol.estimators.output_error import OESettings, oe_update
from rtcontrol.plants import PlantSettings, duffing_rk4
from rtcontrol.sampling import oscillator_zoh, zoh_step

SNR_60 = 1e-3


def _peaks(y, scenario):
    """Peak |y| / x0 per window after the first (whole windows only)."""
    w = scenario.peak_window
    n = (y.size // w) * w
    return np.abs(y[w:n]).reshape(-1, w).max(axis=1) / scenario.amplitude


def _drive(tracker, scenario, noise, seed, plant="package", n=None):
    """Feed `tracker` the scenario's plant, step by step; return (u, y, rows)."""
    T = scenario.timepts if n is None else scenario.timepts[:n]
    w = np.random.default_rng(seed).standard_normal(T.size) * noise
    series = PlantSettings.from_scenario(scenario).true_series(T)
    x = np.array([scenario.x0, scenario.v0])
    us, ys, rows, cache = [], [], [], {}
    for k in range(T.size):
        y = x[0] + w[k]
        u = tracker.step(y)
        us.append(u)
        ys.append(y)
        rows.append(tracker.row)
        p = [v[k] for v in series]
        if scenario.kind == "duffing":
            x = duffing_rk4(x, u, scenario.D, scenario.eps, p[0], p[1], scenario.dt,
                            scenario.substeps)
        elif plant == "package":
            Phi, Gamma = oscillator_zoh(*p, scenario.dt)
            x = zoh_step(Phi, Gamma, x, u)
        else:  # independent: scipy's ZOH of eq. (1)
            if tuple(p) not in cache:
                m, d, c = p
                A = np.array([[0.0, 1.0], [-c / m, -d / m]])
                B = np.array([[0.0], [1.0 / m]])
                Ad, Bd, *_ = scipy.signal.cont2discrete(
                    (A, B, np.eye(2), np.zeros((2, 1))), scenario.dt, "zoh")
                cache[tuple(p)] = Ad, Bd[:, 0]
            Ad, Bd = cache[tuple(p)]
            x = Ad @ x + Bd * u
    return np.array(us), np.array(ys), rows


@pytest.mark.parametrize("loop, estimator", [("linear", "oe"), ("linear", "arx"),
                                             ("linear", "pll"),
                                             ("duffing", "modulating")])
@pytest.mark.parametrize("snr", [0.0, SNR_60], ids=["noise-free", "60dB"])
def test_tracker_fed_the_plant_reproduces_the_simulated_loop(loop, estimator, snr):
    sc = rt.LinearScenario() if loop == "linear" else rt.DuffingScenario()
    noise = snr * sc.amplitude
    ref = rt.simulate_run(sc, estimator=estimator, noise=noise, seed=7,
                          progress=False)
    tr = rt.Tracker(sc, estimator=estimator)
    u, y, rows = _drive(tr, sc, noise, 7)
    np.testing.assert_array_equal(u, ref["u"])
    np.testing.assert_array_equal(y, ref["y"])
    for name in (c for c in tr.columns[3:] if c != "lost"):  # xhat ... sat (, fault)
        np.testing.assert_array_equal([r[name] for r in rows], ref[name], err_msg=name)
    assert [r["t"] for r in rows] == list(sc.timepts)


def test_tracker_keeps_an_independent_plant_at_resonance():
    sc = rt.LinearScenario()
    for estimator in ("oe", "arx"):
        ref = rt.simulate_run(sc, estimator=estimator, progress=False)
        u, y, _ = _drive(rt.Tracker(sc, estimator=estimator), sc, 0.0, None,
                         plant="scipy")
        scale = np.max(np.abs(ref["u"]))
        np.testing.assert_allclose(u, ref["u"], rtol=0, atol=1e-6 * scale)
        peaks = _peaks(y, sc)
        assert np.all((0.9 < peaks) & (peaks < 1.1)), (estimator, peaks)


def test_ekf_tracker_reproduces_the_python_control_loop():
    sc = rt.LinearScenario(t_sim=0.4e-3)
    noise = SNR_60 * sc.amplitude
    ref = rt.simulate_run(sc, estimator="ekf", noise=noise, seed=3, progress=False)
    tr = rt.Tracker(sc, estimator="ekf", noise=noise)
    u, _, rows = _drive(tr, sc, noise, 3)
    # the same blocks' functions in the same order: equal to rounding
    np.testing.assert_allclose(u, ref["u"], rtol=0, atol=1e-12 * np.max(np.abs(u)))
    np.testing.assert_allclose([r["m_hat"] for r in rows], ref["m_hat"], rtol=1e-12)


@pytest.mark.parametrize("loop, estimator", [("linear", "oe"), ("linear", "ekf"),
                                             ("linear", "pll"),
                                             ("duffing", "modulating")])
def test_checkpoint_restored_in_a_fresh_process_continues_bit_identically(
        tmp_path, loop, estimator):
    sc = rt.LinearScenario() if loop == "linear" else rt.DuffingScenario()
    n_half = 300
    tr = rt.Tracker(sc, estimator=estimator)
    _drive(tr, sc, SNR_60 * sc.amplitude, 5, n=n_half)
    path = tmp_path / "state.json"
    path.write_text(json.dumps(tr.checkpoint()))
    ys = [0.9 * sc.amplitude * math.cos(0.07 * k) for k in range(100)]
    ys[10] = float("nan")
    expected = [tr.step(y) for y in ys]
    code = textwrap.dedent(f"""
        import json, sys
        import rtcontrol as rt
        tr = rt.Tracker.restore(json.load(open({str(path)!r})))
        ys = json.loads(sys.stdin.read())
        print(json.dumps([tr.step(y) for y in ys]))
    """)
    out = subprocess.run([sys.executable, "-c", code], input=json.dumps(ys),
                         capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout) == expected


def test_restore_refuses_another_version_or_loop():
    state = rt.Tracker(estimator="arx").checkpoint()
    from rtcontrol.loops.checkpoint import CHECKPOINT_VERSION, checksum

    with pytest.raises(ValueError, match=f"checkpoint version must be "
                                         f"{CHECKPOINT_VERSION}; got version=0"):
        rt.Tracker.restore({**state, "version": 0})
    bad = json.loads(json.dumps(state))
    bad["states"]["estimator"] = [0.0] * 3
    bad["checksum"] = checksum(bad)
    with pytest.raises(ValueError, match="states.estimator must be a list of 56 numbers"):
        rt.Tracker.restore(bad)


@pytest.mark.parametrize("lost", [float("nan"), float("inf"), None, "abc"],
                         ids=["nan", "inf", "none", "text"])
def test_a_lost_sample_is_left_out_the_observer_predicts_u_continues(lost):
    sc = rt.LinearScenario()
    tr = rt.Tracker(sc, estimator="oe")
    _drive(tr, sc, 0.0, None, n=400)
    i_est, i_obs = tr._names.index("estimator"), tr._names.index("observer")
    est_before = tr._states[i_est].copy()
    xo = tr._states[i_obs].copy()
    u = tr.step(lost)
    assert math.isfinite(u) and tr.row["lost"] == 1.0
    assert not math.isfinite(tr.row["y"])  # the reading as it came (NaN if none)
    # the estimator's window holds it as NaN: left out (weight 0, rtcontrol.gate)
    expected = oe_update(est_before, math.nan, u, *OESettings.from_scenario(sc).args())
    np.testing.assert_array_equal(tr._states[i_est], expected)
    # the observer's prediction with this sample's used parameters, no innovation
    m, d, c = tr.row["m_f"], tr.row["d_f"], tr.row["c_f"]
    Phi, Gamma = oscillator_zoh(m, d, c, sc.dt)
    np.testing.assert_allclose(tr._states[i_obs], Phi @ xo + Gamma * u, rtol=1e-12)
    assert math.isfinite(tr.step(0.0))  # and the loop goes on


# -- the pipe: rtcontrol track -------------------------------------------------

def _track_cmd(*args):
    return [sys.executable, "-m", "rtcontrol", "track", *args]


class _PipePlant:
    """The Table 1 plant stepped by the test, talking to `rtcontrol track`."""

    def __init__(self, sc, plant):
        self.sc, self.plant, self.cache = sc, plant, {}
        self.series = PlantSettings.from_scenario(sc).true_series(sc.timepts)

    def step(self, x, k, u):
        p = tuple(v[k] for v in self.series)
        if self.plant == "package":
            Phi, Gamma = oscillator_zoh(*p, self.sc.dt)
            return zoh_step(Phi, Gamma, x, u)
        if p not in self.cache:
            m, d, c = p
            A = np.array([[0.0, 1.0], [-c / m, -d / m]])
            B = np.array([[0.0], [1.0 / m]])
            Ad, Bd, *_ = scipy.signal.cont2discrete(
                (A, B, np.eye(2), np.zeros((2, 1))), self.sc.dt, "zoh")
            self.cache[p] = Ad, Bd[:, 0]
        Ad, Bd = self.cache[p]
        return Ad @ x + Bd * u


@pytest.mark.parametrize("plant", ["package", "scipy"])
def test_track_pipe_keeps_the_plant_at_resonance_and_answers_the_simulation(
        tmp_path, plant):
    sc = rt.LinearScenario()
    ref = rt.simulate_run(sc, progress=False)
    log = tmp_path / "log.csv"
    err = open(tmp_path / "stderr.txt", "w+")  # not a pipe: it cannot fill up
    proc = subprocess.Popen(_track_cmd("linear", "--log", str(log)),
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                            stderr=err, text=True, bufsize=1)
    instrument = _PipePlant(sc, plant)
    x, us, ys = np.array([sc.x0, sc.v0]), [], []
    for k in range(sc.timepts.size):
        proc.stdin.write(f"{float(x[0])!r}\n")
        proc.stdin.flush()
        u = float(proc.stdout.readline())  # one answer per line, flushed
        us.append(u)
        ys.append(x[0])
        x = instrument.step(x, k, u)
    proc.stdin.close()
    assert proc.wait(timeout=120) == 0
    err.seek(0)
    assert err.read() == ""  # no lost sample
    peaks = _peaks(np.array(ys), sc)
    assert np.all((0.9 < peaks) & (peaks < 1.1)), peaks
    header, *lines = log.read_text().splitlines()
    assert header.split(",") == ["t", "u", "y", "xhat", "vhat", "m_hat", "d_hat",
                                 "c_hat", "m_f", "d_f", "c_f", "held", "sat",
                                 "lost", "fault"]
    table = np.array([[float(v) for v in line.split(",")] for line in lines])
    np.testing.assert_array_equal(table[:, 1], us)  # 17 digits: exact
    if plant == "package":  # the simulation's own plant: the same numbers
        np.testing.assert_array_equal(us, ref["u"])
        np.testing.assert_array_equal(table[:, 3], ref["xhat"])
    else:  # independent plant: see the module docstring (measured 5e-10)
        np.testing.assert_allclose(us, ref["u"], rtol=0,
                                   atol=1e-6 * np.max(np.abs(ref["u"])))


def test_track_pipe_handles_garbage_nan_and_an_early_end(tmp_path):
    log = tmp_path / "log.csv"
    text = "0.02\nabc\n\nnan\n0.0199\n1e999\n0.0198"  # no newline at the end
    out = subprocess.run(_track_cmd("linear", "--estimator", "arx", "--log", str(log)),
                         input=text, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    forces = [float(v) for v in out.stdout.split()]
    assert len(forces) == 7 and all(math.isfinite(f) for f in forces)
    assert [f"line {n}" in out.stderr for n in (2, 3, 4, 6)] == [True] * 4
    assert "line 1" not in out.stderr and "line 5" not in out.stderr
    header, *rows = log.read_text().splitlines()
    i = header.split(",").index("lost")
    assert header.split(",")[-1] == "fault"  # the linear loop's health flags, last
    assert [r.split(",")[i] for r in rows] == ["0", "1", "1", "1", "0", "1", "0"]
    # an empty input is no sample: an empty log, exit 0
    empty = subprocess.run(_track_cmd("duffing", "--log", str(log)), input="",
                           capture_output=True, text=True, timeout=300)
    assert empty.returncode == 0 and empty.stdout == ""
    assert log.read_text().splitlines() == [
        "t,u,y,xhat,vhat,a2_hat,a3_hat,a2_f,a3_f,held,sat,lost,fault"]


def test_track_reports_a_stuck_sensor_and_logs_its_fault():
    """A sensor that freezes: ``track`` says so on stderr once, where the
    fault starts, and the log's ``fault`` column holds it (bit 1)."""
    sc = rt.LinearScenario()
    n_stuck = 2 * sc.oe_window
    live = [sc.amplitude * math.cos(2 * math.pi * k / 100) for k in range(200)]
    text = "\n".join(f"{y:.17g}" for y in live + [live[-1]] * (n_stuck + 50)) + "\n"
    with tempfile.TemporaryDirectory() as tmp:
        log = os.path.join(tmp, "log.csv")
        out = subprocess.run(_track_cmd("linear", "--log", log), input=text,
                             capture_output=True, text=True, timeout=300)
        assert out.returncode == 0, out.stderr
        assert out.stderr.count("stuck sensor") == 1
        header, *rows = open(log).read().splitlines()
    fault = [int(float(r.split(",")[-1])) for r in rows]
    assert header.split(",")[-1] == "fault"
    assert fault[-1] & 1 and not any(f & 1 for f in fault[:200 + n_stuck - 2])


def test_track_bad_input_exits_2():
    for args in (["linear", "--set", "L=abc"], ["duffing", "--estimator", "arx"],
                 ["linear", "--log", "/nonexistent/dir/log.csv"]):
        out = subprocess.run(_track_cmd(*args), input="0.1\n", capture_output=True,
                             text=True, timeout=120)
        assert out.returncode == 2 and out.stderr.startswith("error: "), args
        assert out.stdout == ""


def test_track_checkpoint_stop_resume_equals_one_run(tmp_path):
    ys = [f"{0.02 * math.cos(0.063 * k)!r}" for k in range(120)]
    whole = subprocess.run(_track_cmd("linear"), input="\n".join(ys), text=True,
                           capture_output=True, timeout=300)
    ck = tmp_path / "state.json"
    first = subprocess.run(_track_cmd("linear", "--checkpoint", str(ck)),
                           input="\n".join(ys[:70]), text=True, capture_output=True,
                           timeout=300)
    second = subprocess.run(_track_cmd("linear", "--resume", str(ck)),
                            input="\n".join(ys[70:]), text=True, capture_output=True,
                            timeout=300)
    assert whole.returncode == first.returncode == second.returncode == 0
    assert first.stdout + second.stdout == whole.stdout
    bad = subprocess.run(_track_cmd("linear", "--resume", str(ck), "--set", "L=20"),
                         input="", text=True, capture_output=True, timeout=300)
    assert bad.returncode == 2 and "--resume takes" in bad.stderr


def test_ekf_tracker_predicts_over_a_lost_sample():
    sc = rt.LinearScenario()
    tr = rt.Tracker(sc, estimator="ekf")
    _drive(tr, sc, 0.0, None, n=200)
    i = tr._names.index("ekf")
    blk, x = tr._blocks[i], tr._states[i].copy()
    t = tr.k * sc.dt
    u = tr.step(float("nan"))
    assert math.isfinite(u) and tr.row["lost"] == 1.0
    # the EKF block's own lost-sample step (its prediction alone, see
    # tests/test_baselines.py), not a held state
    expected = blk.updfcn(t, x, np.array([x[0], u, 0.0]), blk.params)
    np.testing.assert_array_equal(tr._states[i], expected)
    assert not np.array_equal(expected, x) and np.all(np.isfinite(expected))


@pytest.mark.parametrize("estimator", ["oe", "arx"])
@pytest.mark.parametrize("gap", [1, 20, 100])
def test_a_gap_of_lost_samples_is_ridden_out(estimator, gap):
    # lost samples mid-run (after the m step at t_sim / 4): the force stays
    # bounded, and once the samples return the plant is back at resonance
    sc = rt.LinearScenario()
    tr = rt.Tracker(sc, estimator=estimator)
    series = PlantSettings.from_scenario(sc).true_series(sc.timepts)
    x, ys, us = np.array([sc.x0, sc.v0]), [], []
    for k in range(sc.timepts.size):
        u = tr.step(math.nan if 400 <= k < 400 + gap else x[0])
        us.append(u)
        ys.append(x[0])
        Phi, Gamma = oscillator_zoh(*(v[k] for v in series), sc.dt)
        x = zoh_step(Phi, Gamma, x, u)
    assert np.all(np.isfinite(us))
    assert np.max(np.abs(us)) <= MatchingSettings.from_scenario(sc).u_max
    late = np.array(ys[800:1000]).reshape(-1, sc.peak_window)
    peaks = np.abs(late).max(axis=1) / sc.amplitude
    assert np.all((0.9 < peaks) & (peaks < 1.1)), peaks
