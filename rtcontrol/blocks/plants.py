"""Continuous-time plants of the paper as `control.NonlinearIOSystem` blocks.

`spring_mass_damper` is eq. (1), m x'' + d x' + c x = u, with states
``['x', 'v']``, input ``['u']`` and outputs ``['x', 'v', 'm', 'd', 'c']``:
the true parameters are outputs so that they appear in the simulation
result next to their estimates.

Each plant carries a `PlantModel` in its ``model`` attribute: the right-hand
side with explicit parameters, and (for plants linear in the state) the
exact zero-order-hold map. `rtcontrol.sampling.sampled_plant` uses it to
freeze time-varying parameters over each sample interval.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import control as ct
import numpy as np

from .._jit import jit
from .._validation import check_positive
from ..initial import declare_initial_state
from ..mimo import (TWOMASS_OUTPUTS, TWOMASS_PARAMETERS, _twomass_zoh, initial_deflection,
                    mechanical_state_space, twomass_matrices)
from ..models import duffing_force
from ..sampling import oscillator_zoh_cached, rk4_pair

__all__ = ["PlantModel", "DuffingPlantSettings", "LinearPlantSettings", "PlantSettings",
           "TwoMassPlantSettings", "modified_duffing",
           "plant_initial_state", "spring_mass_damper", "twomass_plant"]


def plant_outputs(parameters) -> list:
    """A plant's outputs: position, velocity and its true parameters (so that
    they appear in a run's result next to their estimates)."""
    return ["x", "v", *parameters]


def plant_initial_state(scenario) -> np.ndarray:
    """The state a plant starts from: the scenario's (x0, v0)."""
    return np.array([float(scenario.x0), float(scenario.v0)])


@dataclass(frozen=True)
class PlantModel:
    """Plant equations with explicit parameters.

    Attributes
    ----------
    parameter_names : tuple of str
        Names of the physical parameters (also keys of ``sys.params``).
    rhs : callable
        ``rhs(x, u, p) -> dx/dt`` with `p` a dict of parameter values.
    output : callable
        ``output(x, u, p) -> y``.
    schedule : callable or None
        ``schedule(t) -> dict``: time-varying parameter values overriding
        ``params``; None for constant parameters.
    zoh : callable or None
        ``zoh(p, dt) -> (Phi, Gamma)``: exact zero-order-hold matrices for a
        plant linear in the state; None for nonlinear plants.
    step : callable or None
        ``step(x, u, p, dt, substeps) -> x_next``: a compiled RK4 step of
        `rhs` with the input held (the kernel the fast driver calls too);
        None: `rtcontrol.sampling.rk4_step` of `rhs`.
    """

    parameter_names: tuple
    rhs: Callable
    output: Callable
    schedule: Callable | None = None
    zoh: Callable | None = None
    step: Callable | None = None

    def parameters(self, t: float, params: dict) -> dict:
        """Parameter values in force at time `t` (a dict with at least
        `parameter_names`; the schedule overrides ``params``)."""
        if self.schedule is None:
            return params
        p = dict(params)
        p.update(self.schedule(t))
        return p


def _smd_rhs(x, u, p):
    # eq. (1) solved for the acceleration
    return np.array([x[1], (u[0] - p["d"] * x[1] - p["c"] * x[0]) / p["m"]])


def _smd_output(x, u, p):
    return np.array([x[0], x[1], p["m"], p["d"], p["c"]])


def _smd_zoh(p, dt):
    return oscillator_zoh_cached(float(p["m"]), float(p["d"]), float(p["c"]), dt)


