"""Comparison harness: same noise for every method, the CSV contract."""

import csv
import math

import numpy as np
import pytest

from rtcontrol.cli import main
from rtcontrol.comparison import compare, delta_obs_study
from rtcontrol.scenarios import DuffingScenario, LinearScenario


@pytest.fixture(scope="module")
def short_linear():
    return compare("linear", noises=(0.0, 1e-7), seeds=2,
                   scenario=LinearScenario(t_sim=2.0e-3), progress=False)


def test_rows_cover_every_method_and_noise(short_linear):
    rows = short_linear.rows
    assert [(r["method"], r["noise"], r["seeds"]) for r in rows] == [
        ("oe", 0.0, 1), ("oe", 1e-7, 2), ("arx", 0.0, 1), ("arx", 1e-7, 2),
        ("ekf", 0.0, 1), ("ekf", 1e-7, 2), ("pll", 0.0, 1), ("pll", 1e-7, 2),
        ("oe+free", 0.0, 1), ("oe+free", 1e-7, 2)]
    cols = short_linear.columns()
    assert cols[:3] == ["method", "noise", "seeds"]
    for name in ("settle1_s1", "settle5_s3", "never1", "ss_w0", "ss_d_max",
                 "resonance", "cost_us"):
        assert name in cols


def test_methods_see_the_same_noise(short_linear):
    ex = short_linear.examples
    noise = {m: r.response.inputs[0] for m, r in ex.items()}
    np.testing.assert_array_equal(noise["arx"], noise["ekf"])
    np.testing.assert_array_equal(noise["arx"], noise["oe"])
    np.testing.assert_array_equal(noise["arx"], noise["pll"])
    np.testing.assert_array_equal(noise["arx"], noise["oe+free"])
    assert np.std(noise["arx"]) > 0
    # the variant is the estimator with the observer-free drive
    assert ex["oe+free"].scenario.observer == "none"
    assert ex["oe"].scenario.observer == "luenberger"
    assert ex["oe+free"].estimator == "oe"


def test_noise_free_arx_row_matches_its_own_run(short_linear):
    row = next(r for r in short_linear.rows if r["method"] == "arx")
    assert row["never1"] == 0.0 and row["resonance"] == 1.0
    # 0.5 ms segments, steps settle in ~0.2 ms: noise-free steady state exact
    assert row["ss_w0"] < 1e-6 and row["cost_us"] > 0


def test_compare_cli_writes_csv(tmp_path):
    out = tmp_path / "cmp.csv"
    assert main(["compare", "duffing", "--quiet", "--noise", "0", "--seeds", "1",
                 "--set", "t_sim=25.2", "--out", str(out)]) == 0
    with open(out) as f:
        rows = list(csv.DictReader(f))
    assert [r["method"] for r in rows] == ["modulating", "ekf"]
    assert set(rows[0]) >= {"method", "noise", "seeds", "ss_a2", "ss_a3", "cost_us"}


@pytest.mark.parametrize(
    "kw, message",
    [({"seeds": 0}, "seeds must be an integer >= 1"),
     ({"noises": (-1.0,)}, "noise must be >= 0"),
     ({"methods": ("kalman",)}, "method must be one of"),
     ({"methods": ("modulating+free",)}, "method must be one of modulating, ekf; "
                                        "got 'modulating\\+free'")],
    ids=["seeds", "noise", "method", "no-free-duffing"])
def test_compare_rejects_bad_settings(kw, message):
    with pytest.raises(ValueError, match=message):
        compare("duffing", scenario=DuffingScenario(t_sim=10.0), **kw)


@pytest.mark.parametrize("method", ["pll+free", "oe+fast", "oe+"])
def test_compare_names_the_linear_methods(method):
    with pytest.raises(ValueError, match=r"method must be one of oe, arx, ekf, pll, "
                                         r"oe\+free, arx\+free, ekf\+free; got "):
        compare("linear", methods=(method,), scenario=LinearScenario(t_sim=1e-3))


@pytest.mark.parametrize("setting, methods", [
    ({"aux": "tone"}, ["oe", "arx", "ekf", "pll"]),
    ({"observer": "none"}, ["oe+free", "arx+free", "ekf+free"]),
], ids=["aux-tone", "observer-free"])
def test_default_methods_are_those_the_scenario_runs(setting, methods):
    # the observer-free variant needs aux='none', the PLL an observer setting
    # of its own; on an observer-free scenario every row says '+free'
    sc = LinearScenario(t_sim=4e-4, **setting)
    rows = compare("linear", scenario=sc, progress=False).rows
    assert [r["method"] for r in rows] == methods


def test_observer_merit_prefers_a_faster_observer_than_the_paper():
    # Table 1: delta = d / 2m, omega_0 = sqrt(c / m)
    sc = LinearScenario()
    delta, w0 = sc.d / (2 * sc.m), math.sqrt(sc.c / sc.m)
    rows = delta_obs_study(sc, [10 * delta, w0])
    paper, fast = rows
    assert fast["peak_x_error"] < 0.3 * paper["peak_x_error"]  # measured 0.07 vs 0.82
    assert fast["noise_gain"] < paper["noise_gain"]
    assert fast["settle_hat"] <= 0.2e-3 and paper["settle_hat"] <= 0.2e-3


def test_compare_names_the_methods_whose_segments_are_too_short():
    short = compare("linear", noises=(0.0,), seeds=1,
                    scenario=LinearScenario(t_sim=0.001), progress=False)
    notes = short.unsettled()
    assert any(n.startswith("pll at noise 0 did not settle") for n in notes)
    assert all("0.25 ms the shortest" in n for n in notes)
