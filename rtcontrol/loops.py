"""The resonance-tracking loop: blocks joined by signal name (Figure 2).

`linear_loop` builds the loop of Section 3 for a `LinearScenario`::

    plant (ZOH) --x--> sensor (y = x + noise) --y--> estimator --> safety
         ^                                    \\-----> observer --> controller
         \\------------------------- u -----------------------------------/

with `control.interconnect` by signal name (``check_unused=True``), and
`simulate_linear` runs it with `control.input_output_response` in chunks
(to report progress), returning a `TrackingResult`.

Signal names (API): u, y, x, v, xhat, vhat, m, d, c (true), m_hat, d_hat,
c_hat, cond, valid (estimator), m_f, d_f, c_f, held (safety); the loop's
only input is the sensor noise ``noise``.

Settings go through the scenario, which builds every block consistently.
``params`` passed to `control.input_output_response` reach only the keys the
blocks read at run time (``delta_obs``, ``obs_factor``, ``obs_ratio``, ``N_exc``,
``eta``, ``x_set``, ``amp_gain``,
``energy_tol``, ``rate_max``, ``cond_max``, and ``D``, ``eps`` of the Duffing
plant, observer and controller); structural settings (windows, the
estimator's model with its known D and eps, filters) are fixed when the
blocks are built, and the plants' m, d, c / a2, a3 params are overridden by
their schedules.
"""

from __future__ import annotations

import math
import sys as _sys

import control as ct
import numpy as np

from ._validation import check_choice, check_integer, check_noise
from .analysis import TrackingResult
from .baselines import (
    duffing_ekf_model,
    ekf_estimator,
    ekf_initial_state,
    ekf_tuning,
    linear_ekf_model,
)
from .controllers import (
    controller,
    controller_state,
    duffing_controller,
    duffing_controller_state,
)
from .estimators.arx import arx_estimator
from .estimators.modulating import modulating_estimator
from .errors import SimulationError
from .estimators.output_error import oe_estimator
from .models import duffing_model
from .observers import high_gain_observer, luenberger_observer
from .plants import modified_duffing, spring_mass_damper
from .safety import rate_limited_filter, safety_filter
from .sampling import sampled_plant
from .scenarios import DuffingScenario, LinearScenario

__all__ = [
    "DUFFING_SIGNALS",
    "SimulationError",
    "ESTIMATORS",
    "LOOP_SIGNALS",
    "duffing_blocks",
    "duffing_ekf",
    "duffing_initial_state",
    "duffing_loop",
    "linear_blocks",
    "linear_ekf",
    "linear_initial_state",
    "linear_loop",
    "simulate",
    "simulate_duffing",
    "simulate_linear",
]

LOOP_SIGNALS = ["u", "y", "x", "v", "xhat", "vhat", "m", "d", "c",
                "m_hat", "d_hat", "c_hat", "cond", "valid",
                "m_f", "d_f", "c_f", "held"]

ESTIMATORS = ("oe", "arx", "ekf")


def _connect(blocks, signals, name):
    """Join `blocks` by signal name: input ``noise``, outputs `signals`."""
    return ct.interconnect(blocks, inplist=["noise"], outlist=signals,
                           inputs=["noise"], outputs=signals, check_unused=True,
                           name=name)


def _stack_states(loop, parts: dict) -> np.ndarray:
    """Loop state from per-block initial states (zero for blocks not named)."""
    return np.concatenate([np.asarray(parts.get(sub.name, np.zeros(sub.nstates)),
                                      float) for sub in loop.syslist])


def linear_ekf(s: LinearScenario, noise: float = 0.0):
    """Return (block, initial block state) of the EKF tuned for `s` and `noise`.

    Model `linear_ekf_model` at the nominal parameters; Q, R, P0 by
    `ekf_tuning` from the scenario's q_theta, r_floor, p0_theta and `noise`.
    """
    nom = s.nominal
    model = linear_ekf_model(nom["m"], nom["d"], nom["c"])
    Q, R, P0 = ekf_tuning(model, s.dt, omega_0=math.sqrt(nom["c"] / nom["m"]),
                          x0=s.amplitude, noise=noise, q_theta=s.q_theta,
                          r_floor=s.r_floor, p0_theta=s.p0_theta)
    theta0 = model.theta_scale  # (omega_0**2, 2 delta, 1/m) of the nominal
    return (ekf_estimator(s.dt, model, Q=Q, R=R),
            ekf_initial_state(model, s.x0, theta0, P0))