def spring_mass_damper(
    schedule: Callable | None = None,
    *,
    m: float = 100e-9,
    d: float = 3.0e-5,
    c: float = 30.0,
    name: str = "plant",
    **kwargs,
) -> ct.NonlinearIOSystem:
    """Create the linear oscillator of eq. (1) as a continuous system.

    Parameters
    ----------
    schedule : callable, optional
        ``schedule(t) -> dict`` of time-varying parameters (e.g.
        `rtcontrol.loops.scenarios.LinearScenario.schedule`); values it returns
        override ``params``.
    m, d, c : float, optional
        Mass in kg, damping in Ns/m and stiffness in N/m used where the
        schedule does not set them (Table 1 initial values by default).
    name : str, optional
        System name, used in connection specs such as ``'plant.x'``.
    **kwargs
        Passed to `control.nlsys` (e.g. ``inputs``, ``outputs``).

    Returns
    -------
    sys : `control.NonlinearIOSystem`
        Continuous-time system (``dt=0``), states ``['x', 'v']``, input
        ``['u']``, outputs ``['x', 'v', 'm', 'd', 'c']``; its ``model``
        attribute is a `PlantModel` with the exact ZOH map.

    Raises
    ------
    ValueError
        If `m`, `d` or `c` is not positive and finite.

    Notes
    -----
    States are position x (m) and velocity v (m/s), eq. (1) of [1]_.

    References
    ----------
    .. [1] M. Gierig, L. Flessing, "A Resonance Tracking Approach from
       Adaptive Control", GAMM Archive for Students, 2019.

    Examples
    --------
    >>> plant = spring_mass_damper()
    >>> plant.output_labels
    ['x', 'v', 'm', 'd', 'c']
    """
    params = {
        "m": check_positive("m", m),
        "d": check_positive("d", d),
        "c": check_positive("c", c),
    }
    model = PlantModel(("m", "d", "c"), _smd_rhs, _smd_output, schedule, _smd_zoh)

    def updfcn(t, x, u, params):
        return model.rhs(x, u, model.parameters(t, params))

    def outfcn(t, x, u, params):
        return model.output(x, u, model.parameters(t, params))

    kwargs.setdefault("inputs", ["u"])
    kwargs.setdefault("outputs", plant_outputs(("m", "d", "c")))
    kwargs.setdefault("states", ["x", "v"])
    sys = ct.nlsys(updfcn, outfcn, dt=0, name=name, params=params, **kwargs)
    sys.model = model
    return declare_initial_state(sys, plant_initial_state)


def _duffing_rhs(x, u, p):
    # eq. (6) solved for the acceleration
    nl = duffing_force(x[0], p["a2"], p["a3"], p["eps"])
    return np.array([x[1], u[0] - 2.0 * p["D"] * x[1] - x[0] - nl])


@jit
def _duffing_pair(x, v, u, p):
    """(x', v') of eq. (6) with p = (D, eps, a2, a3): `rk4_pair`'s f."""
    D, eps, a2, a3 = p
    return v, u - 2.0 * D * v - x - duffing_force(x, a2, a3, eps)


@jit
def duffing_rk4(x, u: float, D: float, eps: float, a2: float, a3: float, dt: float,
                substeps: int):
    """RK4 over one held sample of eq. (6): `substeps` equal sub-steps.

    `rtcontrol.sampling.rk4_pair` on eq. (6) (the kernel of the sampled plant
    and of the fast driver); returns the new state (x, v) as an array.
    """
    h, p = dt / substeps, (D, eps, a2, a3)
    x0, x1 = x[0], x[1]
    for _ in range(substeps):
        x0, x1 = rk4_pair(_duffing_pair, x0, x1, u, u, u, h, p)
    xn = np.empty(2)
    xn[0], xn[1] = x0, x1
    return xn


def _duffing_step(x, u, p, dt, substeps):
    return duffing_rk4(np.asarray(x, float), float(u[0]), float(p["D"]),
                       float(p["eps"]), float(p["a2"]), float(p["a3"]), float(dt),
                       int(substeps))


def _duffing_output(x, u, p):
    return np.array([x[0], x[1], p["a2"], p["a3"]])


def modified_duffing(
    schedule: Callable | None = None,
    *,
    D: float = 0.1,
    eps: float = 0.01,
    a2: float = 1.0,
    a3: float = 1.5,
    name: str = "plant",
    **kwargs,
) -> ct.NonlinearIOSystem:
    """Create the modified Duffing oscillator of eq. (6) as a continuous system.

    x'' + 2 D x' + x + eps (a2 x**2 + a3 x**3) = u (nondimensional, omega_0 = 1).

    Parameters
    ----------
    schedule : callable, optional
        ``schedule(t) -> dict`` of time-varying parameters (a2, a3), e.g.
        `rtcontrol.loops.scenarios.DuffingScenario.schedule`.
    D, eps : float, optional
        Damping ratio and small parameter (Table 2: 0.1, 1/100).
    a2, a3 : float, optional
        Quadratic and cubic coefficients where the schedule does not set them.
    name : str, optional
        System name.
    **kwargs
        Passed to `control.nlsys`.

    Returns
    -------
    sys : `control.NonlinearIOSystem`
        Continuous-time system, states ``['x', 'v']``, input ``['u']``,
        outputs ``['x', 'v', 'a2', 'a3']``; ``model`` is its `PlantModel`
        (no exact ZOH map: `sampled_plant` integrates it by RK4).

    Examples
    --------
    >>> modified_duffing().output_labels
    ['x', 'v', 'a2', 'a3']
    """
    for key, value in (("a2", a2), ("a3", a3)):
        if not np.isfinite(float(value)):
            raise ValueError(f"{key} must be finite; got {key}={float(value)!r}")
    params = {"D": check_positive("D", D), "eps": check_positive("eps", eps),
              "a2": float(a2), "a3": float(a3)}
    model = PlantModel(("D", "eps", "a2", "a3"), _duffing_rhs, _duffing_output,
                       schedule, None, _duffing_step)

    def updfcn(t, x, u, params):
        return model.rhs(x, u, model.parameters(t, params))

    def outfcn(t, x, u, params):
        return model.output(x, u, model.parameters(t, params))

    kwargs.setdefault("inputs", ["u"])
    kwargs.setdefault("outputs", plant_outputs(("a2", "a3")))
    kwargs.setdefault("states", ["x", "v"])
    sys = ct.nlsys(updfcn, outfcn, dt=0, name=name, params=params, **kwargs)
    sys.model = model
    return declare_initial_state(sys, plant_initial_state)


