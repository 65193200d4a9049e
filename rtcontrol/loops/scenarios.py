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

from .._choices import AUX, CONVERSIONS, FORMS, OBSERVERS, QUADRATURES, SOLVERS
from .._settings import (
    Choice,
    Custom,
    Finite,
    Integer,
    NonNegative,
    Open,
    Positive,
    Rate,
    check_settings,
    documented,
    setting,
)
from .._validation import (
    MAX_FILTER_ORDER,
    MAX_N_W,
    MAX_RIPPLE_DB,
    MAX_SAMPLES,
    MAX_SUBSTEPS,
    MIN_RIPPLE_DB,
    check_integer,
    check_positive,
    check_run_length,
    check_state_memory,
    check_unit_interval,
)

__all__ = ["JUMP_GRID", "DuffingScenario", "Hardware", "LinearScenario", "LowPass", "OnlineSE",
           "StepSchedule",
           "TWOMASS_MODES", "TwoMassScenario"]

#: The jump grid around Table 1: factors per parameter of one
#: jump, for `LinearScenario.with_jump`; the last two move omega_0 by x2.24
#: and x0.45 at once.
JUMP_GRID = {
    "m-50%": {"m": 0.5}, "m-20%": {"m": 0.8}, "m+20%": {"m": 1.2},
    "m+50%": {"m": 1.5}, "m+150%": {"m": 2.5},
    "c-50%": {"c": 0.5}, "c-20%": {"c": 0.8}, "c+20%": {"c": 1.2},
    "c+50%": {"c": 1.5}, "c+150%": {"c": 2.5},
    "d-50%": {"d": 0.5}, "d+150%": {"d": 2.5},
    "m-50%,c+150%": {"m": 0.5, "c": 2.5}, "m+150%,c-50%": {"m": 2.5, "c": 0.5},
}

_DEFAULT_L = 150  # output-error window in samples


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


class _Scenario:
    """What both tables share: the time grid, the schedule, `replace`.

    Subclasses are frozen dataclasses with ``dt``, ``t_sim``, a
    ``parameters`` tuple and ``{name}_step`` fields.
    """

    parameters: tuple = ()
    #: Signal suffixes of the sensed positions (`rtcontrol.blocks.sensor`): one, x -> y.
    channels = ("",)
    #: The observer's prediction of each sensed position (what the innovation
    #: gate compares y with, `rtcontrol.blocks.gate`).
    predictions = ("xhat",)

    @property
    def n_steps(self) -> int:
        """Number of sample intervals: ``round(t_sim / dt)``."""
        return int(round(self.t_sim / self.dt))

    @property
    def timepts(self) -> np.ndarray:
        """Sample times t_0 ... t_N."""
        return np.arange(self.n_steps + 1) * self.dt

    @property
    def schedule(self) -> StepSchedule:
        """True parameters as a function of time (steps at fractions of t_sim)."""
        steps = []
        for name in self.parameters:
            frac, value = getattr(self, f"{name}_step")
            if frac < 1:
                steps.append((frac * self.t_sim, name, value))
        return StepSchedule({k: getattr(self, k) for k in self.parameters},
                            tuple(steps))

    def _check_memory(self, n: int) -> None:
        check_state_memory(self.t_sim, self.dt, n, *self._loop_states())

    def replace(self, **settings):
        """Return a copy with `settings` changed (validated)."""
        return dataclasses.replace(self, **settings)


_RUN = "at most the run's samples"


def _samples(s) -> int:
    """Samples of the run of `s` (t_sim, dt), at least the loop's peak window."""
    n = check_run_length(s.t_sim, s.dt)
    window = getattr(s, "peak_window", 0)
    if n < window:
        raise ValueError(
            f"t_sim must span at least {window} samples of dt={s.dt!r} "
            f"(t_sim >= {(window - 1) * s.dt:g}); got t_sim={s.t_sim!r}")
    return n


def _check_outlier(name: str, out) -> None:
    if not (isinstance(out, tuple) and len(out) == 2):
        raise ValueError(f"{name} must be (RATE, SCALE), on the command line "
                         f"RATE,SCALE; got {name}={out!r}")
    check_unit_interval(f"{name} rate", out[0])
    check_positive(f"{name} scale", out[1])


def _check_step(name: str, step, positive: bool = False) -> None:
    """A ``<name>_step`` setting: (FRACTION >= 0, finite VALUE), VALUE > 0 with
    `positive`; anything else (a non-number included) is named."""
    ok = isinstance(step, tuple) and len(step) == 2
    if ok:
        try:
            frac, value = (float(v) for v in step)
        except (TypeError, ValueError):
            ok = False
        else:
            ok = (0 <= frac and math.isfinite(frac) and math.isfinite(value)
                  and (value > 0 or not positive))
    if not ok:
        what = "VALUE > 0" if positive else "finite VALUE"
        raise ValueError(f"{name}_step must be (FRACTION >= 0, {what}), on the command "
                         f"line FRACTION,VALUE; got {name}_step={step!r}")


def _linear_step(name: str, step) -> None:
    _check_step(name.removesuffix("_step"), step)
    check_positive(name, step[1])


def _check_above_one(name: str, value) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 1:
        raise ValueError(f"{name} must be > 1; got {name}={value!r}")


#: A step of a parameter: (fraction of t_sim, new value).
_STEP = Custom(lambda name, v: _check_step(name.removesuffix("_step"), v),
               "(FRACTION >= 0, finite VALUE)")
_POSITIVE_STEP = Custom(lambda name, v: _check_step(name.removesuffix("_step"), v, True),
                        "(FRACTION >= 0, VALUE > 0)")
_LINEAR_STEP = Custom(_linear_step, "(FRACTION >= 0, VALUE > 0)")
_IN_RUN = Integer(1, _samples, _RUN)


