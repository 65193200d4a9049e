"""The two-mass loop in the studies: compare (rows per tracked mode set),
sweep and tune, through the command line, on short runs (python-control:
about 1 ms per sample)."""

import csv
import math

from rtcontrol.cli import main

#: 4 ms: the m1 step at 1.33 ms, the c12 step at 2.67 ms, a 300-sample window
#: in each segment
SHORT = ["--set", "t_sim=4e-3"]


def _rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_compare_twomass_has_a_row_per_tracked_mode_set(tmp_path, capsys):
    out = tmp_path / "cmp.csv"
    assert main(["compare", "twomass", "--seeds", "1", "--quiet", *SHORT,
                 "--out", str(out)]) == 0
    rows = {r["method"]: r for r in _rows(out)}
    assert list(rows) == ["oe", "oe+mode1", "oe+mode2"]
    for q in ("w1", "w2", "zeta1", "zeta2"):
        assert math.isfinite(float(rows["oe"][f"ss_{q}"]))
    # a mode the run does not track has no steady-state error
    assert math.isnan(float(rows["oe+mode1"]["ss_w2"]))
    assert math.isfinite(float(rows["oe+mode1"]["ss_w1"]))
    assert math.isnan(float(rows["oe+mode2"]["ss_zeta1"]))
    # noise-free, as the two-mass loop's own criterion: steady w within 1e-6
    assert float(rows["oe"]["ss_w1"]) < 1e-6 and float(rows["oe+mode1"]["ss_w1"]) < 1e-6


def test_sweep_twomass_over_the_update_interval(tmp_path):
    out = tmp_path / "sweep.csv"
    assert main(["sweep", "twomass", "--grid", "N_exc=25;50", "--seeds", "1", "--quiet",
                 *SHORT, "--out", str(out)]) == 0
    rows = sorted(_rows(out), key=lambda r: int(r["N_exc"]))  # in the order they finished
    assert [r["N_exc"] for r in rows] == ["25", "50"]
    assert all(float(r["ss_w1"]) < 1e-6 and float(r["ss_w2"]) < 1e-6 for r in rows)


def test_tune_twomass_runs_with_its_default_knobs(tmp_path):
    out = tmp_path / "tune.csv"
    assert main(["tune", "twomass", "--budget", "4", "--seeds", "1", "--method", "random",
                 "--quiet", *SHORT, "--out", str(out)]) == 0
    rows = _rows(out)
    assert {"N_exc", "L", "obs_ratio", "width"} <= set(rows[0])
