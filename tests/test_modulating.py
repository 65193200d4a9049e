"""Modulating-function estimator (Section 4.2) for general models.

References are independent of the code under test: data from solve_ivp
(DOP853, rtol 1e-12) with the input held over each sample (tests/reference.py),
integrals from scipy.integrate.quad, polynomials integrated by hand.
"""

import control as ct
import numpy as np
import pytest
import scipy.integrate
from reference import duffing_rhs, linear_rhs, multisine, simulate_held, vanderpol_rhs

from rtcontrol.estimators._fading import weighted_lstsq
from rtcontrol.estimators.modulating import (
    cosine_weights,
    estimate_modulating,
    gls_lstsq,
    hann_weights,
    modulating_covariance,
    modulating_estimator,
    modulating_plan,
    modulating_rows,
    modulating_solve,
    quadrature_weights,
    row_noise_gain,
)
from rtcontrol.models import Model, Term, duffing_model, linear_model, vanderpol_model

DT, N = 0.042, 700
T = np.arange(N) * DT


@pytest.fixture(scope="module")
def duffing_data():
    # a2, a3 deliberately not Table 2 values; a smooth multisine held per sample
    u = multisine(T, [(0.3, 0.9, 0.0), (0.2, 1.7, 1.0), (0.15, 0.45, 2.0)])
    y = simulate_held(duffing_rhs(0.1, 0.01, 2.3, 3.7), T, u, [0.8, 0.1])[:, 0]
    return u, y


@pytest.mark.parametrize("n_points", [9, 10, 201, 202], ids=["even-8", "odd-9",
                                                               "even-200", "odd-201"])
def test_quadrature_is_exact_for_cubics(n_points):
    h = 0.1
    x = np.arange(n_points) * h
    q = quadrature_weights(n_points, h, "simpson")
    f = 1 + 2 * x - 3 * x**2 + 0.5 * x**3
    L = x[-1]
    exact = L + L**2 - L**3 + 0.125 * L**4
    # Simpson 1/3 and 3/8 are exact for cubics: rounding only
    np.testing.assert_allclose(q @ f, exact, rtol=1e-12)


def test_trapezoid_is_only_exact_for_lines():
    x = np.linspace(0, 1, 11)
    q = quadrature_weights(11, 0.1, "trapezoid")
    np.testing.assert_allclose(q @ (2 + 3 * x), 3.5, rtol=1e-13)
    assert abs(q @ x**2 - 1 / 3) > 1e-3


def test_weighting_functions_satisfy_8_on_a_window_of_M_intervals():
    M, dt = 200, DT
    W, _ = cosine_weights(M, dt, 2)
    # (8a), (8b) at both ends of [t_e - M dt, t_e]
    np.testing.assert_allclose(W[:, :2, 0], 0, atol=1e-12)
    np.testing.assert_allclose(W[:, :2, -1], 0, atol=1e-12)
    # the printed window [t_{k-M+1}, t_k] starts one sample later: w is not 0
    # there, so the boundary terms of the integration by parts do not vanish
    assert np.all(np.abs(W[:, 0, 1]) > 1e-4)


def test_weighting_function_derivatives_and_interval_integrals():
    M, dt = 40, 0.05
    W, Wu = cosine_weights(M, dt, 2)
    Tw = M * dt
    for i in (1, 2):
        w = lambda tau: np.cos(2 * np.pi * i * tau / Tw) - 1  # noqa: E731
        tau = (np.arange(M + 1) - M) * dt
        np.testing.assert_allclose(W[i - 1, 0], w(tau), atol=1e-14)
        h = 1e-5  # central differences: error ~ h**2 * w''' ~ 1e-9
        np.testing.assert_allclose(W[i - 1, 1], (w(tau + h) - w(tau - h)) / (2 * h),
                                   atol=1e-7)
        np.testing.assert_allclose(W[i - 1, 2],
                                   (w(tau + h) - 2 * w(tau) + w(tau - h)) / h**2,
                                   atol=1e-3)
        quad = [scipy.integrate.quad(w, a, b)[0] for a, b in zip(tau[:-1], tau[1:])]
        np.testing.assert_allclose(Wu[i - 1], quad, rtol=1e-10, atol=1e-15)


