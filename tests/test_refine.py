"""The simulation-error refinement of a user's model (`rtcontrol.refine`).

The recordings are `tests/test_identification.py`'s (solve_ivp of a cubic
stiffening oscillator with a constant force, a smooth multisine, 10 samples
per period, 60 periods), independent of rtcontrol; the second recording
(validation) has another multisine. Noise at 20 dB: sigma = 10 % of the
position's RMS, white or low-pass filtered. The coverage criteria count,
over seeds 1-20 and the 5 unknowns, the cases where the truth lies within
two reported standard errors (95 % for a Gaussian estimate with exact
standard errors; the criteria ask 85 % and 80 %).
"""

import math

import numpy as np
import pytest
import scipy.signal

import rtcontrol as rt
from rtcontrol.identification import validate
from rtcontrol.model_parser import ModelSyntaxError, parse_model

from test_identification import MODEL, OTHER, TRUTH, recording

NAMES = MODEL.unknowns
SEEDS = range(1, 21)


@pytest.fixture(scope="module")
def clean():
    t, u, x, _ = recording(10)
    t2, u2, x2, _ = recording(10, OTHER)
    return (t, u, x), (t2, u2, x2), 0.1 * math.sqrt(np.mean(x**2))


def _coverage(est) -> int:
    return sum(abs(est.params_[n] - TRUTH[n]) <= 2 * est.stderr_[n] for n in NAMES)


def _white(seed, n):
    return np.random.default_rng(seed).standard_normal(n)


def _lowpass(seed, n):
    """Gaussian noise through a 2nd-order Butterworth low-pass cut off at the
    resonance (a tenth of the sample rate), unit variance."""
    b, a = scipy.signal.butter(2, 0.2)
    w = scipy.signal.lfilter(b, a, _white(seed, n + 200))[200:]
    return w / w.std()


def test_refined_estimates_cover_the_truth_at_20_db(clean):
    (t, u, x), (t2, u2, x2), sigma = clean
    hits = {"modulating": 0, "refine": 0}
    worst = {"modulating": 0.0, "refine": 0.0}
    for seed in SEEDS:
        y = x + sigma * _white(seed, x.size)
        y2 = x2 + sigma * _white(1000 + seed, x2.size)
        start = rt.batch_estimate(MODEL, t, u, y)
        est = rt.refine(MODEL, t, u, y, start=start)
        assert est.method == "refine" and est.converged_
        for label, e in (("modulating", start), ("refine", est)):
            hits[label] += _coverage(e)
            val = validate(MODEL, [e.params_[n] for n in NAMES], t2, u2, y2)
            worst[label] = max(worst[label], val["rms"] / sigma)
    # measured: refine 96 %, worst validation 1.07 x the noise; the
    # modulating fit 76 % and 3.4 x
    msg = f"coverage within 2 SE {hits}, worst validation RMS / noise {worst}"
    assert hits["refine"] >= 85, msg
    assert worst["refine"] <= 1.1, msg
    assert worst["modulating"] > 1.1  # the reason for the refinement


def test_clustered_errors_cover_the_truth_in_coloured_noise(clean):
    (t, u, x), _, sigma = clean
    hits = {"modulating": 0, "refine": 0}
    for seed in SEEDS:
        y = x + sigma * _lowpass(seed, x.size)
        start = rt.batch_estimate(MODEL, t, u, y)
        hits["modulating"] += _coverage(start)
        hits["refine"] += _coverage(rt.refine(MODEL, t, u, y, start=start))
    # measured: refine 97 %, the modulating fit 68 %
    assert hits["refine"] >= 80, hits


def test_the_spread_over_seeds_matches_the_standard_errors(clean):
    # the errors are not simply inflated: mean reported / observed spread
    # (a 20-sample spread is itself uncertain by ~16 %; measured 0.9-1.4)
    (t, u, x), _, sigma = clean
    values, errors = [], []
    for seed in SEEDS:
        est = rt.refine(MODEL, t, u, x + sigma * _white(seed, x.size))
        values.append([est.params_[n] for n in NAMES])
        errors.append([est.stderr_[n] for n in NAMES])
    ratio = np.mean(errors, axis=0) / np.std(values, axis=0, ddof=1)
    assert np.all((ratio > 0.6) & (ratio < 1.8)), dict(zip(NAMES, ratio))


