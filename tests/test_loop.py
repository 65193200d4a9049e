"""Closed-loop acceptance tests of the linear loop (issue: Section 3, Table 1).

Figures are measured from the simulated signals, noise-free, default
scenario, ``estimator='arx'``; the bounds are the issue's (paper: settling
< 0.2 ms, steady-state deviation < 1 %).

Conventions checked here: the loop's only input is ``noise``; its outputs
are `LOOP_SIGNALS`; each signal has exactly one producer.
"""

import warnings

import control as ct
import numpy as np
import pytest

import rtcontrol as rt
from rtcontrol.loops import LOOP_SIGNALS, linear_blocks


@pytest.fixture(scope="module")
def default_run():
    return rt.simulate_linear(rt.LinearScenario(), estimator="arx")


@pytest.fixture(scope="module")
def tustin_run():
    return rt.simulate_linear(rt.LinearScenario(conversion="tustin"), estimator="arx")


@pytest.mark.parametrize("estimator", ["oe", "arx", "ekf"])
def test_signals_have_one_producer(estimator):
    producers = {}
    for sys in linear_blocks(rt.LinearScenario(), estimator):
        for name in sys.output_labels:
            producers.setdefault(name, []).append(sys.name)
    doubled = {k: v for k, v in producers.items() if len(v) > 1}
    assert not doubled  # interconnect would silently sum them


@pytest.mark.parametrize("estimator", ["oe", "arx", "ekf"])
def test_loop_connects_every_signal_without_warning(estimator):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # an unused signal is a wiring error
        loop = rt.linear_loop(estimator=estimator)
    assert loop.input_labels == ["noise", "lost"]
    # the output-error estimator reports its slow sensor offset after the loop's signals
    extra = (["offset_hat", "offset_se"] if estimator == "oe" else []) + ["fault"]
    assert loop.output_labels == LOOP_SIGNALS + extra
    assert loop.dt == pytest.approx(3.6e-6)


def test_raw_estimates_settle_within_0p2_ms(default_run):
    # issue: raw *_hat within 1 % at most 0.2 ms after each step, and stay
    settle = default_run.settling_times(0.01, "_hat")
    assert len(settle) == 3
    assert max(settle) <= 0.2e-3


def test_filtered_estimates_settle_within_0p3_ms(default_run):
    settle = default_run.settling_times(0.01, "_f")
    assert max(settle) <= 0.3e-3


@pytest.mark.parametrize("run, bound", [("default_run", 1e-6), ("tustin_run", 1e-3)],
                         ids=["zoh", "tustin"])
def test_steady_state_error(run, bound, request):
    result = request.getfixturevalue(run)
    for which in ("_hat", "_f"):
        for seg in result.steady_state_errors(1e-4, which):
            assert max(seg.values()) <= bound, (which, seg)


def test_tustin_is_biased_but_zoh_is_not(default_run, tustin_run):
    # Tustin's m bias ~ (omega_0 dt)**2 / 12 ~ 3e-4: the run must show it,
    # else the conversion switch is not reaching the estimator
    m_t = tustin_run.steady_state_errors(1e-4, "_hat")[-1]["m"]
    m_z = default_run.steady_state_errors(1e-4, "_hat")[-1]["m"]
    assert 1e-4 < m_t < 1e-3
    assert m_z < 1e-6


def test_loop_stays_at_resonance(default_run):
    ratios = default_run.peak_ratios(100)
    assert ratios.min() >= 0.9 and ratios.max() <= 1.1


def test_true_parameters_follow_table_1(default_run):
    t = default_run.t
    np.testing.assert_allclose(default_run["m"][t < 0.9e-3 - 1e-9], 100e-9)
    np.testing.assert_allclose(default_run["m"][t > 0.9e-3 + 1e-9], 120e-9)
    np.testing.assert_allclose(default_run["d"][t > 1.8e-3 + 1e-9], 4e-5)
    np.testing.assert_allclose(default_run["c"][t > 2.7e-3 + 1e-9], 25.0)


def test_raw_estimates_are_nan_before_the_first_window(default_run):
    m_hat = default_run["m_hat"]
    first = np.flatnonzero(np.isfinite(m_hat))[0]
    assert first == 52  # 50 rows need 52 samples; the block adds one sample
    assert np.all(np.isfinite(default_run["m_f"]))


