"""Compiled driver of the tracking loops: the blocks' kernels in one loop.

The loop is built from its description (`rtcontrol.loops.assembly.loop_parts`),
the same one the python-control loop (`rtcontrol.loops.python_control`) is built from: one
loop over the samples calls, in the order ``input_output_response``
evaluates them (all outputs from the states, then every update), the
*same* kernels the blocks call, with the arguments their settings objects
give: `zoh_step` / `oscillator_zoh` or `duffing_rk4` for the plant,
`oe_update`, `arx_update`, `sliding_step` or `window_fit_step` for the estimator (or
`pll_signals` / `pll_update` for the PLL baseline in place of estimator,
safety, observer and controller),
`energy_hold_update` or `rate_hold_update` and `hold_output` for the safety logic, `luenberger_update` or
`high_gain_update` for the observer, `matching_update` or `duffing_update`
and `controller_output` for the controller. Nothing is re-implemented here
and no python-control system is built: the driver only wires signals, as
``interconnect`` does, so both engines give the same numbers
(tests/test_fast.py).

With numba installed (``pip install rtcontrol[fast]``) the driver and the
kernels are compiled (`rtcontrol._jit`); without it the same code runs as
plain Python. `simulate_batch` runs many seeds or settings and returns one
`TrackingResult` per run, with the signals, names and CSV of a single run.

Engines (``engine=``, CLI ``--engine``): ``'python-control'`` (the
reference, every estimator), ``'fast'`` (what `rtcontrol.loops.registry.LOOPS`
lists as compiled), ``'auto'`` (default): ``'fast'`` where it applies, else
``'python-control'``.
"""

from __future__ import annotations

import sys as _sys
import time as _time
from typing import NamedTuple

import control as ct
import numpy as np

from ..reporter import show_progress
from .._jit import HAVE_NUMBA, jit, jit_inline, plan_update
from .._validation import check_integer
from .results import TrackingResult
from .assembly import INSTRUMENT, loop_parts
from ..blocks.controllers import controller_output, duffing_update, matching_update
from ..errors import SimulationError, check_finite_signals
from ..estimators.modulating import duffing_estimates
from .python_control import LOOP_INPUTS, _progress
from ..blocks.observers import high_gain_update, luenberger_update
from ..blocks.plants import duffing_rk4
from ..blocks.pll import pll_signals, pll_update
from .registry import ENGINES, check_scenario, loop_kind, resolve, resolve_engine
from ..blocks.actuator import applied_force, saturated
from ..blocks.gate import gate_fit, gate_output, gate_stuck, gate_update
from ..blocks.health import health_output, health_update, sensor_health_update
from ..blocks.safety import energy_hold_update, hold_output, rate_hold_update, tracked_se
from ..sampling import oscillator_zoh, zoh_step
from .scenarios import DuffingScenario, LinearScenario
from ..blocks.sensor import sensor_output

__all__ = ["ENGINES", "HAVE_NUMBA", "resolve_engine", "simulate_batch",
           "simulate_duffing_fast", "simulate_linear_fast", "simulate_run"]

class SamplePlan(NamedTuple):
    """The blocks' settings one sample of an adaptive loop reads (each block's
    ``args()`` or ``output_args()``, `_sample_plan`): the gate's (its
    update's arguments, its ``mask``), the actuator's, the estimator's
    update and the reading of its outputs (a state slice, or the arguments
    of `duffing_estimates`), the routing `_route`, the safety logic's update
    and outputs, the observer's, the controller's update and outputs, the
    health block's update (empty: the loop has none)."""

    gate: tuple
    actuator: tuple
    estimator: tuple
    estimator_out: tuple
    route: tuple
    safety: NamedTuple
    safety_out: tuple
    observer: tuple
    controller: tuple
    controller_out: tuple
    health: tuple


@jit
def _record_states(X, j, states):
    """Write the loop states into column j of `X` (if it has columns), block by
    block in loop order."""
    if X.shape[1]:
        off = 0
        for blk in states:
            for i in range(blk.shape[0]):
                X[off + i, j] = blk[i]
            off += blk.shape[0]


