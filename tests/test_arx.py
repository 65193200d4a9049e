"""Tests of the ARX estimator (Section 3.2, eqs. (4)-(5)) and fading memory.

Conventions checked here:

- ARX coefficients are ``theta = (a1, a0, b2, b1)`` of (4a), normalised on
  the *oldest* sample: x[k-2] + a1 x[k-1] + a0 x[k] = b2 u[k-2] + b1 u[k-1];
- ``window_rows(r, tau)`` is N + 1, rows n = 0 ... N with N the smallest
  integer N > 4 such that r**N < tau; a window holds L = rows + 2 samples;
- ``estimate_linear`` row k uses samples up to k (NaN before the first full
  window); the block ``arx_estimator`` has inputs ``['y', 'u']``, outputs
  ``['m_hat', 'd_hat', 'c_hat', 'cond', 'valid']`` and its output at sample
  k equals offline row k-1 (one sample delay, no feedthrough).

References: ``scipy.signal.cont2discrete(..., method='zoh')`` of eq. (3),
the bilinear transform substituted by hand (derivation below), exact ZOH
samples from ``scipy.signal.dlsim``, and numpy QR / SVD for least squares.
"""

import math

import control as ct
import numpy as np
import pytest
import scipy.signal

from rtcontrol.estimators import (
    arx_estimator,
    arx_from_physical,
    arx_solve,
    arx_to_physical,
    estimate_linear,
    fading_weights,
    weighted_lstsq,
    window_rows,
)
from rtcontrol.estimators._fading import scaled_solve, scaled_svd

# Table 1 mid-range oscillator and Table 2's linear part (eq. (6), eps = 0)
TABLE1 = (1e-7, 3e-5, 30.0, 3.6e-6)
TABLE2 = (1.0, 0.2, 1.0, 0.042)
# corners of Table 1's ranges (m, d, c) at its dt
TABLE1_CORNERS = [
    (m, d, c, 3.6e-6)
    for m in (80e-9, 120e-9) for d in (1.91e-5, 4.04e-5) for c in (25.0, 35.0)
]
CORNER_IDS = [f"m={m:.0e}-d={d:.2e}-c={c:g}" for m, d, c, _ in TABLE1_CORNERS]
# data-driven tests: deliberately not a Table 1 value
M_X, D_X, C_X, DT_X = 85e-9, 2.2e-5, 33.0, 3.6e-6
L_TABLE1 = 52  # samples per window for r = 0.8, tau = 2e-5: rows 0 ... 49 plus 2
TWO_IDS = ["table1-mid", "table2-linear"]


def _ss_zoh(m, d, c, dt):
    """ZOH state-space (Phi, Gamma, C, D) of eq. (1), y = x, from scipy."""
    A = np.array([[0.0, 1.0], [-c / m, -d / m]])
    B = np.array([[0.0], [1.0 / m]])
    return scipy.signal.cont2discrete((A, B, np.array([[1.0, 0.0]]), np.zeros((1, 1))),
                                      dt, method="zoh")


def _arx_reference(m, d, c, dt):
    """(a1, a0, b2, b1) from scipy's ZOH state space, normalised on x[k-2].

    For a 2x2 (Phi, Gamma) with C = [1, 0]: den(z) = z^2 - tr(Phi) z + det(Phi)
    and num(z) = C adj(zI - Phi) Gamma = [z - Phi11, Phi01] Gamma
    = Gamma0 z + (Phi01 Gamma1 - Phi11 Gamma0). So
    x[k] + e1 x[k-1] + e0 x[k-2] = n1 u[k-1] + n0 u[k-2]; dividing by e0
    gives (4a) with a1 = e1/e0, a0 = 1/e0, b2 = n0/e0, b1 = n1/e0.
    (Done by hand: `ss2tf` forms the numerator as a difference of O(1)
    polynomials, which loses ~|a|/|b| digits, see the test below.)
    """
    Phi, Gamma, _, _, _ = _ss_zoh(m, d, c, dt)
    g = Gamma.ravel()
    e1 = -(Phi[0, 0] + Phi[1, 1])
    e0 = Phi[0, 0] * Phi[1, 1] - Phi[0, 1] * Phi[1, 0]
    n1 = g[0]
    n0 = Phi[0, 1] * g[1] - Phi[1, 1] * g[0]
    return np.array([e1 / e0, 1.0 / e0, n0 / e0, n1 / e0])


