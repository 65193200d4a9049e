"""Windowed output-error estimator (issue 6): kernel, block, offline path.

References are independent of rtcontrol: `scipy.signal.cont2discrete` +
`dlsim` for exact ZOH data, a brute-force least squares over the initial
state for the residual, and the paper's eq. (5) through scipy.
"""

import math

import numpy as np
import pytest
import reference
import scipy.signal

from rtcontrol.estimators.output_error import (
    estimate_output_error,
    oe_estimator,
    oe_residual,
    oe_step,
)

DT = 3.6e-6
TRUE = (100e-9, 3.0e-5, 30.0)
NOMINAL = (80e-9, 1.91e-5, 25.0)


def zoh_system(m, d, c):
    return reference.zoh_system(m, d, c, DT)


def zoh_data(m, d, c, n, x0=(2e-2, 0.0), offset=0.0):
    """Exact ZOH response to a two-tone held input (scipy only)."""
    t = np.arange(n) * DT
    w0 = math.sqrt(c / m)
    u = 1e-2 * np.sin(w0 * t) + 3e-3 * np.sin(0.6 * w0 * t + 1.0)
    _, y, _ = scipy.signal.dlsim(zoh_system(m, d, c), u, x0=list(x0))
    return t, u, y[:, 0] + offset


def test_residual_is_zero_at_the_truth_for_any_initial_state():
    _, u, y = zoh_data(*TRUE, 200, x0=(1e-2, -50.0))
    r = oe_residual(np.log(TRUE), y, u, DT)
    assert np.max(np.abs(r)) < 1e-12 * np.max(np.abs(y))


def test_residual_equals_brute_force_projection():
    # wrong parameters: residual = y - best response over (x0, v0), by lstsq
    _, u, y = zoh_data(*TRUE, 120)
    theta = (105e-9, 2.5e-5, 31.0)
    m, d, c = theta
    A = np.array([[0, 1], [-c / m, -d / m]])
    sysd = scipy.signal.cont2discrete((A, np.array([[0], [1 / m]]),
                                       np.array([[1.0, 0]]), np.zeros((1, 1))),
                                      DT, "zoh")
    sys = sysd[:4] + (DT,)
    forced = scipy.signal.dlsim(sys, u)[1][:, 0]
    free = np.column_stack([scipy.signal.dlsim(sys, 0 * u, x0=x0)[1][:, 0]
                            for x0 in ([1.0, 0.0], [0.0, 1.0])])
    coef = np.linalg.lstsq(free, y - forced, rcond=None)[0]
    expected = y - forced - free @ coef
    np.testing.assert_allclose(oe_residual(np.log(theta), y, u, DT), expected,
                               atol=1e-9 * np.max(np.abs(y)))


def test_offset_is_eliminated_when_switched_on():
    _, u, y = zoh_data(*TRUE, 200, offset=1e-3)
    assert np.max(np.abs(oe_residual(np.log(TRUE), y, u, DT))) > 1e-5
    r = oe_residual(np.log(TRUE), y, u, DT, offset=True)
    assert np.max(np.abs(r)) < 1e-12


def test_gauss_newton_converges_from_the_nominal_parameters():
    _, u, y = zoh_data(*TRUE, 200)
    lt = np.log(NOMINAL)
    for _ in range(30):
        lt, rms, cond = oe_step(lt, y, u, DT, mu=1e-14)
    np.testing.assert_allclose(np.exp(lt), TRUE, rtol=1e-9)
    assert math.isfinite(cond) and cond > 1


def test_damping_holds_what_the_window_does_not_identify():
    # steady state at resonance (one frequency): only omega_0 and d are seen
    m, d, c = TRUE
    t = np.arange(300) * DT
    w0 = math.sqrt(c / m)
    x = 0.02 * np.cos(w0 * t)
    u = d * w0 * 0.02 * np.cos(w0 * t + math.pi / 2)  # u = d v
    start = np.log([1.1 * m, d, 1.1 * c])  # right omega_0, m and c 10 % off
    lt, _, cond = oe_step(start, x, u, DT, mu=1e-3)
    assert cond > 1e3  # m and c are not separately identified
    np.testing.assert_allclose(np.exp(lt[[0, 2]]), [1.1 * m, 1.1 * c], rtol=1e-3)
    np.testing.assert_allclose(np.exp(lt[1]), d, rtol=1e-3)