@jit
def _record(Y, j, k, y, xp, true, out, rows):
    """Write column j of the signals `Y`: y, the plant's x, v, the true
    parameters (sample k of each array in `true`) and the sample's signals
    `out`, each to its row in `rows` (`_layout`: derived from the loop's
    signal names)."""
    Y[rows[0], j], Y[rows[1], j], Y[rows[2], j] = y, xp[0], xp[1]
    r = 3
    for values in true:
        Y[rows[r], j] = values[k]
        r += 1
    for i in range(out.shape[0]):
        Y[rows[r + i], j] = out[i]


@jit_inline
def _pick(a, index):
    """``a[index]`` for a tuple of indices, as a new array."""
    out = np.empty(len(index))
    for i in range(len(index)):
        out[i] = a[index[i]]
    return out


@jit_inline
def _write_signals(out, pos, u, xhat, vhat, est, filt, sat, ok):
    """The signals of a sample, (u, xhat, vhat, *est, *filt, sat, ok), each
    to its place in `out` (``pos``, `_route`: derived from the names)."""
    out[pos[0]], out[pos[1]], out[pos[2]] = u, xhat, vhat
    n = est.shape[0]
    for i in range(n):
        out[pos[3 + i]] = est[i]
    for i in range(filt.shape[0]):
        out[pos[3 + n + i]] = filt[i]
    out[pos[3 + n + filt.shape[0]]] = sat
    out[pos[4 + n + filt.shape[0]]] = ok


@jit_inline
def _gate(y, xg, xhat, o, gate_args):
    """The gate of a sample (`rtcontrol.blocks.gate`): (y_used, ok, y_fit,
    stuck), its state advanced in place; `gate_args` is (its output's
    arguments, its update's, its ``mask``, its stuck test's), y_fit what
    estimator and safety read (`gate_fit`), `o` the estimator's sensor offset
    (0: none). A non-finite y is a lost sample."""
    out_args, args, mask, stuck_args = gate_args
    y_used, ok = gate_output(xg, y, False, xhat, *out_args, o)
    stuck = gate_stuck(xg, y, False, *stuck_args)
    gate_update(xg, y, False, xhat, *args, o)
    return y_used, ok, gate_fit(y_used, ok, mask), stuck


@jit_inline
def _linear_sample(t, y, xg, xh, xe, xs, xo, xc, plan, out):
    """One sample of the linear loop without its plant (`plan`: its
    `SamplePlan`).

    Outputs from the states (as ``input_output_response``: they depend on no
    input) into `out` = (u, xhat, vhat, m_hat, d_hat, c_hat, cond, valid,
    m_se, d_se, c_se, w0_se, m_f, d_f, c_f, held, sat, ok, then offset_hat,
    offset_se where the estimator has them and fault; the loop's
    ``sample_outputs``), the health block's ``fault`` (a fault: the safety
    logic reads valid 0 and holds), then every block's update with the
    gate's ``y_used`` (`y`, or the observer's prediction where y is lost (not
    finite) or gated): the observer predicts there, while estimator and
    safety logic get NaN, which their windows leave out (weight 0). The
    estimator's update is the kernel its plan names (`plan_update`: `arx_update`
    or `oe_update`), its outputs at ``xe[e0:e1]`` (``plan.estimator_out``),
    read by name through ``plan.route`` (`_route`). The states are advanced
    in place (no array is returned: a caller in Python pays for each one);
    returns u.
    """
    e0, e1 = plan.estimator_out
    est = xe[e0:e1]
    filt = hold_output(xs, *plan.safety_out)
    u = controller_output(xc, t, *plan.controller_out)
    hat, i_valid, _, se, pos, par, xv, i_offset, i_fault = plan.route  # (no cond)
    m_f, d_f, c_f = filt[par[0]], filt[par[1]], filt[par[2]]
    xhat, vhat = xo[xv[0]], xo[xv[1]]
    o = est[i_offset] if i_offset >= 0 else 0.0  # subtracted by the gate
    y_used, ok, y_fit, stuck = _gate(y, xg, xhat, o, plan.gate)
    fault = health_output(xh, stuck)
    _write_signals(out, pos, u, xhat, vhat, est, filt, saturated(u, *plan.actuator), ok)
    if i_fault >= 0:
        out[i_fault] = fault
    cand = _pick(est, hat)
    health_update(xh, y_fit, u, xhat, vhat, m_f, d_f, c_f, cand[0], cand[2],
                  est[i_valid], *plan.health)
    valid = est[i_valid] if fault == 0 else 0.0  # a fault: the trusted values held
    se_rel = tracked_se(cand, _pick(est, se))
    xe_n = plan_update(xe, y_fit, u, plan.estimator[0])
    xs[:] = energy_hold_update(xs, y_fit, u, cand, valid, se_rel, plan.safety)
    xe[:] = xe_n
    xo_n = luenberger_update(xo, y_used, u, m_f, d_f, c_f, *plan.observer)
    xc[:] = matching_update(xc, t, xhat, vhat, m_f, d_f, c_f, *plan.controller)
    xo[:] = xo_n
    return u


