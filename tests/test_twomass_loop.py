"""The two-mass loop (issue 20): its kernels against closed forms, and the
issue's criteria measured on the loop's CSV signals.

References: the window's model response against `scipy.signal.cont2discrete`
and `dlsim`; the fusion and the information weights against their closed
forms for diagonal problems; the standard errors against an explicit
inverse. The loop criteria (steady state = median over the last fifth of
each segment) on the compiled engine; the runs are shared by the tests that
read them (module fixtures).
"""

import math

import numpy as np
import pytest
import scipy.signal

from rtcontrol.estimators import mimo_oe
from rtcontrol.mimo import TWOMASS_PARAMETERS, mechanical_state_space, twomass_matrices
from rtcontrol.scenarios import TwoMassScenario

TRUE = {"m1": 100e-9, "m2": 120e-9, "c1": 30.0, "c12": 4.0, "c2": 30.0,
        "d1": 3e-5, "d2": 3e-5}
LT = np.log([TRUE[p] for p in TWOMASS_PARAMETERS])
DT = 3.6e-6


# -- kernels ----------------------------------------------------------------

def test_window_response_is_the_zoh_plant_of_cont2discrete():
    A, B, C = mechanical_state_space(*twomass_matrices(**TRUE))
    Phi, Gam, *_ = scipy.signal.cont2discrete((A, B, C, np.zeros((2, 2))), DT, "zoh")
    u = np.random.default_rng(3).normal(size=(200, 2))
    _, y_ref, _ = scipy.signal.dlsim((Phi, Gam, C, np.zeros((2, 2)), DT), u)
    y, O = mimo_oe.window_response(LT, u, DT)
    scale = np.max(np.abs(y_ref))
    # eigen-decomposition of a well-separated 4 x 4 map: rounding ~1e-13
    np.testing.assert_allclose(y, y_ref, rtol=0, atol=1e-10 * scale)
    for k in (0, 1, 57, 199):
        np.testing.assert_allclose(O[2 * k:2 * k + 2], C @ np.linalg.matrix_power(Phi, k),
                                   rtol=0, atol=1e-10)


def test_window_information_keeps_only_what_one_window_determines():
    J = np.diag([1e3, 10.0, 1e-3])  # singular values, sigma 1, width 0.05: 20
    info = mimo_oe.window_information(J, 1.0, 0.05, share=0.5)
    s2 = np.array([1e6, 100.0, 1e-6])
    expected = 0.5 * s2 * s2 / (s2 + 400.0)  # closed form of the docstring
    np.testing.assert_allclose(np.diag(info), expected, rtol=1e-12)
    assert info[0, 0] == pytest.approx(0.5e6, rel=1e-3)  # seen: all of it
    assert info[2, 2] < 1e-14  # unseen: none


def test_fusion_is_the_information_weighted_mean():
    a, b = np.full(7, 0.1), np.full(7, -0.2)
    Ia, Ib = np.diag(np.arange(1.0, 8.0)), np.diag(np.full(7, 3.0))
    lt, info = mimo_oe.fuse(a, Ia, b, Ib)
    w = np.arange(1.0, 8.0)
    # the ridge (1e-12 of the information's trace) moves it by < 1e-11
    np.testing.assert_allclose(lt, (w * 0.1 - 3.0 * 0.2) / (w + 3.0), rtol=0, atol=1e-11)
    np.testing.assert_allclose(info, Ia + Ib)


def test_standard_errors_are_the_explicit_inverse_and_inf_where_blind():
    rng = np.random.default_rng(1)
    J = rng.normal(size=(40, 7))
    info = J.T @ J
    se = mimo_oe.standard_errors(LT, info)
    cov = np.linalg.inv(info)
    np.testing.assert_allclose(se[4:], np.sqrt(np.diag(cov)), rtol=1e-9)
    # a modal quantity: its gradient by finite differences of the closed form
    q = mimo_oe.modal_quantities(LT)
    g = np.array([(np.log(mimo_oe.modal_quantities(LT + h)[0]) - np.log(q[0])) / 1e-7
                  for h in np.eye(7) * 1e-7])
    assert se[0] == pytest.approx(math.sqrt(g @ cov @ g), rel=1e-4)  # one-sided FD
    blind = info.copy()
    blind[:, 3] = blind[3, :] = 0.0  # c12 unseen: it and what depends on it
    se_b = mimo_oe.standard_errors(LT, blind)
    assert np.isinf(se_b[4 + 3]) and np.all(np.isinf(se_b[:4]))
    assert np.isfinite(se_b[4])  # m1 alone is seen


