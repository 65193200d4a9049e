"""Cost per closed-loop step of each loop on both engines.

Run from the repository root::

    python benchmarks/bench_engines.py [--repeat 5]

Per loop (Table 1 with the default ``oe`` and the paper's ``arx``
estimator, Table 2 with ``modulating``, the Duffing default: Hann
weights, GLS, and the two-mass loop noise-free and at 60 dB) and engine,
the cost of one closed-loop step is measured
in-process as the difference of a long and a short run, divided by the
difference of their sample counts, after compilation: the start-up
(compilation, the first re-acquisition, building the plan) cancels, and so
do the parameter steps (they sit at fractions of t_sim: both runs have the
same steps). Best of `--repeat` (python-control: best of 3 long and 3
short runs). Then the cost of one `rtcontrol.Tracker.step` call (the loop
without its plant, for an instrument): median, 90th and 99th percentile
over a whole run fed by the package's plant, Python call included, after
one warm-up run.
Also: ``rtcontrol --help`` and an argument error, wall clock in a child
process (best of 3), and whether ``import rtcontrol`` loads
``matplotlib.pyplot`` or ``control``.
"""

from __future__ import annotations

import argparse
import platform
import subprocess
import sys
import time

import control as ct
import numpy as np

import rtcontrol as rt
from rtcontrol._jit import HAVE_NUMBA
from rtcontrol.fast import _Plan

BUDGET_US = 3.6  # one sample of the paper's MEMS loop


def _compiled_run_s(scenario, estimator, noise=0.0) -> float:
    if scenario.kind == "twomass":  # its own driver (no SISO plan)
        t0 = time.perf_counter()
        rt.simulate_run(scenario, estimator=estimator, engine="fast", noise=noise, seed=1,
                        progress=False, chunks=1)
        return time.perf_counter() - t0
    plan = _Plan(scenario, estimator)
    w, lost = plan.disturbance(noise, 1 if noise else None)
    t0 = time.perf_counter()
    plan.run(w, lost, record_states=False, progress=False, chunks=1, stream=None)
    return time.perf_counter() - t0


def compiled_step_us(scenario, estimator, factor: int, repeat: int, noise=0.0) -> float:
    long = scenario.replace(t_sim=factor * scenario.t_sim)
    _compiled_run_s(scenario, estimator, noise)  # compile (or load the cache)
    short_s = min(_compiled_run_s(scenario, estimator, noise) for _ in range(repeat))
    long_s = min(_compiled_run_s(long, estimator, noise) for _ in range(repeat))
    return 1e6 * (long_s - short_s) / (long.n_steps - scenario.n_steps)


def python_control_step_us(scenario, estimator, factor: int, repeat: int = 3,
                           noise=0.0) -> float:
    def run(sc):
        t0 = time.perf_counter()
        rt.simulate_run(sc, estimator=estimator, engine="python-control", noise=noise,
                        seed=1, progress=False, chunks=1)
        return time.perf_counter() - t0

    long = scenario.replace(t_sim=factor * scenario.t_sim)
    run(scenario)  # warm-up: imports, compiled kernels inside the blocks
    short_s = min(run(scenario) for _ in range(repeat))
    long_s = min(run(long) for _ in range(repeat))
    return 1e6 * (long_s - short_s) / (long.n_steps - scenario.n_steps)


def _twomass_tracker_times(scenario, estimator) -> list:
    """`Tracker.step` times of the two-mass loop fed its plant (the matrices
    the simulation steps), the second of two runs."""
    from rtcontrol.blocks.plants import TwoMassPlantSettings
    from rtcontrol.sampling import zoh_step_vector

    rt.Tracker(scenario, estimator=estimator)  # ValueError where there is none
    st = TwoMassPlantSettings.from_scenario(scenario)
    segment, Phis, Gams = st.zoh_segments(scenario.timepts)
    for run in range(2):  # the first compiles or loads the cache
        tr = rt.Tracker(scenario, estimator=estimator)
        x = st.initial_state(scenario)
        times = []
        for k in range(scenario.timepts.size):
            t0 = time.perf_counter()
            u = tr.step((x[0], x[1]))
            times.append(time.perf_counter() - t0)
            x = zoh_step_vector(Phis[segment[k]], Gams[segment[k]], x, np.array(u))
    return times


