"""Sweeps and Monte Carlo runs on any executor (paper Section 6).

`sweep` runs a loop over a grid of scenario settings (or a list of points,
or random samples of a box), noise levels and seeds, and returns a tidy
table: one row per (point, estimator, noise, seed), the settings as columns,
then the figures of merit of `rtcontrol.studies.metrics.run_metrics`:

==================  =========================================================
column              meaning
==================  =========================================================
<setting> ...       the point's scenario settings (grid order)
estimator           estimator name
noise, seed         sensor noise standard deviation (y units) and its seed
settle1_s<i>        time after step i until every tracked quantity is within
                    1 % and stays (inf: never); ``settle5_s<i>`` to 5 %
settle1, settle5    the slowest step
ss_<p>              worst over the segments of the median relative error of
                    the used estimate of p over the steady window at the end
                    of each segment
resonance           1 if the peak |x| / x0 of every window stays in the
                    loop's band (linear 0.9-1.1, Duffing 0.8-1.2), else 0
held                share of samples whose estimate the safety logic held
wall_s, cost_us     timing: wall time of the run, and per sample in µs
==================  =========================================================

Every row is an independent task whose noise is drawn from its own seed, so
the table does not depend on the executor or the number of workers (the
timing columns `TIMING` aside). Executors: none or ``workers=1`` runs in
this process; ``workers=N`` a local process pool; any
`concurrent.futures.Executor`, e.g. ``dask.distributed.Client(address)
.get_executor()`` for a cluster (``pip install rtcontrol[dask]``).

With ``out=FILE`` the rows are appended as they arrive (CSV; Parquet for a
``.parquet`` name, with pyarrow), and a sweep restarted on the same file
skips every row already in it: a killed sweep loses only the rows that were
running.
"""

from __future__ import annotations

import concurrent.futures as cf
import csv
import dataclasses
import importlib.util
import itertools
import json
import math
import os
import sys
import time
import typing

import numpy as np

from ..reporter import show_progress
from ..io import atomic_write
from .._validation import check_integer, check_noise, check_seeds
from .metrics import run_metrics
from ..loops.registry import loop_kind

__all__ = ["AXES", "TIMING", "SweepResult", "aligned", "local_pool", "random_points", "run_point",
           "sweep", "sweep_metrics"]

#: Columns that depend on the machine and its load, not on the sweep.
TIMING = ("wall_s", "cost_us")
#: Columns of a row's place in the sweep, after its settings.
AXES = ("estimator", "noise", "seed")


def sweep_metrics(result, steady: float | None = None) -> dict:
    """The figures of one run as flat columns (module docstring).

    `steady`: steady-state window in s (default: the scenario's).
    """
    kind = loop_kind(result.scenario)
    # the quantities this run has (a two-mass run tracking one mode has only
    # that mode's): the others' columns read NaN
    tracked = [q for q in kind.tracked if _has(result, q)]
    reported = [q for q in kind.reported if _has(result, q)]
    m = run_metrics(result, tracked, reported, kind.peak_band, steady)
    row = {}
    for key in ("settle1", "settle5"):
        for i, v in enumerate(m[key]):
            row[f"{key}_s{i + 1}"] = float(v)
        row[key] = float(max(m[key])) if m[key] else 0.0
    for q in kind.reported:
        row[f"ss_{q}"] = float(m["ss"][q]) if q in reported else math.nan
    row["resonance"] = float(m["resonance"])
    row["held"] = float(np.mean(np.asarray(result["held"]) > 0.5))
    return row


def _has(result, quantity: str) -> bool:
    """Whether `result` has the tracked `quantity`."""
    try:
        result.quantity(quantity)
    except KeyError:
        return False
    return True


@dataclasses.dataclass(frozen=True)
class _Task:
    """One row's work; picklable, so any executor can run it."""

    index: int
    scenario: typing.Any
    settings: tuple
    estimator: str
    noise: float
    seed: int
    engine: str
    metrics: typing.Any
    keep: bool


