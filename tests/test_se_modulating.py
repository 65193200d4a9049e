"""Standard errors of the modulating-function estimator (Section 4.2, eqs. (7)-(9)).

Conventions pinned here: the estimator's outputs are (theta_hat..., cond,
valid, theta_se...); a standard error that cannot be computed is
SE_UNBOUNDED (never NaN) on a signal, NaN/inf in `estimate_modulating`.

The reference for the reported SE is a Monte Carlo spread on a fixed
open-loop Duffing trajectory (Table 2's D, eps, a2, a3, dt; solve_ivp in
tests/reference.py, independent of rtcontrol) with seeded white sensor
noise sigma = 1e-3 x0 (60 dB): the estimator is not told sigma.
"""

import dataclasses

import control as ct
import numpy as np
import pytest
from reference import duffing_rhs, simulate_held

import rtcontrol as rt
from rtcontrol.estimators._se import SE_UNBOUNDED
from rtcontrol.estimators._sliding import _se_window_loops, _se_window_numpy
from rtcontrol.estimators.modulating import (
    ModulatingSettings,
    _sliding,
    duffing_estimates,
    estimate_modulating,
    modulating_estimator,
    modulating_fit,
    modulating_plan,
    noise_variance,
)
from rtcontrol.models import duffing_model, duffing_offset_model

SCEN = rt.DuffingScenario.table_2(se=1)  # D=0.1, eps=0.01, a2=1, a3=1.5, dt=0.042, x0=1; SEs online
DT, N, K = SCEN.dt, 600, 500  # K: the sample the Monte Carlo looks at
T = np.arange(N) * DT
SIGMA = 1e-3 * SCEN.x0
N_SEEDS = 200
# 200 seeds: the sample SD has a relative standard error 1/sqrt(2 * 199) = 5 %,
# the mean reported SE (spread 9 % per draw) 0.6 %; a 0.8-1.25 band is > 4 of
# those standard errors from 1, and the first-order model's own error at 60 dB
# is far smaller (measured ratios in the parametrize ids' comments below).
BAND = (0.8, 1.25)


@pytest.fixture(scope="module")
def trajectory():
    # resonant drive: x = x0 cos t solves the linear part, so the run starts
    # near its steady state (the nonlinearity shifts it by ~eps)
    u = -2 * SCEN.D * SCEN.x0 * np.sin(T)
    rhs = duffing_rhs(SCEN.D, SCEN.eps, SCEN.a2, SCEN.a3)
    y = simulate_held(rhs, T, u, [SCEN.x0, SCEN.v0])[:, 0]
    return u, y


def _monte_carlo(plan, y, u, convert=None):
    """Estimates and reported SEs at sample K over N_SEEDS noise draws."""
    L = plan.window
    yw0, uw = y[K - L + 1:K + 1], u[K - L + 1:K + 1]
    est, se = [], []
    for seed in range(N_SEEDS):
        yw = yw0 + SIGMA * np.random.default_rng(seed).standard_normal(L)
        theta, cond, cov = modulating_fit(yw, uw, plan)
        if convert is None:
            est.append(theta)
            se.append(np.sqrt(np.diag(cov)))
        else:
            out = convert(theta, cond, cov)
            est.append(out[:2])
            se.append(out[4:6])
    return np.array(est), np.array(se)


@pytest.mark.parametrize(
    "options",
    [dict(),  # Table 2: cosine w1, w2, 'ls'; measured ratios 0.97 (a2), 1.02 (a3)
     dict(weights="hann", n_w=5, solver="gls")],  # measured 0.97, 0.98
    ids=["ls-cosine", "gls-hann"])
