"""rtcontrol: resonance tracking by adaptive control, on python-control.

Public names, by module:

- plants: `spring_mass_damper` (eq. (1)), `modified_duffing` (eq. (6)):
  continuous `NonlinearIOSystem` blocks with time-varying parameters
- sampling: `sampled_plant` (continuous plant -> discrete block, ZOH),
  `oscillator_zoh`, `zoh_matrices`, `rk4_step`
- scenarios: `LinearScenario` (Table 1; `with_jump` for one jump),
  `DuffingScenario` (Table 2), `StepSchedule`, `JUMP_GRID` (jumps around Table 1)
- models: `Model`, `Term`, `duffing_model`, `linear_model`,
  `vanderpol_model` (equations linear in their unknowns)
- estimators: `oe_estimator` (windowed output error, the linear loop's
  default under noise), `arx_estimator` (Section 3.2), `modulating_estimator`
  (Section 4.2), kernels `oe_step`, `arx_solve`, `arx_to_physical`,
  `modulating_solve`, offline `estimate_output_error`, `estimate_linear`,
  `estimate_modulating`
- observers: `luenberger_observer` (3.3), `high_gain_observer` (4.3)
- controllers: `controller` (3.1), `duffing_controller` (4.1),
  `matching_excitation`, `duffing_excitation`
- safety: `safety_filter` (3.4), `rate_limited_filter` (4.1), kernels
- baselines: `ekf_estimator` (filterpy EKF, joint state and parameters)
- loops: `linear_loop`, `duffing_loop`, their initial states,
  `simulate_linear`, `simulate_duffing`, signal lists
- fast: `simulate_batch`, `simulate_run` (the same kernels in one compiled
  loop, `engine='auto'|'fast'|'python-control'`)
- compare: `compare` (every estimator, same noise, one table)
- tuning: `observer_error_system`, `observer_filter`, `mismatch_system`,
  `observer_poles`, `pole_sweep`, `velocity_noise_gain`
- analysis: `TrackingResult` and the metrics
- plotting: `plot_parameters` (Figs. 3, 7, 8), `plot_response` (4, 10),
  `plot_velocity` (9), `plot_result`, `plot_comparison`
"""

from .analysis import TrackingResult
from .baselines import ekf_estimator
from .comparison import compare
from .controllers import (
    controller,
    duffing_controller,
    duffing_excitation,
    matching_excitation,
)
from .estimators import (
    arx_estimator,
    arx_from_physical,
    arx_solve,
    arx_to_physical,
    estimate_linear,
    estimate_modulating,
    estimate_output_error,
    modulating_estimator,
    modulating_solve,
    oe_estimator,
    oe_step,
)
from .fast import simulate_batch, simulate_run
from .loops import (
    DUFFING_SIGNALS,
    LOOP_SIGNALS,
    duffing_initial_state,
    duffing_loop,
    linear_initial_state,
    linear_loop,
    simulate_duffing,
    simulate_linear,
)
from .models import Model, Term, duffing_model, linear_model, vanderpol_model
from .observers import high_gain_observer, luenberger_gain, luenberger_observer
from .plants import modified_duffing, spring_mass_damper
from .plotting import (
    plot_comparison,
    plot_identifiability,
    plot_observer,
    plot_parameters,
    plot_response,
    plot_result,
    plot_velocity,
)
from .safety import (
    chebyshev_lowpass,
    energy_residual,
    rate_limited_filter,
    safety_filter,
)
from .sampling import oscillator_zoh, rk4_step, sampled_plant, zoh_matrices
from .scenarios import (
    JUMP_GRID,
    DuffingScenario,
    LinearScenario,
    StepSchedule,
)
from .tuning import (
    mismatch_system,
    observer_error_system,
    observer_filter,
    observer_poles,
    pole_sweep,
    velocity_noise_gain,
)

__version__ = "0.1.0"

__all__ = [
    "DUFFING_SIGNALS", "DuffingScenario", "JUMP_GRID", "LOOP_SIGNALS",
    "LinearScenario", "Model",
    "StepSchedule", "Term", "TrackingResult", "arx_estimator", "arx_from_physical",
    "arx_solve", "arx_to_physical", "chebyshev_lowpass", "compare", "controller",
    "duffing_controller", "duffing_excitation", "duffing_initial_state",
    "duffing_loop", "duffing_model", "ekf_estimator", "energy_residual",
    "estimate_linear", "estimate_modulating", "estimate_output_error",
    "high_gain_observer",
    "linear_initial_state", "linear_loop", "linear_model", "luenberger_gain",
    "luenberger_observer", "matching_excitation", "mismatch_system",
    "modified_duffing", "modulating_estimator", "modulating_solve",
    "observer_error_system", "observer_filter", "observer_poles", "oe_estimator",
    "oe_step",
    "oscillator_zoh", "plot_comparison", "plot_identifiability", "plot_observer",
    "plot_parameters", "plot_response",
    "plot_result", "plot_velocity", "pole_sweep", "rate_limited_filter",
    "rk4_step", "safety_filter", "sampled_plant", "simulate_batch",
    "simulate_duffing", "simulate_linear", "simulate_run", "spring_mass_damper",
    "vanderpol_model",
    "velocity_noise_gain", "zoh_matrices",
]
