"""The PLL + AGC kernels on Table 1's steps, before they are a block of the loop.

Run from the repository root::

    python benchmarks/bench_pll_kernels.py                      # pll_k 8, 12, 16
    python benchmarks/bench_pll_kernels.py --pll-k 12 --seeds 1 2 3 4 5
    python benchmarks/bench_pll_kernels.py --no-sync --sections 4

What it measures (issue 19, session 7). `rtcontrol.pll.pll_update` drives the
exact ZOH of Table 1's resonator (`rtcontrol.sampling.oscillator_zoh`,
``t_sim`` 36 ms: m, d, c step at 9, 18, 27 ms) from the nominal parameters
(start frequency sqrt(c_nom / m_nom), gains from d_nom / 2 m_nom) with white
sensor noise (default 2e-5, 60 dB). Per segment: the median over its last
2 ms of |w_hat / omega_0 - 1| and |d_hat / d - 1| (the raw NCO frequency and
drive-derived damping, no low-pass), and the worst seed. The issue's goal
for the block: omega_0 <= 1e-4, d <= 2 %.

This script is a stand-in for the loop's drivers until the PLL is a block
of the registry (then `rtcontrol run linear --estimator pll` replaces it).
"""

from __future__ import annotations

import argparse
import math

import numpy as np

import rtcontrol
from rtcontrol import pll
from rtcontrol.sampling import oscillator_zoh


def run(pll_k: float, seed: int, noise: float, sections: int, ratio: float,
        sync: bool) -> list:
    sc = rtcontrol.LinearScenario(t_sim=0.036)
    dt, n = sc.dt, int(round(sc.t_sim / sc.dt))
    w_start = math.sqrt(sc.c_nom / sc.m_nom)
    gain = sc.d_nom * w_start
    sos = pll.lockin_lowpass(sections, ratio * pll_k * sc.d_nom / (2 * sc.m_nom), dt)
    x = pll.pll_initial_state(sections, w_start, gain * sc.x0, dt)
    rng = np.random.default_rng(seed)
    plant = np.array([sc.x0, 0.0])
    rows = np.empty((n, 4))
    for k in range(n):
        p = sc.schedule(k * dt)
        m, d, c = p["m"], p["d"], p["c"]
        y = plant[0] + noise * rng.standard_normal()
        x, u, w, d_hat, _ = pll.pll_update(
            x, y, 1.0, sos, dt, sc.x0, w_start, gain, sc.m_nom, 10 * gain * sc.x0,
            pll_k, pll.PLL_ZETA, 0.1, 100, 1.0 if sync else 0.0)
        Phi, Gam = oscillator_zoh(m, d, c, dt)
        plant = Phi @ plant + Gam.ravel() * u
        rows[k] = w, math.sqrt(c / m), d_hat, d
    t = np.arange(n) * dt
    out = []
    for b in (0.009, 0.018, 0.027, 0.036):
        sel = (t >= b - 2e-3) & (t < b)
        w, w0, dh, d = rows[sel].T
        out.append((float(np.median(np.abs(w / w0 - 1))),
                    float(np.median(np.abs(dh / d - 1)))))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pll-k", type=float, nargs="+", default=[8.0, 12.0, 16.0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[1])
    ap.add_argument("--noise", type=float, default=2e-5)
    ap.add_argument("--sections", type=int, default=2)
    ap.add_argument("--ratio", type=float, default=10.0, help="lock-in cut-off / w_n")
    ap.add_argument("--no-sync", action="store_true")
    a = ap.parse_args(argv)
    for k in a.pll_k:
        per_seed = [run(k, s, a.noise, a.sections, a.ratio, not a.no_sync)
                    for s in a.seeds]
        worst = [(max(r[i][0] for r in per_seed), max(r[i][1] for r in per_seed))
                 for i in range(4)]
        print(f"pll_k {k:g}: omega_0 " + ", ".join(f"{w:.1e}" for w, _ in worst)
              + "; d " + ", ".join(f"{100 * d:.2f} %" for _, d in worst), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
