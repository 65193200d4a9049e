"""The innovation gate: which sensed samples the loop uses.

A sample is used when it arrived (finite, not lost) and its innovation
``e = y - xhat`` (xhat: the observer's prediction for this sample) is within
`gate` times the tracked innovation RMS ``s``; otherwise it is not used
(``ok`` 0, ``y_used = xhat``): the observer predicts without correcting, the
linear loop's estimator and energy check get NaN and leave the sample out of
their windows (weight 0; the windows stay aligned with the force, a skipped
sample would shift them by one), the Duffing loop's sliding integrals take
the prediction (`gated`). ``s**2`` forgets exponentially over `N_gate`
used samples, floored at `GATE_FLOOR` of the amplitude (noise-free runs). A
real change of the plant moves the innovation for good, a spike for a
sample or a few: after `gate_run` rejections in a row the gate accepts again
and restarts ``s`` so that this innovation sits at the threshold. A sample
further than `GATE_SPAN` amplitudes from the prediction is never used: no
oscillation of the loop's amplitude puts it there (y and the prediction both
lie within about the amplitude), so it is a spike, however many in a row.

A frozen sensor gives equal samples (within its ADC's step) where a live one
moves: a run of `n_suspect` such samples is not used (as a lost sample), and
from `n_stuck` on the gate's ``stuck`` says the sensor is stuck (the loop's
fault bit 1, `rtcontrol.blocks.safety` holds the estimates); a different
sample ends the run.

State per channel ``(s**2, rejections in a row, last sensed y, length of its
run of equal samples)``; starts at ``s = 0.01`` amplitude. A loop
that senses several positions (the two-mass loop: y1, y2) gates each channel on
its own, with its own state, against the observer's prediction of that position.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._jit import interpreted, jit
from ..initial import declare_initial_state, declared_initial_state

__all__ = ["GATE_FLOOR", "GateSettings", "frozen_windows", "gate_fit", "gate_output",
           "gate_stuck", "gate_update", "gated", "stuck_run", "suspect_run"]

#: Floor of the tracked innovation RMS, relative to the amplitude.
GATE_FLOOR = 1e-6
#: A frozen sensor: a run of equal samples (within the ADC's step) of a tenth
#: of the loop's longest window (at least `SUSPECT_MIN`) is not used (a sine
#: at resonance with ~100 samples per period stays within one step of its peak
#: for that long only below ~2 steps of amplitude); one of `STUCK_WINDOWS`
#: windows is a stuck sensor (``stuck``: the loop's fault bit 1).
SUSPECT_MIN, SUSPECT_DIVISOR, STUCK_WINDOWS = 10, 10, 2


def suspect_run(window: int) -> int:
    """The run of equal samples the gate stops using, for a loop whose
    longest window is `window` samples."""
    return max(SUSPECT_MIN, int(window) // SUSPECT_DIVISOR)
#: Largest innovation ever used, in amplitudes (a jump that lowers omega_0
#: raises the amplitude to at most ~1.4 x0, docs/linear.md, "Jumps").
GATE_SPAN = 4.0


@jit
def stuck_run(xg, y: float, q: float) -> float:
    """Samples in the run of equal samples (within `q`, the ADC's step; 0:
    exactly equal) that `y` would end: 1 if it differs from the previous
    sample (or is lost: a lost sample neither extends nor breaks a run)."""
    if not math.isfinite(y):
        return 0.0
    return xg[3] + 1.0 if abs(y - xg[2]) <= q else 1.0


@jit
def gate_output(xg, y: float, lost: bool, xhat: float, gate: float, run: int,
                span: float, q: float, n_suspect: int, o: float):
    """(y_used, ok): ``y - o`` and 1.0 if the sample is used, else (`xhat`,
    0.0). `span`: the largest innovation ever used (`GATE_SPAN` amplitudes);
    `o` the estimator's sensor offset (0: none); a sample that makes a run of
    `n_suspect` or more equal samples (within `q`, `stuck_run`: a frozen
    sensor) is not used."""
    if lost or not math.isfinite(y):
        return xhat, 0.0
    if stuck_run(xg, y, q) >= n_suspect:
        return xhat, 0.0
    y = y - o
    e = y - xhat
    if not abs(e) <= span:
        return xhat, 0.0
    if e * e <= gate * gate * xg[0] or xg[1] >= run:
        return y, 1.0
    return xhat, 0.0


@jit
def gate_update(xg, y: float, lost: bool, xhat: float, gate: float, run: int,
                span: float, alpha: float, floor2: float, q: float, n_suspect: int,
                o: float) -> None:
    """Advance the gate's state in place (see the module)."""
    _, ok = gate_output(xg, y, lost, xhat, gate, run, span, q, n_suspect, o)
    n_run = stuck_run(xg, y, q)
    if ok:
        e2 = (y - o - xhat) ** 2
        if xg[1] >= run:  # released: this innovation at the threshold
            s2 = max(xg[0], e2 / (gate * gate))
        else:
            s2 = (1.0 - alpha) * xg[0] + alpha * e2
        xg[0] = max(s2, floor2)
        xg[1] = 0.0
    elif not (lost or not math.isfinite(y)) and n_run < n_suspect:
        xg[1] += 1.0  # a rejection (a frozen sample is none)
    if not lost and math.isfinite(y):
        xg[2], xg[3] = y, n_run


