"""Cost per sample of each estimator on fixed recorded signals.

Run from the repository root::

    python benchmarks/bench_estimators.py [--samples 300] [--repeat 15] [--json FILE]

Measured in one run. Each loop is simulated once, noise-free, with the
paper's estimator (linear loop, Table 1, ARX; Duffing loop, Table 2,
modulating functions); its recorded y and u are the fixed input of every
estimator of that loop:

- ARX kernel: ``rtcontrol.estimators.arx._physical_estimate`` (least squares
  and conversion to m, d, c) on the 52-sample window of Table 1
  (r = 0.8, tau = 2e-5: 50 rows);
- modulating kernel: ``rtcontrol.estimators.modulating._estimate`` with the
  plan of Table 2 (M = 200, N_rts = 2, r = 0.8, two cosine weights,
  Simpson) on its M + N_rts samples;
- EKF linear and EKF Duffing: ``block.updfcn`` of
  ``rtcontrol.loops.linear_ekf(sc, 0.0)[0]`` / ``duffing_ekf`` (one update
  with y_k plus one prediction to t_{k+1}, and the block's bookkeeping: the
  condition number of the parameter covariance, finiteness checks, state
  packing), the filter run sequentially through the recorded samples from its
  initial state. The rows "ekf_step only" time the filter step alone
  (``rtcontrol.baselines.ekf_step``) on the same states, to show what the
  block adds.

Every estimator is timed on the same samples of its loop: the `--samples`
samples after the window of the paper's estimator is full (from sample 52 of
the linear run, 202 of the Duffing run); each call is timed
on its own with ``time.perf_counter``. A pass times all samples once;
`--repeat` passes, interleaved: pass i of every estimator runs before pass
i + 1 of any. "median" is the median of all calls of all passes, "best" the
smallest per-pass median (the least disturbed pass); the ratio columns are
median / median, best / best, and "paired": the median over passes of the
ratio of the two per-pass medians (with its range), which cancels load
changes between passes. Compare ratios, not absolute numbers, and only
within one run.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time

import control as ct
import numpy as np

import rtcontrol
from rtcontrol import loops
from rtcontrol.baselines import ekf_step
from rtcontrol.estimators import window_rows
from rtcontrol.estimators.arx import _physical_estimate
from rtcontrol.estimators.modulating import _estimate, modulating_plan
from rtcontrol.models import duffing_model
from rtcontrol.scenarios import DuffingScenario, LinearScenario


def record(model: str):
    """Scenario and recorded (y, u) of one noise-free run of the paper's loop."""
    if model == "linear":
        sc = LinearScenario()
        res = loops.simulate_linear(sc, estimator="arx", noise=0.0, progress=False)
    else:
        sc = DuffingScenario.table_2()
        res = loops.simulate_duffing(sc, estimator="modulating", noise=0.0,
                                     progress=False)
    return sc, np.array(res["y"]), np.array(res["u"])


def time_pass(call, ks, prepare=None):
    """Per-call times in s of ``call(k)`` for k in `ks` (one pass).

    `prepare()` (untimed) runs first, e.g. to reset a filter.
    """
    clock = time.perf_counter
    if prepare is not None:
        prepare()
    times = []
    for k in ks:
        t0 = clock()
        call(k)
        times.append(clock() - t0)
    return times


def ekf_settings(model: str, sc):
    """(EKFModel, Q, R, substeps) of the loop's EKF, as `rtcontrol.loops` tunes it."""
    from rtcontrol.baselines import duffing_ekf_model, ekf_tuning, linear_ekf_model
    if model == "linear":
        nom = sc.nominal
        m = linear_ekf_model(nom["m"], nom["d"], nom["c"])
        omega_0 = (nom["c"] / nom["m"]) ** 0.5
    else:
        m, omega_0 = duffing_ekf_model(sc.D, sc.eps), sc.eta
    Q, R, _ = ekf_tuning(m, sc.dt, omega_0=omega_0, x0=sc.amplitude, noise=0.0,
                         q_theta=sc.q_theta, r_floor=sc.r_floor,
                         p0_theta=sc.p0_theta)
    return m, Q, R, 2  # substeps: the default of `ekf_estimator`


