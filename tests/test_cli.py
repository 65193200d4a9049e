"""Command-line contract: subcommands, ``--set``, CSV columns, exit code 2."""

import csv
import dataclasses
import re
import subprocess
import sys

import numpy as np
import pytest
from reference import zoh_response

from rtcontrol.cli import main

RUN_COLUMNS = ["t", "u", "y", "x", "v", "xhat", "vhat", "m", "d", "c",
               "m_hat", "d_hat", "c_hat", "m_f", "d_f", "c_f", "held", "sat"]
#: After the contract's columns: the health flags, and the sensor offset the
#: default estimator estimates.
OE_COLUMNS = RUN_COLUMNS + ["fault", "offset_hat"]


def read_csv(path):
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    return rows[0], np.array(rows[1:], dtype=float)


def zoh_recording(path, m, d, c, dt=3.6e-6, n=400, rng=None):
    """Exact ZOH samples of m x'' + d x' + c x = u under a few sinusoids.

    Built with scipy (cont2discrete + dlsim), independent of rtcontrol.
    """
    t = np.arange(n) * dt
    w0 = np.sqrt(c / m)
    u = sum(a * np.sin(f * w0 * t + p)
            for a, f, p in [(1e-3, 0.7, 0.1), (5e-4, 1.3, 1.0), (2e-4, 2.1, 2.0)])
    y = zoh_response(m, d, c, u, dt, (1e-3, 0.0))
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["t", "u", "y"])
        for row in zip(t, u, y):
            w.writerow([repr(float(v)) for v in row])
    return t, u, y


def test_run_writes_the_csv_contract(tmp_path, capsys):
    out, png = tmp_path / "run.csv", tmp_path / "run.png"
    rc = main(["run", "linear", "--set", "t_sim=0.4e-3", "--noise", "1e-7",
               "--seed", "2", "--out", str(out), "--plot", str(png)])
    assert rc == 0
    header, data = read_csv(out)
    assert header == OE_COLUMNS
    assert data.shape == (112, len(OE_COLUMNS))  # round(0.4e-3 / 3.6e-6) + 1
    col = dict(zip(header, data.T))
    np.testing.assert_allclose(np.diff(col["t"]), 3.6e-6, rtol=1e-9)
    assert np.isnan(col["m_hat"][0]) and np.all(np.isfinite(col["m_f"]))
    assert np.all(np.isfinite(col["u"]))
    noise = col["y"] - col["x"]
    assert 0.5e-7 < noise.std() < 2e-7  # --noise is the std. dev. in y's units
    assert png.stat().st_size > 10_000
    assert "settling" in capsys.readouterr().out


def test_run_is_seeded(tmp_path):
    paths = [tmp_path / f"{i}.csv" for i in range(3)]
    for p, seed in zip(paths, (5, 5, 6)):
        assert main(["run", "linear", "--quiet", "--set", "t_sim=4e-4",
                     "--noise", "1e-6", "--seed", str(seed), "--out", str(p)]) == 0
    a, b, c = (read_csv(p)[1] for p in paths)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


@pytest.mark.parametrize(
    "args, message",
    [
        (["--set", "r=1.5"], r"r must be in the open interval \(0, 1\); got r=1.5"),
        (["--set", "tau=0"], r"tau must be in the open interval"),
        (["--set", "dt=-1"], r"dt must be positive .*got dt=-1"),
        (["--set", "t_sim=0"], r"t_sim must be positive"),
        (["--set", "m=0"], r"m must be positive .*got m=0"),
        (["--set", "N_exc=0"], r"N_exc must be an integer >= 1; got N_exc=0"),
        (["--set", "N_exc=2.5"], r"--set N_exc must be an integer"),
        (["--set", "conversion=exact"], r"conversion must be one of 'zoh', 'tustin'"),
        (["--set", "bogus=1"], r"unknown setting 'bogus'"),
        (["--set", "r"], r"--set takes NAME=VALUE"),
        (["--noise", "-1"], r"noise must be >= 0"),
        (["--estimator", "kalman"], r"invalid choice: 'kalman'"),
    ],
    ids=["r", "tau", "dt", "t_sim", "mass", "N_exc", "N_exc-float", "conversion",
         "unknown", "no-value", "noise", "estimator"],
)
def test_run_bad_input_exits_2_with_one_line(args, message, capsys):
    rc = main(["run", "linear", "--quiet", *args])
    err = capsys.readouterr().err
    assert rc == 2
    assert err.startswith("error: ") and err.count("\n") == 1
    assert re.search(message, err), err