@jit
def gate_stuck(xg, y: float, lost: bool, q: float, n_stuck: int) -> float:
    """1.0 if the sensor has given `n_stuck` or more equal samples up to this
    one (a stuck sensor, `stuck_run`), else 0.0."""
    return 1.0 if not lost and stuck_run(xg, y, q) >= n_stuck else 0.0


def frozen_windows(y, window: int, q: float = 0.0) -> np.ndarray:
    """Offline, the gate's stuck test on a record: True for each row whose
    window (its last `window` samples) holds a sample the gate would not use
    (in a run of `suspect_run` equal samples, within `q`: `stuck_run`)."""
    y = np.asarray(y, float)
    n_suspect, run = suspect_run(window), interpreted(stuck_run)
    xg, frozen = np.zeros(4), np.zeros(y.size)
    for k in range(y.size):  # the gate's own count, sample by sample
        n = run(xg, y[k], q)
        frozen[k] = n >= n_suspect
        if math.isfinite(y[k]):
            xg[2], xg[3] = y[k], n
    return np.convolve(frozen, np.ones(int(window)))[:y.size] > 0


@jit
def gate_fit(y_used: float, ok: float, mask: bool) -> float:
    """What a block that leaves an unused sample out of its window reads:
    NaN where the sample is not used (with `mask`), else `y_used`."""
    return math.nan if mask and not ok else y_used


