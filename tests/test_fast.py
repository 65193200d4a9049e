"""Fast engine (issue 8): recursive least squares, driver, batches, engines.

Conventions checked here:

- `qr_update` / `qr_solve` (exponentially weighted QR, Givens) give the
  batch solution `weighted_lstsq` over the same rows and weights r**n;
- the ARX block's first estimate (after L samples) is the window solve
  `arx_solve` of Table 1 (the recursion then keeps older rows too);
- `simulate_linear_fast` and `simulate_linear` (python-control) give the
  same signals: u, y to 1e-12, estimates to 1e-9 (the issue's tolerances;
  within one process they are bit-identical, the same kernels run);
- `simulate_batch` returns one `TrackingResult` per (setting, seed),
  settings-major, each equal to the single run;
- without numba (``RTCONTROL_JIT=0``, as in CI) the same code runs
  interpreted; with numba the compiled results equal the interpreted ones.

Runs are short (0.4 ms, 112 samples): the properties do not need more.
"""

import json
import os
import subprocess
import sys

import numpy as np
import pytest
from reference import zoh_response

import rtcontrol as rt
from rtcontrol._jit import HAVE_NUMBA
from rtcontrol.analysis import CSV_COLUMNS
from rtcontrol.estimators._fading import (
    _lapack_extreme_sv,
    fading_weights,
    jacobi_extreme_sv,
    qr_solve,
    qr_update,
    weighted_lstsq,
    window_rows,
)
from rtcontrol.estimators.arx import (
    ArxPlan,
    ArxSettings,
    _physical_estimate,
    arx_regression,
    arx_update,
)
from rtcontrol.fast import resolve_engine, simulate_batch, simulate_linear_fast
from rtcontrol.loops import SimulationError

DT = 3.6e-6
SHORT = rt.LinearScenario(t_sim=0.4e-3)
ESTIMATES = ["m_hat", "d_hat", "c_hat", "m_f", "d_f", "c_f"]


def _recording(n, m=100e-9, d=3e-5, c=30.0, dt=DT, noise=1e-7):
    """Exact ZOH samples under three sinusoids (scipy, independent of rtcontrol)."""
    t = np.arange(n) * dt
    w0 = np.sqrt(c / m)
    u = sum(a * np.sin(f * w0 * t + p)
            for a, f, p in [(1e-3, 0.7, 0.1), (5e-4, 1.3, 1.0), (2e-4, 2.1, 2.0)])
    y = zoh_response(m, d, c, u, dt, (1e-3, 0.0))
    rng = np.random.default_rng(5)  # a little noise: a full-rank, non-exact fit
    return u, y + noise * rng.standard_normal(n)


# ---------------------------------------------------------------------------
# recursive QR vs batch solve
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("r, n", [(0.8, 300), (0.98, 700), (0.995, 2200)],
                         ids=["table1", "N~500", "N~2000"])
def test_recursive_qr_equals_batch_solve(r, n):
    u, y = _recording(n)
    A, b = arx_regression(y, u)
    Rz = np.zeros((4, 5))
    for row in np.column_stack([A, b]):
        qr_update(Rz, np.ascontiguousarray(row), r)
    theta, cond = qr_solve(Rz, A.shape[0])
    ref, cond_ref = weighted_lstsq(A, b, fading_weights(r, A.shape[0]))
    # same rows, same weights r**n: rtol 1e-9 (the bound; both are
    # backward stable, the system's condition number here is 1e3-1e5)
    np.testing.assert_allclose(theta, ref, rtol=1e-9)
    np.testing.assert_allclose(cond, cond_ref, rtol=1e-6)  # Jacobi vs LAPACK SVD


