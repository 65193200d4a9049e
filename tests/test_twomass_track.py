"""The two-mass loop on an instrument: `Tracker` and `rtcontrol track twomass`.

References: the simulated loop (`simulate_run`, compiled) driven by the same
plant; an independent plant (scipy's `cont2discrete` ZOH of model (10)) for
the resonance. Fed the package's plant (the matrices the simulation steps,
`TwoMassPlantSettings.zoh_segments`) the Tracker runs the simulator's
per-sample kernel in the same order: bit-identical, and so are the pipe's
answers (17 significant digits read back exactly). Fed the independent plant,
the forces differ by the two ZOHs' rounding (~1e-16 per sample) amplified by
the fit's conditioning; what is asserted there is the issue's resonance: each
mode's amplitude within 0.9-1.1 of the set point outside the first window and
5 periods of the slower mode after each step.
"""

import json
import math
import subprocess
import sys

import numpy as np
import pytest
import scipy.signal

import rtcontrol as rt
from rtcontrol.blocks.plants import TwoMassPlantSettings
from rtcontrol.loops.twomass import _modal_tracks
from rtcontrol.mimo import TWOMASS_PARAMETERS, mechanical_state_space, twomass_matrices
from rtcontrol.sampling import zoh_step_vector

SHORT = rt.TwoMassScenario(t_sim=0.006)  # both steps (2 ms, 4 ms)


class _Plant:
    """The scenario's two-mass plant, stepped sample by sample: the package's
    ZOH matrices or scipy's."""

    def __init__(self, sc, kind="package"):
        self.sc, self.kind = sc, kind
        st = TwoMassPlantSettings.from_scenario(sc)
        self.true = np.column_stack(st.true_series(sc.timepts))
        self.segment, self.Phis, self.Gams = st.zoh_segments(sc.timepts)
        self.cache = {}
        self.x = st.initial_state(sc)

    def step(self, k, u):
        if self.kind == "package":
            s = self.segment[k]
            self.x = zoh_step_vector(self.Phis[s], self.Gams[s], self.x, np.asarray(u, float))
            return
        p = tuple(self.true[k])
        if p not in self.cache:
            A, B, C = mechanical_state_space(*twomass_matrices(*p))
            Ad, Bd, *_ = scipy.signal.cont2discrete((A, B, C, np.zeros((2, 2))),
                                                    self.sc.dt, "zoh")
            self.cache[p] = Ad, Bd
        Ad, Bd = self.cache[p]
        self.x = Ad @ self.x + Bd @ np.asarray(u, float)


def _drive(tracker, sc, noise=0.0, seed=None, lost=()):
    plant = _Plant(sc)
    w = np.random.default_rng(seed).standard_normal((2, sc.timepts.size)) * noise
    us, rows = [], []
    for k in range(sc.timepts.size):
        y = [plant.x[0] + w[0, k], plant.x[1] + w[1, k]]
        for c in lost:
            if k % 97 == c:  # a lost sample of channel c now and then
                y[c] = float("nan")
        u = tracker.step(y)
        us.append(u)
        rows.append(tracker.row)
        plant.step(k, u)
    return np.array(us), rows


@pytest.mark.parametrize("noise, seed", [(0.0, None), (2e-5, 4)], ids=["noise-free", "60dB"])
def test_tracker_fed_the_plant_reproduces_the_simulated_loop(noise, seed):
    ref = rt.simulate_run(SHORT, engine="fast", noise=noise, seed=seed, progress=False)
    u, rows = _drive(rt.Tracker(SHORT), SHORT, noise, seed)
    np.testing.assert_array_equal(u[:, 0], ref["u1"])
    np.testing.assert_array_equal(u[:, 1], ref["u2"])
    for p in TWOMASS_PARAMETERS:
        np.testing.assert_array_equal([r[f"{p}_f"] for r in rows], ref[f"{p}_f"], err_msg=p)
    np.testing.assert_array_equal([r["held"] for r in rows], ref["held"])
    assert [r["t"] for r in rows] == list(SHORT.timepts)


