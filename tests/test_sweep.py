"""`rtcontrol.sweep`: one row per (point, estimator, noise, seed), the same on
every executor, appended to a file and resumed after a kill (issue 16)."""

import concurrent.futures as cf
import csv
import math
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

import rtcontrol
from rtcontrol import sweeps
from rtcontrol.analysis import relative_error
from rtcontrol.fast import simulate_run
from rtcontrol.sweeps import TIMING, random_points, sweep, sweep_metrics

# Table 1 (1001 samples) with the paper's ARX estimator: the cheapest loop
# that runs on every machine (0.3 s a run without numba)
BASE = rtcontrol.LinearScenario()
GRID = {"N_exc": [25, 50], "m_step": [(0.25, 110e-9), (0.25, 130e-9)]}
NOISES = (0.0, 2e-5)


def _small(**kw):
    return sweep("linear", GRID, noises=NOISES, seeds=2, scenario=BASE,
                 estimator="arx", progress=False, **kw)


@pytest.fixture(scope="module")
def serial():
    return _small(workers=1)


def test_rows_are_the_plan_settings_then_axes_then_metrics(serial):
    # 4 points x (noise 0: one seed; 2e-5: seeds 1, 2)
    assert len(serial.rows) == 4 * 3
    cols = serial.columns()
    assert cols[:5] == ["N_exc", "m_step", "estimator", "noise", "seed"]
    assert cols[-2:] == list(TIMING)
    first = serial.rows[:3]
    assert [(r["noise"], r["seed"]) for r in first] == [(0.0, 1), (2e-5, 1), (2e-5, 2)]
    assert all(r["N_exc"] == 25 and r["m_step"] == (0.25, 110e-9) for r in first)
    assert all(isinstance(r["N_exc"], int) for r in serial.rows)


def test_two_local_workers_give_the_same_table(serial):
    assert _small(workers=2).without_timing() == serial.without_timing()


def test_any_executor_gives_the_same_table(serial):
    with cf.ProcessPoolExecutor(3) as pool:
        assert _small(executor=pool).without_timing() == serial.without_timing()


def test_a_dask_local_cluster_gives_the_same_table(serial):
    # dask.distributed is in the test extra: this runs in CI
    distributed = pytest.importorskip(
        "distributed", reason="needs the dask extra: pip install 'rtcontrol[dask]'")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=":0") as cluster, \
            distributed.Client(cluster) as client:
        table = _small(executor=client.get_executor())
    assert table.without_timing() == serial.without_timing()


def test_a_row_is_the_run_measured_independently():
    row = sweep("linear", {"N_exc": [50]}, noises=(2e-5,), seeds=[3], scenario=BASE,
                estimator="arx", workers=1, progress=False).rows[0]
    res = simulate_run(BASE, estimator="arx", noise=2e-5, seed=3, progress=False)
    t, sc = res.t, BASE
    w0 = relative_error(np.sqrt(res["c_f"] / res["m_f"]), np.sqrt(res["c"] / res["m"]))
    d = relative_error(res["d_f"], res["d"])
    ends = [*sc.schedule.step_times, t[-1] + sc.dt / 2]
    worst = max(np.median(w0[(t >= b - sc.steady_window - 1e-12) & (t < b - 1e-12)])
                for b in ends)
    assert row["ss_w0"] == pytest.approx(worst, rel=1e-12)  # same arithmetic
    assert row["held"] == pytest.approx(np.mean(res["held"] > 0.5))
    # settling after step 1: from the last sample above 1 % of omega_0 or d
    t1, t2 = sc.schedule.step_times[:2]
    seg = (t >= t1 - 1e-12) & (t < t2 - 1e-12)
    bad = np.flatnonzero(~(np.fmax(w0, d)[seg] <= 0.01))
    expect = (math.inf if bad.size and bad[-1] == seg.sum() - 1 else
              0.0 if not bad.size else t[seg][bad[-1] + 1] - t1)
    assert row["settle1_s1"] == pytest.approx(expect, abs=1e-12)
    assert row["settle1"] == max(row[f"settle1_s{i}"] for i in (1, 2, 3))
    assert row["resonance"] in (0.0, 1.0)
    assert row["cost_us"] == pytest.approx(1e6 * row["wall_s"] / (t.size - 1))