def test_noise_free_refinement_is_exact_to_1e_4(clean):
    (t, u, x), _, _ = clean
    start = rt.batch_estimate(MODEL, t, u, x)
    est = rt.refine(MODEL, t, u, x, start=start)
    rel = {n: est.params_[n] / TRUTH[n] - 1 for n in NAMES}
    first = {n: start.params_[n] / TRUTH[n] - 1 for n in NAMES}
    # measured: refine <= 8e-6 (RK4 with 8 sub-steps, the band-limited
    # input); the modulating fit ~1e-3
    assert max(map(abs, rel.values())) <= 1e-4, (rel, first)
    assert max(map(abs, first.values())) > 5e-4


@pytest.mark.parametrize("spp, periods, tol", [(5, 120, 5e-4), (100, 30, 1e-5)])
def test_noise_free_refinement_at_other_sample_rates(spp, periods, tol):
    # RK4's error goes as (omega h)**4: at 5 samples per period 16 times the
    # 10-sample one (measured 1.8e-4 against 7.8e-6), at 100 samples 1e4 times
    # smaller (measured 2e-7, the interpolation's)
    t, u, x, _ = recording(spp, periods=periods)
    est = rt.refine(MODEL, t, u, x)
    rel = {n: est.params_[n] / TRUTH[n] - 1 for n in NAMES}
    assert max(map(abs, rel.values())) <= tol, rel


@pytest.mark.parametrize("segment", [16, 60, 85])
def test_any_segment_length_refines_a_clean_recording(clean, segment):
    # from the shortest segment allowed (1.6 periods) to the longest that
    # leaves p + 2 = 7 segments; noise-free: the integrator's and the
    # interpolation's error (measured <= 8e-6; the first initial state within
    # 1.3e-6 of the recording's (0.5, 0))
    (t, u, x), _, _ = clean
    est = rt.refine(MODEL, t, u, x, segment=segment)
    rel = {n: est.params_[n] / TRUTH[n] - 1 for n in NAMES}
    assert max(map(abs, rel.values())) <= 1e-4, rel
    np.testing.assert_allclose(est.initial_[0], [0.5, 0.0], atol=1e-5)


def test_a_recording_with_a_gap_is_fitted_as_two(clean):
    # samples lost in the middle: the pieces on either side are two recordings
    # of the same device (each its own initial state), the estimate unchanged
    (t, u, x), _, sigma = clean
    y = x + sigma * _white(4, x.size)
    keep = np.r_[0:280, 330:x.size]
    pieces = [np.r_[0:280], np.r_[330:x.size]]
    est = rt.refine(MODEL, [t[i] for i in pieces], [u[i] for i in pieces],
                    [y[i] for i in pieces])
    whole = rt.refine(MODEL, t, u, y)
    for n in NAMES:  # within a standard error of the full recording's estimate
        assert abs(est.params_[n] - whole.params_[n]) <= whole.stderr_[n], n
        assert abs(est.params_[n] - TRUTH[n]) <= 2.5 * est.stderr_[n], n
    assert keep.size == sum(i.size for i in pieces)


def test_unknowns_the_simulation_cannot_separate_are_named(clean):
    (t, u, x), _, _ = clean
    twice = parse_model("m*ddx + d*dx + c*x + c2*x + k3*x^3 + p0 = u")
    with pytest.raises(ValueError, match="c, c2 are not separately identifiable"):
        rt.refine(twice, t, u, x, start=[1.0, 0.05, 0.5, 0.5, 0.5, 0.1])


def test_two_recordings_halve_the_variance(clean):
    # the same input recorded twice with independent noise: the information
    # doubles, so the standard errors shrink by 1/sqrt(2) (a cluster-robust
    # standard error is itself noisy: compared on the mean over 5 seeds)
    (t, u, x), _, sigma = clean
    one, two = [], []
    for seed in range(1, 6):
        ya = x + sigma * _white(seed, x.size)
        yb = x + sigma * _white(100 + seed, x.size)
        one.append([rt.refine(MODEL, t, u, ya).stderr_[n] for n in NAMES])
        both = rt.refine(MODEL, [t, t], [u, u], [ya, yb])
        two.append([both.stderr_[n] for n in NAMES])
    ratio = np.mean(two, axis=0) / np.mean(one, axis=0)
    assert np.all(ratio <= 1.1 / math.sqrt(2)), dict(zip(NAMES, ratio))


