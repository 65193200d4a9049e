"""Fast driver of the tracking loops: the blocks' kernels in one compiled loop.

`simulate_linear_fast` runs the loop of `rtcontrol.loops.linear_loop`
(Table 1, ARX estimator) and `simulate_duffing_fast` the loop of
`rtcontrol.loops.duffing_loop` (Table 2, modulating estimator on cosine
weights) without python-control: one loop over the samples calls, in the
order ``input_output_response`` evaluates them (all outputs from the states,
then every update), the *same* kernels the blocks call: `zoh_step` /
`oscillator_zoh` or `duffing_rk4` for the plant, `arx_update` or
`sliding_update` for the estimator, `hold_update` / `hold_output` for the
safety logic, `observer_step` or `high_gain_update` for the observer,
`matching_update` or `duffing_update` and `controller_output` for the
controller. Nothing is re-implemented here: the driver only wires signals,
as ``interconnect`` does, so both engines give the same numbers
(tests/test_fast.py: u, y to 1e-12, estimates to 1e-9; in practice
bit-identical within one process, compiled or not).

With numba installed (``pip install rtcontrol[fast]``) the driver and the
kernels are compiled (`rtcontrol._jit`); without it the same code runs as
plain Python, still faster than ``input_output_response``
(benchmarks/README.md). `simulate_batch` runs many seeds or settings and
returns one `TrackingResult` per run, with the signals, names and CSV of a
single run.

Engines (``engine=``, CLI ``--engine``): ``'python-control'`` (the
reference, every estimator), ``'fast'`` (the two paper loops above),
``'auto'`` (default): ``'fast'`` where it applies, else
``'python-control'``. The choice is by measurement: the fast driver was
faster at every run length we measured, compiled or not, once compiled code
is cached (the first compiled run after installing pays 15-20 s).
"""

from __future__ import annotations

import inspect
import math
import sys as _sys

import control as ct
import numpy as np

from ._jit import HAVE_NUMBA, jit
from ._validation import check_choice, check_integer, check_noise
from .analysis import TrackingResult
from .controllers import controller_output, duffing_update, matching_update
from .estimators._fading import window_rows
from .estimators._sliding import sliding_step
from .estimators.arx import arx_update
from .loops import (
    DUFFING_SIGNALS,
    LOOP_SIGNALS,
    SimulationError,
    _progress,
    duffing_initial_state,
    duffing_loop,
    linear_initial_state,
    linear_loop,
    simulate_duffing,
    simulate_linear,
)
from .observers import high_gain_update, observer_rate, observer_step
from .plants import duffing_rk4
from .safety import ENERGY, RATE, chebyshev_lowpass, hold_output, hold_update
from .sampling import oscillator_zoh, zoh_step
from .scenarios import DuffingScenario, LinearScenario

__all__ = ["ENGINES", "HAVE_NUMBA", "resolve_engine", "simulate_batch",
           "simulate_duffing_fast", "simulate_linear_fast", "simulate_run"]

ENGINES = ("auto", "python-control", "fast")
_BLOCKS = ("plant", "sensor", "estimator", "safety", "observer", "controller")


@jit
def _record(Y, X, j, k, u, y, true, est, filt, xp, xe, xs, xo, xc):
    """Write column j of the signals `Y` and, if `X` has columns, the states.

    Row order of `LOOP_SIGNALS` / `DUFFING_SIGNALS`: u, y, x, v, xhat, vhat,
    the true parameters (sample k of each array in `true`), the estimator's
    outputs `est`, the safety block's outputs `filt`; states block by block.
    """
    Y[0, j], Y[1, j], Y[2, j], Y[3, j] = u, y, xp[0], xp[1]
    Y[4, j], Y[5, j] = xo[0], xo[1]
    row = 6
    for values in true:
        Y[row, j] = values[k]
        row += 1
    for i in range(est.shape[0]):
        Y[row + i, j] = est[i]
    row += est.shape[0]
    for i in range(filt.shape[0]):
        Y[row + i, j] = filt[i]
    if X.shape[1]:
        off = 0
        for blk in (xp, xe, xs, xo, xc):
            for i in range(blk.shape[0]):
                X[off + i, j] = blk[i]
            off += blk.shape[0]


