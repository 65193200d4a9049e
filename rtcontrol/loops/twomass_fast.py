"""Compiled driver of the two-mass loop: the blocks' kernels in one loop.

Built from the loop's description (`rtcontrol.loops.assembly.loop_parts`), as
the python-control loop (`rtcontrol.loops.twomass`) is: one loop over the
samples calls, in the order ``input_output_response`` evaluates them (all
outputs from the states, then every update), the same kernels the blocks
call, with the arguments their settings give: the plant's exact ZOH
(`zoh_step_vector`, the matrices of `TwoMassPlantSettings.zoh_segments`), the
sensor and the innovation gate per channel (`sensor_output`, the gate's kernels
through `rtcontrol.loops.compiled._gate`), the output-error fit
(`rtcontrol.estimators._mimo_fit.mimo_oe_update`), the hold, observer and
controller kernels of `rtcontrol.blocks.modal`, the model in use
(`rtcontrol._modal.model_refresh`: rebuilt only when it changes), the
actuator per force (`applied_force`). Both engines
give the same numbers (tests/test_twomass_fast.py). `_twomass_sample` is the
loop without its plant: the Tracker's (`rtcontrol.loops.tracker`).

A channel whose y the gate does not use (lost, not finite, or rejected as a
spike) is left out of the estimator's window (a zero row,
`rtcontrol.estimators._mimo_fit.window_residual`) and replaced by the
observer's prediction in the observer: no innovation there.
"""

from __future__ import annotations

import math
import sys as _sys
from typing import NamedTuple

import numpy as np

from .._jit import jit, jit_inline
from .._modal import MODEL_SIZE, model_refresh
from ..blocks.actuator import applied_force, saturated
from ..blocks.modal import (modal_controller_output, modal_controller_update,
                            modal_hold_update, modal_observer_update)
from ..blocks.sensor import sensor_output
from .compiled import _gate, _hardware_args
from ..estimators._mimo_fit import N_OUT, WIRE_INF, mimo_oe_update
from ..sampling import zoh_step_vector

__all__ = ["TwoMassPlan", "simulate_twomass_fast"]

class TwoMassPlan(NamedTuple):
    """The blocks' settings one sample reads (each block's ``args()``): the
    gate's (its output's and update's arguments, its mask), the actuator's
    (u_max, u_hidden_max), the estimator's, the hold's, the observer's (dt,
    obs_ratio), the controller's update and output."""

    gate: tuple
    actuator: tuple
    estimator: NamedTuple
    hold: tuple
    observer: tuple
    controller: tuple
    controller_out: tuple


def sample_outputs(parts) -> list:
    """What one sample writes, derived from the blocks' ports: the forces, the
    observer's outputs, the estimator's, the hold's, the gate's ``ok<c>``
    (1: that channel's y was used) and the actuator's ``sat<c>``."""
    st = parts.settings
    gate, act = st["gate"].output_labels(), st["actuator"].output_labels()
    return (st["controller"].output_labels() + st["observer"].output_labels()
            + st["estimator"].output_labels() + st["safety"].output_labels()
            + [s for s in gate if s.startswith("ok")]
            + [s for s in act if s.startswith("sat")])


def _twomass_args(parts) -> tuple:
    """`_twomass_sample`'s arguments after the states: the model in use (a
    fresh one, built at the first sample: `model_refresh`) and the
    `TwoMassPlan`."""
    st = parts.settings
    return (np.full(MODEL_SIZE, np.nan),
            TwoMassPlan(*_hardware_args(st),
                        st["estimator"].args(), st["safety"].args(), st["observer"].args(),
                        st["controller"].args(), st["controller"].output_args()))


@jit_inline
def _wire(v: float) -> float:
    return v if math.isfinite(v) else WIRE_INF


