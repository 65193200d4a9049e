"""Efficiency of the output-error estimator against its Cramér–Rao bound (issue 18).

Run from the repository root::

    python benchmarks/bench_efficiency.py            # seeds 6-25, ~1 min compiled

What it measures. Table 1's loop (t_sim = 36 ms, steps at 9, 18, 27 ms) at
60 dB (sigma = 2e-5 m), default estimator ``oe``, seeds 6-25 (not the seeds
anything was tuned on). At times in steady state (the last 2 ms of each
segment, one time per window of L_max = 300 samples, 1.08 ms, so two
times of a segment share no sample), across seeds: the standard deviation
of the raw estimates' relative errors of omega_0 and d (NaN estimates
counted apart), against the Cramér–Rao bound of one window of L_max samples
at the truth (`rtcontrol.bounds.crlb_window`, from the noise-free run's
signals). The issue asks spread <= 1.5 x bound.

The Duffing part: Table 2 at 60 dB (sigma = 1e-3), seeds 6-25, the raw a2,
a3 of the modulating estimator at the end of each segment and one memory
(M + N_rts = 202 samples) before, against `crlb_duffing_window` over that
memory (the issue asks a2 <= 2 x bound; a3: the ratio); then the same for
the default settings (Hann, GLS, memory 252 samples).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from rtcontrol.bounds import crlb, crlb_window  # noqa: E402
from rtcontrol.fast import simulate_run  # noqa: E402
from rtcontrol.scenarios import DuffingScenario, LinearScenario  # noqa: E402

SIGMA = 2e-5
SEEDS = range(6, 26)


def main() -> int:
    sc = LinearScenario(t_sim=0.036)
    ref = simulate_run(sc)
    n = sc.oe_window
    ends = []
    for a, b in ref.segments():
        k_end = int(np.searchsorted(ref.t, b - 1e-12)) - 1
        ends += [k_end - n, k_end]  # two windows, 300 samples apart
    runs = [simulate_run(sc, noise=SIGMA, seed=s) for s in SEEDS]
    print("| t (ms) | omega_0: spread | bound | ratio | d: spread | bound | ratio | NaN |")
    print("|---|---|---|---|---|---|---|---|")
    ratios = {"w0": [], "d": []}
    for k in ends:
        sl = slice(k - n + 1, k + 1)
        b = crlb_window(ref["x"][sl], ref["u"][sl], sc.dt, ref["m"][k], ref["d"][k],
                        ref["c"][k], SIGMA)
        w_true = np.sqrt(ref["c"][k] / ref["m"][k])
        e_w = np.array([np.sqrt(r["c_hat"][k] / r["m_hat"][k]) / w_true - 1 for r in runs])
        e_d = np.array([r["d_hat"][k] / ref["d"][k] - 1 for r in runs])
        nan = int(np.isnan(e_w).sum())
        sw, sd = np.nanstd(e_w, ddof=1), np.nanstd(e_d, ddof=1)
        ratios["w0"].append(sw / b["w0"])
        ratios["d"].append(sd / b["d"])
        print(f"| {ref.t[k] * 1e3:.2f} | {sw:.2e} | {b['w0']:.2e} | {sw / b['w0']:.2f} | "
              f"{sd:.2e} | {b['d']:.2e} | {sd / b['d']:.2f} | {nan} |")
    for q, v in ratios.items():
        print(f"{q}: spread / bound median {np.median(v):.2f}, range {min(v):.2f}-{max(v):.2f}")
    _duffing(DuffingScenario.table_2(), "Table 2 (cosine, ls)")
    _duffing(DuffingScenario(), "default (hann, gls, n_w=5, M=250)")
    return 0


def _duffing(sc, label) -> None:
    ref = simulate_run(sc)
    runs = [simulate_run(sc, noise=1e-3, seed=s) for s in SEEDS]
    n = sc.M + sc.N_rts
    ends = []
    for a, b in ref.segments():
        k = int(np.searchsorted(ref.t, b - 1e-12)) - 1
        ends += [k - n, k]
    bound = crlb(ref, 1e-3, times=ref.t[ends])
    print()
    print(f"Duffing, {label}, memory {n} samples:")
    print("| t | a2: spread | bound | ratio | a3: spread | bound | ratio | NaN |")
    print("|---|---|---|---|---|---|---|---|")
    for i, k in enumerate(ends):
        e2 = np.array([r["a2_hat"][k] / ref["a2"][k] - 1 for r in runs])
        e3 = np.array([r["a3_hat"][k] / ref["a3"][k] - 1 for r in runs])
        s2, s3 = np.nanstd(e2, ddof=1), np.nanstd(e3, ddof=1)
        b2, b3 = bound["a2"][i], bound["a3"][i]
        print(f"| {ref.t[k]:.1f} | {s2:.2e} | {b2:.2e} | {s2 / b2:.2f} | {s3:.2e} | "
              f"{b3:.2e} | {s3 / b3:.2f} | {int(np.isnan(e2).sum())} |")


if __name__ == "__main__":
    raise SystemExit(main())
