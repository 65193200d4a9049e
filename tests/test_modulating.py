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

from rtcontrol.estimators.modulating import (
    cosine_weights,
    estimate_modulating,
    modulating_estimator,
    modulating_plan,
    modulating_solve,
    quadrature_weights,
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
    ],
    ids=["order", "two-unknowns", "no-unknowns", "too-few-rows", "r", "M", "dt"],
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
