"""The Duffing loop's slow sensor offset (`rtcontrol.estimators._offset_fit`).

References: the plant by solve_ivp (tests/reference.py), the offset and drift
added to its position by hand; the loop's criteria on the paper's Table 2
schedule with the defaults (offset estimation on), against the same run
without it (``offset=0``).
"""

import dataclasses

import numpy as np
import pytest
from reference import duffing_rhs, simulate_held

import rtcontrol as rt
from rtcontrol.estimators._offset_fit import SHRINK, offset_fit_step, shrunk
from rtcontrol.estimators.modulating import ModulatingSettings

SCEN = rt.DuffingScenario()  # the defaults: hann weights, GLS, M = 250, offset on
N = 1200
T = np.arange(N) * SCEN.dt


@pytest.fixture(scope="module")
def trajectory():
    # resonant drive of the linear part; the nonlinearity and its constant
    # part (eps a2 x**2) shift the response by ~eps, which (6) models
    u = -2 * SCEN.D * SCEN.x0 * np.sin(T)
    x = simulate_held(duffing_rhs(SCEN.D, SCEN.eps, SCEN.a2, SCEN.a3), T, u,
                      [SCEN.x0, SCEN.v0])[:, 0]
    return u, x


def _run_block(y, u):
    """The stand-alone block (it subtracts its own offset) over the record."""
    s = ModulatingSettings.from_scenario(SCEN)
    assert s.offset and not s.corrected
    x = s.initial_state()
    out = np.empty((y.size, 8))
    for k in range(y.size):
        offset_fit_step(x, y[k], u[k], s.plan)
        out[k] = x[-8:]
    return dict(zip(s.output_labels(), out.T))


def test_shrinking_is_the_positive_part_rule():
    se = 1e-3
    assert shrunk(0.0, se) == 0.0 and shrunk(1.0, np.inf) == 0.0
    assert shrunk(SHRINK * se * 0.99, se) == 0.0  # not significant: not applied
    for o in (3e-3, -3e-3, 1e-1):  # closed form o (1 - (SHRINK se / o)**2)
        assert shrunk(o, se) == pytest.approx(o * (1 - (SHRINK * se / o) ** 2), rel=1e-15)
    assert shrunk(1.0, 1e-9) == pytest.approx(1.0, abs=1e-15)  # nearly whole


def test_block_recovers_an_offset_noise_free(trajectory):
    # noise-free, 1 % x0: the fixed point is exact, a2 and a3 to the
    # offset-free loop's criterion 1e-4 (measured ~1e-6)
    u, x = trajectory
    est = _run_block(x + 0.01, u)
    k = slice(N - 200, N)
    np.testing.assert_allclose(est["offset_hat"][k], 0.01, rtol=0, atol=1e-6)
    assert np.all(est["valid"][k] == 1)
    np.testing.assert_allclose(est["a2_hat"][k], SCEN.a2, rtol=1e-4)
    np.testing.assert_allclose(est["a3_hat"][k], SCEN.a3, rtol=1e-4)


@pytest.mark.parametrize("offset, drift", [(0.01, 0.0), (-0.05, 0.0), (0.002, 1e-4),
                                           (0.0, -2e-4)],
                         ids=["1%", "-5%", "drift", "drift-only"])
def test_block_recovers_offset_drift_and_parameters_at_80_db(trajectory, offset, drift):
    # noise 1e-4 x0, the level (noise-free, the first-order model of
    # a large offset or of a drift stays a misfit against the window's tiny
    # noise: those windows are not trusted; the 1 % offset is exact, above).
    # Offset within 1e-4, ~4 of its SE 2.7e-5 (measured seeds 1-3 <= 3.9e-5,
    # the drift's lag included); a2 moves by ~2 / (eps A**2) = 200 times an
    # offset error: within 2e-2 (measured <= 8.8e-3); a3 within 5e-3
    # (measured <= 1.4e-3)
    u, x = trajectory
    o = offset + drift * T
    est = _run_block(x + o + 1e-4 * np.random.default_rng(1).standard_normal(N), u)
    k = slice(N - 200, N)
    np.testing.assert_allclose(est["offset_hat"][k], o[k], rtol=0, atol=1e-4)
    assert np.all(est["valid"][k] == 1)
    np.testing.assert_allclose(est["a2_hat"][k], SCEN.a2, rtol=2e-2)
    np.testing.assert_allclose(est["a3_hat"][k], SCEN.a3, rtol=5e-3)