def test_duffing_offline_recovers_untuned_parameters(duffing_data):
    u, y = duffing_data
    est = estimate_modulating(duffing_model(), T, u, y)
    assert np.all(np.isnan(est["a2_hat"][:201]))  # M + N_rts = 202 samples needed
    # issue: within 1e-3 on data we did not tune on
    np.testing.assert_allclose(est["a2_hat"][201:], 2.3, rtol=1e-3)
    np.testing.assert_allclose(est["a3_hat"][201:], 3.7, rtol=1e-3)


def test_trapezoid_quadrature_sets_a_far_higher_error_floor(duffing_data):
    u, y = duffing_data
    simpson = estimate_modulating(duffing_model(), T, u, y)
    trapez = estimate_modulating(duffing_model(), T, u, y, quadrature="trapezoid")
    err = lambda e: np.nanmax(np.abs(e["a2_hat"] / 2.3 - 1))  # noqa: E731
    assert err(trapez) > 100 * err(simpson)  # measured: 0.5 vs 3.6e-4


def test_duffing_with_a_constant_force(duffing_data):
    u, _ = duffing_data
    y = simulate_held(duffing_rhs(0.1, 0.01, 2.3, 3.7, p0=0.05), T, u, [0.8, 0.1])[:, 0]
    est = estimate_modulating(duffing_model(offset=True), T, u, y)
    for name, truth in (("a2", 2.3), ("a3", 3.7), ("p0", 0.05)):
        np.testing.assert_allclose(est[f"{name}_hat"][201:], truth, rtol=1e-2)


def test_vanderpol_alpha():
    u = multisine(T, [(0.5, 0.8, 0.0), (0.3, 1.3, 1.0)])
    y = simulate_held(vanderpol_rhs(0.3), T, u, [1.0, 0.0])[:, 0]
    est = estimate_modulating(vanderpol_model(), T, u, y)
    np.testing.assert_allclose(est["alpha_hat"][201:], 0.3, rtol=1e-2)


@pytest.fixture(scope="module")
def linear_data():
    u = multisine(T, [(0.5, 1.1, 0.0), (0.3, 2.3, 1.0), (0.2, 0.6, 2.0)])
    y = simulate_held(linear_rhs(2.0, 0.3, 5.0), T, u, [1.0, 0.0])[:, 0]
    return u, y


def test_linear_model_on_transient_data(linear_data):
    u, y = linear_data
    est = estimate_modulating(linear_model(), T, u, y)
    for name, truth in (("m", 2.0), ("d", 0.3), ("c", 5.0)):
        np.testing.assert_allclose(est[f"{name}_hat"][201:], truth, rtol=1e-3)


def test_sensor_offset_needs_p0(linear_data):
    # Section 5.1: a constant sensor offset o; with p0 on, p0 = -c o
    u, y = linear_data
    o = 0.05 * np.max(np.abs(y))
    est = estimate_modulating(linear_model(offset=True), T, u, y + o)
    for name, truth in (("m", 2.0), ("d", 0.3), ("c", 5.0)):
        np.testing.assert_allclose(est[f"{name}_hat"][201:], truth, rtol=1e-2)
    np.testing.assert_allclose(-est["p0_hat"][201:] / est["c_hat"][201:], o, rtol=5e-2)
    # without it the offset grows through the integrals: errors far above 1 %
    bad = estimate_modulating(linear_model(), T, u, y + o)
    assert np.nanmax(np.abs(bad["c_hat"] / 5.0 - 1)) > 0.5


