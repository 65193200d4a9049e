"""Standard errors of the linear loop's estimators (issue 18, item 1 and 3).

References derived independently of the code under test: Monte Carlo over
seeded noise (the spread of the estimates), the Cramér–Rao bound of the
noise-free window (`rtcontrol.bounds.crlb_window`), sampling from the EKF's
own Gaussian, a simulated exponential smoother. The modulating-function
estimator's: tests/test_se_modulating.py.
"""

from __future__ import annotations

import csv
import math

import matplotlib
import numpy as np
import pytest

import rtcontrol as rt
from rtcontrol.baselines import ekf_se, linear_ekf_model
from rtcontrol.bounds import crlb_window
from rtcontrol.cli import main
from rtcontrol.estimators._se import SE_UNBOUNDED, bounded_se, read_se
from rtcontrol.estimators.arx import arx_from_physical, estimate_linear
from rtcontrol.estimators._oe_fit import FitStep, fit_work, gauss_newton
from rtcontrol.estimators.output_error import (
    FD_STEP,
    MC_COND,
    advance_loops,
    advance_numpy,
    noise_maps_loops,
    noise_maps_numpy,
    oe_step,
)
from rtcontrol.fast import simulate_run
from rtcontrol.scenarios import DuffingScenario, LinearScenario

matplotlib.use("Agg")

S = LinearScenario()
M, D, C, DT = S.m, S.d, S.c, S.dt
W0 = math.sqrt(C / M)


def test_the_signal_convention_of_an_unbounded_error():
    assert bounded_se(math.inf) == SE_UNBOUNDED and bounded_se(math.nan) == SE_UNBOUNDED
    assert bounded_se(-2.0) == 2.0 and bounded_se(3e-9) == 3e-9
    np.testing.assert_array_equal(read_se([1.0, SE_UNBOUNDED]), [1.0, np.inf])
    assert 0.0 * SE_UNBOUNDED == 0.0  # harmless on python-control's connection map


# -- the tracker's noise sensitivity ---------------------------------------------

@pytest.mark.parametrize("advance", [advance_loops, advance_numpy],
                         ids=["loops", "numpy"])
def test_propagated_covariance_is_that_of_the_composed_steps(advance):
    # the tracker's iterate after K damped steps is linear in the noise of
    # every sample it saw: compose the steps' maps directly over the whole
    # record (G, 3 x all samples) and compare with what the state keeps (H
    # over the sliding window, the samples gone as a 3 x 3 covariance).
    # Exact arithmetic up to rounding: rtol 1e-10 (products of ~40 3 x 3
    # maps of norm ~1)
    Lb, K = 6, 40
    rng = np.random.default_rng(8)
    maps = np.zeros((3, 3, Lb))
    H, gone = np.zeros((3, Lb)), np.zeros((3, 3))
    G = np.zeros((3, K + Lb))
    for k in range(K):
        maps[:] = 0.0
        maps[0, :, :3] = np.eye(3) - 0.3 * rng.random((3, 3))  # M
        maps[1] = rng.normal(size=(3, Lb))  # P over the window
        maps[2] = rng.normal(size=(3, Lb))  # the undamped pseudo-inverse
        C = advance(H, gone, maps, k > 0)
        if k == 0:
            G[:, :Lb] = maps[2]
        else:
            G = maps[0, :, :3] @ G
            G[:, k:k + Lb] += maps[1]
    np.testing.assert_allclose(H @ H.T + gone, G @ G.T, rtol=1e-10)
    np.testing.assert_allclose(C, G @ G.T, rtol=1e-10)


def _window(n=300, noise=0.0, seed=0):
    """A driven window of Table 1's oscillator at two frequencies (exact ZOH)."""
    from rtcontrol.sampling import oscillator_zoh

    Phi, Gamma = oscillator_zoh(M, D, C, DT)
    t = np.arange(n) * DT
    u = D * W0 * S.x0 * (np.cos(W0 * t) + 0.5 * np.cos(1.3 * W0 * t))
    x, y = np.array([S.x0, 0.0]), np.empty(n)
    for k in range(n):
        y[k] = x[0]
        x = Phi @ x + np.ravel(Gamma) * u[k]
    return y + np.random.default_rng(seed).normal(0, noise, n), u