def run_point(scenario, settings: dict, *, estimator: str, noise: float, seed: int,
              engine: str = "auto", metrics=None, keep: bool = False):
    """Simulate one row of a sweep and measure it.

    Parameters
    ----------
    scenario : LinearScenario or DuffingScenario
        Base scenario; ``scenario.replace(**settings)`` is run.
    settings : dict
    estimator, noise, seed, engine
        As in `rtcontrol.loops.compiled.simulate_run`.
    metrics : callable, optional
        ``metrics(result) -> dict`` of numbers (default `sweep_metrics`).
    keep : bool
        Also return the `TrackingResult`.

    Returns
    -------
    dict or (dict, TrackingResult)
        The row: settings, estimator, noise, seed, metrics, timing.
    """
    from ..loops.compiled import simulate_run

    sc = scenario.replace(**settings) if settings else scenario
    t0 = time.perf_counter()
    result = simulate_run(sc, estimator=estimator, engine=engine, noise=noise,
                          seed=seed, progress=False)
    wall = time.perf_counter() - t0
    row = dict(settings)
    row.update(estimator=estimator, noise=float(noise), seed=int(seed))
    row.update((metrics or sweep_metrics)(result))
    row.update(wall_s=wall, cost_us=1e6 * wall / max(result.t.size - 1, 1))
    return (row, result) if keep else row


def _end_with_parent(parent: int) -> None:
    """Make this worker end when its parent does, even one killed by SIGKILL
    (which it cannot catch): on Linux the kernel sends SIGTERM at the
    parent's death (``PR_SET_PDEATHSIG``); everywhere a daemon thread checks
    once a second that the parent still lives and ends the worker if not."""
    import signal
    import threading

    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):  # not Linux
        pass
    if os.getppid() != parent:  # died before the line above
        os._exit(1)

    def watch():
        while True:
            time.sleep(1.0)
            if os.getppid() != parent:
                os._exit(1)

    threading.Thread(target=watch, daemon=True, name="rtcontrol-parent-watch").start()


def _worker_start(parent: int) -> None:
    """Initializer of a local pool's workers (`_end_with_parent`,
    `_one_blas_thread`)."""
    _end_with_parent(parent)
    _one_blas_thread()


def _one_blas_thread() -> None:
    """BLAS on one thread in each of a local pool's workers.

    OpenBLAS starts a thread per core in every process; with one worker per
    core they spin against each other. Measured (2 cores, 2 workers, the
    Duffing default at 1e-4, 4 runs): 2.6 s a run alone, 11 s in the pool,
    2.6 s in the pool on one BLAS thread. (Dask's workers set this
    themselves.)
    """
    from threadpoolctl import threadpool_limits

    threadpool_limits(1)


def local_pool(workers: int) -> cf.ProcessPoolExecutor:
    """A process pool of `workers` for `sweep`, BLAS on one thread per worker;
    the workers end with this process, however it ends."""
    return cf.ProcessPoolExecutor(int(workers), initializer=_worker_start,
                                  initargs=(os.getpid(),))


def _run_task(task: _Task):
    out = run_point(task.scenario, dict(task.settings), estimator=task.estimator,
                    noise=task.noise, seed=task.seed, engine=task.engine,
                    metrics=task.metrics, keep=task.keep)
    return task.index, out


# -- points ------------------------------------------------------------------

def _field_kinds(cls, optional: bool = False) -> dict:
    """Setting name -> its type (int, float, tuple, str); with `optional`,
    name -> (type, whether None is allowed)."""
    hints = typing.get_type_hints(cls)
    out = {}
    for f in dataclasses.fields(cls):
        kind = hints[f.name]
        args = typing.get_args(kind)
        base = [a for a in args if a is not type(None)]
        kind1 = base[0] if base else kind
        out[f.name] = (kind1, type(None) in args) if optional else kind1
    return out


