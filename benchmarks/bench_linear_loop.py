"""Cost of the linear loop per step against python-control's own floor.

Run from the repository root::

    python benchmarks/bench_linear_loop.py [--repeat 7] [--json results.json]

Measured in one run, on fixed inputs (Table 1, noise-free):

(a) ``ct.input_output_response`` of ``rtcontrol.linear_loop(LinearScenario(), 'arx')``
    (1001 time points, i.e. 1000 steps plus the final output) against a
    *floor*: the same interconnect (same block names, signals, state sizes,
    params and connection maps) whose update functions return the state and
    whose output functions return a constant. The ratio loop / floor is what
    our numerics add to python-control's interconnection overhead (goal <= 2).

    The floor's outputs are a nonzero constant, not zeros: python-control
    resolves the signals of an interconnected system by fixed-point iteration
    (``_compute_static_io`` in ``control/nlsys.py``) and stops as soon as the
    inputs stop changing. All-zero outputs would stop it after one pass and
    understate the floor; the table reports output calls per step of both
    loops so that this can be checked.

(b) The per-sample kernels, as absolute time and as a fraction of one loop
    step: the ARX estimate on a 52-sample window (``_physical_estimate`` =
    ``arx_solve`` + ``arx_to_physical``), the observer step, the controller's
    held-sample evaluation (``harmonic_sample``, called by its output
    function, i.e. once per pass) and its redesign (``controller_state``,
    every N_exc samples), plus the plant and safety kernels.

(c) Each block's own update and output functions, timed inside one run of
    the loop, against those of its trivial twin: where loop - floor goes.

Timings are wall clock (``time.perf_counter``); the best of `--repeat` runs is
the estimate, the median shows the spread. Compare ratios, not absolute
numbers, and only within one run.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
import timeit

import control as ct
import numpy as np

import rtcontrol
from rtcontrol.controllers import controller_state, harmonic_sample
from rtcontrol.estimators import window_rows
from rtcontrol.estimators.arx import _physical_estimate, arx_solve, arx_to_physical
from rtcontrol.observers import delta_obs_of, observer_step
from rtcontrol.safety import chebyshev_lowpass, energy_residual, plausible, sos_step
from rtcontrol.sampling import oscillator_zoh

LOOP_KW = {"inplist": rtcontrol.loops.LOOP_INPUTS, "outlist": rtcontrol.loops.LOOP_SIGNALS,
           "inputs": rtcontrol.loops.LOOP_INPUTS, "outputs": rtcontrol.loops.LOOP_SIGNALS,
           "check_unused": True}


# -- the two loops -------------------------------------------------------------
def _trivial_block(sub):
    """Same name, signals, states, params and dt as `sub`; no numerics."""
    if isinstance(sub, ct.StateSpace):  # (a subclass of NonlinearIOSystem)
        return sub  # the static summing junction is python-control's own
    y_const = np.ones(sub.noutputs)

    def updfcn(t, x, u, params):
        return x

    def outfcn(t, x, u, params):
        return y_const

    return ct.nlsys(updfcn, outfcn, dt=sub.dt, name=sub.name,
                    inputs=sub.input_labels, outputs=sub.output_labels,
                    states=sub.state_labels, params=dict(sub.params))


def build_loops(scenario):
    """Return (loop, floor): the real loop and its trivial-block twin."""
    loop = rtcontrol.linear_loop(scenario, "arx")
    floor = ct.interconnect([_trivial_block(s) for s in loop.syslist],
                            name=loop.name, **LOOP_KW)
    # same topology, checked rather than assumed
    same = [s.name for s in floor.syslist] == [s.name for s in loop.syslist]
    for attr in ("input_labels", "output_labels", "state_labels"):
        same = same and getattr(floor, attr) == getattr(loop, attr)
    for attr in ("connect_map", "input_map", "output_map"):
        same = same and np.array_equal(getattr(floor, attr), getattr(loop, attr))
    if not same:
        raise RuntimeError("floor and loop differ in topology; the ratio is void")
    return loop, floor


def time_loops(loop, floor, timepts, x0_loop, x0_floor, repeat):
    """Per-time-point wall time of both loops, runs interleaved."""
    u = np.zeros((loop.ninputs, timepts.size))  # noise, lost
    runs = {"loop": [], "floor": []}
    for sys_, x0 in ((loop, x0_loop), (floor, x0_floor)):  # warm-up
        ct.input_output_response(sys_, timepts, u, initial_state=x0)
    for _ in range(repeat):
        for key, sys_, x0 in (("loop", loop, x0_loop), ("floor", floor, x0_floor)):
            t0 = time.perf_counter()
            ct.input_output_response(sys_, timepts, u, initial_state=x0)
            runs[key].append((time.perf_counter() - t0) / timepts.size)
    return runs


# -- kernels -------------------------------------------------------------------
def kernel_inputs(scenario, resp, k):
    """Realistic inputs for every kernel, taken from sample `k` of a run."""
    out = resp.outputs
    s = scenario
    L = window_rows(s.r, s.tau) + 2  # the estimator's window: 52 samples
    W = s.N_energy
    m, d, c = (float(out[n][k]) for n in ("m_f", "d_f", "c_f"))
    return {
        "y_win": np.array(out["y"][k - L + 1:k + 1]),
        "u_win": np.array(out["u"][k - L + 1:k + 1]),
        "y_e": np.array(out["y"][k - W:k + 1]),
        "u_e": np.array(out["u"][k - W:k + 1]),
        "xhat": np.array([out["xhat"][k], out["vhat"][k]]),
        "y": float(out["y"][k]), "u": float(out["u"][k]), "t": float(resp.time[k]),
        "m": m, "d": d, "c": c,
        "sos": chebyshev_lowpass(s.filter_order, s.ripple, s.cutoff),
    }


def time_kernels(scenario, inp, repeat):
    """Best time per call in s of each kernel (timeit, autoranged)."""
    s, dt = scenario, scenario.dt
    m, d, c = inp["m"], inp["d"], inp["c"]
    theta, _ = arx_solve(inp["y_win"], inp["u_win"], s.r)
    F, Omega = rtcontrol.matching_excitation(inp["y"], inp["xhat"][1], m, d, c)
    x_ctrl = np.array([F.real, F.imag, Omega, 0.0, 1.0])
    sos = inp["sos"]
    zi = np.zeros((sos.shape[0], 2, 3))
    p = np.array([m, d, c])
    p_nom = np.array([s.nominal[k] for k in "mdc"])
    sched = s.schedule
    kernels = {
        "arx: _physical_estimate": lambda: _physical_estimate(
            inp["y_win"], inp["u_win"], s.r, dt, s.conversion),
        "arx:   arx_solve": lambda: arx_solve(inp["y_win"], inp["u_win"], s.r),
        "arx:   arx_to_physical": lambda: arx_to_physical(theta, dt, s.conversion),
        "observer: observer_step": lambda: observer_step(
            inp["xhat"], inp["y"], inp["u"], m, d, c, dt,
            delta_obs_of(m, d, s.delta_obs, s.obs_factor)),
        # as the output function calls it: phasors from the state, one harmonic
        "controller: harmonic_sample": lambda: harmonic_sample(
            x_ctrl[:1] + 1j * x_ctrl[1:2], (1,), Omega, 1e-4, dt),
        "controller: controller_state": lambda: controller_state(
            inp["y"], inp["xhat"][1], m, d, c, eta=s.eta, N_exc=s.N_exc,
            t_a=inp["t"]),
        "plant: oscillator_zoh": lambda: oscillator_zoh(m, d, c, dt),
        "plant: schedule(t)": lambda: sched(inp["t"]),
        "safety: energy_residual": lambda: energy_residual(
            inp["y_e"], inp["u_e"], m, d, c, dt),
        "safety: sos_step": lambda: sos_step(sos, zi, p),
        "safety: plausible": lambda: plausible(p, p_nom, s.trust_ratio),
    }
    best = {}
    for name, fn in kernels.items():
        timer = timeit.Timer(fn)
        number, _ = timer.autorange()
        best[name] = min(timer.repeat(repeat, number)) / number
    return best


def profile_blocks(sys, timepts, x0, repeat):
    """Per time point: calls and time of each block's update/output function.

    Wraps the user functions of the blocks of a *copy* of the loop (built for
    this only) in timers and simulates it `repeat` times; returns the best
    run per block. The wrapper's own cost (two clock reads) is measured and
    subtracted. The static summing junction is python-control's own and is
    left out (it is identical in loop and floor).
    """
    clock = time.perf_counter
    n = 100_000
    t0 = clock()
    for _ in range(n):
        clock()
    tick = (clock() - t0) / n  # one clock read

    def timed(fcn, acc):
        def wrapped(t, x, u, params):
            a = clock()
            r = fcn(t, x, u, params)
            acc[1] += clock() - a - tick
            acc[0] += 1
            return r
        return wrapped

    stats = {}
    for sub in sys.syslist:
        if isinstance(sub, ct.StateSpace):
            continue
        st = stats[sub.name] = {"update": [0, 0.0], "output": [0, 0.0]}
        sub.updfcn = timed(sub.updfcn, st["update"])
        sub.outfcn = timed(sub.outfcn, st["output"])

    best = {}
    for _ in range(repeat):
        for st in stats.values():
            for v in st.values():
                v[0], v[1] = 0, 0.0
        ct.input_output_response(sys, timepts, 0.0, initial_state=x0)
        for name, st in stats.items():
            per = {kind: (c / timepts.size, tt / timepts.size)
                   for kind, (c, tt) in st.items()}
            total = per["update"][1] + per["output"][1]
            if name not in best or total < best[name]["total"]:
                best[name] = {"update_calls": per["update"][0],
                              "update_s": per["update"][1],
                              "output_calls": per["output"][0],
                              "output_s": per["output"][1], "total": total}
    return best


def calls_per_step(scenario, out_calls):
    """How often each kernel runs per time point of the loop."""
    n_out = out_calls
    return {
        "arx: _physical_estimate": 1.0,
        "arx:   arx_solve": None,  # part of the row above
        "arx:   arx_to_physical": None,
        "observer: observer_step": 1.0,
        "controller: harmonic_sample": n_out["controller"],
        "controller: controller_state": 1.0 / scenario.N_exc,
        "plant: oscillator_zoh": 1.0,
        # parameters at the interval midpoint: once per update, once per output
        "plant: schedule(t)": 1.0 + n_out["plant"],
        # candidate; a second call on the trusted values (not counted here)
        # when the candidate misses energy_tol
        "safety: energy_residual": 1.0,
        "safety: sos_step": 1.0,
        "safety: plausible": 2.0,  # candidate and filtered values
    }


# -- report --------------------------------------------------------------------
def measure(repeat: int) -> dict:
    """Run every measurement once; return plain numbers (s per time point)."""
    scenario = rtcontrol.LinearScenario()
    timepts = scenario.timepts
    loop, floor = build_loops(scenario)
    x0_loop = rtcontrol.linear_initial_state(loop, scenario)
    x0_floor = np.zeros(floor.nstates)

    runs = time_loops(loop, floor, timepts, x0_loop, x0_floor, repeat)
    prof = {"loop": profile_blocks(build_loops(scenario)[0], timepts, x0_loop, repeat),
            "floor": profile_blocks(build_loops(scenario)[1], timepts, x0_floor,
                                    repeat)}
    resp = ct.input_output_response(loop, timepts, 0.0, initial_state=x0_loop)
    kern = time_kernels(scenario, kernel_inputs(scenario, resp, k=600), repeat)
    n_out = {k: v["output_calls"] for k, v in prof["loop"].items()}
    return {"scenario": scenario, "loop": loop, "runs": runs, "profile": prof,
            "kernels": kern, "calls": calls_per_step(scenario, n_out)}


def report(res: dict) -> dict:
    """Print the tables; return them as a JSON-ready dict (µs)."""
    us = 1e6
    s, loop, runs = res["scenario"], res["loop"], res["runs"]
    best = {k: min(v) for k, v in runs.items()}
    med = {k: statistics.median(v) for k, v in runs.items()}
    step = best["loop"]
    n_pts = s.timepts.size
    print(f"linear loop, Table 1: {n_pts} time points, dt={s.dt:g} s, "
          f"{loop.nstates} states, {len(loop.syslist)} blocks")
    print(f"python {platform.python_version()}, control {ct.__version__}, "
          f"numpy {np.__version__}, {os.cpu_count()} CPUs, "
          f"repeat={len(runs['loop'])}")

    print("\n(a) ct.input_output_response, per time point")
    print(f"{'':22s}{'best µs':>10s}{'median µs':>11s}")
    for k in ("loop", "floor"):
        print(f"{k:22s}{best[k] * us:10.1f}{med[k] * us:11.1f}")
    ratio = {"best": best["loop"] / best["floor"], "median": med["loop"] / med["floor"]}
    print(f"{'ratio loop / floor':22s}{ratio['best']:10.2f}{ratio['median']:11.2f}"
          "   (goal <= 2)")

    print(f"\n(b) kernels, best µs per call, as a share of one loop step "
          f"({step * us:.1f} µs)")
    print(f"{'kernel':32s}{'µs/call':>9s}{'calls/step':>12s}{'µs/step':>9s}"
          f"{'of step':>9s}")
    kernels, total = {}, 0.0
    for name, t_call in res["kernels"].items():
        n = res["calls"][name]
        row = kernels[name] = {"us_per_call": t_call * us, "calls_per_step": n}
        if n is None:  # a part of the row above
            print(f"{name:32s}{t_call * us:9.2f}")
            continue
        total += t_call * n
        row.update(us_per_step=t_call * n * us, fraction_of_step=t_call * n / step)
        print(f"{name:32s}{t_call * us:9.2f}{n:12.2f}{t_call * n * us:9.2f}"
              f"{t_call * n / step:9.1%}")
    print(f"{'sum of kernels':32s}{'':21s}{total * us:9.2f}{total / step:9.1%}")

    print("\n(c) blocks' own functions, timed inside the run (best run), "
          "per time point")
    print(f"{'block':12s}{'upd calls':>10s}{'upd µs':>8s}{'out calls':>10s}"
          f"{'out µs':>8s}{'twin µs':>9s}{'excess µs':>10s}{'of step':>9s}")
    blocks, excess_total = {}, 0.0
    for name, p in res["profile"]["loop"].items():
        twin = res["profile"]["floor"][name]
        excess = p["total"] - twin["total"]
        excess_total += excess
        blocks[name] = {"update_calls": p["update_calls"],
                        "update_us": p["update_s"] * us,
                        "output_calls": p["output_calls"],
                        "output_us": p["output_s"] * us,
                        "twin_us": twin["total"] * us,
                        "twin_output_calls": twin["output_calls"],
                        "excess_us": excess * us, "fraction_of_step": excess / step}
        print(f"{name:12s}{p['update_calls']:10.2f}{p['update_s'] * us:8.2f}"
              f"{p['output_calls']:10.2f}{p['output_s'] * us:8.2f}"
              f"{twin['total'] * us:9.2f}{excess * us:10.2f}{excess / step:9.1%}")
    print(f"{'sum':12s}{'':53s}{excess_total * us:10.2f}{excess_total / step:9.1%}")
    gap = best["loop"] - best["floor"]
    print(f"{'loop - floor':12s}{'':53s}{gap * us:10.2f}{gap / step:9.1%}")
    same = all(abs(res["profile"]["floor"][k]["output_calls"] - v["output_calls"])
               < 1e-9 for k, v in res["profile"]["loop"].items())
    print("output calls per step, loop and floor equal: "
          f"{'yes' if same else 'NO (floor is not comparable)'}")

    return {
        "scenario": "LinearScenario()", "time_points": int(n_pts),
        "repeat": len(runs["loop"]), "python": platform.python_version(),
        "control": ct.__version__, "numpy": np.__version__,
        "cpu_count": os.cpu_count(),
        "loop_us_per_step": {"best": best["loop"] * us, "median": med["loop"] * us},
        "floor_us_per_step": {"best": best["floor"] * us,
                              "median": med["floor"] * us},
        "ratio": ratio, "kernels": kernels, "kernel_sum_us_per_step": total * us,
        "blocks": blocks, "block_excess_sum_us_per_step": excess_total * us,
        "output_calls_equal": same,
    }


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=7,
                        help="timed runs per measurement (default 7)")
    parser.add_argument("--json", metavar="FILE", help="also write results here")
    args = parser.parse_args(argv)
    results = report(measure(args.repeat))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, indent=2)
        print(f"\nwrote {args.json}")
    return results


if __name__ == "__main__":
    main(sys.argv[1:])
