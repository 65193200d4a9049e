"""Bad input is refused before anything runs, legal input runs finite.

Each refusal: exit 2, exactly one line on stderr, no output file. A property
based campaign (hypothesis) over ``--set`` values and recorded data checks
the same contract, or a finished run with finite, bounded u.
"""

import csv
import math
import os
import re

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from reference import zoh_response
from test_cli import _held_csv

import rtcontrol as rt
from rtcontrol.cli import main, parse_settings
from rtcontrol.estimators.arx import estimate_linear
from rtcontrol.estimators.output_error import estimate_output_error, oe_estimator

M, D, C, DT = 85e-9, 2.2e-5, 33.0, 3.6e-6  # an untuned oscillator


def _record(path, n=400, y_fn=None, u_scale=1.0):
    t = np.arange(n) * DT
    w0 = math.sqrt(C / M)
    u = u_scale * (1e-3 * np.sin(0.7 * w0 * t + 0.1) + 5e-4 * np.sin(1.3 * w0 * t + 1))
    y = zoh_response(M, D, C, u, DT, (1e-3, 0.0))
    if y_fn is not None:
        y = y_fn(y)
    _held_csv(path, t, u, y)
    return t, u, y


def _refused(capsys, tmp_path, argv, match):
    rc = main(argv)
    err = capsys.readouterr().err
    assert rc == 2, err
    assert err.startswith("error: ") and err.count("\n") == 1, err
    assert match in err, err
    assert not any(p.name.startswith("o.") for p in tmp_path.iterdir())


@pytest.mark.parametrize(
    "argv, match",
    [
        (["run", "linear", "--set", "t_sim=1e9"], "t_sim must give at most 10000000"),
        (["run", "linear", "--set", "N_exc=1e30"], "N_exc must be an integer in [1, "),
        (["run", "linear", "--set", "ripple=1e6"], "ripple must be in [0.01, 10] dB"),
        (["run", "linear", "--set", "L=1e9", "--set", "t_sim=1e-3"],
         "L must be an integer in [10, 279]"),
        (["run", "duffing", "--set", "substeps=1e9", "--set", "t_sim=10"],
         "substeps must be an integer in [1, 1000]"),
        (["run", "linear", "--set", "t_sim=4e-4", "--plot", "{tmp}/o.xyz"],
         "--plot format must be one of"),
        (["compare", "linear", "--seeds", "1", "--set", "t_sim=4e-4",
          "--plot", "{tmp}/o.xyz"], "--plot format must be one of"),
        (["run", "linear", "--out", "{tmp}/missing/o.csv"],
         "--out must be a file in a writable directory"),
    ],
    ids=["t_sim", "N_exc", "ripple", "L", "substeps", "plot-run", "plot-compare",
         "out-dir"],
)
def test_issue_commands_refused_in_one_line(argv, match, tmp_path, capsys):
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    out = [] if "--out" in argv else ["--out", str(tmp_path / "o.csv")]
    _refused(capsys, tmp_path, [*argv, "--quiet", *out] if argv[0] != "estimate"
             else argv, match)


def test_estimate_model_refusals_write_nothing(tmp_path, capsys):
    data = tmp_path / "in.csv"
    _record(data, n=3000)
    many = "m*ddx + d*dx + " + " + ".join(f"k{i}*x" for i in range(1, 60)) + " = u"
    base = ["estimate", "--data", str(data), "--batch",
            "--out", str(tmp_path / "o.csv")]
    _refused(capsys, tmp_path, [*base, "--model", many],
             "a model must have at most 50 unknowns; got 61 unknowns")
    plot = ["--plot", str(tmp_path / "o.xyz")]
    _refused(capsys, tmp_path, [*base, "--model", "m*ddx + d*dx + c*x = u", *plot],
             "--plot format must be one of")
    plot = ["--plot", str(tmp_path / "o.png")]
    _refused(capsys, tmp_path, [*base, "--model", "d*dx + c*x = u", *plot],
             "need a model with a ddx term")


