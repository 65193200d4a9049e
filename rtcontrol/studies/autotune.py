"""Auto-tuning of the loop's settings over noise seeds (paper Section 6).

Section 6 ends on the open problem of the many tuning parameters
("measurement time, controller update time, parameters of the low-pass
filter, fading memory, observer dynamics"). `autotune` searches a box of
such settings for the fastest settling after the scenario's steps, subject
to the steady-state errors of the default settings and the resonance band,
judging each candidate over several noise seeds, on the executor of
`rtcontrol.sweep`.

The problem (`TuneProblem`): a candidate's figures are medians over the
tuning seeds of `rtcontrol.studies.sweeps.sweep_metrics`; its settling time is the
slowest step's (`objective`, 'settle1' or 'settle5'; never settled counts
as the longest segment, `cap`), its error the largest ratio of
``ss_<q>`` to the same figure of the default settings over the tracked
quantities (1: as good as the default). A candidate is feasible if that
ratio is at most 1 + `slack` (or within the bounds given as `constraints`) and its resonance
share at least the default's. The optimiser minimises

    settle / cap + 10 (sum of the relative constraint violations),

which orders every feasible candidate before every infeasible one.

The optimiser is optuna's TPE sampler (``method='tpe'``, ``pip install
'rtcontrol[tune]'``), asked for a batch of candidates at a time so that the
executor runs them in parallel, the default settings its first trial. Chosen
by measurement against scipy's `differential_evolution` (``method='de'``:
integer knobs through `integrality`, the default in the first population,
each population one batch through ``workers=``), CMA-ES and Latin-hypercube
random search (``method='random'``) at the same budget
(``benchmarks/bench_autotune.py``, docs/sweeps.md, "Sweeps and auto-tuning"): on the
linear problem at 60 dB, 100 candidates, 5 optimiser seeds, TPE beat the
default settings on the tuning seeds every time (median best cost 0.098,
the default 0.117), DE once (median 0.117: the default); TPE's best also
settled faster than the default on the report seeds in 3 of 5.

The result: the best feasible settings, the Pareto front of settling time
against the error ratio over every candidate evaluated, and the default,
the best and the front re-run on separate report seeds.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time

import numpy as np

from ..io import atomic_write
from .._validation import check_seeds
from ..reporter import show_progress
from ..loops.registry import LOOPS, loop_kind
from ..blocks.observers import RATE_PRECEDENCE, overridden_by
from .sweeps import _field_kinds, aligned, local_pool, sweep, sweep_metrics

__all__ = ["DEFAULT_KNOBS", "TuneProblem", "TuneResult", "autotune", "check_knobs",
           "pareto_front"]

#: Section 6's knobs per loop (`rtcontrol.loops.registry.LoopKind.default_knobs`),
#: with ranges around the paper's values: window / memory, update interval,
#: low-pass cut-off and order, observer rate (linear: ``obs_ratio``,
#: delta_obs = obs_ratio * omega_0). The PLL baseline (``estimator='pll'``)
#: has its own: loop speed, lock-in cut-off and sections (`rtcontrol.blocks.pll`).
DEFAULT_KNOBS = {"linear": LOOPS["linear"].default_knobs("oe"),
                 "duffing": LOOPS["duffing"].default_knobs(),
                 "twomass": LOOPS["twomass"].default_knobs(),
                 "pll": LOOPS["linear"].default_knobs("pll")}
PENALTY = 10.0


def pareto_front(points, x: str = "settle", y: str = "error") -> list:
    """The candidates no other beats in both `x` and `y` (smaller is better),
    sorted by `x`."""
    pts = sorted(points, key=lambda p: (p[x], p[y]))
    front, best = [], math.inf
    for p in pts:
        if p[y] < best:
            front.append(p)
            best = p[y]
    return front


def check_knobs(scenario, knobs) -> dict:
    """Check `knobs` (``{name: (low, high)}``) against `scenario`; return the
    type of every setting of the scenario.

    Raises
    ------
    ValueError
        If a knob is no number setting of the scenario, its box is not two
        numbers low < high or holds an invalid setting, or it cannot act: it
        follows another setting (None), or another overrides it (the
        observer's rate settings, `rtcontrol.blocks.observers.RATE_PRECEDENCE`).
    """
    if not knobs:
        raise ValueError("knobs must name at least one setting")
    kinds = _field_kinds(type(scenario))
    for k in knobs:
        if k not in kinds:
            raise ValueError(f"unknown knob {k!r}; settings of "
                             f"{type(scenario).__name__} are {', '.join(kinds)}")
        if kinds[k] not in (int, float):
            raise ValueError(f"knob {k} must be a number setting (int or float); "
                             f"{k} is {kinds[k].__name__}")
        box = tuple(knobs[k])
        if not (len(box) == 2 and all(isinstance(v, (int, float)) and
                                      math.isfinite(v) for v in box)
                and box[1] > box[0]):
            raise ValueError(f"knob {k} needs two numbers low < high; got "
                             f"{k}={knobs[k]!r}")
        over = overridden_by(k, scenario)
        if over:
            name, value = over[0]
            raise ValueError(
                f"knob {k} cannot act: {name}={value!r} overrides it (the "
                f"observer's rate is the first of {', '.join(RATE_PRECEDENCE)} "
                f"that is set); tune {name}, or set {name}=none")
        if getattr(scenario, k) is None:
            raise ValueError(
                f"knob {k} is None in the base scenario (it follows another "
                f"setting); give it a value with replace({k}=...) or tune "
                "what it follows")
        for v in box:  # both ends are valid settings before the search
            scenario.replace(**{k: int(round(v)) if kinds[k] is int else float(v)})
    return kinds


@dataclasses.dataclass
class TuneProblem:
    """Candidates -> figures over seeds, on an executor (module docstring).

    Parameters
    ----------
    scenario : LinearScenario or DuffingScenario
        The base (the default settings are its values of the knobs).
    knobs : dict
        ``{name: (low, high)}``; settings typed int are searched as integers.
    noise : float
    seeds : sequence of int
    estimator : str, optional
    objective : {'settle1', 'settle5'}
    constraints : dict, optional
        ``{'ss_<q>': bound}`` replacing the default's figure as the bound of
        that error, and ``'resonance'``: the least resonance share.
    slack : float
        Relative margin on the default's errors (0.05: a candidate 5 % worse
        than the default in the median over seeds still counts as no worse).
        Measured: the default's median over seeds 1-5 and over 6-10 differ
        by 2 % in d and 18 % in omega_0 (linear, 60 dB, ``t_sim`` 36 ms).
    steady : float, optional
        Steady-state window (s or time units; default: a fifth of the
        shortest segment, e.g. 1.8 ms of Table 1 at ``t_sim`` = 36 ms,
        where the scenario's own 0.1 ms window, 28 samples, leaves the
        median over 5 seeds of a 60 dB error scattering by tens of %).
    executor, workers
        As in `rtcontrol.sweep`.
    """

    scenario: object
    knobs: dict
    noise: float = 0.0
    seeds: tuple = (1, 2, 3, 4, 5)
    estimator: str | None = None
    objective: str = "settle1"
    constraints: dict | None = None
    slack: float = 0.05
    steady: float | None = None
    executor: object = None
    workers: int | None = None
    progress: bool = False

    def __post_init__(self):
        kind = loop_kind(self.scenario)
        self.kind = kind
        self.estimator = kind.default if self.estimator is None else self.estimator
        if self.objective not in ("settle1", "settle5"):
            raise ValueError("objective must be 'settle1' or 'settle5'; "
                             f"got objective={self.objective!r}")
        kinds = check_knobs(self.scenario, self.knobs)
        self.names = list(self.knobs)
        self.integer = np.array([kinds[k] is int for k in self.names])
        self.bounds = [tuple(float(v) for v in self.knobs[k]) for k in self.names]
        self.seeds = tuple(check_seeds(self.seeds))
        segs = np.diff([0.0, *self.scenario.schedule.step_times, self.scenario.t_sim])
        self.cap = float(max(segs))
        if self.steady is None:
            self.steady = float(min(segs)) / 5
        if not (self.steady >= 2 * self.scenario.dt and self.steady <= min(segs)):
            raise ValueError(f"steady must be in [2 dt, the shortest segment] = "
                             f"[{2 * self.scenario.dt:g}, {min(segs):g}]; got "
                             f"steady={self.steady!r}")
        known = {f"ss_{q}" for q in self.kind.reported} | {"resonance"}
        for k in (self.constraints or {}):
            if k not in known:
                raise ValueError(f"unknown constraint {k!r}; constraints are "
                                 f"{', '.join(sorted(known))}")
        if not self.slack >= 0:
            raise ValueError(f"slack must be >= 0; got slack={self.slack!r}")
        self.history: list = []
        self._seen: dict = {}
        self.bound: dict = {}
        self.reference = self._figures([self.default_x()], self.seeds)[0]
        for q in self.kind.tracked:
            self.bound[f"ss_{q}"] = (1 + self.slack) * float(self.reference[f"ss_{q}"])
        self.bound["resonance"] = float(self.reference["resonance"])
        self.bound.update(self.constraints or {})
        fig = self.score(dict(self.reference))
        self._seen[self._key(self.default_x())] = fig
        self.history.append(fig)

    def _key(self, x) -> tuple:
        return tuple(sorted(self.settings(x).items()))

    def default_x(self) -> np.ndarray:
        """The base scenario's values of the knobs, clipped to the box."""
        x = []
        for k, (lo, hi) in zip(self.names, self.bounds):
            v = getattr(self.scenario, k)
            x.append(min(max(float(lo if v is None else v), lo), hi))
        return np.array(x)

    def settings(self, x) -> dict:
        """Scenario settings of a point of the box."""
        return {k: int(round(v)) if i else float(v)
                for k, v, i in zip(self.names, np.asarray(x, float), self.integer)}

    def _figures(self, xs, seeds) -> list:
        points = [self.settings(x) for x in xs]
        res = sweep(self.scenario, points=points, noises=(self.noise,), seeds=list(seeds),
                    estimator=self.estimator, executor=self.executor,
                    metrics=functools.partial(sweep_metrics, steady=self.steady),
                    workers=self.workers, progress=self.progress)
        per = len(seeds) if self.noise > 0 else 1
        out = []
        for i, p in enumerate(points):
            rows = res.rows[i * per:(i + 1) * per]
            fig = dict(p)
            for key in (self.objective, *(f"ss_{q}" for q in self.kind.reported),
                        "resonance", "held"):
                vals = np.array([r[key] for r in rows], float)
                if key == self.objective:
                    vals = np.minimum(vals, self.cap)
                fig[key] = float(np.median(vals))
            fig["settle"] = fig[self.objective]
            out.append(fig)
        return out

    def score(self, fig: dict) -> dict:
        """Add ``error`` (largest ratio to the default's), ``feasible`` and
        the penalised ``cost`` to a candidate's figures."""
        ratios = [fig[f"ss_{q}"] / max(self.reference[f"ss_{q}"], 1e-300)
                  for q in self.kind.tracked]
        fig["error"] = float(max(ratios))
        viol = sum(max(0.0, fig[k] / max(b, 1e-300) - 1)
                   for k, b in self.bound.items() if k != "resonance")
        viol += max(0.0, self.bound["resonance"] - fig["resonance"])
        figures = [fig["settle"], fig["error"], viol]
        if not all(math.isfinite(v) for v in figures):  # NaN / inf: never feasible
            viol = math.inf
        fig["feasible"] = bool(viol == 0.0)
        fig["cost"] = (fig["settle"] / self.cap + PENALTY * viol if math.isfinite(viol)
                       else 1.0 + 1e6)
        return fig

    def evaluate(self, xs) -> list:
        """Figures of candidates `xs` (one sweep over the new ones and the
        tuning seeds; new ones appended to `history`, the default first)."""
        keys = [self._key(x) for x in xs]
        todo = list({k: x for k, x in zip(keys, xs) if k not in self._seen}.items())
        if todo:
            figs = self._figures([x for _, x in todo], self.seeds)
            for (k, _), f in zip(todo, figs):
                self._seen[k] = self.score(f)
                self.history.append(self._seen[k])
        return [self._seen[k] for k in keys]