def _exact_samples(n, m=M_X, d=D_X, c=C_X, dt=DT_X, x0=(0.01, -50.0)):
    """(t, u, y) of exact ZOH samples under a few held sinusoids (scipy dlsim)."""
    w0 = math.sqrt(c / m)
    t = np.arange(n) * dt
    u = (0.3 * np.cos(0.7 * w0 * t) + 0.2 * np.sin(1.3 * w0 * t + 0.4)
         + 0.25 * np.cos(2.1 * w0 * t + 1.0))
    _, y, _ = scipy.signal.dlsim(_ss_zoh(m, d, c, dt), u, t=t, x0=list(x0))
    return t, u, y.ravel()


@pytest.fixture(scope="module")
def recording():
    return _exact_samples(120)


# ---------------------------------------------------------------------------
# eq. (5): ARX coefficients of the ZOH-sampled oscillator
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("m, d, c, dt", [TABLE1, TABLE2], ids=TWO_IDS)
def test_arx_from_physical_matches_cont2discrete(m, d, c, dt):
    theta = arx_from_physical(m, d, c, dt)
    assert theta.shape == (4,)
    # algebraic identity in float64 (closed form (5) vs expm-based ZOH): rtol 1e-12
    np.testing.assert_allclose(theta, _arx_reference(m, d, c, dt), rtol=1e-12, atol=0)


@pytest.mark.parametrize("m, d, c, dt", [TABLE1, TABLE2], ids=TWO_IDS)
def test_arx_from_physical_matches_cont2discrete_tf_route(m, d, c, dt):
    # second reference: transfer-function input, i.e. scipy's ss2tf numerator
    num, den, _ = scipy.signal.cont2discrete(([1.0 / m], [1.0, d / m, c / m]), dt,
                                             method="zoh")
    num = np.ravel(num)
    e1, e0, n1, n0 = den[1], den[2], num[-2], num[-1]
    ref = np.array([e1 / e0, 1.0 / e0, n0 / e0, n1 / e0])
    # ss2tf gets b1, b2 ~6e-5 as differences of O(1) polynomial coefficients:
    # measured 2-7e-12 relative on Table 1, hence 1e-10 (not 1e-12) here
    np.testing.assert_allclose(arx_from_physical(m, d, c, dt), ref, rtol=1e-10, atol=0)


@pytest.mark.parametrize("m, d, c, dt", [TABLE1, TABLE2], ids=TWO_IDS)
def test_eq5c_as_printed_is_wrong_and_corrected_form_holds(m, d, c, dt):
    # pins the erratum decision in estimators/arx.py
    delta, w02 = d / (2 * m), c / m
    wd = math.sqrt(w02 - delta**2)
    E, C, S = math.exp(delta * dt), math.cos(wd * dt), math.sin(wd * dt)
    b2_ref = _arx_reference(m, d, c, dt)[2]
    b2_printed = E / (m * w02) * (delta * S - wd * C + 1 / E)  # (5c) as printed
    b2_corrected = E / (m * w02) * (delta / wd * S - C + 1 / E)
    # printed form is off by a factor 6.7 (Table 2) to -9e6 (Table 1): not rounding
    assert abs(b2_printed / b2_ref - 1) > 1.0
    # corrected bracket (delta/omega_d) S - C + 1/E: algebraic identity, rtol 1e-12
    np.testing.assert_allclose(b2_corrected, b2_ref, rtol=1e-12)
    np.testing.assert_allclose(arx_from_physical(m, d, c, dt)[2], b2_ref, rtol=1e-12)


# ---------------------------------------------------------------------------
# ARX -> (m, d, c)
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("m, d, c, dt", [TABLE1, TABLE2] + TABLE1_CORNERS,
                         ids=["table1-mid", "table2-linear"] + CORNER_IDS)