def _normalise(cls, name: str, value):
    """`value` of setting `name` as the scenario field's type (a ValueError
    names an unknown setting)."""
    kinds = _field_kinds(cls, optional=True)
    if name not in kinds:
        raise ValueError(f"unknown setting {name!r} of {cls.__name__}; known "
                         f"settings are {', '.join(kinds)}")
    kind, optional = kinds[name]
    if value is None or (optional and isinstance(value, str)
                         and value.lower() == "none"):
        return None
    if kind is tuple:
        if isinstance(value, str):
            value = value.split(",")
        return tuple(float(v) for v in value)
    if kind is int:
        f = float(value)
        if not f.is_integer():
            raise ValueError(f"{name} must be an integer; got {name}={value!r}")
        return int(f)
    if kind is float:
        return float(value)
    return str(value)


def _format(value) -> str:
    """A cell's text: floats exactly (repr), tuples comma-separated."""
    if value is None:
        return "none"
    if isinstance(value, tuple):
        return ",".join(_format(v) for v in value)
    if isinstance(value, (float, np.floating)):
        return repr(float(value))
    return str(value)


def random_points(space: dict, n: int, *, scenario=None, seed: int = 0) -> list:
    """`n` points drawn uniformly from a box of settings (Latin hypercube).

    Parameters
    ----------
    space : dict
        ``{name: (low, high)}``; integer settings of `scenario` are rounded.
    n : int
    scenario : scenario class or instance, optional
        Whose field types apply (default: `LinearScenario`).
    seed : int

    Returns
    -------
    list of dict
    """
    from scipy.stats import qmc

    from ..loops.scenarios import LinearScenario

    cls = type(scenario) if scenario is not None and not isinstance(scenario, type) \
        else (scenario or LinearScenario)
    names = list(space)
    lo = np.array([float(space[k][0]) for k in names])
    hi = np.array([float(space[k][1]) for k in names])
    if not np.all(hi > lo):
        raise ValueError(f"every range of space must have low < high; got {space!r}")
    unit = qmc.LatinHypercube(d=len(names), seed=seed).random(int(n))
    kinds = _field_kinds(cls)
    points = []
    for row in lo + unit * (hi - lo):
        points.append({k: int(round(v)) if kinds.get(k) is int else float(v)
                       for k, v in zip(names, row)})
    return points


#: Largest number of points of a sweep's grid (before noises and seeds).
MAX_POINTS = 100_000


def _points(cls, grid, points) -> list:
    if grid is not None and points is not None:
        raise ValueError("give grid or points, not both")
    if points is None:
        grid = dict(grid or {})
        for name, values in grid.items():
            if isinstance(values, (str, bytes)) or not hasattr(values, "__iter__"):
                raise ValueError(f"grid[{name!r}] must be a sequence of values; "
                                 f"got {values!r}")
        names = list(grid)
        values = [list(itertools.islice(grid[k], MAX_POINTS + 1)) for k in names]
        n = math.prod(len(v) for v in values)
        if n > MAX_POINTS:
            raise ValueError(f"grid must give at most {MAX_POINTS} points; got "
                             + " x ".join(str(len(v)) for v in values))
        points = [dict(zip(names, combo)) for combo in itertools.product(*values)]
    elif len(points) > MAX_POINTS:
        raise ValueError(f"points must be at most {MAX_POINTS}; got {len(points)}")
    out = []
    keys = set(dict(points[0])) if points else set()
    for p in points:
        if set(dict(p)) != keys:
            raise ValueError(f"every point must set the same names; got {sorted(keys)} "
                             f"and {sorted(dict(p))}")
        out.append({k: (str(v) if k == "estimator" else
                        float(v) if k == "noise" else _normalise(cls, k, v))
                    for k, v in dict(p).items()})
    return out


def _seed_list(seeds) -> list:
    return check_seeds(seeds)


# -- the file ----------------------------------------------------------------

