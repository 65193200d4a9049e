"""Side-by-side comparison of the estimators in the same loop, same noise.

`compare` runs every estimator the loop supports on the same scenario with
the same seeded noise realisations (seed s draws the same sensor noise for
every method) and summarises each (method, noise level) in one row:

==================  =========================================================
column              meaning
==================  =========================================================
method              estimator name (``--estimator``); ``<estimator>+free``
                    with the observer-free drive (``observer='none'``)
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
in `rtcontrol.design.observer_tuning`: observer design builds systems, studies run loops.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from ..io import atomic_write
from .._validation import MAX_SEEDS, check_integer, check_noise
from .metrics import estimator_cost, observer_merit, run_metrics  # noqa: F401
from ..loops.assembly import loop_parts
from ..loops.registry import LOOPS, loop_kind
from .sweeps import aligned, sweep
from ..design.observer_tuning import velocity_noise_gain

__all__ = ["ComparisonResult", "compare", "delta_obs_study", "estimator_cost",
           "observer_merit", "run_metrics"]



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

    @property
    def segment_note(self) -> str:
        """The shortest constant-parameter segment of the runs, in words."""
        if not self.examples:
            return "t_sim / the number of steps"
        segs = next(iter(self.examples.values())).segments()
        unit, scale = LOOPS[self.model].time_unit
        shortest = min(b - a for a, b in segs)
        return f"{scale * shortest:.3g} {unit}".rstrip() + " the shortest"

    def unsettled(self) -> list:
        """One line per method and noise whose estimates never settled to 1 %
        within a segment for some (seed, step) pair: the segments are too
        short for that method at this t_sim (or it fails there)."""
        return [f"{r['method']} at noise {r['noise']:g} did not settle to 1 % within a "
                f"segment in {100 * r['never1']:.0f} % of the steps: its segments "
                f"({self.segment_note}) may be too short for it; raise t_sim"
                for r in self.rows if r.get("never1", 0) > 0]

    def to_csv(self, path) -> None:
        """Write the rows; floats as repr, inf for never."""
        import csv
        with atomic_write(path, newline="") as f:
            w = csv.writer(f)
            w.writerow(self.columns())
            for row in self.rows:
                w.writerow([repr(v) if isinstance(v, float) else v
                            for v in row.values()])

    def table(self) -> str:
        """The rows as aligned text."""
        return aligned(self.columns(), self.rows)

    def plot(self):
        """Estimates of every method over time, and error versus noise."""
        from ..plotting import plot_comparison
        return plot_comparison(self)


def compare(model: str = "linear", *, noises=(0.0,), seeds: int = 5,
            scenario=None, methods=None, progress: bool | None = None,
            workers: int = 1, executor=None) -> ComparisonResult:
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
        Default: every estimator the loop supports, then its variants
        (`rtcontrol.loops.registry.LoopKind.methods`: the linear loop adds
        ``'oe+free'``, the observer-free drive; any ``'<estimator>+free'``
        but ``'pll+free'`` may be asked for).
    progress : bool, optional
        Progress bar on stderr (default: if stderr is a terminal).
    workers, executor
        Where the runs go (`rtcontrol.sweep`; default: this process).

    Returns
    -------
    ComparisonResult
    """
    kind = loop_kind(model).require("compare")
    reported = kind.reported
    scenario = kind.scenario_class() if scenario is None else scenario
    if methods is None:  # the loop's methods that run on this scenario
        methods = [m for m in kind.methods if _runs(kind, m, scenario)]
    setups = {m: kind.method_setup(m) for m in methods}
    # rows say what ran: on an observer-free scenario every estimator is '+free'
    labels = {m: _label(m, est, st, scenario) for m, (est, st) in setups.items()}
    seen, kept = set(), []
    for m in methods:  # one row per label ('oe' and 'oe+free' alike when free)
        if labels[m] not in seen:
            seen.add(labels[m])
            kept.append(m)
    methods = kept
    seeds = check_integer("seeds", seeds, 1, MAX_SEEDS, "seeds per study")
    for s in noises:
        check_noise(s)
    last = float(noises[-1])
    # every point names the settings any method changes (the observer where
    # the loop has a choice): the rows of the sweep share their columns
    names = dict.fromkeys([*(["observer"] if hasattr(scenario, "observer") else []),
                           *(k for m in methods for k in setups[m][1])])
    points = []
    for m in methods:
        est, settings = setups[m]
        extra = {k: settings.get(k, getattr(scenario, k)) for k in names}
        points += [{"estimator": est, **extra, "noise": float(v)} for v in noises]
    per = {float(v): int(seeds) if v > 0 or scenario.random_faults else 1
           for v in noises}
    starts, i = [], 0
    for m in methods:  # the row index of seed 1 of each (method, noise)
        for v in noises:
            starts.append((m, float(v), i))
            i += per[float(v)]
    keep = {i for m, v, i in starts if v == last}
    table = sweep(model, points=points, seeds=int(seeds), scenario=scenario,
                  workers=workers, executor=executor, keep=keep.__contains__,
                  progress=progress)
    examples = {labels[m]: table.examples[i] for m, v, i in starts if v == last}
    est_of = {labels[m]: setups[m][0] for m in methods}
    cost = {m: estimator_cost(model, est_of[m], res) for m, res in examples.items()}
    rows = []
    for m, v, i in starts:
        ms = table.rows[i:i + per[v]]
        row = {"method": labels[m], "noise": v, "seeds": len(ms)}
        n_steps = sum(1 for k in ms[0] if k.startswith("settle1_s"))
        for key in ("settle1", "settle5"):
            for j in range(n_steps):
                row[f"{key}_s{j + 1}"] = float(np.median([r[f"{key}_s{j + 1}"]
                                                          for r in ms]))
        row["never1"] = float(np.mean([np.isinf(r[f"settle1_s{j + 1}"])
                                       for r in ms for j in range(n_steps)]))
        for q in reported:
            vals = [r[f"ss_{q}"] for r in ms]
            row[f"ss_{q}"] = float(np.median(vals))
            row[f"ss_{q}_max"] = float(np.max(vals))
        row["resonance"] = float(np.mean([r["resonance"] for r in ms]))
        row["cost_us"] = float(cost.get(labels[m], math.nan))
        rows.append(row)
    return ComparisonResult(model, rows, examples)