def test_estimate_recovers_an_untuned_oscillator(tmp_path):
    data, out = tmp_path / "in.csv", tmp_path / "out.csv"
    m, d, c = 85e-9, 2.2e-5, 33.0  # not a Table 1 value
    zoh_recording(data, m, d, c)
    assert main(["estimate", "linear", "--estimator", "arx", "--data", str(data),
                 "--out", str(out)]) == 0
    header, est = read_csv(out)
    assert header == ["t", "m_hat", "d_hat", "c_hat", "valid"]  # valid last
    assert np.isnan(est[0, 1])  # no estimate before a full window
    # valid exactly where an estimate exists (ARX: the fit converts)
    np.testing.assert_array_equal(est[:, 4], np.isfinite(est[:, 1]).astype(float))
    for j, truth in zip((1, 2, 3), (m, d, c)):
        # exact ZOH data: the fit is exact up to rounding amplified by cond
        np.testing.assert_allclose(est[60:, j], truth, rtol=1e-6)


def test_estimate_default_is_output_error_and_exact_on_exact_data(tmp_path):
    data, out = tmp_path / "in.csv", tmp_path / "out.csv"
    m, d, c = 85e-9, 2.2e-5, 33.0  # started from Table 1's nominal (80 ng, ...)
    zoh_recording(data, m, d, c, n=600)
    assert main(["estimate", "linear", "--data", str(data), "--out", str(out)]) == 0
    header, est = read_csv(out)
    assert header == ["t", "m_hat", "d_hat", "c_hat", "valid"]  # valid last
    # the first fit after n_min = L / 5 = 30 samples (the start is a
    # re-acquisition: a global start point on the samples so far)
    assert np.all(np.isnan(est[:29, 1])) and np.isfinite(est[29, 1])
    assert np.all(est[:29, 4] == 0) and np.all(est[60:, 4] == 1)
    for j, truth in zip((1, 2, 3), (m, d, c)):
        # exact ZOH data: exact up to rounding amplified by cond (<= 1e4 on
        # windows of >= 60 samples, measured)
        np.testing.assert_allclose(est[60:, j], truth, rtol=1e-6)


def test_estimate_tustin_setting_reaches_the_estimator(tmp_path):
    data, out = tmp_path / "in.csv", tmp_path / "out.csv"
    zoh_recording(data, 85e-9, 2.2e-5, 33.0)
    assert main(["estimate", "linear", "--estimator", "arx", "--data", str(data),
                 "--out", str(out), "--set", "conversion=tustin"]) == 0
    m_hat = read_csv(out)[1][-1, 1]
    assert 1e-5 < abs(m_hat / 85e-9 - 1) < 1e-3  # Tustin's bias, not zero


def _write(path, text):
    path.write_text(text)
    return str(path)


@pytest.mark.parametrize(
    "content, message",
    [
        (None, r"data file not found"),
        ("t,u\n0,1\n", r"lacks column\(s\) y"),
        ("t,u,y\n0,0,0\n1e-6,0,nan\n2e-6,0,0\n", r"column y must be finite .*row 2"),
        ("t,u,y\n0,0,0\n1e-6,0,inf\n", r"column y must be finite"),
        ("t,u,y\n0,0,0\n1e-6,0,abc\n", r"column y must be finite .*'abc'"),
        ("t,u,y\n0,0,0\n1e-6,0,0\n3e-6,0,0\n", r"t must be a uniform grid"),
        ("t,u,y\n" + "".join(f"{i}e-6,{i % 2},{i}e-9\n" for i in range(10)),
         r"at least L = 150 samples"),
        ("", r"is empty"),
    ],
    ids=["missing-file", "missing-column", "nan", "inf", "text", "non-uniform",
         "too-short", "empty"],
)
def test_estimate_bad_data_exits_2(tmp_path, content, message, capsys):
    path = tmp_path / "in.csv"
    if content is not None:
        path.write_text(content)
    rc = main(["estimate", "linear", "--data", str(path), "--out",
               str(tmp_path / "o.csv")])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1
    assert re.search(message, err), err


