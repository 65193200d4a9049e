"""Closed-loop acceptance tests of the modified Duffing loop (Table 2).

Figures on the estimates the controller uses (``*_f``), noise-free, default
scenario; bounds from the issue (paper: < 1 % for a2, < 3 % for a3).
"""

import warnings

import numpy as np
import pytest

from rtcontrol.analysis import settling_time
from rtcontrol.loops import (
    DUFFING_SIGNALS,
    duffing_blocks,
    duffing_loop,
    simulate_duffing,
)
from rtcontrol.scenarios import DuffingScenario

BAND = {"a2": 0.01, "a3": 0.03}


@pytest.fixture(scope="module")
def run():
    return simulate_duffing(DuffingScenario())


@pytest.fixture(scope="module")
def paper_form_run():
    return simulate_duffing(DuffingScenario(excitation="paper"))


def test_loop_wiring():
    producers = {}
    for sys in duffing_blocks(DuffingScenario()):
        for name in sys.output_labels:
            producers.setdefault(name, []).append(sys.name)
    assert all(len(v) == 1 for v in producers.values()), producers
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        loop = duffing_loop()
    # the estimator's slow sensor offset after the loop's signals (offset=1),
    # then the health block's flags
    assert loop.output_labels == DUFFING_SIGNALS + ["offset_hat", "offset_se", "fault"]
    assert loop.dt == 0.042


def test_table_2_timing():
    s = DuffingScenario()
    assert s.n_steps == 2400  # N of Table 2; t_sim = 100.8 (not the printed 100.5)
    np.testing.assert_allclose(s.schedule.step_times, (33.6, 67.2), rtol=1e-12)


def test_steady_state_errors(run):
    for seg in run.steady_state_errors(10.0, "_f"):
        assert seg["a2"] <= 1e-3 and seg["a3"] <= 3e-3, seg


def test_settles_into_the_bands_within_12_time_units(run):
    for a, b in run.segments()[1:]:
        for k, tol in BAND.items():
            err = np.abs(run[k + "_f"] / run[k] - 1)
            assert settling_time(run.t, err, a, b, tol) <= 12.0, (k, a)


def test_estimates_start_at_zero_and_are_held_until_the_first_window(run):
    assert run["a2_f"][0] == 0.0 and run["a3_f"][0] == 0.0
    assert np.all(run["held"][:202] == 1.0)


def test_stays_at_resonance(run):
    ratios = run.peak_ratios(200)
    assert ratios.min() >= 0.8 and ratios.max() <= 1.2


def test_observed_velocity(run):
    sel = run.t >= DuffingScenario().M * DuffingScenario().dt
    err = run["vhat"][sel] - run["v"][sel]
    amplitude = np.max(np.abs(run["v"]))
    assert np.sqrt(np.mean(err**2)) <= 0.01 * amplitude


def _non_harmonic_rms(result):
    t, x = result.t, result["x"]
    sel = t > t[-1] - 4 * np.pi
    A = np.c_[np.cos(t[sel]), np.sin(t[sel]), np.ones(sel.sum())]
    fit = np.linalg.lstsq(A, x[sel], rcond=None)[0]
    return np.sqrt(np.mean((x[sel] - A @ fit) ** 2))


def test_exact_excitation_keeps_x_harmonic_the_paper_form_does_not(run, paper_form_run):
    # the reason 'exact' is the default: measured 9e-5 vs 3e-2 of x0
    assert _non_harmonic_rms(run) < 1e-3
    assert _non_harmonic_rms(paper_form_run) > 10 * _non_harmonic_rms(run)


def test_noise_never_reaches_the_actuator_as_nan():
    res = simulate_duffing(DuffingScenario(t_sim=25.2), noise=0.05, seed=1)
    for name in ("u", "a2_f", "a3_f", "xhat", "vhat"):
        assert np.all(np.isfinite(res[name])), name


def test_cross_coupling_follows_the_steps_in_time_order():
    sc = DuffingScenario(t_sim=50.4, a2_step=(2 / 3, 3.0), a3_step=(1 / 3, 4.5))
    res = simulate_duffing(sc)
    cc = res.cross_coupling(10.0)
    assert [c["step"] for c in cc] == ["a3", "a2"]  # a3 steps first here
    assert all(0 <= c["after"] <= 10.0 for c in cc)