@jit
def _linear_run(timepts, noise, lost, true, states, plant_args, sensor_args,
                sample_args, rows, Y, X, k0):
    """Advance the linear loop over ``timepts`` (samples k0 ... k0 + n - 1):
    per sample the sensed position (`sensor_output` of the disturbance
    `noise` and the `lost` samples), `_linear_sample`, the plant's ZOH step
    with the applied force (its matrices recomputed where the true
    parameters (m, d, c) = `true` change). `states`: the blocks' states in
    loop order, the plant's first; `sample_args`: `_linear_sample`'s
    settings (`_linear_args`). Signals go to column k0 + k of `Y`,
    states to `X` if it has columns. The controller-side states are
    advanced in place; returns all states after the last update.
    """
    xp, xg, xh, xe, xs, xo, xc = states
    m_true, d_true, c_true = true
    plan, = sample_args
    dt = plant_args[0]
    out = np.empty(Y.shape[0] - 6)  # the sample's signals: all but y, x, v, m, d, c
    Phi, Gamma = oscillator_zoh(m_true[0], d_true[0], c_true[0], dt)
    for k in range(timepts.shape[0]):
        t = timepts[k]
        y = sensor_output(xp[0], noise[k], lost[k], *sensor_args)
        _record_states(X, k0 + k, (xp, xg, xh, xe, xs, xo, xc))
        u = _linear_sample(t, y, xg, xh, xe, xs, xo, xc, plan, out)
        _record(Y, k0 + k, k, y, xp, true, out, rows)
        if k > 0 and (m_true[k] != m_true[k - 1] or d_true[k] != d_true[k - 1]
                      or c_true[k] != c_true[k - 1]):  # a parameter step
            Phi, Gamma = oscillator_zoh(m_true[k], d_true[k], c_true[k], dt)
        xp = zoh_step(Phi, Gamma, xp, applied_force(u, plan.actuator[1]))
    return xp, xg, xh, xe, xs, xo, xc


@jit_inline
def _duffing_sample(t, y, xg, xh, xe, xs, xo, xc, plan, out):
    """One sample of the Duffing loop (Section 4) without its plant; see
    `_linear_sample`. `out` = (u, xhat, vhat, a2_hat, a3_hat, cond, valid,
    a2_se, a3_se, a2_f, a3_f, held, sat, ok, then offset_hat, offset_se
    where the estimator has them (the gate subtracts offset_hat), and fault:
    the health block's stuck sensor and collapse (`sensor_health_update`; a
    fault: the safety logic reads valid 0 and holds). The states are
    advanced in place; returns u."""
    est = duffing_estimates(xe, *plan.estimator_out)  # a2_hat, ..., *_se[, offset]
    filt = hold_output(xs, *plan.safety_out)
    u = controller_output(xc, t, *plan.controller_out)
    hat, i_valid, i_cond, se, pos, par, xv, i_offset, i_fault = plan.route
    a2_f, a3_f = filt[par[0]], filt[par[1]]
    xhat, vhat = xo[xv[0]], xo[xv[1]]
    o = est[i_offset] if i_offset >= 0 else 0.0  # subtracted by the gate
    y_used, ok, y_fit, stuck = _gate(y, xg, xhat, o, plan.gate)
    fault = health_output(xh, stuck)
    _write_signals(out, pos, u, xhat, vhat, est, filt, saturated(u, *plan.actuator), ok)
    if i_fault >= 0:
        out[i_fault] = fault
    sensor_health_update(xh, y_fit, u, *plan.health)
    plan_update(xe, y_fit, u, plan.estimator[0])  # in place: the windows are not copied
    cand = _pick(est, hat)
    valid, cond = est[i_valid], est[i_cond]  # the rate rule reads cond
    valid = valid if fault == 0 else 0.0  # a fault: the trusted values held
    xs[:] = rate_hold_update(xs, y_fit, u, cand, valid, cond,
                             tracked_se(cand, _pick(est, se)), plan.safety)
    xo_n = high_gain_update(xo, y_used, u, a2_f, a3_f, *plan.observer)
    xc[:] = duffing_update(xc, t, xhat, vhat, a2_f, a3_f, *plan.controller)
    xo[:] = xo_n
    return u