def test_estimate_rejects_loop_only_settings(tmp_path, capsys):
    data = tmp_path / "in.csv"
    zoh_recording(data, 85e-9, 2.2e-5, 33.0, n=60)
    rc = main(["estimate", "linear", "--data", str(data), "--out",
               str(tmp_path / "o.csv"), "--set", "N_exc=10"])
    assert rc == 2
    assert "unknown setting 'N_exc'" in capsys.readouterr().err


def test_console_script_and_module_entry_point(tmp_path):
    for cmd in (["rtcontrol"], [sys.executable, "-m", "rtcontrol"]):
        proc = subprocess.run([*cmd, "run", "linear", "--set", "r=2"],
                              capture_output=True, text=True, cwd=tmp_path)
        assert proc.returncode == 2
        assert proc.stderr.strip().startswith("error: r must be in")
        assert "Traceback" not in proc.stderr


DUFFING_COLUMNS = ["t", "u", "y", "x", "v", "xhat", "vhat", "a2", "a3",
                   "a2_hat", "a3_hat", "a2_f", "a3_f", "held", "sat"]


def test_run_duffing_writes_its_csv_contract(tmp_path):
    out = tmp_path / "duffing.csv"
    assert main(["run", "duffing", "--quiet", "--set", "t_sim=12.6",
                 "--out", str(out)]) == 0
    header, data = read_csv(out)
    # the health flags, then the estimated sensor offset (on by default)
    assert header == DUFFING_COLUMNS + ["fault", "offset_hat"]
    assert data.shape[0] == 301
    col = dict(zip(header, data.T))
    assert np.isnan(col["a2_hat"][0]) and col["a2_f"][0] == 0.0
    assert main(["run", "duffing", "--quiet", "--set", "t_sim=12.6", "--set", "offset=0",
                 "--out", str(out)]) == 0
    assert read_csv(out)[0] == DUFFING_COLUMNS + ["fault"]  # offset=0: no offset


@pytest.mark.parametrize(
    "args, message",
    [
        (["run", "duffing", "--estimator", "arx"], r"estimator 'arx' does not apply"),
        (["run", "duffing", "--set", "M=3"], r"M must be an integer >= 4"),
        (["run", "duffing", "--set", "excitation=cubic"],
         r"excitation must be one of 'exact', 'paper'"),
        (["run", "duffing", "--set", "m=1"], r"unknown setting 'm'"),
    ],
    ids=["arx", "M", "excitation", "linear-name"],
)
def test_run_duffing_bad_input(args, message, capsys):
    assert main([*args, "--quiet"]) == 2
    assert re.search(message, capsys.readouterr().err)


def _held_csv(path, t, u, y):
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["t", "u", "y"])
        for row in zip(t, u, y):
            w.writerow([repr(float(v)) for v in row])


@pytest.mark.parametrize(
    "model, rhs, settings, expect",
    [
        ("duffing", ("duffing_rhs", (0.1, 0.01, 2.3, 3.7)), [],
         {"a2_hat": 2.3, "a3_hat": 3.7}),
        ("duffing", ("duffing_rhs", (0.2, 0.02, 1.2, 2.0)), ["D=0.2", "eps=0.02"],
         {"a2_hat": 1.2, "a3_hat": 2.0}),
        ("vanderpol", ("vanderpol_rhs", (0.3,)), [], {"alpha_hat": 0.3}),
        ("linear", ("linear_rhs", (2.0, 0.3, 5.0)), [],
         {"m_hat": 2.0, "d_hat": 0.3, "c_hat": 5.0}),
        ("duffing", ("duffing_rhs", (0.1, 0.01, 2.3, 3.7, 0.05)), ["offset=1"],
         {"a2_hat": 2.3, "a3_hat": 3.7, "p0_hat": 0.05}),
    ],
    ids=["duffing", "duffing-known-D-eps", "vanderpol", "linear", "duffing-offset"],
)
def test_estimate_modulating(tmp_path, model, rhs, settings, expect):
    import reference

    t = np.arange(500) * 0.042
    u = reference.multisine(t, [(0.3, 0.9, 0.0), (0.2, 1.7, 1.0), (0.15, 0.45, 2.0)])
    y = reference.simulate_held(getattr(reference, rhs[0])(*rhs[1]), t, u,
                                [0.8, 0.1])[:, 0]
    data, out = tmp_path / "in.csv", tmp_path / "out.csv"
    _held_csv(data, t, u, y)
    args = ["estimate", model, "--estimator", "modulating", "--data", str(data),
            "--out", str(out)]
    for s in settings:
        args += ["--set", s]
    assert main(args) == 0
    header, est = read_csv(out)
    assert header == ["t", *expect] + (["valid"] if model == "linear" else [])
    for j, (name, truth) in enumerate(expect.items(), start=1):
        np.testing.assert_allclose(est[250:, j], truth, rtol=1e-2, err_msg=name)


