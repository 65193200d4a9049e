"""The observer's rate through the whole linear loop (docs/observer-tuning.md).

Run from the repository root::

    python benchmarks/bench_observer.py

`rtcontrol.studies.comparison.delta_obs_study` on Table 1 (noise-free, the
paper's ARX estimator) at fixed rates from delta to 3 omega_0: the observer's
peak / RMS position error after the steps (over 0.5 ms), the raw estimates'
slowest 1 % settling, the steady-state error of the used estimates, the H2
noise gain y -> vhat and the peak amplitude ratio. Writes
``benchmarks/observer_rates.csv`` (the table of docs/observer-tuning.md).
"""

from __future__ import annotations

import csv
import math
import pathlib

import rtcontrol as rt
from rtcontrol.studies.comparison import delta_obs_study

OUT = pathlib.Path(__file__).with_name("observer_rates.csv")


def main() -> None:
    s = rt.LinearScenario()
    delta, omega_0 = s.d / (2 * s.m), math.sqrt(s.c / s.m)
    rates = {"delta": delta, "10 delta (the paper)": 10 * delta, "30 delta": 30 * delta,
             "0.43 omega_0 (the default obs_ratio)": 0.43 * omega_0,
             "omega_0 / 2": omega_0 / 2, "omega_0": omega_0, "2 omega_0": 2 * omega_0,
             "3 omega_0": 3 * omega_0}
    rows = delta_obs_study(s, list(rates.values()), workers=2)
    with open(OUT, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["rate", "delta_obs_per_s", "peak_x_error", "rms_x_error",
                    "raw_settle_ms", "ss_error", "noise_gain", "peak_ratio"])
        for name, r in zip(rates, sorted(rows, key=lambda r: r["delta_obs"])):
            w.writerow([name, f"{r['delta_obs']:.6g}", f"{r['peak_x_error']:.3g}",
                        f"{r['rms_x_error']:.3g}", f"{1e3 * r['settle_hat']:.3g}",
                        f"{r['ss_error']:.2g}", f"{r['noise_gain']:.3g}",
                        f"{r['peak_ratio']:.4g}"])
    print(OUT.read_text())


if __name__ == "__main__":
    main()