def test_an_input_gain_is_estimated_when_a_number_fixes_the_scale(clean):
    # 2e-3 x'' + d x' + k1 x + k3 x^3 + p0 = b u is the recording's model
    # times 2e-3 driven by u / 2: b = 4e-3
    (t, u, x), _, _ = clean
    gained = parse_model("2e-3*ddx + d*dx + k1*x + k3*x^3 + p0 = b*u")
    truth = {"d": 1e-4, "k1": 2e-3, "k3": 1e-3, "p0": 2e-4, "b": 4e-3}
    sigma = 0.01 * math.sqrt(np.mean(x**2))  # 40 dB
    hits = {"modulating": 0, "refine": 0}
    for seed in range(1, 11):
        y = x + sigma * _white(seed, x.size)
        start = rt.batch_estimate(gained, t, u / 2, y)
        est = rt.refine(gained, t, u / 2, y, start=start)
        for label, e in (("modulating", start), ("refine", est)):
            hits[label] += abs(e.params_["b"] - truth["b"]) <= 2 * e.stderr_["b"]
        # the same motion as the normalised model: the refinements agree
        ref = rt.refine(MODEL, t, u, y)
        m = 2e-3 / est.params_["b"] * 2  # the scale of the normalised model
        np.testing.assert_allclose(ref.params_["m"], m, rtol=1e-6)
        np.testing.assert_allclose(ref.params_["d"], est.params_["d"] / est.params_["b"] * 2,
                                   rtol=1e-6)
    assert hits["refine"] >= 9 and hits["modulating"] >= 9, hits


def test_a_held_input_recording_is_refined_exactly():
    # the exact zero-order-hold map (scipy.signal.cont2discrete) as the
    # recording of m x'' + d x' + c x = u with a staircase input; from a start
    # 5 % off, refine with input='zoh' recovers m, d, c to the integrator's
    # error (RK4 with 8 sub-steps: ~1e-11 in x)
    m, d, c, dt = 1.0, 0.1, 2.0, 0.05
    t = np.arange(3000) * dt
    u = np.sign(np.sin(0.7 * t)) + 0.5 * np.sign(np.sin(2.3 * t))
    A, B = np.array([[0, 1], [-c / m, -d / m]]), np.array([[0], [1 / m]])
    sysd = scipy.signal.cont2discrete((A, B, np.array([[1.0, 0]]), np.zeros((1, 1))),
                                      dt, "zoh")
    _, y, _ = scipy.signal.dlsim(sysd[:4] + (dt,), u, x0=[0.3, 0.0])
    linear = parse_model("m*ddx + d*dx + c*x = u")
    est = rt.refine(linear, t, u, y[:, 0], start=[1.05, 0.095, 1.9], input="zoh")
    np.testing.assert_allclose([est.params_[n] for n in "mdc"], [m, d, c], rtol=1e-7)
    np.testing.assert_allclose(est.initial_[0], [0.3, 0.0], atol=1e-8)


@pytest.mark.parametrize("input", ["interpolate", "zoh"])
def test_the_sensitivities_are_the_derivatives_of_the_simulation(input):
    # central differences of whole simulations (step 1e-6 relative: truncation
    # ~1e-12, rounding ~1e-10 against sensitivities of order 1) as the
    # reference, for unknowns in every place: the ddx coefficient m, a
    # first-order term, the polynomial terms, a constant and the input gain b
    from rtcontrol.design._simulation import (model_arrays, model_coefficients,
                                              simulate_kernel)
    from rtcontrol.identification import input_grid

    model = parse_model("m*ddx + d*dx + a*x^2*dx + k1*x + k3*x^3 + p0 + 0.5*x = b*u")
    theta = np.array([1.2, 0.05, 0.02, 1.0, 0.5, 0.1, 0.8])
    z = np.array([0.4, -0.3])
    t = np.arange(400) * 0.3
    u = np.sin(0.9 * t) + 0.4 * np.sin(1.7 * t + 1.0)
    K, arrays = 8, model_arrays(model)
    uf = input_grid(t, u, input, K)

    def run(th, z0, n_s):
        X, S = np.empty(t.size), np.empty((t.size, n_s))
        init = np.zeros(2 + 2 * n_s)
        init[:2] = z0
        if n_s:
            init[2 + 2 * (n_s - 2)] = init[3 + 2 * (n_s - 1)] = 1.0
        simulate_kernel(X, S, init, uf, 0.3 / K, K, input == "zoh", 1e6,
                        model_coefficients(arrays, th))
        return X, S

    _, S = run(theta, z, theta.size + 2)
    for j in range(theta.size + 2):
        h = 1e-6 * max(1.0, abs(np.append(theta, z)[j]))
        e = np.zeros(theta.size + 2)
        e[j] = h
        up, _ = run(theta + e[:theta.size], z + e[theta.size:], 0)
        down, _ = run(theta - e[:theta.size], z - e[theta.size:], 0)
        np.testing.assert_allclose(S[:, j], (up - down) / (2 * h), rtol=0, atol=1e-7)