@jit
def _linear_run(timepts, noise, m_true, d_true, c_true, xp, xe, xs, xo, xc,
                r, tustin, L_est, p_nom, scale, sos, L_s, energy_tol, ratio,
                delta_obs, obs_factor, obs_ratio, eta, N_exc, x_set, amp_gain, harm, dt,
                Y, X, k0):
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
        _record(Y, X, k0 + k, k, u, y, (m_true, d_true, c_true), est, filt,
                xp, xe, xs, xo, xc)
        # -- updates ------------------------------------------------------
        Phi, Gamma = oscillator_zoh(m_true[k], d_true[k], c_true[k], dt)
        xp_n = zoh_step(Phi, Gamma, xp, u)
        xe_n = arx_update(xe, y, u, r, dt, tustin, L_est)
        cand = est[:3].copy()
        xs_n = hold_update(xs, y, u, cand, est[4], 0.0, ENERGY, p_nom, scale, sos,
                           L_s, energy_tol, ratio, inf, 1.0, 1.0, dt)
        m_f, d_f, c_f = filt[0], filt[1], filt[2]
        rate = observer_rate(m_f, d_f, delta_obs, obs_factor, c_f, obs_ratio)
        xo_n = observer_step(xo, y, u, m_f, d_f, c_f, dt, rate)
        xc_n = matching_update(xc, t, xo[0], xo[1], m_f, d_f, c_f, eta, N_exc,
                               x_set, amp_gain)
        xp, xe, xs, xo, xc = xp_n, xe_n, xs_n, xo_n, xc_n
    return xp, xe, xs, xo, xc


@jit
def _duffing_run(timepts, noise, a2_true, a3_true, xp, xe, xs, xo, xc, D, eps,
                 substeps, p_nom, scale, sos, limit, rate_max, cond_max, delta_obs,
                 obs_factor, eta, exact, N_exc, harm, dt, Y, X, k0, M, N_rts, n_w,
                 deg, n_unk, a, c_tab, s_tab, rot_c, rot_s, w_even, w_odd, corr_idx,
                 corr_w, powers, orders, S, known, row_w):
    """Advance the Duffing loop (Section 4) over ``timepts``; see `_linear_run`.

    The estimator state `xe` is advanced in place (`sliding_step`): the
    caller's array is modified.
    """
    n_e = xe.shape[0]
    for k in range(timepts.shape[0]):
        t = timepts[k]
        y = xp[0] + noise[k]
        est = xe[n_e - 4:].copy()  # a2_hat, a3_hat, cond, valid
        filt = hold_output(xs, 2, p_nom, scale)
        u = controller_output(xc, harm, t, dt)
        _record(Y, X, k0 + k, k, u, y, (a2_true, a3_true), est, filt,
                xp, xe, xs, xo, xc)
        xp_n = duffing_rk4(xp, u, D, eps, a2_true[k], a3_true[k], dt, substeps)
        # in place (the ring buffers are not copied; est was copied above)
        sliding_step(xe, y, u, M, N_rts, n_w, deg, n_unk, dt, a, c_tab, s_tab,
                     rot_c, rot_s, w_even, w_odd, corr_idx, corr_w, powers, orders,
                     S, known, row_w)
        cand = est[:2].copy()
        xs_n = hold_update(xs, y, u, cand, est[3], est[2], RATE, p_nom, scale, sos,
                           0, 1.0, 2.0, limit, rate_max, cond_max, dt)
        xo_n = high_gain_update(xo, y, u, filt[0], filt[1], D, eps, delta_obs,
                                obs_factor, dt)
        xc_n = duffing_update(xc, t, xo[0], xo[1], filt[0], filt[1], D, eps, eta,
                              exact, N_exc)
        xp, xs, xo, xc = xp_n, xs_n, xo_n, xc_n
    return xp, xe, xs, xo, xc