def test_arx_to_physical_zoh_round_trip(m, d, c, dt):
    got = arx_to_physical(arx_from_physical(m, d, c, dt), dt, "zoh")
    # inverse map loses ~eps/(omega_d dt)^2 and eps/(delta dt) (acos, log near 1):
    # ~1e-13 measured, 1e-9 leaves margin for the extreme corners
    np.testing.assert_allclose(got, (m, d, c), rtol=1e-9)


def test_arx_to_physical_zoh_overdamped_from_scipy():
    # overdamped (real positive discrete poles): the acosh branch
    m, d, c, dt = 1.0, 10.0, 1.0, 0.042
    got = arx_to_physical(_arx_reference(m, d, c, dt), dt, "zoh")
    # inverse of an exact map; acosh near 1 costs a few digits
    np.testing.assert_allclose(got, (m, d, c), rtol=1e-8)


@pytest.mark.parametrize("theta", [
    (-1.0, -0.5, 1e-5, 1e-5),     # a0 <= 0: no real delta
    (2.5, 1.0, 1e-5, 1e-5),       # cos(omega_d dt) < -1: negative real poles
    (-2.0, 1.0, 1e-5, -1e-5),     # b1 + b2 = 0: no DC gain
    (np.nan, 1.0, 1e-5, 1e-5),    # not finite
], ids=["a0-negative", "negative-real-poles", "zero-gain", "nan"])
def test_arx_to_physical_returns_nan_without_continuous_equivalent(theta):
    assert np.all(np.isnan(arx_to_physical(theta, 3.6e-6, "zoh")))


# Tustin conversion, derived here independently of rtcontrol:
#   Multiply (4b) by z^2:  X(z) (1 + a1 z + a0 z^2) = U(z) (b2 + b1 z).
#   Insert z = (2 + s D)/(2 - s D) (D = dt) and multiply by (2 - s D)^2:
#     X(s) [ (1 - a1 + a0) D^2 s^2 + 4 (a0 - 1) D s + 4 (1 + a1 + a0) ]
#       = U(s) (2 - s D) (2 (b1 + b2) + (b1 - b2) D s).
#   The right-hand side is second order in s; keeping only its DC value
#   4 (b1 + b2) and comparing with (3b) times m, (m s^2 + d s + c) X = U:
#     m_T = D^2 (1 - a1 + a0) / (4 (b1 + b2)),
#     d_T = D (a0 - 1) / (b1 + b2),
#     c_T = (1 + a1 + a0) / (b1 + b2).
#   With the ZOH coefficients (5): a1 = -2EC, a0 = E^2, and b1 + b2 =
#   (1 + a1 + a0)/c (ZOH preserves the DC gain 1/c), so
#     c_T = c,
#     m_T / m = w0^2 D^2 (1 + 2EC + E^2) / (4 (1 - 2EC + E^2)),
#     d_T / d = w0^2 D (E^2 - 1) / (2 delta (1 - 2EC + E^2)).
#   For delta -> 0 (theta = w0 D): m_T/m = (theta/2)^2 cot^2(theta/2)
#   = 1 - theta^2/6 + O(theta^4) and d_T/d = (theta/2)^2 / sin^2(theta/2)
#   = 1 + theta^2/12 + O(theta^4): the bias is O((w0 dt)^2).
def _tustin_from_arx(theta, dt):
    a1, a0, b2, b1 = theta
    g = b1 + b2
    return np.array([dt**2 * (1 - a1 + a0) / (4 * g), dt * (a0 - 1) / g,
                     (1 + a1 + a0) / g])


def _tustin_from_physical(m, d, c, dt):
    delta, w02 = d / (2 * m), c / m
    wd = math.sqrt(w02 - delta**2)
    E, C = math.exp(delta * dt), math.cos(wd * dt)
    den = 1 - 2 * E * C + E**2
    return np.array([m * w02 * dt**2 * (1 + 2 * E * C + E**2) / (4 * den),
                     d * w02 * dt * (E**2 - 1) / (2 * delta * den), c])


@pytest.mark.parametrize("m, d, c, dt", [TABLE1] + TABLE1_CORNERS,
                         ids=["table1-mid"] + CORNER_IDS)
