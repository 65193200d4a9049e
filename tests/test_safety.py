"""Tests of the safety logic (Section 3.4): Chebyshev low-pass, energy check, hold.

Conventions checked here:

- ``chebyshev_lowpass`` returns second-order sections, shape (n_sections, 6),
  with unit DC gain; ``sos_step(sos, zi, x)`` takes zi of shape
  (n_sections, 2, n_channels) and x of shape (n_channels,);
- ``energy_residual(y, u, m, d, c, dt)`` takes W + 1 samples, oldest first;
- the block ``safety_filter`` has inputs ``['y', 'u', 'm_hat', 'd_hat',
  'c_hat', 'valid']`` and outputs ``['m_f', 'd_f', 'c_f', 'held']``; its
  outputs are read from the state (one sample after the inputs);
- trust rule (module docstring of rtcontrol.safety): valid and plausible
  (finite, within `trust_ratio` of nominal, underdamped), and energy
  residual <= energy_tol or below that of the trusted values; outputs are
  always plausible (checked by `_assert_plausible_outputs`).

python-control cannot pass a NaN between blocks (it reports an algebraic
loop), so the block's NaN/inf handling is tested by calling its update and
output functions directly: ``sys.updfcn(t, x, u, sys.params)``,
``sys.outfcn(t, x, u, sys.params)``.

References: ``scipy.signal.cheby1`` in zero-pole-gain form, evaluated by
hand; ``scipy.signal.sosfilt``; exact ZOH samples from
``scipy.signal.cont2discrete`` and a plain recursion.
"""

import math

import numpy as np
import pytest
import scipy.signal

from rtcontrol.safety import chebyshev_lowpass, energy_residual, safety_filter, sos_step

M1, D1, C1, DT1 = 1e-7, 3e-5, 30.0, 3.6e-6
W0_1 = math.sqrt(C1 / M1)
# Table 1 lower ends (the LinearScenario default nominal)
NOMINAL = {"m": 80e-9, "d": 1.91e-5, "c": 25.0}
NOMINAL_P = np.array([NOMINAL["m"], NOMINAL["d"], NOMINAL["c"]])
TRUTH = np.array([M1, D1, C1])


def _sos_response(sos, w):
    """H(e^{jw}) of second-order sections, evaluated directly."""
    zinv = np.exp(-1j * np.asarray(w))
    H = np.ones_like(zinv)
    for b0, b1, b2, a0, a1, a2 in sos:
        H *= (b0 + b1 * zinv + b2 * zinv**2) / (a0 + a1 * zinv + a2 * zinv**2)
    return H


def _zpk_response(z, p, k, w):
    """H(e^{jw}) = k prod(e^{jw} - z) / prod(e^{jw} - p)."""
    ejw = np.exp(1j * np.asarray(w))[:, None]
    return k * np.prod(ejw - z[None, :], axis=1) / np.prod(ejw - p[None, :], axis=1)


def _exact_samples(n, u, x0=(0.02, 0.0), m=M1, d=D1, c=C1, dt=DT1):
    """Exact ZOH samples of eq. (1) under the held input u (scipy's Phi, Gamma)."""
    A = np.array([[0.0, 1.0], [-c / m, -d / m]])
    B = np.array([[0.0], [1.0 / m]])
    Phi, Gamma, _, _, _ = scipy.signal.cont2discrete(
        (A, B, np.eye(2), np.zeros((2, 1))), dt, method="zoh")
    Gamma = Gamma.ravel()
    x = np.zeros((n, 2))
    x[0] = x0
    for k in range(n - 1):
        x[k + 1] = Phi @ x[k] + Gamma * u[k]
    return x[:, 0]


