"""Command-line contract: subcommands, ``--set``, CSV columns, exit code 2."""

import csv
import re
import subprocess
import sys

import numpy as np
import pytest
import scipy.signal

from rtcontrol.cli import main

RUN_COLUMNS = ["t", "u", "y", "x", "v", "xhat", "vhat", "m", "d", "c",
               "m_hat", "d_hat", "c_hat", "m_f", "d_f", "c_f", "held"]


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
    A = np.array([[0, 1], [-c / m, -d / m]])
    B, C, D = np.array([[0], [1 / m]]), np.array([[1.0, 0]]), np.zeros((1, 1))
    sysd = scipy.signal.cont2discrete((A, B, C, D), dt, "zoh")
    _, y, _ = scipy.signal.dlsim(sysd[:4] + (dt,), u, x0=[1e-3, 0.0])
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["t", "u", "y"])
        for row in zip(t, u, y[:, 0]):
            w.writerow([repr(float(v)) for v in row])
    return t, u, y[:, 0]


def test_run_writes_the_csv_contract(tmp_path, capsys):
    out, png = tmp_path / "run.csv", tmp_path / "run.png"
    rc = main(["run", "linear", "--set", "t_sim=0.4e-3", "--noise", "1e-7",
               "--seed", "2", "--out", str(out), "--plot", str(png)])
    assert rc == 0
    header, data = read_csv(out)
    assert header == RUN_COLUMNS
    assert data.shape == (112, len(RUN_COLUMNS))  # round(0.4e-3 / 3.6e-6) + 1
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
        assert main(["run", "linear", "--quiet", "--set", "t_sim=1e-4",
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
    assert main(["estimate", "linear", "--data", str(data), "--out", str(out)]) == 0
    header, est = read_csv(out)
    assert header == ["t", "m_hat", "d_hat", "c_hat"]
    assert np.isnan(est[0, 1])  # no estimate before a full window
    for j, truth in zip((1, 2, 3), (m, d, c)):
        # exact ZOH data: the fit is exact up to rounding amplified by cond
        np.testing.assert_allclose(est[60:, j], truth, rtol=1e-6)


def test_estimate_tustin_setting_reaches_the_estimator(tmp_path):
    data, out = tmp_path / "in.csv", tmp_path / "out.csv"
    zoh_recording(data, 85e-9, 2.2e-5, 33.0)
    assert main(["estimate", "linear", "--data", str(data), "--out", str(out),
                 "--set", "conversion=tustin"]) == 0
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
        ("t,u,y\n" + "".join(f"{i}e-6,0,0\n" for i in range(10)),
         r"at least 52 samples"),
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