@pytest.mark.parametrize("log_cond", [0, 4, 8, 12])
def test_jacobi_singular_values_equal_lapack(rng, log_cond):
    # compiled runs use Jacobi, interpreted ones LAPACK: same extremes
    Q1, _ = np.linalg.qr(rng.standard_normal((4, 4)))
    Q2, _ = np.linalg.qr(rng.standard_normal((4, 4)))
    S = np.triu(np.linalg.qr(Q1 @ np.diag(np.logspace(0, -log_cond, 4)) @ Q2)[1])
    S /= np.linalg.norm(S, axis=0)  # column-scaled, as qr_solve uses it
    np.testing.assert_allclose(jacobi_extreme_sv(S), _lapack_extreme_sv(S),
                               rtol=1e-12 * 10.0**(log_cond / 2))


def test_qr_solve_flags_rank_deficiency():
    Rz = np.zeros((4, 5))
    for k in range(10):  # third column identically zero
        qr_update(Rz, np.array([1.0, k, 0.0, k * k, 1.0]), 0.9)
    theta, cond = qr_solve(Rz, 10)
    assert np.all(np.isnan(theta)) and cond == np.inf


def test_first_block_estimate_is_the_window_solve():
    L = window_rows(0.8, 2e-5) + 2
    u, y = _recording(L, noise=0.0)  # 50 rows identify (m, d, c) only noise-free
    x = np.zeros(ArxSettings.state_size)
    for k in range(L):
        x = arx_update(x, y[k], u[k], ArxPlan(0.8, DT, False, L))
    out = x[ArxSettings.outputs]  # m, d, c, cond, valid, *_se
    ref = _physical_estimate(y, u, 0.8, DT, "zoh")
    assert out[4] == 1.0 and ref[4] == 1.0
    # same 50 rows, two backward-stable solvers (Givens QR, SVD): they agree
    # to ~cond * eps in the ARX coefficients, and the conversion to (m, d, c)
    # divides by delta dt (d) and omega_0**2 dt**2 (m, c), both small at 100
    # samples per period. Here cond 2.3e4, delta dt 5.4e-4: 4 * 2.3e4 *
    # 2.2e-16 / 5.4e-4 = 3.8e-8 (measured 1.2e-9 with OpenBLAS Haswell
    # kernels, 5e-10 elsewhere: the BLAS decides, not the code)
    m, d, c = 100e-9, 3e-5, 30.0
    amplification = 1 / min(d / (2 * m) * DT, c / m * DT**2)
    rtol = 4 * ref[3] * np.finfo(float).eps * amplification
    np.testing.assert_allclose(out[:3], ref[:3], rtol=rtol)
    np.testing.assert_allclose(out[:3], [100e-9, 3e-5, 30.0], rtol=1e-6)


# ---------------------------------------------------------------------------
# fast engine vs python-control
# ---------------------------------------------------------------------------
def _assert_same_run(a, b):
    for name in ("u", "y", "x", "v", "xhat", "vhat"):
        np.testing.assert_allclose(b[name], a[name], rtol=1e-12, atol=0, err_msg=name)
    for name in ESTIMATES:
        np.testing.assert_allclose(b[name], a[name], rtol=1e-9, atol=0, err_msg=name)
    np.testing.assert_array_equal(b["held"], a["held"])
    assert b.columns() == a.columns() == CSV_COLUMNS + ["fault"]  # the health flags after


@pytest.mark.parametrize("noise, seed", [(0.0, None), (1e-6, 3)],
                         ids=["noise-free", "seeded-noise"])
def test_fast_engine_equals_python_control(noise, seed):
    a = rt.simulate_linear(SHORT, estimator="arx", noise=noise, seed=seed,
                         progress=False)
    b = simulate_linear_fast(SHORT, noise=noise, seed=seed, progress=False)
    _assert_same_run(a, b)
    assert b.response.output_labels == a.response.output_labels
    assert b.response.state_labels == a.response.state_labels
    np.testing.assert_allclose(b.response.states, a.response.states, rtol=1e-9,
                               atol=1e-300)
    assert np.isfinite(b["m_hat"]).sum() > 50  # estimates were compared