def test_a_lost_channel_is_predicted_and_the_run_goes_on():
    tr = rt.Tracker(SHORT)
    u, rows = _drive(tr, SHORT, lost=(0, 1))
    lost1 = np.array([r["lost1"] for r in rows])
    lost2 = np.array([r["lost2"] for r in rows])
    k = np.arange(SHORT.timepts.size)
    # every dropped sample is lost on its channel alone; beyond them the gate
    # rejects a few (noise-free, the innovation jumps where the model in use
    # changes: measured 0.4-0.5 % of the samples of a whole run)
    assert np.all(lost1[k % 97 == 0] == 1) and np.all(lost2[k % 97 == 1] == 1)
    assert np.mean(lost1[k % 97 != 0]) < 0.02 and np.mean(lost2[k % 97 != 1]) < 0.02
    assert np.all(np.isfinite(u))
    # a lost sample in one channel in 97 leaves the noise-free tracking exact
    ref = rt.simulate_run(SHORT, engine="fast", progress=False)
    for q in ("w1", "w2"):
        w_f = np.array([r[f"{q}_hat"] for r in rows])[-1]
        assert abs(w_f / ref[q][-1] - 1) < 1e-6, q
    with pytest.raises(ValueError, match=r"y must be 2 numbers \(y1, y2\)"):
        tr.step(0.01)


def test_checkpoint_resumes_bit_for_bit():
    tr = rt.Tracker(SHORT)
    u_all, _ = _drive(tr, SHORT, 2e-5, 5)
    part = rt.Tracker(SHORT)
    plant = _Plant(SHORT)
    w = np.random.default_rng(5).standard_normal((2, SHORT.timepts.size)) * 2e-5
    us = []
    for k in range(SHORT.timepts.size):
        if k == 777:  # between two fits, the estimate held and in use
            part = rt.Tracker.restore(json.loads(json.dumps(part.checkpoint())))
        u = part.step((plant.x[0] + w[0, k], plant.x[1] + w[1, k]))
        us.append(u)
        plant.step(k, u)
    np.testing.assert_array_equal(np.array(us), u_all)


# -- the pipe ------------------------------------------------------------------

def _track(*args):
    return subprocess.Popen([sys.executable, "-m", "rtcontrol", "track", "twomass", *args],
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                            stderr=subprocess.DEVNULL, text=True, bufsize=1)


def _pipe(sc, kind, log=None):
    proc = _track(*(["--log", str(log)] if log else []))
    plant = _Plant(sc, kind)
    us, q, v = [], [], []
    for k in range(sc.timepts.size):
        sep = " " if k % 2 else ","  # whitespace or commas
        proc.stdin.write(f"{float(plant.x[0])!r}{sep}{float(plant.x[1])!r}\n")
        proc.stdin.flush()
        u = [float(f) for f in proc.stdout.readline().split()]
        us.append(u)
        q.append(plant.x[:2].copy())
        v.append(plant.x[2:].copy())
        plant.step(k, u)
    proc.stdin.close()
    assert proc.wait(timeout=120) == 0
    return np.array(us), np.array(q).T, np.array(v).T, plant.true


def test_track_pipe_keeps_both_modes_at_their_set_point():
    sc = rt.TwoMassScenario()
    _, q, v, true = _pipe(sc, "scipy")
    _, _, amp = _modal_tracks(true, q, v)
    t = sc.timepts
    rows = np.unique(true, axis=0)
    w_slow = min(rt.mimo.modal_analysis(*twomass_matrices(*r))[0][0] for r in rows)
    after = np.zeros(t.size, bool)
    for ts in sc.schedule.step_times:
        after |= (t >= ts) & (t < ts + 5 * 2 * math.pi / w_slow)
    keep = (np.arange(t.size) >= sc.L) & ~after
    for i in sc.tracked_modes:
        a = amp[i][keep] / sc.x0
        assert 0.9 <= a.min() and a.max() <= 1.1, (i, a.min(), a.max())


def test_track_pipe_answers_the_simulation_with_the_package_plant(tmp_path):
    sc = rt.TwoMassScenario(t_sim=0.004)
    log = tmp_path / "log.csv"
    us, *_ = _pipe(sc, "package", log)
    ref = rt.simulate_run(sc, engine="fast", progress=False)
    np.testing.assert_array_equal(us[:, 0], ref["u1"])  # 17 digits: exact
    np.testing.assert_array_equal(us[:, 1], ref["u2"])
    header = log.read_text().splitlines()[0].split(",")
    assert header == rt.loops.registry.LOOPS["twomass"].track_columns