@dataclasses.dataclass
class TuneResult:
    """What `autotune` found.

    ``best``: settings of the best feasible candidate (the default if none
    is better); ``default``: the base settings; ``history``: every candidate
    on the tuning seeds (figures as in `TuneProblem.score`); ``front``: its
    Pareto front; ``report``: the default, the best and the front on the
    report seeds (``which`` names them); ``evaluations``, ``wall_s``: the
    cost of the search.
    """

    model: str
    knobs: dict
    best: dict
    default: dict
    history: list
    front: list
    report: list
    bound: dict
    objective: str
    method: str
    evaluations: int
    wall_s: float
    tune_seeds: tuple
    report_seeds: tuple

    def table(self) -> str:
        """The report rows as aligned text."""
        cols = ["which", *self.knobs, "settle", "error", "feasible",
                *(f"ss_{q}" for q in loop_kind(self.model).tracked), "resonance"]
        return aligned(cols, self.report, digits=4)

    def to_csv(self, path) -> None:
        """Every candidate (``set=tune``) and the report rows (``set=report``)."""
        import csv

        cols = ["set", "which", *self.knobs, "settle", "error", "feasible", "cost",
                *(f"ss_{q}" for q in loop_kind(self.model).reported), "resonance", "held"]
        with atomic_write(path, newline="") as f:
            w = csv.writer(f)
            w.writerow(cols)
            for label, rows in (("tune", self.history), ("report", self.report)):
                for r in rows:
                    r = {"set": label, "which": r.get("which", "candidate"), **r}
                    w.writerow([repr(r[c]) if isinstance(r[c], float) else r[c]
                                for c in cols])

    @classmethod
    def from_csv(cls, path, model: str) -> "TuneResult":
        """A result read back from `to_csv` (to plot or tabulate it again;
        ``bound``, ``objective``, ``method``, seeds and cost not recorded)."""
        import csv

        kind = loop_kind(model)
        with open(path, newline="") as f:
            rows = list(csv.DictReader(f))
        meta = {"set", "which", "settle", "error", "feasible", "cost", "resonance",
                "held", *(f"ss_{q}" for q in kind.reported)}
        knobs = [k for k in rows[0] if k not in meta]
        ints = {k for k, t in _field_kinds(kind.scenario_class).items() if t is int}

        def parse(r):
            out = {k: (r[k] if k in ("set", "which") else r[k] == "True"
                       if k == "feasible" else int(r[k]) if k in ints else float(r[k]))
                   for k in r}
            return out

        history = [parse(r) for r in rows if r["set"] == "tune"]
        report = [parse(r) for r in rows if r["set"] == "report"]
        pick = {r["which"]: {k: r[k] for k in knobs} for r in report}
        return cls(model, {k: None for k in knobs}, pick["best"], pick["default"],
                   history, pareto_front(history), report, {}, "settle", "tpe",
                   len(history), math.nan, (), ())

    def plot(self):
        """Settling time against the error ratio: every candidate, the front,
        the default and the best, on the tuning and the report seeds
        (`rtcontrol.plotting.plot_tuning`)."""
        from ..plotting import plot_tuning

        return plot_tuning(self, LOOPS[self.model].time_unit)


