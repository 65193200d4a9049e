"""rtcontrol: resonance tracking by adaptive control, on python-control.

Public names, by module:

- plants: `spring_mass_damper` (eq. (1)), `modified_duffing` (eq. (6)):
  continuous `NonlinearIOSystem` blocks with time-varying parameters
- sampling: `sampled_plant` (continuous plant -> discrete block, ZOH),
  `oscillator_zoh`, `zoh_matrices`, `rk4_step`
- scenarios: `LinearScenario` (Table 1; `with_jump` for one jump),
  `DuffingScenario` (Table 2), `StepSchedule`, `JUMP_GRID` (jumps around Table 1)
- models: `Model`, `Term`, `duffing_model`, `duffing_offset_model`,
  `linear_model`, `vanderpol_model` (equations linear in their unknowns)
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
- initial: `initial_state` (the start every block declares, for any
  `control.interconnect` of rtcontrol's blocks and the user's own),
  `declare_initial_state` (a user block's start)
- assembly: `loop_parts` (a scenario's loop: every block's settings)
- loops: `linear_loop`, `duffing_loop`, their initial states,
  `simulate` (any composed loop -> `TrackingResult`), `simulate_linear`,
  `simulate_duffing`, signal lists
- fast: `simulate_batch`, `simulate_run` (the same kernels in one compiled
  loop, `engine='auto'|'fast'|'python-control'`)
- tracker: `Tracker` (the loop without its plant, one sample at a time, for
  an instrument; checkpoints)
- compare: `compare` (every estimator, same noise, one table)
- sweeps: `sweep`, `random_points` (settings x noise x seeds -> a table, on
  any executor: local processes or a Dask cluster); autotuning: `autotune`
  (Section 6's knobs, optuna's TPE or scipy's differential evolution, on the
  same executor)
- campaign: `fault_campaign` (each sensor and actuator fault alone)
- bounds: `crlb`, `crlb_window` (Cramér–Rao bounds of omega_0 and d)
- gate: `gated` (a block reading the innovation gate's ``y_used``, ``ok``)
- health: `held_on_fault` (the safety logic holding while the health block's
  ``fault`` stands)
- tuning: `observer_error_system`, `observer_filter`, `mismatch_system`,
  `observer_poles`, `pole_sweep`, `velocity_noise_gain`
- analysis: `TrackingResult` and the metrics
- plotting: `plot_parameters` (Figs. 3, 7, 8), `plot_response` (4, 10),
  `plot_velocity` (9), `plot_result`, `plot_comparison`
"""

import importlib
import importlib.abc
import importlib.util
import sys

__version__ = "0.1.0"

# name -> module: imported on first use (PEP 562), so that `import rtcontrol`
# and the command line's argument parsing do not load python-control,
# scipy or matplotlib
_EXPORTS = {
    "TrackingResult": "loops.results",
    "ekf_estimator": "blocks.ekf",
    "compare": "studies.comparison", "sweep": "studies.sweeps", "random_points": "studies.sweeps",
    "autotune": "studies.autotune", "fault_campaign": "studies.campaign", "gated": "blocks.gate",
    "held_on_fault": "blocks.health",
    "crlb": "design.bounds", "crlb_window": "design.bounds",
    "controller": "blocks.controllers", "duffing_controller": "blocks.controllers",
    "duffing_excitation": "blocks.controllers", "matching_excitation": "blocks.controllers",
    "arx_estimator": "estimators", "arx_from_physical": "estimators",
    "arx_solve": "estimators", "arx_to_physical": "estimators",
    "estimate_linear": "estimators", "estimate_modulating": "estimators",
    "estimate_output_error": "estimators", "modulating_estimator": "estimators",
    "modulating_solve": "estimators", "oe_estimator": "estimators",
    "oe_step": "estimators",
    "simulate_batch": "loops.compiled", "simulate_run": "loops.compiled", "Tracker": "loops.tracker",
    "declare_initial_state": "initial", "initial_state": "initial",
    "loop_parts": "loops.assembly", "simulate": "loops.python_control",
    "DUFFING_SIGNALS": "loops.python_control", "LOOP_SIGNALS": "loops.python_control",
    "duffing_initial_state": "loops.python_control", "duffing_loop": "loops.python_control",
    "linear_initial_state": "loops.python_control", "linear_loop": "loops.python_control",
    "simulate_duffing": "loops.python_control", "simulate_linear": "loops.python_control",
    "parse_model": "model_parser", "load_recording": "io",
    "batch_estimate": "design.identification", "refine": "design.refine",
    "Model": "models", "Term": "models", "duffing_model": "models",
    "duffing_offset_model": "models",
    "linear_model": "models", "vanderpol_model": "models",
    "high_gain_observer": "blocks.observers", "luenberger_gain": "blocks.observers",
    "luenberger_observer": "blocks.observers",
    "modified_duffing": "blocks.plants", "spring_mass_damper": "blocks.plants",
    "plot_comparison": "plotting", "plot_identifiability": "plotting",
    "plot_observer": "plotting", "plot_parameters": "plotting",
    "plot_response": "plotting", "plot_result": "plotting", "plot_sweep": "plotting",
    "plot_tuning": "plotting", "plot_validation": "plotting", "plot_velocity": "plotting",
    "chebyshev_lowpass": "blocks.safety", "energy_residual": "blocks.safety",
    "rate_limited_filter": "blocks.safety", "safety_filter": "blocks.safety",
    "oscillator_zoh": "sampling", "rk4_step": "sampling", "sampled_plant": "sampling",
    "zoh_matrices": "sampling",
    "DuffingScenario": "loops.scenarios", "JUMP_GRID": "loops.scenarios",
    "LinearScenario": "loops.scenarios", "StepSchedule": "loops.scenarios",
    "TwoMassScenario": "loops.scenarios",
    "TwoMassResult": "loops.twomass", "simulate_twomass": "loops.twomass",
    "twomass_loop": "loops.twomass", "plot_twomass": "plotting",
    "mismatch_system": "design.observer_tuning", "observer_error_system": "design.observer_tuning",
    "observer_filter": "design.observer_tuning", "observer_poles": "design.observer_tuning", "pole_sweep": "design.observer_tuning",
    "velocity_noise_gain": "design.observer_tuning",
}