def test_window_update_recovers_a_10_percent_step_on_an_exact_window():
    u = np.random.default_rng(4).normal(size=(300, 2)) * 1e-3
    y, _ = mimo_oe.window_response(LT, u, DT)
    start = LT + np.log([1.1, 1.0, 1.0, 0.8, 1.0, 1.0, 1.0])
    lt, rms, J, cond = mimo_oe.oe_window_update(start, y, u, DT, iters=20)
    # exact data: Levenberg-Marquardt to rounding (measured 1e-12)
    np.testing.assert_allclose(np.exp(lt - LT), 1.0, rtol=0, atol=1e-8)
    assert rms < 1e-12 * np.max(np.abs(y)) and cond < 1e4


def test_the_prior_width_keeps_unseen_directions_at_the_start():
    # a window that excites mode 1 alone (its shape, at its frequency) under
    # 60 dB noise: the fit takes mode 1's frequency from the data and leaves
    # the directions the window does not see (s < noise / width) at the start
    from rtcontrol.mimo import modal_analysis

    M, D, K = twomass_matrices(**TRUE)
    w, _, phi = modal_analysis(M, D, K)
    t = np.arange(300) * DT
    u = np.outer(np.cos(w[0] * t), M @ phi[:, 0]) * 1e-3
    y, _ = mimo_oe.window_response(LT, u, DT)
    sigma = 1e-3 * np.max(np.abs(y))
    y = y + np.random.default_rng(5).normal(size=y.shape) * sigma
    start = LT + np.array([0.04, -0.02, 0.03, 0.06, -0.04, 0.02, -0.03])
    q_start = mimo_oe.modal_quantities(start)[0] / mimo_oe.modal_quantities(LT)[0] - 1
    lt, *_ = mimo_oe.oe_window_update(start, y, u, DT, width=0.05, noise=sigma)
    q = mimo_oe.modal_quantities(lt)[0] / mimo_oe.modal_quantities(LT)[0] - 1
    assert abs(q_start) > 5e-3 and abs(q) < 1e-3  # mode 1's frequency: the data's
    _, S, Vt = np.linalg.svd(mimo_oe.oe_window_jacobian(LT, y, u, DT)[1])
    unseen = S < sigma / 0.05  # the window determines them worse than the width
    assert unseen.any()  # measured: one, at s = 0.13 noise / width
    lt_ls, *_ = mimo_oe.oe_window_update(start, y, u, DT, noise=None)  # no prior
    moved, moved_ls = Vt[unseen] @ (lt - start), Vt[unseen] @ (lt_ls - start)
    # the MAP moves s**2 / (s**2 + (noise / width)**2) of the way: 0.02 here
    # (measured 0.008 against the least-squares 0.14)
    assert np.all(np.abs(moved) < 0.2 * np.abs(moved_ls))