def test_strongly_damped_plant_runs_finite(tmp_path):
    out = tmp_path / "o.csv"
    assert main(["run", "linear", "--quiet", "--set", "d=45", "--set", "t_sim=1e-3",
                 "--out", str(out)]) == 0
    data = np.genfromtxt(out, delimiter=",", names=True)
    for name in ("u", "x", "v", "m_f", "d_f", "c_f"):
        assert np.all(np.isfinite(data[name])), name


@pytest.mark.parametrize("big", [1e308, 1e200, 1e10], ids=["1e308", "1e200", "1e10"])
def test_arx_one_glitch_sample_is_left_out(tmp_path, big):
    t, u, y = _record(tmp_path / "in.csv")
    clean = estimate_linear(t, u, y)
    y = y.copy()
    y[100] = big  # a glitch 1e15 x the signal and more: outside GLITCH_RATIO
    est = estimate_linear(t, u, y)
    assert np.all(np.isfinite(est["m_hat"][60:]))
    np.testing.assert_array_equal(est["valid"], clean["valid"])
    for name, truth in (("m_hat", M), ("d_hat", D), ("c_hat", C)):
        # three exact rows fewer in the fading memory: still exact ZOH data,
        # so the same bound as the clean fit (cond ~1e4-1e7 x eps x 1/(delta dt))
        np.testing.assert_allclose(est[name][110:], truth, rtol=1e-6, err_msg=name)


def test_cli_estimate_arx_on_a_1e308_record_is_finite(tmp_path, capsys):
    data, out = tmp_path / "in.csv", tmp_path / "o.csv"
    _record(data, y_fn=lambda y: np.where(np.arange(y.size) == 100, 1e308, y))
    assert main(["estimate", "linear", "--estimator", "arx", "--data", str(data),
                 "--out", str(out)]) == 0
    est = np.genfromtxt(out, delimiter=",", names=True)
    assert np.all(np.isfinite(est["m_hat"][60:])) and np.all(est["valid"][60:] == 1)
    assert capsys.readouterr().err == ""


@pytest.mark.parametrize(
    "y_fn, u_scale",
    [(lambda y: 0 * y, 1.0), (lambda y: 0 * y, 0.0),
     (lambda y: 1e-9 * np.random.default_rng(4).standard_normal(y.size), 1.0)],
    ids=["y-zero", "y-and-u-zero", "noise-only"],
)
def test_oe_record_that_does_not_excite_the_model_has_no_valid_row(
        tmp_path, y_fn, u_scale):
    t, u, y = _record(tmp_path / "in.csv", n=600, y_fn=y_fn, u_scale=u_scale)
    est = estimate_output_error(t, u, y, nominal=(80e-9, 1.91e-5, 25.0))
    assert not np.any(est["valid"] == 1)


def test_oe_short_record_valid_column_marks_the_trusted_rows(tmp_path):
    data, out = tmp_path / "in.csv", tmp_path / "o.csv"
    _record(data, n=280)
    assert main(["estimate", "linear", "--data", str(data), "--out", str(out)]) == 0
    est = np.genfromtxt(out, delimiter=",", names=True)
    assert est.dtype.names[-1] == "valid"
    assert set(np.unique(est["valid"])) <= {0.0, 1.0}
    # no estimate before n_min = L / 5 = 30 samples (the start is a
    # re-acquisition on the samples so far)
    assert np.all(est["valid"][:29] == 0) and np.isnan(est["m_hat"][28])


@pytest.mark.parametrize("nominal", [(80e-9, 1.91e-5), (1.0,), 5.0],
                         ids=["2-tuple", "1-tuple", "scalar"])
def test_oe_nominal_must_hold_three_values(nominal):
    with pytest.raises(ValueError, match=r"nominal must hold 3 values \(m, d, c\); "
                                         r"got nominal="):
        oe_estimator(DT, nominal)