def test_kernel_block_and_offline_agree(duffing_data):
    u, y = duffing_data
    model, n = duffing_model(), 260
    offline = estimate_modulating(model, T[:n], u[:n], y[:n])
    plan = modulating_plan(model, DT)
    k = n - 1
    theta, _ = modulating_solve(y[k - 201:k + 1], u[k - 201:k + 1], plan)
    np.testing.assert_allclose(theta, [offline["a2_hat"][k], offline["a3_hat"][k]],
                               rtol=1e-12)
    est = modulating_estimator(DT, model)
    resp = ct.input_output_response(est, T[:n], np.vstack([y[:n], u[:n]]))
    # block output at sample k+1 uses data up to k (no direct feedthrough)
    block = resp.outputs["a2_hat"][202:]
    np.testing.assert_allclose(block, offline["a2_hat"][201:n - 1], rtol=1e-12)
    assert np.all(resp.outputs["valid"][:202] == 0)


@pytest.mark.parametrize(
    "build, message",
    [
        (lambda: Term((1.0,), 3, (0.0, 1.0)), r"term order must be 0, 1 or 2"),
        (lambda: Model((Term(("a", "b"), 0, (0.0, 1.0)),)), r"more than one unknown"),
        (lambda: Model((Term((1.0,), 0, (0.0, 1.0)),)), r"no unknown parameter"),
        (lambda: modulating_estimator(DT, linear_model(), N_rts=1, n_w=2),
         r"N_rts \* n_w rows must be >= the 3 unknowns"),
        (lambda: modulating_plan(duffing_model(), DT, r=1.0), r"r must be in the open"),
        (lambda: modulating_plan(duffing_model(), DT, M=3),
         r"M must be an integer >= 4"),
        (lambda: modulating_plan(duffing_model(), -DT), r"dt must be positive"),
        (lambda: modulating_plan(duffing_model(), DT, solver="wls"), r"solver must be"),
    ],
    ids=["order", "two-unknowns", "no-unknowns", "too-few-rows", "r", "M", "dt",
         "solver"],
)
def test_invalid_models_and_settings(build, message):
    with pytest.raises(ValueError, match=message):
        build()


def test_offline_rejects_bad_data(duffing_data):
    u, y = duffing_data
    y_bad = y.copy()
    y_bad[300] = np.nan
    with pytest.raises(ValueError, match=r"y must be finite; got y\[300\]"):
        estimate_modulating(duffing_model(), T, u, y_bad)
    with pytest.raises(ValueError, match=r"equal lengths"):
        estimate_modulating(duffing_model(), T, u[:-1], y)
    with pytest.raises(ValueError, match=r"at least M \+ N_rts = 202 samples"):
        estimate_modulating(duffing_model(), T[:100], u[:100], y[:100])


def test_model_residual_vanishes_on_a_solution(duffing_data):
    u, y = duffing_data
    z = simulate_held(duffing_rhs(0.1, 0.01, 2.3, 3.7), T[:50], u[:50], [0.8, 0.1])
    rhs = duffing_rhs(0.1, 0.01, 2.3, 3.7)
    acc = np.array([rhs(zk, uk)[1] for zk, uk in zip(z, u)])
    lhs = duffing_model().residual_terms(z[:, 0], z[:, 1], acc, [2.3, 3.7])
    np.testing.assert_allclose(lhs, u[:50], atol=1e-12)


# -- generalised least squares (solver='gls') ---------------------------------

def test_gls_with_identity_covariance_is_plain_least_squares():
    rng = np.random.default_rng(0)
    A = rng.standard_normal((8, 2)) * [1e-3, 1e2]  # badly scaled columns
    b = rng.standard_normal(8)
    theta, cond = gls_lstsq(A, b, np.eye(8))
    ref, ref_cond = weighted_lstsq(A, b, np.ones(8))
    np.testing.assert_allclose(theta, ref, rtol=1e-13)
    assert cond == pytest.approx(ref_cond, rel=1e-12)
    # and a known covariance: GLS = OLS on the rows whitened by hand
    C = np.diag(rng.uniform(0.5, 4.0, 8))
    theta, _ = gls_lstsq(A, b, C)
    w = 1 / np.sqrt(np.diag(C))
    expected = np.linalg.lstsq(A * w[:, None], b * w, rcond=None)[0]
    np.testing.assert_allclose(theta, expected, rtol=1e-10)