def ekf_timers(block, x_init, y, u, k0, settings, dt):
    """(block call, kernel call, prepare) for the EKF on recorded y, u.

    The filter runs untimed from its initial state to sample `k0`; every pass
    then restarts there, so all passes do the same arithmetic. The kernel
    call repeats `ekf_step` on the states the block visited; its result is
    checked against the block's once, so both time the same filter.
    """
    x = x_init
    for k in range(k0):
        x = block.updfcn(0.0, x, np.array([y[k], u[k]]), block.params)
    start, state, visited = x, {"x": x}, {}
    model, Q, R, substeps = settings
    n = model.n

    def prepare():
        state["x"] = start

    def block_call(k):
        visited[k] = state["x"]
        state["x"] = block.updfcn(0.0, state["x"], np.array([y[k], u[k]]),
                                  block.params)

    def kernel_call(k):
        xk = visited[k]
        return ekf_step(model, xk[:n], xk[n:n + n * n].reshape(n, n), y[k], u[k],
                        dt, Q, R, substeps)

    # same filter: one step of the kernel reproduces the block's step
    xb = block.updfcn(0.0, start, np.array([y[k0], u[k0]]), block.params)
    visited[k0] = start
    z1, P1 = kernel_call(k0)
    np.testing.assert_allclose(xb[:n], z1, rtol=1e-12, atol=0)
    np.testing.assert_allclose(xb[n:n + n * n], P1.ravel(), rtol=1e-12, atol=1e-300)
    return block_call, kernel_call, prepare


def linear_timers(samples: int) -> dict:
    """Name -> (loop, description, call, samples, prepare): linear loop, Table 1."""
    timers = {}
    sc, y, u = record("linear")
    L = window_rows(sc.r, sc.tau) + 2
    if L + samples > y.size:
        raise ValueError(f"--samples must be <= {y.size - L} for the linear run; "
                         f"got {samples}")
    ks = range(L, L + samples)
    timers["arx"] = ("linear", f"_physical_estimate, {L}-sample window",
                     lambda k: _physical_estimate(y[k - L:k], u[k - L:k], sc.r,
                                                  sc.dt, sc.conversion), ks, None)
    block, x0 = loops.linear_ekf(sc, 0.0)
    bcall, kcall, prep = ekf_timers(block, x0, y, u, L, ekf_settings("linear", sc),
                                    sc.dt)
    timers["ekf_linear"] = ("linear", "block.updfcn (5 states)", bcall, ks, prep)
    timers["ekf_linear_kernel"] = ("linear", "  ekf_step only", kcall, ks, None)
    return timers


def duffing_timers(samples: int) -> dict:
    """The same for the Duffing loop, Table 2."""
    timers = {}
    sc, y, u = record("duffing")
    plan = modulating_plan(duffing_model(sc.D, sc.eps), sc.dt,
                           **sc.estimator_settings)
    L = plan.window
    if L + samples > y.size:
        raise ValueError(f"--samples must be <= {y.size - L} for the Duffing "
                         f"run; got {samples}")
    ks = range(L, L + samples)
    timers["modulating"] = ("duffing", f"_estimate, {L}-sample window",
                            lambda k: _estimate(y[k - L:k], u[k - L:k], plan), ks,
                            None)
    block, x0 = loops.duffing_ekf(sc, 0.0)
    bcall, kcall, prep = ekf_timers(block, x0, y, u, L, ekf_settings("duffing", sc),
                                    sc.dt)
    timers["ekf_duffing"] = ("duffing", "block.updfcn (4 states)", bcall, ks, prep)
    timers["ekf_duffing_kernel"] = ("duffing", "  ekf_step only", kcall, ks, None)
    return timers