def test_fast_engine_equals_python_control_tustin_and_delta_obs():
    sc = SHORT.replace(conversion="tustin", delta_obs=2e4, N_exc=20)
    _assert_same_run(rt.simulate_linear(sc, estimator="arx", progress=False),
                     simulate_linear_fast(sc, progress=False))


def test_fast_engine_csv_equals_python_control(tmp_path):
    a = rt.simulate_linear(SHORT, estimator="arx", noise=1e-7, seed=1,
                         progress=False)
    b = simulate_linear_fast(SHORT, noise=1e-7, seed=1, progress=False)
    a.to_csv(tmp_path / "a.csv")
    b.to_csv(tmp_path / "b.csv")
    assert (tmp_path / "a.csv").read_text() == (tmp_path / "b.csv").read_text()


def test_chunks_do_not_change_the_fast_run():
    a = simulate_linear_fast(SHORT, noise=1e-6, seed=2, chunks=1)
    b = simulate_linear_fast(SHORT, noise=1e-6, seed=2, chunks=9)
    np.testing.assert_array_equal(a.response.outputs, b.response.outputs)


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
def test_fast_engine_reports_a_diverging_run():
    # absurd noise (1e300 m) with the innovation gate off overflows the
    # observer: both engines fail with context; python-control calls the NaN
    # an "algebraic loop". (With the gate, every such sample is lost and the
    # loop runs on its predictions: tests/test_faults.py.)
    wild = SHORT.replace(gate=None)
    with pytest.raises(SimulationError, match="simulation failed between t="):
        rt.simulate_linear(wild, estimator="arx", noise=1e300, seed=0)
    with pytest.raises(SimulationError, match=r"between t=.*non-finite signal at t="):
        simulate_linear_fast(wild, noise=1e300, seed=0)


# ---------------------------------------------------------------------------
# batches
# ---------------------------------------------------------------------------
def test_simulate_batch_equals_single_runs(capsys):
    settings = [{}, {"noise": 1e-6, "N_exc": 25}]
    res = simulate_batch(SHORT, seeds=[1, 2], settings=settings, estimator="arx",
                         progress=True)
    assert len(res) == 4
    err = capsys.readouterr().err
    assert "simulating [" in err and "100.0 %" in err
    for i, st in enumerate(settings):
        for j, seed in enumerate([1, 2]):
            cfg = dict(st)
            noise = cfg.pop("noise", 0.0)
            single = simulate_linear_fast(SHORT.replace(**cfg), noise=noise,
                                          seed=seed)
            got = res[i * 2 + j]
            assert (got.seed, got.noise) == (seed, noise)
            assert got.scenario == SHORT.replace(**cfg)
            np.testing.assert_array_equal(got.response.outputs,
                                          single.response.outputs)
            assert got.response.output_labels == single.response.output_labels


def test_simulate_batch_python_control_engine_gives_the_same():
    fast = simulate_batch(SHORT, seeds=[4], noise=1e-6, estimator="arx",
                          engine="fast")
    ref = simulate_batch(SHORT, seeds=[4], noise=1e-6, estimator="arx",
                         engine="python-control")
    _assert_same_run(ref[0], fast[0])


def test_simulate_batch_rejects_empty_seeds():
    with pytest.raises(ValueError, match="seeds and settings must not be empty"):
        simulate_batch(SHORT, seeds=[])


@pytest.mark.parametrize("engine, model, estimator, expected", [
    ("auto",           "linear",  "arx",        "fast"),
    ("auto",           "linear",  "ekf",        "python-control"),
    ("auto",           "duffing", "modulating", "fast"),
    ("auto",           "duffing", "ekf",        "python-control"),
    ("python-control", "linear",  "arx",        "python-control"),
    ("fast",           "linear",  "arx",        "fast"),
], ids=["auto-arx", "auto-ekf", "auto-duffing", "auto-duffing-ekf", "pc", "fast"])
def test_resolve_engine(engine, model, estimator, expected):
    assert resolve_engine(engine, model, estimator) == expected