def test_the_file_is_the_table_and_a_restart_runs_nothing(tmp_path, serial, monkeypatch):
    out = tmp_path / "sweep.csv"
    first = _small(workers=1, out=out)
    assert first.without_timing() == serial.without_timing()
    with open(out, newline="") as f:
        records = list(csv.DictReader(f))
    assert len(records) == len(serial.rows)
    calls = []
    monkeypatch.setattr(sweeps, "run_point",
                        lambda *a, **k: calls.append(a) or pytest.fail("recomputed"))
    again = _small(workers=1, out=out)
    assert calls == [] and again.without_timing() == serial.without_timing()
    # the timing columns come back from the file too
    assert [r["wall_s"] for r in again.rows] == [r["wall_s"] for r in first.rows]


def test_a_row_cut_short_by_a_kill_is_run_again(tmp_path, serial):
    out = tmp_path / "sweep.csv"
    _small(workers=1, out=out)
    lines = out.read_text().splitlines(keepends=True)
    out.write_text("".join(lines[:5]) + lines[5][:17])  # 4 rows and a stub
    table = _small(workers=1, out=out)
    assert table.without_timing() == serial.without_timing()
    assert len(out.read_text().splitlines()) == 1 + len(serial.rows)


# the python-control engine: a row takes ~0.3-1 s on any machine (the
# compiled one takes 20 ms, and the whole sweep could end between two polls)
_KILLED = """
import sys, rtcontrol
from rtcontrol.sweeps import sweep
sweep("linear", {"N_exc": [20, 30, 40, 50, 60, 70]}, noises=(2e-5,), seeds=1,
      scenario=rtcontrol.LinearScenario(), estimator="arx", workers=1,
      engine="python-control", out=sys.argv[1], progress=False)
"""


def test_a_sweep_killed_half_way_finishes_on_restart(tmp_path, monkeypatch):
    out = tmp_path / "killed.csv"
    proc = subprocess.Popen([sys.executable, "-c", _KILLED, str(out)])
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline and proc.poll() is None:
        if out.exists() and len(out.read_text().splitlines()) >= 3:  # 2 rows
            break
        time.sleep(0.005)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    written = out.read_text().splitlines()[1:]
    n_written = sum(1 for line in written if line.count(",") == written[0].count(","))
    assert 2 <= n_written < 6, "the sweep must be killed half-way"
    ran = []
    real = sweeps.run_point
    monkeypatch.setattr(sweeps, "run_point",
                        lambda *a, **k: ran.append(a[1]) or real(*a, **k))
    table = sweep("linear", {"N_exc": [20, 30, 40, 50, 60, 70]}, noises=(2e-5,),
                  seeds=1, scenario=BASE, estimator="arx", workers=1,
                  engine="python-control", out=out, progress=False)
    assert len(ran) == 6 - n_written  # nothing written is recomputed
    assert [r["N_exc"] for r in table.rows] == [20, 30, 40, 50, 60, 70]
    fresh = sweep("linear", {"N_exc": [20, 30, 40, 50, 60, 70]}, noises=(2e-5,),
                  seeds=1, scenario=BASE, estimator="arx", workers=1,
                  engine="python-control", progress=False)
    assert table.without_timing() == fresh.without_timing()
    assert out.read_text().splitlines()[1:1 + n_written] == written[:n_written]


def test_parquet_files_are_written_and_resumed(tmp_path, serial, monkeypatch):
    pytest.importorskip("pyarrow", reason="needs pyarrow: pip install "
                        "'rtcontrol[parquet]'")
    import pyarrow.parquet as pq
    out = tmp_path / "sweep.parquet"
    _small(workers=2, out=out)
    table = pq.read_table(out)
    assert table.num_rows == len(serial.rows)
    assert table.column("seed").type.id == __import__("pyarrow").int64().id
    monkeypatch.setattr(sweeps, "run_point", lambda *a, **k: pytest.fail("recomputed"))
    assert _small(workers=1, out=out).without_timing() == serial.without_timing()