def _runs(kind, method: str, scenario) -> bool:
    """Whether a default method runs on `scenario`: its loop's blocks take
    the scenario with the method's settings (the PLL refuses an
    observer-free scenario, it has its own oscillator; the observer-free
    variant an identifiability excitation, it needs ``aux='none'``)."""
    est, settings = kind.method_setup(method)
    try:
        loop_parts(scenario.replace(**settings) if settings else scenario, est)
    except ValueError:
        return False
    return True


def _label(method: str, est: str, settings: dict, scenario) -> str:
    """The row's name: ``'<estimator>+free'`` wherever the drive is
    observer-free (the method's variant, or the scenario's ``observer``)."""
    free = settings.get("observer") == "none" or getattr(scenario, "observer", None) == "none"
    return f"{est}+free" if free and est in loop_kind(scenario).free else method


def delta_obs_study(scenario, rates, *, duration: float | None = None,
                    progress: bool = False, workers: int = 1, executor=None) -> list:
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
    table = sweep(scenario, {"delta_obs": [float(r) for r in rates]}, estimator="arx",
                  metrics=functools.partial(_delta_obs_metrics, duration=duration),
                  workers=workers, executor=executor, progress=progress)
    return [{k: r[k] for k in _DELTA_OBS_COLUMNS} for r in table.rows]


_DELTA_OBS_COLUMNS = ("delta_obs", "peak_x_error", "rms_x_error", "settle_hat",
                      "ss_error", "noise_gain", "peak_ratio")


def _delta_obs_metrics(res, duration: float) -> dict:
    """One row of `delta_obs_study`."""
    sc = res.scenario
    merit = observer_merit(res, duration)
    ss = res.steady_state_errors(None, "_f")
    return {
        "peak_x_error": merit["peak"],
        "rms_x_error": merit["rms"],
        "settle_hat": max(res.settling_times(0.01, "_hat")),
        "ss_error": max(max(e.values()) for e in ss),
        "noise_gain": velocity_noise_gain(sc.m, sc.d, sc.c, [-float(sc.delta_obs)] * 2,
                                          sc.dt),
        "peak_ratio": float(res.peak_ratios().max()),
    }