@documented
@dataclass(frozen=True, kw_only=True)
class LowPass:
    """The safety logic's Chebyshev type-I low-pass of the estimates
    (`rtcontrol.blocks.safety`), a mixin of both SISO scenarios."""

    cutoff: float = setting(0.075, "Nyquist", Open(0, 1),
        "Cut-off of the estimates' Chebyshev low-pass as a fraction of the Nyquist "
        "frequency.")
    ripple: float = setting(0.5, "dB", Positive(MAX_RIPPLE_DB, MIN_RIPPLE_DB, "dB"),
        "Pass-band ripple of the Chebyshev type-I filter.")
    filter_order: int = setting(2, "", Integer(1, MAX_FILTER_ORDER),
        "Order of the Chebyshev filter.")


@documented
@dataclass(frozen=True, kw_only=True)
class OnlineSE:
    """Whether the paper's estimators compute their standard errors online, a
    mixin of both SISO scenarios."""

    se: int = setting(0, "", Integer(0, 1, flag=True),
        "1: the ARX fit and the sliding modulating kernel (Table 2's cosines with "
        "least squares) compute the standard errors of their raw estimates online "
        "(``<p>_se``, `rtcontrol.estimators._se`); 0: only where they are used (the "
        "safety logic's `se_max`), else they read unbounded and each sample costs less, "
        "the estimates the same. The output-error estimator, the window fit and the "
        "EKF always compute them. ``rtcontrol run --se`` sets it.")

    @property
    def online_se(self) -> bool:
        """Whether the ARX and sliding estimators compute standard errors: `se`
        is 1, or the safety logic tests them (`se_max`)."""
        return bool(self.se) or self.se_max is not None


@documented
@dataclass(frozen=True, kw_only=True)
class Hardware:
    """Faults of a real sensor and actuator, and the innovation gate.

    A mixin of both scenarios; the drivers inject the faults (seeded with the
    noise seed, `rtcontrol.blocks.sensor`, `rtcontrol.blocks.actuator`) and every loop
    runs the gate (`rtcontrol.blocks.gate`). Defaults: an ideal sensor and actuator.

    """

    y_dropout: float = setting(0.0, "", Rate(), "Probability that a sample is lost (y NaN).")
    y_outlier: tuple = setting((0.0, 100.0), "(1, x0)", Custom(
        _check_outlier, "(RATE in [0, 1), SCALE > 0)"),
        "``(RATE, SCALE)``: probability of a spike per sample and its size in units of the "
        "initial amplitude (x0 when v0 = 0; random sign).")
    y_bits: int | None = setting(None, "bits", Integer(1, 52, "the float64 mantissa",
                                                       optional=True),
        "ADC resolution: 2**y_bits codes of 2 y_range / 2**y_bits over the full scale "
        "(mid-tread); None: no quantisation.")
    y_range: float | None = setting(None, "as y", Positive(optional=True),
        "Sensor full scale: y is clipped to +-y_range (None: 2 x0 with an ADC, none "
        "without).")
    y_offset: float = setting(0.0, "as y", Finite(), "Sensor offset, added to y.")
    y_drift: float = setting(0.0, "y per time unit", Finite(),
        "Change of the sensor offset per unit time (s, or the Duffing loop's time unit).")
    u_hidden_max: float | None = setting(None, "as u", Positive(optional=True),
        "Actuator limit the controller does not know: the plant receives the commanded "
        "force clipped to +-u_hidden_max (None: none).")
    gate: float | None = setting(8.0, "innovation RMS", Positive(1e6, 1.0, optional=True),
        "Innovation gate: a sample whose innovation y - xhat exceeds `gate` times the "
        "tracked innovation RMS is treated as lost (None: off).")
    N_gate: int = setting(100, "samples", Integer(1, MAX_SAMPLES),
        "Samples over which the innovation RMS is tracked (exponential forgetting).")
    gate_run: int = setting(1, "samples", Integer(1, MAX_SAMPLES),
        "Samples rejected in a row after which the gate accepts again and restarts its "
        "RMS there (a real change is persistent, a spike is not; benchmarks/README.md, "
        "\"The gate's run length\").")
    offset: int = setting(0, "", Integer(0, 1, flag=True),
        "1: the estimator also fits a sensor offset (distinct from the fault `y_offset`): "
        "the output-error estimator a constant per window (Section 5.1's p0), the "
        "modulating estimator the offset-aware model "
        "`rtcontrol.models.duffing_offset_model` (the ARX and EKF baselines have no "
        "offset term: the setting does not change them); 0: none (benchmarks/README.md, "
        "\"Offset estimation\").")

    @property
    def random_faults(self) -> bool:
        """True if the faults draw from the seed (lost samples, spikes): then
        a run depends on its seed even without sensor noise."""
        return self.y_dropout > 0 or self.y_outlier[0] > 0