def test_the_estimator_block_records_fits_holds_a_misfit_and_restarts():
    L, N = 40, 10
    st = mimo_oe.MimoOESettings(DT, tuple(TRUE[p] for p in TWOMASS_PARAMETERS), L, N,
                                sigma_ref=1e-6)
    rng = np.random.default_rng(2)
    u = rng.normal(size=(200, 2)) * 1e-3
    theta2 = dict(TRUE, c12=0.8 * TRUE["c12"])
    lt2 = np.log([theta2[p] for p in TWOMASS_PARAMETERS])
    y1, _ = mimo_oe.window_response(LT, u[:100], DT)
    # the plant changes at sample 100, from its state there (exact ZOH)
    A, B, C = mechanical_state_space(*twomass_matrices(**TRUE))
    Phi, Gam, *_ = scipy.signal.cont2discrete((A, B, C, np.zeros((2, 2))), DT, "zoh")
    xs = np.zeros(4)
    for k in range(100):
        xs = Phi @ xs + Gam @ u[k]
    A2, B2, _ = mechanical_state_space(*twomass_matrices(**theta2))
    Phi2, Gam2, *_ = scipy.signal.cont2discrete((A2, B2, C, np.zeros((2, 2))), DT, "zoh")
    y2 = np.empty((100, 2))
    for k in range(100):
        y2[k] = C @ xs
        xs = Phi2 @ xs + Gam2 @ u[100 + k]
    y = np.vstack([y1, y2])
    x = st.initial_state()
    out0 = st.n_memory
    names = mimo_oe.OE_MIMO_OUTPUTS
    log = []
    for k in range(200):
        x = st.update(x, u[k, 0], u[k, 1], y[k, 0], y[k, 1])
        out = dict(zip(names, x[out0:]))
        log.append(out)
        if k == L + 5:  # the window: the last L samples, oldest first
            np.testing.assert_array_equal(x[:4 * L].reshape(L, 4),
                                          np.hstack([u, y])[k - L + 1:k + 1])
    est = lambda k: np.log([log[k][f"{p}_est"] for p in TWOMASS_PARAMETERS])  # noqa: E731
    assert log[L - 2]["fitted"] == 0 and log[50]["fitted"] == 1
    np.testing.assert_allclose(est(99), LT, rtol=0, atol=1e-8)  # exact data
    # windows across the change (y from sample 101 on is the new plant's)
    # are misfits: the estimate stays
    across = [k for k in range(101, 100 + L) if k % N == 0]
    assert across and all(log[k]["consistent"] == 0 for k in across)
    np.testing.assert_array_equal(est(100 + L - 1), est(100))
    # the first clean window restarts it at the new plant
    k = next(k for k in range(100 + L, 200) if log[k]["reset"] == 1)
    assert k <= 100 + L + N
    np.testing.assert_allclose(est(k), lt2, rtol=0, atol=1e-6)


def test_the_estimator_settings_refuse_bad_values():
    s = TwoMassScenario()
    with pytest.raises(ValueError, match=r"^width must be positive"):
        s.replace(width=0.0)
    with pytest.raises(ValueError, match=r"^sigma_ref must be positive"):
        s.replace(sigma_ref=-1.0)
    with pytest.raises(ValueError, match=r"^iters must be an integer"):
        s.replace(iters=0)
    with pytest.raises(ValueError, match=r"^zeta_se_max must be positive"):
        s.replace(zeta_se_max=0.0)
    with pytest.raises(ValueError, match=r"^nominal must give 7 values"):
        mimo_oe.MimoOESettings(DT, (1.0,) * 6, 300, 50)


def test_controller_superposes_the_modes_and_holds_with_the_zoh_correction():
    from rtcontrol.mimo_blocks import ModalControllerSettings

    theta = tuple(TRUE[p] for p in TWOMASS_PARAMETERS)
    q, v = np.array([0.01, 0.015]), np.array([30.0, -50.0])
    both = ModalControllerSettings(DT, (0, 1), 50, 0.02, 1.0, 10.0, 0.43)
    one = [ModalControllerSettings(DT, (i,), 50, 0.02, 1.0, 10.0, 0.43) for i in (0, 1)]
    xb = both.design(q, v, theta, 0.0)
    xs = [c.design(q, v, theta, 0.0) for c in one]
    for t in (0.0, 7 * DT, 49 * DT):
        np.testing.assert_allclose(both.output(xb, t),
                                   one[0].output(xs[0], t) + one[1].output(xs[1], t),
                                   rtol=1e-12)
    # the staircase's fundamental is the designed phasor: each held value is
    # Re{F e^{j Omega (tau + dt/2)}} / sinc(Omega dt / 2)
    F1r, F2r, F1i, F2i, Om = xs[0][:5]
    tau = 7 * DT
    mid = F1r * np.cos(Om * (tau + DT / 2)) - F1i * np.sin(Om * (tau + DT / 2))
    sinc = np.sin(Om * DT / 2) / (Om * DT / 2)
    assert one[0].output(xs[0], tau)[0] == pytest.approx(mid / sinc, rel=1e-12)


