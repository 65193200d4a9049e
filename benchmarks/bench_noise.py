"""Noise study: accuracy of the linear estimators versus sensor SNR.

Run from the repository root::

    python benchmarks/bench_noise.py                      # full study (~6 min)
    python benchmarks/bench_noise.py --seeds 1 --snr 60   # one seed, one SNR
    python benchmarks/bench_noise.py --plot noise.png     # also draw the figure

What it measures (issue 6). For each estimator ("oe": windowed output-error
fit, the default; "arx": the paper's estimator; "ekf": the EKF baseline), each
SNR (default 40, 60, 80, 100, 120 dB) and each seed (1 ... --seeds, default 5)
it runs ``rtcontrol.fast.simulate_run(LinearScenario(t_sim=T), estimator=E,
noise=SIGMA, seed=S)`` (the compiled engine for oe and arx, python-control
for the ekf; Table 1 loop, steps of m, d, c at T/4, T/2, 3T/4;
default T = 0.036 s, 10 000 samples), with Gaussian sensor noise of standard
deviation SIGMA = x0 * 10**(-SNR / 20), x0 = 0.02 m (60 dB = 2e-5 m).

Metrics, per run:

- steady-state relative error of q in (omega_0 = sqrt(c/m), d, m, c): the
  median over the last 2 ms of each constant-parameter segment of
  |q_f / q_true - 1|; the worst (largest) segment is kept;
- settling time after each step: the time from the step until omega_0 is
  within 1 % and d within 5 % of the truth and stays there until the next
  step (or the end of the run); the worst step is kept (inf: never settled).

Table and CSV: one row per (estimator, SNR); for each quantity the median
over seeds of the per-run worst steady-state error and the worst seed (the
maximum over seeds); the settling time is the worst over steps and seeds.
The CSV goes to --out (default benchmarks/noise_study.csv). Runs are spread
over 2 worker processes (`rtcontrol.sweep`). Non-finite estimates count as an
error of inf.
"""

from __future__ import annotations

import argparse
import csv
import itertools
import math
import os
import time

import numpy as np

import rtcontrol

X0 = 0.02  # m, initial position of Table 1: the signal amplitude
ESTIMATORS = ("oe", "arx", "ekf")
SNRS = (40, 60, 80, 100, 120)
QUANTITIES = ("omega0", "d", "m", "c")
SS_WINDOW = 2e-3  # s, steady-state window at the end of each segment
TOL_OMEGA0, TOL_D = 0.01, 0.05  # settling tolerances
WORKERS = 2


def sigma_of_snr(snr_db: float) -> float:
    """Noise standard deviation in m for an SNR in dB relative to x0."""
    return X0 * 10 ** (-snr_db / 20)


def step_times(scenario) -> list[float]:
    """Times of the parameter steps inside the run, sorted."""
    fr = [scenario.m_step[0], scenario.d_step[0], scenario.c_step[0]]
    return sorted(f * scenario.t_sim for f in fr if 0 < f < 1)


def _relerr(est, true):
    with np.errstate(divide="ignore", invalid="ignore"):
        e = np.abs(np.asarray(est, float) / np.asarray(true, float) - 1)
    return np.where(np.isfinite(e), e, np.inf)


def run_metrics(r, scenario) -> dict:
    """Worst steady-state errors and worst settling time of one run."""
    t = np.asarray(r.t)
    err = {
        "omega0": _relerr(np.sqrt(r["c_f"] / r["m_f"]), np.sqrt(r["c"] / r["m"])),
        "d": _relerr(r["d_f"], r["d"]),
        "m": _relerr(r["m_f"], r["m"]),
        "c": _relerr(r["c_f"], r["c"]),
    }
    steps = step_times(scenario)
    bounds = [t[0], *steps, t[-1] + 0.5 * scenario.dt]
    out = {}
    for q in QUANTITIES:
        worst = 0.0
        for a, b in itertools.pairwise(bounds):
            sel = (t >= max(a, b - SS_WINDOW)) & (t < b)
            if sel.any():
                worst = max(worst, float(np.median(err[q][sel])))
        out[q] = worst
    ok = (err["omega0"] <= TOL_OMEGA0) & (err["d"] <= TOL_D)
    settle = 0.0
    for a, b in itertools.pairwise(bounds[1:]):
        sel = (t >= a) & (t < b)
        okseg, tseg = ok[sel], t[sel]
        bad = np.flatnonzero(~okseg)
        if bad.size == 0:
            ts = 0.0
        elif bad[-1] == okseg.size - 1:
            ts = math.inf  # not settled before the next step / end
        else:
            ts = float(tseg[bad[-1] + 1] - a)
        settle = max(settle, ts)
    out["settle"] = settle
    # share of samples where the safety layer rejected the estimate
    out["held"] = float(np.mean(np.asarray(r["held"]) > 0.5))
    return out


def noise_metrics(r) -> dict:
    """`run_metrics` of a run, as `rtcontrol.sweep` calls its metrics."""
    return run_metrics(r, r.scenario)


def study(estimators, snrs, seeds, t_sim, workers=WORKERS):
    """All runs, through `rtcontrol.sweep` (a local pool of `workers`);
    returns {(est, snr): [metrics of each seed]}."""
    from rtcontrol.sweeps import sweep

    noise = {sigma_of_snr(s): s for s in snrs}
    table = sweep(rtcontrol.LinearScenario(t_sim=t_sim),
                  {"estimator": list(estimators), "noise": list(noise)},
                  seeds=list(seeds), metrics=noise_metrics, workers=workers,
                  progress=True)
    res: dict = {}
    for row in table.rows:
        m = {k: row[k] for k in (*QUANTITIES, "settle", "held")}
        res.setdefault((row["estimator"], noise[row["noise"]]), []).append(m)
    return res