@documented
@dataclass(frozen=True, kw_only=True)
class LinearScenario(_Scenario, LowPass, OnlineSE, Hardware):
    """Table 1 of the paper: linear oscillator, model and loop settings.

    All quantities in SI units. Defaults reproduce Section 3.4: steps of
    m (100 → 120 ng) at t_sim/4, d (3.0e-5 → 4.0e-5 Ns/m) at t_sim/2 and
    c (30 → 25 N/m) at 3 t_sim/4.

    """

    dt: float = setting(3.6e-6, "s", Positive(),
        "Sample time. A run has ``round(t_sim / dt) + 1`` samples (t_0 ... t_N).")
    t_sim: float = setting(3.6e-3, "s", Positive(), "Simulation time.")
    x0: float = setting(0.02, "m", Finite(), "Initial position of the plant.")
    v0: float = setting(0.0, "m/s", Finite(), "Initial velocity of the plant.")
    m: float = setting(100e-9, "kg", Positive(), "Initial true mass.")
    d: float = setting(3.0e-5, "Ns/m", Positive(), "Initial true damping.")
    c: float = setting(30.0, "N/m", Positive(), "Initial true stiffness.")
    m_step: tuple = setting((0.25, 120e-9), "(1, kg)", _LINEAR_STEP, "``(fraction of t_sim, new value)`` of the step of m (a fraction of 1 or more: no step inside the run).")
    d_step: tuple = setting((0.5, 4.0e-5), "(1, Ns/m)", _LINEAR_STEP, "``(fraction of t_sim, new value)`` of the step of d (a fraction of 1 or more: no step inside the run).")
    c_step: tuple = setting((0.75, 25.0), "(1, N/m)", _LINEAR_STEP, "``(fraction of t_sim, new value)`` of the step of c (a fraction of 1 or more: no step inside the run).")
    r: float = setting(0.8, "", Open(0, 1),
        "Fading-memory factor of the ARX fit (Section 3.2): rows n = 0 ... N with N the "
        "smallest integer > 4 such that r**N < tau.")
    tau: float = setting(2e-5, "", Open(0, 1),
        "Tolerance that sets the ARX fit's number of rows (see `r`).")
    conversion: str = setting("zoh", "", Choice(CONVERSIONS),
        "ARX to (m, d, c) conversion: 'zoh' the exact inversion of (5), 'tustin' the "
        "paper's Tustin approximation.")
    N_exc: int = setting(50, "samples", _IN_RUN, "Excitation update interval.")
    # Omega / omega_0 near resonance, the loop's purpose (measured: eta =
    # 1e-300 makes a NaN in the oe loop)
    eta: float = setting(1.0, "", Positive(10.0, 0.1),
        "Frequency ratio Omega / omega_0 (paper: 1).")
    u_max: float | None = setting(None, "N", Positive(optional=True),
        "Largest force the controller commands (an actuator limit it knows); None: 10 x "
        "the nominal resonant force d_nom omega_0 x0 (covers the jump grid, `JUMP_GRID`).")
    delta_obs: float | None = setting(None, "1/s", Positive(optional=True),
        "Observer decay rate; None: the rule of `obs_ratio`, or of `obs_factor`.")
    obs_factor: float = setting(10.0, "", Positive(),
        "Observer decay rate as a multiple of the estimated delta = d_f / (2 m_f) when "
        "`delta_obs` and `obs_ratio` are None (the paper's Table 1: 10 delta).")
    obs_ratio: float | None = setting(0.43, "", Positive(optional=True),
        "Observer decay rate as a multiple of the current omega_0 estimate when "
        "`delta_obs` is None (the optimum of the delta_obs study, docs/observer-tuning.md; "
        "it follows omega_0 through jumps). None: the paper's ``obs_factor * delta``, whose "
        "double pole at 0.08 omega_0 amplifies the observer error after a jump about "
        "omega_0 / delta_obs-fold before it decays (docs/linear.md, \"Jumps\").")
    offset: int = setting(1, "", Integer(0, 1, flag=True),
        "1 (the default): the output-error estimator (`oe`) also estimates a sensor offset "
        "(distinct from the fault `y_offset`) on its own, slow time scale: each full "
        "window eliminates a constant, a fading average of trusted windows (`offset_hat`) "
        "is subtracted from y before every block and taken as known in the short windows "
        "of a re-acquisition (docs/faults.md, \"Sensor offset\"). The ARX, EKF and PLL "
        "baselines have no offset term: the setting does not change them. 0: none.")
    m_nom: float | None = setting(80e-9, "kg", Positive(optional=True),
        "Nominal mass used until the first trusted estimate; None: the initial true value. "
        "The defaults of m_nom, d_nom, c_nom are the lower ends of Table 1's ranges, "
        "deliberately not the true initial values: a loop started exactly in its own "
        "steady state has no transient, and the ARX system is then nearly of rank 2 "
        "(Section 5.1), which costs accuracy until the first step.")
    d_nom: float | None = setting(1.91e-5, "Ns/m", Positive(optional=True),
        "Nominal damping used until the first trusted estimate (see `m_nom`).")
    c_nom: float | None = setting(25.0, "N/m", Positive(optional=True),
        "Nominal stiffness used until the first trusted estimate (see `m_nom`).")
    energy_tol: float = setting(0.05, "", Positive(),
        "Largest accepted relative energy-balance residual of an estimate.")
    N_energy: int = setting(25, "samples", Integer(4, _samples, _RUN),
        "Window of the energy-balance check.")
    trust_ratio: float = setting(10.0, "", Custom(_check_above_one, "> 1"),
        "Estimates outside a factor trust_ratio of the nominal values are not trusted "
        "(outlier guard).")
    se_max: float | None = setting(None, "", Positive(optional=True),
        "Largest relative standard error of omega_0 and d (the estimator's ``w0_se``, "
        "``d_se``) of a trusted estimate; None: no such test "
        "(`rtcontrol.blocks.safety.tracked_se`).")
    q_theta: float = setting(0.05, "", Positive(),
        "EKF baseline (`rtcontrol.blocks.ekf`): relative parameter random walk per "
        "oscillation period.")
    r_floor: float = setting(1e-6, "x0", Positive(),
        "EKF baseline: measurement-noise floor relative to x0.")
    p0_theta: float = setting(0.5, "", Positive(),
        "EKF baseline: initial relative parameter uncertainty.")
    # a window longer than the run never fills; the default stays legal
    # for short runs (the oe estimator then holds the nominal values)
    L: int = setting(_DEFAULT_L, "samples", Integer(
        10, lambda s: max(_samples(s), _DEFAULT_L), f"at most the run's samples or {_DEFAULT_L}"),
        "Window of the output-error estimator (`rtcontrol.estimators.output_error`, the "
        "default ``estimator='oe'``); the window after a jump grows back to L.")
    L_max: int | None = setting(None, "samples", Integer(10, optional=True),
        "Longest window of the output-error estimator (>= L; None: 2 L): in steady state "
        "the window grows from L to L_max (docs/linear.md, \"Jumps\").")
    mu: float = setting(500.0, "", Positive(),
        "Damping of the output-error fit per unit noise-to-signal power ratio.")
    kappa: float = setting(0.25, "", Positive(),
        "Trust margin of the output-error fit: valid if its RMS is within 1 + kappa of "
        "the tracked noise floor.")
    aux: str = setting("none", "", Choice(AUX),
        "Identifiability excitation (`rtcontrol.blocks.controllers.controller`): 'none' "
        "(the paper), 'tone' (a second force component aux_level abs(F) at aux_ratio "
        "Omega) or 'steps' (frequency ratio eta (1 +- aux_step), alternating every N_aux "
        "updates). With 'none' only omega_0 and d are identifiable in steady state "
        "(Section 5.1).")
    aux_level: float = setting(0.5, "abs(F)", Positive(),
        "Amplitude of the 'tone' excitation relative to the resonant force.")
    aux_ratio: float = setting(0.8, "Omega", Positive(),
        "Frequency of the 'tone' excitation relative to Omega.")
    aux_step: float = setting(0.005, "", Open(0, 1),
        "Relative frequency step of the 'steps' excitation.")
    N_aux: int = setting(1, "updates", _IN_RUN,
        "Excitation updates between the frequency steps of the 'steps' excitation.")
    amp_gain: float = setting(10.0, "delta", NonNegative(),
        "Amplitude regulation of the controller (`matching_excitation`): the amplitude "
        "returns to the initial amplitude at the rate amp_gain * delta (delta = d / 2m), "
        "the correcting force bounded by the resonant force. 0 is the paper's law, which "
        "keeps whatever amplitude the state has (a jump that lowers omega_0 can leave "
        "1.4 x0).")
    observer: str = setting("luenberger", "", Choice(OBSERVERS),
        "'luenberger' (Section 3.3), or 'none': the paper's observer-free variant "
        "(Section 6, \"a signal of constant amplitude with time-varying frequency "
        "according to the estimated system parameters\"): the drive keeps the amplitude "
        "of its first design and follows eta sqrt(c_f / m_f), phase-continuous, at every "
        "update (`rtcontrol.blocks.controllers.free_excitation`); no state estimate "
        "enters it. The observer still predicts y for the innovation gate "
        "(`rtcontrol.blocks.gate`) unless ``gate`` is None. 'none' needs ``aux='none'``; "
        "not with the PLL (it has its own oscillator).")
    pll_k: float = setting(10.0, "d_nom / 2 m_nom", Positive(),
        "PLL + AGC baseline (``estimator='pll'``, `rtcontrol.blocks.pll`): natural "
        "frequency of its phase and amplitude loops in units of the nominal "
        "half-bandwidth (a PLL slower than the resonator cannot follow Table 1's steps).")
    pll_order: int = setting(2, "sections", Integer(1, 8),
        "PLL baseline: the lock-in's low-pass sections.")
    pll_ratio: float = setting(20.0, "", Positive(),
        "PLL baseline: the lock-in's cut-off in units of the loops' natural frequency.")
    pll_sync: int = setting(1, "", Integer(0, 1, flag=True),
        "PLL baseline: 1 averages the mixer over one drive period first (the sync "
        "filter); 0: the sections only.")

    def __post_init__(self):
        check_settings(self)
        n = _check_common(self)
        if self.observer == "none" and self.aux != "none":
            raise ValueError("observer='none' (the observer-free drive) needs "
                             f"aux='none'; got aux={self.aux!r}")
        if self.L_max is not None:
            check_integer("L_max", self.L_max, self.L)
        _check_sampling(self)
        _check_pll(self)
        self._check_memory(n)

    # -- derived quantities -------------------------------------------------
    kind = "linear"  # the loop (`rtcontrol.loops.registry.LOOPS`)
    parameters = ("m", "d", "c")

    def _loop_states(self) -> tuple:
        """Upper bound of the loop's state count over the estimators, and
        what sets it. Measured with `linear_loop` (tests/test_scenarios.py):
        oe 5 L_max + 2 N_energy + 3 filter_order + 47 (L_max = 2 L by
        default: the windows of y and u and the error's sensitivity to
        them, 3 per sample); arx, ekf 2 N_energy + 3 filter_order + 72. The
        PLL's own count (its sync filter's ring grows as 1 / dt) is checked
        where its loop is built (`rtcontrol.loops.assembly.loop_parts`), so it does
        not limit the other estimators' runs."""
        n = 5 * self.oe_window + 2 * self.N_energy + 3 * self.filter_order + 120
        return int(n), " (L_max, N_energy)"
    steady_window = 1e-4  # s: steady state = median over the last 0.1 ms
    peak_window = 100  # samples per resonance-amplitude window

    def with_jump(self, factors: dict, at: float = 0.5) -> "LinearScenario":
        """Return a copy with one jump: each parameter in `factors` is
        multiplied by its factor at the fraction `at` of t_sim; the other
        parameters stay constant (their steps are switched off).

        Examples
        --------
        >>> s = LinearScenario(t_sim=0.0072).with_jump({"m": 0.5, "c": 2.5})
        >>> s.m_step, s.d_step
        ((0.5, 5e-08), (1.0, 3e-05))
        """
        steps = {f"{p}_step": (1.0, getattr(self, p)) for p in self.parameters}
        for p, factor in factors.items():
            if p not in self.parameters:
                raise ValueError(f"jump parameter must be one of m, d, c; got {p!r}")
            steps[f"{p}_step"] = (at, getattr(self, p) * factor)
        return self.replace(**steps)

    @property
    def oe_window(self) -> int:
        """Longest window of the output-error estimator: L_max, or 2 L."""
        return 2 * self.L if self.L_max is None else int(self.L_max)

    @property
    def longest_window(self) -> int:
        """The longest window of the loop's estimator (`oe_window`): the gate's
        unit for a stuck sensor (`rtcontrol.blocks.gate`)."""
        return self.oe_window

    @property
    def amplitude(self) -> float:
        """Initial amplitude sqrt(x0**2 + v0**2 / omega_0**2), eq. (2a)."""
        return math.hypot(self.x0, self.v0 / math.sqrt(self.c / self.m))

    @property
    def nominal(self) -> dict:
        """Nominal (m, d, c) used before the first trusted estimate."""
        return {
            "m": self.m if self.m_nom is None else self.m_nom,
            "d": self.d if self.d_nom is None else self.d_nom,
            "c": self.c if self.c_nom is None else self.c_nom,
        }

    @property
    def observed_model(self) -> tuple:
        """(m, d, c) the observer's error dynamics are designed for (the
        initial true parameters) and the rule of its rate when `delta_obs`
        is not set (`rtcontrol.design.observer_report`)."""
        rule = "obs_factor * delta" if self.obs_ratio is None else "obs_ratio * omega_0"
        return (self.m, self.d, self.c), rule

    #: What `rtcontrol.design.crlb` bounds per window: omega_0 and d.
    bounded = ("w0", "d")

    @property
    def memory(self) -> int:
        """Samples the estimator remembers: the output-error estimator's
        longest window (`oe_window`)."""
        return self.oe_window

    def window_crlb(self, x, v, u, p: dict, noise: float) -> dict:
        """Cramér–Rao bound of one window of true positions `x`, velocities
        `v` and forces `u` at parameters `p` (`rtcontrol.design.crlb_window`)."""
        from ..design.bounds import crlb_window

        return crlb_window(x, u, self.dt, p["m"], p["d"], p["c"], noise,
                           offset=bool(self.offset))