class _Store:
    """Rows appended as they arrive; rows already written are read back."""

    def __init__(self, path):
        self.path = None if path is None else os.fspath(path)
        self.parquet = self.path is not None and self.path.endswith(".parquet")
        self.columns = None
        self.rows = []  # parquet: everything written so far
        if self.parquet and importlib.util.find_spec("pyarrow") is None:
            raise ValueError(f"out={self.path!r} (Parquet) needs pyarrow: pip "
                             "install 'rtcontrol[parquet]' (or a .csv name)")

    def identify(self, identity: dict, exists_only: bool = False) -> None:
        """Check that the rows in the file come from a sweep of the same base
        scenario, engine and metrics (kept beside it as ``<out>.sweep.json``;
        an existing file without it is refused), or record them for a new
        file (not with `exists_only`: the checks of the rows come first)."""
        if self.path is None:
            return
        side = self.path + ".sweep.json"
        if os.path.exists(self.path):
            if not os.path.exists(side):
                raise ValueError(
                    f"out={self.path!r} exists without {side} beside it (not a "
                    "sweep's file, or its description was deleted); use another file")
            try:
                with open(side) as f:
                    old = json.load(f)
                if not isinstance(old, dict):
                    raise ValueError("not an object")
            except (ValueError, RecursionError, UnicodeDecodeError) as exc:
                raise ValueError(f"{side} is not a sweep's description (JSON): "
                                 f"{exc}") from None
            diff = [k for k in identity if old.get(k) != identity[k]]
            if diff:
                raise ValueError(
                    f"out={self.path!r} holds rows of another sweep: its "
                    f"{', '.join(diff)} differ ({side}); use another file")
            return
        if not exists_only:
            with open(side, "w") as f:
                json.dump(identity, f, indent=1)

    def read(self) -> list:
        """Rows written by an earlier run (dicts of text or values)."""
        if self.path is None or not os.path.exists(self.path):
            return []
        if self.parquet:
            import pyarrow.parquet as pq
            self.rows = pq.read_table(self.path).to_pylist()
            self.columns = list(self.rows[0]) if self.rows else None
            return list(self.rows)
        try:
            with open(self.path, newline="", encoding="utf-8") as f:
                text = f.read()
            lines = text.splitlines(keepends=True)
            if lines and not lines[-1].endswith("\n"):
                lines.pop()  # a row cut short by a kill
            records = list(csv.reader(lines))
        except (UnicodeDecodeError, csv.Error) as exc:
            raise ValueError(f"out={self.path!r} is not a sweep's CSV ({exc}); use "
                             "another file") from None
        if not records:
            return []
        self.columns = records[0]
        rows = [dict(zip(self.columns, r)) for r in records[1:]
                if len(r) == len(self.columns)]
        self._sound = rows
        return rows

    def repair(self) -> None:
        """Rewrite the rows `read` found sound, so that appending continues
        on a clean line after a row cut short."""
        if self.path is None or self.parquet or self.columns is None:
            return
        with atomic_write(self.path, newline="") as f:
            w = csv.writer(f)
            w.writerow(self.columns)
            for r in self._sound:
                w.writerow([r[c] for c in self.columns])

    def append(self, row: dict) -> None:
        if self.path is None:
            return
        if self.columns is None:
            self.columns = list(row)
            if not self.parquet:
                with open(self.path, "w", newline="") as f:
                    csv.writer(f).writerow(self.columns)
        elif list(row) != self.columns:
            raise ValueError(
                f"out={self.path!r} holds another sweep (columns "
                f"{', '.join(self.columns)}); this one writes {', '.join(row)}")
        if self.parquet:
            import pyarrow as pa
            import pyarrow.parquet as pq
            self.rows.append({k: _format(v) if isinstance(v, tuple) else v
                              for k, v in row.items()})
            with atomic_write(self.path, mode="wb") as f:
                pq.write_table(pa.Table.from_pylist(self.rows), f)
            return
        with open(self.path, "a", newline="") as f:
            csv.writer(f).writerow([_format(row[c]) for c in self.columns])


def _describe(metrics) -> str:
    """A stable name of a metrics function (partials with their keywords)."""
    if metrics is None:
        return "rtcontrol.studies.sweeps.sweep_metrics"
    import functools
    if isinstance(metrics, functools.partial):
        return f"{_describe(metrics.func)}(*{metrics.args!r}, **{metrics.keywords!r})"
    return f"{getattr(metrics, '__module__', '?')}.{getattr(metrics, '__qualname__', repr(metrics))}"