# ---------------------------------------------------------------------------
# Chebyshev low-pass and sos_step
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("order, ripple, cutoff", [
    (2, 0.5, 0.075),   # LinearScenario default
    (3, 0.5, 0.075),   # odd order: scipy's DC gain is already 1
    (4, 1.0, 0.2),
    (2, 3.0, 0.5),
], ids=["default", "odd-order", "order4", "ripple3dB"])
def test_chebyshev_lowpass_unit_dc_and_cheby1_shape(order, ripple, cutoff):
    sos = chebyshev_lowpass(order, ripple, cutoff)
    assert sos.shape == ((order + 1) // 2, 6)
    # DC gain exactly 1 up to rounding in a few products: rtol 1e-12
    np.testing.assert_allclose(_sos_response(sos, [0.0]), [1.0], rtol=1e-12)
    z, p, k = scipy.signal.cheby1(order, ripple, cutoff, output="zpk")
    w = np.linspace(0.0, math.pi, 257)
    H_ref = _zpk_response(z, p, k, w)
    H0 = H_ref[0].real
    # scipy's own DC gain: 10**(-ripple/20) for even orders, 1 for odd ones
    H0_expected = 10 ** (-ripple / 20) if order % 2 == 0 else 1.0
    np.testing.assert_allclose(H0, H0_expected, rtol=1e-12)
    # same filter up to the normalisation; zpk vs sos evaluation, rtol 1e-10
    np.testing.assert_allclose(_sos_response(sos, w), H_ref / H0, rtol=1e-10,
                               atol=1e-12 * np.max(np.abs(H_ref / H0)))


@pytest.mark.parametrize("order", [2, 3, 4], ids=["order2", "order3", "order4"])
def test_sos_step_iterated_equals_sosfilt(rng, order):
    sos = chebyshev_lowpass(order, 0.5, 0.075)
    ns, n, nch = sos.shape[0], 200, 3
    x = rng.standard_normal((n, nch)) * np.array([1.0, 1e-3, 50.0])
    # nonzero initial state, in sosfilt's layout for axis=0
    zi0 = rng.standard_normal((ns, 2, nch))
    y_ref, zf_ref = scipy.signal.sosfilt(sos, x, axis=0, zi=zi0)
    zi = zi0.copy()
    y = np.empty_like(x)
    for k in range(n):
        y[k], zi = sos_step(sos, zi, x[k])
    scale = np.max(np.abs(y_ref), axis=0)  # per channel; compare in those units
    # same transposed-DF-II recursion, possibly another operation order: rounding only
    np.testing.assert_allclose(y / scale, y_ref / scale, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(zi / scale, zf_ref / scale, rtol=1e-13, atol=1e-13)


# ---------------------------------------------------------------------------
# Energy balance
# ---------------------------------------------------------------------------
N_ENERGY = 25  # LinearScenario default window


@pytest.fixture(scope="module")
def oscillator_records():
    n = 120
    t = np.arange(n) * DT1
    free = np.zeros(n)
    # near-resonant drive plus a DC offset, held
    driven = 3e-5 * W0_1 * 0.02 * np.cos(W0_1 * t + 0.3) + 0.2
    # from rest under a large resonant force: the energy is all input work,
    # so the alignment of u with the position increments matters
    forced = 0.6 * np.cos(W0_1 * t)
    return {"free": (_exact_samples(n, free), free),
            "driven": (_exact_samples(n, driven), driven),
            "from-rest": (_exact_samples(n, forced, x0=(0.0, 0.0)), forced)}


# windows that start near a velocity zero, so the kinetic share changes a lot
# across the window and a wrong m is visible in the energy balance
@pytest.mark.parametrize("record, j0", [("free", 0), ("free", 60), ("driven", 30),
                                        ("from-rest", 0)],
                         ids=["free-j0", "free-j60", "driven-j30", "from-rest-j0"])
def test_energy_residual_true_vs_wrong_mass(oscillator_records, record, j0):
    y, u = oscillator_records[record]
    yw, uw = y[j0:j0 + N_ENERGY + 1], u[j0:j0 + N_ENERGY + 1]
    rho_true = energy_residual(yw, uw, M1, D1, C1, DT1)
    # discretisation residual ~(omega_0 dt)^2 = 3.9e-3 at most (finite differences)
    assert 0 <= rho_true < 5e-3, rho_true
    for factor in (0.7, 1.3):
        rho_wrong = energy_residual(yw, uw, factor * M1, D1, C1, DT1)
        # 30 % of a kinetic-energy change of order E: clearly above energy_tol = 0.05
        assert rho_wrong > 0.05, (factor, rho_wrong)


def test_energy_residual_empty_window_is_inf():
    y = np.zeros(N_ENERGY + 1)
    assert energy_residual(y, np.zeros_like(y), M1, D1, C1, DT1) == math.inf


# ---------------------------------------------------------------------------
# The safety block, driven through its own update/output functions
# ---------------------------------------------------------------------------
W1 = N_ENERGY + 1  # samples in the energy window; first decision at sample W1 - 1


def _run_block(sys, y, u, candidates, valid):
    """Iterate the block by hand; return outputs after each update, shape (n, 4)."""
    x = np.zeros(sys.nstates)
    outs = []
    for k in range(len(y)):
        uin = np.array([y[k], u[k], *candidates[k], valid[k]], dtype=float)
        x = np.asarray(sys.updfcn(k * DT1, x, uin, sys.params), dtype=float)
        y_out = sys.outfcn((k + 1) * DT1, x, uin, sys.params)
        outs.append(np.asarray(y_out, dtype=float))
    return np.array(outs)


def _drive_input(n):
    t = np.arange(n) * DT1
    # resonant drive keeping Table 1's amplitude 0.02 m: F = d omega_0 x
    return 3e-5 * W0_1 * 0.02 * np.cos(W0_1 * t + 0.3)


@pytest.fixture(scope="module")
def drive():
    u = _drive_input(400)
    return _exact_samples(400, u), u


def _assert_plausible_outputs(out, nominal, ratio=10.0):
    """Documented output invariant: finite, positive, within `ratio`, underdamped."""
    p = out[:, :3]
    nom = np.array([nominal["m"], nominal["d"], nominal["c"]])
    assert np.all(np.isfinite(out))
    assert np.all(p > 0)
    assert np.all(p >= nom / ratio) and np.all(p <= nom * ratio)
    assert np.all(p[:, 1] ** 2 < 4 * p[:, 0] * p[:, 2])
    assert set(np.unique(out[:, 3])) <= {0.0, 1.0}


def test_safety_filter_signal_names():
    sf = safety_filter(DT1, NOMINAL)
    assert sf.dt == DT1
    assert sf.input_labels == ["y", "u", "m_hat", "d_hat", "c_hat", "valid"]
    assert sf.output_labels == ["m_f", "d_f", "c_f", "held"]
    assert sf.params["energy_tol"] == 0.05


def test_safety_filter_zero_state_outputs_nominal():
    sf = safety_filter(DT1, NOMINAL)
    out = sf.outfcn(0.0, np.zeros(sf.nstates), np.zeros(6), sf.params)
    # zero state means "at nominal, nothing trusted": exact by construction
    np.testing.assert_allclose(out, [*NOMINAL_P, 1.0], rtol=1e-15)


BAD_CANDIDATES = [
    ((np.nan, D1, C1),          1.0),
    ((M1, -D1, C1),             1.0),
    ((M1, D1, 0.0),             1.0),
    ((np.inf, D1, C1),          1.0),
    ((M1, D1, -np.inf),         1.0),
    ((M1, D1, C1),              0.0),   # the truth, but flagged invalid
    ((20 * NOMINAL["m"], D1, C1), 1.0),  # outside trust_ratio = 10 of nominal
]
BAD_IDS = ["nan-m", "negative-d", "zero-c", "inf-m", "minus-inf-c", "invalid-flag",
           "outside-trust-ratio"]


@pytest.mark.parametrize("cand, valid", BAD_CANDIDATES, ids=BAD_IDS)
def test_safety_filter_rejects_invalid_candidates(drive, cand, valid):
    y, u = drive
    n = 80  # energy window (26 samples) full well before the end
    sf = safety_filter(DT1, NOMINAL)
    out = _run_block(sf, y[:n], u[:n], [cand] * n, [valid] * n)
    _assert_plausible_outputs(out, NOMINAL)
    np.testing.assert_array_equal(out[:, 3], 1.0)  # held at every sample
    # nothing trusted: outputs stay at nominal (zero filter state, no rounding)
    np.testing.assert_allclose(out[:, :3], np.tile(NOMINAL_P, (n, 1)), rtol=1e-15)


def test_safety_filter_rejects_overdamped_truth():
    # an overdamped plant passes the energy balance (it is the truth) but is
    # not a resonance to track: the plausibility guard must hold nominal
    m, c = M1, C1
    d = 4 * math.sqrt(m * c)  # damping ratio 2
    n = 80
    u = 0.2 * np.cos(W0_1 * np.arange(n) * DT1)
    y = _exact_samples(n, u, m=m, d=d, c=c)
    nominal = {"m": m, "d": d / 4, "c": c}  # damping ratio 0.5: a valid nominal
    # premise: the energy check alone would accept it (residual ~5e-5 measured)
    assert energy_residual(y[:W1], u[:W1], m, d, c, DT1) < 0.05
    sf = safety_filter(DT1, nominal)
    out = _run_block(sf, y, u, [(m, d, c)] * n, [1.0] * n)
    np.testing.assert_array_equal(out[:, 3], 1.0)
    np.testing.assert_allclose(out[:, 1], d / 4, rtol=1e-15)  # nominal d, untouched


def test_safety_filter_refuses_an_overdamped_nominal():
    with pytest.raises(ValueError, match=r"nominal \(m, d, c\) must be an underdamped"):
        safety_filter(DT1, {"m": M1, "d": 4 * math.sqrt(M1 * C1), "c": C1})


def _predicted_held(y, u, cand, nominal, tol=0.05):
    """`held` per the documented rule for a constant, plausible candidate.

    Trusted at sample k (k >= W1 - 1, window y[k-W1+1 .. k]) if
    rho(cand) <= tol, or rho(cand) < rho(trusted) with trusted = nominal until
    the first acceptance and = cand afterwards (then only rho <= tol counts).
    """
    held = np.ones(y.size)
    accepted_once = False
    for k in range(W1 - 1, y.size):
        yw, uw = y[k - W1 + 1:k + 1], u[k - W1 + 1:k + 1]
        rho = energy_residual(yw, uw, *cand, DT1)
        trusted = cand if accepted_once else nominal
        if rho <= tol or rho < energy_residual(yw, uw, *trusted, DT1):
            held[k] = 0.0
            accepted_once = True
    return held


@pytest.mark.parametrize("cand_factor, nominal", [
    ((1.0, 1.0, 1.0), NOMINAL),
    ((1.3, 1.0, 1.0), NOMINAL),
    ((1.3, 1.0, 1.0), {"m": M1, "d": D1, "c": C1}),
    ((1.0, 1.5, 0.9), {"m": M1, "d": D1, "c": C1}),
], ids=["truth-vs-table1-nominal", "m+30%-vs-table1-nominal", "m+30%-vs-truth",
        "d+50%-c-10%-vs-truth"])
def test_safety_filter_held_follows_trust_rule(drive, cand_factor, nominal):
    y, u = drive
    n = 200
    cand = TRUTH * np.array(cand_factor)
    nom = np.array([nominal["m"], nominal["d"], nominal["c"]])
    sf = safety_filter(DT1, nominal)
    out = _run_block(sf, y[:n], u[:n], [cand] * n, [1.0] * n)
    np.testing.assert_array_equal(out[:, 3], _predicted_held(y[:n], u[:n], cand, nom))
    _assert_plausible_outputs(out, nominal)


def test_safety_filter_rejects_wrong_mass_at_suitable_window(drive):
    # the first full window starts at v = 0 (x0 = 0.02, v0 = 0): the kinetic
    # share changes by ~E across it, so a 30 % wrong m fails the balance; held
    # values (nominal = truth) explain it better
    y, u = drive
    sf = safety_filter(DT1, {"m": M1, "d": D1, "c": C1})
    out = _run_block(sf, y[:W1], u[:W1], [TRUTH * [1.3, 1, 1]] * W1, [1.0] * W1)
    assert energy_residual(y[:W1], u[:W1], 1.3 * M1, D1, C1, DT1) > 0.05  # premise
    assert out[-1, 3] == 1.0
    # trusted = nominal = truth, unchanged
    np.testing.assert_allclose(out[-1, :3], TRUTH, rtol=1e-15)


def test_safety_filter_accepts_truth_and_converges(drive):
    y, u = drive
    n = y.size
    sf = safety_filter(DT1, NOMINAL)
    out = _run_block(sf, y, u, [TRUTH] * n, [1.0] * n)
    np.testing.assert_array_equal(out[:W1 - 1, 3], 1.0)  # held until the window is full
    np.testing.assert_array_equal(out[W1 - 1:, 3], 0.0)  # accepted from then on
    # unit-DC-gain filter driven by a constant: converged after ~370 samples
    # (poles at |z| ~ 0.9); measured 2e-12 relative
    np.testing.assert_allclose(out[-1, :3], TRUTH, rtol=1e-9)
    err = np.abs(out[:, 0] / M1 - 1)
    assert err[-1] < 1e-3 * err[W1]  # the error really decayed, not just started small


def test_safety_filter_holds_trusted_value_on_bad_candidates(drive):
    y, u = drive
    n = y.size
    sf = safety_filter(DT1, NOMINAL)
    cands = [TRUTH] * 300 + [(np.nan, np.inf, -1.0)] * (n - 300)
    out = _run_block(sf, y, u, cands, [1.0] * n)
    np.testing.assert_array_equal(out[300:, 3], 1.0)  # held after the switch
    # filter keeps being fed the last trusted value, so it stays at the truth
    # (converged to ~1e-9 by sample 300, see above)
    np.testing.assert_allclose(out[300:, :3], np.tile(TRUTH, (n - 300, 1)), rtol=1e-8)


def test_safety_filter_never_outputs_nan_or_inf(drive, rng):
    y, u = drive
    n = y.size
    pool = np.array([np.nan, np.inf, -np.inf, -1.0, 0.0, 1e308, 1e-308, 1.0])
    cands, valid = [], []
    with np.errstate(all="ignore"):  # the garbage itself overflows (1e308 * c)
        for k in range(n):
            if rng.random() < 0.3:
                cands.append(TRUTH * (1 + 0.5 * rng.standard_normal(3)))
            else:
                cands.append(TRUTH * rng.choice(pool, size=3))
            valid.append(float(rng.random() < 0.8))
        sf = safety_filter(DT1, NOMINAL)
        out = _run_block(sf, y, u, cands, valid)
    _assert_plausible_outputs(out, NOMINAL)
    assert 0 < np.sum(out[:, 3] == 0.0) < n  # some accepted, some held: both paths ran


def test_safety_filter_replaces_filter_overshoot_below_zero(drive):
    # nominal d 100x the truth (trust_ratio raised so that the truth is
    # plausible): the relative jump -0.99 overshoots by ~11 % in the
    # Chebyshev filter (order 2, 0.5 dB), i.e. below -1 => d_f <= 0; the
    # block must hand out the trusted value instead
    y, u = drive
    n = 150
    nominal = {"m": M1, "d": 100 * D1, "c": C1}  # still underdamped (d_crit = 3.5e-3)
    sf = safety_filter(DT1, nominal, trust_ratio=200.0)
    out = _run_block(sf, y[:n], u[:n], [TRUTH] * n, [1.0] * n)
    _assert_plausible_outputs(out, nominal, ratio=200.0)
    np.testing.assert_array_equal(out[W1 - 1:, 3], 0.0)  # truth accepted throughout
    # premise: the unprotected filter really goes below zero (else the test is void)
    first = W1 - 1  # first accepted sample
    e_step = (D1 / nominal["d"] - 1) * np.ones(n - first)
    step = scipy.signal.sosfilt(chebyshev_lowpass(), e_step)
    overshoot = np.flatnonzero(step < -1.0) + first
    assert overshoot.size > 0
    # replaced by the trusted value, not filtered (a filtered value would be <= 0);
    # trusted is stored relative to nominal: round trip costs ~eps d_nom/d = 100 eps
    np.testing.assert_allclose(out[overshoot, 1], D1, rtol=1e-12)
