"""The paper's simulation scenarios as frozen dataclasses.

`LinearScenario` is Table 1 of the paper (linear oscillator, Section 3.4)
together with every tuning setting of the loop; `StepSchedule` is the
piecewise-constant time history of the true plant parameters.

A schedule is a function of time, never a value mutated during a run. Step
times are fractions of ``t_sim``, so they scale when a user changes it.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from ._validation import (
    check_choice,
    check_integer,
    check_open_interval,
    check_positive,
)

__all__ = ["StepSchedule", "LinearScenario", "linear_setting_names"]


@dataclass(frozen=True)
class StepSchedule:
    """Piecewise-constant parameter history.

    Parameters
    ----------
    initial : dict
        Parameter values at ``t = 0``, by name.
    steps : tuple of (float, str, float)
        ``(t_step, name, value)``: from ``t_step`` on (in s), `name` has `value`.

    Notes
    -----
    Called as ``schedule(t)`` it returns the dict of values in force at `t`.
    The sampled plant evaluates it at interval midpoints ``t_k + dt/2``, so a
    step at a grid point acts from that sample on, free of rounding in ``t_k``.
    """

    initial: dict
    steps: tuple = ()

    def __call__(self, t: float) -> dict:
        values = dict(self.initial)
        for t_step, name, value in self.steps:
            if t >= t_step:
                values[name] = value
        return values

    @property
    def step_times(self) -> tuple:
        """Times of the steps in s, in the order given."""
        return tuple(s[0] for s in self.steps)


@dataclass(frozen=True)
class LinearScenario:
    """Table 1 of the paper: linear oscillator, model and loop settings.

    All quantities in SI units. Defaults reproduce Section 3.4: steps of
    m (100 → 120 ng) at t_sim/4, d (3.0e-5 → 4.0e-5 Ns/m) at t_sim/2 and
    c (30 → 25 N/m) at 3 t_sim/4.

    Parameters
    ----------
    dt, t_sim : float
        Sample time and simulation time in s. The number of samples is
        ``round(t_sim / dt) + 1`` (samples t_0 ... t_N).
    x0, v0 : float
        Initial position (m) and velocity (m/s) of the plant.
    m, d, c : float
        Initial true mass (kg), damping (Ns/m), stiffness (N/m).
    m_step, d_step, c_step : (float, float)
        ``(fraction of t_sim, new value)`` of each step; fraction in [0, 1]
        (a fraction of 1 or more means no step inside the run).
    r, tau : float
        Fading-memory factor and tolerance (Section 3.2): rows n = 0 ... N
        with N the smallest integer > 4 such that r**N < tau.
    conversion : {'zoh', 'tustin'}
        ARX → (m, d, c) conversion: exact inversion of (5), or the paper's
        Tustin approximation.
    N_exc : int
        Excitation update interval in samples.
    eta : float
        Frequency ratio Omega / omega_0 (paper: 1).
    delta_obs : float or None
        Observer decay rate in 1/s; None follows ``obs_factor * delta``
        with delta = d_f / (2 m_f) from the current estimates.
    obs_factor : float
        Multiple of the estimated delta used when `delta_obs` is None.
    m_nom, d_nom, c_nom : float or None
        Nominal parameters used until the first trusted estimate; None
        takes the initial true value. Default: the lower ends of Table 1's
        ranges (80 ng, 1.91e-5 Ns/m, 25 N/m), deliberately not the true
        initial values: a loop started exactly in its own steady state has
        no transient, and the ARX system is then nearly of rank 2 (cond
        1e9-1e10, Section 5.1), which costs accuracy until the first step.
    cutoff : float
        Chebyshev low-pass cut-off as a fraction of the Nyquist frequency.
    ripple : float
        Pass-band ripple of the Chebyshev type-I filter in dB.
    filter_order : int
        Order of the Chebyshev filter.
    energy_tol : float
        Largest accepted relative energy-balance residual of an estimate.
    N_energy : int
        Window of the energy-balance check in samples.
    trust_ratio : float
        Estimates outside a factor trust_ratio of the nominal values are not
        trusted (outlier guard).
    """

    dt: float = 3.6e-6
    t_sim: float = 3.6e-3
    x0: float = 0.02
    v0: float = 0.0
    m: float = 100e-9
    d: float = 3.0e-5
    c: float = 30.0
    m_step: tuple = (0.25, 120e-9)
    d_step: tuple = (0.5, 4.0e-5)
    c_step: tuple = (0.75, 25.0)
    r: float = 0.8
    tau: float = 2e-5
    conversion: str = "zoh"
    N_exc: int = 50
    eta: float = 1.0
    delta_obs: float | None = None
    obs_factor: float = 10.0
    m_nom: float | None = 80e-9
    d_nom: float | None = 1.91e-5
    c_nom: float | None = 25.0
    cutoff: float = 0.075
    ripple: float = 0.5
    filter_order: int = 2
    energy_tol: float = 0.05
    N_energy: int = 25
    trust_ratio: float = 10.0

    def __post_init__(self):
        for name in ("dt", "t_sim", "m", "d", "c", "obs_factor", "ripple",
                     "energy_tol"):
            check_positive(name, getattr(self, name))
        check_positive("eta", self.eta)
        for name in ("x0", "v0"):
            v = getattr(self, name)
            if not math.isfinite(float(v)):
                raise ValueError(f"{name} must be finite; got {name}={v!r}")
        for name in ("m_step", "d_step", "c_step"):
            frac, value = getattr(self, name)
            if not (0 <= float(frac)):
                raise ValueError(
                    f"{name} fraction must be >= 0; got {name}=({frac!r}, {value!r})"
                )
            check_positive(name, value)
        for name in ("m_nom", "d_nom", "c_nom", "delta_obs"):
            if getattr(self, name) is not None:
                check_positive(name, getattr(self, name))
        check_open_interval("r", self.r, 0, 1)
        check_open_interval("tau", self.tau, 0, 1)
        check_open_interval("cutoff", self.cutoff, 0, 1)
        check_choice("conversion", self.conversion, ("zoh", "tustin"))
        check_integer("N_exc", self.N_exc, 1)
        check_integer("filter_order", self.filter_order, 1)
        check_integer("N_energy", self.N_energy, 4)
        if not float(self.trust_ratio) > 1:
            raise ValueError(
                f"trust_ratio must be > 1; got trust_ratio={self.trust_ratio!r}")
        if self.n_steps < 1:
            raise ValueError(
                f"t_sim must be at least one sample dt={self.dt!r}; "
                f"got t_sim={self.t_sim!r}"
            )

    # -- derived quantities -------------------------------------------------
    @property
    def n_steps(self) -> int:
        """Number of sample intervals: ``round(t_sim / dt)``."""
        return int(round(self.t_sim / self.dt))

    @property
    def timepts(self) -> np.ndarray:
        """Sample times t_0 ... t_N in s."""
        return np.arange(self.n_steps + 1) * self.dt

    @property
    def schedule(self) -> StepSchedule:
        """True (m, d, c) as a function of time."""
        steps = tuple(
            (frac * self.t_sim, name, value)
            for name, (frac, value) in (
                ("m", self.m_step), ("d", self.d_step), ("c", self.c_step))
            if frac * self.t_sim <= self.t_sim
        )
        return StepSchedule({"m": self.m, "d": self.d, "c": self.c}, steps)

    @property
    def nominal(self) -> dict:
        """Nominal (m, d, c) used before the first trusted estimate."""
        return {
            "m": self.m if self.m_nom is None else self.m_nom,
            "d": self.d if self.d_nom is None else self.d_nom,
            "c": self.c if self.c_nom is None else self.c_nom,
        }

    def replace(self, **settings) -> "LinearScenario":
        """Return a copy with `settings` changed (validated)."""
        return dataclasses.replace(self, **settings)


def linear_setting_names() -> tuple:
    """Names accepted by ``--set`` for the linear scenario."""
    return tuple(f.name for f in dataclasses.fields(LinearScenario))