def aligned(columns, rows, digits: int = 3) -> str:
    """`rows` (dicts) as right-aligned text under `columns`, floats to
    `digits` significant digits: the tables of sweep, compare and autotune."""
    text = [[f"{r[c]:.{digits}g}" if isinstance(r[c], float) else _format(r[c])
             for c in columns] for r in rows]
    widths = [max(len(c), *(len(t[i]) for t in text)) for i, c in enumerate(columns)]
    fmt = "  ".join(f"{{:>{w}}}" for w in widths)
    return "\n".join([fmt.format(*columns)] + [fmt.format(*t) for t in text])


def _key(point: dict, estimator, noise, seed) -> str:
    return json.dumps([[k, _format(v)] for k, v in sorted(point.items())]
                      + [_format(str(estimator)), _format(float(noise)), str(int(seed))])


def _parse_row(cls, record: dict, names) -> dict:
    """A row read back from the file, with the types a fresh run gives."""
    row = {}
    for k, v in record.items():
        if k in names:
            row[k] = _normalise(cls, k, v)
        elif k == "estimator":
            row[k] = str(v)
        elif k == "seed":
            row[k] = int(float(v))
        else:
            row[k] = float(v)
    return row


# -- the sweep ---------------------------------------------------------------

@dataclasses.dataclass
class SweepResult:
    """The table of a sweep: `rows` in plan order (points, estimators,
    noises, seeds), `settings` the names of the swept settings, `examples`
    the results kept (``keep=``), by row index."""

    model: str
    settings: tuple
    rows: list
    examples: dict = dataclasses.field(default_factory=dict)

    @property
    def tracked(self) -> tuple:
        """The quantities the loop tracks (its registry entry): the
        ``ss_<q>`` columns."""
        from ..loops.registry import LOOPS

        return LOOPS[self.model].tracked

    def columns(self) -> list:
        return list(self.rows[0]) if self.rows else []

    def column(self, name: str) -> np.ndarray:
        return np.array([r[name] for r in self.rows])

    def to_csv(self, path) -> None:
        """Write the rows (floats exactly, inf for never)."""
        with atomic_write(path, newline="") as f:
            w = csv.writer(f)
            w.writerow(self.columns())
            for r in self.rows:
                w.writerow([_format(v) for v in r.values()])

    def without_timing(self) -> list:
        """The rows sorted, timing columns dropped: what must not depend on
        the executor."""
        rows = [{k: v for k, v in r.items() if k not in TIMING} for r in self.rows]
        return sorted(rows, key=lambda r: json.dumps([_format(v) for v in r.values()]))

    def summary(self, metrics=None) -> list:
        """Median over seeds of each metric, per (point, estimator, noise)."""
        names = [c for c in self.columns() if c not in (*self.settings, *AXES)]
        metrics = names if metrics is None else list(metrics)
        groups: dict = {}
        for r in self.rows:
            key = tuple(_format(r[c]) for c in (*self.settings, "estimator", "noise"))
            groups.setdefault(key, []).append(r)
        out = []
        for rows in groups.values():
            head = {c: rows[0][c] for c in (*self.settings, "estimator", "noise")}
            head["seeds"] = len(rows)
            for q in metrics:
                head[q] = float(np.median([r[q] for r in rows]))
            out.append(head)
        return out

    def unsettled(self) -> list:
        """One line per point, estimator and noise whose estimates never
        settled to 1 % within a segment for some (seed, step) pair: the
        segments are too short for it at that t_sim (or it fails there)."""
        groups: dict = {}
        for r in self.rows:
            key = tuple((c, r[c]) for c in (*self.settings, "estimator", "noise"))
            steps = [v for k, v in r.items() if k.startswith("settle1_s")]
            groups.setdefault(key, []).extend(steps)
        lines = []
        for key, steps in groups.items():
            never = float(np.mean(np.isinf(steps))) if steps else 0.0
            if never > 0:
                where = ", ".join(f"{c}={_format(v)}" for c, v in key)
                lines.append(f"{where}: did not settle to 1 % within a segment in "
                             f"{100 * never:.0f} % of the (seed, step) pairs: the "
                             "segments may be too short for it; raise t_sim")
        return lines

    def table(self, metrics=None) -> str:
        """`summary` as aligned text."""
        rows = self.summary(metrics)
        if not rows:
            return ""
        return aligned(list(rows[0]), rows)

    def plot(self, x: str | None = None, y=None):
        """Medians over seeds (and the 25-75 % band) of metrics `y` against
        setting `x` (default: the first swept setting; `plot_sweep`)."""
        from ..plotting import plot_sweep
        return plot_sweep(self, x=x, y=y)


