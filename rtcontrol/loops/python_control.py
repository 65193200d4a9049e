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

import sys as _sys

import control as ct
import numpy as np

from ..reporter import progress_bar, show_progress
from .._validation import check_integer
from .results import TrackingResult
from .assembly import loop_parts
from ..blocks.ekf import duffing_ekf, linear_ekf
from ..errors import SimulationError, check_finite_signals
from .registry import DUFFING_SIGNALS, LOOP_SIGNALS, LOOPS, loop_kind
from ..initial import at_rest
from ..initial import initial_state as initial_state_of
from .scenarios import DuffingScenario, LinearScenario
from ..blocks.sensor import SensorSettings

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

ESTIMATORS = LOOPS["linear"].estimators


#: The loop's inputs: the sensor's additive disturbance and its lost samples
#: (1.0 where lost; a NaN signal would stop ``interconnect``).
LOOP_INPUTS = ["noise", "lost"]



def _connect(blocks, signals, name):
    """Join `blocks` by signal name: inputs `LOOP_INPUTS`, outputs `signals`."""
    return ct.interconnect(blocks, inplist=LOOP_INPUTS, outlist=signals,
                           inputs=LOOP_INPUTS, outputs=signals, check_unused=True,
                           name=name)


def linear_blocks(scenario: LinearScenario, estimator: str = "oe",
                  noise: float = 0.0) -> list:
    """Return the blocks of the linear loop for `scenario` (unconnected).

    ``estimator='oe'`` (default) is the windowed output-error estimator,
    'arx' the paper's fading-memory ARX (Section 3.2); both with the
    Luenberger observer. With 'ekf' the EKF replaces estimator and observer;
    `noise` (the sensor's standard deviation) sets its measurement variance.
    """
    return loop_parts(scenario, estimator).blocks(noise)


def linear_loop(scenario: LinearScenario | None = None, estimator: str = "oe",
                *, noise: float = 0.0,
                name: str = "linear_loop") -> ct.InterconnectedSystem:
    """Create the closed resonance-tracking loop of Section 3 (Figure 2).

    Parameters
    ----------
    scenario : LinearScenario, optional
        Plant, schedule and tuning (default: Table 1).
    estimator : {'oe', 'arx', 'ekf', 'pll'}, optional
        Parameter estimator: the windowed output-error fit (default, holds
        under sensor noise), the paper's fading-memory ARX (Section 3.2,
        for reproducing the paper), both with the Luenberger observer, the
        EKF baseline replacing both, or the PLL + AGC baseline
        (`rtcontrol.blocks.pll`) replacing estimator, observer and controller.
    noise : float, optional
        Sensor noise standard deviation the EKF is tuned for.
    name : str, optional
        Name of the interconnected system.

    Returns
    -------
    loop : `control.InterconnectedSystem`
        Discrete-time system at ``scenario.dt``; input ``['noise']``
        (additive sensor noise in m), outputs `LOOP_SIGNALS` (then the
        output-error estimator's ``offset_hat``, ``offset_se``). Initial state:
        `linear_initial_state`.

    Examples
    --------
    >>> loop = linear_loop()
    >>> loop.input_labels, loop.output_labels[:3]
    (['noise'], ['u', 'y', 'x'])
    """
    scenario = LinearScenario() if scenario is None else scenario
    parts = loop_parts(scenario, estimator)
    return _connect(parts.blocks(noise), parts.signals, name)


def linear_initial_state(loop: ct.InterconnectedSystem,
                         scenario: LinearScenario, noise: float = 0.0) -> np.ndarray:
    """Return the initial state of `linear_loop(scenario)` (`initial_state`).

    Plant at (x0, v0); observer at (x0, 0): the initial deflection is taken
    as known (the noise-free position the device is set to), the velocity
    unknown; controller designed at t = 0 from that state and the nominal
    parameters; estimator and safety in their zero state (no estimate yet,
    filter at nominal); with the EKF, its prior at the nominal parameters
    (fixed when the loop was built for its `noise`, which is not read here).
    """
    return initial_state_of(loop, scenario)


def _progress(fraction: float, stream) -> None:
    progress_bar(fraction, stream)


#: What a failing run raises inside `control.input_output_response` (a NaN
#: reaches python-control as "algebraic loop", a RuntimeError).
RUN_ERRORS = (RuntimeError, FloatingPointError, OverflowError, np.linalg.LinAlgError)


def run_chunks(loop, timepts, inputs, x, edges, progress=None,
               errors=RUN_ERRORS) -> list:
    """`control.input_output_response` of `loop` over consecutive chunks
    [edges[i], edges[i + 1]] of `timepts` from state `x`, the last state of
    each chunk starting the next (the discrete state carries everything, so
    the pieces equal one call); progress on stderr (default: when it is a
    terminal). `errors` raised inside become `SimulationError` naming the
    chunk. Returns the responses."""
    stream = _sys.stderr
    show = show_progress(progress, stream)
    pieces = []
    for i, (a, b) in enumerate(zip(edges[:-1], edges[1:])):
        try:
            resp = ct.input_output_response(loop, timepts[a:b + 1], inputs[:, a:b + 1],
                                            initial_state=x)
        except errors as exc:
            raise SimulationError(timepts[a], timepts[b], exc) from exc
        check_finite_signals(np.atleast_2d(resp.outputs), resp.time, resp.output_labels,
                             timepts[a], timepts[b], "python-control", exempt=())
        x = resp.states[:, -1]
        pieces.append(resp)
        if show:
            _progress((i + 1) / (len(edges) - 1), stream)
    return pieces


