"""The position sensor: additive noise and the faults of a real one.

``y = Q(x + w)``, a lost sample NaN, where `w` is the sensor's additive
disturbance (Gaussian noise, offset, drift, spikes) and ``Q`` the sensor's
full scale +-`y_range` (a clip) and its ADC: 2**y_bits codes of 2 y_range /
2**y_bits, mid-tread, from -y_range to y_range - step. The drivers draw
`w` and the lost samples once per run from the noise seed
(`SensorSettings.disturbance`: the Gaussian draws first, as without faults,
so a fault-free run is unchanged) and evaluate `sensor_output` per sample.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._jit import jit
from .._validation import check_noise, check_seed

__all__ = ["SensorSettings", "sensor_output"]


@jit
def sensor_output(x: float, w: float, lost: bool, step: float,
                  y_range: float) -> float:
    """The sensed position: NaN if `lost`, else x + w clipped to +-`y_range`
    and (``step`` > 0) rounded to a multiple of `step`, at most y_range - step
    (2 y_range / step codes, as a two's-complement ADC)."""
    if lost:
        return math.nan
    y = min(max(x + w, -y_range), y_range)
    if step > 0:
        y = min(math.floor(y / step + 0.5) * step, y_range - step)
    return y


#: The sensor settings of a scenario (`rtcontrol.loops.scenarios.Hardware`) that
#: has none: no fault.
FAULT_FREE = {"y_range": None, "y_bits": None, "y_dropout": 0.0,
              "y_outlier": (0.0, 0.0), "y_offset": 0.0, "y_drift": 0.0}


@dataclass(frozen=True)
class SensorSettings:
    """Faults of the sensor of a scenario (`rtcontrol.loops.scenarios.Hardware`).

    ``scale`` is the unit of the spikes (the initial amplitude: x0 when
    v0 = 0); ``step`` the ADC's resolution (0: none); ``y_range`` the full
    scale (inf: none; 2 x0 by default with an ADC). ``channels``: the
    signal suffixes of the positions it senses, ``('',)`` for x -> y,
    ``('1', '2')`` for x1, x2 -> y1, y2 (the scenario's ``channels``); a
    scenario without sensor settings (the two-mass loop's) has a
    fault-free sensor.
    """

    dt: float
    scale: float
    dropout: float
    outlier_rate: float
    outlier_scale: float
    offset: float
    drift: float
    step: float
    y_range: float
    channels: tuple = ("",)

    #: A static block: its output reads its inputs.
    feedthrough = True

    @classmethod
    def from_scenario(cls, s) -> "SensorSettings":
        f = {k: getattr(s, k, v) for k, v in FAULT_FREE.items()}
        if f["y_range"] is not None:
            y_range = float(f["y_range"])
        else:
            y_range = math.inf if f["y_bits"] is None else 2.0 * s.amplitude
        step = 0.0 if f["y_bits"] is None else 2.0 * y_range / 2.0 ** int(f["y_bits"])
        return cls(float(s.dt), float(s.amplitude), float(f["y_dropout"]),
                   float(f["y_outlier"][0]), float(f["y_outlier"][1]),
                   float(f["y_offset"]), float(f["y_drift"]), step, y_range,
                   tuple(s.channels))

    def args(self) -> tuple:
        """Arguments of `sensor_output` after (x, w, lost)."""
        return (self.step, self.y_range)

    def state_labels(self) -> list:
        return []

    def input_labels(self) -> list:
        """Per channel c the position ``x<c>``, then the disturbances ``noise<c>``."""
        return [*(f"x{c}" for c in self.channels), *(f"noise{c}" for c in self.channels)]

    def output_labels(self) -> list:
        return [f"y{c}" for c in self.channels]

    def disturbance(self, n: int, noise: float, seed):
        """The additive disturbance `w` and the lost samples of `n` samples.

        Draws of ``numpy.random.default_rng(seed)``, in this order: the
        Gaussian noise (N(0, noise**2)), then per sample (and channel) one
        uniform for the dropout, one for a spike, one for its sign (always
        drawn, so turning one fault on does not move the others).

        Returns
        -------
        w : ndarray of float, shape (n,) (one channel) or (channels, n)
            noise + offset + drift t + spikes (SCALE x scale, random sign).
        lost : ndarray of bool, shape (n,) or (channels, n)
        """
        check_noise(noise)
        check_seed(seed)
        rng = np.random.default_rng(seed)
        c = len(self.channels)
        w = rng.standard_normal(n if c == 1 else (c, n)) * noise
        faults = rng.random((3, n) if c == 1 else (3, c, n))
        lost = faults[0] < self.dropout
        spikes = faults[1] < self.outlier_rate
        sign = np.where(faults[2] < 0.5, -1.0, 1.0)
        if self.offset or self.drift:
            w = w + self.offset + self.drift * (np.arange(n) * self.dt)
        if spikes.any():
            w = w + spikes * sign * (self.outlier_scale * self.scale)
        return w, lost

    def block(self, name: str = "sensor"):
        """The sensor as a python-control block: inputs ``['x', 'noise']``
        (noise: the disturbance `w`), output ``['y']`` (per channel c:
        ``x<c>``, ``noise<c>`` -> ``y<c>``). A lost sample is not a NaN here
        (a NaN signal stops ``interconnect``): the gate takes the loop's
        input ``lost`` (`rtcontrol.blocks.gate`)."""
        import control as ct

        step, y_range = self.args()
        n = len(self.channels)

        if n == 1:
            def outfcn(t, x, u, params):
                return np.array([sensor_output(float(u[0]), float(u[1]), False, step,
                                               y_range)])
        else:
            def outfcn(t, x, u, params):
                return np.array([sensor_output(float(u[i]), float(u[n + i]), False,
                                               step, y_range) for i in range(n)])

        return ct.nlsys(None, outfcn, inputs=self.input_labels(),
                        outputs=self.output_labels(), dt=self.dt, name=name)