def test_a_file_of_another_sweep_is_refused(tmp_path):
    out = tmp_path / "other.csv"
    out.write_text("a,b\n1,2\n")
    with pytest.raises(ValueError, match="exists without .*other.csv.sweep.json"):
        _small(workers=1, out=out)
    (tmp_path / "other.csv.sweep.json").write_text("{}")
    with pytest.raises(ValueError, match="holds rows of another sweep"):
        _small(workers=1, out=out)


def test_resume_checks_every_row_against_the_plan(tmp_path, serial):
    out = tmp_path / "sweep.csv"
    _small(workers=1, out=out)
    lines = out.read_text().splitlines(keepends=True)
    dup = tmp_path / "dup.csv"
    dup.write_text("".join(lines + [lines[3]]))
    (tmp_path / "dup.csv.sweep.json").write_text(
        (tmp_path / "sweep.csv.sweep.json").read_text())
    with pytest.raises(ValueError, match=f"row {len(lines)} repeats row 3"):
        _small(workers=1, out=dup)
    # a smaller plan: the rows of the point it leaves out are foreign
    with pytest.raises(ValueError, match="row .* is not in this sweep's plan"):
        sweep("linear", {"N_exc": [25], "m_step": GRID["m_step"]}, noises=NOISES,
              seeds=2, scenario=BASE, estimator="arx", progress=False, workers=1,
              out=out)
    (tmp_path / "sweep.csv.sweep.json").unlink()
    with pytest.raises(ValueError, match="exists without"):
        _small(workers=1, out=out)


@pytest.mark.parametrize("workers", [0, -2])
def test_a_refused_sweep_writes_nothing(tmp_path, workers):
    with pytest.raises(ValueError, match="workers must be an integer >= 1"):
        _small(workers=workers, out=tmp_path / "s.csv")
    assert list(tmp_path.iterdir()) == []


def test_a_corrupt_sweep_file_is_named(tmp_path):
    out = tmp_path / "bad.csv"
    out.write_bytes(b"\xff\xfe\x00garbage")
    (tmp_path / "bad.csv.sweep.json").write_text("{")
    with pytest.raises(ValueError, match="bad.csv.sweep.json is not a sweep's description"):
        _small(workers=1, out=out)


def test_estimator_and_noise_can_be_axes_of_the_grid():
    t = sweep("linear", {"estimator": ["arx", "oe"], "noise": [0.0]}, scenario=BASE,
              workers=1, progress=False)
    assert [(r["estimator"], r["noise"], r["seed"]) for r in t.rows] == [
        ("arx", 0.0, 1), ("oe", 0.0, 1)]
    assert t.settings == ()


def test_summary_is_the_median_over_seeds(serial):
    rows = serial.summary(["ss_w0"])
    assert len(rows) == 8 and {r["seeds"] for r in rows} == {1, 2}
    noisy = [r for r in serial.rows if r["noise"] > 0][:2]
    assert rows[1]["ss_w0"] == pytest.approx(np.median([r["ss_w0"] for r in noisy]))
    assert "ss_w0" in serial.table(["ss_w0"])


def test_plot_draws_a_panel_per_metric(serial):
    import matplotlib
    matplotlib.use("Agg")
    fig = serial.plot(y=["settle5", "ss_w0", "ss_d"]).figure
    assert len(fig.axes) == 3 and fig.axes[-1].get_xlabel() == "N_exc"


def test_keep_returns_the_runs_asked_for():
    t = sweep("linear", {"N_exc": [25, 50]}, scenario=BASE, estimator="arx",
              workers=2, keep=lambda i: i == 1, progress=False)
    assert list(t.examples) == [1]
    assert t.examples[1].scenario.N_exc == 50


