"""Tests of the discrete Luenberger observer (Section 3.3).

Conventions checked here:

- ``luenberger_gain(Phi, p1, p0)`` returns L of shape (2,) for C = [1, 0],
  with det(zI - (Phi - L C)) = z**2 + p1 z + p0;
- ``observer_step`` is the predictor observer
  xhat[k+1] = Phi xhat[k] + Gamma u[k] + L (y[k] - xhat_1[k]), both poles at
  z_p = exp(-delta_obs dt);
- the block ``luenberger_observer`` has inputs ``['y', 'u', 'm_f', 'd_f',
  'c_f']``, outputs and states ``['xhat', 'vhat']``; its output at sample k
  is the estimate of x(t_k) from y up to k-1.

References: ``ct.acker`` (python-control 0.10.2 returns a 1-D gain, hence
``np.atleast_2d(...).T``), ``scipy.signal.cont2discrete`` for the plant, and
the closed-form power of a 2x2 Jordan block.
"""

import math

import control as ct
import numpy as np
import pytest
import scipy.signal

from rtcontrol.observers import (
    delta_obs_of,
    luenberger_gain,
    luenberger_observer,
    observer_step,
)

C_ROW = np.array([[1.0, 0.0]])

OBS_CASES = [
    #  m        d         c      dt      delta_obs
    (1e-7,     3e-5,     30.0,  3.6e-6, 1500.0),                   # Table 1, 10 delta
    (120e-9,   4.04e-5,  25.0,  3.6e-6, 10 * 4.04e-5 / 240e-9),    # corner, 10 delta
    (80e-9,    1.91e-5,  35.0,  3.6e-6, 5e4),                      # fast observer
    (1.0,      0.2,      1.0,   0.042,  1.0),                      # Table 2 linear part
]
OBS_IDS = ["table1-mid", "table1-corner", "fast", "table2"]


def _zoh_reference(m, d, c, dt):
    A = np.array([[0.0, 1.0], [-c / m, -d / m]])
    B = np.array([[0.0], [1.0 / m]])
    Phi, Gamma, _, _, _ = scipy.signal.cont2discrete(
        (A, B, C_ROW, np.zeros((1, 1))), dt, method="zoh")
    return Phi, Gamma.ravel()


@pytest.mark.parametrize("m, d, c, dt, delta_obs", OBS_CASES, ids=OBS_IDS)
def test_luenberger_gain_matches_acker(m, d, c, dt, delta_obs):
    Phi, _ = _zoh_reference(m, d, c, dt)
    zp = math.exp(-delta_obs * dt)
    L = luenberger_gain(Phi, -2 * zp, zp * zp)
    assert L.shape == (2,)
    L_ref = np.atleast_2d(ct.acker(Phi.T, C_ROW.T, [zp, zp])).T
    # Ackermann via the observability matrix (cond ~1/Phi01 ~ 1e6 on Table 1): 1e-9
    np.testing.assert_allclose(L, L_ref.ravel(), rtol=1e-9)


@pytest.mark.parametrize("m, d, c, dt, delta_obs", OBS_CASES, ids=OBS_IDS)
def test_observer_characteristic_polynomial_is_double_pole(m, d, c, dt, delta_obs):
    Phi, _ = _zoh_reference(m, d, c, dt)
    zp = math.exp(-delta_obs * dt)
    M = Phi - np.outer(luenberger_gain(Phi, -2 * zp, zp * zp), [1.0, 0.0])
    # coefficients, not roots: a double root is only accurate to sqrt(eps)
    char = np.array([1.0, -(M[0, 0] + M[1, 1]), M[0, 0] * M[1, 1] - M[0, 1] * M[1, 0]])
    # (z - zp)^2; entries of M up to ~1e3 cancel in det: 1e-9 relative
    np.testing.assert_allclose(char, [1.0, -2 * zp, zp * zp], rtol=1e-9)


@pytest.mark.parametrize("m, d, c, dt, delta_obs", OBS_CASES, ids=OBS_IDS)
def test_observer_error_decays_at_placed_rate(m, d, c, dt, delta_obs):
    # model = plant: e[k+1] = M e[k], M = Phi - L C with the double eigenvalue zp.
    # Cayley-Hamilton gives (M - zp I)^2 = 0, so M^n = zp^n I + n zp^(n-1) N with
    # N = M - zp I (2x2 Jordan block); N from the acker reference gain.
    Phi, Gamma = _zoh_reference(m, d, c, dt)
    zp = math.exp(-delta_obs * dt)
    L_ref = np.atleast_2d(ct.acker(Phi.T, C_ROW.T, [zp, zp])).T.ravel()
    N = Phi - np.outer(L_ref, [1.0, 0.0]) - zp * np.eye(2)

    w0 = math.sqrt(c / m)
    n_steps = 400
    x = np.array([0.02, 0.0])
    xhat = np.array([0.015, 0.3 * w0 * 0.02])  # wrong position and velocity
    e0 = xhat - x
    errs = [e0]
    for k in range(n_steps):
        u = 0.7 * c * 0.02 * math.cos(1.1 * w0 * k * dt)
        xhat = observer_step(xhat, x[0], u, m, d, c, dt, delta_obs)
        x = Phi @ x + Gamma * u
        errs.append(xhat - x)
    errs = np.array(errs).T
    n = np.arange(n_steps + 1)
    expected = zp**n * e0[:, None] + n * zp ** (n - 1.0) * (N @ e0)[:, None]
    for i in range(2):
        scale = np.max(np.abs(expected[i]))
        # rounding in x, xhat (~eps |x| per step, 400 steps) relative to the error scale
        np.testing.assert_allclose(errs[i], expected[i], rtol=1e-7, atol=1e-9 * scale)