@pytest.mark.parametrize("edit, kwargs, message", [
    ("lengths", {}, r"^arrays must have equal lengths; got len\(t\)=50, len\(u\)=49, "
                    r"len\(y\)=50$"),
    ("inf-u",   {}, r"^u must be finite; got u\[7\]=\S*inf\S* \(row 7"),
    ("grid",    {}, r"^t must be a uniform grid .* between rows 20 and 21$"),
    ("none",    {"min_samples": 60}, r"^data must have at least 60 samples; got 50$"),
    ("none",    {"min_samples": 60, "name_of_min": "L"},
     r"^data must have at least L = 60 samples; got 50$"),
], ids=["lengths", "inf-u", "grid", "too-few", "too-few-named"])
def test_check_record_names_what_is_wrong(edit, kwargs, message):
    # the one data check of the offline paths (arx, modulating, identification)
    from rtcontrol._validation import check_record

    t, u, y = np.arange(50) * DT, np.ones(50), np.zeros(50)
    if edit == "lengths":
        u = u[:-1]
    elif edit == "inf-u":
        u[7] = np.inf
    elif edit == "grid":
        t[21:] += 0.5 * DT
    with pytest.raises(ValueError, match=message):
        check_record(t, u, y, **kwargs)
    t, u, y = np.arange(50) * DT, np.ones(50), np.zeros(50)
    t2, u2, y2, dt = check_record(list(t), list(u), list(y), min_samples=50)
    assert t2.dtype == float and dt == pytest.approx(DT, rel=1e-12)


def test_scenario_t_sim_limit_before_the_grid():
    with pytest.raises(ValueError, match=r"t_sim must give at most 10000000 samples"):
        rt.LinearScenario(t_sim=1e9)


# ---------------------------------------------------------------------------
# property-based campaign: bounded (max_examples, short t_sim), no deadline
# ---------------------------------------------------------------------------
_WILD = st.one_of(
    st.sampled_from(["0", "-1", "1e9", "1e30", "1e308", "nan", "inf", "2.5", "abc",
                     "1e-300", ""]),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(min_value=-10, max_value=10**12).map(str),
)
_LINEAR_NAMES = ["N_exc", "ripple", "L", "filter_order", "N_energy", "cutoff",
                 "eta", "r", "tau", "d", "m", "c", "x0", "trust_ratio", "mu",
                 "kappa", "N_aux", "delta_obs"]
# the legal range of each, so that some draws run: (low, high)
_LEGAL = {"N_exc": (1, 400), "ripple": (0.01, 10), "L": (10, 200),
          "filter_order": (1, 10), "N_energy": (4, 200), "cutoff": (0.01, 0.9),
          "eta": (0.1, 10), "r": (0.5, 0.95), "tau": (1e-6, 1e-2),
          "d": (1e-7, 1e2), "m": (1e-9, 1e-6), "c": (1.0, 1e3), "x0": (1e-6, 1.0),
          "trust_ratio": (1.5, 100), "mu": (1e-3, 1e6), "kappa": (0.01, 10),
          "N_aux": (1, 50), "delta_obs": (1e2, 1e6)}
_INTS = {"N_exc", "L", "filter_order", "N_energy", "N_aux"}


@st.composite
def _setting(draw):
    name = draw(st.sampled_from(_LINEAR_NAMES))
    if draw(st.booleans()):
        lo, hi = _LEGAL[name]
        value = (draw(st.integers(lo, hi)) if name in _INTS
                 else draw(st.floats(lo, hi)))
        return f"{name}={value!r}"
    return f"{name}={draw(_WILD)}"


def _force_scale(items):
    """Largest force the loop may command for these settings, in N.

    The controller drives the plant at resonance with the estimates it
    trusts, which stay within a factor trust_ratio of nominal or are the
    true values, at Omega = eta omega_0: |F| <= (c (1 + eta**2) + d Omega) x0
    at the stiffest, most damped and lightest of those.
    """
    s = rt.LinearScenario(t_sim=4e-4, **parse_settings(items, rt.LinearScenario))
    k = s.trust_ratio
    nom = s.nominal
    c = max(s.c, s.c_step[1], k * nom["c"])
    d = max(s.d, s.d_step[1], k * nom["d"])
    m = min(s.m, s.m_step[1], nom["m"] / k)
    eta = s.eta  # off resonance the force also works against c - m Omega**2
    return (c * (1 + eta**2) + d * eta * math.sqrt(c / m)) * s.amplitude


def _check_contract(rc, err, out, items):
    if rc == 2:
        assert err.startswith("error: ") and err.count("\n") == 1, err
        assert not out.exists()
    else:
        assert rc == 0, err
        data = np.genfromtxt(out, delimiter=",", names=True)
        assert np.all(np.isfinite(data["u"]))
        # bounded: 10x the largest force a trusted estimate can ask for
        # (the observer's transient may overshoot the amplitude a few times)
        assert np.max(np.abs(data["u"])) <= 10 * _force_scale(items)


