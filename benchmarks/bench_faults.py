"""Fault campaign (issue 17): each fault of a real sensor and actuator alone.

Run from the repository root::

    python benchmarks/bench_faults.py                 # oe, arx, ekf, seeds 1-5 (~6 min)
    python benchmarks/bench_faults.py --estimators oe --seeds 2

What it measures. `rtcontrol.campaign.fault_campaign`: Table 1's loop
(t_sim = 36 ms, steps of m, d, c at 9, 18, 27 ms) at 60 dB (sigma = 2e-5 m),
each fault of `linear_faults` alone, per estimator; per row the worst over
seeds of: the steady-state errors of omega_0 and d (median over the last
2 ms of each segment, worst segment), the peak |x| / x0 there (smallest and
largest), the share of samples held and force-limited, and max |u| over the
segment's resonant force d omega_0 x0. The Duffing rows: `DuffingScenario()` (the defaults, offset
estimation on) at 60 dB (sigma = 1e-3) without and with 5 % lost samples,
with an offset of 0.01 noise-free (also ``offset=0``) and at 80 dB, and a
drift of 1e-4 per time unit at 80 dB; worst steady-state error of a2, a3
over segments and seeds 1-5. The two-mass rows:
`rtcontrol.campaign.twomass_fault_campaign` at 60 dB, seeds 1-3, the worst
steady-state error of the tracked modes' frequencies and damping ratios.
The health rows: `rtcontrol.campaign.health_campaign` (a frozen sensor, a
hidden force limit, false flags over Table 1 and the jump grid).

Prints a Markdown table (docs/faults.md, "Faults").
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from rtcontrol.campaign import (  # noqa: E402
    fault_campaign,
    health_campaign,
    twomass_fault_campaign,
)
from rtcontrol.fast import simulate_run  # noqa: E402
from rtcontrol.scenarios import DuffingScenario  # noqa: E402


def _duffing(seeds):
    rows = []
    for label, kw, noise, run_seeds in (
            ("none, 60 dB", {}, 1e-3, seeds),
            ("y_dropout=0.05, 60 dB", {"y_dropout": 0.05}, 1e-3, seeds),
            ("y_offset=0.01, noise-free", {"y_offset": 0.01}, 0.0, [None]),
            ("y_offset=0.01, offset=0, noise-free", {"y_offset": 0.01, "offset": 0},
             0.0, [None]),
            ("y_offset=0.01, 80 dB", {"y_offset": 0.01}, 1e-4, seeds),
            ("y_drift=1e-4, 80 dB", {"y_drift": 1e-4}, 1e-4, seeds)):
        worst = {"a2": 0.0, "a3": 0.0}
        held = 0.0
        for seed in run_seeds:
            r = simulate_run(DuffingScenario(**kw), noise=noise, seed=seed)
            for err in r.steady_state_errors(r.scenario.steady_window, "_f"):
                for q in worst:
                    worst[q] = max(worst[q], err[q])
            held = max(held, float((r["held"] > 0.5).mean()))
        rows.append((label, worst["a2"], worst["a3"], held))
    return rows


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--estimators", nargs="+", default=["oe", "arx", "ekf"])
    p.add_argument("--seeds", type=int, default=5)
    args = p.parse_args(argv)
    t0 = time.perf_counter()
    rows = fault_campaign(tuple(args.estimators), seeds=range(1, args.seeds + 1))
    print("| fault | estimator | omega_0 | d | amplitude / x0 | held | sat | max force |")
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['fault']} | {r['estimator']} | {r['w0']:.1e} | {r['d']:.1e} | "
              f"{r['amp_min']:.2f}-{r['amp_max']:.2f} | {100 * r['held']:.0f} % | "
              f"{100 * r['sat']:.0f} % | {r['force']:.2f}"
              f"{'' if r['finite'] else ' (not finite)'} |")
    print()
    print("| Duffing | a2 | a3 | held |")
    print("|---|---|---|---|")
    for label, a2, a3, held in _duffing(range(1, args.seeds + 1)):
        print(f"| {label} | {100 * a2:.2f} % | {100 * a3:.2f} % | {100 * held:.0f} % |")
    print()
    print("| two-mass fault | w | zeta | held | sat |")
    print("|---|---|---|---|---|")
    for r in twomass_fault_campaign(seeds=range(1, min(args.seeds, 3) + 1)):
        print(f"| {r['fault']} | {r['w']:.1e} | {100 * r['zeta']:.2f} % | "
              f"{100 * r['held']:.0f} % | {100 * r['sat']:.1f} %"
              f"{'' if r['finite'] else ' (not finite)'} |")
    h = health_campaign(seeds=range(1, args.seeds + 1))
    st = h["stuck"]
    print()
    print("| health | asked | measured |")
    print("|---|---|---|")
    print(f"| frozen sensor: samples to the flag | <= 2 L_max = 600 | {st['delay']} |")
    print(f"| frozen sensor: force after / before | bounded | {st['force']:.2f} |")
    print(f"| frozen sensor: largest move of m_f, d_f, c_f | held | {st['moved']:.1e} |")
    print(f"| hidden force limit: first flag after the amplitude settled | <= 2000 | "
          f"{h['hidden']:.0f} |")
    print(f"| false flags outside 1000 samples after a step | <= 1 % | "
          f"{100 * h['false']:.2f} % |")
    print(f"\n({time.perf_counter() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