def tracker_step_us(scenario, estimator) -> tuple[float, float, float]:
    """Median, 90th and 99th percentile µs of `Tracker.step`, fed the plant."""
    from rtcontrol.plants import PlantSettings, duffing_rk4
    from rtcontrol.sampling import oscillator_zoh, zoh_step

    if scenario.kind == "twomass":
        times = _twomass_tracker_times(scenario, estimator)
        return (1e6 * float(np.median(times)), 1e6 * float(np.percentile(times, 90)),
                1e6 * float(np.percentile(times, 99)))
    series = PlantSettings.from_scenario(scenario).true_series(scenario.timepts)
    times = []
    for run in range(2):  # the first compiles or loads the cache
        tr = rt.Tracker(scenario, estimator=estimator)
        x = np.array([scenario.x0, scenario.v0])
        times = []
        for k in range(scenario.timepts.size):
            t0 = time.perf_counter()
            u = tr.step(x[0])
            times.append(time.perf_counter() - t0)
            p = [v[k] for v in series]
            if scenario.kind == "duffing":
                x = duffing_rk4(x, u, scenario.D, scenario.eps, p[0], p[1],
                                scenario.dt, scenario.substeps)
            else:
                Phi, Gamma = oscillator_zoh(*p, scenario.dt)
                x = zoh_step(Phi, Gamma, x, u)
    return (1e6 * float(np.median(times)), 1e6 * float(np.percentile(times, 90)),
            1e6 * float(np.percentile(times, 99)))


def _child_s(args) -> float:
    best = np.inf
    for _ in range(3):
        t0 = time.perf_counter()
        subprocess.run(args, capture_output=True)
        best = min(best, time.perf_counter() - t0)
    return best


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeat", type=int, default=5)
    a = p.parse_args(argv)
    print(f"Python {platform.python_version()}, control {ct.__version__}, numpy "
          f"{np.__version__}, numba {'yes' if HAVE_NUMBA else 'no (interpreted)'}")
    # (loop, label, estimator, scenario, long/short factor, python-control
    # share, sensor noise)
    sigma = 1e-3 * rt.TwoMassScenario().x0  # 60 dB
    rows = [("linear", "oe", "oe", rt.LinearScenario(), 5, 1.0 / 3.0, 0.0),
            ("linear", "arx", "arx", rt.LinearScenario(), 10, 1.0 / 3.0, 0.0),
            ("duffing", "modulating", "modulating", rt.DuffingScenario.table_2(), 5, 0.2,
             0.0),
            ("duffing", "default", "modulating", rt.DuffingScenario(), 3, 0.2, 0.0),
            ("twomass", "oe", "oe", rt.TwoMassScenario(), 3, 1.0 / 3.0, 0.0),
            ("twomass", "oe 60dB", "oe", rt.TwoMassScenario(), 3, 1.0 / 3.0, sigma)]
    print(f"{'loop':<9}{'estimator':<12}{'compiled µs':>12}{'/ budget':>9}"
          f"{'python-control µs':>19}{'ratio':>8}")
    pcs = []
    for loop, label, est, sc, factor, pc_share, noise in rows:
        short = sc.replace(t_sim=pc_share * sc.t_sim)
        pc = python_control_step_us(short, est, 3, noise=noise)
        pcs.append((f"{loop} {label}", pc))
        try:
            fast = compiled_step_us(sc, est, factor, a.repeat, noise)
        except ValueError:  # an older tree beside this one (interleave.py)
            print(f"({loop} {label}: not compiled in this tree)")
            continue
        print(f"{loop:<9}{label:<12}{fast:12.2f}{fast / BUDGET_US:9.2f}{pc:19.1f}"
              f"{pc / fast:8.0f}")
    # every loop on python-control again, also where this tree compiles none
    # (interleave.py compares a tree's compiled row with an older tree's here)
    print("python-control µs per step")
    for name, pc in pcs:
        print(f"{name:<21}{pc:19.1f}")
    print(f"{'Tracker.step':<21}{'median µs':>10}{'p90 µs':>9}{'p99 µs':>9}"
          "  (goal <= 25 µs compiled)")
    for loop, label, est, sc in (("linear", "oe", "oe", rt.LinearScenario()),
                                 ("linear", "arx", "arx", rt.LinearScenario()),
                                 ("duffing", "modulating", "modulating",
                                  rt.DuffingScenario.table_2()),
                                 ("duffing", "default", "modulating", rt.DuffingScenario()),
                                 ("linear", "ekf", "ekf", rt.LinearScenario()),
                                 ("twomass", "oe", "oe", rt.TwoMassScenario())):
        try:
            med, p90, p99 = tracker_step_us(sc, est)
        except ValueError:  # an older tree beside this one (interleave.py)
            print(f"({loop} {label}: no Tracker in this tree)")
            continue
        print(f"{loop + ' ' + label:<21}{med:10.1f}{p90:9.1f}{p99:9.1f}")
    help_s = _child_s(["rtcontrol", "--help"])
    bad_s = _child_s(["rtcontrol", "run", "linear", "--set", "L=abc"])
    out = subprocess.run([sys.executable, "-X", "importtime", "-c", "import rtcontrol"],
                         capture_output=True, text=True).stderr
    print(f"rtcontrol --help: {help_s:.2f} s; 'run linear --set L=abc' (exit 2): "
          f"{bad_s:.2f} s")
    print("import rtcontrol loads matplotlib.pyplot: "
          f"{'yes' if 'matplotlib.pyplot' in out else 'no'}, control: "
          f"{'yes' if ' control' in out.replace('|', ' ') else 'no'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