def linear_blocks(scenario: LinearScenario, estimator: str = "oe",
                  noise: float = 0.0) -> list:
    """Return the blocks of the linear loop for `scenario` (unconnected).

    ``estimator='oe'`` (default) is the windowed output-error estimator,
    'arx' the paper's fading-memory ARX (Section 3.2); both with the
    Luenberger observer. With 'ekf' the EKF replaces estimator and observer;
    `noise` (the sensor's standard deviation) sets its measurement variance.
    """
    check_choice("estimator", estimator, ESTIMATORS)
    s, dt = scenario, scenario.dt
    plant = sampled_plant(spring_mass_damper(s.schedule, m=s.m, d=s.d, c=s.c), dt)
    sensor = ct.summing_junction(["x", "noise"], "y", name="sensor")
    safety = safety_filter(dt, s.nominal, cutoff=s.cutoff, ripple=s.ripple,
                           filter_order=s.filter_order, energy_tol=s.energy_tol,
                           N_energy=s.N_energy, trust_ratio=s.trust_ratio)
    ctrl = controller(dt, N_exc=s.N_exc, eta=s.eta, aux=s.aux, aux_level=s.aux_level,
                      aux_ratio=s.aux_ratio, aux_step=s.aux_step, N_aux=s.N_aux,
                      x_set=s.amplitude, amp_gain=s.amp_gain)
    if estimator == "ekf":
        return [plant, sensor, linear_ekf(s, noise)[0], safety, ctrl]
    if estimator == "oe":
        nom = s.nominal
        est = oe_estimator(dt, (nom["m"], nom["d"], nom["c"]), L=s.L, L_max=s.L_max,
                           mu=s.mu,
                           kappa=s.kappa, ratio=s.trust_ratio)
    else:
        est = arx_estimator(dt, r=s.r, tau=s.tau, conversion=s.conversion)
    obs = luenberger_observer(dt, delta_obs=s.delta_obs, obs_factor=s.obs_factor,
                              obs_ratio=s.obs_ratio)
    return [plant, sensor, est, safety, obs, ctrl]


def linear_loop(scenario: LinearScenario | None = None, estimator: str = "oe",
                *, noise: float = 0.0,
                name: str = "linear_loop") -> ct.InterconnectedSystem:
    """Create the closed resonance-tracking loop of Section 3 (Figure 2).

    Parameters
    ----------
    scenario : LinearScenario, optional
        Plant, schedule and tuning (default: Table 1).
    estimator : {'oe', 'arx', 'ekf'}, optional
        Parameter estimator: the windowed output-error fit (default, holds
        under sensor noise), the paper's fading-memory ARX (Section 3.2,
        for reproducing the paper), both with the Luenberger observer, or
        the EKF baseline replacing both.
    noise : float, optional
        Sensor noise standard deviation the EKF is tuned for.
    name : str, optional
        Name of the interconnected system.

    Returns
    -------
    loop : `control.InterconnectedSystem`
        Discrete-time system at ``scenario.dt``; input ``['noise']``
        (additive sensor noise in m), outputs `LOOP_SIGNALS`. Initial state:
        `linear_initial_state`.

    Examples
    --------
    >>> loop = linear_loop()
    >>> loop.input_labels, loop.output_labels[:3]
    (['noise'], ['u', 'y', 'x'])
    """
    scenario = LinearScenario() if scenario is None else scenario
    blocks = linear_blocks(scenario, estimator, noise)
    return _connect(blocks, LOOP_SIGNALS, name)


def linear_initial_state(loop: ct.InterconnectedSystem,
                         scenario: LinearScenario, noise: float = 0.0) -> np.ndarray:
    """Return the initial state of `linear_loop(scenario)`.

    Plant at (x0, v0); observer at (x0, 0): the initial deflection is taken
    as known (the noise-free position the device is set to), the velocity
    unknown; controller designed at t = 0 from that state and the nominal
    parameters; estimator and safety in their zero state (no estimate yet,
    filter at nominal); with the EKF, its prior at the nominal parameters.
    """
    s, nom = scenario, scenario.nominal
    parts = {
        "plant": [s.x0, s.v0],
        "observer": [s.x0, 0.0],
        "controller": controller_state(s.x0, 0.0, nom["m"], nom["d"], nom["c"],
                                       eta=s.eta, N_exc=s.N_exc, aux=s.aux,
                                       aux_step=s.aux_step),
    }
    if any(sub.name == "ekf" for sub in loop.syslist):
        parts["ekf"] = linear_ekf(s, noise)[1]
    return _stack_states(loop, parts)