def test_random_points_are_a_latin_hypercube_of_typed_settings():
    pts = random_points({"L": (60, 300), "cutoff": (0.02, 0.5)}, 8, seed=3)
    assert len(pts) == 8 and all(isinstance(p["L"], int) for p in pts)
    cut = np.array([p["cutoff"] for p in pts])
    assert np.all((cut >= 0.02) & (cut <= 0.5))
    # one point in each of the 8 strata of every coordinate
    strata = np.floor((cut - 0.02) / (0.48 / 8)).astype(int)
    assert sorted(strata) == list(range(8))
    assert random_points({"L": (60, 300)}, 4, seed=3) == random_points(
        {"L": (60, 300)}, 4, seed=3)


@pytest.mark.parametrize("kw, match", [
    ({"grid": {"nope": [1]}}, "unknown setting 'nope'"),
    ({"grid": {"N_exc": 5}}, r"grid\['N_exc'\] must be a sequence"),
    ({"grid": {"N_exc": [2.5]}}, "N_exc must be an integer"),
    ({"grid": {"N_exc": [0]}}, "N_exc"),
    ({"grid": {"estimator": ["kalman"]}}, "estimator must be one of"),
    ({"workers": 0}, "workers must be an integer >= 1"),
    ({"seeds": 0}, "seeds must be an integer >= 1"),
    ({"noises": (-1.0,)}, "noise"),
    ({"grid": None, "points": [{"N_exc": 5}, {"L": 50}]}, "same names"),
    ({"points": [{"N_exc": 5}]}, "grid or points"),
])
def test_bad_input_names_the_setting(kw, match):
    kw = {"grid": {"N_exc": [25]}, **kw}
    with pytest.raises(ValueError, match=match):
        sweep("linear", scenario=BASE, estimator="arx", progress=False, **kw)


def test_no_run_starts_before_every_point_is_checked(tmp_path):
    out = tmp_path / "x.csv"
    with pytest.raises(ValueError, match="N_exc"):
        sweep("linear", {"N_exc": [25, -1]}, scenario=BASE, out=out, workers=1)
    assert not out.exists()


def test_sweep_metrics_has_the_loops_columns():
    res = simulate_run(rtcontrol.DuffingScenario.table_2(), progress=False)
    row = sweep_metrics(res)
    assert {"ss_a2", "ss_a3", "settle1_s2", "resonance", "held"} <= set(row)
    assert "ss_w0" not in row


# -- auto-tuning -------------------------------------------------------------

from rtcontrol.autotuning import (  # noqa: E402
    TuneProblem, TuneResult, autotune, pareto_front)


def test_pareto_front_keeps_exactly_the_undominated():
    pts = [{"settle": s, "error": e, "id": i} for i, (s, e) in enumerate(
        [(1, 5), (2, 3), (3, 4), (4, 1), (2, 6), (5, 1), (3, 3)])]
    assert [p["id"] for p in pareto_front(pts)] == [0, 1, 3]


@pytest.fixture(scope="module", params=["tpe", "de", "random"])
def tuned(request):
    # ARX on Table 1 at 80 dB, one tuning and one report seed (cheap); optuna
    # (tpe) is in the test extra
    return autotune(BASE, {"N_exc": (10, 100), "obs_ratio": (0.05, 2.0)},
                    objective="settle5", budget=8, estimator="arx", workers=1,
                    noise=2e-6, seeds=(1,), report_seeds=(2,), method=request.param,
                    progress=False)


def test_tpe_without_optuna_says_what_to_install(monkeypatch):
    monkeypatch.setitem(sys.modules, "optuna", None)  # import optuna -> ImportError
    with pytest.raises(ValueError, match=r"pip install 'rtcontrol\[tune\]'"):
        autotune(BASE, {"N_exc": (10, 100)}, budget=4, estimator="arx", workers=1,
                 progress=False)


def test_autotune_searches_the_box_and_never_loses_to_the_default(tuned):
    h = tuned.history
    assert h[0]["N_exc"] == BASE.N_exc and h[0]["obs_ratio"] == BASE.obs_ratio
    assert 4 <= len(h) <= 8 + 6  # the budget, and at most one more population
    assert len({(p["N_exc"], p["obs_ratio"]) for p in h}) == len(h)  # no repeats
    assert all(isinstance(p["N_exc"], int) and 10 <= p["N_exc"] <= 100 for p in h)
    assert all(0.05 <= p["obs_ratio"] <= 2.0 for p in h)
    best = [p for p in h if all(p[k] == v for k, v in tuned.best.items())][0]
    assert best["feasible"] and best["cost"] == min(p["cost"] for p in h
                                                    if p["feasible"])
    assert best["cost"] <= h[0]["cost"]