__all__ = [
    "DUFFING_SIGNALS", "DuffingScenario", "JUMP_GRID", "LOOP_SIGNALS",
    "LinearScenario", "Model",
    "StepSchedule", "Term", "Tracker", "TrackingResult", "TwoMassResult",
    "TwoMassScenario",
    "arx_estimator", "arx_from_physical", "batch_estimate", "load_recording",
    "parse_model", "refine",
    "arx_solve", "arx_to_physical", "autotune", "chebyshev_lowpass", "compare", "controller",
    "duffing_controller", "duffing_excitation", "duffing_initial_state",
    "crlb", "crlb_window", "declare_initial_state", "duffing_loop", "duffing_model", "duffing_offset_model",
    "ekf_estimator",
    "energy_residual", "fault_campaign", "gated", "held_on_fault",
    "estimate_linear", "estimate_modulating", "estimate_output_error",
    "high_gain_observer", "initial_state",
    "linear_initial_state", "linear_loop", "linear_model", "loop_parts", "luenberger_gain",
    "luenberger_observer", "matching_excitation", "mismatch_system",
    "modified_duffing", "modulating_estimator", "modulating_solve",
    "observer_error_system", "observer_filter", "observer_poles", "oe_estimator",
    "oe_step",
    "oscillator_zoh", "plot_comparison", "plot_identifiability", "plot_observer",
    "plot_parameters", "plot_response",
    "plot_result", "plot_sweep", "plot_tuning", "plot_validation", "plot_velocity",
    "pole_sweep", "random_points",
    "rate_limited_filter", "rk4_step", "safety_filter", "sampled_plant", "simulate",
    "simulate_batch",
    "simulate_duffing", "simulate_linear", "simulate_run", "simulate_twomass",
    "spring_mass_damper", "plot_twomass", "twomass_loop",
    "sweep",
    "vanderpol_model",
    "velocity_noise_gain", "zoh_matrices",
]


#: Module paths of earlier versions -> where the module lives now: importing
#: an old path gives the module itself (`_Moved`), so code and pickles that
#: name the old path keep working.
MOVED = {
    "plants": "blocks.plants", "sensor": "blocks.sensor", "actuator": "blocks.actuator",
    "gate": "blocks.gate", "observers": "blocks.observers",
    "controllers": "blocks.controllers", "safety": "blocks.safety", "pll": "blocks.pll",
    "baselines": "blocks.ekf", "mimo_blocks": "blocks.modal",
    "registry": "loops.registry", "scenarios": "loops.scenarios",
    "assembly": "loops.assembly", "fast": "loops.compiled", "tracker": "loops.tracker",
    "analysis": "loops.results", "twomass": "loops.twomass",
    "metrics": "studies.metrics", "sweeps": "studies.sweeps",
    "comparison": "studies.comparison", "campaign": "studies.campaign",
    "autotuning": "studies.autotune", "tuning": "design.observer_tuning",
    "bounds": "design.bounds", "identification": "design.identification",
}


class _Moved(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    """Finds ``rtcontrol.<old>`` (`MOVED`) as the module at its new path."""

    def find_spec(self, fullname, path=None, target=None):
        head, _, old = fullname.partition(".")
        if head == __name__ and old in MOVED:
            return importlib.util.spec_from_loader(fullname, self)
        return None

    def create_module(self, spec):
        module = importlib.import_module(f"{__name__}.{MOVED[spec.name.partition('.')[2]]}")
        self.spec = module.__spec__  # importlib sets the old path's next
        return module

    def exec_module(self, module):  # the module ran at its new path
        module.__spec__ = self.spec


if not any(isinstance(f, _Moved) for f in sys.meta_path):
    sys.meta_path.append(_Moved())


def __getattr__(name: str):
    module = _EXPORTS.get(name)
    if module is None:
        # a submodule used as an attribute (``rtcontrol.plotting.plot_x``)
        if not name.startswith("__") and importlib.util.find_spec(
                f"{__name__}.{name}") is not None:
            return importlib.import_module(f".{name}", __name__)
        raise AttributeError(f"module 'rtcontrol' has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_EXPORTS))