def _progress(fraction: float, stream) -> None:
    bar = "#" * int(round(30 * fraction))
    stream.write(f"\rsimulating [{bar:<30}] {100 * fraction:5.1f} %")
    if fraction >= 1:
        stream.write("\n")
    stream.flush()


def simulate(loop, scenario, initial_state, *, noise: float = 0.0,
             seed: int | None = None, progress: bool | None = None,
             chunks: int = 20, **result_kw) -> TrackingResult:
    """Run `loop` over ``scenario.timepts`` with seeded sensor noise.

    The run is split into `chunks` consecutive `control.input_output_response`
    calls (to report progress); the discrete state carries everything, so the
    result equals one call.
    """
    check_noise(noise)
    if seed is not None and not (isinstance(seed, (int, np.integer)) and seed >= 0):
        raise ValueError(f"seed must be an integer >= 0; got seed={seed!r}")
    chunks = check_integer("chunks", chunks, 1)
    timepts = scenario.timepts
    rng = np.random.default_rng(seed)
    n = rng.standard_normal(timepts.size) * noise
    stream = _sys.stderr
    show = stream.isatty() if progress is None else progress
    x = initial_state
    edges = np.unique(np.linspace(0, timepts.size - 1, chunks + 1).astype(int))
    pieces = []
    for i, (a, b) in enumerate(zip(edges[:-1], edges[1:])):
        try:
            resp = ct.input_output_response(loop, timepts[a:b + 1], n[a:b + 1],
                                            initial_state=x)
        except (RuntimeError, FloatingPointError, OverflowError,
                np.linalg.LinAlgError) as exc:  # python-control: NaN -> "loop"
            raise SimulationError(timepts[a], timepts[b], exc) from exc
        x = resp.states[:, -1]
        pieces.append(resp)
        if show:
            _progress((i + 1) / (len(edges) - 1), stream)
    return TrackingResult.from_responses(pieces, scenario=scenario, noise=noise,
                                         seed=seed, **result_kw)


def simulate_linear(
    scenario: LinearScenario | None = None,
    *,
    estimator: str = "oe",
    noise: float = 0.0,
    seed: int | None = None,
    progress: bool | None = None,
    chunks: int = 20,
) -> TrackingResult:
    """Simulate the linear loop with `control.input_output_response`.

    Parameters
    ----------
    scenario : LinearScenario, optional
        Default: Table 1.
    estimator : {'oe', 'arx', 'ekf'}, optional
        Parameter estimator (see `linear_loop`; the EKF replaces estimator
        and observer).
    noise : float, optional
        Standard deviation in m of additive Gaussian sensor noise on y (the
        EKF is tuned for it).
    seed : int, optional
        Seed of `numpy.random.default_rng` for the noise.
    progress : bool, optional
        Show a progress bar on stderr (default: when stderr is a terminal).
    chunks : int, optional
        The run is split into this many consecutive calls (same result as
        one call: the discrete state carries everything).

    Returns
    -------
    TrackingResult
    """
    scenario = LinearScenario() if scenario is None else scenario
    loop = linear_loop(scenario, estimator, noise=noise)
    return simulate(loop, scenario, linear_initial_state(loop, scenario, noise),
                    noise=noise, seed=seed, progress=progress, chunks=chunks,
                    estimator=estimator, parameters=scenario.parameters)


# -- the modified Duffing loop (Section 4, Figure 5) -------------------------

DUFFING_SIGNALS = ["u", "y", "x", "v", "xhat", "vhat", "a2", "a3",
                   "a2_hat", "a3_hat", "cond", "valid", "a2_f", "a3_f", "held"]

DUFFING_ESTIMATORS = ("modulating", "ekf")


