"""The PLL baseline and the observer-free variant next to the estimators (issue 19).

Run from the repository root (about 3 minutes on 2 cores)::

    python benchmarks/bench_baselines.py            # both studies
    python benchmarks/bench_baselines.py --quick    # short smoke run, nothing written
    python benchmarks/bench_baselines.py --replot   # the figures again from the CSVs

One command, two figures with their CSVs:

1. **Frequency stability** (``allan.csv``, ``allan.png``). Each method runs
   0.36 s (1000 periods) of Table 1's resonator with constant parameters,
   from the nominal start, at 60 dB (noise 2e-5 m) and 100 dB (2e-7 m),
   seed 1. Of the used omega_0 estimate (``sqrt(c_f / m_f)``) after the
   first 30 ms: the overlapping Allan deviation of its fractional frequency
   (`rtcontrol.metrics.allan_deviation`) at 1 to 300 periods, next to the
   bound an efficient estimator reaches (`rtcontrol.bounds.allan_bound`:
   the steady-state Cramér–Rao bound of omega_0 at resonance, evaluated
   at the run's own amplitude). Columns: method, noise, tau_s,
   tau_periods, adev, bound, memory_s (the method's 1 % settling after a
   frequency step at its default knob, from study 2: below it the
   comparison says nothing), held (share of held samples), amplitude.
2. **Speed against accuracy** (``speed_accuracy.csv``,
   ``speed_accuracy.png``). Each method over its own knob (``L`` for oe,
   ``r`` for arx, ``q_theta`` for ekf, ``pll_k`` for pll) on a frequency
   step (c x 0.9 at 9 ms: omega_0 -5.1 %, t_sim 18 ms) at 60 dB, seeds
   1-3: the time after the step until omega_0 stays within 1 % (in periods
   of the new omega_0; the median over seeds) against the steady omega_0
   noise (standard deviation of the fractional error over the segment's
   last 2 ms, median over seeds) and its median absolute error.
"""

from __future__ import annotations

import argparse
import csv
import math
import pathlib
import sys
import time

import numpy as np

import rtcontrol as rt
from rtcontrol.analysis import settling_time
from rtcontrol.bounds import allan_bound
from rtcontrol.metrics import allan_deviation
from rtcontrol.registry import LOOPS
from rtcontrol.sweeps import local_pool, sweep

HERE = pathlib.Path(__file__).parent
NOISES = {"60 dB": 2e-5, "100 dB": 2e-7}
ALLAN_METHODS = ("oe", "arx", "ekf", "pll", "oe+free")
TAU_PERIODS = (1, 2, 5, 10, 20, 50, 100, 200, 300)
SKIP = 0.03  # s: the pull-in from the nominal start is not part of the record
KNOBS = {
    "oe": ("L", [40, 80, 150, 300, 600]),
    "arx": ("r", [0.5, 0.7, 0.8, 0.9, 0.95]),
    "ekf": ("q_theta", [0.005, 0.02, 0.05, 0.2, 0.5]),
    "pll": ("pll_k", [3.0, 5.0, 10.0, 20.0, 40.0]),
}
STEP_AT = 0.5


def _omega_error(res):
    return res.quantity("w0", "_f") / res.quantity("w0") - 1


def allan_run(method: str, noise: float, t_sim: float) -> dict:
    """One long constant-parameter run of `method`: its Allan deviation."""
    est, settings = LOOPS["linear"].method_setup(method)
    sc = rt.LinearScenario(t_sim=t_sim, **settings).with_jump({})
    kw = {} if est == "ekf" else {"record_states": False}
    t0 = time.perf_counter()
    res = rt.simulate_run(sc, estimator=est, noise=noise, seed=1, progress=False, **kw)
    wall = time.perf_counter() - t0
    keep = res.t >= SKIP
    w0 = math.sqrt(sc.c / sc.m)
    period = 2 * math.pi / w0
    taus = np.array(TAU_PERIODS) * period
    adev = allan_deviation(_omega_error(res)[keep], sc.dt, taus)
    amp = float(np.sqrt(2) * np.std(res["x"][keep]))
    bound = allan_bound(taus, sc.dt, noise, amp, sc.m, sc.d, sc.c)
    return {"method": method, "noise": noise, "taus": taus, "periods": TAU_PERIODS,
            "adev": adev, "bound": bound, "amplitude": amp / sc.x0,
            "held": float(np.mean(res["held"][keep] > 0.5)), "wall_s": wall}


