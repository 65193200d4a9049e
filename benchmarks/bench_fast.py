"""Fast engine against python-control and the real-time budget (issue 8).

Run from the repository root::

    python benchmarks/bench_fast.py [--repeat 15] [--batches 1,10,100,1000]
                                    [--json results.json]

Measured in one run, on fixed inputs (Table 1, ARX estimator):

(a) Per closed-loop step: the fast driver (`rtcontrol.fast`, compiled when
    numba is installed; measured after compilation, median of `--repeat`
    runs of the 1000-step scenario), the same driver interpreted
    (``RTCONTROL_JIT=0``, in a child process), and
    ``ct.input_output_response`` of `rtcontrol.linear_loop` (3 runs), next
    to the paper's real-time budget of one sample, dt = 3.6 us.
(b) Per-step cost as the ARX memory grows from N = 50 to 500 rows
    (r = tau**(1/N), tau = 2e-5: the same tolerance, a longer memory), with
    the recursive estimate at the last sample checked against the batch
    solve over all rows with the same weights (`weighted_lstsq`, SVD); for
    contrast the window solve (`arx_solve` on N + 2 samples) the blocks
    used before.
(c) Batch throughput of `simulate_batch` in scenario-steps per second for
    1, 10, 100, 1000 seeds (noise 1e-7), against python-control runs
    (measured on 3, extrapolated: runs are independent).
(d) The Duffing loop (Table 2, modulating estimator, sliding integrals):
    per step against python-control, and as the window grows from M = 200
    to 2000 samples (same window duration, dt = 0.042 * 200 / M), with the
    loop's estimates checked against the direct window solve
    (`modulating_solve`).

Timings are wall clock (``time.perf_counter``) on a shared machine; as in
the other benchmarks the best of the repeats is the estimate (growth ratios
use it), the median shows the spread. Compare ratios within one run.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time

import control as ct
import numpy as np

import rtcontrol as rt
from rtcontrol._jit import HAVE_NUMBA
from rtcontrol.estimators._fading import (
    fading_weights,
    qr_solve,
    qr_update,
    weighted_lstsq,
    window_rows,
)
from rtcontrol.estimators.arx import arx_regression, arx_solve, arx_to_physical
from rtcontrol.estimators.modulating import modulating_plan, modulating_solve
from rtcontrol.fast import _Plan, simulate_batch
from rtcontrol.models import duffing_model

BUDGET_US = 3.6  # one sample of the paper's MEMS loop


def _fast_step_us(scenario, repeat: int, estimator: str | None = None
                  ) -> tuple[float, float]:
    """Median and best µs per step of the driver, after one warm-up run
    (Table 1: the paper's ARX estimator unless `estimator` is given)."""
    if estimator is None and scenario.kind == "linear":
        estimator = "arx"
    plan = _Plan(scenario, estimator)
    w, lost = plan.disturbance(0.0, None)
    kw = {"record_states": False, "progress": False, "chunks": 1, "stream": None}
    plan.run(w, lost, **kw)  # compile (or load from cache) once
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        plan.run(w, lost, **kw)
        times.append(time.perf_counter() - t0)
    steps = scenario.n_steps + 1
    return 1e6 * float(np.median(times)) / steps, 1e6 * min(times) / steps


def _pc_step_us(scenario, repeat: int) -> tuple[float, float]:
    if isinstance(scenario, rt.DuffingScenario):
        loop = rt.duffing_loop(scenario)
        x0 = rt.loops.duffing_initial_state(loop, scenario)
    else:
        loop = rt.linear_loop(scenario, "arx")
        x0 = rt.linear_initial_state(loop, scenario)
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        ct.input_output_response(loop, scenario.timepts, 0.0, initial_state=x0)
        times.append(time.perf_counter() - t0)
    steps = scenario.n_steps + 1
    return 1e6 * float(np.median(times)) / steps, 1e6 * min(times) / steps


def _interpreted_step_us(repeat: int) -> tuple[float, float] | None:
    code = ("import json, sys; sys.path.insert(0, 'benchmarks');"
            "import bench_fast as b; import rtcontrol as rt;"
            f"print(json.dumps(b._fast_step_us(rt.LinearScenario(), {repeat})))")
    env = dict(os.environ, RTCONTROL_JIT="0")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                         text=True, check=True).stdout
    return tuple(json.loads(out.strip().splitlines()[-1]))