@dataclass(frozen=True)
class PlantSettings:
    """The sampled plant of a scenario: schedule and kernel arguments; it
    starts at the scenario's (x0, v0) (`plant_initial_state`).

    `LinearPlantSettings` is eq. (1) sampled exactly (`oscillator_zoh`), with
    true (m, d, c) from the schedule; `DuffingPlantSettings` is eq. (6) by
    RK4 with `substeps` per sample, true (a2, a3) from the schedule.
    ``PlantSettings.from_scenario`` gives the one of the scenario's loop.
    """

    dt: float
    schedule: Callable
    parameters: tuple
    defaults: tuple = ()  # (name, value) of the plant's params
    substeps: int = 1

    n_state = 2
    kind = ""  # the loop kind whose plant this is (subclasses)

    @classmethod
    def from_scenario(cls, s) -> "PlantSettings":
        """The plant of the scenario's loop (each subclass builds its own)."""
        return {c.kind: c for c in PlantSettings.__subclasses__()}[s.kind].from_scenario(s)

    def initial_state(self, scenario) -> np.ndarray:
        return plant_initial_state(scenario)

    def state_labels(self) -> list:
        return ["x", "v"]

    def input_labels(self) -> list:
        return ["u"]

    def output_labels(self) -> list:
        return plant_outputs(self.parameters)

    def true_series(self, timepts) -> list:
        """True parameters per sample interval (`schedule_series`)."""
        return schedule_series(self.schedule, self.parameters, timepts, self.dt)


@dataclass(frozen=True)
class LinearPlantSettings(PlantSettings):
    """The spring-mass-damper of eq. (1), sampled exactly (ZOH)."""

    kind = "linear"

    @classmethod
    def from_scenario(cls, s) -> "LinearPlantSettings":
        return cls(s.dt, s.schedule, tuple(s.parameters),
                   (("m", s.m), ("d", s.d), ("c", s.c)))

    def args(self) -> tuple:
        """Kernel arguments besides the state, input and true parameters:
        ``(dt,)`` (`rtcontrol.sampling.oscillator_zoh`)."""
        return (float(self.dt),)

    def block(self, name: str = "plant"):
        from ..sampling import sampled_plant

        return sampled_plant(spring_mass_damper(self.schedule, **dict(self.defaults)),
                             self.dt)


@dataclass(frozen=True)
class DuffingPlantSettings(PlantSettings):
    """The modified Duffing oscillator of eq. (6), RK4 with `substeps` per
    sample."""

    kind = "duffing"

    @classmethod
    def from_scenario(cls, s) -> "DuffingPlantSettings":
        return cls(s.dt, s.schedule, tuple(s.parameters),
                   (("D", s.D), ("eps", s.eps), ("a2", s.a2), ("a3", s.a3)),
                   int(s.substeps))

    def args(self) -> tuple:
        """Kernel arguments besides the state, input and true parameters:
        ``(D, eps, dt, substeps)`` (`duffing_rk4`)."""
        p = dict(self.defaults)
        return float(p["D"]), float(p["eps"]), float(self.dt), int(self.substeps)

    def block(self, name: str = "plant"):
        from ..sampling import sampled_plant

        return sampled_plant(modified_duffing(self.schedule, **dict(self.defaults)),
                             self.dt, substeps=self.substeps)


# -- the two-mass system (Section 5.2) ------------------------------------------