def test_resolve_engine_errors():
    with pytest.raises(ValueError, match="engine 'fast' runs the linear loop"):
        resolve_engine("fast", "linear", "ekf")
    with pytest.raises(ValueError, match="engine must be one of"):
        resolve_engine("numba")
    # every weighting family and solver of the modulating estimator is compiled
    for weights in ("cosine", "smooth", "hann"):
        for solver in ("ls", "gls"):
            sc = rt.DuffingScenario(weights=weights, solver=solver)
            assert resolve_engine("auto", "duffing", "modulating", sc) == "fast"


# ---------------------------------------------------------------------------
# interpreted fallback (always) and compiled == interpreted (with numba)
# ---------------------------------------------------------------------------
_CHILD = """
import json, sys
import numpy as np
import rtcontrol as rt
from rtcontrol._jit import HAVE_NUMBA
from rtcontrol.fast import simulate_linear_fast
sc = rt.LinearScenario(t_sim=0.4e-3)
a = rt.simulate_linear(sc, estimator="arx", noise=1e-6, seed=3, progress=False)
b = simulate_linear_fast(sc, noise=1e-6, seed=3, progress=False)
names = ["u", "y", "m_hat", "d_hat", "c_hat", "m_f", "d_f", "c_f"]
json.dump({"numba": HAVE_NUMBA,
           "same": bool(np.array_equal(a.response.outputs, b.response.outputs,
                                       equal_nan=True)),
           "fast": {k: [float(v) for v in b[k]] for k in names}}, sys.stdout)
"""


@pytest.fixture(scope="module")
def interpreted():
    env = dict(os.environ, RTCONTROL_JIT="0")
    out = subprocess.run([sys.executable, "-c", _CHILD], env=env, check=True,
                         capture_output=True, text=True, timeout=300).stdout
    return json.loads(out)


def test_interpreted_fallback_runs_and_equals_python_control(interpreted):
    assert interpreted["numba"] is False  # RTCONTROL_JIT=0 switches numba off
    assert interpreted["same"]  # both engines, same interpreted kernels


def test_compiled_equals_interpreted(interpreted):
    pytest.importorskip("numba")  # in addition to the fallback test above
    if not HAVE_NUMBA:
        pytest.skip("numba installed but switched off by RTCONTROL_JIT=0")
    b = simulate_linear_fast(SHORT, noise=1e-6, seed=3, progress=False)
    for name, values in interpreted["fast"].items():
        tol = 1e-12 if name in ("u", "y") else 1e-9
        np.testing.assert_allclose(b[name], values, rtol=tol, atol=0, err_msg=name)


# ---------------------------------------------------------------------------
# CLI: --engine
# ---------------------------------------------------------------------------
def test_cli_engines_write_the_same_csv(tmp_path):
    from rtcontrol.cli import main

    paths = {}
    for engine in ("python-control", "fast", "auto"):
        paths[engine] = tmp_path / f"{engine}.csv"
        assert main(["run", "linear", "--estimator", "arx", "--quiet", "--engine",
                     engine, "--set",
                     "t_sim=0.4e-3", "--noise", "1e-7", "--seed", "2", "--out",
                     str(paths[engine])]) == 0
    ref = paths["python-control"].read_text()
    assert paths["fast"].read_text() == ref == paths["auto"].read_text()


def test_cli_fast_engine_refuses_other_loops(capsys):
    from rtcontrol.cli import main

    assert main(["run", "linear", "--quiet", "--estimator", "ekf", "--engine",
                 "fast"]) == 2
    assert "engine 'fast' runs the linear loop" in capsys.readouterr().err


# ---------------------------------------------------------------------------
# sliding modulating-function integrals (cosine weights) vs direct ones
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("M, quadrature", [(200, "simpson"), (201, "simpson"),
                                           (200, "trapezoid"), (2000, "simpson")],
                         ids=["table2", "odd-M-3/8-tail", "trapezoid", "M=2000"])