def measure(samples: int, repeat: int) -> dict:
    """Time every estimator, passes interleaved; per-pass per-call times in s.

    Pass i of every estimator runs before pass i + 1 of any, so a change of
    machine load affects all of them alike (the ratios are paired by pass).
    The first pass warms caches and is not reported. A kernel-only EKF row
    runs after its block row, whose pass records the states it visits.
    """
    timers = {**linear_timers(samples), **duffing_timers(samples)}
    out = {k: {"loop": t[0], "what": t[1], "passes": []} for k, t in timers.items()}
    for i in range(repeat + 1):
        for name, (_, _, call, ks, prepare) in timers.items():
            times = time_pass(call, ks, prepare)
            if i > 0:
                out[name]["passes"].append(times)
    return out


RATIOS = (("EKF / ARX (linear)", "ekf_linear", "arx"),
          ("EKF / modulating (Duffing)", "ekf_duffing", "modulating"),
          ("ekf_step / ARX (linear)", "ekf_linear_kernel", "arx"),
          ("ekf_step / modulating (Duffing)", "ekf_duffing_kernel", "modulating"))


def summarise(passes) -> dict:
    """median (all calls) and best (smallest per-pass median), in µs."""
    every = [t for p in passes for t in p]
    return {"median_us": 1e6 * statistics.median(every),
            "best_us": 1e6 * min(statistics.median(p) for p in passes),
            "calls": len(every)}


def report(raw: dict, samples: int, repeat: int) -> dict:
    """Print the table; return a JSON-ready dict."""
    stats = {k: {"loop": v["loop"], "what": v["what"], **summarise(v["passes"])}
             for k, v in raw.items()}
    print(f"estimator cost per sample, {samples} samples x {repeat} passes; "
          f"python {platform.python_version()}, control {ct.__version__}, "
          f"numpy {np.__version__}, rtcontrol {rtcontrol.__version__}, "
          f"{os.cpu_count()} CPUs")
    print(f"\n{'estimator':20s}{'loop':9s}{'what':38s}{'median µs':>10s}"
          f"{'best µs':>9s}")
    for k, s in stats.items():
        print(f"{k:20s}{s['loop']:9s}{s['what']:38s}{s['median_us']:10.1f}"
              f"{s['best_us']:9.1f}")
    ratios = {}
    for name, num, den in RATIOS:
        paired = [statistics.median(pn) / statistics.median(pd)
                  for pn, pd in zip(raw[num]["passes"], raw[den]["passes"])]
        ratios[name] = {"median": stats[num]["median_us"] / stats[den]["median_us"],
                        "best": stats[num]["best_us"] / stats[den]["best_us"],
                        "paired_median": statistics.median(paired),
                        "paired_min": min(paired), "paired_max": max(paired)}
    print(f"\n{'ratio':34s}{'median':>8s}{'best':>8s}{'paired':>8s}"
          f"{'(range)':>14s}")
    for name, r in ratios.items():
        print(f"{name:34s}{r['median']:8.2f}{r['best']:8.2f}"
              f"{r['paired_median']:8.2f}"
              f"   {r['paired_min']:4.2f}-{r['paired_max']:4.2f}")
    return {"samples": samples, "repeat": repeat,
            "python": platform.python_version(), "control": ct.__version__,
            "numpy": np.__version__, "cpu_count": os.cpu_count(),
            "estimators": stats, "ratios": ratios}


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=300,
                        help="timed samples per pass (default 300)")
    parser.add_argument("--repeat", type=int, default=15,
                        help="timed passes (default 15)")
    parser.add_argument("--json", metavar="FILE", help="also write results here")
    args = parser.parse_args(argv)
    if args.samples < 1 or args.repeat < 1:
        parser.error("--samples and --repeat must be >= 1")
    try:
        raw = measure(args.samples, args.repeat)
    except ValueError as err:  # too many samples for a run
        parser.error(str(err))
    results = report(raw, args.samples, args.repeat)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, indent=2)
        print(f"\nwrote {args.json}")
    return results


if __name__ == "__main__":
    main(sys.argv[1:])