def test_gls_refuses_a_covariance_that_is_not_positive_definite():
    A, b = np.eye(3)[:, :2], np.ones(3)
    theta, cond = gls_lstsq(A, b, np.diag([1.0, 1.0, -1.0]))
    assert np.all(np.isnan(theta)) and cond == np.inf


@pytest.mark.parametrize("weights", ["cosine", "smooth"])
def test_row_noise_gain_is_the_derivative_of_the_row_residual(duffing_data, weights):
    # G n is the first-order change of b - A theta for y -> y + n (central differences)
    u, y = duffing_data
    plan = modulating_plan(duffing_model(), DT, n_w=3, weights=weights)
    theta = np.array([2.3, 3.7])
    yw, uw = y[100:301], u[100:301]
    G = row_noise_gain(yw, plan, theta)

    def residual(yy):
        A, b = modulating_rows(yy, uw, plan)
        return b - A @ theta

    h = 1e-6
    for j in (0, 1, 57, 100, 199, 200):
        dy = np.zeros_like(yw)
        dy[j] = h
        fd = (residual(yw + dy) - residual(yw - dy)) / (2 * h)
        np.testing.assert_allclose(G[:, j], fd, rtol=1e-6, atol=1e-9 * np.abs(G).max())


def test_row_covariance_matches_monte_carlo(duffing_data):
    # sigma**2 G G^T against the sample covariance of the row residuals
    u, y = duffing_data
    plan = modulating_plan(duffing_model(), DT, N_rts=2, n_w=2)
    theta, sigma = np.array([2.3, 3.7]), 1e-4
    yw, uw = y[:202], u[:202]
    C = sigma**2 * modulating_covariance(yw, plan, theta)
    rng = np.random.default_rng(1)

    def rows(yy):
        blocks = [modulating_rows(yy[i:i + 201], uw[i:i + 201], plan) for i in range(2)]
        return np.concatenate([b - A @ theta for A, b in blocks])

    draws = np.array([rows(yw + sigma * rng.standard_normal(202)) for _ in range(4000)])
    emp = np.cov(draws.T)
    scale = np.sqrt(np.outer(np.diag(C), np.diag(C)))
    np.testing.assert_allclose(emp / scale, C / scale, atol=0.06)  # 4000 draws
    # windows one sample apart share 200 of 201 samples: correlated rows
    # (measured 0.80, not ~1: Simpson's 4/3, 2/3 pattern shifts by one)
    assert C[0, 2] / np.sqrt(C[0, 0] * C[2, 2]) > 0.5


def test_gls_recovers_untuned_parameters_and_block_equals_offline(duffing_data):
    u, y = duffing_data
    model, n = duffing_model(), 260
    kw = dict(n_w=5, weights="smooth", solver="gls")
    offline = estimate_modulating(model, T[:n], u[:n], y[:n], **kw)
    np.testing.assert_allclose(offline["a2_hat"][201:], 2.3, rtol=1e-3)
    np.testing.assert_allclose(offline["a3_hat"][201:], 3.7, rtol=1e-3)
    est = modulating_estimator(DT, model, **kw)
    resp = ct.input_output_response(est, T[:n], np.vstack([y[:n], u[:n]]))
    np.testing.assert_allclose(resp.outputs["a2_hat"][202:],
                               offline["a2_hat"][201:n - 1], rtol=1e-12)