def simulate(loop, scenario, initial_state=None, *, noise: float = 0.0,
             seed: int | None = None, progress: bool | None = None,
             chunks: int = 20, estimator: str | None = None,
             **result_kw) -> TrackingResult:
    """Run a closed loop over ``scenario.timepts`` with seeded sensor noise.

    Parameters
    ----------
    loop : `control.InterconnectedSystem`
        Any discrete loop at ``scenario.dt`` whose inputs are among
        ``noise`` (the sensor's additive noise in m) and ``lost`` (1.0 where
        a sample is lost), e.g. `linear_loop` or a loop composed of
        rtcontrol's blocks and the user's own.
    scenario : LinearScenario or DuffingScenario
    initial_state : array_like, optional
        Default: `rtcontrol.initial.initial_state` (every block's declared
        start).
    noise : float, optional
        Standard deviation of the sensor noise in m.
    seed : int, optional
        Seed of the noise (and of the scenario's sensor faults).
    progress : bool, optional
        Progress bar on stderr (default: when stderr is a terminal).
    chunks : int, optional
        The run is split into this many consecutive
        `control.input_output_response` calls (to report progress); the
        discrete state carries everything, so the result equals one call.
    estimator : str, optional
        The estimator's name in the result (default: the loop's default).

    Returns
    -------
    TrackingResult

    Raises
    ------
    ValueError
        If the loop would start at rest (plant state and force zero: a
        discrete loop started at zero stays there, see `rtcontrol.initial`),
        or has an input other than ``noise`` and ``lost``, or the scenario
        loses samples and the loop has no ``lost`` input.
    """
    chunks = check_integer("chunks", chunks, 1)
    timepts = scenario.timepts
    x0 = (initial_state_of(loop, scenario) if initial_state is None
          else np.asarray(initial_state, float))
    if x0.shape != (loop.nstates,):
        raise ValueError(f"initial_state must have the loop's {loop.nstates} states; "
                         f"got shape {x0.shape}")
    w, lost = SensorSettings.from_scenario(scenario).disturbance(timepts.size, noise,
                                                                 seed)
    signals = {"noise": w, "lost": lost.astype(float)}
    unknown = [s for s in loop.input_labels if s not in signals]
    if unknown:
        raise ValueError(f"the loop's inputs must be among 'noise', 'lost'; got "
                         f"{', '.join(map(repr, unknown))}")
    if lost.any() and "lost" not in loop.input_labels:
        raise ValueError(f"the scenario loses samples (y_dropout={scenario.y_dropout}) "
                         f"but the loop has no 'lost' input")
    if at_rest(loop, x0):
        raise ValueError(
            "the loop starts at rest (plant state and force u zero) and would stay "
            "there: pass initial_state=rt.initial_state(loop, scenario), or omit it; a "
            "block of your own declares its start with rt.declare_initial_state(block, "
            "state)")
    n = np.vstack([signals[s] for s in loop.input_labels])
    edges = np.unique(np.linspace(0, timepts.size - 1, chunks + 1).astype(int))
    pieces = run_chunks(loop, timepts, n, x0, edges, progress)
    estimator = loop_kind(scenario).default if estimator is None else estimator
    result_kw.setdefault("parameters", tuple(scenario.parameters))
    result = TrackingResult.from_responses(pieces, scenario=scenario, noise=noise,
                                           seed=seed, estimator=estimator, **result_kw)
    if "y" in result.response.output_labels:
        result.response.y[result.response.output_labels.index("y"), lost] = np.nan
    return result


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

DUFFING_ESTIMATORS = LOOPS["duffing"].estimators


def duffing_blocks(scenario: DuffingScenario, estimator: str = "modulating",
                   noise: float = 0.0) -> list:
    """Return the blocks of the Duffing loop for `scenario` (unconnected)."""
    return loop_parts(scenario, estimator).blocks(noise)


def duffing_loop(scenario: DuffingScenario | None = None,
                 estimator: str = "modulating", *, noise: float = 0.0,
                 name: str = "duffing_loop") -> ct.InterconnectedSystem:
    """Create the closed loop of Section 4 (Figure 5) for the Duffing oscillator.

    Returns
    -------
    loop : `control.InterconnectedSystem`
        Discrete-time at ``scenario.dt``; input ``['noise']``, outputs
        `DUFFING_SIGNALS` (then the estimator's ``offset_hat``, ``offset_se``
        where it estimates the sensor offset, ``offset=1``). Initial state:
        `duffing_initial_state`.
    """
    scenario = DuffingScenario() if scenario is None else scenario
    parts = loop_parts(scenario, estimator)
    return _connect(parts.blocks(noise), parts.signals, name)


def duffing_initial_state(loop, scenario: DuffingScenario,
                          noise: float = 0.0) -> np.ndarray:
    """Initial state of `duffing_loop`: plant at (x0, v0), observer at (x0, 0),
    controller designed at t = 0 with the estimates at zero (Section 4.4)."""
    return initial_state_of(loop, scenario)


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