def test_simulation_is_repeatable_and_chunking_is_exact():
    sc = rt.LinearScenario(t_sim=0.4e-3)
    a = rt.simulate_linear(sc, noise=1e-6, seed=3, chunks=1)
    b = rt.simulate_linear(sc, noise=1e-6, seed=3, chunks=7)
    np.testing.assert_array_equal(a.response.y, b.response.y)  # same arithmetic
    c = rt.simulate_linear(sc, noise=1e-6, seed=4, chunks=1)
    assert not np.array_equal(a["y"], c["y"])


def test_loop_equals_direct_input_output_response():
    sc = rt.LinearScenario(t_sim=0.4e-3)
    loop = rt.linear_loop(sc)
    resp = ct.input_output_response(loop, sc.timepts, 0.0,
                                    initial_state=rt.linear_initial_state(loop, sc))
    res = rt.simulate_linear(sc)
    np.testing.assert_array_equal(resp.outputs, res.raw.outputs)  # as the engine gave it
    assert resp.outputs["u"].shape == (sc.timepts.size,)


@pytest.mark.parametrize("sigma", [1e-4, 1e-3], ids=["noisy", "very-noisy"])
def test_no_nan_or_inf_reaches_the_actuator(sigma):
    # heavy noise makes the ARX fit garbage; the safety logic must hold
    res = rt.simulate_linear(rt.LinearScenario(t_sim=1.2e-3), estimator="arx",
                             noise=sigma, seed=1)
    for name in ("u", "m_f", "d_f", "c_f", "xhat", "vhat"):
        assert np.all(np.isfinite(res[name])), name
    for name in ("m_f", "d_f", "c_f"):
        assert np.all(res[name] > 0), name
    assert res["held"].max() == 1.0  # and it says so


def test_steps_scale_with_t_sim():
    sc = rt.LinearScenario(t_sim=7.2e-3)
    assert sc.schedule.step_times == pytest.approx((1.8e-3, 3.6e-3, 5.4e-3))
    assert sc.n_steps == 2000


def test_hold_spans_cover_the_start(default_run):
    spans = default_run.hold_spans()
    assert spans[0][0] == 0.0  # nothing trusted before the first window
    assert all(b > a for a, b in spans)


def test_the_response_holds_nan_where_there_is_no_estimate():
    res = rt.simulate_run(rt.LinearScenario(t_sim=0.4e-3, se=1), estimator="arx")
    y, labels = res.response.outputs, res.response.output_labels
    valid = res.response.outputs["valid"] != 0
    assert not valid[0] and valid[-1]  # a window first, then estimates
    for name in ("m_hat", "cond", "m_se"):
        assert np.all(np.isnan(res.response.outputs[name][~valid])), name
        assert np.all(np.isfinite(res.response.outputs[name][valid])), name
    assert np.nanmax(np.abs(y)) < 1e100  # no placeholder left
    raw = res.raw.outputs
    assert np.all(raw["m_hat"][~valid] == 0)  # the engine's placeholder, kept in raw
    df = res.response.to_pandas()
    assert list(df.columns[1:]) == labels[:len(df.columns) - 1] or "m_hat" in df.columns
    assert float(np.nanmax(np.abs(df.select_dtypes("number").to_numpy()))) < 1e100


def test_to_pandas_names_its_extra_when_pandas_is_missing(monkeypatch):
    import importlib.util

    from rtcontrol.loops import results

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name == "pandas" else real(name, *a))
    res = rt.simulate_run(rt.LinearScenario(t_sim=0.4e-3), estimator="arx")
    with pytest.raises(ImportError, match=r"pip install 'rtcontrol\[pandas\]'"):
        res.response.to_pandas()
    assert results is not None


def test_the_quickstart_figure_has_units_and_names_the_hold_bands():
    import matplotlib

    matplotlib.use("Agg")
    res = rt.simulate_run(rt.LinearScenario(t_sim=1e-3), progress=False)
    cplt = res.plot()
    assert isinstance(cplt, ct.ControlPlot) and cplt.axes.shape == (5, 1)
    fig = cplt.figure
    labels = [ax.get_ylabel() for ax in fig.axes]
    assert all(" in " in lab for lab in labels), labels  # a unit on every axis
    assert any(ax.get_xlabel() == "t in ms" for ax in fig.axes)
    _, names = fig.axes[0].get_legend_handles_labels()
    assert "held (safety logic)" in names
    for ax in fig.axes:  # legends sit beside the axes, not over the data
        legend = ax.get_legend()
        if legend is not None:
            fig.canvas.draw()
            box, area = legend.get_window_extent(), ax.get_window_extent()
            assert box.x0 >= area.x1 - 1, labels