def test_tustin_conversion_bias_and_closed_form(m, d, c, dt):
    theta = _arx_reference(m, d, c, dt)
    got = np.array(arx_to_physical(theta, dt, "tustin"))
    # same formula evaluated twice in float64: rtol 1e-12
    np.testing.assert_allclose(got, _tustin_from_arx(theta, dt), rtol=1e-12)
    # closed form in (m, d, c): 1 - 2EC + E^2 ~ (w0 dt)^2 costs ~2 digits
    np.testing.assert_allclose(got, _tustin_from_physical(m, d, c, dt), rtol=1e-10)
    bias = got / np.array([m, d, c]) - 1
    # Table 1: (w0 dt)^2 <= 5.7e-3, so |bias| <= (w0 dt)^2/6 < 1e-3
    assert np.all(np.abs(bias) < 1e-3), bias
    theta2 = (math.sqrt(c / m) * dt) ** 2
    # leading order of the derivation; 2 % covers O(theta^4) and delta/w0 <= 0.09 terms
    np.testing.assert_allclose(bias[:2], [-theta2 / 6, theta2 / 12], rtol=0.02)


# ---------------------------------------------------------------------------
# Fading memory: window length
# ---------------------------------------------------------------------------
def _rows_brute_force(r, tau):
    N = 5  # N > 4
    while not r**N < tau:
        N += 1
    return N + 1  # rows n = 0 ... N


def test_window_rows_table1():
    assert window_rows(0.8, 2e-5) == 50  # r**49 = 1.78e-5 < 2e-5 < r**48 = 2.23e-5


@pytest.mark.parametrize("r, tau", [
    (0.8,  2e-5),
    (0.5,  0.1),          # r**4 < tau already: N > 4 forces N = 5
    (0.9,  1e-3),
    (0.99, 1e-6),
    (0.3,  1e-9),
    (0.999, 0.5),
    (0.8,  0.8**10),      # tau == r**10 exactly: strict '<' needs N = 11
    (0.5,  0.5**7),       # same boundary on a power of two
], ids=["table1", "floor-N5", "r0.9", "r0.99", "r0.3", "r0.999", "boundary-0.8^10",
        "boundary-0.5^7"])
def test_window_rows_definition(r, tau):
    assert window_rows(r, tau) == _rows_brute_force(r, tau)


@pytest.mark.parametrize("r", [0.0, 1.0, 1.2, -0.5], ids=["0", "1", "1.2", "-0.5"])
def test_window_rows_rejects_r_outside_open_interval(r):
    message = rf"r must be in the open interval \(0, 1\); got r={r}"
    with pytest.raises(ValueError, match=message):
        window_rows(r, 2e-5)


def test_fading_weights_oldest_first():
    w = fading_weights(0.8, 50)
    # r**n with n = 49 (oldest row) ... 0 (newest row, weight 1)
    # the same powers computed two ways: rtol 1e-14
    np.testing.assert_allclose(w, 0.8 ** np.arange(49, -1, -1), rtol=1e-14)
    assert w[-1] == 1.0


# ---------------------------------------------------------------------------
# arx_solve / estimate_linear on exact ZOH samples
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("k_end", [L_TABLE1 - 1, 80, 119],
                         ids=["first-window", "k80", "k119"])
def test_arx_solve_recovers_parameters_on_exact_samples(recording, k_end):
    t, u, y = recording
    window = slice(k_end - L_TABLE1 + 1, k_end + 1)
    theta, cond = arx_solve(y[window], u[window], 0.8)
    # noise-free: cond (1e3-1e4) x eps in theta
    np.testing.assert_allclose(theta, _arx_reference(M_X, D_X, C_X, DT_X), rtol=1e-9)
    assert 1 < cond < 1e8
    got = arx_to_physical(theta, DT_X, "zoh")
    # cond x eps, amplified ~1/(delta dt) ~ 1e3 in d by the log: <= 1e-6
    np.testing.assert_allclose(got, (M_X, D_X, C_X), rtol=1e-6)