def crlb_per_unit_noise(t_sim):
    """Cramér–Rao bound (1 sigma, relative) of omega_0 and d for one window of
    the oe estimator's L_max samples at the end of each segment of the
    noise-free run, worst segment, per unit sensor noise (it scales with
    sigma). `rtcontrol.bounds.crlb`."""
    from rtcontrol.bounds import crlb
    from rtcontrol.fast import simulate_run
    from rtcontrol.scenarios import LinearScenario

    ref = simulate_run(LinearScenario(t_sim=t_sim))
    ends = [b - ref.scenario.dt for _, b in ref.segments()]
    b = crlb(ref, 1.0, times=ends)
    return {"omega0": float(np.nanmax(b["w0"])), "d": float(np.nanmax(b["d"]))}


def summarize(res, estimators, snrs, bound=None):
    """Table rows: median over seeds and worst seed of each metric (and the
    bound of `crlb_per_unit_noise` at each noise level)."""
    rows = []
    for e in estimators:
        for s in snrs:
            runs = res[(e, s)]
            row = {
                "estimator": e,
                "snr_db": s,
                "sigma_m": sigma_of_snr(s),
                "seeds": len(runs),
            }
            for q in QUANTITIES:
                v = [m[q] for m in runs]
                row[f"{q}_median"] = float(np.median(v))
                row[f"{q}_worst"] = float(np.max(v))
            row["settle_worst_ms"] = 1e3 * max(m["settle"] for m in runs)
            row["held_mean"] = float(np.mean([m["held"] for m in runs]))
            if bound is not None:
                for q in ("omega0", "d"):
                    row[f"{q}_crlb"] = bound[q] * sigma_of_snr(s)
            rows.append(row)
    return rows


def print_table(rows):
    head = (
        f"{'est':>4} {'SNR':>4} "
        + " ".join(f"{q + ' med':>10} {q + ' max':>10}" for q in QUANTITIES)
        + f" {'settle ms':>10} {'held':>5}"
    )
    print(head)
    print("-" * len(head))
    for r in rows:
        print(
            f"{r['estimator']:>4} {r['snr_db']:>4g} "
            + " ".join(
                f"{r[q + '_median']:>10.2e} {r[q + '_worst']:>10.2e}"
                for q in QUANTITIES
            )
            + f" {r['settle_worst_ms']:>10.3f} {r['held_mean']:>5.2f}"
        )


def write_csv(rows, path):
    d = os.path.dirname(path)
    if d:
        os.makedirs(d, exist_ok=True)
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)


def plot(rows, estimators, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 4), sharex=True)
    for ax, q, label in zip(axes, ("omega0", "d"), ("ω₀", "d")):
        for e in estimators:
            rr = [r for r in rows if r["estimator"] == e]
            snr = [r["snr_db"] for r in rr]
            med = np.array([r[f"{q}_median"] for r in rr])
            worst = np.array([r[f"{q}_worst"] for r in rr])
            # inf (non-finite estimates) cannot be drawn on a log axis
            med, worst = (np.where(np.isfinite(a), a, np.nan) for a in (med, worst))
            (line,) = ax.semilogy(snr, med, "o-", label=e)
            ax.semilogy(snr, worst, "v:", color=line.get_color(), alpha=0.6)
        if f"{q}_crlb" in rows[0]:
            rr = [r for r in rows if r["estimator"] == estimators[0]]
            ax.semilogy([r["snr_db"] for r in rr], [r[f"{q}_crlb"] for r in rr], "k--",
                        label="Cramér–Rao bound, one window (1 σ)")
        ax.set_xlabel("SNR (dB)")
        ax.set_ylabel(f"steady-state |{label}_f/{label} − 1|")
        ax.set_title(f"{label}: median over seeds (—), worst seed (··)")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    print(f"figure written to {path}")


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, default=5, help="seeds 1..N (default 5)")
    p.add_argument(
        "--snr",
        type=float,
        nargs="+",
        default=list(SNRS),
        help="SNR values in dB (default 40 60 80 100 120)",
    )
    p.add_argument(
        "--estimators", nargs="+", default=list(ESTIMATORS), choices=ESTIMATORS
    )
    p.add_argument(
        "--t-sim",
        type=float,
        default=0.036,
        help="simulation time in s (default 0.036)",
    )
    p.add_argument(
        "--out",
        default=os.path.join("benchmarks", "noise_study.csv"),
        help="CSV output (default benchmarks/noise_study.csv)",
    )
    p.add_argument("--plot", metavar="FILE.png", help="draw error vs SNR")
    p.add_argument("--workers", type=int, default=WORKERS)
    a = p.parse_args(argv)

    a.snr = [int(s) if float(s).is_integer() else s for s in a.snr]
    seeds = range(1, a.seeds + 1)
    t0 = time.perf_counter()
    res = study(a.estimators, a.snr, seeds, a.t_sim, a.workers)
    rows = summarize(res, a.estimators, a.snr, crlb_per_unit_noise(a.t_sim))
    print(
        f"t_sim = {a.t_sim} s, seeds 1..{a.seeds}; steady-state relative error"
        f" (worst segment, last {SS_WINDOW * 1e3:g} ms): median / worst over seeds;"
        f" settling (ω₀ 1 %, d 5 %): worst step and seed"
    )
    print_table(rows)
    write_csv(rows, a.out)
    print(f"CSV written to {a.out} ({time.perf_counter() - t0:.0f} s)")
    if a.plot:
        plot(rows, a.estimators, a.plot)


if __name__ == "__main__":
    main()
