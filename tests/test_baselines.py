"""EKF baseline: kernel against independent references, both loops' figures.

References: scipy's ZOH discretisation and filterpy's linear KalmanFilter
(with the parameters known, the joint EKF must reduce to it), central
finite differences for the transition Jacobian.
"""

import numpy as np
import pytest
import scipy.signal
from filterpy.kalman import KalmanFilter

from rtcontrol.baselines import (
    _transition,
    duffing_ekf_model,
    ekf_estimator,
    ekf_initial_state,
    ekf_step,
    ekf_tuning,
    linear_ekf_model,
)
from rtcontrol.loops import simulate_duffing, simulate_linear
from rtcontrol.scenarios import DuffingScenario, LinearScenario

M, D, C, DT = 100e-9, 3e-5, 30.0, 3.6e-6


def zoh(m, d, c, dt):
    A = np.array([[0, 1], [-c / m, -d / m]])
    B = np.array([[0], [1 / m]])
    Ad, Bd, *_ = scipy.signal.cont2discrete((A, B, np.eye(2), np.zeros((2, 1))),
                                           dt, "zoh")
    return Ad, Bd[:, 0]


def test_transition_mean_is_the_zoh_map():
    model = linear_ekf_model(M, D, C)
    z = np.array([0.013, -120.0, C / M, D / M, 1 / M])
    mean, _ = _transition(model, z, 2e-3, DT, 2)
    Ad, Bd = zoh(M, D, C, DT)
    # RK4, 2 sub-steps of omega_0 dt / 2 = 0.03: local error ~ 0.03**5 / 120
    np.testing.assert_allclose(mean[:2], Ad @ z[:2] + Bd * 2e-3, rtol=1e-9)
    np.testing.assert_array_equal(mean[2:], z[2:])


@pytest.mark.parametrize("which", ["linear", "duffing"])
def test_transition_jacobian_matches_finite_differences(which):
    if which == "linear":
        model, dt, u = linear_ekf_model(M, D, C), DT, 1e-3
        z = np.array([0.013, -120.0, C / M, D / M, 1 / M])
    else:
        model, dt, u = duffing_ekf_model(0.1, 0.01), 0.042, 0.1
        z = np.array([0.7, -0.4, 2.0, 3.0])
    _, F = _transition(model, z, u, dt, 2)
    Fd = np.empty_like(F)
    for j in range(model.n):
        h = 1e-6 * max(abs(z[j]), 1e-3)
        zp, zm = z.copy(), z.copy()
        zp[j] += h
        zm[j] -= h
        Fd[:, j] = (_transition(model, zp, u, dt, 2)[0]
                    - _transition(model, zm, u, dt, 2)[0]) / (2 * h)
    # central differences: truncation ~h**2, rounding ~eps/h, scaled per column
    scale = np.abs(F).max(axis=0) + 1e-300
    np.testing.assert_allclose(F / scale, Fd / scale, atol=1e-6)


def test_with_known_parameters_the_ekf_is_the_kalman_filter(rng):
    model = linear_ekf_model(M, D, C)
    theta = np.array([C / M, D / M, 1 / M])
    R = (1e-5) ** 2
    P = np.zeros((5, 5))
    P[:2, :2] = np.diag([1e-8, 1.0])
    z = np.concatenate([[0.02, 0.0], theta])
    kf = KalmanFilter(dim_x=2, dim_z=1)
    kf.F, kf.B = zoh(M, D, C, DT)
    kf.B = kf.B.reshape(2, 1)
    kf.H, kf.R, kf.Q = np.array([[1.0, 0.0]]), np.array([[R]]), np.zeros((2, 2))
    kf.x, kf.P = z[:2].reshape(2, 1).copy(), P[:2, :2].copy()
    Q = np.zeros((5, 5))
    for k in range(200):
        y, u = 0.02 * np.cos(1.7e4 * k * DT) + 1e-5 * rng.standard_normal(), 1e-3
        z, P = ekf_step(model, z, P, y, u, DT, Q, R, 2)
        kf.update(np.array([[y]]))
        kf.predict(u=np.array([[u]]))
    # same filter, mean propagated by RK4 (local error ~(omega_0 dt/2)**5/120
    # ~ 2.5e-10 per step) instead of the exact ZOH: over 200 filtered steps
    # the poorly observed velocity drifts by ~2.5e-7 (measured)
    np.testing.assert_allclose(z[:2], kf.x[:, 0], rtol=1e-6)
    np.testing.assert_allclose(P[:2, :2], kf.P, rtol=1e-6, atol=1e-20)