def test_estimate_modulating_rejects_unknown_settings(tmp_path, capsys):
    data = tmp_path / "in.csv"
    _held_csv(data, np.arange(300) * 0.1, np.zeros(300), np.zeros(300))
    rc = main(["estimate", "vanderpol", "--data", str(data), "--out",
               str(tmp_path / "o.csv"), "--set", "eps=0.1"])
    assert rc == 2 and "unknown setting 'eps'" in capsys.readouterr().err


@pytest.mark.filterwarnings("ignore:overflow:RuntimeWarning",
                            "ignore:invalid value:RuntimeWarning")
def test_a_diverging_run_fails_with_context_not_a_traceback(capsys):
    # windows of 10 samples cannot identify the Duffing terms: the loop
    # diverges; the CLI reports when, with exit 1 (not bad input)
    rc = main(["run", "duffing", "--quiet", "--set", "M=10", "--set", "t_sim=30",
               "--set", "weights=cosine", "--set", "solver=ls",
               "--set", "offset=0"])  # Table 2's (with the slow offset every
    # such window is a misfit: the loop holds, measured max |u| 0.20)
    err = capsys.readouterr().err
    assert rc == 1 and err.startswith("error: simulation failed between t=")
    assert err.count("\n") == 1


def test_seed_must_be_non_negative(capsys):
    assert main(["run", "linear", "--quiet", "--seed", "-1"]) == 2
    assert "seed must be an integer >= 0; got seed=-1" in capsys.readouterr().err


@pytest.fixture(scope="module")
def recordings(tmp_path_factory):
    import test_identification as ti

    paths = []
    for parts, seed in ((ti.PARTS, 1), (ti.OTHER, 2)):
        t, u, x, sigma = ti.recording(10, parts)
        y = x + sigma * np.random.default_rng(seed).standard_normal(x.size)
        path = tmp_path_factory.mktemp("rec") / "rec.csv"
        with open(path, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["time", "force", "pos"])
            for row in zip(t, u, y):
                w.writerow([repr(float(v)) for v in row])
        paths.append(path)
    return paths


def test_estimate_user_model_batch_with_validation(recordings, tmp_path, capsys):
    out, png = tmp_path / "p.csv", tmp_path / "v.png"
    rc = main(["estimate", "--model", "m*ddx + d*dx + k1*x + k3*x^3 + p0 = u",
               "--data", str(recordings[0]), "--columns", "time,force,pos",
               "--batch", "--validate", str(recordings[1]), "--out", str(out),
               "--plot", str(png)])
    assert rc == 0
    text = capsys.readouterr().out
    assert "simulated on the validation recording" in text
    with open(out) as f:
        rows = {r["name"]: r for r in csv.DictReader(f)}
    assert list(rows) == ["m", "d", "k1", "k3", "p0"]
    np.testing.assert_allclose(float(rows["k3"]["value"]), 0.5, rtol=5e-3)
    assert float(rows["k3"]["stderr"]) > 0
    assert png.stat().st_size > 10_000


def test_estimate_user_model_refined_on_two_recordings(recordings, tmp_path, capsys):
    out = tmp_path / "r.csv"
    rc = main(["estimate", "--model", "m*ddx + d*dx + k1*x + k3*x^3 + p0 = u",
               "--data", str(recordings[0]), "--data", str(recordings[1]),
               "--columns", "time,force,pos", "--refine", "--validate",
               str(recordings[1]), "--validate", str(recordings[0]), "--out", str(out)])
    assert rc == 0
    text = capsys.readouterr().out
    assert "equation-error fit (modulating functions):" in text
    assert "refined by simulation error:" in text and "segments of" in text
    for f in recordings:  # each recording, with both fits' RMS and the gain
        line = next(s for s in text.splitlines()
                    if s.startswith(f"simulated on the validation recording '{f}'"))
        assert "equation-error fit RMS error" in line and "refinement's gain" in line
    with open(out) as f:
        rows = {r["name"]: r for r in csv.DictReader(f)}
    assert list(rows) == ["m", "d", "k1", "k3", "p0"]
    # 40 dB on two recordings: the refined k3 within 0.2 %
    np.testing.assert_allclose(float(rows["k3"]["value"]), 0.5, rtol=2e-3)


