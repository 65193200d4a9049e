"""The actuator: the force the plant receives, and whether it was limited.

The controller bounds its own force to +-u_max (the limit it knows,
`rtcontrol.blocks.controllers.controller_output`); the actuator may clip it
further to +-u_hidden_max, a limit the loop does not know (the estimator
then sees the commanded force, not the applied one). ``sat`` is 1 where the
force was limited by either. A loop with several forces (the two-mass loop:
u1, u2) limits each on its own.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._jit import jit

__all__ = ["ActuatorSettings", "applied_force", "saturated"]


@jit
def applied_force(u: float, u_hidden_max: float) -> float:
    """The force the plant receives: `u` clipped to +-`u_hidden_max`."""
    return min(max(u, -u_hidden_max), u_hidden_max)


@jit
def saturated(u: float, u_max: float, u_hidden_max: float) -> float:
    """1.0 where the commanded `u` sits at the controller's bound `u_max`
    (the bound returns it exactly) or beyond the actuator's `u_hidden_max`."""
    return 1.0 if abs(u) >= u_max or abs(u) > u_hidden_max else 0.0


@dataclass(frozen=True)
class ActuatorSettings:
    """The two force limits of a loop (`math.inf`: none)."""

    dt: float
    u_max: float
    u_hidden_max: float
    channels: tuple = ("",)  # the forces' suffixes (the scenario's channels)

    #: A static block: its outputs read its input.
    feedthrough = True

    @classmethod
    def from_scenario(cls, s, u_max: float) -> "ActuatorSettings":
        """`u_max`: the controller's resolved bound (its settings' `u_max`)."""
        hidden = math.inf if s.u_hidden_max is None else float(s.u_hidden_max)
        return cls(float(s.dt), float(u_max), hidden, tuple(s.channels))

    def args(self) -> tuple:
        """(u_max, u_hidden_max)."""
        return (self.u_max, self.u_hidden_max)

    def state_labels(self) -> list:
        return []

    def input_labels(self) -> list:
        return [f"u{c}" for c in self.channels]

    def output_labels(self) -> list:
        """The applied forces and the limit flags."""
        return [*(f"u{c}_a" for c in self.channels), *(f"sat{c}" for c in self.channels)]

    def block(self, name: str = "actuator"):
        """Static python-control block: input ``['u']``, outputs ``['u_a',
        'sat']`` (the applied force, the limit flag; per channel)."""
        import control as ct

        u_max, hidden = self.args()

        def outfcn(t, x, u, params):
            forces = [float(v) for v in u]
            return np.array([applied_force(v, hidden) for v in forces]
                            + [saturated(v, u_max, hidden) for v in forces])

        return ct.nlsys(None, outfcn, inputs=self.input_labels(),
                        outputs=self.output_labels(), dt=self.dt, name=name)