@jit
def _duffing_run(timepts, noise, lost, true, states, plant_args, sensor_args,
                 sample_args, rows, Y, X, k0):
    """Advance the Duffing loop over ``timepts``; see `_linear_run` (`true`:
    the series of a2, a3). The states are advanced in place: the caller's
    arrays are modified."""
    xp, xg, xh, xe, xs, xo, xc = states
    a2_true, a3_true = true
    plan, = sample_args
    D, eps, dt, substeps = plant_args
    out = np.empty(Y.shape[0] - 5)  # the sample's signals: all but y, x, v, a2, a3
    for k in range(timepts.shape[0]):
        t = timepts[k]
        y = sensor_output(xp[0], noise[k], lost[k], *sensor_args)
        _record_states(X, k0 + k, (xp, xg, xh, xe, xs, xo, xc))
        u = _duffing_sample(t, y, xg, xh, xe, xs, xo, xc, plan, out)
        _record(Y, k0 + k, k, y, xp, true, out, rows)
        xp = duffing_rk4(xp, applied_force(u, plan.actuator[1]), D, eps, a2_true[k],
                         a3_true[k], dt, substeps)
    return xp, xg, xh, xe, xs, xo, xc


@jit_inline
def _pll_sample(t, y, xg, xl, gate_args, act_args, pll_out_args, pll_args, io, out):
    """One sample of the linear loop with the PLL + AGC baseline
    (`rtcontrol.blocks.pll`) without its plant; see `_linear_sample`. The PLL's
    outputs (`pll_signals`: u, xhat, vhat, the estimates, held) from its
    state `xl`, the gate's from y and the lock-in's xhat, then the PLL's
    update with the gate's ``y_used``, ``ok``; ``io`` the places of u, xhat,
    sat and ok among the outputs (`_pll_args`). Returns u."""
    i_u, i_xhat, i_sat, i_ok = io
    pll_signals(xl, out, *pll_out_args)
    y_used, ok, _, _ = _gate(y, xg, out[i_xhat], 0.0, gate_args)
    out[i_sat], out[i_ok] = saturated(out[i_u], *act_args), ok
    xl[:] = pll_update(xl, y_used, ok, *pll_args)
    return out[i_u]


@jit
def _pll_run(timepts, noise, lost, true, states, plant_args, sensor_args, sample_args,
             rows, Y, X, k0):
    """Advance the linear loop with the PLL over ``timepts``; see
    `_linear_run` (same plant, sensor and records; `_pll_sample` with its
    settings `sample_args` (`_pll_args`) in place of `_linear_sample`)."""
    xp, xg, xl = states
    m_true, d_true, c_true = true
    gate_args, act_args, pll_out_args, pll_args, io = sample_args
    dt = plant_args[0]
    out = np.empty(Y.shape[0] - 6)
    Phi, Gamma = oscillator_zoh(m_true[0], d_true[0], c_true[0], dt)
    for k in range(timepts.shape[0]):
        t = timepts[k]
        y = sensor_output(xp[0], noise[k], lost[k], *sensor_args)
        _record_states(X, k0 + k, (xp, xg, xl))
        u = _pll_sample(t, y, xg, xl, gate_args, act_args, pll_out_args, pll_args, io,
                        out)
        _record(Y, k0 + k, k, y, xp, true, out, rows)
        if k > 0 and (m_true[k] != m_true[k - 1] or d_true[k] != d_true[k - 1]
                      or c_true[k] != c_true[k - 1]):  # a parameter step
            Phi, Gamma = oscillator_zoh(m_true[k], d_true[k], c_true[k], dt)
        xp = zoh_step(Phi, Gamma, xp, applied_force(u, act_args[1]))
    return xp, xg, xl


def _sample_kernel(parts):
    """(per-sample kernel without the plant, its state blocks) of a loop
    description (`rtcontrol.loops.tracker`): the kernel its registry entry names
    (`rtcontrol.loops.registry.LoopKind.kernels`), its blocks those of the
    description with state, but the instrument's (`INSTRUMENT`), in loop
    order."""
    sample = resolve(parts.kind.kernels[parts.estimator][1])
    return sample, tuple(b for b in parts.state_blocks() if b not in INSTRUMENT)


