"""rtcontrol: resonance tracking by adaptive control, on python-control.

Public names, by module:

- plants: `spring_mass_damper` (eq. (1), continuous `NonlinearIOSystem`)
- sampling: `sampled_plant` (continuous plant -> discrete block, ZOH),
  `oscillator_zoh`, `zoh_matrices`, `rk4_step`
- scenarios: `LinearScenario` (Table 1), `StepSchedule`
- estimators: `arx_estimator` (Section 3.2 block), `arx_solve`,
  `arx_to_physical`, `arx_from_physical`, `estimate_linear` (offline)
- observers: `luenberger_observer` (Section 3.3), `luenberger_gain`
- controllers: `controller` (Section 3.1), `matching_excitation`
- safety: `safety_filter` (Section 3.4), `chebyshev_lowpass`,
  `energy_residual`
- loops: `linear_loop`, `linear_initial_state`, `simulate_linear`
- analysis: `TrackingResult` and the metrics
- plotting: `plot_parameters` (Fig. 3), `plot_response` (Fig. 4),
  `plot_velocity`, `plot_result`
"""

from .analysis import TrackingResult
from .controllers import controller, matching_excitation
from .estimators import (
    arx_estimator,
    arx_from_physical,
    arx_solve,
    arx_to_physical,
    estimate_linear,
)
from .loops import linear_initial_state, linear_loop, simulate_linear
from .observers import luenberger_gain, luenberger_observer
from .plants import spring_mass_damper
from .plotting import plot_parameters, plot_response, plot_result, plot_velocity
from .safety import chebyshev_lowpass, energy_residual, safety_filter
from .sampling import oscillator_zoh, rk4_step, sampled_plant, zoh_matrices
from .scenarios import LinearScenario, StepSchedule

__version__ = "0.1.0"

__all__ = [
    "LinearScenario",
    "StepSchedule",
    "TrackingResult",
    "arx_estimator",
    "arx_from_physical",
    "arx_solve",
    "arx_to_physical",
    "chebyshev_lowpass",
    "controller",
    "energy_residual",
    "estimate_linear",
    "linear_initial_state",
    "linear_loop",
    "luenberger_gain",
    "luenberger_observer",
    "matching_excitation",
    "oscillator_zoh",
    "plot_parameters",
    "plot_response",
    "plot_result",
    "plot_velocity",
    "rk4_step",
    "safety_filter",
    "sampled_plant",
    "simulate_linear",
    "spring_mass_damper",
    "zoh_matrices",
]
