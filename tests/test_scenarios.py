"""Table 1 scenario: defaults, derived quantities and validation messages."""

import dataclasses

import numpy as np
import pytest

from rtcontrol.analysis import CSV_COLUMNS
from rtcontrol.cli import parse_settings
from rtcontrol.safety import plausible
from rtcontrol.scenarios import DuffingScenario, LinearScenario, StepSchedule


def test_table_1_defaults():
    s = LinearScenario()
    assert (s.dt, s.t_sim, s.x0, s.v0) == (3.6e-6, 3.6e-3, 0.02, 0.0)
    assert (s.r, s.N_exc, s.eta, s.obs_factor) == (0.8, 50, 1.0, 10.0)
    assert s.n_steps == 1000  # Table 1: N = 1000 total time steps
    np.testing.assert_allclose(s.timepts[-1], 3.6e-3, rtol=1e-12)


def test_schedule_values_between_steps():
    sched = LinearScenario().schedule
    assert sched(0.0) == {"m": 100e-9, "d": 3e-5, "c": 30.0}
    assert sched(1.0e-3) == {"m": 120e-9, "d": 3e-5, "c": 30.0}
    assert sched(2.0e-3) == {"m": 120e-9, "d": 4e-5, "c": 30.0}
    assert sched(3.0e-3) == {"m": 120e-9, "d": 4e-5, "c": 25.0}


def test_step_schedule_is_a_pure_function():
    sched = StepSchedule({"a": 1.0}, ((1.0, "a", 2.0),))
    assert [sched(t)["a"] for t in (0.0, 1.0, 0.5, 2.0)] == [1.0, 2.0, 1.0, 2.0]


@pytest.mark.parametrize(
    "setting, message",
    [
        ({"r": 1.0}, r"r must be in the open interval \(0, 1\); got r=1.0"),
        ({"r": 0.0}, r"r must be in the open interval"),
        ({"tau": 2.0}, r"tau must be in the open interval"),
        ({"dt": 0.0}, r"dt must be positive and finite; got dt=0.0"),
        ({"m": -1e-7}, r"m must be positive"),
        ({"m_nom": 0.0}, r"m_nom must be positive"),
        ({"delta_obs": -5.0}, r"delta_obs must be positive"),
        ({"N_exc": 0}, r"N_exc must be an integer >= 1"),
        ({"N_energy": 3}, r"N_energy must be an integer >= 4"),
        ({"cutoff": 1.0}, r"cutoff must be in the open interval"),
        ({"conversion": "bilinear"}, r"conversion must be one of 'zoh', 'tustin'"),
        ({"trust_ratio": 1.0}, r"trust_ratio must be > 1"),
        ({"t_sim": 1e-7}, r"t_sim must span at least 100 samples"),
        ({"x0": 0.0}, r"x0 and v0 must not both be 0"),
        ({"m_step": (0.5,)}, r"m_step must be \(FRACTION >= 0, finite VALUE\)"),
        ({"x0": float("nan")}, r"x0 must be finite"),
    ],
    ids=lambda v: next(iter(v)) if isinstance(v, dict) else None,
)
def test_invalid_settings_name_setting_value_and_range(setting, message):
    with pytest.raises(ValueError, match=message):
        LinearScenario(**setting)


def test_parse_settings_converts_by_field_type():
    got = parse_settings(["N_exc=25", "delta_obs=none", "m_step=0.5,110e-9",
                          "conversion=tustin", "r=0.9"], LinearScenario)
    assert got == {"N_exc": 25, "delta_obs": None, "m_step": (0.5, 110e-9),
                   "conversion": "tustin", "r": 0.9}
    assert LinearScenario(**got).schedule.step_times[0] == pytest.approx(1.8e-3)


def _text(value):
    if value is None:
        return "none"
    if isinstance(value, tuple):
        return ",".join(repr(v) for v in value)
    return str(value)


def test_every_field_round_trips_through_set():
    default = LinearScenario()
    items = [f"{f.name}={_text(getattr(default, f.name))}"
             for f in dataclasses.fields(LinearScenario)]
    assert LinearScenario(**parse_settings(items, LinearScenario)) == default


def test_result_columns_are_the_csv_contract():
    assert CSV_COLUMNS == ["t", "u", "y", "x", "v", "xhat", "vhat", "m", "d", "c",
                           "m_hat", "d_hat", "c_hat", "m_f", "d_f", "c_f", "held", "sat"]


@pytest.mark.parametrize(
    "p, ok",
    [
        ((100e-9, 3e-5, 30.0), True),
        ((100e-9, 3e-5, float("nan")), False),
        ((100e-9, -3e-5, 30.0), False),
        ((100e-9, 3e-5, 400.0), False),           # more than 10x nominal
        ((100e-9, 3e-3, 30.0), False),            # overdamped: d^2 > 4 m c
    ],
    ids=["truth", "nan", "negative", "outside-ratio", "overdamped"],
)
def test_plausible(p, ok):
    assert plausible(p, np.array([80e-9, 1.91e-5, 25.0]), 10.0) is ok


