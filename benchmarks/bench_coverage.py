"""Coverage of the online standard errors at 60 dB (issue 18).

Run from the repository root::

    python benchmarks/bench_coverage.py           # seeds 6-25, ~10 min
    python benchmarks/bench_coverage.py --quick   # seeds 6-9, a smoke run

What it measures. For each estimator and parameter: at times in steady
state (the end of each constant-parameter segment and one estimator memory
before it, so two times share no sample of the window), over seeds 6-25
(seeds nothing was tuned on):

- coverage: the share of (seed, time) cases whose truth lies within +-2
  standard errors (``<p>_se``) of the raw estimate (``<p>_hat``); raw
  estimates that are NaN (not valid) are counted apart. The issue asks
  88-99 % (oe: omega_0, d; m, c with ``aux=tone``; modulating: a2, a3) and
  88-100 % for the EKF (its random walk inflates P by design).
- SE / spread: per time, the RMS of the reported SE over the seeds against
  the standard deviation of the estimates over the seeds; the issue asks
  0.7-1.5.

Linear loop: Table 1 with ``t_sim=0.036`` (steps at 9, 18, 27 ms), sigma =
2e-5 m, memory L_max = 300 samples. Duffing loop: Table 2, sigma = 1e-3,
memory M + N_rts = 202 samples.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from rtcontrol.fast import simulate_run  # noqa: E402
from rtcontrol.scenarios import DuffingScenario, LinearScenario  # noqa: E402

SEEDS = range(6, 26)
CASES = [  # loop, estimator, settings, noise, quantities, memory (samples)
    ("linear", "oe", {}, 2e-5, ("w0", "d")),
    ("linear", "oe", {"aux": "tone"}, 2e-5, ("m", "c", "w0", "d")),
    ("linear", "ekf", {}, 2e-5, ("w0", "d", "m", "c")),
    ("duffing", "modulating", {}, 1e-3, ("a2", "a3")),
    ("duffing", "ekf", {}, 1e-3, ("a2", "a3")),
]


def _scenario(loop, settings):
    if loop == "linear":
        return LinearScenario(t_sim=0.036, **settings)
    return DuffingScenario(**settings)


def _memory(sc) -> int:
    return sc.oe_window if sc.kind == "linear" else sc.M + sc.N_rts


def _times(result, memory) -> list:
    """Sample indices: the end of each segment and one memory before."""
    out = []
    for a, b in result.segments():
        k_end = int(np.searchsorted(result.t, b - 1e-12)) - 1
        out += [k_end - memory, k_end]
    return out


def coverage(runs, ks, q) -> dict:
    """Pooled coverage of quantity `q` at samples `ks` over the runs."""
    inside = nan = total = 0
    ratios = []
    for k in ks:
        hat = np.array([r.quantity(q, "_hat")[k] for r in runs])
        se = np.array([r[f"{q}_se"][k] for r in runs])
        truth = runs[0].quantity(q)[k]
        ok = np.isfinite(hat)
        nan += int((~ok).sum())
        total += len(runs)
        inside += int(np.sum(np.abs(hat[ok] - truth) <= 2 * se[ok]))
        if ok.sum() > 2 and np.all(np.isfinite(se[ok])):
            ratios.append(np.sqrt(np.mean(se[ok] ** 2)) / np.std(hat[ok], ddof=1))
    n_valid = total - nan
    return {"coverage": inside / n_valid if n_valid else np.nan, "nan": nan,
            "cases": total, "ratio_min": min(ratios, default=np.nan),
            "ratio_median": float(np.median(ratios)) if ratios else np.nan,
            "ratio_max": max(ratios, default=np.nan)}


def main(argv) -> int:
    seeds = range(6, 10) if "--quick" in argv else SEEDS
    print("| loop | estimator | settings | parameter | coverage (+-2 SE) | NaN | "
          "SE / spread (min, median, max over times) |")
    print("|---|---|---|---|---|---|---|")
    for loop, est, settings, noise, quantities in CASES:
        sc = _scenario(loop, settings)
        t0 = time.perf_counter()
        runs = [simulate_run(sc, estimator=est, noise=noise, seed=s, progress=False)
                for s in seeds]
        ks = _times(runs[0], _memory(sc))
        for q in quantities:
            c = coverage(runs, ks, q)
            shown = ", ".join(f"{k}={v}" for k, v in settings.items()) or "default"
            print(f"| {loop} | {est} | {shown} | {q} | {100 * c['coverage']:.1f} % "
                  f"of {c['cases'] - c['nan']} | {c['nan']} | {c['ratio_min']:.2f}, "
                  f"{c['ratio_median']:.2f}, {c['ratio_max']:.2f} |")
        print(f"<!-- {loop}/{est}: {time.perf_counter() - t0:.0f} s -->", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