def test_an_insignificant_offset_is_not_applied(trajectory):
    # 60 dB, no offset: the slow estimate stays within its standard error most
    # of the time, so the applied offset is mostly exactly zero
    u, x = trajectory
    y = x + 1e-3 * np.random.default_rng(4).standard_normal(N)
    est = _run_block(y, u)
    after = est["offset_se"] < 1  # after the first update
    assert after.sum() > N / 2
    assert np.mean(est["offset_hat"][after] == 0) > 0.8


def _worst(r):
    errs = r.steady_state_errors(r.scenario.steady_window, "_f")
    return max(e["a2"] for e in errs), max(e["a3"] for e in errs)


@pytest.mark.parametrize("seed", [1, 2])
def test_offset_and_drift_at_80_db_cost_nothing(seed):
    # the criteria at noise 1e-4: a2, a3 within 2 %, max |u| within
    # 1.5x the clean run's (measured seeds 1-5: a2 <= 0.95 %, a3 <= 0.11 %,
    # max |u| 1.00x); without the estimation no estimate is ever trusted
    clean = rt.simulate_run(SCEN, noise=1e-4, seed=seed)
    u_clean = np.max(np.abs(clean["u"]))
    for fault in ({"y_offset": 0.01}, {"y_drift": 1e-4}):
        r = rt.simulate_run(SCEN.replace(**fault), noise=1e-4, seed=seed)
        a2, a3 = _worst(r)
        assert a2 <= 0.02 and a3 <= 0.02, (fault, a2, a3)
        assert np.max(np.abs(r["u"])) <= 1.5 * u_clean
        assert np.all(np.isfinite(r["u"]))
    off = rt.simulate_run(SCEN.replace(y_offset=0.01, offset=0), noise=1e-4, seed=seed)
    assert np.all(off["held"] == 1)  # never trusted: the fits see the offset


@pytest.mark.parametrize("seed", [1, 2])
def test_the_default_costs_nothing_without_an_offset_at_60_db(seed):
    # 60 dB without any offset: the shrunk offset is mostly not applied, so the
    # worst-segment errors are those of offset=0 to within a tenth of a per
    # cent (measured seeds 6-25: median a2 1.01 % / a3 0.51 % for both)
    a = _worst(rt.simulate_run(SCEN, noise=1e-3, seed=seed))
    b = _worst(rt.simulate_run(SCEN.replace(offset=0), noise=1e-3, seed=seed))
    assert a[0] <= b[0] + 1e-3 and a[1] <= b[1] + 1e-3, (a, b)


def test_offset_estimation_is_in_the_result_and_its_csv(tmp_path):
    r = rt.simulate_run(SCEN.replace(t_sim=33.6, y_offset=0.01), noise=1e-4, seed=1)
    assert r.offset_estimated
    cols = r.columns(se=True)
    assert cols[cols.index("sat") + 1:][:2] == ["fault", "offset_hat"]
    assert cols[-1] == "offset_se"
    assert "offset_hat" not in rt.simulate_run(SCEN.replace(t_sim=33.6, offset=0)).columns()
    np.testing.assert_allclose(r["offset_hat"][-100:], 0.01, atol=1e-4)


def test_table_2_keeps_the_papers_estimator():
    s = rt.DuffingScenario.table_2()
    assert s.offset == 0
    est = dataclasses.replace(ModulatingSettings.from_scenario(s))
    assert est.sliding_kernel


@pytest.mark.parametrize("seed", [1, 2])
def test_lost_samples_do_not_walk_the_offset(seed):
    # 5 % lost samples at 60 dB (the observer's predictions fill them): the
    # worst-segment error within 1.5x the fault-free run's (docs/faults.md),
    # and no offset applied where there is none (an insignificant drift is
    # not extrapolated: seed 2 once walked the offset to -1.2e-3, a2 6.5 %)
    clean = max(_worst(rt.simulate_run(SCEN, noise=1e-3, seed=seed)))
    r = rt.simulate_run(SCEN.replace(y_dropout=0.05), noise=1e-3, seed=seed)
    assert max(_worst(r)) <= 1.5 * clean
    assert np.max(np.abs(r["offset_hat"])) < 5e-4