class _Plan:
    """Everything the driver needs for one scenario, built once per scenario.

    The initial state comes from the python-control loop's initial-state
    function (same layout), so both engines start from the same numbers; the
    settings are the ones the blocks are built with. Subclasses set
    ``kernel``, ``series`` (per-sample arrays: the true parameters at the
    interval midpoints), ``head`` (settings before ``Y, X, k0``) and
    ``tail`` (after them).
    """

    signals: list = []
    estimator = ""

    def __init__(self, scenario, loop, x0):
        self.scenario = s = scenario
        names = [sub.name for sub in loop.syslist]
        if tuple(names) != _BLOCKS:  # pragma: no cover - wiring guard
            raise RuntimeError(f"unexpected blocks {names}; expected {_BLOCKS}")
        sizes = np.cumsum([0] + [sub.nstates for sub in loop.syslist])
        self.x0 = [np.array(x0[a:b], float) for a, b in zip(sizes[:-1], sizes[1:])
                   if b > a]  # plant, estimator, safety, observer, controller
        self.state_labels = list(loop.state_labels)
        self.sysname = loop.name
        self.sos = np.ascontiguousarray(
            chebyshev_lowpass(s.filter_order, s.ripple, s.cutoff), float)
        self.delta_obs = 0.0 if s.delta_obs is None else float(s.delta_obs)
        timepts = self.timepts = s.timepts
        # true parameters at the interval midpoints, as the sampled plant
        # evaluates the schedule (same floats: t + 0.5 dt, same comparisons)
        mid = timepts + 0.5 * s.dt
        sched = s.schedule
        self.true = {k: np.full(timepts.size, float(v))
                     for k, v in sched.initial.items()}
        for t_step, name, value in sched.steps:
            self.true[name][mid >= t_step] = float(value)
        self.series = [self.true[k] for k in s.parameters]
        self.tail = ()

    def run(self, noise_values, *, record_states: bool, progress: bool,
            chunks: int, stream):
        T = self.timepts
        Y = np.empty((len(self.signals), T.size))
        X = np.empty((sum(x.size for x in self.x0), T.size if record_states else 0))
        state = [x.copy() for x in self.x0]
        edges = np.unique(np.linspace(0, T.size, chunks + 1).astype(int))
        for i, (a, b) in enumerate(zip(edges[:-1], edges[1:])):
            try:
                with np.errstate(all="ignore"):
                    state = self.kernel(T[a:b], noise_values[a:b],
                                        *[v[a:b] for v in self.series], *state,
                                        *self.head, Y, X, a, *self.tail)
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
            output_labels=list(self.signals),
            state_labels=self.state_labels if X is not None else None,
            input_labels=["noise"], sysname=self.sysname,
            title="Input/output response for " + self.sysname + " (fast engine)",
            issiso=False, plot_inputs=False)
        return TrackingResult(resp, scenario=self.scenario, estimator=self.estimator,
                              noise=noise, seed=seed,
                              parameters=self.scenario.parameters)


class _LinearPlan(_Plan):
    """Plan of the linear loop (Table 1, ARX estimator)."""

    signals = LOOP_SIGNALS
    estimator = "arx"
    kernel = staticmethod(_linear_run)

    def __init__(self, scenario: LinearScenario):
        loop = linear_loop(scenario, "arx")
        super().__init__(scenario, loop, linear_initial_state(loop, scenario))
        s, nom = scenario, scenario.nominal
        p_nom = np.array([float(nom[k]) for k in "mdc"])
        scale = np.where(p_nom != 0, np.abs(p_nom), 1.0)
        self.L_est = window_rows(s.r, s.tau) + 2
        self.head = (float(s.r), s.conversion == "tustin", self.L_est, p_nom, scale,
                     self.sos, int(s.N_energy) + 1, float(s.energy_tol),
                     float(s.trust_ratio), self.delta_obs, float(s.obs_factor),
                     0.0 if s.obs_ratio is None else float(s.obs_ratio),
                     float(s.eta), int(s.N_exc), float(s.amplitude),
                     float(s.amp_gain), np.ones(1), float(s.dt))