@settings(max_examples=60, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture,
                                 HealthCheck.too_slow])
@given(items=st.lists(_setting(), min_size=1, max_size=3),
       estimator=st.sampled_from(["oe", "arx"]))
def test_campaign_run_linear(tmp_path_factory, capsys, items, estimator):
    out = tmp_path_factory.mktemp("run") / "o.csv"
    argv = ["run", "linear", "--quiet", "--estimator", estimator, "--set",
            "t_sim=4e-4", "--out", str(out)]
    for item in items:
        argv += ["--set", item]
    rc = main(argv)
    _check_contract(rc, capsys.readouterr().err, out, items)


_SAMPLE = st.one_of(st.floats(allow_nan=False, allow_infinity=False,
                              min_value=-1e308, max_value=1e308),
                    st.sampled_from([0.0, 1e308, -1e308, 1e-308, 5e-324]))


@settings(max_examples=40, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture,
                                 HealthCheck.too_slow])
@given(edits=st.lists(st.tuples(st.integers(0, 299), st.sampled_from(["u", "y"]),
                                _SAMPLE), max_size=4),
       estimator=st.sampled_from(["oe", "arx"]), text=st.booleans())
def test_campaign_estimate_linear(tmp_path_factory, capsys, edits, estimator, text):
    folder = tmp_path_factory.mktemp("est")
    data, out = folder / "in.csv", folder / "o.csv"
    t, u, y = _record(folder / "clean.csv", n=300)
    cols = {"u": u.copy(), "y": y.copy()}
    for k, name, value in edits:
        cols[name][k] = value
    with open(data, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["t", "u", "y"])
        for k, row in enumerate(zip(t, cols["u"], cols["y"])):
            w.writerow([repr(float(v)) for v in row]
                       if not (text and k == 7) else ["0.1", "abc", "1"])
    rc = main(["estimate", "linear", "--estimator", estimator, "--data", str(data),
               "--out", str(out)])
    err = capsys.readouterr().err
    if rc == 2:
        assert err.startswith("error: ") and err.count("\n") == 1, err
        assert not out.exists()
        return
    assert rc == 0, err
    est = np.genfromtxt(out, delimiter=",", names=True)
    valid = est["valid"] == 1
    assert set(np.unique(est["valid"])) <= {0.0, 1.0}
    # a trusted row is a finite estimate (arx trusts any finite conversion,
    # sign included: the loop's safety logic judges plausibility)
    for name in ("m_hat", "d_hat", "c_hat"):
        assert np.all(np.isfinite(est[name][valid]))


# -- sizes a user gives are capped before anything is allocated -------------------

@pytest.mark.parametrize("argv", [
    ["compare", "linear", "--seeds", "1000000000", "--set", "t_sim=0.001"],
    ["sweep", "linear", "--grid", "N_exc=25;50", "--seeds", "1000000000",
     "--set", "t_sim=0.001"],
    ["tune", "linear", "--seeds", "1000000000", "--budget", "4", "--set", "t_sim=0.001"],
], ids=["compare", "sweep", "tune"])
def test_seed_counts_are_capped(argv, tmp_path, capsys):
    from rtcontrol._validation import MAX_SEEDS

    _refused(capsys, tmp_path, [*argv, "--quiet", "--out", str(tmp_path / "o.csv")],
             f"seeds must be an integer in [1, {MAX_SEEDS}] (seeds per study); "
             "got seeds=1000000000")


@pytest.mark.parametrize("seeds, message", [
    (range(1, 10**9), "at most 10000 seeds"),
    ((1, 2, 2), "must not repeat a seed; got 2 twice"),
    ((), "must not be empty"),
    (True, "must be an integer or a sequence"),
])
def test_seed_sequences_are_checked_without_being_built(seeds, message):
    from rtcontrol._validation import check_seeds

    with pytest.raises((ValueError, TypeError), match=re.escape(message)):
        check_seeds(seeds)
    assert check_seeds(3) == [1, 2, 3] and check_seeds(range(4, 6)) == [4, 5]


