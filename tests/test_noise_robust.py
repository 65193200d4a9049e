"""Issue 6: the default linear loop under 60 dB sensor noise, and the tone.

Scenario: Table 1 with t_sim = 0.036 s (9 ms between steps), sigma = 2e-5 m
(60 dB on x0 = 0.02 m), seed 1 (README: seeds 1-5, measured with the same
code). Bounds are the issue's; measured values in the comments.
"""

import math

import numpy as np
import pytest

import rtcontrol as rt
from rtcontrol.analysis import (
    peak_ratio,
    relative_error,
    settling_time,
    steady_state_error,
)
from rtcontrol.controllers import (
    aux_eta,
    controller,
    controller_state,
    matching_excitation,
)
from rtcontrol.estimators.output_error import MC_COND, mc_identified

SCENARIO = rt.LinearScenario(t_sim=0.036)
SIGMA = 2e-5


def _errors(res):
    w0 = np.sqrt(res["c_f"] / res["m_f"])
    w0_true = np.sqrt(res["c"] / res["m"])
    return {"w0": relative_error(w0, w0_true),
            **{k: relative_error(res[f"{k}_f"], res[k]) for k in "mdc"}}


def _steady(res, errs, name):
    return max(steady_state_error(res.t, errs[name], b, 2e-3)
               for _, b in res.segments())


@pytest.fixture(scope="module")
def noisy_default():
    return rt.simulate_linear(SCENARIO, noise=SIGMA, seed=1, progress=False)


@pytest.fixture(scope="module")
def noisy_tone():
    return rt.simulate_linear(SCENARIO.replace(aux="tone"), noise=SIGMA, seed=1,
                              progress=False)


def test_default_estimator_is_output_error(noisy_default):
    assert noisy_default.estimator == "oe"


def test_steady_state_at_60_db(noisy_default):
    errs = _errors(noisy_default)
    assert _steady(noisy_default, errs, "w0") <= 1e-3  # measured 3.2e-5
    assert _steady(noisy_default, errs, "d") <= 1e-2  # measured 3.3e-3


def test_settles_within_3_periods_after_each_step_at_60_db(noisy_default):
    res, errs = noisy_default, _errors(noisy_default)
    # omega_0 within 1 % and d within 5 %, and staying: one combined error
    worst = np.fmax(errs["w0"] / 0.01, errs["d"] / 0.05)
    for a, b in res.segments()[1:]:
        assert settling_time(res.t, worst, a, b, 1.0) <= 1.2e-3  # 0.61-0.71 ms


def test_stays_at_resonance_and_never_sends_nan(noisy_default):
    ratios = peak_ratio(noisy_default["x"], SCENARIO.amplitude, 100)
    assert 0.8 <= ratios.min() and ratios.max() <= 1.2  # 0.964 ... 1.097
    for name in ("u", "m_f", "d_f", "c_f"):
        assert np.all(np.isfinite(noisy_default[name])), name


def test_without_aux_m_and_c_are_reported_unidentified(noisy_default):
    # steady resonance: the scaled Jacobian is ill conditioned (Section 5.1)
    res = noisy_default
    _, b = res.segments()[0]
    sel = (res.t > b - 2e-3) & (res.t < b)
    assert np.nanmedian(res["cond"][sel]) > MC_COND  # measured ~1.4e4
    assert not np.any(mc_identified(res["cond"][sel]))


def test_tone_makes_m_and_c_identifiable_at_60_db(noisy_tone, noisy_default):
    errs = _errors(noisy_tone)
    for name in ("m", "c"):
        assert _steady(noisy_tone, errs, name) <= 1e-2  # measured 0.71 %
    assert _steady(noisy_tone, errs, "w0") <= 1e-3
    assert _steady(noisy_tone, errs, "d") <= 1e-2
    _, b = noisy_tone.segments()[0]
    sel = (noisy_tone.t > b - 2e-3) & (noisy_tone.t < b)
    # the tone lowers the condition number by an order of magnitude
    assert (np.nanmedian(noisy_tone["cond"][sel])
            < 0.2 * np.nanmedian(noisy_default["cond"][sel]))
    assert np.mean(mc_identified(noisy_tone["cond"][sel])) > 0.9


def test_tone_adds_the_designed_component():
    # constant inputs: u = resonant harmonic + 0.5 |F| at 0.8 Omega
    dt, m, d, c = 3.6e-6, 100e-9, 3e-5, 30.0
    ctrl = controller(dt, N_exc=10**6, aux="tone")
    x = np.zeros(ctrl.nstates)
    inputs = np.array([0.02, 0.0, m, d, c])
    x = ctrl.updfcn(0.0, x, inputs, ctrl.params)  # the design, at t = 0
    F_re, tone_re, F_im, tone_im, Omega = x[:5]
    # the tone is sized on the harmonic through the observed state ...
    F0 = matching_excitation(0.02, 0.0, m, d, c)[0]
    assert abs(complex(tone_re, tone_im)) == pytest.approx(0.5 * abs(F0), rel=1e-12)
    # ... whose resonant part is anchored after the tone's response is removed
    assert abs(complex(F_re, F_im)) != pytest.approx(abs(F0), rel=1e-6)
    assert Omega == pytest.approx(math.sqrt(c / m), rel=1e-12)
    t = np.arange(1, 4000) * dt
    u = np.array([ctrl.outfcn(tk, x, inputs, ctrl.params) for tk in t])
    A = np.column_stack([np.cos(0.8 * Omega * t), np.sin(0.8 * Omega * t),
                         np.cos(Omega * t), np.sin(Omega * t)])
    coef = np.linalg.lstsq(A, u, rcond=None)[0]
    # ZOH-compensated staircase sampled at t_k: the fundamental per
    # component is sinc-scaled and half-sample shifted, so compare the size
    ratio = np.hypot(*coef[:2]) / np.hypot(*coef[2:])
    assert ratio == pytest.approx(0.5 * abs(F0) / abs(complex(F_re, F_im)), rel=2e-3)


def test_steps_alternate_the_frequency_ratio():
    period = 50 * 3.6e-6
    etas = [aux_eta(k * period, 1.0, "steps", 0.005, period) for k in range(4)]
    assert etas == [1.005, 0.995, 1.005, 0.995]
    assert aux_eta(0.0, 1.0, "none", 0.005, period) == 1.0
    state = controller_state(0.02, 0.0, 100e-9, 3e-5, 30.0, aux="steps")
    assert state[2] == pytest.approx(1.005 * math.sqrt(30.0 / 100e-9))


@pytest.mark.parametrize(
    "kw, message",
    [({"aux": "dither"}, r"aux must be one of 'none', 'steps', 'tone'"),
     ({"aux": "tone", "aux_level": 0.0}, r"aux_level must be positive"),
     ({"aux": "steps", "aux_step": 1.5}, r"aux_step must be in the open interval"),
     ({"L": 3}, r"L must be an integer >= 10; got L=3")],
    ids=["aux", "aux_level", "aux_step", "L"])
def test_bad_aux_settings_raise(kw, message):
    with pytest.raises(ValueError, match=message):
        rt.LinearScenario(**kw)
