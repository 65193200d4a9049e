"""Batch identification from recordings (user models), and validation.

Recordings are built independently of rtcontrol: solve_ivp (DOP853, rtol
1e-11) of a cubic stiffening oscillator with a constant force, driven by a
smooth multisine, sensor noise sigma = 1e-3 * sqrt(2) * RMS(x), at ~10 and
~100 samples per period.
"""

import numpy as np
import pytest
import scipy.integrate

from rtcontrol.identification import batch_estimate, simulate_model, validate
from rtcontrol.models import Model, Term

TRUTH = {"m": 1.0, "d": 0.05, "k1": 1.0, "k3": 0.5, "p0": 0.1}
MODEL = Model((Term(("m",), 2, (0.0, 1.0)), Term(("d",), 1, (0.0, 1.0)),
               Term(("k1",), 0, (0.0, 1.0)), Term(("k3",), 0, (0.0, 0.0, 0.0, 1.0)),
               Term(("p0",), 0, (1.0,))))
PARTS = [(0.3, 0.7, 0.0), (0.25, 1.1, 1.0), (0.2, 1.6, 2.0), (0.1, 0.4, 0.5)]
OTHER = [(0.35, 0.8, 0.3), (0.2, 1.3, 1.2), (0.15, 0.5, 2.2)]


def recording(spp, parts=PARTS, periods=60):
    m, d, k1, k3, p0 = TRUTH.values()
    t = np.arange(int(periods * spp)) * 2 * np.pi / spp

    def u_of(tt):
        return sum(a * np.sin(w * tt + p) for a, w, p in parts)

    def rhs(tt, z):
        return [z[1], (u_of(tt) - d * z[1] - k1 * z[0] - k3 * z[0] ** 3 - p0) / m]

    sol = scipy.integrate.solve_ivp(rhs, (0, t[-1]), [0.5, 0.0], t_eval=t,
                                    method="DOP853", rtol=1e-11, atol=1e-12)
    x = sol.y[0]
    return t, u_of(t), x, 1e-3 * np.sqrt(2) * np.sqrt(np.mean(x**2))


@pytest.fixture(scope="module", params=[10, 100],
                ids=["10-per-period", "100-per-period"])
def data(request):
    return request.param, recording(request.param)


def test_batch_estimates_within_half_a_percent(data):
    spp, (t, u, x, sigma) = data
    y = x + sigma * np.random.default_rng(7).standard_normal(x.size)
    est = batch_estimate(MODEL, t, u, y)
    for name, truth in TRUTH.items():
        assert abs(est.params_[name] / truth - 1) <= 5e-3, (name, est.params_[name])
    assert est.n_windows_ >= 20 and est.cond_ < 100


def test_standard_errors_cover_the_truth(data):
    # 20 noise seeds: truth within +-2 standard errors in >= 80 % of cases
    spp, (t, u, x, sigma) = data
    hits = dict.fromkeys(TRUTH, 0)
    values, errors = [], []
    for seed in range(20):
        y = x + sigma * np.random.default_rng(100 + seed).standard_normal(x.size)
        est = batch_estimate(MODEL, t, u, y)
        values.append([est.params_[n] for n in TRUTH])
        errors.append([est.stderr_[n] for n in TRUTH])
        for name, truth in TRUTH.items():
            hits[name] += abs(est.params_[name] - truth) <= 2 * est.stderr_[name]
    assert min(hits.values()) >= 16, hits
    # and the errors are not simply inflated: mean reported / observed spread
    # (measured 0.8-1.05; a 20-sample spread is itself uncertain by ~16 %)
    ratio = np.mean(errors, axis=0) / np.std(values, axis=0, ddof=1)
    assert np.all((ratio > 0.5) & (ratio < 2.0)), ratio


def test_table_2_cosines_fail_at_10_samples_per_period():
    # the reason for the default weighting functions: measured 10 % in d
    t, u, x, sigma = recording(10)
    est = batch_estimate(MODEL, t, u, x, weights="cosine", quadrature="simpson", n_w=4)
    assert abs(est.params_["d"] / TRUTH["d"] - 1) > 0.02


def test_validation_on_a_second_recording(data):
    spp, (t, u, x, sigma) = data
    y = x + sigma * np.random.default_rng(1).standard_normal(x.size)
    est = batch_estimate(MODEL, t, u, y)
    t2, u2, x2, _ = recording(spp, OTHER)
    y2 = x2 + sigma * np.random.default_rng(2).standard_normal(x2.size)
    theta = [est.params_[n] for n in MODEL.unknowns]
    val = validate(MODEL, theta, t2, u2, y2)
    assert val["rel_rms"] < 0.02  # issue: below 2 % of the output's RMS
    np.testing.assert_allclose(val["x0"], x2[0], atol=5 * sigma)