def test_reported_se_matches_the_monte_carlo_spread(trajectory, options):
    u, y = trajectory
    plan = modulating_plan(duffing_model(SCEN.D, SCEN.eps), DT, **options)
    est, se = _monte_carlo(plan, y, u)
    ratio = se.mean(axis=0) / est.std(axis=0, ddof=1)
    assert np.all((ratio > BAND[0]) & (ratio < BAND[1])), ratio
    # and the estimates scatter around the truth (bias << spread at 60 dB)
    np.testing.assert_allclose(est.mean(axis=0), [SCEN.a2, SCEN.a3],
                               atol=5 * est.std(axis=0).max() / np.sqrt(N_SEEDS))


@pytest.mark.parametrize("offset, n_w", [(False, 2), (True, 4)],
                         ids=["duffing", "offset"])
def test_sliding_se_equals_the_batch_se(trajectory, offset, n_w):
    # same data, sliding sums vs direct window: the rows differ by ~M eps
    # relative between anchors (tests/test_fast.py: 1e-9), amplified at most by
    # cond (1.2 for Table 2's rows here, 18 with the offset's four w): rtol 1e-7
    # (measured 1.4e-13)
    u, y = trajectory
    yn = y + SIGMA * np.random.default_rng(5).standard_normal(N)
    model = duffing_offset_model() if offset else duffing_model()
    plan = modulating_plan(model, DT, n_w=n_w)
    est = estimate_modulating(model, T, u, yn, n_w=n_w)
    L = plan.window
    checked = 0
    # every 7th sample and the samples around each re-anchor (every M = 200)
    for k in sorted(set(range(L - 1, N, 7)) | {400, 401, 402, 599}):
        theta, _, cov = modulating_fit(yn[k - L + 1:k + 1], u[k - L + 1:k + 1], plan)
        for p, var in zip(model.unknowns, np.diag(cov)):
            np.testing.assert_allclose(est[f"{p}_se"][k], np.sqrt(var), rtol=1e-7)
        checked += 1
    assert checked > 50
    assert np.all(np.isnan(est[f"{model.unknowns[0]}_se"][:L - 1]))  # no estimate yet


def test_duffing_estimates_reads_the_sliding_state(trajectory):
    # the fast engine's reading of the kernel state: the last six entries, as
    # the batch fit gives them (rtol as in test_sliding_se_equals_the_batch_se)
    u, y = trajectory
    yn = y + SIGMA * np.random.default_rng(6).standard_normal(N)
    s2 = ModulatingSettings.from_scenario(SCEN)
    x2 = s2.initial_state()
    np.testing.assert_array_equal(duffing_estimates(x2, False)[4:], SE_UNBOUNDED)
    for k in range(K + 1):
        x2 = rt.estimators._sliding.sliding_update(x2, yn[k], u[k], *s2.args())
    out2 = duffing_estimates(x2, *s2.output_args())
    assert out2.shape == (6,) and out2[3] == 1.0
    plan2 = modulating_plan(s2.model, DT)
    L2 = plan2.window
    theta2, _, cov2 = modulating_fit(yn[K - L2 + 1:K + 1], u[K - L2 + 1:K + 1], plan2)
    np.testing.assert_allclose(out2[:2], theta2, rtol=1e-7)
    np.testing.assert_allclose(out2[4:], np.sqrt(np.diag(cov2)), rtol=1e-7)
    # with the slow offset: its eight outputs, the last entries of its state
    s = dataclasses.replace(s2, offset=True)
    x = s.initial_state()
    x[-8:] = np.arange(8.0)
    np.testing.assert_array_equal(duffing_estimates(x, *s.output_args()), np.arange(8.0))


def test_noise_free_data_give_a_small_se(trajectory):
    # sigma_hat floors at the oscillation's own 4th difference,
    # (omega dt)**4 x0 / sqrt(140) = 2.6e-7 x0: SE ~ 4e-6, far below a2, a3
    u, y = trajectory
    est = estimate_modulating(duffing_model(), T, u, y)
    for p in ("a2", "a3"):
        se, value = est[f"{p}_se"][201:], est[f"{p}_hat"][201:]
        assert np.all(np.isfinite(se)) and np.all(se < 1e-4 * np.abs(value))


