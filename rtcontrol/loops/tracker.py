"""The loop without its plant, one sample at a time: an instrument's driver.

`Tracker` is one more driver of the loop description
(`rtcontrol.loops.assembly.loop_parts`): per sample ``u = tr.step(y)`` takes the
sensed position y at t_k and returns the force u to hold over
[t_k, t_{k+1}), the row alignment of the CSV contract; the two-mass loop takes
and returns pairs, ``(u1, u2) = tr.step((y1, y2))``. The estimators with a
compiled kernel (`oe`, `arx`, `modulating`, the two-mass `oe`) run the same
per-sample kernel as the compiled simulators (`rtcontrol.loops.compiled`,
`rtcontrol.loops.twomass_fast`), so a Tracker fed a plant step by step
reproduces the simulated loop bit for bit (and `pll`, the PLL baseline,
likewise); the EKF runs its python-control block.

A y that is NaN, inf or None is a lost sample: the estimator and the safety
logic skip it, the observer predicts (no innovation; the EKF its
prediction alone), the excitation continues; the row says ``lost``. In the
two-mass loop a channel is lost on its own (``lost1``, ``lost2``): the observer's
prediction stands in for it.
`checkpoint` returns a plain,
versioned, JSON-serialisable state and `Tracker.restore` resumes from it bit
for bit.
"""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np

from ..blocks.actuator import saturated
from .assembly import INSTRUMENT, evaluation_order, loop_parts
from .checkpoint import (CHECKPOINT_VERSION, check_checkpoint, check_last, check_states,
                         upgrade)
from .checkpoint import checksum
from .registry import loop_kind

__all__ = ["CHECKPOINT_VERSION", "Tracker"]

def _scenario_dict(scenario) -> dict:
    return {f.name: getattr(scenario, f.name) for f in dataclasses.fields(scenario)}


def _fast_call(kernel, args):
    """The compiled entry point of `kernel` for `args` (skips numba's type
    dispatch, ~3 us per call), or `kernel` itself when interpreted."""
    if not hasattr(kernel, "overloads"):
        return kernel
    import numba

    sig = tuple(numba.typeof(a) for a in args)
    kernel.compile(sig)  # or load from the cache; runs nothing
    entry = kernel.overloads.get(sig)
    return kernel if entry is None else entry.entry_point