class _DuffingPlan(_Plan):
    """Plan of the Duffing loop (Table 2, modulating estimator, cosine weights)."""

    signals = DUFFING_SIGNALS
    estimator = "modulating"
    kernel = staticmethod(_duffing_run)

    def __init__(self, scenario: DuffingScenario):
        from .estimators.modulating import _sliding, modulating_plan
        from .models import duffing_model

        loop = duffing_loop(scenario, "modulating")
        super().__init__(scenario, loop, duffing_initial_state(loop, scenario))
        s = scenario
        model = duffing_model(s.D, s.eps)
        st = s.estimator_settings
        plan = modulating_plan(model, s.dt, **st)
        sp = _sliding(plan, model, s.dt, st["quadrature"])
        p_nom = np.zeros(2)  # rate_limited_filter without nominal values
        self.head = (float(s.D), float(s.eps), int(s.substeps), p_nom,
                     np.ones(2), self.sos, float(s.limit), float(s.rate_max),
                     float(s.cond_max), self.delta_obs, float(s.obs_factor),
                     float(s.eta), s.excitation == "exact", int(s.N_exc),
                     np.arange(4.0), float(s.dt))
        self.tail = sp.args()[:5] + sp.args()[6:]  # dt is already in head
        if sp.args()[5] != float(s.dt):  # pragma: no cover - consistency guard
            raise RuntimeError("sliding plan and scenario disagree on dt")


def _noise(timepts, noise: float, seed):
    check_noise(noise)
    if seed is not None and not (isinstance(seed, (int, np.integer)) and seed >= 0):
        raise ValueError(f"seed must be an integer >= 0; got seed={seed!r}")
    # the draw of `rtcontrol.loops.simulate`: same seed, same noise
    return np.random.default_rng(seed).standard_normal(timepts.size) * noise


def _simulate_fast(plan_cls, scenario, *, noise, seed, progress, chunks,
                   record_states) -> TrackingResult:
    chunks = check_integer("chunks", chunks, 1)
    plan = plan_cls(scenario)
    n = _noise(plan.timepts, noise, seed)
    stream = _sys.stderr
    show = stream.isatty() if progress is None else progress
    Y, X = plan.run(n, record_states=record_states, progress=show, chunks=chunks,
                    stream=stream)
    return plan.result(Y, X, n, noise=noise, seed=seed)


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
    return _simulate_fast(_LinearPlan, scenario, noise=noise, seed=seed,
                          progress=progress, chunks=chunks,
                          record_states=record_states)


def simulate_duffing_fast(
    scenario: DuffingScenario | None = None,
    *,
    noise: float = 0.0,
    seed: int | None = None,
    progress: bool | None = None,
    chunks: int = 20,
    record_states: bool = True,
) -> TrackingResult:
    """Simulate the Duffing loop (Table 2, modulating estimator) with the fast
    driver; see `simulate_linear_fast`. Needs ``weights='cosine'`` (the
    sliding integrals); same signals as `simulate_duffing`."""
    scenario = DuffingScenario() if scenario is None else scenario
    resolve_engine("fast", "duffing", "modulating", scenario)
    return _simulate_fast(_DuffingPlan, scenario, noise=noise, seed=seed,
                          progress=progress, chunks=chunks,
                          record_states=record_states)


def _default_estimator(simulate) -> str:
    """The estimator a python-control run uses when none is given."""
    return inspect.signature(simulate).parameters["estimator"].default


_MODELS = {
    # model: (scenario class, fast estimator, plan, fast run, python-control run)
    "linear": (LinearScenario, "arx", _LinearPlan, simulate_linear_fast,
               simulate_linear),
    "duffing": (DuffingScenario, "modulating", _DuffingPlan, simulate_duffing_fast,
                simulate_duffing),
}


def _model_of(scenario) -> str:
    for model, entry in _MODELS.items():
        if isinstance(scenario, entry[0]):
            return model
    raise TypeError("scenario must be a LinearScenario or DuffingScenario; got "
                    f"{type(scenario).__name__}")


