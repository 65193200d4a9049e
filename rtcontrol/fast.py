"""Fast driver of the linear loop: the blocks' kernels in one compiled loop.

`simulate_linear_fast` runs the loop of `rtcontrol.loops.linear_loop`
(Table 1, ARX estimator) without python-control: one loop over the samples
calls, in the order python-control evaluates them, the *same* kernels the
blocks call (`zoh_step` and `oscillator_zoh` for the plant, `arx_update`
for the estimator, `hold_update` / `hold_output` for the safety logic,
`observer_step` for the observer, `matching_update` / `controller_output`
for the controller). Nothing is re-implemented here: the driver only wires
signals, as ``interconnect`` does, so both engines give the same numbers
(tests/test_fast.py: u, y to 1e-12, estimates to 1e-9; in practice
bit-identical within one process).

With numba installed (``pip install rtcontrol[fast]``) the driver and the
kernels are compiled (`rtcontrol._jit`); without it the same code runs as
plain Python, still several times faster than ``input_output_response``
(benchmarks/README.md). `simulate_batch` runs many seeds or settings and
returns one `TrackingResult` per run, with the signals, names and CSV of a
single run.

Engines (``engine=``, CLI ``--engine``): ``'python-control'`` (the
reference, any estimator), ``'fast'`` (linear loop with the ARX estimator),
``'auto'`` (default): ``'fast'`` where it applies, else
``'python-control'``. The choice is by measurement: the fast path is faster
at every run length we measured, compiled or not (benchmarks/README.md).
"""

from __future__ import annotations

import math
import sys as _sys

import control as ct
import numpy as np

from ._jit import HAVE_NUMBA, jit
from ._validation import check_choice, check_integer, check_noise
from .analysis import TrackingResult
from .controllers import controller_output, matching_update
from .estimators._fading import window_rows
from .estimators.arx import arx_update
from .loops import (
    LOOP_SIGNALS,
    SimulationError,
    _progress,
    linear_initial_state,
    linear_loop,
    simulate_linear,
)
from .observers import observer_rate, observer_step
from .safety import ENERGY, chebyshev_lowpass, hold_output, hold_update
from .sampling import oscillator_zoh, zoh_step
from .scenarios import LinearScenario

__all__ = ["ENGINES", "HAVE_NUMBA", "resolve_engine", "simulate_batch",
           "simulate_linear_fast", "simulate_run"]

ENGINES = ("auto", "python-control", "fast")
_BLOCKS = ("plant", "sensor", "estimator", "safety", "observer", "controller")


@jit
def _linear_run(timepts, noise, m_true, d_true, c_true, xp, xe, xs, xo, xc,
                r, tustin, L_est, p_nom, scale, sos, L_s, energy_tol, ratio,
                delta_obs, obs_factor, eta, N_exc, harm, dt, Y, X, k0):
    """Advance the loop over ``timepts`` (samples k0 ... k0 + n - 1).

    Per sample, as ``input_output_response`` does: outputs from the states
    (written to column k0 + k of `Y`, states to `X` if it has columns), then
    every block's update with those signals. Returns the states after the
    last update.
    """
    inf = math.inf
    n_p = 3
    for k in range(timepts.shape[0]):
        t = timepts[k]
        # -- outputs (signals), read from the states --------------------
        y = xp[0] + noise[k]
        est = xe[25:30]
        filt = hold_output(xs, n_p, p_nom, scale)
        u = controller_output(xc, harm, t, dt)
        j = k0 + k
        Y[0, j], Y[1, j], Y[2, j], Y[3, j] = u, y, xp[0], xp[1]
        Y[4, j], Y[5, j] = xo[0], xo[1]
        Y[6, j], Y[7, j], Y[8, j] = m_true[k], d_true[k], c_true[k]
        for i in range(5):
            Y[9 + i, j] = est[i]
        for i in range(4):
            Y[14 + i, j] = filt[i]
        if X.shape[1]:
            off = 0
            for blk in (xp, xe, xs, xo, xc):
                for i in range(blk.shape[0]):
                    X[off + i, j] = blk[i]
                off += blk.shape[0]
        # -- updates ------------------------------------------------------
        Phi, Gamma = oscillator_zoh(m_true[k], d_true[k], c_true[k], dt)
        xp_n = zoh_step(Phi, Gamma, xp, u)
        xe_n = arx_update(xe, y, u, r, dt, tustin, L_est)
        cand = est[:3].copy()
        xs_n = hold_update(xs, y, u, cand, est[4], 0.0, ENERGY, p_nom, scale, sos,
                           L_s, energy_tol, ratio, inf, 1.0, 1.0, dt)
        m_f, d_f, c_f = filt[0], filt[1], filt[2]
        rate = observer_rate(m_f, d_f, delta_obs, obs_factor)
        xo_n = observer_step(xo, y, u, m_f, d_f, c_f, dt, rate)
        xc_n = matching_update(xc, t, xo[0], xo[1], m_f, d_f, c_f, eta, N_exc)
        xp, xe, xs, xo, xc = xp_n, xe_n, xs_n, xo_n, xc_n
    return xp, xe, xs, xo, xc