def _batch_size(budget: int, n: int) -> int:
    """Candidates per batch: the DE population, 3-15 per knob, about 5
    generations of the budget."""
    return max(3, min(15, budget // (5 * n))) * n


def _tpe(problem, budget: int, seed: int, batch: int, show: bool) -> None:
    """optuna's TPE sampler, asked in batches of `batch` candidates (one
    batch on the executor at a time), the default settings first."""
    import sys

    try:
        import optuna
    except ImportError:
        raise ValueError("method='tpe' needs optuna: pip install 'rtcontrol[tune]' "
                         "(or method='de')") from None
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(sampler=optuna.samplers.TPESampler(seed=seed))
    study.enqueue_trial(problem.settings(problem.default_x()))
    while len(problem.history) < budget:
        trials = [study.ask() for _ in range(min(batch, budget - len(problem.history)))]
        xs = [np.array([tr.suggest_int(k, int(lo), int(hi)) if integer
                        else tr.suggest_float(k, lo, hi)
                        for k, (lo, hi), integer in zip(problem.names, problem.bounds,
                                                        problem.integer)], float)
              for tr in trials]
        for tr, fig in zip(trials, problem.evaluate(xs)):
            study.tell(tr, fig["cost"])
        if show:
            best = min(p["cost"] for p in problem.history)
            sys.stderr.write(f"autotune: {len(problem.history)} candidates, "
                             f"best cost {best:.4g}\n")
        if len(study.trials) >= 3 * budget:  # only repeats proposed (integer box)
            break


def autotune(scenario, knobs=None, *, objective: str = "settle1", constraints=None,
             noise: float = 0.0, seeds=range(1, 6), report_seeds=range(6, 11),
             budget: int = 60, estimator: str | None = None, method: str = "tpe",
             slack: float = 0.05, steady: float | None = None,
             executor=None, workers: int | None = None, seed: int = 0,
             progress: bool | None = None) -> TuneResult:
    """Tune a loop's settings for the fastest settling (module docstring).

    Parameters
    ----------
    scenario : LinearScenario or DuffingScenario
        The base: its values of the knobs are the default compared against.
    knobs : dict, optional
        ``{name: (low, high)}`` (default `DEFAULT_KNOBS` of the loop).
    objective : {'settle1', 'settle5'}
        Settling to 1 % or 5 % (slowest step, median over seeds).
    constraints : dict, optional
        Bounds replacing the default's figures (`TuneProblem`).
    slack, steady : float
        As in `TuneProblem`.
    noise : float
        Sensor noise standard deviation (y units).
    seeds, report_seeds : sequences of int
        Seeds the search judges candidates on, and the separate seeds of the
        report.
    budget : int
        Number of candidates evaluated (each over all `seeds`).
    estimator : str, optional
    method : {'tpe', 'de', 'random'}
        optuna's TPE (needs optuna), scipy's differential evolution, or
        Latin-hypercube random search.
    executor, workers
        As in `rtcontrol.sweep`: a local pool of `workers` by default.
    seed : int
        Seed of the optimiser.
    progress : bool, optional
        One line per generation on stderr (default: when stderr is a
        terminal).

    Returns
    -------
    TuneResult
    """
    import sys

    from scipy.optimize import differential_evolution
    from scipy.stats import qmc

    kind = loop_kind(scenario).require("tune")
    knobs = kind.default_knobs(estimator) if knobs is None else dict(knobs)
    if method not in ("de", "tpe", "random"):
        raise ValueError(f"method must be 'de', 'tpe' or 'random'; got method={method!r}")
    budget = int(budget)
    if budget < 4:
        raise ValueError(f"budget must be an integer >= 4; got budget={budget!r}")
    if workers is not None and int(workers) < 1:
        raise ValueError(f"workers must be an integer >= 1; got workers={workers!r}")
    seeds = check_seeds(seeds)
    report_seeds = check_seeds(report_seeds, "report_seeds")
    if set(seeds) & set(report_seeds):
        raise ValueError(f"report_seeds must differ from seeds; both hold "
                         f"{sorted(set(seeds) & set(report_seeds))}")
    check_knobs(scenario, knobs)  # before a pool starts
    show = show_progress(progress, sys.stderr)
    t0 = time.perf_counter()
    if executor is None and (workers is None or int(workers) > 1):
        import os
        n = (os.cpu_count() or 1) if workers is None else int(workers)
        with local_pool(n) as pool:
            return autotune(scenario, knobs, objective=objective,
                            constraints=constraints, noise=noise, seeds=seeds,
                            report_seeds=report_seeds, budget=budget,
                            estimator=estimator, method=method, slack=slack,
                            steady=steady, executor=pool,
                            seed=seed, progress=progress)
    problem = TuneProblem(scenario, knobs, noise=noise, seeds=tuple(seeds),
                          estimator=estimator, objective=objective,
                          constraints=constraints, slack=slack, steady=steady,
                          executor=executor,
                          workers=1 if executor is None else None)
    n = len(problem.names)
    x_default = problem.default_x()
    if method == "tpe":
        _tpe(problem, budget, seed, _batch_size(budget, n), show)
    elif method == "random":
        unit = qmc.LatinHypercube(d=n, seed=seed).random(budget - 1)
        lo, hi = np.array(problem.bounds).T
        problem.evaluate(list(lo + unit * (hi - lo)))
    else:
        popsize = _batch_size(budget, n) // n
        generations = max(1, budget // (popsize * n))
        cache: dict = {}

        def batch(fn, xs):
            xs = [np.asarray(x, float) for x in xs]
            for x, fig in zip(xs, problem.evaluate(xs)):
                cache[tuple(x)] = fig["cost"]
            if show:
                best = min(p["cost"] for p in problem.history)
                sys.stderr.write(f"autotune: {len(problem.history)} candidates, "
                                 f"best cost {best:.4g}\n")
            return [fn(x) for x in xs]

        differential_evolution(
            lambda x: cache[tuple(np.asarray(x, float))], problem.bounds,
            integrality=problem.integer, popsize=popsize, maxiter=generations - 1,
            polish=False, updating="deferred", workers=batch, x0=x_default,
            rng=seed, tol=0.0, init="latinhypercube")
    history = problem.history
    default = problem.settings(x_default)
    feasible = [p for p in history if p["feasible"]]
    best_fig = min(feasible or history, key=lambda p: p["cost"])
    best = {k: best_fig[k] for k in problem.names}
    front = pareto_front(history)
    # the default, the best and the front on the report seeds
    which = [("default", default), ("best", best)]
    which += [(f"front{i + 1}", {k: p[k] for k in problem.names})
              for i, p in enumerate(front)]
    report_problem = dataclasses.replace(problem, seeds=tuple(report_seeds))
    report = []
    xs = [np.array([s[k] for k in problem.names], float) for _, s in which]
    for (label, _), fig in zip(which, report_problem.evaluate(xs)):
        report.append({**fig, "which": label})
    return TuneResult(kind.name, knobs, best, default, history, front, report,
                      problem.bound, objective, method, len(history),
                      time.perf_counter() - t0, tuple(seeds), tuple(report_seeds))
