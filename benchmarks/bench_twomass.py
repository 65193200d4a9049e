"""The two-mass loop against its criteria (docs/two-mass.md, "Several modes").

Run from the repository root (under a minute on the compiled engine)::

    python benchmarks/bench_twomass.py            # the table, written to twomass.csv
    python benchmarks/bench_twomass.py --quick    # noise-free both modes only

Each row is one run of `TwoMassScenario` (modes '1,2', '1' or '2';
noise-free or 60 dB, sigma = 1e-3 x0, seeds 1-5): per tracked mode the
worst steady-state error over the three segments (median over the last
fifth of each) of the used frequency and damping ratio (``w<i>_f``,
``zeta<i>_f``), the worst settling to 1 % after the two steps, the modal
amplitude range from the first window on and outside 5 periods of the slower
mode after each step, the share of held samples, the share of samples with the
seven parameters reported, and the run time (`--engine`, default auto: the
compiled driver). docs/two-mass.md shows the CSV as its table (docs/conf.py).
"""

from __future__ import annotations

import argparse
import csv
import pathlib
import sys
import time

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent.parent))

from rtcontrol import simulate_run  # noqa: E402
from rtcontrol.mimo import TWOMASS_PARAMETERS, modal_analysis, twomass_matrices  # noqa: E402
from rtcontrol.scenarios import TwoMassScenario  # noqa: E402

HERE = pathlib.Path(__file__).resolve().parent


def _outside_steps(r) -> np.ndarray:
    """Samples from the first window on, but 5 periods of the slower mode
    (its lowest frequency in the run) after each step."""
    s = r.scenario
    rows = np.unique(np.column_stack([r[p] for p in TWOMASS_PARAMETERS]), axis=0)
    w_slow = min(modal_analysis(*twomass_matrices(*row))[0][0] for row in rows)
    keep = np.arange(r.t.size) >= s.L
    for ts, _ in r.segments()[1:]:
        keep &= ~((r.t >= ts) & (r.t < ts + 5 * 2 * np.pi / w_slow))
    return keep


def row(modes: str, noise_rel: float, seed, engine: str = "auto") -> list:
    s = TwoMassScenario(modes=modes)
    t0 = time.perf_counter()
    r = simulate_run(s, engine=engine, noise=noise_rel * s.x0, seed=seed, progress=False)
    wall = time.perf_counter() - t0
    keep = _outside_steps(r)
    out = []
    for i in s.tracked_modes:
        n = i + 1
        a = r[f"a{n}"][s.L:] / s.x0
        a_out = r[f"a{n}"][keep] / s.x0
        out.append({
            "modes": modes, "noise": noise_rel, "seed": seed, "mode": n,
            "w_ss": max(e[f"w{n}"] for e in r.steady_state_errors()),
            "zeta_ss": max(e[f"zeta{n}"] for e in r.steady_state_errors()),
            "w_settle_ms": 1e3 * max(r.settling_times(0.01, "_f", [f"w{n}"])),
            "zeta_settle_ms": 1e3 * max(r.settling_times(0.01, "_f", [f"zeta{n}"])),
            "amp_min": float(a.min()), "amp_max": float(a.max()),
            "amp_min_outside": float(a_out.min()), "amp_max_outside": float(a_out.max()),
            "held": float(np.mean(r["held"])),
            "physical_reported": float(np.mean(np.isfinite(r["m1_hat"]))),
            "u_finite": bool(np.all(np.isfinite(r["u1"])) and np.all(np.isfinite(r["u2"]))),
            "seconds": round(wall, 1)})
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true")
    p.add_argument("--engine", default="auto", choices=["auto", "python-control", "fast"])
    args = p.parse_args(argv)
    plan = [("1,2", 0.0, None)]
    if not args.quick:
        plan += [("1", 0.0, None), ("2", 0.0, None)]
        plan += [("1,2", 1e-3, k) for k in range(1, 6)]
        plan += [("1", 1e-3, k) for k in (1, 2)] + [("2", 1e-3, k) for k in (1, 2)]
    rows = []
    for modes, noise, seed in plan:
        for r in row(modes, noise, seed, args.engine):
            rows.append(r)
            print(", ".join(f"{k} {v:.3g}" if isinstance(v, float) else f"{k} {v}"
                            for k, v in r.items()), flush=True)
    if not args.quick:
        with open(HERE / "twomass.csv", "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)
        print(f"wrote {HERE / 'twomass.csv'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