def _sample_names(parts) -> list:
    """The names of what the loop's sample kernel writes to `out`: the
    registry's function of the description where it names one, else the
    loop's `sample_outputs`."""
    entry = parts.kind.kernels[parts.estimator]
    return resolve(entry[3])(parts) if len(entry) > 3 else parts.sample_outputs


def _sample_args(parts) -> tuple:
    """Settings arguments of the loop's sample kernel after the states, before
    `out`: the blocks' `args()` of the description `parts`."""
    return resolve(parts.kind.kernels[parts.estimator][2])(parts)


def _hardware_args(st) -> tuple:
    """The gate's (its output's and update's arguments, its mask) and the
    actuator's."""
    gate = st["gate"]
    return ((gate.output_args(), gate.args(), gate.mask, gate.stuck_args()),
            st["actuator"].args())


def _pll_args(parts) -> tuple:
    """`_pll_sample`'s settings: gate, actuator, the PLL's outputs and update,
    and the places of u, xhat, sat and ok among the loop's sample outputs (the
    PLL writes its signals in place: they must be the first of them, checked
    here by name)."""
    st = parts.settings
    names, signals = parts.kind.sample_outputs, st["pll"].output_labels()
    if names[:len(signals)] != signals:
        raise RuntimeError("the PLL's signals are not the loop's sample outputs")
    io = tuple(names.index(s) for s in ("u", "xhat", "sat", "ok"))
    return (*_hardware_args(st), st["pll"].output_args(), st["pll"].args(), io)


def _route(parts) -> tuple:
    """Where the compiled sample reads and writes signals, derived from the
    port names the blocks' settings declare (``input_labels``,
    ``output_labels``, as their python-control blocks do): the indices among
    the estimator's outputs of the raw estimates, ``valid`` and ``cond`` the
    safety reads (-1: not read), of the standard errors (``<q>_se`` of the
    loop's `se_names`), the place in the loop's sample outputs of each
    signal the sample writes (u, xhat, vhat, the estimator's outputs, the
    safety's, sat, ok), the indices among the safety's outputs of the used
    parameters controller and observer read (in the order of the
    controller's inputs; the observer reads the same, in the same order), and
    those of xhat, vhat in the observer's state (its outputs)."""
    st = parts.settings
    est, reads = st["estimator"].output_labels(), st["safety"].input_labels()
    hat = tuple(est.index(s) for s in reads if s in est and s.endswith("_hat"))
    i_cond = est.index("cond") if "cond" in reads else -1
    se = tuple(est.index(f"{q}_se") for q in parts.kind.se_names)
    filt = st["safety"].output_labels()
    written = ["u", "xhat", "vhat", *est, *filt, "sat", "ok"]
    pos = np.array([parts.sample_outputs.index(s) for s in written], np.int64)
    used = [s for s in st["controller"].input_labels() if s in filt]
    if [s for s in st["observer"].input_labels() if s in filt] != used:
        raise RuntimeError("observer and controller read the used parameters in "
                           "another order")
    obs = st["observer"]
    xv = tuple(obs.state_labels().index(s) for s in obs.output_labels())
    i_offset = est.index("offset_hat") if st["gate"].offsets else -1
    i_fault = parts.sample_outputs.index("fault") if "health" in st else -1
    return (hat, est.index("valid"), i_cond, se, pos, tuple(filt.index(s) for s in used),
            xv, i_offset, i_fault)


def _layout(parts) -> np.ndarray:
    """The row of `Y` (the loop's signals) of each value `_record` writes:
    y, x, v, the true parameters, then the sample's outputs."""
    order = ["y", "x", "v", *parts.kind.parameters, *parts.sample_outputs]
    return np.array([parts.signals.index(s) for s in order], np.int64)


def _sample_plan(parts, estimator_out: tuple) -> tuple:
    """The `SamplePlan` of an adaptive loop's description `parts` (as the
    one argument of its sample kernel), the estimator's outputs read with
    `estimator_out`."""
    st = parts.settings
    return (SamplePlan(*_hardware_args(st), st["estimator"].args(), estimator_out,
                       _route(parts), st["safety"].args(), st["safety"].output_args(),
                       st["observer"].args(), st["controller"].args(),
                       st["controller"].output_args(),
                       st["health"].args() if "health" in st else ()),)


