"""Side-by-side comparison of the estimators in the same loop, same noise.

`compare` runs every estimator the loop supports on the same scenario with
the same seeded noise realisations (seed s draws the same sensor noise for
every method) and summarises each (method, noise level) in one row:

==================  =========================================================
column              meaning
==================  =========================================================
method              estimator name (``--estimator``)
noise               sensor noise standard deviation (y units)
seeds               number of seeds (1 for noise 0: the run is deterministic)
settle1_s<i>        median over seeds of the time after step i until every
                    tracked quantity is within 1 % and stays (inf: never)
settle5_s<i>        the same to 5 %
never1              fraction of (seed, step) pairs that never settle to 1 %
ss_<p>              median over seeds of the worst steady-state error of p
                    over the segments (median over the scenario's steady
                    window at the end of each segment)
ss_<p>_max          the worst seed
resonance           fraction of seeds whose peak |x| / x0 per window stays
                    in the band (linear 0.9-1.1, Duffing 0.8-1.2)
cost_us             median cost per sample of the estimator in µs, timed on
                    the recorded signals of seed 1 (EKF: one predict +
                    update; ARX / modulating: one least-squares solve)
==================  =========================================================

Tracked quantities: the linear loop tracks omega_0 = sqrt(c/m) and d (what
a steady harmonic identifies, Section 5.1, and what the controller uses);
m and c are reported in ``ss_m``, ``ss_c``. The Duffing loop tracks a2, a3.
Everything is computed on the values the controller uses (``*_f``).

`delta_obs_study` compares observer rates the same way: it simulates the
linear loop once per delta_obs and reports the observer's error after the
steps (`observer_merit`) next to the estimates' settling. It lives here, not
in `rtcontrol.tuning`: observer design builds systems, studies run loops.
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass

import numpy as np

from ._validation import check_noise
from .analysis import peak_ratio, relative_error, settling_time, steady_state_error
from .registry import LOOPS, loop_kind
from .tuning import velocity_noise_gain

__all__ = ["ComparisonResult", "compare", "delta_obs_study", "estimator_cost",
           "observer_merit", "run_metrics"]



def run_metrics(result, tracked, reported, band) -> dict:
    """Figures of merit of one run (see the module docstring)."""
    sc, t = result.scenario, result.t
    segs = result.segments()
    errs = {q: relative_error(result.quantity(q, "_f"), result.quantity(q, ""))
            for q in set(tracked) | set(reported)}
    worst = np.fmax.reduce([errs[q] for q in tracked])
    out = {}
    for tol, key in ((0.01, "settle1"), (0.05, "settle5")):
        out[key] = [settling_time(t, worst, a, b, tol) for a, b in segs[1:]]
    out["ss"] = {q: max(steady_state_error(t, errs[q], b, sc.steady_window)
                        for a, b in segs) for q in reported}
    ratios = peak_ratio(result["x"], sc.amplitude, sc.peak_window)
    out["resonance"] = bool(ratios.min() >= band[0] and ratios.max() <= band[1])
    return out


def estimator_cost(model: str, method: str, result, n: int = 200) -> float:
    """Median cost in µs of one estimator sample on the run's signals."""
    from .estimators.arx import _physical_estimate
    from .estimators.modulating import _estimate, modulating_plan
    from .models import duffing_model

    sc, y, u = result.scenario, result["y"], result["u"]
    times = []
    if method == "arx":
        from .estimators import window_rows
        L = window_rows(sc.r, sc.tau) + 2
        for k in range(L, min(L + n, y.size)):
            t0 = time.perf_counter()
            _physical_estimate(y[k - L:k], u[k - L:k], sc.r, sc.dt, sc.conversion)
            times.append(time.perf_counter() - t0)
    elif method == "oe":
        from .estimators.output_error import OESettings, oe_update
        st = OESettings.from_scenario(sc)
        x, args = st.initial_state(), st.args()
        for k in range(min(st.window + n, y.size)):
            t0 = time.perf_counter()
            x = oe_update(x, y[k], u[k], *args)
            if k >= st.window:  # full windows only
                times.append(time.perf_counter() - t0)
    elif method == "modulating":
        plan = modulating_plan(duffing_model(sc.D, sc.eps), sc.dt,
                               **sc.estimator_settings)
        L = plan.window
        for k in range(L, min(L + n, y.size)):
            t0 = time.perf_counter()
            _estimate(y[k - L:k], u[k - L:k], plan)
            times.append(time.perf_counter() - t0)
    else:
        from . import loops
        builder = loops.linear_ekf if model == "linear" else loops.duffing_ekf
        block, x = builder(sc, result.noise)
        for k in range(min(n, y.size)):
            t0 = time.perf_counter()
            x = block.updfcn(0.0, x, np.array([y[k], u[k]]), block.params)
            times.append(time.perf_counter() - t0)
    return 1e6 * float(np.median(times))


