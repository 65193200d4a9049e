"""Jump grid (issue 12): settling after one large jump, per estimator.

For each jump of `rtcontrol.JUMP_GRID` (Table 1's plant): noise-free at
mid-run of a 7.2 ms run and at 0.25 of Table 1's 3.6 ms run; at 60 dB
(sigma = 2e-5 m) at mid-run of the 36 ms noise scenario for the jumps given
by ``--noisy`` over seeds 1-5. Per run: settling of the used estimates
(omega_0 within 1 %, d within 5 %, staying), steady omega_0 and d (median
over the last 0.5 ms of each segment noise-free, 2 ms at 60 dB, worst
segment), peak |x| / x0 per 100 samples (throughout, and over the last half
of each segment) and the held share after the jump.

    python benchmarks/bench_jumps.py [--estimators oe,arx,ekf] [--out FILE.csv]

Prints a markdown table (docs/linear.md, "Jumps") and writes the CSV.
"""

from __future__ import annotations

import argparse
import csv
import sys
import time

import numpy as np

import rtcontrol as rt
from rtcontrol.analysis import steady_state_error


def measure(res, at: float) -> dict:
    """The issue's figures of one run with one jump at fraction `at`."""
    t = res.t
    (settle,) = res.resonance_settling_times(0.01, 0.05, "_f")
    window = 0.5e-3 if res.noise == 0 else 2e-3
    errs = res.resonance_errors("_f")
    steady = {k: max(steady_state_error(t, e, b, window) for _, b in res.segments())
              for k, e in errs.items()}
    peaks = res.peak_ratios(100)
    t_win = t[:peaks.size * 100:100]
    late = np.concatenate([peaks[(t_win >= (a + b) / 2)
                                 & (t_win + 100 * res.scenario.dt <= b)]
                           for a, b in res.segments()])
    t_jump = at * res.scenario.t_sim
    return {"settle_ms": 1e3 * settle, "w0_steady": steady["w0"],
            "d_steady": steady["d"], "peak_min": peaks.min(),
            "peak_max": peaks.max(), "late_min": late.min(), "late_max": late.max(),
            "held": float(np.mean(res["held"][t >= t_jump])),
            "u_finite": bool(np.all(np.isfinite(res["u"])))}


def runs(estimators, noisy):
    for est in estimators:
        for at, t_sim in ((0.5, 0.0072), (0.25, 0.0036)):
            for name, factors in rt.JUMP_GRID.items():
                yield est, name, at, t_sim, 0.0, None, factors
        for name in noisy:
            for seed in range(1, 6):
                yield est, name, 0.5, 0.036, 2e-5, seed, rt.JUMP_GRID[name]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--estimators", default="oe,arx,ekf")
    p.add_argument("--noisy", default="m+150%;c+150%",
                   help="jumps run at 60 dB, separated by ';'")
    p.add_argument("--out", default="benchmarks/jumps.csv")
    args = p.parse_args(argv)
    rows = []
    for est, name, at, t_sim, noise, seed, factors in runs(
            args.estimators.split(","), [n for n in args.noisy.split(";") if n]):
        t0 = time.perf_counter()
        sc = rt.LinearScenario(t_sim=t_sim).with_jump(factors, at=at)
        res = rt.simulate_run(sc, estimator=est, noise=noise, seed=seed,
                              progress=False)
        row = {"estimator": est, "jump": name, "at": at, "t_sim": t_sim,
               "noise": noise, "seed": seed, **measure(res, at),
               "run_s": time.perf_counter() - t0}
        rows.append(row)
        print(" ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}"
                       for k, v in row.items()), file=sys.stderr, flush=True)
    with open(args.out, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    print("| estimator | jump | at | noise | settle ms | steady w0 | steady d "
          "| peak | peak, last half | held |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    keys = sorted({(r["estimator"], r["jump"], r["at"], r["noise"]) for r in rows},
                  key=lambda k: (k[0], k[3], k[2], list(rt.JUMP_GRID).index(k[1])))
    for key in keys:
        sel = [r for r in rows
               if (r["estimator"], r["jump"], r["at"], r["noise"]) == key]

        def span(lo, hi=None, fmt=".3g"):
            a, b = min(r[lo] for r in sel), max(r[hi or lo] for r in sel)
            return f"{a:{fmt}}" if a == b else f"{a:{fmt}}–{b:{fmt}}"

        print(f"| {key[0]} | {key[1]} | {key[2]} | {'60 dB' if key[3] else '0'} "
              f"| {span('settle_ms')} | {span('w0_steady')} | {span('d_steady')} "
              f"| {span('peak_min', 'peak_max', '.2f')} "
              f"| {span('late_min', 'late_max', '.2f')} | {span('held')} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
