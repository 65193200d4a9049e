"""The Duffing loop's default estimator settings, chosen by measurement (issue 18).

Run from the repository root::

    python benchmarks/bench_duffing_defaults.py          # seeds 6-25, ~3 min

What it measures. Table 2 (``rtcontrol run duffing``) at 60 dB (sigma =
1e-3) on seeds 6-25 (the earlier study, docs/duffing.md, "Generalised least squares",
used seeds 1-5), for each candidate setting:

- per seed the worst-segment steady-state error of ``a2_f`` and ``a3_f``
  (median over the last 10 time units of each segment, as `compare`), and
  their median over the seeds (the issue asks <= 1.2 % for a2, <= 1.0 % for
  a3);
- per (seed, segment) whether that error lies within 3 of the estimator's
  own relative standard error (``a*_se / a*_hat``, median over the same 10
  time units of the raw estimate's; the issue asks >= 95 % of the cases);
- noise-free: the worst steady-state error (<= 1e-3 / 3e-3) and the
  settling time after each step (<= 12 time units).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from rtcontrol.analysis import steady_state_error  # noqa: E402
from rtcontrol.fast import simulate_run  # noqa: E402
from rtcontrol.scenarios import DuffingScenario  # noqa: E402

SIGMA = 1e-3
SEEDS = range(6, 26)
CANDIDATES = {
    "weights=cosine solver=ls (Table 2)": {"weights": "cosine", "solver": "ls"},
    "weights=hann solver=gls n_w=5": {"weights": "hann", "solver": "gls", "n_w": 5},
    "weights=hann solver=gls n_w=5 M=250": {"weights": "hann", "solver": "gls",
                                            "n_w": 5, "M": 250},
}


def _within_se(result) -> list:
    """Per segment and parameter: steady-state error <= 3 relative SEs."""
    out = []
    window = result.scenario.steady_window
    errors = result.steady_state_errors()
    for (a, b), err in zip(result.segments(), errors):
        for q in ("a2", "a3"):
            rel_se = result[f"{q}_se"] / np.abs(result[f"{q}_hat"])
            se = steady_state_error(result.t, rel_se, b, window)
            out.append(bool(err[q] <= 3 * se))
    return out


def main() -> int:
    print("| setting (`--set`) | a2: median worst | a3: median worst | within 3 SE | "
          "noise-free steady a2 / a3 | settle a2 / a3 |")
    print("|---|---|---|---|---|---|")
    for label, settings in CANDIDATES.items():
        sc = DuffingScenario(**settings)
        worst = {"a2": [], "a3": []}
        inside = []
        for seed in SEEDS:
            r = simulate_run(sc, noise=SIGMA, seed=seed, progress=False)
            errs = r.steady_state_errors()
            for q in worst:
                worst[q].append(max(e[q] for e in errs))
            inside += _within_se(r)
        free = simulate_run(sc, progress=False)
        steady = {q: max(e[q] for e in free.steady_state_errors()) for q in worst}
        settle = [max(s.values()) if isinstance(s, dict) else s
                  for s in free.settling_times(tol=0.01)]
        print(f"| {label} | {100 * np.median(worst['a2']):.2f} % | "
              f"{100 * np.median(worst['a3']):.2f} % | {100 * np.mean(inside):.0f} % "
              f"of {len(inside)} | {steady['a2']:.1e} / {steady['a3']:.1e} | "
              f"{', '.join(f'{v:.1f}' for v in settle)} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