class Tracker:
    """The resonance-tracking loop of `scenario` without its plant.

    Parameters
    ----------
    scenario : LinearScenario, DuffingScenario or TwoMassScenario, optional
        Settings of the loop (default: Table 1); its plant, schedule and
        t_sim are not used.
    estimator : str, optional
        Default: the loop's (`rtcontrol.loops.registry.LOOPS`).
    noise : float, optional
        Sensor noise standard deviation the EKF is tuned for.

    Attributes
    ----------
    k : int
        Samples taken so far.
    columns : list of str
        Names of `row`: ``t, u, y, xhat, vhat``, the raw estimates, the used
        estimates, ``held``, ``sat`` (the force sits at u_max),
        ``lost`` (1: the sample was not used, lost or rejected by the
        innovation gate, `rtcontrol.blocks.gate`); for the two-mass loop
        `rtcontrol.loops.registry.LoopKind.track_columns`.

    Examples
    --------
    >>> import rtcontrol as rt
    >>> tr = rt.Tracker(rt.LinearScenario(), estimator="arx")
    >>> u = tr.step(0.02)
    >>> tr.row["t"], tr.row["y"]
    (0.0, 0.02)
    """

    def __init__(self, scenario=None, *, estimator: str | None = None,
                 noise: float = 0.0):
        from .compiled import _sample_args, _sample_kernel, _sample_names
        from .scenarios import LinearScenario

        scenario = LinearScenario() if scenario is None else scenario
        self.scenario, self.noise = scenario, float(noise)
        self.kind = kind = loop_kind(scenario).require("track")
        self.parts = parts = loop_parts(scenario, estimator)
        self.estimator = parts.estimator
        self.columns = kind.track_columns
        self.channels = kind.channels
        self.dt = float(scenario.dt)
        self.k = 0
        x = parts.initial_states()
        if kind.compiled_refusal(parts.estimator, scenario) is not None:
            # the EKF, or settings the compiled kernels do not cover: the
            # python-control blocks of the same description, without the
            # instrument's, each from its declared state, in the order their
            # signals need
            from ..initial import initial_state

            blocks = [b for b in parts.blocks(self.noise) if b.name not in INSTRUMENT]
            self._blocks = evaluation_order(blocks, parts.feedthrough())
            self._names = [b.name for b in self._blocks]
            x = {b.name: initial_state(b, scenario) for b in self._blocks}
            self._kernel = None
        else:
            self._kernel, names = _sample_kernel(parts)
            self._names = list(names)
            self._args = _sample_args(parts)
        self._call = None
        # the sample kernel's outputs (u, xhat, vhat, *_hat, cond, valid, *_se,
        # *_f, held, sat, ok; two-mass: `rtcontrol.loops.twomass_fast.sample_outputs`)
        names = parts.sample_outputs if self._kernel is None else _sample_names(parts)
        self._index = {name: i for i, name in enumerate(names)}
        if "fault" in self._index:  # the health block's flags: the row's last column
            self.columns = self.columns + ["fault"]
        self._u = [self._index[f"u{c}"] for c in self.channels]
        self._out = np.full(len(self._index), np.nan)
        self._t = math.nan
        self._y = (math.nan,) * len(self.channels)
        self._states = [np.array(x[n], float) for n in self._names]

    # -- one sample -----------------------------------------------------------
    def step(self, y):
        """Take the sensed position at t_k; return the force over [t_k, t_{k+1}).

        A y that is None, NaN or inf (or not a number) is a lost sample.
        The force is always a finite number: where the loop's state gives
        none (a diverged loop), it is 0 and the row says ``held``. The
        two-mass loop takes (y1, y2), each lost on its own, and returns
        (u1, u2).

        Raises
        ------
        ValueError
            If a two-channel loop gets other than two values.
        """
        ys = self._read(y)
        t = self.k * self.dt
        if self._kernel is not None:
            if self._call is None:
                self._call = _fast_call(self._kernel, (t, *ys, *self._states,
                                                       *self._args, self._out))
            self._call(t, *ys, *self._states, *self._args, self._out)  # in place
        else:
            self._python_step(t, ys[0])
        u = [float(self._out[i]) for i in self._u]
        if not all(math.isfinite(v) for v in u):  # a state that gives no force: hold
            u = [0.0] * len(u)
            self._out[self._u] = 0.0
            self._out[self._index["held"]] = 1.0
        self._t, self._y = t, ys
        self.k += 1
        return u[0] if len(u) == 1 else tuple(u)

    def _read(self, y) -> tuple:
        """`y` as one float per channel (NaN where it is not a number)."""
        n = len(self.channels)
        if n > 1:
            if isinstance(y, (str, bytes)) or not hasattr(y, "__len__") or len(y) != n:
                raise ValueError(f"y must be {n} numbers (y1, y2) for the two-mass loop; "
                                 f"got y={y!r}")
        else:
            y = (y,)
        out = []
        for v in y:
            try:
                out.append(float(v))
            except (TypeError, ValueError):
                out.append(math.nan)
        return tuple(out)

    def _python_step(self, t, y):
        """The loop through its python-control blocks (the EKF, or settings the
        compiled kernels do not cover): every output in `evaluation_order`
        (from the states first; then the blocks whose outputs read their
        inputs, the gate's from y and xhat), then every update."""
        sig = {"y": y, "lost": 0.0}  # the gate takes a non-finite y as lost
        for blk, x in zip(self._blocks, self._states):
            u_in = np.array([sig.get(name, 0.0) for name in blk.input_labels], float)
            out = blk.outfcn(t, x, u_in, blk.params)
            sig.update(zip(blk.output_labels, np.atleast_1d(out)))
        new = []
        for blk, x in zip(self._blocks, self._states):
            u_in = np.array([sig[name] for name in blk.input_labels], float)
            new.append(np.asarray(blk.updfcn(t, x, u_in, blk.params), float))
        self._states = new
        act = self.parts.settings["actuator"].args()
        sig["sat"] = saturated(float(sig["u"]), *act)
        self._out[:] = [sig[name] for name in self._index]
        return sig["u"]

    @property
    def row(self) -> dict:
        """The last sample's row, keys `columns` (NaN before the first sample;
        the raw ``*_hat`` NaN while the estimator has no valid estimate)."""
        o, i = self._out, self._index
        # raw estimates NaN while not valid, as in `TrackingResult` and its CSV
        valid = o[i[self.kind.valid_signal]] != 0
        row = {"t": self._t, **{f"y{c}": y for c, y in zip(self.channels, self._y)}}
        for c in self.channels:
            if f"ok{c}" in i:
                row[f"lost{c}"] = 1.0 - o[i[f"ok{c}"]]
        for c in self.columns:
            if c not in row:
                row[c] = o[i[c]] if valid or not c.endswith("_hat") else math.nan
        return {c: float(row[c]) for c in self.columns}

    @property
    def fault(self) -> float:
        """The last sample's ``fault`` bits (`rtcontrol.blocks.health`: 1
        stuck sensor, 2 amplitude collapse, 4 distortion); 0 where the loop
        has no health block."""
        i = self._index.get("fault")
        v = self._out[i] if i is not None else 0.0
        return float(v) if math.isfinite(v) else 0.0

    # -- checkpoints ------------------------------------------------------------
    def checkpoint(self) -> dict:
        """A plain state (JSON-serialisable: lists, floats, strings) from which
        `restore` resumes bit for bit (`rtcontrol.loops.checkpoint`: the
        format, with a checksum over everything else)."""
        state = {
            "version": CHECKPOINT_VERSION,
            "loop": self.kind.name,
            "estimator": self.estimator,
            "noise": self.noise,
            "scenario": _scenario_dict(self.scenario),
            "k": self.k,
            "last": [self._t, *self._y, *[float(v) for v in self._out]],
            "states": {n: [float(v) for v in x]
                       for n, x in zip(self._names, self._states)},
        }
        # as JSON writes them: tuples (steps) are lists there
        state = json.loads(json.dumps(state, allow_nan=True))
        state["checksum"] = checksum(state)
        return state

    @classmethod
    def restore(cls, state: dict) -> "Tracker":
        """Rebuild a Tracker from `checkpoint`'s state, validated in full
        first (`rtcontrol.loops.checkpoint.check_checkpoint`).

        Raises
        ------
        ValueError
            Naming the field of `state` that is missing, of another type,
            out of range, or edited (checksum), or if it does not fit the
            loop.
        """
        ck = check_checkpoint(state)
        tr = cls(ck["scenario"], estimator=ck["estimator"], noise=ck["noise"])
        ck = upgrade(ck, tr)
        settings = dict(tr.parts.settings)
        tr._states = [np.array(x, float) for x in check_states(
            ck["states"], tr._names, settings, [x.size for x in tr._states],
            tr.scenario)]
        tr.k = ck["k"]
        n = len(tr.channels)
        last = check_last(ck["last"], 1 + n + tr._out.size, n)
        tr._t, tr._y, tr._out[:] = last[0], tuple(last[1:1 + n]), last[1 + n:]
        return tr