class _LinearPlan:
    """Everything the driver needs for one scenario, built once per scenario.

    The initial state comes from `linear_initial_state` of the python-control
    loop (same layout), so both engines start from the same numbers; the
    settings are the ones the blocks are built with.
    """

    def __init__(self, scenario: LinearScenario):
        s = self.scenario = scenario
        loop = linear_loop(scenario)
        names = [sub.name for sub in loop.syslist]
        if tuple(names) != _BLOCKS:  # pragma: no cover - wiring guard
            raise RuntimeError(f"unexpected blocks {names}; expected {_BLOCKS}")
        x0 = linear_initial_state(loop, scenario)
        sizes = np.cumsum([0] + [sub.nstates for sub in loop.syslist])
        self.x0 = [np.array(x0[a:b], float) for a, b in zip(sizes[:-1], sizes[1:])
                   if b > a]  # plant, estimator, safety, observer, controller
        self.state_labels = list(loop.state_labels)
        self.sysname = loop.name
        nom = s.nominal
        self.p_nom = np.array([float(nom[k]) for k in "mdc"])
        self.scale = np.where(self.p_nom != 0, np.abs(self.p_nom), 1.0)
        self.sos = np.ascontiguousarray(
            chebyshev_lowpass(s.filter_order, s.ripple, s.cutoff), float)
        self.L_est = window_rows(s.r, s.tau) + 2
        self.L_s = int(s.N_energy) + 1
        timepts = s.timepts
        self.timepts = timepts
        # true parameters at the interval midpoints, as the sampled plant
        # evaluates the schedule (same floats: t + 0.5 dt, same comparisons)
        mid = timepts + 0.5 * s.dt
        sched = s.schedule
        self.true = {k: np.full(timepts.size, float(v))
                     for k, v in sched.initial.items()}
        for t_step, name, value in sched.steps:
            self.true[name][mid >= t_step] = float(value)

    def run(self, noise_values, *, record_states: bool, progress: bool,
            chunks: int, stream):
        s, T = self.scenario, self.timepts
        Y = np.empty((len(LOOP_SIGNALS), T.size))
        X = np.empty((sum(x.size for x in self.x0), T.size if record_states else 0))
        state = [x.copy() for x in self.x0]
        edges = np.unique(np.linspace(0, T.size, chunks + 1).astype(int))
        delta_obs = 0.0 if s.delta_obs is None else float(s.delta_obs)
        for i, (a, b) in enumerate(zip(edges[:-1], edges[1:])):
            try:
                with np.errstate(all="ignore"):
                    state = _linear_run(
                        T[a:b], noise_values[a:b], self.true["m"][a:b],
                        self.true["d"][a:b], self.true["c"][a:b], *state, float(s.r),
                        s.conversion == "tustin", self.L_est, self.p_nom, self.scale,
                        self.sos, self.L_s, float(s.energy_tol), float(s.trust_ratio),
                        delta_obs, float(s.obs_factor), float(s.eta), int(s.N_exc),
                        np.ones(1), float(s.dt), Y, X, a)
            except (ValueError, OverflowError, ZeroDivisionError,
                    FloatingPointError) as exc:  # interpreted kernels raise
                raise SimulationError(T[a], T[b - 1], exc) from exc
            if not np.all(np.isfinite(Y[:, a:b])):
                bad = a + int(np.flatnonzero(~np.all(np.isfinite(Y[:, a:b]), 0))[0])
                raise SimulationError(T[a], T[b - 1], FloatingPointError(
                    f"non-finite signal at t={T[bad]:.6g} (fast engine)"))
            if progress:
                _progress((i + 1) / (len(edges) - 1), stream)
        return Y, (X if record_states else None)

    def result(self, Y, X, noise_values, *, noise, seed) -> TrackingResult:
        resp = ct.TimeResponseData(
            self.timepts, Y, X, noise_values[np.newaxis, :],
            output_labels=list(LOOP_SIGNALS),
            state_labels=self.state_labels if X is not None else None,
            input_labels=["noise"], sysname=self.sysname,
            title="Input/output response for " + self.sysname + " (fast engine)",
            issiso=False, plot_inputs=False)
        return TrackingResult(resp, scenario=self.scenario, estimator="arx",
                              noise=noise, seed=seed,
                              parameters=self.scenario.parameters)


def _noise(timepts, noise: float, seed):
    check_noise(noise)
    if seed is not None and not (isinstance(seed, (int, np.integer)) and seed >= 0):
        raise ValueError(f"seed must be an integer >= 0; got seed={seed!r}")
    # the draw of `rtcontrol.loops.simulate`: same seed, same noise
    return np.random.default_rng(seed).standard_normal(timepts.size) * noise