def part_a(repeat: int) -> dict:
    sc = rt.LinearScenario()
    fast = _fast_step_us(sc, repeat)
    interp = _interpreted_step_us(max(3, repeat // 5))
    pc = _pc_step_us(sc, 3)
    return {"fast": fast, "interpreted": interp, "python-control": pc}


def _memory_check(scenario, result) -> tuple[float, float, float]:
    """Recursive estimate at the last sample vs the batch solve over all rows
    with weights r**n: largest relative gap of theta = (a1, a0, b2, b1) and
    of (m, d, c), and the condition number of the (scaled) batch system."""
    y, u = result["y"], result["u"]
    A, b = arx_regression(y, u)  # all rows up to the last sample
    ref, cond = weighted_lstsq(A, b, fading_weights(scenario.r, A.shape[0]))
    labels = result.response.state_labels
    i0 = labels.index("estimator_Rz[0][0]")
    Rz = result.response.states[i0:i0 + 20, -1].reshape(4, 5)
    # the recorded state at the last sample holds the rows up to k - 1: add
    # the last row as the next update would
    Rz = Rz.copy()
    qr_update(Rz, np.append(A[-1], b[-1]), scenario.r)
    theta, _ = qr_solve(Rz, window_rows(scenario.r, scenario.tau))
    # yardstick: two batch solvers of the same weighted problem (numpy's
    # lstsq, also column-scaled) differ by the problem's conditioning too
    w = fading_weights(scenario.r, A.shape[0])
    Aw = A * w[:, None]
    col = np.linalg.norm(Aw, axis=0)
    other = np.linalg.lstsq(Aw / col, b * w, rcond=None)[0] / col

    def gaps(t):
        p_t = np.array(arx_to_physical(t, scenario.dt, scenario.conversion))
        p_ref = np.array(arx_to_physical(ref, scenario.dt, scenario.conversion))
        return (float(np.max(np.abs(t - ref) / np.abs(ref))),
                float(np.max(np.abs(p_t - p_ref) / np.abs(p_ref))))

    return (*gaps(theta), *gaps(other), cond)


def part_b(repeat: int, rows=(50, 100, 200, 500)) -> list:
    out = []
    tau = 2e-5
    for N in rows:
        r = tau ** (1.0 / (N - 1.5))  # window_rows(r, tau) == N
        sc = rt.LinearScenario(r=r, tau=tau)
        fast = _fast_step_us(sc, repeat)
        res = rt.fast.simulate_linear_fast(sc, record_states=True)
        gap = _memory_check(sc, res)
        L = window_rows(r, tau) + 2
        y, u = res["y"], res["u"]
        t0 = time.perf_counter()
        for _ in range(200):
            arx_solve(y[-L:], u[-L:], r)
        window_us = 1e6 * (time.perf_counter() - t0) / 200
        out.append({"N": L - 2, "r": r, "fast_us": fast[0], "fast_best_us": fast[1],
                    "gap_theta": gap[0], "gap_mdc": gap[1],
                    "lstsq_theta": gap[2], "lstsq_mdc": gap[3], "cond": gap[4],
                    "window_svd_us": window_us})
    return out


def part_d(repeat: int, Ms=(200, 500, 1000, 2000)) -> dict:
    """Duffing loop (Table 2): per step, and as the window grows to M = 2000
    (dt = 0.042 * 200 / M: the same window duration, more samples)."""
    sc = rt.DuffingScenario.table_2()
    out = {"fast": _fast_step_us(sc, repeat),
           "python-control": _pc_step_us(sc, 1), "M": []}
    for M in Ms:
        sc = rt.DuffingScenario.table_2(M=M, dt=0.042 * 200 / M, t_sim=100.8)
        fast = _fast_step_us(sc, max(5, repeat // 2))
        res = rt.fast.simulate_duffing_fast(sc, record_states=False)
        plan = modulating_plan(duffing_model(sc.D, sc.eps), sc.dt,
                               **sc.estimator_settings)
        L = plan.window
        y, u = res["y"], res["u"]
        gaps = []
        for k in range(y.size - 1 - 3 * M // 2, y.size - 1, max(1, M // 20)):
            # block output at k + 1 = the fit of the samples up to k
            theta, _ = modulating_solve(y[k - L + 1:k + 1], u[k - L + 1:k + 1], plan)
            got = np.array([res["a2_hat"][k + 1], res["a3_hat"][k + 1]])
            gaps.append(np.max(np.abs(got - theta) / np.abs(theta)))
        out["M"].append({"M": M, "fast_us": fast[0], "fast_best_us": fast[1],
                         "gap": float(np.max(gaps))})
    return out


def part_c(sizes, pc_runs: int = 3) -> dict:
    sc = rt.LinearScenario()
    steps = sc.n_steps + 1
    simulate_batch(sc, seeds=[0], noise=1e-7, estimator="arx")  # compile / load
    fast = {}
    for n in sizes:
        t0 = time.perf_counter()
        simulate_batch(sc, seeds=range(n), noise=1e-7, estimator="arx",
                       progress=False)
        fast[n] = n * steps / (time.perf_counter() - t0)
    t0 = time.perf_counter()
    simulate_batch(sc, seeds=range(pc_runs), noise=1e-7, estimator="arx",
                   engine="python-control", progress=False)
    pc = pc_runs * steps / (time.perf_counter() - t0)
    return {"fast": fast, "python-control": pc, "pc_runs": pc_runs}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeat", type=int, default=15)
    p.add_argument("--batches", default="1,10,100,1000")
    p.add_argument("--json", metavar="FILE")
    args = p.parse_args(argv)
    sizes = [int(v) for v in args.batches.split(",")]
    print(f"Python {platform.python_version()}, control {ct.__version__}, numpy "
          f"{np.__version__}, numba {'yes' if HAVE_NUMBA else 'no'}, "
          f"{os.cpu_count()} cores\n")

    a = part_a(args.repeat)
    f_med = a["fast"][0]
    print("(a) per closed-loop step, Table 1 (1001 time points), µs")
    print(f"{'engine':<28}{'median':>9}{'best':>9}{'/ budget':>10}{'pc / it':>9}")
    for name, (med, best) in (("fast (compiled)" if HAVE_NUMBA else "fast", a["fast"]),
                              ("fast, interpreted", a["interpreted"]),
                              ("python-control", a["python-control"])):
        print(f"{name:<28}{med:9.2f}{best:9.2f}{med / BUDGET_US:10.2f}"
              f"{a['python-control'][0] / med:9.1f}")
    print(f"{'real-time budget (dt)':<28}{BUDGET_US:9.2f}")
    print(f"fast engine within budget: {'yes' if f_med <= BUDGET_US else 'NO'} "
          f"({f_med:.2f} µs <= {BUDGET_US} µs)\n")

    b = part_b(args.repeat)
    print("(b) per-step cost as the memory grows (rows N, r = tau**(1/(N-1.5)), "
          "tau = 2e-5);\n    at the last sample, largest relative gap to the "
          "batch SVD solve (all rows, weights r**n)\n    of theta and of (m, d, c): "
          "recursive QR, and numpy's lstsq as a yardstick")
    print(f"{'rows':>5}{'r':>8}{'best µs':>9}{'vs first':>9}{'rec th':>9}"
          f"{'rec mdc':>9}{'lstsq th':>9}{'lstsq mdc':>10}{'cond':>9}"
          f"{'window SVD µs':>14}")
    for row in b:
        print(f"{row['N']:5d}{row['r']:8.4f}{row['fast_best_us']:9.2f}"
              f"{row['fast_best_us'] / b[0]['fast_best_us']:9.2f}"
              f"{row['gap_theta']:9.1e}"
              f"{row['gap_mdc']:9.1e}{row['lstsq_theta']:9.1e}"
              f"{row['lstsq_mdc']:10.1e}{row['cond']:9.1e}"
              f"{row['window_svd_us']:14.1f}")
    print()

    d = part_d(args.repeat)
    print("(d) Duffing loop, Table 2 (2401 time points), µs per step")
    print(f"  fast {d['fast'][0]:.2f} (best {d['fast'][1]:.2f}), python-control "
          f"{d['python-control'][0]:.1f}: ratio "
          f"{d['python-control'][0] / d['fast'][0]:.0f}")
    print("    window M (dt = 0.042*200/M), per-step cost and largest relative gap")
    print("    of (a2, a3) to the direct window solve over the last 1.5 M samples")
    print(f"{'M':>6}{'median µs':>10}{'best µs':>9}{'best vs M=200':>14}{'gap':>10}")
    for row in d["M"]:
        print(f"{row['M']:6d}{row['fast_us']:10.2f}{row['fast_best_us']:9.2f}"
              f"{row['fast_best_us'] / d['M'][0]['fast_best_us']:14.2f}"
              f"{row['gap']:10.1e}")
    print()

    c = part_c(sizes)
    print("(c) batch throughput, scenario-steps per second (noise 1e-7, Table 1)")
    print(f"{'runs':>6}{'fast':>14}{'python-control':>16}{'ratio':>8}")
    for n, rate in c["fast"].items():
        print(f"{n:6d}{rate:14.3g}{c['python-control']:16.3g}"
              f"{rate / c['python-control']:8.1f}")
    print(f"(python-control measured on {c['pc_runs']} runs, extrapolated)")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"a": a, "b": b, "d": d, "c": {"fast": c["fast"],
                                             "python-control": c["python-control"]}},
                      f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
