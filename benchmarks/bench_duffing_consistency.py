"""The Duffing window's consistency test (benchmarks/README.md, "The Duffing window's consistency").

Run from the repository root (about a minute)::

    python benchmarks/bench_duffing_consistency.py

Prints (1) the chi-square of the default window fit (Hann weights, GLS:
`rtcontrol.estimators._window_fit.window_fit`, its fourth value) for windows
ending at a range of times of `DuffingScenario()`, noise-free and at 60 dB
(seed 1), against `WINDOW_CHI2_MAX`; (2) per run (noise-free; 60 dB seeds 1-5)
the largest relative error of the used value of the parameter that did not
step after each step (`TrackingResult.cross_coupling`), the settling of the
used values to 1 % and the share of held samples.
"""

from __future__ import annotations

import pathlib
import sys

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent.parent))

import rtcontrol as rt  # noqa: E402
from rtcontrol.estimators._window_fit import WINDOW_CHI2_MAX, window_fit  # noqa: E402
from rtcontrol.loops.assembly import loop_parts  # noqa: E402

ENDS = (20, 30, 33, 34, 35, 36, 37, 38, 39, 40, 41, 42, 43, 44, 45, 50, 60, 66, 68, 70, 72,
        74, 76, 80, 90, 100)


def chi2_table(s, noise, seed) -> list:
    p = loop_parts(s).settings["estimator"].args()[0]
    p = getattr(p, "known", p)  # with the slow offset: eq. (6), the offset known
    r = rt.simulate_run(s, noise=noise, seed=seed, progress=False)
    y = r["y"] - r["offset_hat"] if r.offset_estimated else r["y"]  # as the fit read it
    L = p.M + p.N_rts
    out = []
    for t_end in ENDS:
        k = int(np.searchsorted(r.t, t_end))
        out.append(window_fit(np.ascontiguousarray(y[k - L + 1:k + 1]),
                              np.ascontiguousarray(r["u"][k - L + 1:k + 1]), p)[3])
    return out


def main() -> int:
    s = rt.DuffingScenario()
    print(f"chi-square of the window ending at t (WINDOW_CHI2_MAX = {WINDOW_CHI2_MAX:g})")
    print("t " + " ".join(f"{t:>8}" for t in ENDS))
    for label, noise, seed in (("noise-free", 0.0, None), ("60 dB", 1e-3, 1)):
        print(label + " " + " ".join(f"{v:8.2g}" for v in chi2_table(s, noise, seed)))
    print("run | other parameter after each step | settling (f) | held")
    for noise, seeds in ((0.0, [None]), (1e-3, [1, 2, 3, 4, 5])):
        for seed in seeds:
            r = rt.simulate_run(s, noise=noise, seed=seed, progress=False)
            cc = r.cross_coupling(s.t_sim)
            st = r.settling_times(0.01, "_f", ["a2", "a3"])
            print(f"noise {noise} seed {seed} | "
                  + ", ".join(f"{c['other']} after {c['step']} {100 * c['deviation']:.1f} %"
                              for c in cc)
                  + " | " + ", ".join(f"{v:.2f}" for v in st)
                  + f" | {100 * np.mean(r['held'] > 0.5):.0f} %")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