# ---------------------------------------------------------------------------
# limits (docs/command-line.md, "Limits"): checked before anything runs
# ---------------------------------------------------------------------------
@pytest.mark.parametrize(
    "cls, setting, message",
    [
        (LinearScenario, {"t_sim": 1e9},
         r"t_sim must give at most 10000000 samples of dt=3.6e-06 \(t_sim <= 36\); "
         r"got t_sim=1000000000.0"),
        (LinearScenario, {"t_sim": 1e300, "dt": 1e-300}, r"at most 10000000 samples"),
        (LinearScenario, {"t_sim": 30.0}, r"t_sim must keep the recorded loop state "
         r"within 4 GB \(1676 states \(L_max, N_energy\)"),
        (LinearScenario, {"N_exc": 1e30},
         r"N_exc must be an integer in \[1, 1001\] \(at most the run's samples\); "
         r"got N_exc=1e\+30"),
        (LinearScenario, {"ripple": 1e6}, r"ripple must be in \[0.01, 10\] dB; "
         r"got ripple=1000000.0"),
        (LinearScenario, {"L": 1e9, "t_sim": 1e-3},
         r"L must be an integer in \[10, 279\] \(at most the run's samples or 150\)"),
        (LinearScenario, {"N_energy": 2000},
         r"N_energy must be an integer in \[4, 1001\]"),
        (LinearScenario, {"filter_order": 11}, r"filter_order must be an integer in "
         r"\[1, 10\]; got filter_order=11"),
        (LinearScenario, {"N_aux": 2.5}, r"N_aux must be an integer; got N_aux=2.5"),
        (DuffingScenario, {"substeps": 1e9, "t_sim": 10},
         r"substeps must be an integer in \[1, 1000\]; got substeps=1000000000.0"),
        (DuffingScenario, {"M": 5000}, r"M must be an integer in \[4, 2401\]"),
        (DuffingScenario, {"N_rts": 2500}, r"N_rts must be an integer in \[1, 2401\]"),
        (DuffingScenario, {"n_w": 51}, r"n_w must be an integer in \[1, 50\]"),
    ],
    ids=["samples", "samples-overflow", "state-memory", "N_exc", "ripple", "L",
         "N_energy", "filter_order", "N_aux-float", "substeps", "M", "N_rts", "n_w"],
)
def test_limits_are_refused_with_name_and_range(cls, setting, message):
    error = TypeError if setting.get("N_aux") == 2.5 else ValueError
    with pytest.raises(error, match=message):
        cls(**setting)


@pytest.mark.parametrize(
    "cls, settings, estimators",
    [
        (LinearScenario, [{}, {"L": 300, "N_energy": 100}, {"filter_order": 6}],
         ("oe", "arx", "ekf")),
        (DuffingScenario, [{}, {"n_w": 5, "N_rts": 10, "M": 50}, {"filter_order": 6}],
         ("modulating", "ekf")),
    ],
    ids=["linear", "duffing"],
)
def test_state_bound_holds_the_loop_states(cls, settings, estimators):
    # the memory check counts on this bound: never below the real state
    # count, and not so loose that it refuses runs that fit (< 2x)
    from rtcontrol.loops import duffing_loop, linear_loop
    loop = linear_loop if cls is LinearScenario else duffing_loop
    for kw in settings:
        s = cls(**kw)
        bound = s._loop_states()[0]
        counts = [loop(s, estimator=e).nstates for e in estimators]
        assert max(counts) <= bound < 2 * max(counts), (kw, counts, bound)


def test_the_pll_memory_is_checked_for_the_pll_alone():
    # its sync filter's ring grows as 1 / dt: at dt = 3.6e-7 the PLL's loop
    # has ~4000 states, the oe loop's bound 1690; t_sim = 0.08 fits the
    # latter (0.107 s) and not the former
    from rtcontrol.assembly import loop_parts

    s = LinearScenario(dt=3.6e-7, t_sim=0.08)
    loop_parts(s, "oe")
    with pytest.raises(ValueError, match=r"the PLL's sync filter\) x 8 B per sample"):
        loop_parts(s, "pll")


@pytest.mark.parametrize("step", [("a", 1e-7), (0.5, None), (0.5,)], ids=["text", "none", "short"])
def test_a_step_that_is_not_two_numbers_is_named(step):
    # one check (`_check_step`) for every scenario's steps
    with pytest.raises(ValueError, match=r"^m_step must be \(FRACTION >= 0, finite VALUE\)"):
        LinearScenario(m_step=step)