def test_simulation_reproduces_the_true_model():
    t, u, x, _ = recording(100, periods=10)
    xs = simulate_model(MODEL, list(TRUTH.values()), t, u, 0.5, 0.0)
    # band-limited input (its ends continued by linear prediction) + RK4:
    # measured 7.5e-7 against an amplitude of ~0.6
    np.testing.assert_allclose(xs, x, atol=2e-5)


def test_bad_records_and_models():
    t, u, x, _ = recording(100, periods=3)
    with pytest.raises(ValueError, match="at least 7 windows"):
        batch_estimate(MODEL, t, u, x, M=182)
    with pytest.raises(ValueError, match="input must be one of"):
        batch_estimate(MODEL, t, u, x, input="linear")
    y = x.copy()
    y[5] = np.nan
    with pytest.raises(ValueError, match=r"y must be finite; got y\[5\]"):
        batch_estimate(MODEL, t, u, y)
    no_ddx = Model((Term(("c",), 0, (0.0, 1.0)),))
    with pytest.raises(ValueError, match="no ddx term"):
        simulate_model(no_ddx, [1.0], t, u, 0.0, 0.0)


def test_band_limited_keeps_the_samples_in_place():
    from rtcontrol.identification import band_limited

    t = np.arange(400) * 0.1
    u = np.sin(0.9 * t) + 0.3 * np.cos(2.1 * t)
    for factor in (2, 16):
        tf, uf = band_limited(t, u, factor)
        np.testing.assert_allclose(tf[::factor], t, rtol=0, atol=1e-12)
        # interior: the pass band of the Kaiser(12) filter is flat to ~1e-6
        np.testing.assert_allclose(uf[::factor][20:-20], u[20:-20], atol=1e-5)
        mid = np.sin(0.9 * tf) + 0.3 * np.cos(2.1 * tf)
        np.testing.assert_allclose(uf[20 * factor:-20 * factor],
                                   mid[20 * factor:-20 * factor], atol=1e-5)


def test_band_limited_continues_a_multisine_at_the_ends():
    # linear prediction continues a sum of tones exactly, so the first and
    # last intervals are interpolated as well as the interior (odd reflection
    # left ~1e-2 of u there at 10 samples per period)
    from rtcontrol.identification import band_limited

    t = np.arange(600) * 2 * np.pi / 10

    def u_of(tt):
        return sum(a * np.sin(w * tt + p) for a, w, p in PARTS)

    tf, uf = band_limited(t, u_of(t), 16)
    np.testing.assert_allclose(uf, u_of(tf), atol=1e-5)


def test_band_limited_falls_back_where_prediction_runs_away():
    # a step is no sum of tones: the ends are reflected, the samples kept
    from rtcontrol.identification import band_limited

    t = np.arange(400) * 0.1
    u = np.where(t < 20, 0.0, 1.0) + 1e-3 * np.random.default_rng(3).standard_normal(400)
    tf, uf = band_limited(t, u, 8)
    np.testing.assert_allclose(uf[::8], u, atol=0.2)  # Gibbs ringing at the step
    assert np.abs(uf).max() < 1.3


def test_held_input_simulation_matches_the_exact_zoh_map():
    import scipy.signal

    m, d, c, dt = 1.0, 0.1, 2.0, 0.05
    linear = Model((Term(("m",), 2, (0.0, 1.0)), Term(("d",), 1, (0.0, 1.0)),
                    Term(("c",), 0, (0.0, 1.0))))
    t = np.arange(300) * dt
    u = np.sign(np.sin(0.7 * t))  # a staircase, really held
    A, B = np.array([[0, 1], [-c / m, -d / m]]), np.array([[0], [1 / m]])
    sysd = scipy.signal.cont2discrete((A, B, np.array([[1.0, 0]]), np.zeros((1, 1))),
                                      dt, "zoh")
    _, y, _ = scipy.signal.dlsim(sysd[:4] + (dt,), u, x0=[0.3, 0.0])
    xs = simulate_model(linear, [m, d, c], t, u, 0.3, 0.0, input="zoh")
    np.testing.assert_allclose(xs, y[:, 0], atol=1e-9)  # RK4, 8 sub-steps: ~1e-11


def test_unidentifiable_and_unexcited_models_are_refused():
    t, u, x, _ = recording(100, periods=20)
    twice = Model((Term(("m",), 2, (0.0, 1.0)), Term(("c",), 0, (0.0, 1.0)),
                   Term(("c2",), 0, (0.0, 1.0))))
    with pytest.raises(ValueError, match="c, c2 are not separately identifiable"):
        batch_estimate(twice, t, u, x)
    with pytest.raises(ValueError, match="u does not excite the windows"):
        batch_estimate(MODEL, t, np.zeros_like(u), x)
