"""Every plot helper returns one type, python-control's `ControlPlot`, whose
``.axes`` is a 2-D array holding every panel the helper drew."""

import matplotlib

matplotlib.use("Agg")

import control as ct  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

import rtcontrol as rt  # noqa: E402


@pytest.fixture(scope="module")
def linear():
    return rt.simulate_run(rt.LinearScenario(t_sim=1e-3), progress=False)


def _check(cplt, panels: int):
    assert isinstance(cplt, ct.ControlPlot)
    assert cplt.axes.ndim == 2 and cplt.axes.size == panels
    assert all(ax.figure is cplt.figure for ax in cplt.axes.flat)
    assert cplt.lines.shape == cplt.axes.shape
    for ax, lines in zip(cplt.axes.flat, cplt.lines.flat):
        assert lines == list(ax.get_lines())
    plt.close(cplt.figure)


@pytest.mark.parametrize("helper, panels", [
    (rt.plot_parameters, 3), (rt.plot_response, 1), (rt.plot_velocity, 1),
    (rt.plot_result, 5), (rt.plot_identifiability, 5)])
def test_result_helpers_return_a_control_plot(linear, helper, panels):
    _check(helper(linear), panels)


def test_helpers_drawing_into_given_axes_return_those_axes(linear):
    fig, axes = plt.subplots(3, 1)
    cplt = rt.plot_parameters(linear, axes)
    assert list(cplt.axes[:, 0]) == list(axes) and cplt.figure is fig
    plt.close(fig)


def test_design_and_validation_helpers_return_a_control_plot():
    s = rt.LinearScenario()
    _check(rt.plot_observer(s.m, s.d, s.c, 10 * s.d / (2 * s.m), s.dt), 4)
    t = np.linspace(0.0, 1.0, 50)
    _check(rt.plot_validation(t, np.sin(t), np.sin(t) + 0.01), 2)


def test_the_two_mass_plot_returns_a_control_plot():
    res = rt.simulate_twomass(rt.TwoMassScenario(t_sim=2e-3), progress=False)
    modes = len(res.scenario.tracked_modes)
    _check(res.plot(), 2 * modes + 2)