def test_noise_maps_are_the_linearised_gauss_newton_step():
    # the maps against finite differences of the step itself (`oe_step`), at
    # the truth on noise-free data (residual 0, so the step's derivative is
    # the Gauss-Newton one, I - P J, exactly to first order): the iterate's
    # error e -> M e, the noise w -> -P w (the residual is y - model).
    # Differences of 1e-5 (ln units) and 1e-9 x0 against the FD Jacobian's
    # own step 1e-6: agreement to ~1e-3 relative
    y, u = _window()
    n, mu = y.size, 1e-3
    lt = np.log([M, D, C])
    work = fit_work(n)
    step = FitStep(DT, False, np.full(3, -50.0), np.full(3, 50.0), FD_STEP, 10.0)
    _, _, _, _, V, s, scale = gauss_newton(lt, y, u, 0, n, mu, step, work)
    Js = work.Js
    maps = np.zeros((3, 3, n))
    assert not noise_maps_numpy(Js, V, s, scale, mu, 0, n, maps, True)
    maps_loops = np.zeros((3, 3, n))
    noise_maps_loops(Js, V, s, scale, mu, 0, n, maps_loops, True)
    np.testing.assert_allclose(maps_loops, maps, rtol=1e-9, atol=1e-12 * np.abs(maps).max())
    base = oe_step(lt, y, u, DT, mu=mu)[0]
    for i in range(3):
        de = np.zeros(3)
        de[i] = 1e-5
        moved = oe_step(lt + de, y, u, DT, mu=mu)[0] - base
        np.testing.assert_allclose(moved, maps[0, :, :3] @ de, rtol=2e-3,
                                   atol=2e-3 * 1e-5)
    dw = np.random.default_rng(1).normal(0, 1e-9 * S.x0, n)
    moved = oe_step(lt, y + dw, u, DT, mu=mu)[0] - base
    np.testing.assert_allclose(moved, -maps[1] @ dw, rtol=2e-3,
                               atol=2e-3 * np.abs(maps[1] @ dw).max())


# -- ARX ------------------------------------------------------------------------

def _arx_process(e, u, y0, y1):
    """y of the ARX equation (4a) driven by u with white equation error e,
    from y0, y1."""
    a1, a0, b2, b1 = arx_from_physical(M, D, C, DT)
    y = np.empty(u.size)
    y[0], y[1] = y0, y1
    for k in range(2, u.size):
        y[k] = (b2 * u[k - 2] + b1 * u[k - 1] + e[k] - y[k - 2] - a1 * y[k - 1]) / a0
    return y


def test_arx_standard_errors_match_the_spread_under_white_equation_error():
    # the model least squares assumes (white equation error): the reported
    # SE at the last sample against the spread of 150 seeded estimates (the
    # spread itself is known to ~6 %, 1 sigma, so 0.8-1.25 is ~4 sigma)
    n = 500
    t = np.arange(n) * DT
    u = D * W0 * S.x0 * (np.cos(W0 * t) + 0.5 * np.cos(1.7 * W0 * t))
    rng = np.random.default_rng(11)
    est = []
    for _ in range(150):
        y = _arx_process(rng.normal(0, 1e-12, n), u, S.x0, S.x0 * math.cos(W0 * DT))
        r = estimate_linear(t, u, y)
        est.append([r[k][-1] for k in ("m_hat", "d_hat", "c_hat", "m_se", "d_se",
                                       "c_se", "w0_se")])
    v = np.array(est)
    w0 = np.sqrt(v[:, 2] / v[:, 0])
    for hat, se in ((v[:, 0], v[:, 3]), (v[:, 1], v[:, 4]), (v[:, 2], v[:, 5]),
                    (w0, v[:, 6])):
        assert 0.8 <= np.mean(se) / np.std(hat, ddof=1) <= 1.25


# -- EKF ------------------------------------------------------------------------

def test_ekf_standard_errors_are_the_delta_method_of_its_covariance():
    model = linear_ekf_model(M, D, C)
    theta = np.asarray(model.theta_scale)
    z = np.r_[1e-3, 0.0, theta]
    P = np.diag([1e-12, 1e-6, *((1e-3 * theta) ** 2)])  # 0.1 %: linear regime
    se = ekf_se(model, z, P)
    # reference: sample theta from the filter's own Gaussian, map it through
    # the reported quantities; 40000 samples know a spread to 0.35 %
    rng = np.random.default_rng(5)
    samples = theta + rng.normal(size=(40_000, 3)) * (1e-3 * theta)
    w2, g, b = samples.T
    spread = [np.std(1 / b), np.std(g / b), np.std(w2 / b), np.std(np.sqrt(w2))]
    np.testing.assert_allclose(se, spread, rtol=0.02)  # + O(0.1 %) curvature
    assert model.se_names == ("m", "d", "c", "w0")


# -- output error in the loop -------------------------------------------------------

@pytest.fixture(scope="module")
def oe_60db():
    # one segment of 2500 samples (the steps' fractions of t_sim beyond 1)
    sc = LinearScenario(t_sim=0.009, m_step=(2.0, M), d_step=(2.0, D), c_step=(2.0, C))
    return sc, simulate_run(sc), simulate_run(sc, noise=2e-5, seed=6)