@pytest.mark.parametrize("argv, match", [
    (["estimate", "duffing", "--set", "M=1e9"], "data must have at least M + N_rts = "),
    (["estimate", "--model", "m*ddx + d*dx + c*x = u", "--batch", "--set", "M=1e9"],
     "data must hold at least 5 windows of M + 1 = 1000000001 samples"),
], ids=["duffing", "model-batch"])
def test_window_longer_than_the_record_is_refused_before_allocating(
        argv, match, tmp_path, capsys):
    rec = tmp_path / "rec.csv"
    _record(rec)
    _refused(capsys, tmp_path, [*argv, "--data", str(rec), "--out",
                                str(tmp_path / "o.csv")], match)


# -- data files and paths that are not what they claim ----------------------------

def _csv(path, text):
    path.write_text(text)
    return str(path)


@pytest.mark.parametrize("make, match", [
    (lambda d: str(d), "is not a regular file (a directory)"),
    (lambda d: os.devnull, "is not a regular file (a device)"),
    (lambda d: (os.mkfifo(d / "fifo"), str(d / "fifo"))[1], "is not a regular file (a named pipe)"),
    (lambda d: (d.joinpath("b.mat").write_bytes(b"MATLAB 5.0 MAT-file\0\0\x01"),
                str(d / "b.mat"))[1], "is not a text CSV file"),
    (lambda d: _csv(d / "dup.csv", "t,y,u,y\n0,1,2,3\n"), "names the column(s) y more than once"),
    (lambda d: _csv(d / "extra.csv", "t,u,y\n0,1,2\n3.6e-6,1,2,9\n"),
     "data row 2 has 4 values; the header has 3"),
    (lambda d: _csv(d / "sep.csv", "t,u,y\n0,1_0,2\n"), "got '1_0' in data row 1"),
], ids=["directory", "device", "fifo", "mat-file", "repeated-column", "extra-field",
        "digit-separator"])
def test_data_that_is_not_a_csv_recording_is_named(tmp_path, capsys, make, match):
    data = make(tmp_path)
    _refused(capsys, tmp_path, ["estimate", "linear", "--data", data, "--out",
                                str(tmp_path / "o.csv")], match)


def test_a_trailing_empty_field_is_no_extra_value(tmp_path):
    rec = tmp_path / "rec.csv"
    t, u, y = _record(rec)
    rec.write_text("".join(line + ",\n" for line in rec.read_text().splitlines()))
    got = rt.io.read_recording(rec)
    np.testing.assert_array_equal(got["y"], y)


@pytest.mark.parametrize("argv, match", [
    (["estimate", "linear", "--data", "{rec}", "--out", "{rec}"],
     "--out must not be an input file"),
    (["estimate", "linear", "--data", "{rec}", "--out", ""], "--out must name a file"),
    (["estimate", "--model", "m*ddx + d*dx + c*x = u", "--batch", "--data", "{rec}",
      "--columns", "t,t,y", "--out", "{tmp}/o.csv"], "columns must name different columns"),
    (["sweep", "linear", "--grid", "N_exc=25;25", "--out", "{tmp}/o.csv"],
     "--grid N_exc holds 25 twice"),
    (["tune", "linear", "--knob", "L=60;120", "--knob", "L=80;90", "--budget", "4",
      "--out", "{tmp}/o.csv"], "--knob L given twice"),
], ids=["out-is-data", "out-empty", "columns-repeated", "grid-repeated", "knob-twice"])
def test_outputs_and_lists_that_repeat_are_refused(tmp_path, capsys, argv, match):
    rec = tmp_path / "rec.csv"
    _record(rec)
    before = rec.read_text()
    argv = [a.replace("{rec}", str(rec)).replace("{tmp}", str(tmp_path)) for a in argv]
    _refused(capsys, tmp_path, argv, match)
    assert rec.read_text() == before


@pytest.mark.parametrize("kw, match", [
    ({"y_bits": True}, "y_bits must be an integer, not a bool"),
    ({"N_exc": True}, "N_exc must be an integer, not a bool"),
    ({"gate_run": False}, "gate_run must be an integer, not a bool"),
])
def test_a_bool_is_no_integer_setting(kw, match):
    with pytest.raises(TypeError, match=match):
        rt.LinearScenario(**kw)
    assert rt.LinearScenario(offset=True).offset  # a flag takes one