def _progress(i: int, n: int, label: str, stream) -> None:
    bar = "#" * int(round(30 * i / n)) if n else "#" * 30
    stream.write(f"\rsweep [{bar:<30}] {i}/{n} {label:<32}")
    if i == n:
        stream.write("\n")
    stream.flush()


def sweep(model="linear", grid: dict | None = None, *, points=None,
          noises=(0.0,), seeds=5, scenario=None, estimator: str | None = None,
          engine: str = "auto", metrics=None, executor=None,
          workers: int | None = None, out=None, keep=None,
          progress: bool | None = None) -> SweepResult:
    """Run a loop over settings, noise levels and seeds; one row per run.

    Parameters
    ----------
    model : {'linear', 'duffing'} or scenario
        The loop (`rtcontrol.loops.registry.LOOPS`); a scenario also sets
        `scenario`.
    grid : dict, optional
        ``{setting: [values]}``: every combination is a point. The names are
        scenario settings, or ``'estimator'`` / ``'noise'`` (then an axis of
        the grid instead of `estimator` / `noises`).
    points : list of dict, optional
        Explicit points instead of a grid (e.g. `random_points`).
    noises : sequence of float
        Sensor noise standard deviations (y units). A noise of 0 runs once,
        with the first seed, unless the point has random faults
        (``y_dropout``, ``y_outlier``: `random_faults`), whose draws follow
        the seed.
    seeds : int or sequence of int
        Seeds 1 ... seeds, or these seeds, for every noise level > 0.
    scenario : LinearScenario or DuffingScenario, optional
        Base scenario (default: the loop's paper table).
    estimator : str, optional
        Default: the loop's.
    engine : str
        As in `rtcontrol.loops.compiled.simulate_run`.
    metrics : callable, optional
        ``metrics(result) -> dict`` (default `sweep_metrics`); must be
        picklable for a process pool (a module-level function or a
        `functools.partial` of one).
    executor : concurrent.futures.Executor, optional
        Where the rows run (not shut down here).
    workers : int, optional
        Without `executor`: 1 runs in this process, N > 1 in a local process
        pool of N (default: the machine's cores).
    out : str or path, optional
        File the rows are appended to as they arrive (CSV, or Parquet for a
        ``.parquet`` name); rows already in it are not run again.
    keep : callable, optional
        ``keep(row_index) -> bool``: keep that run's `TrackingResult` in
        ``examples`` (not for rows read back from `out`).
    progress : bool, optional
        Progress bar on stderr (default: when stderr is a terminal).

    Returns
    -------
    SweepResult
    """
    if not isinstance(model, str):
        scenario, model = model, loop_kind(model).name
    kind = loop_kind(model).require("sweep")
    base = kind.scenario_class() if scenario is None else scenario
    cls = type(base)
    pts = _points(cls, grid, points)
    names = tuple(dict.fromkeys(k for p in pts for k in p
                                if k not in ("estimator", "noise")))
    estimator = kind.default if estimator is None else estimator
    for level in noises:
        check_noise(level)
    seed_list = _seed_list(seeds)
    plan = []  # (point settings, estimator, noise, seed)
    for p in pts:
        settings = {k: v for k, v in p.items() if k not in ("estimator", "noise")}
        est = p.get("estimator", estimator)
        if est not in kind.estimators:
            raise ValueError(f"estimator must be one of {', '.join(kind.estimators)}; "
                             f"got estimator={est!r}")
        if "noise" in p and tuple(noises) != (0.0,):
            raise ValueError("give noise in the grid or as noises, not both")
        sc = base.replace(**settings) if settings else base  # valid before any run
        for level in ((p["noise"],) if "noise" in p else noises):
            check_noise(level)
            # a run without noise and random faults does not depend on its seed
            seeds_p = seed_list if level > 0 or sc.random_faults else seed_list[:1]
            for seed in seeds_p:
                plan.append((settings, est, float(level), int(seed)))
    n_workers = (os.cpu_count() or 1) if workers is None else workers
    if executor is None:  # before anything is written
        check_integer("workers", n_workers, 1)
    store = _Store(out)
    store.identify({"model": kind.name, "scenario": repr(base), "engine": engine,
                    "metrics": _describe(metrics)}, exists_only=True)
    done = {}
    records = store.read()
    head = [*names, *AXES]
    if store.columns is not None and store.columns[:len(head)] != head:
        raise ValueError(f"out={store.path!r} holds another sweep (columns "
                         f"{', '.join(store.columns)}); this one's begin with "
                         f"{', '.join(head)}")
    planned = {_key(*task): i for i, task in enumerate(plan)}
    first = {}
    for r, record in enumerate(records, start=1):
        try:
            row = _parse_row(cls, record, names)
            key = _key({k: row[k] for k in names if k in row}, row["estimator"],
                       row["noise"], row["seed"])
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"out={store.path!r} row {r} is not a row of this tool's "
                             f"sweeps ({exc}); use another file") from None
        if key not in planned:
            raise ValueError(f"out={store.path!r} row {r} is not in this sweep's plan "
                             f"(estimator {row['estimator']}, noise {row['noise']:g}, "
                             f"seed {row['seed']}); use another file")
        if key in first:
            raise ValueError(f"out={store.path!r} row {r} repeats row {first[key]}; "
                             "use another file")
        first[key] = r
        done[key] = row
    store.identify({"model": kind.name, "scenario": repr(base), "engine": engine,
                    "metrics": _describe(metrics)})
    store.repair()
    rows: list = [None] * len(plan)
    tasks = []
    for i, (settings, est, level, seed) in enumerate(plan):
        key = _key(settings, est, level, seed)
        if key in done:
            rows[i] = done[key]
        else:
            tasks.append(_Task(i, base, tuple(settings.items()), est, level, seed,
                               engine, metrics, bool(keep and keep(i))))
    stream = sys.stderr
    show = show_progress(progress, stream)
    examples = {}
    n_done, total = len(plan) - len(tasks), len(plan)

    def arrive(i, out_):
        nonlocal n_done
        row, res = out_ if isinstance(out_, tuple) else (out_, None)
        row = {k: row[k] for k in (*names, *AXES)} | {
            k: v for k, v in row.items() if k not in (*names, *AXES)}
        rows[i] = row
        if res is not None:
            examples[i] = res
        store.append(row)
        n_done += 1
        if show:
            s, est, level, seed = plan[i]
            _progress(n_done, total, f"{est} noise={level:g} seed={seed}", stream)

    if show and n_done:
        _progress(n_done, total, "(from the file)", stream)
    own = None
    if executor is None:
        n = int(n_workers)
        if n > 1 and len(tasks) > 1:
            own = executor = local_pool(min(n, len(tasks)))
    try:
        if executor is None:
            for task in tasks:
                arrive(*_run_task(task))
        else:
            futures = [executor.submit(_run_task, task) for task in tasks]
            for fut in cf.as_completed(futures):
                arrive(*fut.result())
    finally:
        if own is not None:
            own.shutdown(wait=True, cancel_futures=True)
    return SweepResult(kind.name, names, rows, examples)