@pytest.mark.parametrize("noise, seed", [(2e-7, 7), (2e-6, 6), (2e-5, 6), (2e-5, 7)])
def test_oe_errors_of_omega_0_and_d_are_the_cramer_rao_bound(oe_60db, noise, seed):
    # in steady resonance the tracker's errors of omega_0 and d against the
    # bound of its window at the truth from the noise-free run, 120 to 60 dB
    # (measured 0.92-1.04; 0.8-1.25 covers the noise floor's own estimate,
    # ~5 %, and the evaluation at the estimate instead of the truth). At 46
    # dB and below (1e-4) d's ranges 0.6-1.5: the estimate is far enough
    # from the truth for the linearisation to matter (not tested)
    sc, ref, _ = oe_60db
    res = simulate_run(sc, noise=noise, seed=seed)
    n = sc.oe_window
    for k in (ref.t.size - 1 - n, ref.t.size - 1):
        sl = slice(k - n + 1, k + 1)
        # the window fit eliminates a sensor offset (the default `offset`)
        bound = crlb_window(ref["x"][sl], ref["u"][sl], DT, M, D, C, noise,
                            offset=bool(sc.offset))
        assert res["valid"][k] == 1
        assert 0.8 <= res["w0_se"][k] / (W0 * bound["w0"]) <= 1.25
        assert 0.8 <= res["d_se"][k] / (D * bound["d"]) <= 1.25