# -- the loop ---------------------------------------------------------------

def _run(**kw):
    """A run on the compiled engine (bit-equal to python-control's:
    tests/test_twomass_fast.py)."""
    from rtcontrol import simulate_run

    noise = kw.pop("noise", 0.0)
    seed = kw.pop("seed", None)
    return simulate_run(TwoMassScenario(**kw), engine="fast", noise=noise, seed=seed,
                        progress=False)


@pytest.fixture(scope="module")
def both():
    return _run()


@pytest.fixture(scope="module", params=["1", "2"])
def single(request):
    return request.param, _run(modes=request.param)


def _ss(r, q, suffix):
    """Worst segment's steady-state relative error of quantity q."""
    return max(e[q] for e in r.steady_state_errors(suffix=suffix, names=[q]))


def _periods(r, n=5):
    """n periods of the slower mode (at its lowest frequency in the run)."""
    from rtcontrol.mimo import modal_analysis

    rows = np.unique(np.column_stack([r[p] for p in TWOMASS_PARAMETERS]), axis=0)
    w_slow = min(modal_analysis(*twomass_matrices(*row))[0][0] for row in rows)
    return n * 2 * math.pi / w_slow


def test_noise_free_both_modes_steady_state_and_settling(both):
    r = both
    for n in (1, 2):
        # issue: 1e-6 and 1e-4; measured <= 3e-13 and <= 1e-8
        assert _ss(r, f"w{n}", "_f") < 1e-6
        assert _ss(r, f"zeta{n}", "_f") < 1e-4
        assert _ss(r, f"w{n}", "_hat") < 1e-6
        assert _ss(r, f"zeta{n}", "_hat") < 1e-4
        # inside 1 % within 5 periods of the slower mode, and staying
        # (measured 1.2 ms against 2.0 ms)
        assert max(r.settling_times(0.01, "_f", [f"w{n}", f"zeta{n}"])) <= _periods(r)


def _check_amplitudes(r):
    """Each tracked modal amplitude within 0.9-1.1 of its set point from the
    first window on, but for 5 periods of the slower mode after each step:
    a step changes the modes themselves (measured 0.77 at the m1 step, back
    inside after 1.85 ms)."""
    s = r.scenario
    allow = np.zeros(r.t.size, bool)
    for ts, _ in r.segments()[1:]:
        allow |= (r.t >= ts) & (r.t < ts + _periods(r))
    keep = (np.arange(r.t.size) >= s.L) & ~allow
    for i in s.tracked_modes:
        a = r[f"a{i + 1}"] / s.x0
        assert a[keep].min() >= 0.9 and a[keep].max() <= 1.1  # measured 0.92 ... 1.06
        assert a[allow].min() > 0.7
        assert 0.9 <= a[allow][-1] <= 1.1  # back inside by then


def test_noise_free_both_modes_amplitudes_stay_at_their_set_points(both):
    _check_amplitudes(both)


def test_noise_free_both_modes_identify_the_seven_parameters(both):
    r = both
    for p in TWOMASS_PARAMETERS:
        err = [e[p] for e in r.steady_state_errors(suffix="_hat", names=[p])]
        assert max(err) < 1e-6, (p, err)  # measured <= 5e-8


def test_one_mode_tracked_measures_that_mode_only(single):
    mode, r = single
    n = int(mode)
    other = 3 - n
    assert f"w{other}" not in r.signals and f"w{other}_hat" not in r.signals
    # issue: as with both modes; measured <= 8e-12 and <= 3.3e-6, 1.2 ms
    assert _ss(r, f"w{n}", "_f") < 1e-6
    assert _ss(r, f"zeta{n}", "_f") < 1e-4
    assert max(r.settling_times(0.01, "_f", [f"w{n}", f"zeta{n}"])) <= _periods(r)
    _check_amplitudes(r)
    # the seven parameters need both modes: never reported as measured
    for p in TWOMASS_PARAMETERS:
        assert np.all(np.isnan(r[f"{p}_hat"])), p
    assert 0 < np.mean(r["held"]) < 1  # it holds when the data say nothing