def test_estimate_linear_recovers_parameters(recording):
    t, u, y = recording
    res = estimate_linear(t, u, y, r=0.8, tau=2e-5, conversion="zoh")
    assert set(res) >= {"t", "m_hat", "d_hat", "c_hat", "cond"}
    # no estimate before the first full window (row L-1 is the first)
    for key in ("m_hat", "d_hat", "c_hat", "cond"):
        assert np.all(np.isnan(res[key][:L_TABLE1 - 1])), key
    rows = slice(L_TABLE1 - 1, None)
    for key, true in (("m_hat", M_X), ("d_hat", D_X), ("c_hat", C_X)):
        # same bound as arx_solve above: noise-free, cond x eps x 1e3
        np.testing.assert_allclose(res[key][rows], true, rtol=1e-6, err_msg=key)


def _bad_recording(kind):
    t, u, y = _exact_samples(120)
    if kind == "lengths":
        return t, u[:-1], y
    if kind == "nan-y":
        y = y.copy()
        y[17] = np.nan
        return t, u, y
    if kind == "non-uniform":
        t = t.copy()
        t[31] += 0.3 * DT_X  # one sample late: steps 30->31 and 31->32 are off
        return t, u, y
    if kind == "too-few":
        return t[:40], u[:40], y[:40]
    raise AssertionError(kind)


@pytest.mark.parametrize("kind, message", [
    ("lengths",     r"arrays must have equal lengths; "
                    r"got len\(t\)=120, len\(u\)=119, len\(y\)=120"),
    ("nan-y",       r"y must be finite; got y\[17\]=\S*nan\S* \(row 17"),
    ("non-uniform", r"t must be a uniform grid .* between rows 30 and 31"),
    ("too-few",     r"data must have at least window_rows\(r=0.8, tau=2e-05\) "
                    r"\+ 2 = 52 samples; got 40"),
], ids=["lengths", "nan-y", "non-uniform", "too-few"])
def test_estimate_linear_rejects_bad_data(kind, message):
    # nan-y: the row is the contract; the value prints as np.float64(nan) under
    # numpy 2 (`{a[i]!r}` in _validation.check_finite_array), hence \S*nan\S*
    t, u, y = _bad_recording(kind)
    with pytest.raises(ValueError, match=message):
        estimate_linear(t, u, y)


@pytest.mark.parametrize("setting, message", [
    ({"r": 1.2},              r"r must be in the open interval \(0, 1\); got r=1.2"),
    ({"r": 0.0},              r"r must be in the open interval \(0, 1\); got r=0.0"),
    ({"tau": 1.5},            r"tau must be in the open interval \(0, 1\); "
                              r"got tau=1.5"),
    ({"conversion": "euler"}, r"conversion must be one of 'zoh', 'tustin'; "
                              r"got conversion='euler'"),
], ids=["r=1.2", "r=0", "tau=1.5", "conversion"])
def test_estimate_linear_rejects_bad_settings(recording, setting, message):
    t, u, y = recording
    with pytest.raises(ValueError, match=message):
        estimate_linear(t, u, y, **setting)


# ---------------------------------------------------------------------------
# Block vs offline: same kernel, one sample of delay
# ---------------------------------------------------------------------------
def test_arx_estimator_signal_names():
    est = arx_estimator(DT_X)
    assert est.dt == DT_X
    assert est.input_labels == ["y", "u"]
    assert est.output_labels == ["m_hat", "d_hat", "c_hat", "cond", "valid", "m_se",
                                 "d_se", "c_se", "w0_se"]
    # recursive fit (arx_update): two previous samples of y and u, [R | Q^T b]
    # (4 x 5), count, the twice-weighted factor, innovation sum and count, nine outputs
    assert est.nstates == 4 + 20 + 1 + 20 + 2 + 9


def test_arx_estimator_block_equals_offline(recording):
    t, u, y = recording
    offline = estimate_linear(t, u, y)
    resp = ct.input_output_response(arx_estimator(DT_X), t, np.vstack([y, u]))
    out = resp.outputs
    # block output at sample k = offline row k-1
    valid_ref = np.isfinite(offline["m_hat"][:-1])
    np.testing.assert_array_equal(out[4, 1:], valid_ref.astype(float))
    assert out[4, 0] == 0.0
    # first estimate one sample after offline row L-1
    assert np.flatnonzero(out[4])[0] == L_TABLE1
    for i, key in enumerate(("m_hat", "d_hat", "c_hat", "cond")):
        # same kernel on the same data: rtol 1e-12
        np.testing.assert_allclose(out[i, 1:][valid_ref], offline[key][:-1][valid_ref],
                                   rtol=1e-12, err_msg=key)
    # "no estimate" reads 0 in the block (python-control cannot carry NaN)
    np.testing.assert_array_equal(out[:3, :L_TABLE1], 0.0)