def test_tuning_has_a_noise_floor():
    model = linear_ekf_model(M, D, C)
    Q, R, P0 = ekf_tuning(model, DT, omega_0=np.sqrt(C / M), x0=0.02, noise=0.0,
                          q_theta=0.05, r_floor=1e-6, p0_theta=0.5)
    assert R == pytest.approx((1e-6 * 0.02) ** 2)
    Q2, R2, _ = ekf_tuning(model, DT, omega_0=np.sqrt(C / M), x0=0.02, noise=2e-5,
                           q_theta=0.05, r_floor=1e-6, p0_theta=0.5)
    assert R2 == pytest.approx(4e-10)
    np.testing.assert_array_equal(Q[:2], 0.0)  # no process noise on (x, v)
    assert np.all(np.diag(Q)[2:] > 0) and np.all(np.diag(P0) > 0)


def test_block_is_a_pure_function_of_its_state():
    model = linear_ekf_model(M, D, C)
    Q, R, P0 = ekf_tuning(model, DT, omega_0=np.sqrt(C / M), x0=0.02, noise=1e-6,
                          q_theta=0.05, r_floor=1e-6, p0_theta=0.5)
    block = ekf_estimator(DT, model, Q=Q, R=R)
    x0 = ekf_initial_state(model, 0.02, model.theta_scale, P0)
    a = block.updfcn(0.0, x0, np.array([0.019, 1e-3]), block.params)
    block.updfcn(0.0, a, np.array([0.5, 1.0]), block.params)  # unrelated call
    b = block.updfcn(0.0, x0, np.array([0.019, 1e-3]), block.params)
    np.testing.assert_array_equal(a, b)
    assert block.output_labels == ["xhat", "vhat", "m_hat", "d_hat", "c_hat",
                                   "cond", "valid", "m_se", "d_se", "c_se", "w0_se"]


def test_linear_loop_with_ekf_noise_free():
    res = simulate_linear(LinearScenario(), estimator="ekf")
    ratios = res.peak_ratios(100)
    assert ratios.min() >= 0.9 and ratios.max() <= 1.1
    t = res.t
    w0 = np.sqrt(res["c_f"] / res["m_f"])
    w0_true = np.sqrt(res["c"] / res["m"])
    for a, b in res.segments():
        sel = (t >= b - 1e-4) & (t < b)
        assert np.median(np.abs(w0[sel] / w0_true[sel] - 1)) <= 5e-3
        assert np.median(np.abs(res["d_f"][sel] / res["d"][sel] - 1)) <= 2e-2


@pytest.mark.parametrize("seed", [1, 2, 3, 4, 5])
def test_duffing_loop_with_ekf_at_60_db(seed):
    res = simulate_duffing(DuffingScenario(), estimator="ekf", noise=1e-3, seed=seed)
    for seg in res.steady_state_errors(10.0, "_f"):
        assert seg["a2"] <= 0.05 and seg["a3"] <= 0.05, seg


def _linear_ekf_block():
    """(model, block, initial state) of the linear EKF at the true parameters."""
    model = linear_ekf_model(M, D, C)
    Q, R, P0 = ekf_tuning(model, DT, omega_0=np.sqrt(C / M), x0=0.02, noise=0.0,
                          q_theta=0.05, r_floor=1e-6, p0_theta=0.5)
    return (model, ekf_estimator(DT, model, Q=Q, R=R),
            ekf_initial_state(model, 0.02, model.theta_scale, P0))


def test_a_failed_step_is_flagged_not_hidden():
    _, block, x0 = _linear_ekf_block()
    # an infinite force makes the prediction overflow: the step fails
    x1 = block.updfcn(0.0, x0, np.array([0.02, np.inf]), block.params)
    np.testing.assert_array_equal(x1[:-1], x0[:-1])  # mean and P kept
    assert block.outfcn(0.0, x1, None, block.params)[-5] == 0.0  # valid = 0 (then 4 *_se)
    x2 = block.updfcn(0.0, x1, np.array([0.02, 0.0]), block.params)
    assert block.outfcn(0.0, x2, None, block.params)[-5] == 1.0


def test_a_lost_measurement_is_the_prediction_alone():
    model, block, x0 = _linear_ekf_block()
    n = model.n
    for lost in (np.nan, np.inf, -np.inf):
        x1 = block.updfcn(0.0, x0, np.array([lost, 1e-3]), block.params)
        assert block.outfcn(0.0, x1, None, block.params)[-5] == 1.0  # not a failure
        # no correction: the position variance grows (the prediction spreads
        # the velocity's into it); a measurement would have shrunk it
        P1, P = x1[n:n + n * n].reshape(n, n), x0[n:n + n * n].reshape(n, n)
        assert P1[0, 0] > P[0, 0]
        corrected = block.updfcn(0.0, x0, np.array([0.02, 1e-3]), block.params)
        assert corrected[n:n + n * n].reshape(n, n)[0, 0] < P1[0, 0]