@pytest.mark.parametrize("seed", [1, 2, 3, 4, 5])
def test_60_dB_both_modes(seed):
    s = TwoMassScenario()
    r = _run(noise=1e-3 * s.x0, seed=seed)
    for n in (1, 2):
        # issue: 1e-4 and 2 %; measured <= 3.7e-6 and <= 1.5 % (seed 5, the
        # first segment, which starts in steady state: the 2 % is about 1.4
        # times the worst of five seeds, a statistical margin, not rounding)
        assert _ss(r, f"w{n}", "_f") < 1e-4
        assert _ss(r, f"zeta{n}", "_f") < 0.02
    assert np.all(np.isfinite(r["u1"])) and np.all(np.isfinite(r["u2"]))


def test_the_result_writes_the_issue_columns(both, tmp_path):
    path = tmp_path / "run.csv"
    both.to_csv(path, se=False)
    header = path.read_text().splitlines()[0].split(",")
    P = list(TWOMASS_PARAMETERS)
    assert header == (["t", "u1", "u2", "y1", "y2"]
                      + [f"{q}{n}{s}" for n in (1, 2) for q in ("w", "zeta")
                         for s in ("", "_hat", "_f")]
                      + P + [f"{p}_hat" for p in P] + ["held"])  # the issue's contract
    data = np.loadtxt(path, delimiter=",", skiprows=1)
    assert data.shape == (both.t.size, len(header))


def test_cli_run_twomass(tmp_path):
    from rtcontrol.cli import main

    out = tmp_path / "t.csv"
    assert main(["run", "twomass", "--set", "t_sim=0.002", "--set", "modes=2",
                 "--engine", "python-control", "--quiet", "--out", str(out)]) == 0
    header = out.read_text().splitlines()[0].split(",")
    assert "w2_f" in header and "w1" not in header
    assert main(["run", "twomass", "--set", "modes=3", "--quiet"]) == 2
    fast = tmp_path / "f.csv"
    assert main(["run", "twomass", "--engine", "fast", "--quiet", "--set", "t_sim=0.002",
                 "--set", "modes=2", "--out", str(fast)]) == 0
    assert fast.read_text() == out.read_text()  # the engines agree to the digit


@pytest.mark.parametrize("basis", [False, True])
def test_the_loop_and_numpy_forms_of_the_window_kernels_agree(basis):
    # each kernel exists twice (`rtcontrol.estimators._mimo_fit`): the loops,
    # which numba compiles, and the NumPy forms the interpreted path runs;
    # this process runs one of them everywhere, so they are compared here
    # directly (the loops interpreted). Both sum the same recursions in
    # another order: rounding of a 300-sample complex recursion, 1e-12 of
    # the response's scale
    from rtcontrol._modal import eigen_zoh
    from rtcontrol.estimators import _mimo_fit as F

    u = np.random.default_rng(8).normal(size=(300, 2)) * 1e-3
    _, e, V, Vi, W = eigen_zoh(np.exp(LT), DT)
    y1, O1 = F.responses_loops(e, V, Vi, W, u, basis)
    y2, O2 = F.responses_numpy(e, V, Vi, W, u, basis)
    np.testing.assert_allclose(y1, y2, rtol=0, atol=1e-12 * np.abs(y2).max())
    np.testing.assert_allclose(O1, O2, rtol=0, atol=1e-12 * np.abs(O2).max())
    r = np.random.default_rng(9).normal(size=600) + O2 @ np.array([1.0, -2.0, 0.5, 3.0])
    p1, p2 = F.project_off_loops(O1, r), F.project_off_numpy(O2, r)
    # Gram-Schmidt twice against Householder QR: orthogonal to the columns
    # to rounding, and the same vector
    np.testing.assert_allclose(p1, p2, rtol=0, atol=1e-10 * np.abs(r).max())
    assert np.abs(O2.T @ p1).max() <= 1e-9 * np.abs(O2).max() * np.abs(r).max()