def _check_pll(s) -> None:
    """The lock-in's cut-off below the Nyquist frequency."""
    nom = s.nominal
    w_lp = s.pll_ratio * s.pll_k * nom["d"] / (2 * nom["m"])
    if not w_lp < math.pi / s.dt:
        raise ValueError(
            "pll_ratio * pll_k * d_nom / (2 m_nom) (the lock-in's cut-off) must be "
            f"below the Nyquist frequency pi / dt = {math.pi / s.dt:.4g} rad/s; got "
            f"{w_lp:.4g} rad/s (pll_k={s.pll_k!r}, pll_ratio={s.pll_ratio!r})")


def _check_sampling(s) -> None:
    """The sampled loop needs >= 2 samples per period, omega_0 dt <= pi, for
    the true, stepped and nominal (m, c) (beyond, the ZOH aliases and the
    kernels' cosines lose every digit), and a period no longer than the
    longest run, omega_0 dt >= 2 pi / MAX_SAMPLES (measured: c = 1e-194
    N/m makes a NaN in the oe loop; omega_0 dt = 1e-6 runs)."""
    nom = s.nominal
    for m, c, what in ((s.m, s.c, "m, c"), (s.m_step[1], s.c, "m_step, c"),
                       (s.m, s.c_step[1], "m, c_step"), (nom["m"], nom["c"],
                                                         "m_nom, c_nom")):
        w_dt = math.sqrt(c / m) * s.dt
        if not 2 * math.pi / MAX_SAMPLES <= w_dt <= math.pi:
            raise ValueError(
                f"sqrt(c/m) dt must be in [{2 * math.pi / MAX_SAMPLES:.3g}, pi] (2 "
                f"to {MAX_SAMPLES} samples per period) for {what}; got "
                f"sqrt(c/m) dt={w_dt:.3g} ({what}, dt={s.dt!r})")
    # damping ratio: measured, runs stay finite to 1e10 (d = 3.4e7 N s/m with
    # Table 1's m, c); d = 1e308 overflows delta = d / (2 m)
    for d, what in ((s.d, "d"), (s.d_step[1], "d_step"), (nom["d"], "d_nom")):
        zeta = d / (2 * math.sqrt(min(s.m, s.m_step[1], nom["m"])
                                  * min(s.c, s.c_step[1], nom["c"])))
        if not zeta <= 1e10:
            raise ValueError(f"{what} / (2 sqrt(m c)) must be at most 1e10 (damping "
                             f"ratio); got {what}={d!r} (ratio {zeta:.3g})")