@jit_inline
def _twomass_sample(t, y1, y2, xg, xe, xs, xo, xc, xm, plan, out):
    """One sample of the two-mass loop without its plant (`plan`: its
    `TwoMassPlan`): the outputs from the states into `out` (`sample_outputs`),
    then every block's update; the states are advanced in place; returns
    (u1, u2). `xm` is the model in use (`model_refresh`). A y that is not
    finite is a lost sample of its channel."""
    u1, u2 = modal_controller_output(xc, t, plan.controller_out[0], plan.controller_out[1],
                                     plan.controller_out[2])
    # each channel's gate: the observer reads y_used (its prediction where the
    # sample is not used), the estimator y_fit (NaN there: left out)
    y1u, ok1, y1e, _ = _gate(y1, xg[0:4], xo[0], 0.0, plan.gate)
    y2u, ok2, y2e, _ = _gate(y2, xg[4:8], xo[1], 0.0, plan.gate)
    mem = xe.shape[0] - N_OUT
    out[0], out[1] = u1, u2
    for i in range(4):
        out[2 + i] = xo[i]
    for i in range(N_OUT):
        out[6 + i] = _wire(xe[mem + i])
    for i in range(8):
        out[6 + N_OUT + i] = xs[i]
    out[14 + N_OUT], out[15 + N_OUT] = ok1, ok2
    out[16 + N_OUT] = saturated(u1, plan.actuator[0], plan.actuator[1])
    out[17 + N_OUT] = saturated(u2, plan.actuator[0], plan.actuator[1])
    theta = xs[:7].copy()  # the model in use before the updates
    est = out[6:6 + N_OUT]
    fit = est[:7].copy()
    w_se, zeta_se = est[15:17].copy(), est[17:19].copy()
    fitted, consistent = est[39] > 0.5, est[41] > 0.5
    mimo_oe_update(xe, u1, u2, y1e, y2e, plan.estimator)
    xs[:] = modal_hold_update(xs, fit, w_se, zeta_se, fitted, consistent, plan.hold[0],
                              plan.hold[1], plan.hold[2])
    model_refresh(xm, theta, plan.observer[0], plan.observer[1])
    Phi = xm[7:23].copy().reshape((4, 4))
    Gam = xm[23:31].copy().reshape((4, 2))
    Lo = xm[31:39].copy().reshape((4, 2))
    shapes = xm[41:45].copy().reshape((2, 2))
    xo_n = modal_observer_update(xo, y1u, y2u, u1, u2, Phi, Gam, Lo)
    q, v = xo[:2].copy(), xo[2:].copy()
    xc_n = modal_controller_update(xc, t, q, v, theta, shapes, *plan.controller)
    xc[:] = xc_n
    xo[:] = xo_n
    return u1, u2


@jit
def _twomass_run(timepts, noise, lost, true, segment, Phis, Gams, states, sensor_args,
                 sample_args, Y, k0):
    """Advance the two-mass loop over ``timepts`` (samples k0 ...): per sample
    the sensed positions (`sensor_output` of the disturbance `noise` and the
    lost samples `lost`, 2 x n each), `_twomass_sample`, the plant's ZOH step
    of its segment of constant true parameters (``Phis[segment[k]]``) with
    the applied forces. Signals to column k0 + k of `Y`:
    y1, y2, the plant's outputs (x1, x2, v1, v2, the true parameters `true`,
    7 x n), the sample's outputs. The states are advanced in place; returns
    the plant's state after the last sample."""
    xp, xg, xe, xs, xo, xc = states
    xm, plan = sample_args
    out = np.empty(Y.shape[0] - 13)
    u = np.empty(2)
    hidden = plan.actuator[1]
    for k in range(timepts.shape[0]):
        t = timepts[k]
        y1 = sensor_output(xp[0], noise[0, k], lost[0, k], sensor_args[0], sensor_args[1])
        y2 = sensor_output(xp[1], noise[1, k], lost[1, k], sensor_args[0], sensor_args[1])
        u1, u2 = _twomass_sample(t, y1, y2, xg, xe, xs, xo, xc, xm, plan, out)
        j = k0 + k
        Y[0, j], Y[1, j] = y1, y2
        for i in range(4):
            Y[2 + i, j] = xp[i]
        for i in range(7):
            Y[6 + i, j] = true[i, k]
        for i in range(out.shape[0]):
            Y[13 + i, j] = out[i]
        u[0], u[1] = applied_force(u1, hidden), applied_force(u2, hidden)
        s = segment[k]
        xp = zoh_step_vector(Phis[s], Gams[s], xp, u)
    return xp