def duffing_ekf(s: DuffingScenario, noise: float = 0.0):
    """Return (block, initial block state) of the EKF tuned for `s` and `noise`.

    Model `duffing_ekf_model` (a2, a3 start at 0, as the estimator's do).
    """
    model = duffing_ekf_model(s.D, s.eps)
    Q, R, P0 = ekf_tuning(model, s.dt, omega_0=1.0, x0=s.amplitude, noise=noise,
                          q_theta=s.q_theta, r_floor=s.r_floor,
                          p0_theta=s.p0_theta)
    return (ekf_estimator(s.dt, model, Q=Q, R=R),
            ekf_initial_state(model, s.x0, (0.0, 0.0), P0))


def duffing_blocks(scenario: DuffingScenario, estimator: str = "modulating",
                   noise: float = 0.0) -> list:
    """Return the blocks of the Duffing loop for `scenario` (unconnected)."""
    check_choice("estimator", estimator, DUFFING_ESTIMATORS)
    s, dt = scenario, scenario.dt
    plant = sampled_plant(
        modified_duffing(s.schedule, D=s.D, eps=s.eps, a2=s.a2, a3=s.a3), dt,
        substeps=s.substeps)
    sensor = ct.summing_junction(["x", "noise"], "y", name="sensor")
    safety = rate_limited_filter(dt, s.parameters, rate_max=s.rate_max,
                                 cond_max=s.cond_max, limit=s.limit, cutoff=s.cutoff,
                                 ripple=s.ripple, filter_order=s.filter_order)
    ctrl = duffing_controller(dt, D=s.D, eps=s.eps, N_exc=s.N_exc, eta=s.eta,
                              form=s.excitation)
    if estimator == "ekf":
        return [plant, sensor, duffing_ekf(s, noise)[0], safety, ctrl]
    est = modulating_estimator(dt, duffing_model(s.D, s.eps), **s.estimator_settings)
    obs = high_gain_observer(dt, D=s.D, eps=s.eps, delta_obs=s.delta_obs,
                             obs_factor=s.obs_factor)
    return [plant, sensor, est, safety, obs, ctrl]


def duffing_loop(scenario: DuffingScenario | None = None,
                 estimator: str = "modulating", *, noise: float = 0.0,
                 name: str = "duffing_loop") -> ct.InterconnectedSystem:
    """Create the closed loop of Section 4 (Figure 5) for the Duffing oscillator.

    Returns
    -------
    loop : `control.InterconnectedSystem`
        Discrete-time at ``scenario.dt``; input ``['noise']``, outputs
        `DUFFING_SIGNALS`. Initial state: `duffing_initial_state`.
    """
    scenario = DuffingScenario() if scenario is None else scenario
    blocks = duffing_blocks(scenario, estimator, noise)
    return _connect(blocks, DUFFING_SIGNALS, name)


def duffing_initial_state(loop, scenario: DuffingScenario,
                          noise: float = 0.0) -> np.ndarray:
    """Initial state of `duffing_loop`: plant at (x0, v0), observer at (x0, 0),
    controller designed at t = 0 with the estimates at zero (Section 4.4)."""
    s = scenario
    parts = {
        "plant": [s.x0, s.v0],
        "observer": [s.x0, 0.0],
        "controller": duffing_controller_state(
            s.x0, 0.0, 0.0, 0.0, D=s.D, eps=s.eps, eta=s.eta, form=s.excitation,
            N_exc=s.N_exc),
    }
    if any(sub.name == "ekf" for sub in loop.syslist):
        parts["ekf"] = duffing_ekf(s, noise)[1]
    return _stack_states(loop, parts)


def simulate_duffing(
    scenario: DuffingScenario | None = None,
    *,
    estimator: str = "modulating",
    noise: float = 0.0,
    seed: int | None = None,
    progress: bool | None = None,
    chunks: int = 20,
) -> TrackingResult:
    """Simulate the Duffing loop (Table 2 by default); see `simulate_linear`."""
    scenario = DuffingScenario() if scenario is None else scenario
    loop = duffing_loop(scenario, estimator, noise=noise)
    return simulate(loop, scenario, duffing_initial_state(loop, scenario, noise),
                    noise=noise, seed=seed, progress=progress, chunks=chunks,
                    estimator=estimator, parameters=scenario.parameters)