def _check_common(s) -> int:
    """Constraints between settings both tables share; return the number of
    samples."""
    if s.x0 == 0 and s.v0 == 0:
        raise ValueError("x0 and v0 must not both be 0 (the loop keeps the present "
                         "amplitude, so there would be nothing to track); "
                         "got x0=0, v0=0")
    return _samples(s)


#: Largest D dt / substeps of the Duffing plant's RK4 step (its real-axis
#: stability limit is 2.785: a margin below it).
RK4_LIMIT = 2.5

#: (M, n_w) of each weighting-function family when not given: Table 2's for
#: its cosines; for Hann-windowed harmonics the measured best at 60 dB
#: (docs/error-bars.md, "Error bars"); Hann**4 ones as `smooth_weights`.
WEIGHT_DEFAULTS = {"cosine": (200, 2), "smooth": (200, 5), "hann": (250, 5)}


@documented
@dataclass(frozen=True, kw_only=True)
class DuffingScenario(_Scenario, LowPass, OnlineSE, Hardware):
    """Table 2 of the paper: modified Duffing oscillator (Section 4.4).

    Nondimensional. Defaults: a2 1.0 -> 3.0 at t_sim/3, a3 1.5 -> 4.5 at
    2 t_sim/3 (Section 4.4), estimates start at zero.

    Table 2 is inconsistent: 2400 x 0.042 = 100.8, not the stated
    t_sim = 100.5. We keep N = 2400 steps of dt = 0.042, so t_sim = 100.8
    and both steps fall on sample points (800 and 1600).

    """

    dt: float = setting(0.042, "time units", Positive(),
        "Sample time (the loop is nondimensional: omega_0 = 1).")
    t_sim: float = setting(100.8, "time units", Positive(), "Simulation time.")
    x0: float = setting(1.0, "", Finite(), "Initial position of the plant.")
    v0: float = setting(0.0, "", Finite(), "Initial velocity of the plant.")
    D: float = setting(0.1, "", Positive(), "Damping ratio (known to the loop).")
    eps: float = setting(0.01, "", Positive(),
        "Small parameter of the nonlinearity (known to the loop).")
    a2: float = setting(1.0, "", Finite(), "Initial true quadratic coefficient.")
    a3: float = setting(1.5, "", Finite(), "Initial true cubic coefficient.")
    a2_step: tuple = setting((1 / 3, 3.0), "(1, 1)", _STEP, "``(fraction of t_sim, new value)`` of the step of a2 (a fraction of 1 or more: no step inside the run).")
    a3_step: tuple = setting((2 / 3, 4.5), "(1, 1)", _STEP, "``(fraction of t_sim, new value)`` of the step of a3 (a fraction of 1 or more: no step inside the run).")
    M: int | None = setting(None, "samples", Integer(4, _samples, _RUN),
        "Samples per window of the modulating-function estimator; None: the weighting "
        "family's own (`WEIGHT_DEFAULTS`: hann 250, cosine Table 2's 200; at most the "
        "run's samples).")
    N_rts: int = setting(2, "windows", _IN_RUN,
        "Windows the modulating-function estimator combines.")
    r: float = setting(0.8, "", Open(0, 1),
        "Fading factor of the modulating-function estimator's windows.")
    n_w: int | None = setting(None, "", Integer(1, MAX_N_W),
        "Number of weighting functions; None: the family's own (hann 5, cosine Table 2's "
        "2).")
    quadrature: str = setting("simpson", "", Choice(QUADRATURES),
        "Rule of the x-integrals.")
    weights: str = setting("hann", "", Choice(tuple(WEIGHT_DEFAULTS)),
        "Weighting-function family: 'cosine' (Table 2's w1, w2), 'smooth' "
        "(Hann**4-windowed harmonics), 'hann' (Hann-windowed harmonics). The default "
        "'hann' with 'gls' was chosen by measurement at 60 dB (docs/error-bars.md, "
        "``benchmarks/bench_duffing_defaults.py``); Table 2's ``weights=cosine "
        "solver=ls`` runs by running sums (`rtcontrol.estimators._sliding`), the others "
        "by a solve of the window per sample (`rtcontrol.estimators._window_fit`); both "
        "engines run every family.")
    solver: str = setting("gls", "", Choice(SOLVERS),
        "Row combination: 'ls' the paper's fading-weighted least squares, 'gls' "
        "generalised least squares with the rows' noise covariance (`modulating_plan`).")
    N_exc: int = setting(100, "samples", _IN_RUN, "Excitation update interval.")
    eta: float = setting(1.0, "", Positive(10.0, 0.1), "Frequency ratio Omega / omega_0.")
    u_max: float | None = setting(None, "", Positive(optional=True),
        "Largest force the controller commands; None: unbounded (the multi-harmonic law "
        "of Section 4.1 as printed).")
    excitation: str = setting("exact", "", Choice(FORMS),
        "Multi-harmonic law: 'exact' substitution of x = xhat cos(theta) into (6), or "
        "'paper' the printed e^{2j theta}, e^{3j theta} form.")
    delta_obs: float | None = setting(None, "1/time unit", Positive(optional=True),
        "Observer decay rate; None follows obs_factor * D * omega_0 (omega_0 = 1).")
    obs_factor: float = setting(10.0, "", Positive(),
        "Observer decay rate as a multiple of D omega_0 when `delta_obs` is None.")
    rate_max: float = setting(1.0, "1/time unit", Positive(),
        "Critical rate of change of the estimates of the safety logic.")
    cond_max: float = setting(1e6, "", Positive(),
        "Largest accepted condition number of an estimate.")
    se_max: float | None = setting(None, "", Positive(optional=True),
        "Largest relative standard error of a2 and a3 of a trusted estimate; None: no "
        "such test (`rtcontrol.blocks.safety.tracked_se`).")
    a_max: float | None = setting(None, "", Positive(optional=True),
        "Largest accepted abs(a2), abs(a3); None: the weak-nonlinearity bound eps abs(a) "
        "A**2 <= 1/2 with A the initial amplitude (50 for Table 2).")
    substeps: int = setting(20, "", Integer(1, MAX_SUBSTEPS),
        "RK4 sub-steps per sample of the sampled plant.")
    q_theta: float = setting(0.05, "", Positive(),
        "EKF baseline: relative random walk of (a2, a3) per period (scale (2, 3)).")
    r_floor: float = setting(1e-6, "x0", Positive(),
        "EKF baseline: measurement-noise floor relative to x0.")
    p0_theta: float = setting(1.0, "", Positive(),
        "EKF baseline: initial relative uncertainty (the EKF starts at a2 = a3 = 0, like "
        "the estimator).")
    offset: int = setting(1, "", Integer(0, 1, flag=True),
        "1 (the default): the modulating-function estimator also estimates a sensor offset "
        "(distinct from the fault `y_offset`) on its own, slow time scale: every M / 4 "
        "samples a trusted window eliminates a constant, a fading average over one window "
        "(`offset_hat`) is subtracted from y before every block and the windows are fitted "
        "with it known (`rtcontrol.estimators._offset_fit`; docs/faults.md, \"Sensor "
        "offset\"). It runs the window fit for every weighting family (Table 2's sliding "
        "sums only with 0). The EKF baseline has no offset term. 0: none.")

    kind = "duffing"  # the loop (`rtcontrol.loops.registry.LOOPS`)
    parameters = ("a2", "a3")

    def _loop_states(self) -> tuple:
        """Upper bound of the loop's state count over the estimators, and
        what sets it. Measured with `duffing_loop` (tests/test_scenarios.py):
        modulating 498 for Table 2 (M = 200, n_w = N_rts = 2), growing by
        2 per sample of M and ~8 per window and weighting function (the
        sliding kernel of cosine least squares), or the window of M + N_rts
        samples of y and u (the window estimator of the other settings);
        ekf 47."""
        if (self.weights, self.solver) == ("cosine", "ls"):
            n = (2 * self.M + 8 * (self.n_w + 1) * (self.N_rts + 1)
                 + 2 * self.filter_order + 100)
        else:
            n = 2 * (self.M + self.N_rts) + 2 * self.filter_order + 100
        return int(n), " (M, n_w, N_rts)"

    steady_window = 10.0  # time units: median over the last 10 of a segment
    peak_window = 200  # samples per resonance-amplitude window

    def __post_init__(self):
        check_settings(self, ("weights", "dt", "t_sim"))
        M, n_w = WEIGHT_DEFAULTS[self.weights]
        # settings left to the family; `replace` resolves them again
        object.__setattr__(self, "_defaulted", tuple(
            name for name in ("M", "n_w") if getattr(self, name) is None))
        if self.n_w is None:  # the family's own
            object.__setattr__(self, "n_w", n_w)
        if self.M is None:  # the family's own, at most the run
            object.__setattr__(self, "M", min(M, check_run_length(self.t_sim, self.dt)))
        check_settings(self)
        n = _check_common(self)
        # the plant's RK4 step is stable on the damping pole -D (large D) only
        # while D h <= 2.78 (RK4's real stability limit), h = dt / substeps
        h = self.dt / self.substeps
        if self.D * h > RK4_LIMIT:
            need = math.ceil(self.D * self.dt / RK4_LIMIT)
            fix = (f"substeps >= {need}" if need <= MAX_SUBSTEPS
                   else f"dt <= {RK4_LIMIT * MAX_SUBSTEPS / self.D:g}")
            raise ValueError(f"D * dt / substeps must be <= {RK4_LIMIT} (the plant's "
                             f"RK4 step is unstable beyond); got D={self.D!r}, "
                             f"dt={self.dt!r}, substeps={self.substeps!r}: set {fix}")
        self._check_memory(n)

    def replace(self, **settings):
        """Return a copy with `settings` changed (validated); M and n_w left
        to the weighting family follow the copy's family and run length."""
        for name in self._defaulted:
            settings.setdefault(name, None)
        return super().replace(**settings)

    @classmethod
    def table_2(cls, **changes) -> "DuffingScenario":
        """Table 2's own estimator (cosine weights w1, w2, M = 200, fading least
        squares, no offset estimation: the sliding sums); `changes` as keywords."""
        changes.setdefault("weights", "cosine")
        changes.setdefault("solver", "ls")
        changes.setdefault("offset", 0)  # the paper's estimator has no offset term
        return cls(**changes)

    @property
    def estimator_settings(self) -> dict:
        """Keyword arguments of `modulating_plan` / `modulating_estimator`."""
        return {"M": self.M, "N_rts": self.N_rts, "r": self.r, "n_w": self.n_w,
                "quadrature": self.quadrature, "weights": self.weights,
                "solver": self.solver}

    @property
    def limit(self) -> float:
        """Largest accepted abs(a2), abs(a3) (`a_max`, or eps abs(a) A**2 <= 1/2)."""
        if self.a_max is not None:
            return float(self.a_max)
        return 0.5 / (self.eps * self.amplitude**2)

    @property
    def amplitude(self) -> float:
        """Initial amplitude of the linear part (omega_0 = 1), eq. (2a)."""
        return math.hypot(self.x0, self.v0)

    @property
    def observed_model(self) -> tuple:
        """(m, d, c) of the linear part the high-gain observer's error
        dynamics are designed for, (1, 2 D, 1), and the rule of its rate
        when `delta_obs` is not set (`rtcontrol.design.observer_report`)."""
        return (1.0, 2.0 * self.D, 1.0), "obs_factor * D * omega_0"

    #: What `rtcontrol.design.crlb` bounds per window: a2 and a3.
    bounded = ("a2", "a3")

    @property
    def memory(self) -> int:
        """Samples the modulating estimator remembers: M + N_rts."""
        return self.M + self.N_rts

    @property
    def longest_window(self) -> int:
        """The modulating-function window `M`: the gate's unit for a stuck
        sensor (`rtcontrol.blocks.gate`)."""
        return int(self.M)

    def window_crlb(self, x, v, u, p: dict, noise: float) -> dict:
        """Cramér–Rao bound of one window from its first true state
        (``x[0], v[0]``) and its forces `u` at parameters `p`
        (`rtcontrol.design.crlb_duffing_window`)."""
        from ..design.bounds import crlb_duffing_window

        return crlb_duffing_window((x[0], v[0]), u, self.dt, self.D, self.eps,
                                   p["a2"], p["a3"], noise, substeps=self.substeps)