def _duffing_args(parts) -> tuple:
    """`_duffing_sample`'s settings: the estimator's outputs converted by
    `duffing_estimates`."""
    return _sample_plan(parts, parts.settings["estimator"].output_args())


def _linear_args(parts) -> tuple:
    """`_linear_sample`'s settings: the estimator's outputs, a slice of its
    state."""
    out = parts.settings["estimator"].outputs
    return _sample_plan(parts, (out.start, out.stop))


def _not_compiled(kernel) -> bool:
    """Whether numba has not compiled `kernel` yet, in this process or its
    cache (no cache index on disk): its first call will compile it."""
    if not HAVE_NUMBA or kernel.signatures:
        return False
    try:
        import os

        return not os.path.exists(kernel._cache._cache_file._index_path)
    except AttributeError:  # another numba: say nothing
        return False


class _Plan:
    """Everything the driver needs for one scenario and estimator, built once
    from its loop description (`rtcontrol.loops.assembly.loop_parts`): the blocks'
    initial states and kernel arguments, the true-parameter series."""

    def __init__(self, scenario, estimator: str | None = None):
        self.parts = parts = loop_parts(scenario, estimator)
        self.scenario, self.estimator = scenario, parts.estimator
        self.kind = parts.kind
        self.signals = list(parts.signals)
        refusal = parts.kind.compiled_refusal(parts.estimator, scenario)
        if refusal is not None:
            resolve_engine("fast", parts.kind.name, parts.estimator, scenario)  # raises
        st = parts.settings
        x = parts.initial_states()
        _, blocks = _sample_kernel(parts)
        self.x0 = [x[b] for b in ("plant", *blocks)]
        self.state_labels = parts.state_labels()
        self.sysname = parts.name
        self.timepts = scenario.timepts
        self.series = st["plant"].true_series(self.timepts)
        args = _sample_args(parts)
        self.kernel = resolve(self.kind.kernels[parts.estimator][0])
        self.sensor = st["sensor"]
        self.args = (st["plant"].args(), st["sensor"].args(), args, _layout(parts))

    def run(self, noise_values, lost, *, record_states: bool, progress: bool,
            chunks: int, stream):
        T = self.timepts
        Y = np.empty((len(self.signals), T.size))
        X = np.empty((sum(x.size for x in self.x0), T.size if record_states else 0))
        state = [x.copy() for x in self.x0]
        edges = np.unique(np.linspace(0, T.size, chunks + 1).astype(int))
        compiling = progress and _not_compiled(self.kernel)
        if compiling:
            stream.write("rtcontrol: compiling the loop's kernels (once: they are "
                         "cached for the next runs) ...\n")
            stream.flush()
            t0 = _time.perf_counter()
        for i, (a, b) in enumerate(zip(edges[:-1], edges[1:])):
            try:
                with np.errstate(all="ignore"):
                    state = self.kernel(T[a:b], noise_values[a:b], lost[a:b],
                                        tuple(v[a:b] for v in self.series),
                                        tuple(state), *self.args, Y, X, a)
            except (ValueError, OverflowError, ZeroDivisionError,
                    FloatingPointError) as exc:  # interpreted kernels raise
                raise SimulationError(T[a], T[b - 1], exc) from exc
            check_finite_signals(Y[:, a:b], T[a:b], self.signals, T[a], T[b - 1], "fast")
            if compiling and i == 0:
                stream.write(f"rtcontrol: compiled in {_time.perf_counter() - t0:.0f} s\n")
            if progress:
                _progress((i + 1) / (len(edges) - 1), stream)
        return Y, (X if record_states else None)

    def disturbance(self, noise: float, seed):
        """The sensor's disturbance and lost samples of a run."""
        return self.sensor.disturbance(self.timepts.size, noise, seed)

    def result(self, Y, X, w, lost, *, noise, seed) -> TrackingResult:
        resp = ct.TimeResponseData(
            self.timepts, Y, X, np.vstack([w, lost.astype(float)]),
            output_labels=list(self.signals),
            state_labels=self.state_labels if X is not None else None,
            input_labels=list(LOOP_INPUTS), sysname=self.sysname,
            title="Input/output response for " + self.sysname + " (fast engine)",
            issiso=False, plot_inputs=False)
        return TrackingResult(resp, scenario=self.scenario, estimator=self.estimator,
                              noise=noise, seed=seed,
                              parameters=self.scenario.parameters)