def test_observer_step_is_exact_when_started_on_the_state():
    # zero initial error stays zero (model = plant): the observer tracks exactly
    m, d, c, dt = 1e-7, 3e-5, 30.0, 3.6e-6
    Phi, Gamma = _zoh_reference(m, d, c, dt)
    x = np.array([0.02, -40.0])
    xhat = x.copy()
    for k in range(100):
        u = 0.01 * math.sin(2e4 * k * dt)
        xhat = observer_step(xhat, x[0], u, m, d, c, dt, 1500.0)
        x = Phi @ x + Gamma * u
    # only rounding: ~100 eps relative to the state's scale
    np.testing.assert_allclose(xhat, x, rtol=1e-12, atol=1e-12 * np.abs(x).max())


@pytest.mark.parametrize("m, d, delta_obs, obs_factor, expected", [
    (1e-7,   3e-5,    2000.0,  10.0,  2000.0),                # fixed rate wins
    (1e-7,   3e-5,    None,    10.0,  10.0 * 3e-5 / 2e-7),    # Table 1: 10 delta = 1500
    (120e-9, 4.04e-5, None,    10.0,  10.0 * 4.04e-5 / 240e-9),
    (1.0,    0.2,     None,    3.0,   0.3),
    (1e-7,   3e-5,    None,    1.0,   150.0),                 # delta itself
], ids=["fixed", "table1-10delta", "corner-10delta", "table2-3delta", "factor-1"])
def test_delta_obs_of_rule(m, d, delta_obs, obs_factor, expected):
    # two float ops: rtol 1e-14
    np.testing.assert_allclose(delta_obs_of(m, d, delta_obs, obs_factor), expected,
                               rtol=1e-14)


def test_luenberger_observer_signal_names():
    obs = luenberger_observer(dt=3.6e-6, delta_obs=1500.0)
    assert obs.dt == 3.6e-6
    assert obs.input_labels == ["y", "u", "m_f", "d_f", "c_f"]
    assert obs.output_labels == ["xhat", "vhat"]
    assert obs.state_labels == ["xhat", "vhat"]
    # documented params keys (changeable per simulation)
    assert obs.params["delta_obs"] == 1500.0 and obs.params["obs_factor"] == 10.0


@pytest.mark.parametrize("delta_obs", [0.0, -1500.0, math.inf, math.nan],
                         ids=["zero", "negative", "inf", "nan"])
def test_luenberger_observer_rejects_nonpositive_delta_obs(delta_obs):
    message = r"delta_obs must be positive and finite; got delta_obs="
    with pytest.raises(ValueError, match=message):
        luenberger_observer(dt=3.6e-6, delta_obs=delta_obs)


@pytest.mark.parametrize("bad, message", [
    ({"dt": 0.0},          r"dt must be positive and finite; got dt=0.0"),
    ({"obs_factor": -1.0}, r"obs_factor must be positive and finite; "
                           r"got obs_factor=-1.0"),
], ids=["dt", "obs_factor"])
def test_luenberger_observer_rejects_bad_settings(bad, message):
    kwargs = {"dt": 3.6e-6, **bad}
    with pytest.raises(ValueError, match=message):
        luenberger_observer(kwargs.pop("dt"), **kwargs)


@pytest.mark.parametrize("delta_obs", [1500.0, None],
                         ids=["fixed", "follows-estimates"])
def test_luenberger_observer_block_equals_kernel(delta_obs):
    # block through input_output_response vs the kernel iterated by hand,
    # with time-varying parameter inputs (the rate follows them if delta_obs is None)
    dt, n = 3.6e-6, 60
    k = np.arange(n)
    t = k * dt
    m_f = 1e-7 * (1 + 0.2 * (k >= 20))
    d_f = 3e-5 * (1 + 0.3 * (k >= 40))
    c_f = 30.0 * np.ones(n)
    y = 0.02 * np.cos(1.7e4 * t)
    u = 0.01 * np.sin(1.7e4 * t)
    obs = luenberger_observer(dt, delta_obs=delta_obs, obs_factor=10.0)
    x0 = np.array([0.02, 0.0])
    resp = ct.input_output_response(obs, t, np.vstack([y, u, m_f, d_f, c_f]), x0)
    xhat = x0.copy()
    ref = [xhat]
    for j in range(n - 1):
        rate = 1500.0 if delta_obs is not None else 10.0 * d_f[j] / (2 * m_f[j])
        xhat = observer_step(xhat, y[j], u[j], m_f[j], d_f[j], c_f[j], dt, rate)
        ref.append(xhat)
    ref = np.array(ref).T
    # same kernel, same data: rtol 1e-12; output at k = state at k (no feedthrough)
    np.testing.assert_allclose(resp.outputs, ref, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(resp.states, ref, rtol=1e-12, atol=1e-15)