#: Modes a two-mass run tracks (``modes``): the lower, the upper, or both.
TWOMASS_MODES = ("1", "2", "1,2")


@documented
@dataclass(frozen=True, kw_only=True)
class TwoMassScenario(_Scenario, Hardware):
    """The two-mass system (`rtcontrol.mimo`): plant, steps and settings.

    Around Table 1: m1 = 100 ng, m2 = 120 ng, c1 = c2 = 30 N/m, c12 = 4 N/m,
    d1 = d2 = 3e-5 Ns/m (modes 16.3e3 and 18.9e3 rad/s, 16 % apart, Q 63 and
    65); a mass step on m1 (+10 %) at t_sim / 3 and a coupling-spring step
    (c12 -20 %) at 2 t_sim / 3; every other ``<p>_step`` is (1.0, value):
    none inside the run. The sensor and actuator faults and the innovation
    gate act on both channels, each on its own (lost samples, spikes, each
    channel's gate); ``offset`` (on by default) eliminates a constant sensor
    offset per channel in each window fit.

    The loop: `rtcontrol.loops.twomass` (``rtcontrol run twomass``).
    """

    dt: float = setting(3.6e-6, "s", Positive(), "Sample time (Table 1's).")
    t_sim: float = setting(0.018, "s", Positive(), "Simulation time.")
    # squares of positions and forces stay finite (as LinearScenario's 1e100)
    x0: float = setting(0.02, "m", Positive(1e100, 1e-100, "m"),
        "Set point of each tracked mode's largest physical amplitude.")
    m1: float = setting(100e-9, "kg", Positive(), "Initial true mass of mass 1.")
    m2: float = setting(120e-9, "kg", Positive(), "Initial true mass of mass 2.")
    c1: float = setting(30.0, "N/m", Positive(), "Initial true stiffness of spring 1 (mass 1 to ground).")
    c12: float = setting(4.0, "N/m", Positive(), "Initial true stiffness of the coupling spring.")
    c2: float = setting(30.0, "N/m", Positive(), "Initial true stiffness of spring 2 (mass 2 to ground).")
    d1: float = setting(3e-5, "Ns/m", Positive(), "Initial true damping of damper 1.")
    d2: float = setting(3e-5, "Ns/m", Positive(), "Initial true damping of damper 2.")
    m1_step: tuple = setting((1 / 3, 110e-9), "(1, kg)", _POSITIVE_STEP,
        "``(fraction of t_sim, new value)`` of the step of m1 (a fraction of 1 or more: no step inside the run).")
    m2_step: tuple = setting((1.0, 120e-9), "(1, kg)", _POSITIVE_STEP,
        "``(fraction of t_sim, new value)`` of the step of m2 (a fraction of 1 or more: no step inside the run).")
    c1_step: tuple = setting((1.0, 30.0), "(1, N/m)", _POSITIVE_STEP,
        "``(fraction of t_sim, new value)`` of the step of c1 (a fraction of 1 or more: no step inside the run).")
    c12_step: tuple = setting((2 / 3, 3.2), "(1, N/m)", _POSITIVE_STEP,
        "``(fraction of t_sim, new value)`` of the step of c12 (a fraction of 1 or more: no step inside the run).")
    c2_step: tuple = setting((1.0, 30.0), "(1, N/m)", _POSITIVE_STEP,
        "``(fraction of t_sim, new value)`` of the step of c2 (a fraction of 1 or more: no step inside the run).")
    d1_step: tuple = setting((1.0, 3e-5), "(1, Ns/m)", _POSITIVE_STEP,
        "``(fraction of t_sim, new value)`` of the step of d1 (a fraction of 1 or more: no step inside the run).")
    d2_step: tuple = setting((1.0, 3e-5), "(1, Ns/m)", _POSITIVE_STEP,
        "``(fraction of t_sim, new value)`` of the step of d2 (a fraction of 1 or more: no step inside the run).")
    modes: str = setting("1,2", "", Choice(TWOMASS_MODES),
        "The mode(s) the loop tracks and excites.")
    N_exc: int = setting(50, "samples", _IN_RUN, "Excitation update interval.")
    L: int = setting(300, "samples", Integer(20, _samples, _RUN),
        "Output-error window (`rtcontrol.estimators.mimo_oe`).")
    # the observer poles exp(-obs_ratio omega dt) stay placeable (measured:
    # 20 places, 50 does not)
    obs_ratio: float = setting(0.43, "", Positive(10.0),
        "Observer decay rate per mode as a multiple of its frequency "
        "(`rtcontrol._modal.place_pole_pairs`; the SISO default).")
    # Omega / omega_i near resonance, as LinearScenario
    eta: float = setting(1.0, "", Positive(10.0, 0.1),
        "Frequency ratio of each mode's matching law "
        "(`rtcontrol.blocks.controllers.matching_excitation`).")
    amp_gain: float = setting(15.0, "delta", NonNegative(),
        "Amplitude gain of each mode's matching law (as `LinearScenario`; 15, not the "
        "linear loop's 10: mode 1's amplitude after the m1 step is back within 0.9 of the "
        "set point in 5 periods of the slower mode, docs/two-mass.md).")
    iters: int = setting(20, "", Integer(1, 50),
        "Most Levenberg-Marquardt steps per window fit "
        "(`rtcontrol.estimators.mimo_oe.oe_window_update`).")
    sigma_ref: float = setting(2e-5, "m", Positive(),
        "Sensor noise at which identifiability is judged where the residual is smaller "
        "(default: 60 dB, 1e-3 x0).")
    width: float = setting(0.05, "", Positive(),
        "Relative prior width of each window fit around the estimate at the window's "
        "noise.")
    w_se_max: float = setting(1e-3, "", Positive(),
        "The model takes a fit only while every tracked mode's frequency has a relative "
        "standard error at most this (`rtcontrol.blocks.modal.ModalHoldSettings`).")
    zeta_se_max: float = setting(0.1, "", Positive(),
        "The model takes a fit only while every tracked mode's damping ratio has a "
        "relative standard error at most this.")
    u_max: float | None = setting(None, "N", Positive(optional=True),
        "The largest commanded force on each mass (the limit the controller knows: each "
        "force is clipped to +-u_max; None: none).")
    offset: int = setting(1, "", Integer(0, 1, flag=True),
        "1 (the default): each window fit eliminates a constant sensor offset per channel "
        "with the initial state (two more unknowns of 600; measured to change the "
        "fault-free criteria by nothing, docs/two-mass.md); 0: none.")

    kind = "twomass"
    parameters = ("m1", "m2", "c1", "c12", "c2", "d1", "d2")
    channels = ("1", "2")  # x1, x2 -> y1, y2
    predictions = ("qhat1", "qhat2")  # the modal observer's positions

    @property
    def longest_window(self) -> int:
        """The window fit's `L`: the gate's unit for a stuck sensor
        (`rtcontrol.blocks.gate`)."""
        return int(self.L)

    def __post_init__(self):
        check_settings(self)
        from ..mimo import check_modes, twomass_matrices

        sched = self.schedule
        for t in (0.0, *sched.step_times):  # the plant before and after each step
            p = sched(t)
            M, D, K = twomass_matrices(*(p[k] for k in self.parameters))
            check_modes(M, D, K, self.dt, f" (the plant at t={t:g})")
            check_modes(M, D, K, self.dt / self.eta,
                        f" at the excitation frequency eta omega (eta={self.eta:g}, "
                        f"the plant at t={t:g})")

    #: Samples per amplitude window (`TwoMassResult.peak_ratios`): about one
    #: period of the lower mode at Table 1's dt.
    peak_window = 100

    @property
    def tracked_modes(self) -> tuple:
        """Indices (0: the lower) of the modes the loop tracks."""
        return tuple(int(m) - 1 for m in self.modes.split(","))

    @property
    def amplitude(self) -> float:
        """The set point of each tracked mode's largest amplitude, x0."""
        return float(self.x0)