def test_rate_limited_filter_rejects_unknown_nominal_names():
    from rtcontrol.safety import rate_limited_filter
    with pytest.raises(ValueError, match="unknown parameter"):
        rate_limited_filter(0.042, ("a2", "a3"), nominal={"a4": 1.0})


@pytest.mark.parametrize("noise, seed", [(0.0, None), (1e-3, 1), (1e-3, 2)])
def test_a_step_of_one_parameter_leaves_the_other_where_it_is(noise, seed):
    # a window across a step is a misfit (its GLS chi-square far above
    # WINDOW_CHI2_MAX: measured 4e2-1e11 against 1-15 in steady state), held
    # over by the safety logic: the parameter that did not step keeps its
    # used value within 20 % of the truth at every sample (measured: 0 %
    # noise-free, <= 4.6 % at 60 dB; the paper's Figures 8-9 show about 20 %,
    # this loop without the test 78 % and 33 %)
    from rtcontrol import simulate_run

    sc = DuffingScenario()
    res = simulate_run(sc, engine="fast", noise=noise, seed=seed, progress=False)
    for c in res.cross_coupling(sc.t_sim):
        assert c["deviation"] <= 0.2, c


def test_a_step_settles_no_later_than_without_the_misfit_test(run):
    # the misfit test holds every window across a step; from 0.75 M samples
    # after the misfit began, the short window (only samples after the step)
    # gives the estimate: noise-free each step settles to 1 % within 10.0
    # time units, the loop's before the misfit test (9.62, 9.58) + 5 %
    # (measured 8.06, 8.19; a full window alone: 10.58, 10.50)
    settle = run.settling_times(0.01, "_f", ["a2", "a3"])
    assert len(settle) == 2 and max(settle) <= 10.0, settle


@pytest.mark.parametrize("a2, a3", [(1.5, 4.5), (6.0, 4.5), (3.0, 2.0), (3.0, 9.0)])
def test_other_step_sizes_leave_the_other_parameter_too(a2, a3):
    # a grid of step sizes around the default's (a2 1 -> 3, a3 1.5 -> 4.5):
    # noise-free the held parameter does not move at all (measured 0.0 %);
    # at 60 dB a large step is flagged at once (measured <= 4.6 %), a small
    # one (a2 x1.5) not always: its misfit stays near the noise and a3 moves
    # 19-23 % (seeds 1-5, benchmarks/README.md), so seed 1 of the large
    # steps only
    from rtcontrol import simulate_run

    sc = DuffingScenario(a2_step=(1 / 3, a2), a3_step=(2 / 3, a3))
    runs = [simulate_run(sc, engine="fast", progress=False)]
    if (a2, a3) != (1.5, 4.5):
        runs.append(simulate_run(sc, engine="fast", noise=1e-3, seed=1, progress=False))
    for res in runs:
        for c in res.cross_coupling(sc.t_sim):
            assert c["deviation"] <= (1e-3 if res.noise == 0 else 0.1), (res.noise, c)


def test_the_window_chi_square_separates_a_step_from_the_noise():
    from rtcontrol.estimators._window_fit import WINDOW_CHI2_MAX, window_fit
    from rtcontrol.loops.assembly import loop_parts

    sc = DuffingScenario()
    p = loop_parts(sc).settings["estimator"].args()[0].known  # eq. (6), offset known
    res = simulate_duffing(sc, noise=1e-3, seed=3)
    y, u, t = res["y"] - res["offset_hat"], res["u"], res.t  # as the estimator read it
    L = p.M + p.N_rts

    def chi2(t_end):
        k = int(np.searchsorted(t, t_end))
        return window_fit(np.ascontiguousarray(y[k - L + 1:k + 1]),
                          np.ascontiguousarray(u[k - L + 1:k + 1]), p)[3]

    t_step = sc.a2_step[0] * sc.t_sim
    steady = [chi2(t_step - d) for d in (0.5, 3.0, 8.0)]
    across = [chi2(t_step + d) for d in (2.0, 5.0, 8.0)]
    # 8 degrees of freedom: the upper 1e-6 quantile is 42.7
    assert max(steady) < WINDOW_CHI2_MAX < min(across), (steady, across)