def test_estimate_user_model_with_an_input_gain(recordings, capsys):
    rc = main(["estimate", "--model", "2e-3*ddx + d*dx + k1*x + k3*x^3 + p0 = b*u",
               "--data", str(recordings[0]), "--columns", "time,force,pos", "--batch"])
    assert rc == 0
    line = next(s for s in capsys.readouterr().out.splitlines() if s.split()[0] == "b")
    np.testing.assert_allclose(float(line.split()[1]), 2e-3, rtol=5e-3)


def test_estimate_user_model_with_a_known_gain_name(recordings, capsys):
    # u's coefficient c known: the terms are divided by it
    rc = main(["estimate", "--model", "m*ddx + d*dx + k1*x + k3*x^3 + p0 = c*u",
               "--set", "c=2", "--data", str(recordings[0]), "--columns",
               "time,force,pos", "--batch"])
    assert rc == 0
    line = next(s for s in capsys.readouterr().out.splitlines() if s.split()[0] == "m")
    np.testing.assert_allclose(float(line.split()[1]), 2.0, rtol=5e-3)


def test_estimate_user_model_known_coefficients_and_sliding(recordings, tmp_path):
    out = tmp_path / "s.csv"
    rc = main(["estimate", "--model", "m*ddx + D2*dx + k1*x + k3*x^3 + p0 = u",
               "--set", "D2=0.05", "--set", "M=36", "--data", str(recordings[0]),
               "--columns", "time,force,pos", "--out", str(out)])
    assert rc == 0
    header, data = read_csv(out)
    assert header == ["t", "m_hat", "k1_hat", "k3_hat", "p0_hat"]
    # the known d = 0.05 is used: the sliding estimates scatter about the truth
    med = np.nanmedian(data[len(data) // 2:, 1:], axis=0)
    np.testing.assert_allclose(med, [1.0, 1.0, 0.5, 0.1], rtol=0.05)


@pytest.mark.parametrize(
    "args, message",
    [
        (["--model", "m*ddx + d*dx^2 = u"], r"term 'd\*dx\^2' is not supported"),
        (["--model", "m*ddx + = u"], r"error: .*(expected|column)"),
        (["--model", "m*ddx + c*x = u", "--set", "zeta=1"], r"unknown setting 'zeta'"),
        (["linear", "--model", "m*ddx + c*x = u"], r"not both"),
        (["--batch"], r"estimate needs a model"),
        (["linear", "--batch", "--out", "o.csv"], r"--batch goes with --model"),
        (["--model", "m*ddx + c*x = u", "--estimator", "arx"], r"--estimator goes"),
        (["--model", "m*ddx + c*x = u", "--plot", "p.png"], r"add --batch"),
        (["--model", "m*ddx + r*dx + c*x = u"], r"'r' is both a setting"),
        (["--model", "m*ddx + c*x = u", "--batch", "--set", "N_rts=3"],
         r"N_rts and r set the sliding"),
        (["--model", "d*dx + c*x = u", "--batch", "--plot", "p.png", "--columns",
          "time,force,pos"], r"need a model with a ddx term"),
        (["--model", "d*dx + c*x = u", "--refine", "--columns", "time,force,pos"],
         r"--refine, --validate and --plot need a model with a ddx term"),
        (["--model", "m*ddx + d*dx + c*x = b*u"], r"the model must fix the scale: "
         r"with the unknown input gain b"),
        (["--model", "2e-3*ddx + d*dx + c*x = b*u", "--columns", "time,force,pos"],
         r"the sliding estimator needs u's coefficient known"),
        (["--model", "m*ddx + c*x = u", "--batch", "--set", "segment=50"],
         r"segment sets the refinement's segments: add --refine"),
        (["--model", "m*ddx + c*x = u", "--refine", "--set", "segment=8"],
         r"segment must be an integer >= 16; got segment=8"),
        (["--model", "m*ddx + d*dx + c*x = u", "--refine", "--set", "segment=400",
          "--columns", "time,force,pos"], r"at least 5 segments of 400 samples"),
        (["--model", "2*ddx + c*x = M*u", "--set", "M=2"], r"'M' is both a setting"),
        (["linear", "--data", "other.csv", "--out", "o.csv"],
         r"--data is one recording for a built-in model; got 2"),
        (["--model", "m*ddx + c*x = u", "--data", "other.csv"],
         r"2 --data recordings are fitted together by one batch estimate"),
    ],
    ids=["dx2", "malformed", "unknown-set", "both", "no-model", "builtin-batch",
         "estimator", "plot-needs-batch", "name-clash", "nrts-batch", "first-order",
         "refine-first-order", "gain-no-scale", "gain-sliding", "segment-no-refine",
         "segment-short", "segment-long", "gain-name-clash", "builtin-two-data",
         "two-data-sliding"],
)
def test_estimate_user_model_errors(recordings, args, message, capsys):
    rc = main(["estimate", *args, "--data", str(recordings[0])])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and re.search(message, err), err


def test_estimate_user_model_from_mat_without_time(recordings, tmp_path, capsys):
    import scipy.io

    header, data = read_csv(recordings[0])
    col = dict(zip(header, data.T))
    fs = float(1.0 / (col["time"][1] - col["time"][0]))
    mat = tmp_path / "rec.mat"
    scipy.io.savemat(mat, {"F": col["force"][:, None], "X": col["pos"]})
    rc = main(["estimate", "--model", "m*ddx + d*dx + k1*x + k3*x^3 + p0 = u",
               "--data", str(mat), "--columns", "F,X", "--fs", repr(fs), "--batch"])
    assert rc == 0
    assert re.search(r"k3\s+0\.5\d", capsys.readouterr().out)
    rc = main(["estimate", "--model", "m*ddx + c*x = u", "--data", str(mat),
               "--columns", "F,Y", "--fs", repr(fs), "--batch"])
    assert rc == 2 and "lacks variable(s) Y" in capsys.readouterr().err


def test_the_cli_explains_itself(capsys):
    import rtcontrol as rt
    from rtcontrol.cli import ESTIMATOR_HELP

    with pytest.raises(SystemExit) as ex:
        main(["--version"])
    assert ex.value.code == 0 and capsys.readouterr().out == f"rtcontrol {rt.__version__}\n"
    assert main([]) == 0  # a bare rtcontrol: what it does, its commands
    out = capsys.readouterr().out
    for command in ("run", "compare", "analyze", "track", "sweep", "tune", "estimate",
                    "settings"):
        assert f"\n    {command} " in out, command
    with pytest.raises(SystemExit):
        main(["run", "--help"])
    out = capsys.readouterr().out
    for est, line in ESTIMATOR_HELP.items():
        assert f"{est}: {' '.join(line.split()[:2])}" in " ".join(out.split()), est
    assert "example:\n  rtcontrol run linear" in out


@pytest.mark.parametrize("model", ["linear", "duffing", "twomass"])
def test_settings_lists_every_setting_with_default_unit_range_and_meaning(model, capsys):
    import dataclasses

    import rtcontrol as rt
    from rtcontrol._settings import describe

    cls = rt.registry.LOOPS[model].scenario_class
    assert main(["settings", model]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].split() == ["setting", "default", "unit", "allowed", "meaning"]
    names = [f.name for f in dataclasses.fields(cls)]
    assert sorted(line.split()[0] for line in lines[1:]) == sorted(names)
    rows = describe(cls)
    assert all(allowed and meaning for _, _, _, allowed, meaning in rows), [
        r[0] for r in rows if not (r[3] and r[4])]
    for (name, default, unit, allowed, meaning), line in zip(rows, lines[1:]):
        assert line.split()[0] == name and allowed in line and meaning in line


def test_every_declared_range_is_the_one_the_scenario_enforces():
    """Per setting, a value just outside its declared range is refused with a
    message naming the setting (and the declared default is accepted)."""
    import rtcontrol as rt
    from rtcontrol._settings import Integer, Open, Positive

    for cls in (rt.LinearScenario, rt.DuffingScenario, rt.TwoMassScenario):
        cls()  # every default allowed
        for f in dataclasses.fields(cls):
            allowed = f.metadata["allowed"]
            if isinstance(allowed, Positive):
                bad = [0.0, -1.0] + ([allowed.high * 1.01] if allowed.high else [])
            elif isinstance(allowed, Open):
                bad = [allowed.low, allowed.high]
            elif isinstance(allowed, Integer):
                bad = [allowed.low - 1]
            else:
                continue
            for value in bad:
                with pytest.raises((ValueError, TypeError), match=rf"\b{f.name}\b"):
                    cls(**{f.name: value})