def speed_metrics(res) -> dict:
    """Settling after the step (periods) and the steady omega_0 noise."""
    sc, t = res.scenario, res.t
    err = _omega_error(res)
    t_step, t_end = STEP_AT * sc.t_sim, sc.t_sim
    settle = settling_time(t, np.abs(err), t_step, t_end + sc.dt, 0.01)
    w0_new = float(res.quantity("w0")[-1])
    last = t >= t_end - 2e-3
    return {"settle_s": float(settle), "settle_periods": float(settle * w0_new / (2 * math.pi)),
            "w0_std": float(np.std(err[last])), "w0_median": float(np.median(np.abs(err[last])))}


def speed_study(seeds: int, t_sim: float, workers: int, quick: bool) -> list:
    base = rt.LinearScenario(t_sim=t_sim).with_jump({"c": 0.9}, at=STEP_AT)
    rows = []
    for method, (knob, values) in KNOBS.items():
        values = values[1:4:2] if quick else values
        table = sweep(base, {knob: values}, estimator=method, noises=(2e-5,),
                      seeds=seeds, metrics=speed_metrics, workers=workers,
                      progress=False)
        for v in values:
            sel = [r for r in table.rows if r[knob] == v]
            rows.append({"method": method, "knob": knob, "value": v,
                         "settle_periods": float(np.median([r["settle_periods"] for r in sel])),
                         "settle_s": float(np.median([r["settle_s"] for r in sel])),
                         "w0_std": float(np.median([r["w0_std"] for r in sel])),
                         "w0_median": float(np.median([r["w0_median"] for r in sel])),
                         "default": v == getattr(rt.LinearScenario(), knob)})
        print(f"  {method}: {knob} = {', '.join(map(str, values))} done", flush=True)
    return rows


def write_csv(path, rows) -> None:
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        for r in rows:
            w.writerow({k: repr(v) if isinstance(v, float) else v for k, v in r.items()})


def read_csv(path) -> list:
    def value(v):
        try:
            return float(v) if v not in ("True", "False") else v == "True"
        except ValueError:
            return v
    with open(path) as f:
        return [{k: value(v) for k, v in r.items()} for r in csv.DictReader(f)]