def resolve_engine(engine: str, model: str = "linear", estimator: str | None = None,
                   scenario=None) -> str:
    # estimator None: the one the fast engine runs for `model`
    """Return the engine that runs (`model`, `estimator`) for `engine`.

    The fast driver has the linear loop with the ARX estimator and the
    Duffing loop with the modulating estimator on cosine weights (the
    sliding integrals). ``'auto'`` is ``'fast'`` where it applies and
    ``'python-control'`` otherwise; ``'fast'`` elsewhere raises ValueError.
    """
    check_choice("engine", engine, ENGINES)
    check_choice("model", model, tuple(_MODELS))
    fast_estimator = _MODELS[model][1]
    estimator = fast_estimator if estimator is None else estimator
    # the paper's laws only: cosine weights with plain least squares, no
    # identifiability excitation
    supported = estimator == fast_estimator and (
        scenario is None or (getattr(scenario, "weights", "cosine") == "cosine"
                             and getattr(scenario, "solver", "ls") == "ls"
                             and getattr(scenario, "aux", "none") == "none"))
    if engine == "auto":
        return "fast" if supported else "python-control"
    if engine == "fast" and not supported:
        raise ValueError(
            "engine 'fast' runs the linear loop with the arx estimator and the "
            "duffing loop with the modulating estimator on cosine weights and "
            "solver 'ls', without aux excitation; got "
            f"model={model!r}, estimator={estimator!r}"
            + ("" if scenario is None else "".join(
                f", {k}={getattr(scenario, k)!r}" for k in ("weights", "solver", "aux")
                if hasattr(scenario, k))) + " (use engine 'python-control')")
    return engine


def simulate_run(scenario=None, *, estimator: str | None = None,
                 engine: str = "auto", **kw) -> TrackingResult:
    """One run of `scenario`'s loop on the engine `resolve_engine` picks.

    `scenario` is a LinearScenario (default: Table 1) or a DuffingScenario;
    `estimator` defaults to that of `simulate_linear` / `simulate_duffing`;
    `kw` as in `simulate_linear` (noise, seed, progress, chunks).
    """
    scenario = LinearScenario() if scenario is None else scenario
    model = _model_of(scenario)
    _, fast_est, _, fast, slow = _MODELS[model]
    estimator = _default_estimator(slow) if estimator is None else estimator
    if resolve_engine(engine, model, estimator, scenario) == "fast":
        return fast(scenario, **kw)
    return slow(scenario, estimator=estimator, **kw)


def simulate_batch(
    scenario=None,
    *,
    seeds=(None,),
    settings=({},),
    noise: float = 0.0,
    estimator: str | None = None,
    engine: str = "auto",
    progress: bool | None = None,
    record_states: bool = False,
) -> list:
    """Simulate `scenario`'s loop for every (setting, seed) pair.

    Parameters
    ----------
    scenario : LinearScenario or DuffingScenario, optional
        Base scenario (default: Table 1).
    seeds : iterable of int or None
        Noise seeds; each setting runs with every seed.
    settings : iterable of dict
        Scenario changes (``scenario.replace(**setting)``); a ``'noise'``
        key sets the noise level of that setting (default `noise`).
    noise : float, optional
        Sensor noise standard deviation where a setting gives none.
    estimator : str, optional
        Default: that of `simulate_linear` / `simulate_duffing` (the fast
        engine runs 'arx' and 'modulating').
    engine : str, optional
        As in `resolve_engine` (per setting).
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
    model = _model_of(base)
    _, fast_est, plan_cls, _, slow = _MODELS[model]
    estimator = _default_estimator(slow) if estimator is None else estimator
    seeds, settings = list(seeds), [dict(st) for st in settings]
    if not seeds or not settings:
        raise ValueError("seeds and settings must not be empty")
    stream = _sys.stderr
    show = stream.isatty() if progress is None else progress
    total, done, results = len(seeds) * len(settings), 0, []
    for st in settings:
        level = float(st.pop("noise", noise))
        sc = base.replace(**st) if st else base
        kind = resolve_engine(engine, model, estimator, sc)
        plan = plan_cls(sc) if kind == "fast" else None
        for seed in seeds:
            if plan is not None:
                n = _noise(plan.timepts, level, seed)
                Y, X = plan.run(n, record_states=record_states, progress=False,
                                chunks=1, stream=stream)
                results.append(plan.result(Y, X, n, noise=level, seed=seed))
            else:
                results.append(slow(sc, estimator=estimator, noise=level, seed=seed,
                                    progress=False))
            done += 1
            if show:
                _progress(done / total, stream)
    return results