def _simulate_fast(scenario, estimator, *, noise=0.0, seed=None, progress=None,
                   chunks=20, record_states=True) -> TrackingResult:
    chunks = check_integer("chunks", chunks, 1)
    plan = _Plan(scenario, estimator)
    w, lost = plan.disturbance(noise, seed)
    stream = _sys.stderr
    show = show_progress(progress, stream)
    Y, X = plan.run(w, lost, record_states=record_states, progress=show,
                    chunks=chunks, stream=stream)
    return plan.result(Y, X, w, lost, noise=noise, seed=seed)


def simulate_linear_fast(
    scenario: LinearScenario | None = None,
    *,
    estimator: str = "arx",
    noise: float = 0.0,
    seed: int | None = None,
    progress: bool | None = None,
    chunks: int = 20,
    record_states: bool = True,
) -> TrackingResult:
    """Simulate the linear loop with the compiled driver.

    Parameters
    ----------
    scenario : LinearScenario, optional
        Default: Table 1.
    estimator : {'arx', 'oe'}, optional
        The paper's ARX estimator (default, for the paper's figures) or the
        output-error estimator (the default of `simulate_run`).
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
    return _simulate_fast(scenario, estimator, noise=noise, seed=seed,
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
    """Simulate the Duffing loop (Table 2, modulating estimator) with the
    compiled driver; see `simulate_linear_fast`. Every weighting family and
    solver (Table 2's cosines with least squares by the sliding integrals,
    the others by a window solve per sample); same signals as
    `simulate_duffing`."""
    scenario = DuffingScenario() if scenario is None else scenario
    return _simulate_fast(scenario, "modulating", noise=noise, seed=seed,
                          progress=progress, chunks=chunks,
                          record_states=record_states)


def simulate_run(scenario=None, *, estimator: str | None = None,
                 engine: str = "auto", **kw) -> TrackingResult:
    """One run of `scenario`'s loop on the engine `resolve_engine` picks.

    `scenario` is a LinearScenario (default: Table 1), a DuffingScenario or
    a TwoMassScenario (`rtcontrol.loops.twomass`);
    `estimator` defaults to the loop's (`rtcontrol.loops.registry.LOOPS`);
    `kw` as in `simulate_linear` (noise, seed, progress, chunks).
    """
    scenario = LinearScenario() if scenario is None else check_scenario(scenario)
    kind = loop_kind(scenario)
    estimator = kind.default if estimator is None else estimator
    if resolve_engine(engine, kind.name, estimator, scenario) == "fast":
        return resolve(kind.fast)(scenario, estimator, **kw)
    return resolve(kind.simulate)(scenario, estimator=estimator, **kw)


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
        Default: the loop's (`rtcontrol.loops.registry.LOOPS`).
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
    base = LinearScenario() if scenario is None else check_scenario(scenario)
    kind = loop_kind(base)
    estimator = kind.default if estimator is None else estimator
    seeds, settings = list(seeds), [dict(st) for st in settings]
    if not seeds or not settings:
        raise ValueError("seeds and settings must not be empty")
    stream = _sys.stderr
    show = show_progress(progress, stream)
    total, done, results = len(seeds) * len(settings), 0, []
    for st in settings:
        level = float(st.pop("noise", noise))
        sc = base.replace(**st) if st else base
        fast = resolve_engine(engine, kind.name, estimator, sc) == "fast"
        # the SISO loops' plan is built once per setting; another loop's fast
        # run (the two-mass loop's) builds its own
        plan = (_Plan(sc, estimator) if fast and resolve(kind.fast) is _simulate_fast
                else None)
        for seed in seeds:
            if fast and plan is None:
                results.append(resolve(kind.fast)(sc, estimator, noise=level, seed=seed,
                                                  progress=False,
                                                  record_states=record_states))
            elif plan is not None:
                w, lost = plan.disturbance(level, seed)
                Y, X = plan.run(w, lost, record_states=record_states, progress=False,
                                chunks=1, stream=stream)
                results.append(plan.result(Y, X, w, lost, noise=level, seed=seed))
            else:
                results.append(resolve(kind.simulate)(
                    sc, estimator=estimator, noise=level, seed=seed, progress=False))
            done += 1
            if show:
                _progress(done / total, stream)
    return results