def simulate_linear_fast(
    scenario: LinearScenario | None = None,
    *,
    noise: float = 0.0,
    seed: int | None = None,
    progress: bool | None = None,
    chunks: int = 20,
    record_states: bool = True,
) -> TrackingResult:
    """Simulate the linear loop (ARX estimator) with the fast driver.

    Parameters
    ----------
    scenario : LinearScenario, optional
        Default: Table 1.
    noise : float, optional
        Standard deviation in m of additive Gaussian sensor noise on y.
    seed : int, optional
        Seed of `numpy.random.default_rng` (same noise as `simulate_linear`).
    progress : bool, optional
        Progress bar on stderr (default: when stderr is a terminal).
    chunks : int, optional
        The run is driven in this many pieces (for the progress bar); the
        state carries everything, so the result does not depend on it.
    record_states : bool, optional
        Keep the loop states in ``result.response.states`` (default True).

    Returns
    -------
    TrackingResult
        Same signals, names and CSV columns as `simulate_linear`.

    Raises
    ------
    SimulationError
        If a signal becomes NaN or inf (the python-control engine reports
        the same run as an "algebraic loop" inside a `SimulationError`).
    """
    scenario = LinearScenario() if scenario is None else scenario
    chunks = check_integer("chunks", chunks, 1)
    plan = _LinearPlan(scenario)
    n = _noise(plan.timepts, noise, seed)
    stream = _sys.stderr
    show = stream.isatty() if progress is None else progress
    Y, X = plan.run(n, record_states=record_states, progress=show, chunks=chunks,
                    stream=stream)
    return plan.result(Y, X, n, noise=noise, seed=seed)


def resolve_engine(engine: str, model: str = "linear",
                   estimator: str = "arx") -> str:
    """Return the engine that runs (`model`, `estimator`) for `engine`.

    ``'auto'`` is ``'fast'`` for the linear loop with the ARX estimator (the
    only loop the fast driver has) and ``'python-control'`` otherwise;
    ``'fast'`` for another loop raises ValueError.
    """
    check_choice("engine", engine, ENGINES)
    supported = model == "linear" and estimator == "arx"
    if engine == "auto":
        return "fast" if supported else "python-control"
    if engine == "fast" and not supported:
        raise ValueError(f"engine 'fast' runs the linear loop with the arx "
                         f"estimator; got model={model!r}, estimator={estimator!r} "
                         "(use engine 'python-control')")
    return engine


def simulate_run(scenario: LinearScenario | None = None, *, estimator: str = "arx",
                 engine: str = "auto", **kw) -> TrackingResult:
    """`simulate_linear` or `simulate_linear_fast`, by `engine`."""
    scenario = LinearScenario() if scenario is None else scenario
    if resolve_engine(engine, "linear", estimator) == "fast":
        return simulate_linear_fast(scenario, **kw)
    return simulate_linear(scenario, estimator=estimator, **kw)


def simulate_batch(
    scenario: LinearScenario | None = None,
    *,
    seeds=(None,),
    settings=({},),
    noise: float = 0.0,
    estimator: str = "arx",
    engine: str = "auto",
    progress: bool | None = None,
    record_states: bool = False,
) -> list:
    """Simulate the linear loop for every (setting, seed) pair.

    Parameters
    ----------
    scenario : LinearScenario, optional
        Base scenario (default: Table 1).
    seeds : iterable of int or None
        Noise seeds; each setting runs with every seed.
    settings : iterable of dict
        Scenario changes (``scenario.replace(**setting)``); a ``'noise'``
        key sets the noise level of that setting (default `noise`).
    noise : float, optional
        Sensor noise standard deviation in m where a setting gives none.
    estimator, engine : str, optional
        As in `simulate_run`.
    progress : bool, optional
        One progress bar over the runs on stderr (default: when stderr is a
        terminal).
    record_states : bool, optional
        Keep the loop states of each run (default False: 1000 runs of
        Table 1 would hold 0.9 GB of states).

    Returns
    -------
    list of TrackingResult
        Settings-major: ``results[i * len(seeds) + j]`` is setting i, seed j;
        each with the signals, names and CSV of a single run.
    """
    base = LinearScenario() if scenario is None else scenario
    seeds, settings = list(seeds), [dict(st) for st in settings]
    if not seeds or not settings:
        raise ValueError("seeds and settings must not be empty")
    kind = resolve_engine(engine, "linear", estimator)
    stream = _sys.stderr
    show = stream.isatty() if progress is None else progress
    total, done, results = len(seeds) * len(settings), 0, []
    for st in settings:
        level = float(st.pop("noise", noise))
        sc = base.replace(**st) if st else base
        plan = _LinearPlan(sc) if kind == "fast" else None
        for seed in seeds:
            if plan is not None:
                n = _noise(plan.timepts, level, seed)
                Y, X = plan.run(n, record_states=record_states, progress=False,
                                chunks=1, stream=stream)
                results.append(plan.result(Y, X, n, noise=level, seed=seed))
            else:
                results.append(simulate_linear(sc, estimator=estimator, noise=level,
                                               seed=seed, progress=False))
            done += 1
            if show:
                _progress(done / total, stream)
    return results