def twomass_plant(schedule=None, *, m1: float = 100e-9, m2: float = 120e-9,
                  c1: float = 30.0, c12: float = 4.0, c2: float = 30.0,
                  d1: float = 3e-5, d2: float = 3e-5, name: str = "plant"):
    """The two-mass system as a continuous `control.NonlinearIOSystem`.

    States ``['q1', 'q2', 'v1', 'v2']``, inputs ``['u1', 'u2']``, outputs
    ``['x1', 'x2', 'v1', 'v2', 'm1', 'm2', 'c1', 'c12', 'c2', 'd1', 'd2']``
    (the true positions and velocities, and the true parameters, as in
    `rtcontrol.blocks.plants`; a sensor makes y1, y2 of x1, x2).
    `schedule(t) -> dict` overrides the parameters over time; its ``model``
    (`rtcontrol.blocks.plants.PlantModel`) carries the exact ZOH map, so
    `rtcontrol.sampling.sampled_plant` samples it exactly, the parameters
    frozen at each interval's midpoint. Defaults: around Table 1, modes at
    16.3e3 and 18.9e3 rad/s (16 % apart), Q 63 and 65.
    """
    import control as ct

    values = dict(m1=m1, m2=m2, c1=c1, c12=c12, c2=c2, d1=d1, d2=d2)
    twomass_matrices(**values)  # checks

    def _p(p):
        return tuple(float(p[k]) for k in TWOMASS_PARAMETERS)

    def rhs(x, u, p):
        A, B, _ = mechanical_state_space(*twomass_matrices(*_p(p)))
        return A @ np.asarray(x, float) + B @ np.asarray(u, float)

    def output(x, u, p):
        return np.concatenate([np.asarray(x, float), _p(p)])

    model = PlantModel(TWOMASS_PARAMETERS, rhs, output, schedule,
                       zoh=lambda p, dt: _twomass_zoh(_p(p), float(dt)))

    def updfcn(t, x, u, params):
        return rhs(x, u, model.parameters(t, params))

    def outfcn(t, x, u, params):
        return output(x, u, model.parameters(t, params))

    sys = ct.nlsys(updfcn, outfcn, inputs=["u1", "u2"], outputs=TWOMASS_OUTPUTS,
                   states=["q1", "q2", "v1", "v2"], params=values, name=name)
    sys.model = model
    return sys


def schedule_series(schedule, names, timepts, dt: float) -> list:
    """True parameters `names` per sample interval, as the sampled plant
    evaluates the step `schedule`: at the interval midpoint t_k + dt/2 (the
    same floats)."""
    mid = np.asarray(timepts, float) + 0.5 * dt
    values = {k: np.full(mid.size, float(v)) for k, v in schedule.initial.items()}
    for t_step, name, value in schedule.steps:
        values[name][mid >= t_step] = float(value)
    return [values[k] for k in names]


@dataclass(frozen=True)
class TwoMassPlantSettings:
    """The sampled two-mass plant of a `TwoMassScenario`: its schedule and
    initial parameters; it starts at `initial_deflection`, at rest."""

    dt: float
    schedule: object
    values: tuple  # the seven parameters at t = 0, TWOMASS_PARAMETERS order

    @classmethod
    def from_scenario(cls, s) -> "TwoMassPlantSettings":
        return cls(float(s.dt), s.schedule,
                   tuple(float(getattr(s, p)) for p in TWOMASS_PARAMETERS))

    def state_labels(self) -> list:
        return ["q1", "q2", "v1", "v2"]

    def input_labels(self) -> list:
        return ["u1", "u2"]

    def output_labels(self) -> list:
        """The true positions and velocities, and the true parameters."""
        return list(TWOMASS_OUTPUTS)

    def initial_state(self, scenario) -> np.ndarray:
        return np.array([*initial_deflection(scenario), 0.0, 0.0])

    def true_series(self, timepts) -> list:
        """The seven true parameters per sample interval (`schedule_series`)."""
        return schedule_series(self.schedule, TWOMASS_PARAMETERS, timepts, self.dt)

    def zoh_segments(self, timepts):
        """(index (N,), Phi (S, 4, 4), Gamma (S, 4, 2)): per sample interval the
        segment of constant true parameters it lies in, and each segment's
        exact ZOH, the matrices the sampled plant block uses
        (`rtcontrol.mimo._twomass_zoh`), so both drivers step the same plant."""
        true = np.column_stack(self.true_series(timepts))
        rows, index = np.unique(true, axis=0, return_inverse=True)
        Phi, Gam = zip(*(_twomass_zoh(tuple(float(v) for v in row), float(self.dt))
                         for row in rows))
        return (np.ascontiguousarray(index.ravel(), np.int64), np.ascontiguousarray(Phi),
                np.ascontiguousarray(Gam))

    def block(self, name: str = "plant"):
        """`twomass_plant` sampled exactly (`rtcontrol.sampling.sampled_plant`)."""
        from ..sampling import sampled_plant

        plant = twomass_plant(self.schedule, **dict(zip(TWOMASS_PARAMETERS, self.values)))
        return declare_initial_state(sampled_plant(plant, self.dt, name=name),
                                     self.initial_state)