@pytest.mark.parametrize("setting, message", [
    ({"r": 1.2},              r"r must be in the open interval \(0, 1\); got r=1.2"),
    ({"conversion": "euler"}, r"conversion must be one of 'zoh', 'tustin'"),
    ({"dt": 0.0},             r"dt must be positive and finite; got dt=0.0"),
], ids=["r=1.2", "conversion", "dt=0"])
def test_arx_estimator_rejects_bad_settings(setting, message):
    kwargs = {"dt": DT_X, **setting}
    with pytest.raises(ValueError, match=message):
        arx_estimator(kwargs.pop("dt"), **kwargs)


# ---------------------------------------------------------------------------
# weighted_lstsq
# ---------------------------------------------------------------------------
def _qr_weighted_solve(A, b, w):
    """Independent solution of min ||diag(w)(A theta - b)|| by Householder QR."""
    Q, R = np.linalg.qr(A * w[:, None])
    return np.linalg.solve(R, Q.T @ (b * w))


@pytest.mark.parametrize("col_scales", [
    (1.0, 1.0, 1.0, 1.0),
    (1e-2, 1.0, 1e-5, 1e-5),     # ARX-like: y ~ 1e-2 m, u-columns ~ 1e-5 relative
    (1e-9, 1e3, 1.0, 1e-6),
], ids=["unit", "arx-like", "wild"])
def test_weighted_lstsq_matches_qr(rng, col_scales):
    A = rng.standard_normal((50, 4)) * np.asarray(col_scales)
    theta_true = rng.standard_normal(4) / np.asarray(col_scales)
    b = A @ theta_true + 1e-3 * rng.standard_normal(50)  # inconsistent system
    w = fading_weights(0.8, 50)
    theta, cond = weighted_lstsq(A, b, w)
    # two backward-stable solvers of a well-conditioned (after scaling) problem
    np.testing.assert_allclose(theta, _qr_weighted_solve(A, b, w), rtol=1e-10)
    Aw = A * w[:, None]
    cond_ref = np.linalg.cond(Aw / np.linalg.norm(Aw, axis=0))
    np.testing.assert_allclose(cond, cond_ref, rtol=1e-10)  # SVD ratio vs SVD ratio


def test_weighted_lstsq_zero_column_gives_nan(rng):
    A = rng.standard_normal((20, 4))
    A[:, 2] = 0.0
    theta, cond = weighted_lstsq(A, rng.standard_normal(20), np.ones(20))
    assert theta.shape == (4,)
    assert np.all(np.isnan(theta))
    assert cond == math.inf


def test_scaled_svd_factors_the_column_scaled_matrix(rng):
    A = rng.standard_normal((30, 3)) * np.array([1e-6, 1.0, 1e4])
    scale, U, sv, Vt = scaled_svd(A)
    np.testing.assert_allclose(scale, np.linalg.norm(A, axis=0), rtol=1e-14)
    # unit columns: backward-stable SVD, errors of a few eps of the norm 1
    np.testing.assert_allclose((U * sv) @ Vt, A / scale, rtol=0, atol=1e-14)
    assert np.all(np.diff(sv) <= 0)
    b = rng.standard_normal(30)
    theta, cond = scaled_solve((scale, U, sv, Vt), b)
    np.testing.assert_allclose(theta, _qr_weighted_solve(A, b, np.ones(30)),
                               rtol=1e-10)
    # rcond 1: every system counts as rank deficient
    theta, cond = scaled_solve((scale, U, sv, Vt), b, rcond=1.0)
    assert np.all(np.isnan(theta)) and cond == math.inf


def test_weighted_lstsq_rank_deficient_gives_nan(rng):
    A = rng.standard_normal((20, 4))
    A[:, 3] = 2.0 * A[:, 1]  # dependent columns
    theta, cond = weighted_lstsq(A, rng.standard_normal(20), np.ones(20))
    assert np.all(np.isnan(theta))
    assert cond == math.inf