def test_oe_errors_of_m_and_c_say_they_are_not_identified(oe_60db):
    # Section 5.1: in steady resonance at one frequency only omega_0 and d
    # are identified; cond says so, and so do the errors of m and c
    _, _, res = oe_60db
    tail = slice(res.t.size // 2, None)
    cond = res["cond"][tail]
    rel_m = res["m_se"][tail] / res["m_hat"][tail]
    rel_w0 = res["w0_se"][tail] / res.quantity("w0", "_hat")[tail]
    weak = cond > MC_COND
    assert weak.mean() > 0.9
    # m and c: percents, two orders of magnitude above omega_0's (which the
    # window identifies): the direction is held at its last identified error
    assert np.all(rel_m[weak] > 0.01) and np.all(rel_m[weak] > 100 * rel_w0[weak])
    assert np.all(rel_w0[weak] < 1e-4)  # omega_0: ~1.5e-5
    np.testing.assert_allclose(res["c_se"][tail] / res["c_hat"][tail], rel_m,
                               rtol=0.05)  # the same direction (m, c together)


def test_errors_are_nan_where_the_estimate_is(oe_60db):
    _, _, res = oe_60db
    invalid = res.response.y[res.response.output_labels.index("valid")] == 0
    assert invalid[0] and invalid.sum() > 0
    for q in ("m", "d", "c", "w0"):
        se = res[f"{q}_se"]
        assert np.all(np.isnan(se[invalid]))
        assert np.all(se[~invalid] > 0)


@pytest.mark.parametrize("estimator", ["oe", "arx"])
def test_noise_free_errors_are_far_below_the_estimates(estimator):
    sc = LinearScenario(t_sim=0.004, m_step=(2.0, M), d_step=(2.0, D), c_step=(2.0, C),
                        se=1)
    res = simulate_run(sc, estimator=estimator)
    k = res.t.size - 1
    assert res["valid"][k] == 1
    assert res["w0_se"][k] < 1e-6 * res.quantity("w0", "_hat")[k]
    assert res["d_se"][k] < 1e-4 * res["d_hat"][k]


@pytest.mark.parametrize("scenario, estimator", [
    (LinearScenario(t_sim=0.004), "arx"), (rt.DuffingScenario.table_2(t_sim=30.0), "modulating")],
    ids=["arx", "sliding"])
def test_online_errors_cost_nothing_unless_asked(scenario, estimator):
    """The ARX fit and the sliding modulating kernel compute their standard
    errors only where asked (``se=1``, or ``se_max`` reads them): the
    estimates are the same, bit for bit, and the errors read inf without."""
    plain = simulate_run(scenario, estimator=estimator, noise=1e-4 * scenario.amplitude,
                         seed=2)
    asked = simulate_run(scenario.replace(se=1), estimator=estimator,
                         noise=1e-4 * scenario.amplitude, seed=2)
    names = scenario.parameters
    for q in names:
        np.testing.assert_array_equal(plain[f"{q}_hat"], asked[f"{q}_hat"])
        np.testing.assert_array_equal(plain[f"{q}_f"], asked[f"{q}_f"])
        valid = asked["valid"] == 1
        assert np.all(np.isinf(plain[f"{q}_se"][valid]))
        assert np.all(np.isfinite(asked[f"{q}_se"][valid])) and valid.sum() > 50
    assert scenario.replace(se_max=1.0).online_se and not scenario.online_se


# -- safety logic reads the error bar --------------------------------------------

def test_se_max_holds_an_estimate_with_a_wide_error_bar():
    base = LinearScenario(t_sim=0.004)
    free = simulate_run(base, noise=2e-5, seed=1)
    wide = simulate_run(LinearScenario(t_sim=0.004, se_max=1.0), noise=2e-5, seed=1)
    # a bar no estimate exceeds: the run is the run without the test
    np.testing.assert_array_equal(wide["m_f"], free["m_f"])
    # a bar every estimate exceeds (omega_0 ~1e-5, d ~2e-3 relative): nothing
    # is trusted, the nominal values are held
    tight = simulate_run(LinearScenario(t_sim=0.004, se_max=1e-9), noise=2e-5, seed=1)
    assert np.all(tight["m_f"] == base.nominal["m"])
    assert np.all(tight["held"][base.N_energy + 2:] == 1)
    # between: d's error bar (~2e-3) fails 1e-3, omega_0's passes
    mid = simulate_run(LinearScenario(t_sim=0.004, se_max=1e-3), noise=2e-5, seed=1)
    assert mid["held"].mean() > free["held"].mean()


def test_se_max_acts_the_same_in_both_drivers():
    sc = LinearScenario(t_sim=0.0015, se_max=3e-3)
    fast = simulate_run(sc, noise=2e-5, seed=2, engine="fast")
    pc = simulate_run(sc, noise=2e-5, seed=2, engine="python-control")
    np.testing.assert_array_equal(fast["held"], pc["held"])
    np.testing.assert_allclose(fast["m_f"], pc["m_f"], rtol=1e-9)  # rounding only


@pytest.mark.parametrize("cls", [LinearScenario, DuffingScenario])
@pytest.mark.parametrize("value", [0.0, -1.0, math.nan])
def test_se_max_must_be_positive(cls, value):
    with pytest.raises(ValueError, match=r"se_max must be .*se_max="):
        cls(se_max=value)


# -- the CSV contract and the plot ---------------------------------------------------

def _header(path):
    with open(path, newline="") as f:
        return next(csv.reader(f))


def test_run_se_adds_the_errors_as_last_columns(tmp_path):
    plain, with_se = tmp_path / "a.csv", tmp_path / "b.csv"
    args = ["run", "linear", "--quiet", "--set", "t_sim=4e-4"]
    assert main([*args, "--out", str(plain)]) == 0
    assert main([*args, "--se", "--out", str(with_se)]) == 0
    # the contract unchanged; the default estimates a sensor offset: its column after
    assert _header(plain) == [*rt.analysis.CSV_COLUMNS, "fault", "offset_hat"]
    assert _header(with_se) == [*rt.analysis.CSV_COLUMNS, "fault", "offset_hat", "m_se", "d_se",
                                "c_se", "w0_se", "offset_se"]
    off = tmp_path / "d.csv"
    assert main([*args, "--se", "--set", "offset=0", "--out", str(off)]) == 0
    assert _header(off) == [*rt.analysis.CSV_COLUMNS, "fault", "m_se", "d_se", "c_se",
                            "w0_se"]
    duffing = tmp_path / "c.csv"
    assert main(["run", "duffing", "--quiet", "--set", "t_sim=20", "--se",
                 "--out", str(duffing)]) == 0
    assert _header(duffing)[-3:] == ["a2_se", "a3_se", "offset_se"]


@pytest.mark.parametrize("estimator", ["oe", "arx"])
def test_estimate_se_adds_the_errors_after_valid(tmp_path, estimator):
    data, out = tmp_path / "in.csv", tmp_path / "out.csv"
    res = simulate_run(LinearScenario(t_sim=0.002), noise=2e-5, seed=3)
    with open(data, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["t", "u", "y"])
        w.writerows(zip(res.t, res["u"], res["y"]))
    assert main(["estimate", "linear", "--estimator", estimator, "--data", str(data),
                 "--se", "--out", str(out)]) == 0
    assert _header(out) == ["t", "m_hat", "d_hat", "c_hat", "valid", "m_se", "d_se",
                            "c_se", "w0_se"]


def test_plot_parameters_shows_the_two_se_band(oe_60db):
    from matplotlib.collections import PolyCollection

    _, _, res = oe_60db
    axes = rt.plotting.plot_parameters(res, band=True).axes[:, 0]
    assert all(any(isinstance(c, PolyCollection) for c in ax.collections)
               for ax in axes)