def test_autotune_front_dominates_every_candidate(tuned):
    front = tuned.front
    assert all(a["settle"] <= b["settle"] and a["error"] > b["error"]
               for a, b in zip(front, front[1:]))
    for p in tuned.history:
        assert any(f["settle"] <= p["settle"] and f["error"] <= p["error"]
                   for f in front)


def test_autotune_reports_on_other_seeds(tuned):
    assert tuned.tune_seeds == (1,) and tuned.report_seeds == (2,)
    which = [r["which"] for r in tuned.report]
    assert which[:2] == ["default", "best"] and len(which) == 2 + len(tuned.front)
    assert tuned.report[0]["error"] == pytest.approx(1.0)  # the default vs itself
    # the report ran other noise: the default's figures differ from the tuning's
    assert tuned.report[0]["ss_w0"] != tuned.history[0]["ss_w0"]
    assert "settle" in tuned.table()


def test_autotune_writes_candidates_and_report(tuned, tmp_path):
    import matplotlib
    matplotlib.use("Agg")
    tuned.to_csv(tmp_path / "t.csv")
    with open(tmp_path / "t.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == len(tuned.history) + len(tuned.report)
    assert {r["set"] for r in rows} == {"tune", "report"}
    assert len(tuned.plot().axes) == 1
    back = TuneResult.from_csv(tmp_path / "t.csv", "linear")
    assert back.best == tuned.best and back.default == tuned.default
    assert back.history == [{"set": "tune", "which": "candidate", **{
        k: p[k] for k in back.history[0] if k not in ("set", "which")}}
        for p in tuned.history]
    assert len(back.front) == len(tuned.front) and len(back.plot().axes) == 1


def test_a_default_outside_the_box_is_clipped_into_it():
    p = TuneProblem(BASE, {"N_exc": (60, 100)}, estimator="arx", workers=1)
    assert p.default_x().tolist() == [60.0]
    assert p.settings([71.6]) == {"N_exc": 72}


@pytest.mark.parametrize("kw, match", [
    ({"knobs": {"nope": (1, 2)}}, "unknown knob 'nope'"),
    ({"knobs": {"N_exc": (50, 10)}}, "low < high"),
    ({"knobs": {"N_exc": (None, 10)}}, "two numbers low < high"),
    ({"knobs": {"aux": (0, 1)}}, "knob aux must be a number setting"),
    ({"knobs": {"delta_obs": (1e3, 1e4)}}, "knob delta_obs is None"),
    # the observer's rate: delta_obs, else obs_ratio, else obs_factor
    ({"knobs": {"obs_factor": (2.0, 40.0)}},
     "knob obs_factor cannot act: obs_ratio=0.43 overrides it"),
    ({"scenario": BASE.replace(delta_obs=5e3), "knobs": {"obs_ratio": (0.1, 1.0)}},
     "knob obs_ratio cannot act: delta_obs=5000.0 overrides it"),
    ({"knobs": {"N_exc": (0, 10)}}, "N_exc"),  # an end that is no setting
    ({"constraints": {"ss_omega": 0.1}}, "unknown constraint 'ss_omega'"),
    ({"steady": 1e-9}, r"steady must be in \[2 dt"),
    ({"workers": 0}, "workers must be an integer >= 1"),
    ({"seeds": (1, 2), "report_seeds": (2, 3)}, "report_seeds must differ"),
    ({"budget": 2}, "budget must be an integer >= 4"),
    ({"method": "grid"}, "method must be"),
    ({"objective": "fast"}, "objective must be"),
])
def test_autotune_bad_input_names_the_setting(kw, match):
    kw = {"scenario": BASE, "knobs": {"N_exc": (10, 100)}, "workers": 1, **kw}
    with pytest.raises(ValueError, match=match):
        autotune(estimator="arx", progress=False, **kw)


def test_every_default_knob_acts_under_the_default_scenarios():
    for kind in rtcontrol.registry.LOOPS.values():
        for est in kind.estimators if "tune" in kind.commands else ():
            knobs = kind.default_knobs(est)
            assert knobs, (kind.name, est)
            rtcontrol.autotuning.check_knobs(kind.scenario_class(), knobs)


def test_sweep_and_tune_on_the_command_line(tmp_path, capsys):
    from rtcontrol.cli import main
    out, png = tmp_path / "s.csv", tmp_path / "s.png"
    assert main(["sweep", "linear", "--estimator", "arx", "--grid", "N_exc=25;50",
                 "--grid", "m_step=0.25,110e-9;0.25,130e-9", "--noise", "0;2e-5",
                 "--seeds", "2", "--workers", "2", "--out", str(out), "--plot",
                 str(png), "--quiet"]) == 0
    with open(out, newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 12 and png.stat().st_size > 0
    assert {r["m_step"] for r in rows} == {"0.25,1.1e-07", "0.25,1.3e-07"}
    tout = tmp_path / "t.csv"
    assert main(["tune", "linear", "--estimator", "arx", "--knob", "N_exc=10;100",
                 "--budget", "4", "--seeds", "1", "--workers", "1", "--objective",
                 "settle5", "--out", str(tout)]) == 0
    text = capsys.readouterr().out
    assert "best: --set N_exc=" in text and tout.stat().st_size > 0


@pytest.mark.parametrize("argv, match", [
    (["sweep", "linear", "--grid", "N_exc=2x", "--out", "{o}"], "--grid N_exc must be"),
    (["sweep", "linear", "--grid", "foo=1", "--out", "{o}"], "unknown setting 'foo'"),
    (["sweep", "linear", "--grid", "N_exc", "--out", "{o}"], "NAME=V1;V2"),
    (["sweep", "linear", "--grid", "N_exc=5", "--noise", "a", "--out", "{o}"],
     "--noise must be numbers"),
    (["sweep", "linear", "--grid", "N_exc=5"], "--out"),
    (["sweep", "linear", "--grid", "N_exc=5", "--workers", "2", "--scheduler",
      "local", "--out", "{o}"], "not allowed with"),
    (["tune", "linear", "--knob", "N_exc=10"], "NAME=LOW;HIGH"),
    (["tune", "linear", "--knob", "y_bits=none;8"], "two numbers"),
    (["sweep", "linear", "--grid", "N_exc=25", "--grid", "N_exc=50", "--out", "{o}"],
     "given twice"),
    (["tune", "linear", "--knob", "N_exc=10;5", "--workers", "1"], "low < high"),
    (["tune", "linear", "--knob", "obs_factor=2;40", "--budget", "4"],
     "knob obs_factor cannot act: obs_ratio=0.43 overrides it"),
])
def test_bad_command_lines_exit_2(argv, match, tmp_path, capsys):
    from rtcontrol.cli import main
    argv = [a.replace("{o}", str(tmp_path / "o.csv")) for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert match in err and err.count("\n") == 1
    assert not (tmp_path / "o.csv").exists()


def test_compare_on_two_workers_gives_the_same_rows():
    from rtcontrol.comparison import compare

    def rows(**kw):
        r = compare("linear", noises=(0.0, 2e-5), seeds=2, methods=("arx",),
                    progress=False, **kw)
        return [{k: v for k, v in row.items() if k != "cost_us"} for row in r.rows], r

    one, r1 = rows(workers=1)
    two, r2 = rows(workers=2)
    assert one == two and len(one) == 2 and one[1]["seeds"] == 2
    assert list(r2.examples) == ["arx"] and r2.examples["arx"].noise == 2e-5


def test_text_settings_named_none_stay_text():
    t = sweep("linear", {"aux": ["none", "steps"]}, scenario=BASE, estimator="arx",
              workers=1, progress=False)
    assert [r["aux"] for r in t.rows] == ["none", "steps"]
    assert sweeps._normalise(type(BASE), "y_bits", "none") is None
    assert sweeps._normalise(type(BASE), "aux", "none") == "none"


def test_optional_settings_round_trip_through_the_files(tmp_path, monkeypatch):
    grid = {"y_bits": [None, 12]}
    for name in ("opt.csv", "opt.parquet"):
        if name.endswith("parquet"):
            pytest.importorskip("pyarrow")
        out = tmp_path / name
        first = sweep("linear", grid, scenario=BASE, estimator="arx", workers=1,
                      out=out, progress=False)
        with monkeypatch.context() as mp:
            mp.setattr(sweeps, "run_point", lambda *a, **k: pytest.fail("recomputed"))
            again = sweep("linear", grid, scenario=BASE, estimator="arx", workers=1,
                          out=out, progress=False)
        assert again.without_timing() == first.without_timing()
        assert [r["y_bits"] for r in again.rows] == [None, 12]


def test_a_file_of_another_base_scenario_is_refused(tmp_path):
    out = tmp_path / "s.csv"
    sweep("linear", {"N_exc": [25]}, scenario=BASE, estimator="arx", workers=1,
          out=out, progress=False)
    with pytest.raises(ValueError, match="scenario differ"):
        sweep("linear", {"N_exc": [25]}, scenario=BASE.replace(r=0.6),
              estimator="arx", workers=1, out=out, progress=False)


def test_points_in_any_key_order_resume(tmp_path, monkeypatch):
    out = tmp_path / "p.csv"
    pts = [{"N_exc": 25, "cutoff": 0.075}, {"cutoff": 0.075, "N_exc": 50}]
    sweep("linear", points=pts, scenario=BASE, estimator="arx", workers=1, out=out,
          progress=False)
    monkeypatch.setattr(sweeps, "run_point", lambda *a, **k: pytest.fail("recomputed"))
    t = sweep("linear", points=pts, scenario=BASE, estimator="arx", workers=1,
              out=out, progress=False)
    assert [r["N_exc"] for r in t.rows] == [25, 50]
    assert len(out.read_text().splitlines()) == 3


def test_noise_free_runs_with_random_faults_run_every_seed():
    t = sweep("linear", {"y_dropout": [0.0, 0.05]}, seeds=[4, 5], scenario=BASE,
              estimator="arx", workers=1, progress=False)
    assert [(r["y_dropout"], r["seed"]) for r in t.rows] == [
        (0.0, 4), (0.05, 4), (0.05, 5)]


@pytest.mark.parametrize("x", ["m_step", "y_bits"])
def test_plot_takes_steps_and_none_as_categories(x):
    import matplotlib
    matplotlib.use("Agg")
    grid = {"m_step": [(0.25, 110e-9), (0.25, 130e-9)]} if x == "m_step" else {
        "y_bits": [None, 12]}
    t = sweep("linear", grid, scenario=BASE, estimator="arx", workers=1,
              progress=False)
    fig = t.plot().figure
    labels = [lab.get_text() for lab in fig.axes[-1].get_xticklabels()]
    assert labels == (["0.25,1.1e-07", "0.25,1.3e-07"] if x == "m_step"
                      else ["none", "12"])


def test_sweep_names_the_points_whose_segments_are_too_short(capsys):
    """A PLL needs segments of several ms to settle: at t_sim = 1 ms (0.25 ms
    segments) it never does, and the sweep says so; the oe estimator
    settles within Table 1's segments and gets no note."""
    short = sweep("linear", {"N_exc": [50]}, scenario=rtcontrol.LinearScenario(t_sim=1e-3),
                  estimator="pll", workers=1, progress=False)
    notes = short.unsettled()
    assert len(notes) == 1 and notes[0].startswith("N_exc=50, estimator=pll, noise=0")
    assert "raise t_sim" in notes[0]
    table1 = sweep("linear", {"N_exc": [50]}, scenario=rtcontrol.LinearScenario(),
                   estimator="oe", workers=1, progress=False)
    assert table1.unsettled() == []