def plot_speed(rows, path) -> None:
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    for method in KNOBS:
        sel = [r for r in rows if r["method"] == method]
        x = [r["settle_periods"] for r in sel]
        y = [r["w0_std"] for r in sel]
        line, = ax.plot(x, y, "o-", label=f"{method} ({sel[0]['knob']})")
        for r in sel:
            ax.annotate(f"{r['value']:g}", (r["settle_periods"], r["w0_std"]),
                        textcoords="offset points", xytext=(4, 3), fontsize=7,
                        color=line.get_color(),
                        weight="bold" if r["default"] else "normal")
    never = [f"{r['method']} {r['knob']}={r['value']:g}" for r in rows
             if not math.isfinite(r["settle_periods"])]
    if never:
        ax.text(0.02, 0.02, "never settled (held or lost): " + ", ".join(never),
                transform=ax.transAxes, fontsize=7, wrap=True)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("settling to 1 % after a -5 % frequency step (periods)")
    ax.set_ylabel("steady omega_0 noise (std of the fractional error)")
    ax.set_title("Speed against accuracy at 60 dB (Table 1, seeds 1-3; bold: default)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def plot_allan(rows, path) -> None:
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.4), sharex=True)
    for ax, (label, noise) in zip(axes, NOISES.items()):
        sel = [r for r in rows if r["noise"] == noise]
        for method in ALLAN_METHODS:
            rm = [r for r in sel if r["method"] == method]
            x = np.array([r["tau_periods"] for r in rm])
            y = np.array([r["adev"] for r in rm])
            mem = rm[0]["memory_s"] / (rm[0]["tau_s"] / rm[0]["tau_periods"])
            held = rm[0]["held"]  # a held estimate repeats itself: no stability shown
            if held > 0.5:
                ax.plot([], [], " ", label=f"{method}: held {100 * held:.0f} %, not shown")
                continue
            name = method if held < 0.01 else f"{method} (held {100 * held:.0f} %)"
            line, = ax.plot(x, y, "o-", ms=3, label=name)
            short = x < mem
            ax.plot(x[short], y[short], "o", ms=6, mfc="white",
                    color=line.get_color())
        b = [r for r in sel if r["method"] == "pll"]
        ax.plot([r["tau_periods"] for r in b], [r["bound"] for r in b], "k--",
                label="efficient estimator")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_title(f"{label} (noise {noise:g} m)")
        ax.set_xlabel("averaging time (periods)")
        ax.grid(True, which="both", alpha=0.3)
    axes[0].set_ylabel("Allan deviation of omega_0 (fractional)")
    for ax in axes:
        ax.legend(fontsize=7, title="open: tau < memory", title_fontsize=7)
    fig.suptitle("Frequency stability, 0.36 s at constant parameters (Table 1, seed 1)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="short runs, nothing written")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--replot", action="store_true",
                    help="redraw the figures from the CSVs, run nothing")
    a = ap.parse_args(argv)
    if a.replot:
        plot_speed(read_csv(HERE / "speed_accuracy.csv"), HERE / "speed_accuracy.png")
        plot_allan(read_csv(HERE / "allan.csv"), HERE / "allan.png")
        return 0
    seeds, t_speed, t_allan = (1, 0.012, 0.06) if a.quick else (3, 0.018, 0.36)
    t0 = time.perf_counter()
    print("speed against accuracy ...", flush=True)
    speed = speed_study(seeds, t_speed, a.workers, a.quick)
    memory = {}
    for method in KNOBS:
        d = [r for r in speed if r["method"] == method and r["default"]]
        memory[method] = d[0]["settle_s"] if d else math.nan
    memory["oe+free"] = memory["oe"]
    print("frequency stability ...", flush=True)
    jobs = [(m, v) for v in NOISES.values() for m in ALLAN_METHODS]
    with local_pool(a.workers) as pool:
        runs = list(pool.map(allan_run, *zip(*jobs), [t_allan] * len(jobs)))
    allan = []
    for run in runs:
        for tau, n, dev, bnd in zip(run["taus"], run["periods"], run["adev"], run["bound"]):
            allan.append({"method": run["method"], "noise": run["noise"], "tau_s": float(tau),
                          "tau_periods": n, "adev": float(dev), "bound": float(bnd),
                          "memory_s": memory[run["method"]], "held": run["held"],
                          "amplitude": run["amplitude"]})
        print(f"  {run['method']} at {run['noise']:g}: {run['wall_s']:.0f} s, amplitude "
              f"{run['amplitude']:.3f} x0, held {100 * run['held']:.1f} %", flush=True)
    # a held estimate repeats its last value, which looks perfectly stable:
    # only runs that measured (held at most half the time) are checked
    below = [r for r in allan if r["tau_s"] >= r["memory_s"] and r["adev"] < r["bound"]
             and r["held"] <= 0.5]
    for r in below:
        print(f"BELOW THE BOUND: {r}", file=sys.stderr)
    print(f"\n{'method':>8} {'noise':>6} " + " ".join(f"{n:>8d}" for n in TAU_PERIODS)
          + "  (Allan deviation / bound, at tau in periods)")
    for run in runs:
        print(f"{run['method']:>8} {run['noise']:6.0e} "
              + " ".join(f"{d:8.1e}" for d in run["adev"]))
        print(f"{'bound':>8} {'':6} " + " ".join(f"{b:8.1e}" for b in run["bound"]))
    print(f"\n{'method':>6} {'knob':>8} {'value':>7} {'settle/periods':>15} "
          f"{'w0 std':>9} {'w0 median':>10}")
    for r in speed:
        print(f"{r['method']:>6} {r['knob']:>8} {r['value']:7g} {r['settle_periods']:15.1f} "
              f"{r['w0_std']:9.2e} {r['w0_median']:10.2e}")
    print(f"\n{time.perf_counter() - t0:.0f} s in all")
    if not a.quick:
        write_csv(HERE / "speed_accuracy.csv", speed)
        write_csv(HERE / "allan.csv", allan)
        plot_speed(speed, HERE / "speed_accuracy.png")
        plot_allan(allan, HERE / "allan.png")
        print("wrote benchmarks/speed_accuracy.{csv,png}, benchmarks/allan.{csv,png}")
    return 1 if below else 0


if __name__ == "__main__":
    raise SystemExit(main())