def _state_blocks(parts) -> tuple:
    """The blocks with state the sample advances, in loop order."""
    from .compiled import _sample_kernel

    return _sample_kernel(parts)[1]


def _labels(parts) -> list:
    """The rows of the run's signals: y1, y2, the plant's outputs, the sample's."""
    return ["y1", "y2", *parts.settings["plant"].output_labels(), *sample_outputs(parts)]


def simulate_twomass_fast(s=None, estimator: str = "oe", *, noise: float = 0.0,
                          seed: int | None = None, progress: bool | None = None,
                          chunks: int = 20, record_states: bool = False):
    """Run the two-mass loop of `s` (default `TwoMassScenario()`) with the
    compiled driver; see `rtcontrol.loops.twomass.simulate_twomass` (same
    arguments, same `TwoMassResult`). `record_states` is accepted for the
    engines' common signature: a two-mass result carries no states."""
    from .._validation import check_choice, check_integer, check_nonnegative
    from ..errors import SimulationError, check_finite_signals
    from ..reporter import show_progress
    from .assembly import loop_parts
    from .compiled import _not_compiled
    from .python_control import _progress
    from .registry import LOOPS
    from .scenarios import TwoMassScenario
    from .twomass import TwoMassResult

    s = TwoMassScenario() if s is None else s
    check_choice("estimator", estimator, LOOPS["twomass"].estimators)
    noise = check_nonnegative("noise", noise)
    chunks = check_integer("chunks", chunks, 1)
    parts = loop_parts(s, estimator)
    st = parts.settings
    x = parts.initial_states()
    states = [np.array(x[b], float) for b in ("plant", *_state_blocks(parts))]
    T = s.timepts
    w, lost = st["sensor"].disturbance(T.size, noise, seed)
    true = np.ascontiguousarray(np.vstack(st["plant"].true_series(T)))
    segment, Phis, Gams = st["plant"].zoh_segments(T)
    labels = _labels(parts)
    Y = np.empty((len(labels), T.size))
    args = (st["sensor"].args(), _twomass_args(parts))
    stream = _sys.stderr
    show = show_progress(progress, stream)
    if show and _not_compiled(_twomass_run):
        stream.write("rtcontrol: compiling the loop's kernels (once: they are cached for "
                     "the next runs) ...\n")
    edges = np.unique(np.linspace(0, T.size, chunks + 1).astype(int))
    for i, (a, b) in enumerate(zip(edges[:-1], edges[1:])):
        try:
            with np.errstate(all="ignore"):
                states[0] = _twomass_run(T[a:b], np.ascontiguousarray(w[:, a:b]),
                                         np.ascontiguousarray(lost[:, a:b]),
                                         np.ascontiguousarray(true[:, a:b]), segment[a:b],
                                         Phis, Gams, tuple(states), *args, Y, a)
        except (ValueError, OverflowError, ZeroDivisionError, FloatingPointError,
                np.linalg.LinAlgError) as exc:
            raise SimulationError(T[a], T[b - 1], exc) from exc
        check_finite_signals(Y[:, a:b], T[a:b], labels, T[a], T[b - 1], "fast",
                             exempt=[f"y{c}" for c in s.channels])  # NaN where lost
        if show:
            _progress((i + 1) / (len(edges) - 1), stream)
    return TwoMassResult.from_signals(T, dict(zip(labels, Y)), s, noise, seed)