@dataclass(frozen=True)
class GateSettings:
    """Settings of the gate of a scenario (`rtcontrol.loops.scenarios.Hardware`);
    ``gate`` and ``span`` inf when off. With ``mask`` (`masking`: the linear
    loop's windows) the blocks in `MASKED` read NaN where a sample is not
    used (`gate_fit`), else they read the prediction. With ``offsets`` (the
    names of the estimator's sensor-offset outputs, one per channel:
    `rtcontrol.loops.assembly.loop_parts` sets them where the estimator
    estimates one) the gate subtracts that offset from y first: every block
    after it reads the position less the offset."""

    dt: float
    gate: float
    run: int
    span: float
    alpha: float
    floor2: float
    s0: float
    mask: bool = False
    channels: tuple = ("",)  # the sensed positions' suffixes (the scenario's)
    predictions: tuple = ("xhat",)  # the observer's prediction of each
    offsets: tuple = ()  # the estimator's sensor offset of each (none: y as sensed)
    q: float = 0.0  # equal samples: within the ADC's step (0: exactly)
    n_suspect: int = 2 ** 62  # a run this long is not used
    n_stuck: int = 2 ** 62  # a run this long is a stuck sensor
    stuck_output: bool = False  # output ``stuck<c>`` (a block reads it)

    n_state = 4
    #: Its outputs read its inputs (y, lost and the observer's xhat).
    feedthrough = True
    #: The blocks that read `gate_fit` with ``mask`` (the observer always
    #: reads ``y_used``: it predicts without correcting).
    MASKED = ("estimator", "safety", "health")

    @classmethod
    def from_scenario(cls, s, mask: bool = False) -> "GateSettings":
        a = float(s.amplitude)
        gate = math.inf if s.gate is None else float(s.gate)
        span = math.inf if s.gate is None else GATE_SPAN * a  # off: all of it
        from .sensor import SensorSettings

        window = int(s.longest_window)
        return cls(float(s.dt), gate, int(s.gate_run), span,
                   1.0 / int(s.N_gate), (GATE_FLOOR * a) ** 2, 0.01 * a, bool(mask),
                   tuple(s.channels), tuple(s.predictions), (),
                   float(SensorSettings.from_scenario(s).step),
                   suspect_run(window), STUCK_WINDOWS * window)

    @classmethod
    def masking(cls, s) -> "GateSettings":
        """The gate of a loop whose windows leave unused samples out (the
        linear loop's estimators and energy check, weight 0)."""
        return cls.from_scenario(s, mask=True)

    def masks(self, block: str) -> bool:
        """Whether `block` reads NaN where a sample is not used."""
        return self.mask and block in self.MASKED

    def output_args(self) -> tuple:
        """Arguments of `gate_output` after (x, y, lost, xhat), before the offset."""
        return (self.gate, self.run, self.span, self.q, self.n_suspect)

    def args(self) -> tuple:
        """Arguments of `gate_update` after (x, y, lost, xhat), before the offset."""
        return (self.gate, self.run, self.span, self.alpha, self.floor2, self.q,
                self.n_suspect)

    def stuck_args(self) -> tuple:
        """Arguments of `gate_stuck` after (x, y, lost)."""
        return (self.q, self.n_stuck)

    def initial_state(self, scenario=None) -> np.ndarray:
        return np.tile([self.s0 ** 2, 0.0, 0.0, 0.0], len(self.channels))

    def state_bounds(self, scenario=None) -> dict:
        """What a restored state may hold (`rtcontrol.loops.checkpoint`): per
        channel a mean square and two counts, none negative, and the last
        sensed position (any number)."""
        return {f"{k}{c}": (0.0, math.inf) for c in self.channels
                for k in ("s2", "rejected", "run")}

    def state_labels(self) -> list:
        return [f"{k}{c}" for c in self.channels
                for k in ("s2", "rejected", "y_prev", "run")]

    def input_labels(self) -> list:
        """The sensed y, the lost flag, the observer's prediction and the
        estimator's offset, if any (per channel c: ``y<c>``, then ``lost<c>``,
        then the predictions, then the offsets)."""
        ch = self.channels
        return [*(f"y{c}" for c in ch), *(f"lost{c}" for c in ch), *self.predictions,
                *self.offsets]

    def output_labels(self) -> list:
        """Per channel c: ``y<c>_used``, ``ok<c>``, ``stuck<c>`` (1 while the
        sensor has given equal samples for `n_stuck` samples or more)."""
        keys = ("y", "ok", "stuck") if self.stuck_output else ("y", "ok")
        return [f"y{c}_used" if k == "y" else f"{k}{c}" for c in self.channels
                for k in keys]

    def block(self, name: str = "gate"):
        """The gate as a python-control block: inputs ``['y', 'lost',
        'xhat']``, outputs ``['y_used', 'ok']`` (per channel, `input_labels`,
        `output_labels`)."""
        import control as ct

        out_args, args, n = self.output_args(), self.args(), len(self.channels)
        shifted = bool(self.offsets)

        def offset(u, c):  # the estimator's sensor offset
            return float(u[3 * n + c]) if shifted else 0.0

        k = self.n_state

        def outfcn(t, x, u, params):
            out = []
            for c in range(n):
                xg, y, lost = x[k * c:k * c + k], float(u[c]), u[n + c] > 0.5
                out += gate_output(xg, y, lost, float(u[2 * n + c]), *out_args,
                                   offset(u, c))
                if self.stuck_output:
                    out.append(gate_stuck(xg, y, lost, self.q, self.n_stuck))
            return np.array(out)

        def updfcn(t, x, u, params):
            xn = np.array(x, float)
            for c in range(n):
                gate_update(xn[k * c:k * c + k], float(u[c]), u[n + c] > 0.5,
                            float(u[2 * n + c]), *args, offset(u, c))
            return xn

        return declare_initial_state(
            ct.nlsys(updfcn, outfcn, inputs=self.input_labels(),
                     outputs=self.output_labels(), states=self.state_labels(),
                     dt=self.dt, name=name), self.initial_state())


def gated(block, mask: bool = True, channels=("",)):
    """`block` reading the gate's ``y_used`` where it read the sensor's ``y``
    (per channel c: ``y<c>_used`` for ``y<c>``).

    With `mask`, also the gate's ``ok`` (last inputs, ``ok<c>``): where the sample is
    not used the block gets y = NaN (the linear loop's estimators and energy
    check leave such a sample out of their windows, weight 0); without, it
    gets the prediction (the observer: no correction; the Duffing loop's
    sliding integrals). A NaN never travels on a signal: python-control's
    ``interconnect`` would stop ("algebraic loop").
    """
    import control as ct

    sensed = {f"y{c}": f"y{c}_used" for c in channels}
    inputs = [sensed.get(s, s) for s in block.input_labels]
    if not mask:
        block.set_inputs(inputs)
        return block
    declared = declared_initial_state(block)
    read = [(inputs.index(f"y{c}_used"), len(inputs) + k) for k, c in enumerate(channels)
            if f"y{c}_used" in inputs]
    n_in = len(inputs)

    fit = interpreted(gate_fit)  # called from Python: no dispatch

    def signals(u):
        v = np.array(u[:n_in], float)
        for i_y, i_ok in read:
            v[i_y] = fit(v[i_y], u[i_ok] > 0.5, True)
        return v

    wrapped = ct.nlsys(lambda t, x, u, p: block.updfcn(t, x, signals(u), p),
                       lambda t, x, u, p: block.outfcn(t, x, signals(u), p),
                       inputs=inputs + [f"ok{c}" for c in channels],
                       outputs=block.output_labels,
                       states=block.state_labels, dt=block.dt, params=block.params,
                       name=block.name)
    return wrapped if declared is None else declare_initial_state(wrapped, declared)