def test_a_gain_that_is_also_a_term_coefficient(clean):
    # b*ddx + ... = b*u: b is the ddx coefficient and the input gain at once
    # (the recording's model with b = m = 1, the damping known)
    (t, u, x), _, _ = clean
    model = parse_model("b*ddx + 0.05*dx + k1*x + k3*x^3 + p0 = b*u")
    for fit in (rt.batch_estimate, rt.refine):
        est = fit(model, t, u, x)
        np.testing.assert_allclose([est.params_[n] for n in ("b", "k1", "k3", "p0")],
                                   [1.0, 1.0, 0.5, 0.1], rtol=2e-3)


def test_an_input_gain_is_refused_when_nothing_fixes_the_scale():
    with pytest.raises(ModelSyntaxError, match="the model must fix the scale"):
        parse_model("m*ddx + d*dx + k1*x + k3*x^3 + p0 = b*u")


def test_the_sliding_estimator_refuses_an_unknown_gain(clean):
    (t, u, x), _, _ = clean
    gained = parse_model("2e-3*ddx + d*dx + k1*x = b*u")
    with pytest.raises(ValueError, match="needs u's coefficient known; the unknown "
                                         "input gain b"):
        rt.estimate_modulating(gained, t, u, x, M=40, weights="smooth", n_w=5,
                               quadrature="trapezoid", input="interpolate")


def test_the_summary_flags_what_the_data_do_not_support(clean):
    # a term that is not in the recording's motion: x^2's coefficient
    (t, u, x), _, sigma = clean
    extra = parse_model("m*ddx + d*dx + k1*x + k2*x^2 + k3*x^3 + p0 = u")
    y = x + sigma * _white(3, x.size)
    est = rt.refine(extra, t, u, y)
    assert "k2" in est.near_zero() and "k1" not in est.near_zero()
    line = next(s for s in est.table().splitlines() if s.split()[0] == "k2")
    assert line.endswith("within 2 stderr of 0")
    assert "simulation-error fit" in est.table()


@pytest.mark.parametrize("kwargs, message", [
    ({"segment": 8}, "segment must be an integer >= 16; got segment=8"),
    ({"segment": 200}, "data must hold at least 7 segments of 200 samples"),
    ({"oversample": 0}, "oversample must be an integer >= 1"),
    ({"start": {"m": 1.0}}, "start must give every unknown"),
    ({"start": [1.0, 2.0]}, "start must hold 5 values"),
    ({"start": [1.0, 0.05, 1.0, 0.5, math.nan]}, "start must be finite"),
    ({"input": "linear"}, "input must be one of"),
    ({"start": "1, 2"}, "start must be a BatchEstimate"),
    ({"start": ["a"] * 5}, "start must hold numbers"),
])
def test_bad_settings_are_refused(clean, kwargs, message):
    (t, u, x), _, _ = clean
    with pytest.raises((ValueError, TypeError), match=message):
        rt.refine(MODEL, t, u, x, **kwargs)


def test_bad_recordings_are_refused(clean):
    (t, u, x), _, _ = clean
    with pytest.raises(ValueError, match="the same number of recordings"):
        rt.refine(MODEL, [t, t], [u], [x, x])
    y = x.copy()
    y[7] = np.inf
    with pytest.raises(ValueError, match=r"recording 2: y must be finite; got y\[7\]"):
        rt.batch_estimate(MODEL, [t, t], [u, u], [x, y])
    with pytest.raises(ValueError, match="recording 2 has 10 samples, at most half a "
                                         "segment"):
        rt.refine(MODEL, [t, t[:10]], [u, u[:10]], [x, x[:10]], segment=40,
                  start=TRUTH)
    no_ddx = parse_model("d*dx + k1*x = u")
    with pytest.raises(ValueError, match="no ddx term"):
        rt.refine(no_ddx, t, u, x, start=[0.05, 1.0])


def test_a_start_of_another_model_is_refused(clean):
    (t, u, x), _, _ = clean
    other = rt.batch_estimate(parse_model("m*ddx + d*dx + k1*x + p0 = u"), t, u, x)
    with pytest.raises(ValueError, match="start must be an estimate of this model's "
                                         "unknowns"):
        rt.refine(MODEL, t, u, x, start=other)


def test_a_start_that_diverges_is_refused(clean):
    (t, u, x), _, _ = clean
    with pytest.raises(ValueError, match="diverges when simulated at the start"):
        rt.refine(MODEL, t, u, x, start=[1.0, -5.0, 1.0, 0.5, 0.1])


def test_progress_bar_on_request(clean, capsys):
    (t, u, x), _, _ = clean
    rt.refine(MODEL, t, u, x, progress=True)
    err = capsys.readouterr().err
    assert "refining: iteration 1 of at most 50" in err
    assert err.rstrip().endswith("100.0 %") and "refined in" in err