@pytest.mark.parametrize("options",
                         [dict(), dict(weights="hann", n_w=5, solver="gls")],
                         ids=["sliding", "window-gls"])
def test_unexcited_window_has_an_unbounded_se_never_nan(options):
    n = 260
    est = modulating_estimator(DT, duffing_model(), **options)
    resp = ct.input_output_response(est, T[:n], np.zeros((2, n)))
    for p in ("a2", "a3"):
        se = resp.outputs[f"{p}_se"]
        np.testing.assert_array_equal(se, SE_UNBOUNDED)  # from sample 0 on
    assert np.all(resp.outputs["valid"] == 0)
    off = estimate_modulating(duffing_model(), T[:n], np.zeros(n), np.zeros(n),
                              **options)
    assert np.all(np.isnan(off["a2_se"]))  # no estimate: NaN as a2_hat


def test_noise_variance_bias_and_spread():
    # (Delta^4 n)**2 / 70 over n = 198 correlated differences: unbiased,
    # relative SD sqrt(2 * sum rho_k**2 / n) = sqrt(2 * 2.627 / 198) = 0.163
    # (rho = 1, -0.8, 0.4, -0.114, 0.014); 4000 draws: mean within 3 of its
    # standard errors (0.163 / sqrt(4000) = 0.26 %), SD within 5 %
    rng = np.random.default_rng(11)
    v = np.array([noise_variance(SIGMA * rng.standard_normal(202))
                  for _ in range(4000)]) / SIGMA**2
    assert abs(v.mean() - 1) < 3 * 0.163 / np.sqrt(4000)  # measured -0.03 %
    assert v.std() == pytest.approx(0.163, rel=0.05)  # measured 0.164
    # it annihilates cubics (rounding only), so a slow oscillation is not noise
    t = np.arange(202) * DT
    assert noise_variance(1 + t - 0.3 * t**2 + 0.02 * t**3) < 1e-20


def test_compiled_and_numpy_se_sums_agree():
    # the two forms of the O(M) part do the same sums in another order
    rng = np.random.default_rng(3)
    plan = modulating_plan(duffing_offset_model(), DT, n_w=4)
    sp = _sliding(plan, plan.model, DT, "simpson")
    yw = np.cos(np.arange(sp.M + sp.N_rts) * DT) + 0.01 * rng.standard_normal(
        sp.M + sp.N_rts)
    cpk, Hw = rng.standard_normal((3, 3)), rng.standard_normal((4, 8))
    args = (yw, sp.M, sp.N_rts, sp.n_w, sp.Kk, cpk, Hw)
    np.testing.assert_allclose(_se_window_loops(*args), _se_window_numpy(*args),
                               rtol=1e-12)


def test_output_layout():
    s = ModulatingSettings.from_scenario(SCEN)
    names = ["a2_hat", "a3_hat", "cond", "valid", "a2_se", "a3_se"]
    assert s.block().output_labels == names
    n_p = len(s.model.unknowns)
    assert s.n_outputs == 2 * n_p + 2
    labels = s.state_labels()
    assert len(labels) == s.state_size
    assert labels[-s.n_outputs - n_p * n_p - 1] == "sigma2"
    assert labels[-s.n_outputs:] == ([f"{p}_hat" for p in s.model.unknowns]
                                     + ["cond", "valid"]
                                     + [f"{p}_se" for p in s.model.unknowns])
    x0 = s.initial_state()
    np.testing.assert_array_equal(x0[-n_p:], SE_UNBOUNDED)
    # with the slow offset: the same six, then offset_hat, offset_se
    so = dataclasses.replace(s, offset=True)
    assert so.block().output_labels == [*names, "offset_hat", "offset_se"]
    assert so.state_labels()[-8:] == so.output_labels() == so.block().output_labels
    assert len(so.state_labels()) == so.state_size == so.initial_state().size
    est = modulating_estimator(DT, duffing_model(), weights="smooth", n_w=5)
    assert est.output_labels == names