def test_sliding_rows_and_estimates_equal_the_direct_window(M, quadrature):
    from rtcontrol.estimators._sliding import sliding_state_size, sliding_update
    from rtcontrol.estimators.modulating import (
        _sliding,
        modulating_plan,
        modulating_rows,
        modulating_solve,
    )
    from rtcontrol.models import duffing_model

    dt = 0.042 * 200 / M  # the same window length in time
    model = duffing_model()
    plan = modulating_plan(model, dt, M=M, quadrature=quadrature)
    sp = _sliding(plan, model, dt, quadrature)
    n = 3 * M + 7  # three anchors, and samples right before each
    t = np.arange(n) * dt
    rng = np.random.default_rng(8)
    u = (0.3 * np.sin(0.9 * t) + 0.2 * np.sin(1.7 * t + 1)
         + 0.01 * rng.standard_normal(n))
    y = np.sin(t + 0.3) + 0.3 * np.sin(2.1 * t) + 0.01 * rng.standard_normal(n)
    x = np.zeros(sliding_state_size(sp))
    blk = 2 * 3  # n_w rows of (a2, a3 | b)
    checks = set(range(M, n, 37)) | {k for k in range(M, n) if (k - M) % M >= M - 2}
    for k in range(n):
        x = sliding_update(x, y[k], u[k], *sp.args())
        if k not in checks:
            continue
        A, b = modulating_rows(y[k - M:k + 1], u[k - M:k + 1], plan)
        # state tail (sliding_step): rows register, sigma2, cov (2 x 2),
        # outputs (a2, a3, cond, valid, a2_se, a3_se)
        tail = 1 + 4 + 6
        rows = x[-tail - blk:-tail].reshape(2, 3)  # newest window's rows
        ref = np.column_stack([A, b])
        # drift between anchors: a few M eps of the row's size
        np.testing.assert_allclose(rows, ref, rtol=0, atol=1e-9 * np.abs(ref).max())
        if k >= M + 1:
            theta, _ = modulating_solve(y[k - M - 1:k + 1], u[k - M - 1:k + 1], plan)
            np.testing.assert_allclose(x[-6:-4], theta, rtol=1e-9)
            assert x[-3] == 1.0



# ---------------------------------------------------------------------------
# Duffing loop (Table 2) on the fast engine
# ---------------------------------------------------------------------------
DUFF = rt.DuffingScenario.table_2(t_sim=20.0)  # 476 samples: the estimator starts at 202


def _assert_same_duffing(a, b):
    for name in ("u", "y", "x", "v", "xhat", "vhat"):
        np.testing.assert_allclose(b[name], a[name], rtol=1e-12, atol=0, err_msg=name)
    for name in ("a2_hat", "a3_hat", "a2_f", "a3_f"):
        np.testing.assert_allclose(b[name], a[name], rtol=1e-9, atol=0, err_msg=name)
    np.testing.assert_array_equal(b["held"], a["held"])
    assert b.columns() == a.columns()
    assert np.isfinite(b["a2_hat"]).sum() > 200  # estimates were compared


@pytest.mark.parametrize("noise, seed", [(0.0, None), (1e-3, 3)],
                         ids=["noise-free", "seeded-noise"])
def test_duffing_fast_engine_equals_python_control(noise, seed):
    from rtcontrol.fast import simulate_duffing_fast

    a = rt.simulate_duffing(DUFF, noise=noise, seed=seed, progress=False)
    b = simulate_duffing_fast(DUFF, noise=noise, seed=seed, progress=False)
    _assert_same_duffing(a, b)
    assert b.response.state_labels == a.response.state_labels


def test_duffing_batch_and_cli(tmp_path):
    from rtcontrol.cli import main

    res = simulate_batch(DUFF, seeds=[1], settings=[{"excitation": "paper"}],
                         noise=1e-3)
    ref = rt.simulate_duffing(DUFF.replace(excitation="paper"), noise=1e-3, seed=1)
    _assert_same_duffing(ref, res[0])
    out = {}
    for engine in ("python-control", "fast"):
        out[engine] = tmp_path / f"{engine}.csv"
        assert main(["run", "duffing", "--quiet", "--engine", engine, "--set",
                     "t_sim=20", "--set", "weights=cosine", "--set", "solver=ls",
                     "--out", str(out[engine])]) == 0
    assert out["fast"].read_text() == out["python-control"].read_text()


