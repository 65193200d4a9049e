"""The Duffing loop's sensor offset estimation (on by default) against its criteria.

Run from the repository root::

    python benchmarks/bench_duffing_offset.py          # ~2 min

What it measures, `DuffingScenario()` (the defaults, offset estimation on)
beside ``offset=0``, errors of ``a2_f``, ``a3_f`` in steady state (median of
the last 10 time units of each segment), worst segment:

- 60 dB (noise 1e-3), seeds 6-25: the median over the seeds (asked a2 <=
  1.2 %, a3 <= 1.0 %, as without the offset's estimation);
- 80 dB (noise 1e-4), seeds 1-5, with ``y_offset=0.01`` and with
  ``y_drift=1e-4``: the worst seed (asked a2, a3 <= 2 %) and the largest
  max |u| against the same seed's run without a fault (asked <= 1.5x);
- noise-free: the worst steady-state error (asked <= 1e-4) and the settling
  time to 1 % after each step.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from rtcontrol.fast import simulate_run  # noqa: E402
from rtcontrol.scenarios import DuffingScenario  # noqa: E402


def _worst(r):
    errs = r.steady_state_errors(r.scenario.steady_window, "_f")
    return max(e["a2"] for e in errs), max(e["a3"] for e in errs)


def main() -> int:
    print("| offset | 60 dB median a2 / a3 | 80 dB y_offset=0.01 a2 / a3, u | "
          "80 dB y_drift=1e-4 a2 / a3, u | noise-free a2 / a3 | settle a2 / a3 |")
    print("|---|---|---|---|---|---|")
    for offset in (1, 0):
        sc = DuffingScenario(offset=offset)
        w = np.array([_worst(simulate_run(sc, noise=1e-3, seed=s)) for s in range(6, 26)])
        cells = [f"{100 * np.median(w[:, 0]):.2f} % / {100 * np.median(w[:, 1]):.2f} %"]
        clean = [np.max(np.abs(simulate_run(sc, noise=1e-4, seed=s)["u"]))
                 for s in range(1, 6)]
        for fault in ({"y_offset": 0.01}, {"y_drift": 1e-4}):
            rs = [simulate_run(sc.replace(**fault), noise=1e-4, seed=s) for s in range(1, 6)]
            ww = np.array([_worst(r) for r in rs])
            u = max(np.max(np.abs(r["u"])) / c for r, c in zip(rs, clean))
            cells.append(f"{100 * ww[:, 0].max():.2f} % / {100 * ww[:, 1].max():.2f} %, "
                         f"{u:.2f}x")
        free = simulate_run(sc)
        cells.append("%.1e / %.1e" % _worst(free))
        settle = [max(s.values()) if isinstance(s, dict) else s
                  for s in free.settling_times(tol=0.01)]
        cells.append(", ".join(f"{v:.2f}" for v in settle))
        print(f"| {offset} | " + " | ".join(cells) + " |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