def test_gls_weights_rows_by_their_information(duffing_data):
    # noisy data: with more weighting functions, plain least squares loses
    # accuracy (fast w's rows are noisy), GLS does not
    u, y = duffing_data
    yn = y + 1e-3 * np.random.default_rng(2).standard_normal(y.size)
    err = {}
    for solver in ("ls", "gls"):
        est = estimate_modulating(duffing_model(), T, u, yn, n_w=6, solver=solver)
        err[solver] = np.sqrt(np.nanmean((est["a3_hat"] / 3.7 - 1) ** 2))
    assert err["gls"] < 0.5 * err["ls"], err


def test_hann_weights_satisfy_8():
    W, Wu = hann_weights(200, DT, 5)
    np.testing.assert_allclose(W[:, :2, [0, -1]], 0, atol=1e-12)  # (8a), (8b)
    tau = (np.arange(201) - 200) * DT
    np.testing.assert_allclose(W[1, 0], np.sin(np.pi * (tau + 8.4) / 8.4) ** 2
                               * np.cos(2 * np.pi * tau / 8.4), atol=1e-14)
    a = 2 * np.pi / 8.4
    carriers = [lambda s: 1.0, lambda s: np.cos(a * s), lambda s: np.sin(a * s),
                lambda s: np.cos(2 * a * s), lambda s: np.sin(2 * a * s)]
    def hann(s):
        return np.sin(np.pi * (s + 8.4) / 8.4) ** 2

    exact = [scipy.integrate.quad(lambda s, c=c: hann(s) * c(s), -8.4, 0,
                                  limit=200)[0] for c in carriers]
    np.testing.assert_allclose(Wu.sum(axis=1), exact, atol=1e-12)


@pytest.mark.parametrize("weights, solver, M, n_w", [
    ("cosine", "ls", 200, 2), ("hann", "gls", 250, 5), ("smooth", "ls", 200, 5),
    ("hann", "ls", 250, 5)])
def test_compiled_window_fit_equals_its_numpy_steps(duffing_data, weights, solver, M, n_w):
    """The window kernel (`modulating_fit`, every block and driver) against the
    fit composed of its NumPy steps: rows, fading least squares, the rows'
    covariance at the pilot, GLS, the covariance of the estimate. Noisy
    window (60 dB), so the covariance is not degenerate. Tolerance: both
    factor the same column-scaled rows (cond <= 1e5 here, printed by the
    assert) by different code paths, so they agree to about cond * eps."""
    from rtcontrol.estimators._sliding import noise_variance
    from rtcontrol.estimators.modulating import gls_covariance, ls_covariance, modulating_fit

    u, y = duffing_data
    y = y + 1e-3 * np.random.default_rng(5).standard_normal(y.size)
    plan = modulating_plan(duffing_model(0.1, 0.01), DT, M=M, N_rts=2, n_w=n_w,
                           weights=weights, solver=solver)
    L = plan.window
    yw, uw = y[100:100 + L], u[100:100 + L]
    blocks = [modulating_rows(yw[i:i + M + 1], uw[i:i + M + 1], plan) for i in range(2)]
    A = np.vstack([a for a, _ in blocks])
    b = np.concatenate([c for _, c in blocks])
    theta, cond = weighted_lstsq(A, b, plan.weights)
    C = modulating_covariance(yw, plan, theta)
    sigma2 = noise_variance(yw)
    if solver == "ls":
        cov = sigma2 * ls_covariance(A, plan.weights, C)
    else:
        theta, cond = gls_lstsq(A, b, C)
        cov = sigma2 * gls_covariance(A, C)
    got_theta, got_cond, got_cov = modulating_fit(yw, uw, plan)
    assert cond < 1e5, cond
    np.testing.assert_allclose(got_theta, theta, rtol=1e-9)
    np.testing.assert_allclose(got_cond, cond, rtol=1e-9)
    np.testing.assert_allclose(got_cov, cov, rtol=1e-7, atol=1e-9 * np.abs(cov).max())