# ---------------------------------------------------------------------------
# both drivers on the paper's tables (issue 14), built from one description
# ---------------------------------------------------------------------------
# Within one process both drivers call the same kernels in the same order
# (interpreted or compiled alike), so every signal is bit-identical; the
# asserted tolerance on u and y is the issue's, 1e-12 of their maximum.

SNR_60 = 1e-3  # 60 dB: noise standard deviation 1e-3 of the amplitude


@pytest.mark.parametrize("estimator", ["oe", "arx", "pll"])
@pytest.mark.parametrize("noise, seed", [(0.0, None), (SNR_60, 7)],
                         ids=["noise-free", "60dB"])
def test_drivers_agree_on_table_1(estimator, noise, seed):
    sc = rt.LinearScenario()
    noise *= sc.amplitude
    a = rt.simulate_run(sc, estimator=estimator, engine="python-control",
                        noise=noise, seed=seed, progress=False)
    b = rt.simulate_run(sc, estimator=estimator, engine="fast", noise=noise,
                        seed=seed, progress=False)
    assert "fast engine" in b.response.title and "fast" not in a.response.title
    for name in ("u", "y"):
        scale = np.max(np.abs(a[name]))
        np.testing.assert_allclose(b[name], a[name], rtol=0, atol=1e-12 * scale,
                                   err_msg=name)
    for name in a.columns()[1:]:
        np.testing.assert_array_equal(b[name], a[name], err_msg=name)
    assert b.response.state_labels == a.response.state_labels
    np.testing.assert_array_equal(b.response.states, a.response.states)
    assert np.mean(a["valid"] == 1) > 0.25  # valid estimates were compared


@pytest.mark.parametrize("noise, seed", [(0.0, None), (SNR_60, 7)],
                         ids=["noise-free", "60dB"])
@pytest.mark.parametrize("scenario", [rt.DuffingScenario.table_2(), rt.DuffingScenario(),
                                      rt.DuffingScenario(weights="smooth", solver="ls", offset=1)],
                         ids=["table-2", "default-hann-gls", "smooth-ls-offset"])
def test_drivers_agree_on_table_2(scenario, noise, seed):
    sc = scenario
    noise *= sc.amplitude
    a = rt.simulate_run(sc, engine="python-control", noise=noise, seed=seed,
                        progress=False)
    b = rt.simulate_run(sc, engine="fast", noise=noise, seed=seed, progress=False)
    for name in a.columns()[1:]:
        np.testing.assert_array_equal(b[name], a[name], err_msg=name)
    assert np.mean(a["valid"] == 1) > 0.5


def test_default_linear_run_is_compiled_and_refusals_name_the_option():
    assert resolve_engine("auto", "linear") == "fast"  # oe, the default
    assert resolve_engine("auto", "linear", "oe", rt.LinearScenario()) == "fast"
    tone = rt.LinearScenario(aux="tone")
    assert resolve_engine("auto", "linear", "oe", tone) == "python-control"
    with pytest.raises(ValueError, match=r"got model='linear', aux='tone'"):
        resolve_engine("fast", "linear", "oe", tone)


def test_compiled_driver_builds_no_python_control_system(monkeypatch):
    import control as ct

    from rtcontrol.fast import simulate_linear_fast

    def refuse(*a, **k):
        raise AssertionError("the compiled driver built a python-control system")

    monkeypatch.setattr(ct, "nlsys", refuse)
    monkeypatch.setattr(ct, "interconnect", refuse)
    monkeypatch.setattr(ct, "summing_junction", refuse)
    r = simulate_linear_fast(SHORT, estimator="oe", progress=False)
    assert r.estimator == "oe" and r.response.states.shape[0] == len(
        r.response.state_labels)