def test_scenarios_take_keywords_only_and_entry_points_name_a_wrong_type():
    with pytest.raises(TypeError, match="positional"):
        rt.LinearScenario(0.1)
    with pytest.raises(TypeError, match="scenario must be a LinearScenario"):
        rt.simulate_run("linear")
    with pytest.raises(TypeError, match="scenario must be a LinearScenario"):
        rt.loop_parts({"dt": 1e-6})
    with pytest.raises(TypeError, match="scenario must be a LinearScenario"):
        rt.simulate_batch("duffing")


def test_a_duffing_plant_the_rk4_step_cannot_hold_is_refused_before_the_run():
    with pytest.raises(ValueError, match=r"D \* dt / substeps must be <= 2.5 .* set "
                                         r"dt <= 0.0025"):
        rt.DuffingScenario(D=1e6, t_sim=8.4)
    with pytest.raises(ValueError, match="set substeps >= 34"):
        rt.DuffingScenario(D=2000.0)  # 2000 * 0.042 / 20 = 4.2
    rt.DuffingScenario(D=2000.0, substeps=34)  # within the limit: accepted


@pytest.mark.parametrize("edit, match", [
    (lambda t, u, y: (t, u, np.full_like(y, 1e-3)), "y is constant (0.001: a stuck sensor?)"),
    (lambda t, u, y: (t, u, np.full_like(y, 1e308)), "y is constant"),
    (lambda t, u, y: (t, 0 * u, y), "u is zero everywhere"),
], ids=["stuck", "stuck-1e308", "no-force"])
@pytest.mark.parametrize("argv", [["estimate", "linear", "--estimator", "arx"],
                                  ["estimate", "linear", "--estimator", "oe"],
                                  ["estimate", "--model", "m*ddx + d*dx + c*x = u"]],
                         ids=["arx", "oe", "model"])
def test_a_record_that_identifies_nothing_is_refused(tmp_path, capsys, edit, match, argv):
    rec = tmp_path / "rec.csv"
    t, u, y = edit(*_record(tmp_path / "src.csv", n=2000))
    _held_csv(rec, t, u, y)
    (tmp_path / "src.csv").unlink()
    _refused(capsys, tmp_path, [*argv, "--data", str(rec), "--out",
                                str(tmp_path / "o.csv")], match)


# -- stderr: the command's own lines, no numpy warning ------------------------------

@pytest.mark.parametrize("argv, rc", [
    (["analyze", "observer", "linear", "--set", "delta_obs=1e300"], 2),
    (["run", "linear", "--quiet", "--set", "cutoff=1e-15", "--set", "t_sim=4e-4"], 0),
    (["run", "linear", "--quiet", "--noise", "1e308", "--set", "t_sim=4e-4"], 0),
    (["compare", "linear", "--quiet", "--seeds", "1", "--set", "t_sim=0.001"], 0),
], ids=["refused", "cutoff-tiny", "noise-huge", "compare-short"])
def test_stderr_carries_no_numpy_warning(tmp_path, argv, rc):
    import subprocess
    import sys

    out = [] if argv[0] == "analyze" else ["--out", str(tmp_path / "o.csv")]
    run = subprocess.run([sys.executable, "-W", "default", "-m", "rtcontrol", *argv, *out],
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == rc, run.stderr
    assert "Warning" not in run.stderr, run.stderr
    lines = [ln for ln in run.stderr.splitlines() if not ln.startswith("note: ")]
    assert len(lines) == (1 if rc else 0), run.stderr  # notes: what not to trust


def test_a_reader_that_closes_stdout_is_named(tmp_path):
    import subprocess
    import sys

    p = subprocess.Popen([sys.executable, "-m", "rtcontrol", "run", "linear",
                          "--set", "t_sim=4e-4"], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    p.stdout.close()  # the reader goes away before the summary is printed
    err = p.stderr.read()
    assert p.wait(timeout=300) == 1
    assert err == "error: standard output was closed by its reader (broken pipe)\n"