def test_offline_path_is_exact_on_exact_data_and_matches_the_block():
    t, u, y = zoh_data(*TRUE, 500)
    est = estimate_output_error(t, u, y, nominal=NOMINAL, L=150)
    # the start is a re-acquisition: the first fit on n_min = L/5 samples
    assert np.all(np.isnan(est["m_hat"][:29])) and est["valid"][29] == 1
    for name, truth in zip(("m_hat", "d_hat", "c_hat"), TRUE):
        # 60 samples: cond ~1e4 of the scaled Jacobian x the 1e-6 forward
        # difference step's truncation (~1e-12) -> ~1e-8 (measured 2e-11)
        np.testing.assert_allclose(est[name][60:], truth, rtol=1e-8)
    assert np.all(est["valid"][29:] == 1)
    block = oe_estimator(DT, NOMINAL, L=150)
    x = np.zeros(block.nstates)
    outs = []
    for k in range(t.size):
        x = block.updfcn(t[k], x, np.array([y[k], u[k]]), {})
        outs.append(block.outfcn(t[k], x, np.array([0.0, 0.0]), {}))
    outs = np.array(outs)
    # block output after sample k equals the offline row k (same kernel)
    np.testing.assert_allclose(outs[29:, :3], np.column_stack(
        [est[n][29:] for n in ("m_hat", "d_hat", "c_hat")]), rtol=1e-12)
    assert np.all(outs[:29, :3] == 0)  # no estimate yet: zeros, never NaN


def test_a_step_is_held_back_then_reacquired_exactly():
    # m steps 100 -> 120 ng at sample 450, the state continuous, same input
    n, k_step, new = 900, 450, (120e-9, 3.0e-5, 30.0)
    t, u, y = zoh_data(*TRUE, n)
    _, x, _ = scipy.signal.dlsim(zoh_system(*TRUE), u, x0=[2e-2, 0.0])
    _, y2, _ = scipy.signal.dlsim(zoh_system(*new), u[k_step:],
                                  x0=scipy.signal.dlsim(zoh_system(*TRUE),
                                                        u[:k_step + 1],
                                                        x0=[2e-2, 0.0])[2][-1])
    y = np.concatenate([y[:k_step], y2[:, 0]])
    est = estimate_output_error(t, u, y, nominal=NOMINAL, L=150)
    valid = est["valid"] == 1
    assert np.all(valid[400:k_step])
    first_bad = k_step + int(np.argmax(~valid[k_step:]))
    assert first_bad <= k_step + 3  # the straddling window is not trusted
    back = first_bad + int(np.argmax(valid[first_bad:]))
    # re-acquired on the post-step samples alone, from n_min = 30 samples
    # after the failure (measured 31), not after the step has left the window
    assert 30 <= back - k_step <= 40
    for name, truth in zip(("m_hat", "d_hat", "c_hat"), new):
        # windows of 40-150 samples: cond up to ~1e4 x the forward-difference
        # truncation ~1e-12 -> 1e-8 (measured 1.6e-9); from L samples on as
        # tight as a full window
        np.testing.assert_allclose(est[name][back + 10:], truth, rtol=1e-8)
        np.testing.assert_allclose(est[name][k_step + 160:], truth, rtol=1e-9)
    assert np.all(valid[back:])


@pytest.mark.parametrize(
    "kw, message",
    [({"L": 5}, r"L must be an integer >= 10; got L=5"),
     ({"mu": 0}, r"mu must be positive"),
     ({"kappa": -1}, r"kappa must be positive"),
     ({"ratio": 1.0}, r"ratio must be > 1; got ratio=1.0"),
     ({"nominal": (0.0, 1.0, 1.0)}, r"m_nom must be positive")],
    ids=["L", "mu", "kappa", "ratio", "nominal"])
def test_bad_settings_raise_value_error_naming_them(kw, message):
    args = {"nominal": NOMINAL, **kw}
    with pytest.raises(ValueError, match=message):
        oe_estimator(DT, args.pop("nominal"), **args)


def test_offline_rejects_short_or_nan_data():
    t, u, y = zoh_data(*TRUE, 100)
    with pytest.raises(ValueError, match=r"at least L = 150 samples; got 100"):
        estimate_output_error(t, u, y, nominal=NOMINAL)
    y[5] = np.nan
    with pytest.raises(ValueError, match=r"y must be finite"):
        estimate_output_error(t, u, y, nominal=NOMINAL, L=50)