@dataclass
class ComparisonResult:
    """Rows of `compare` plus one result per method (seed 1, last noise level).

    `tracked`: the quantities whose settling is measured; `reported`: those
    with steady-state columns (``'w0'`` is sqrt(c/m)).
    """

    model: str
    rows: list
    examples: dict

    @property
    def tracked(self) -> tuple:
        return LOOPS[self.model].tracked

    @property
    def reported(self) -> tuple:
        return LOOPS[self.model].reported

    def columns(self) -> list:
        return list(self.rows[0]) if self.rows else []

    def to_csv(self, path) -> None:
        """Write the rows; floats as repr, inf for never."""
        import csv
        with open(path, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(self.columns())
            for row in self.rows:
                w.writerow([repr(v) if isinstance(v, float) else v
                            for v in row.values()])

    def table(self) -> str:
        """The rows as aligned text."""
        cols = self.columns()
        text = [[f"{v:.3g}" if isinstance(v, float) else str(v) for v in r.values()]
                for r in self.rows]
        widths = [max(len(c), *(len(r[i]) for r in text)) for i, c in enumerate(cols)]
        fmt = "  ".join(f"{{:>{w}}}" for w in widths)
        return "\n".join([fmt.format(*cols)] + [fmt.format(*r) for r in text])

    def plot(self):
        """Estimates of every method over time, and error versus noise."""
        from .plotting import plot_comparison
        return plot_comparison(self)


def _simulate(scenario, method, noise, seed):
    """One run, through `rtcontrol.fast.simulate_run` (the fast engine where
    it applies: the same results)."""
    from .fast import simulate_run
    return simulate_run(scenario, estimator=method, noise=noise, seed=seed,
                        progress=False)


def _progress(i: int, n: int, label: str, stream) -> None:
    bar = "#" * int(round(30 * i / n))
    stream.write(f"\rcomparing [{bar:<30}] {i}/{n} {label:<24}")
    if i == n:
        stream.write("\n")
    stream.flush()


def compare(model: str = "linear", *, noises=(0.0,), seeds: int = 5,
            scenario=None, methods=None, progress: bool | None = None
            ) -> ComparisonResult:
    """Compare every estimator of `model`'s loop under the same noise.

    Parameters
    ----------
    model : {'linear', 'duffing'}
    noises : sequence of float
        Sensor noise standard deviations (y units).
    seeds : int
        Seeds 1 ... seeds for every noise level > 0 (noise 0 runs once).
    scenario : LinearScenario or DuffingScenario, optional
        Default: the paper's table.
    methods : sequence of str, optional
        Default: every estimator the loop supports.
    progress : bool, optional
        Progress bar on stderr (default: if stderr is a terminal).

    Returns
    -------
    ComparisonResult
    """
    kind = loop_kind(model)
    supported, tracked, reported = kind.estimators, kind.tracked, kind.reported
    band = kind.peak_band
    scenario = kind.scenario_class() if scenario is None else scenario
    methods = tuple(supported if methods is None else methods)
    for m in methods:
        if m not in supported:
            raise ValueError(f"method must be one of {', '.join(supported)}; got {m!r}")
    if int(seeds) < 1:
        raise ValueError(f"seeds must be an integer >= 1; got seeds={seeds!r}")
    for s in noises:
        check_noise(s)
    stream = sys.stderr
    show = stream.isatty() if progress is None else progress
    plan = [(m, s, seed) for m in methods for s in noises
            for seed in (range(1, int(seeds) + 1) if s > 0 else (1,))]
    runs: dict = {}
    examples = {}
    for i, (m, s, seed) in enumerate(plan):
        res = _simulate(scenario, m, s, seed)
        runs.setdefault((m, s), []).append(run_metrics(res, tracked, reported, band))
        if seed == 1 and s == noises[-1]:
            examples[m] = res
            runs[(m, s, "cost")] = estimator_cost(model, m, res)
        if show:
            _progress(i + 1, len(plan), f"{m} noise={s:g} seed={seed}", stream)
    rows = []
    for m in methods:
        for s in noises:
            ms = runs[(m, s)]
            row = {"method": m, "noise": float(s), "seeds": len(ms)}
            n_steps = len(ms[0]["settle1"])
            for key in ("settle1", "settle5"):
                for i in range(n_steps):
                    row[f"{key}_s{i + 1}"] = float(np.median([r[key][i] for r in ms]))
            row["never1"] = float(np.mean([np.isinf(r["settle1"]) for r in ms]))
            for q in reported:
                vals = [r["ss"][q] for r in ms]
                row[f"ss_{q}"] = float(np.median(vals))
                row[f"ss_{q}_max"] = float(np.max(vals))
            row["resonance"] = float(np.mean([r["resonance"] for r in ms]))
            row["cost_us"] = float(runs.get((m, noises[-1], "cost"), math.nan))
            rows.append(row)
    return ComparisonResult(model, rows, examples)


def observer_merit(result, duration: float) -> dict:
    """Peak and RMS position error of the observed state after each step.

    Relative to the amplitude: max and RMS of |xhat - x| / x0 over the first
    `duration` after each parameter step (all steps pooled).
    """
    t, err = result.t, np.abs(result["xhat"] - result["x"]) / result.scenario.amplitude
    sel = np.zeros(t.size, bool)
    for t_step in result.scenario.schedule.step_times:
        sel |= (t >= t_step) & (t < t_step + duration)
    rms = float(np.sqrt(np.mean(err[sel] ** 2)))
    return {"peak": float(err[sel].max()), "rms": rms}


def delta_obs_study(scenario, rates, *, duration: float | None = None,
                    progress: bool = False) -> list:
    """Figures of merit of the linear loop as delta_obs sweeps (computed).

    For each rate: the loop is simulated with ``delta_obs=rate`` (noise-free)
    and reports the observer's peak / RMS position error after the steps
    (`observer_merit`, over `duration`, default 0.5 ms), the raw estimates'
    slowest 1 % settling, the steady-state errors of the used estimates, the
    H2 noise gain y -> vhat at the initial true parameters and the peak
    amplitude ratio.

    Returns
    -------
    list of dict
    """
    duration = 5e-4 if duration is None else duration
    rows = []
    for i, rate in enumerate(rates):
        res = _simulate(scenario.replace(delta_obs=float(rate)), "arx", 0.0, None)
        merit = observer_merit(res, duration)
        ss = res.steady_state_errors(None, "_f")
        rows.append({
            "delta_obs": float(rate),
            "peak_x_error": merit["peak"],
            "rms_x_error": merit["rms"],
            "settle_hat": max(res.settling_times(0.01, "_hat")),
            "ss_error": max(max(e.values()) for e in ss),
            "noise_gain": velocity_noise_gain(scenario.m, scenario.d, scenario.c,
                                              [-float(rate)] * 2, scenario.dt),
            "peak_ratio": float(res.peak_ratios().max()),
        })
        if progress:
            print(f"delta_obs {rate:10.4g}: peak |xhat - x| / x0 "
                  f"{merit['peak']:.3g}", flush=True)
    return rows
