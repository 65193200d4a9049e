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
from .._validation import (
    MAX_FILTER_ORDER,
    MAX_N_W,
    MAX_RIPPLE_DB,
    MAX_SAMPLES,
    MAX_SUBSTEPS,
    MIN_RIPPLE_DB,
    check_choice,
    check_integer,
    check_nonnegative,
    check_open_interval,
    check_positive,
    check_run_length,
    check_state_memory,
    check_unit_interval,
)

__all__ = ["JUMP_GRID", "DuffingScenario", "Hardware", "LinearScenario", "StepSchedule",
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


@dataclass(frozen=True, kw_only=True)
class Hardware:
    """Faults of a real sensor and actuator, and the innovation gate.

    A mixin of both scenarios; the drivers inject the faults (seeded with the
    noise seed, `rtcontrol.blocks.sensor`, `rtcontrol.blocks.actuator`) and every loop
    runs the gate (`rtcontrol.blocks.gate`). Defaults: an ideal sensor and actuator.

    Parameters
    ----------
    y_dropout : float
        Probability that a sample is lost (y NaN), in [0, 1).
    y_outlier : (float, float)
        ``(RATE, SCALE)``: probability of a spike per sample, in [0, 1), and
        its size in units of the initial amplitude (x0 when v0 = 0; random
        sign), > 0.
    y_bits : int or None
        ADC resolution: 2**y_bits codes of 2 y_range / 2**y_bits over the
        full scale (mid-tread); None: no quantisation.
    y_range : float or None
        Sensor full scale: y is clipped to +-y_range (default: 2 x0 with an
        ADC, none without).
    y_offset, y_drift : float
        Sensor offset, and its change per unit time (s, or the Duffing
        loop's time unit), added to y.
    u_hidden_max : float or None
        Actuator limit the controller does not know: the plant receives
        the commanded force clipped to +-u_hidden_max (None: none).
    gate : float or None
        Innovation gate: a sample whose innovation y - xhat exceeds `gate`
        times the tracked innovation RMS is treated as lost (None: off).
    N_gate : int
        Samples over which the innovation RMS is tracked (exponential
        forgetting).
    offset : int
        1: the estimator also fits a sensor offset (distinct from the fault
        `y_offset`): the output-error estimator a constant per window
        (Section 5.1's p0), the modulating estimator the offset-aware model
        `rtcontrol.models.duffing_offset_model` (the ARX and EKF baselines
        have no offset term: the setting does not change them); 0: none
        (default in both loops; the cost of the offset term is measured in
        benchmarks/README.md, "Offset estimation").
    gate_run : int
        After this many samples rejected in a row, the gate accepts again
        and restarts its RMS there (a real change is persistent, a spike is
        not). Default 1 (benchmarks/README.md, "The gate's run length").
    """

    y_dropout: float = 0.0
    y_outlier: tuple = (0.0, 100.0)
    y_bits: int | None = None
    y_range: float | None = None
    y_offset: float = 0.0
    y_drift: float = 0.0
    u_hidden_max: float | None = None
    gate: float | None = 8.0
    N_gate: int = 100
    gate_run: int = 1
    offset: int = 0

    @property
    def random_faults(self) -> bool:
        """True if the faults draw from the seed (lost samples, spikes): then
        a run depends on its seed even without sensor noise."""
        return self.y_dropout > 0 or self.y_outlier[0] > 0


def _check_hardware(s) -> None:
    """Ranges of the `Hardware` settings."""
    check_unit_interval("y_dropout", s.y_dropout)
    out = s.y_outlier
    if not (isinstance(out, tuple) and len(out) == 2):
        raise ValueError("y_outlier must be (RATE, SCALE), on the command line "
                         f"RATE,SCALE; got y_outlier={out!r}")
    check_unit_interval("y_outlier rate", out[0])
    check_positive("y_outlier scale", out[1])
    if s.y_bits is not None:
        check_integer("y_bits", s.y_bits, 1, 52, "the float64 mantissa")
    if s.y_range is not None:
        check_positive("y_range", s.y_range)
    for name in ("y_offset", "y_drift"):
        v = float(getattr(s, name))
        if not (math.isfinite(v) and abs(v) <= 1e100):
            raise ValueError(f"{name} must be finite, in [-1e+100, 1e+100]; "
                             f"got {name}={getattr(s, name)!r}")
    if s.u_hidden_max is not None:
        check_positive("u_hidden_max", s.u_hidden_max)
    if s.gate is not None:
        check_positive("gate", s.gate, 1e6, "", 1.0)
    check_integer("N_gate", s.N_gate, 1, MAX_SAMPLES)
    check_integer("gate_run", s.gate_run, 1, MAX_SAMPLES)
    check_integer("offset", s.offset, 0, 1, flag=True)



@dataclass(frozen=True, kw_only=True)
class LinearScenario(_Scenario, Hardware):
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
    u_max : float or None
        Largest force the controller commands, in N (an actuator limit it
        knows); None: 10 x the nominal resonant force d_nom omega_0 x0
        (covers the jump grid, `JUMP_GRID`).
    delta_obs : float or None
        Observer decay rate in 1/s; None follows ``obs_factor * delta``
        with delta = d_f / (2 m_f) from the current estimates.
    obs_factor : float
        Multiple of the estimated delta used when `delta_obs` and
        `obs_ratio` are None (the paper's Table 1: 10 delta).
    obs_ratio : float or None
        Observer decay rate as a multiple of the current omega_0 estimate
        when `delta_obs` is None (default 0.43, the optimum of the delta_obs
        study, docs/observer-tuning.md, "Observer tuning"; it follows omega_0 through jumps).
        None: the paper's ``obs_factor * delta``, whose double pole at
        0.08 omega_0 amplifies the observer error after a jump ~13-fold
        (omega_0 / delta_obs) before it decays (docs/linear.md, "Jumps").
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
    se_max : float or None
        Largest relative standard error of omega_0 and d (the estimator's
        ``w0_se``, ``d_se``) of a trusted estimate; None: no such test
        (`rtcontrol.blocks.safety.tracked_se`).
    q_theta, r_floor, p0_theta : float
        EKF baseline (`rtcontrol.blocks.ekf`): relative parameter random-walk
        per oscillation period, measurement-noise floor relative to x0, and
        initial relative parameter uncertainty.
    L_max : int or None
        Longest window of the output-error estimator (>= L; None: 2 L): in
        steady state the window grows from L to L_max (docs/linear.md, "Jumps").
    L, mu, kappa : int, float, float
        Output-error estimator (`rtcontrol.estimators.output_error`, the
        default ``estimator='oe'``): window in samples, damping per unit
        noise-to-signal power ratio, and trust margin (valid if the fit RMS
        is within 1 + kappa of the tracked noise floor).
    aux, aux_level, aux_ratio, aux_step, N_aux : str, float, float, float, int
        Identifiability excitation (`rtcontrol.blocks.controllers.controller`):
        'none' (the paper), 'tone' (a second force component aux_level abs(F)
        at aux_ratio Omega; measured: m and c within 1 % at 60 dB) or
        'steps' (frequency ratio eta (1 +- aux_step), alternating every
        N_aux updates). With 'none' only omega_0 and d are identifiable in
        steady state (Section 5.1).
    amp_gain : float
        Amplitude regulation of the controller (`matching_excitation`): the
        amplitude returns to the initial amplitude at the rate amp_gain *
        delta (delta = d / 2m), the correcting force bounded by the resonant
        force. 0 is the paper's law, which keeps whatever amplitude the
        state has (a jump that lowers omega_0 can leave 1.4 x0).
    observer : {'luenberger', 'none'}
        'none': the paper's observer-free variant (Section 6, "a signal of
        constant amplitude with time-varying frequency according to the
        estimated system parameters"): the drive keeps the amplitude of its
        first design and follows eta sqrt(c_f / m_f), phase-continuous, at
        every update (`rtcontrol.blocks.controllers.free_excitation`); no state
        estimate enters it. The observer still predicts y for the
        innovation gate (sensor faults, `rtcontrol.blocks.gate`) unless ``gate``
        is None. Needs ``aux='none'``; not with the PLL (it has its own
        oscillator).
    pll_k, pll_order, pll_ratio, pll_sync : float, int, float, int
        PLL + AGC baseline (``estimator='pll'``, `rtcontrol.blocks.pll`): natural
        frequency of its phase and amplitude loops in units of the nominal
        half-bandwidth d_nom / 2 m_nom (default 10: a PLL slower than the
        resonator cannot follow Table 1's steps), the lock-in's low-pass
        sections (1-8) and their cut-off in units of that natural frequency,
        and 1 to average the mixer over one drive period first (the sync
        filter; 0: sections only).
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
    u_max: float | None = None
    delta_obs: float | None = None
    obs_factor: float = 10.0
    obs_ratio: float | None = 0.43
    m_nom: float | None = 80e-9
    d_nom: float | None = 1.91e-5
    c_nom: float | None = 25.0
    cutoff: float = 0.075
    ripple: float = 0.5
    filter_order: int = 2
    energy_tol: float = 0.05
    N_energy: int = 25
    trust_ratio: float = 10.0
    se_max: float | None = None
    q_theta: float = 0.05
    r_floor: float = 1e-6
    p0_theta: float = 0.5
    L: int = _DEFAULT_L
    L_max: int | None = None
    mu: float = 500.0
    kappa: float = 0.25
    aux: str = "none"
    aux_level: float = 0.5
    aux_ratio: float = 0.8
    aux_step: float = 0.005
    N_aux: int = 1
    amp_gain: float = 10.0
    observer: str = "luenberger"
    pll_k: float = 10.0
    pll_order: int = 2
    pll_ratio: float = 20.0
    pll_sync: int = 1

    def __post_init__(self):
        n = _check_common(self)
        # a window longer than the run never fills; the default stays legal
        # for short runs (the oe estimator then holds the nominal values)
        check_integer("L", self.L, 10, max(n, _DEFAULT_L),
                      f"at most the run's samples or {_DEFAULT_L}")
        check_choice("aux", self.aux, AUX)
        check_choice("observer", self.observer, OBSERVERS)
        if self.observer == "none" and self.aux != "none":
            raise ValueError("observer='none' (the observer-free drive) needs "
                             f"aux='none'; got aux={self.aux!r}")
        check_positive("aux_level", self.aux_level)
        check_positive("aux_ratio", self.aux_ratio)
        check_open_interval("aux_step", self.aux_step, 0, 1)
        check_integer("N_aux", self.N_aux, 1, n, _RUN)
        check_positive("mu", self.mu)
        if self.L_max is not None:
            check_integer("L_max", self.L_max, self.L)
        check_nonnegative("amp_gain", self.amp_gain)
        if self.obs_ratio is not None:
            check_positive("obs_ratio", self.obs_ratio)
        check_positive("kappa", self.kappa)
        for name in ("m", "d", "c", "energy_tol"):
            check_positive(name, getattr(self, name))
        for name in self.parameters:
            check_positive(f"{name}_step", getattr(self, f"{name}_step")[1])
        for name in ("m_nom", "d_nom", "c_nom"):
            if getattr(self, name) is not None:
                check_positive(name, getattr(self, name))
        check_open_interval("tau", self.tau, 0, 1)
        check_choice("conversion", self.conversion, CONVERSIONS)
        check_integer("N_energy", self.N_energy, 4, n, _RUN)
        _check_sampling(self)
        if not float(self.trust_ratio) > 1:
            raise ValueError(
                f"trust_ratio must be > 1; got trust_ratio={self.trust_ratio!r}")
        _check_ekf(self)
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
    check_positive("pll_k", s.pll_k)
    check_integer("pll_order", s.pll_order, 1, 8)
    check_positive("pll_ratio", s.pll_ratio)
    check_integer("pll_sync", s.pll_sync, 0, 1, flag=True)
    nom = s.nominal
    w_lp = s.pll_ratio * s.pll_k * nom["d"] / (2 * nom["m"])
    if not w_lp < math.pi / s.dt:
        raise ValueError(
            "pll_ratio * pll_k * d_nom / (2 m_nom) (the lock-in's cut-off) must be "
            f"below the Nyquist frequency pi / dt = {math.pi / s.dt:.4g} rad/s; got "
            f"{w_lp:.4g} rad/s (pll_k={s.pll_k!r}, pll_ratio={s.pll_ratio!r})")


def _check_ekf(s) -> None:
    for name in ("q_theta", "r_floor", "p0_theta"):
        check_positive(name, getattr(s, name))


_RUN = "at most the run's samples"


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


def _check_common(s) -> int:
    """Checks both tables share; return the number of samples."""
    for name in ("dt", "t_sim", "obs_factor"):
        check_positive(name, getattr(s, name))
    # Omega / omega_0 near resonance, the loop's purpose (measured: eta =
    # 1e-300 makes a NaN in the oe loop)
    check_positive("eta", s.eta, 10.0, "", 0.1)
    if s.u_max is not None:
        check_positive("u_max", s.u_max)
    if s.se_max is not None:
        check_positive("se_max", s.se_max)
    check_positive("ripple", s.ripple, MAX_RIPPLE_DB, "dB", MIN_RIPPLE_DB)
    for name in ("x0", "v0"):
        v = getattr(s, name)
        if not math.isfinite(float(v)):
            raise ValueError(f"{name} must be finite; got {name}={v!r}")
        # the kernels square and multiply positions, forces and parameters
        # (energies, window powers): 1e100 keeps such products finite
        if not abs(float(v)) <= 1e100:
            raise ValueError(f"{name} must be in [-1e+100, 1e+100]; got {name}={v!r}")
    if s.x0 == 0 and s.v0 == 0:
        raise ValueError("x0 and v0 must not both be 0 (the loop keeps the present "
                         "amplitude, so there would be nothing to track); "
                         "got x0=0, v0=0")
    for name in s.parameters:
        _check_step(name, getattr(s, f"{name}_step"))
    if s.delta_obs is not None:
        check_positive("delta_obs", s.delta_obs)
    check_open_interval("r", s.r, 0, 1)
    check_open_interval("cutoff", s.cutoff, 0, 1)
    check_integer("filter_order", s.filter_order, 1, MAX_FILTER_ORDER)
    _check_hardware(s)
    n = check_run_length(s.t_sim, s.dt)
    if n < s.peak_window:
        raise ValueError(
            f"t_sim must span at least {s.peak_window} samples of dt={s.dt!r} "
            f"(t_sim >= {(s.peak_window - 1) * s.dt:g}); got t_sim={s.t_sim!r}")
    check_integer("N_exc", s.N_exc, 1, n, _RUN)
    return n


#: Largest D dt / substeps of the Duffing plant's RK4 step (its real-axis
#: stability limit is 2.785: a margin below it).
RK4_LIMIT = 2.5

#: (M, n_w) of each weighting-function family when not given: Table 2's for
#: its cosines; for Hann-windowed harmonics the measured best at 60 dB
#: (docs/error-bars.md, "Error bars"); Hann**4 ones as `smooth_weights`.
WEIGHT_DEFAULTS = {"cosine": (200, 2), "smooth": (200, 5), "hann": (250, 5)}


@dataclass(frozen=True, kw_only=True)
class DuffingScenario(_Scenario, Hardware):
    """Table 2 of the paper: modified Duffing oscillator (Section 4.4).

    Nondimensional. Defaults: a2 1.0 -> 3.0 at t_sim/3, a3 1.5 -> 4.5 at
    2 t_sim/3 (Section 4.4), estimates start at zero.

    Table 2 is inconsistent: 2400 x 0.042 = 100.8, not the stated
    t_sim = 100.5. We keep N = 2400 steps of dt = 0.042, so t_sim = 100.8
    and both steps fall on sample points (800 and 1600).

    Parameters
    ----------
    dt, t_sim, x0, v0 : float
        Sample time, simulation time, initial state.
    D, eps : float
        Damping ratio and small parameter (known to the loop).
    a2, a3 : float
        Initial true quadratic and cubic coefficients.
    a2_step, a3_step : (float, float)
        ``(fraction of t_sim, new value)``.
    M, N_rts, r, n_w, quadrature, weights, solver
        Modulating-function estimator: samples per window, windows used,
        fading factor, number of weighting functions, x-integral rule,
        weighting-function family ('cosine': Table 2's w1, w2; 'smooth':
        Hann**4-windowed harmonics; 'hann': Hann-windowed harmonics), row
        combination ('ls': the paper's fading-weighted least squares;
        'gls': generalised least squares with the rows' noise covariance,
        see `modulating_plan`). Default: 'hann' with 'gls', and M, n_w
        None: the family's own (`WEIGHT_DEFAULTS`, resolved at
        construction: hann M = 250, n_w = 5; cosine Table 2's M = 200,
        n_w = 2; M at most the run's samples), chosen by measurement at 60 dB on seeds 6-25 (docs/error-bars.md, "Error bars"; ``benchmarks/bench_duffing_defaults.py``): Table 2's
        ``weights=cosine solver=ls`` misses a3 <= 1 % (1.37 %); runs on
        the python-control driver (the compiled one has Table 2's cosine
        least squares only).
    N_exc, eta : int, float
        Excitation update interval (samples) and frequency ratio.
    u_max : float or None
        Largest force the controller commands; None: unbounded (the
        multi-harmonic law of Section 4.1 as printed).
    excitation : {'exact', 'paper'}
        Multi-harmonic law: exact substitution of x = xhat cos(theta) into
        (6), or the paper's printed e^{2j theta}, e^{3j theta} form.
    delta_obs, obs_factor
        Observer decay rate; None follows obs_factor * D * omega_0 (= 1).
    rate_max, cond_max : float
        Critical rate of change of the estimates (per time unit) and largest
        accepted condition number.
    se_max : float or None
        Largest relative standard error of a2 and a3 of a trusted estimate;
        None: no such test (`rtcontrol.blocks.safety.tracked_se`).
    a_max : float or None
        Largest accepted abs(a2), abs(a3); None: the weak-nonlinearity bound
        eps abs(a) A**2 <= 1/2 with A the initial amplitude (50 for Table 2).
    cutoff, ripple, filter_order
        Chebyshev low-pass of the estimates.
    substeps : int
        RK4 sub-steps per sample of the sampled plant.
    q_theta, r_floor, p0_theta : float
        EKF baseline: relative random walk of (a2, a3) per period (scale
        (2, 3)), measurement-noise floor relative to x0, initial relative
        uncertainty (the EKF starts at a2 = a3 = 0, like the estimator).
    """

    dt: float = 0.042
    t_sim: float = 100.8
    x0: float = 1.0
    v0: float = 0.0
    D: float = 0.1
    eps: float = 0.01
    a2: float = 1.0
    a3: float = 1.5
    a2_step: tuple = (1 / 3, 3.0)
    a3_step: tuple = (2 / 3, 4.5)
    M: int | None = None
    N_rts: int = 2
    r: float = 0.8
    n_w: int | None = None
    quadrature: str = "simpson"
    weights: str = "hann"
    solver: str = "gls"
    N_exc: int = 100
    eta: float = 1.0
    u_max: float | None = None
    excitation: str = "exact"
    delta_obs: float | None = None
    obs_factor: float = 10.0
    rate_max: float = 1.0
    cond_max: float = 1e6
    se_max: float | None = None
    a_max: float | None = None
    cutoff: float = 0.075
    ripple: float = 0.5
    filter_order: int = 2
    substeps: int = 20
    q_theta: float = 0.05
    r_floor: float = 1e-6
    p0_theta: float = 1.0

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
        check_choice("weights", self.weights, tuple(WEIGHT_DEFAULTS))
        M, n_w = WEIGHT_DEFAULTS[self.weights]
        # settings left to the family; `replace` resolves them again
        object.__setattr__(self, "_defaulted", tuple(
            name for name in ("M", "n_w") if getattr(self, name) is None))
        if self.n_w is None:  # the family's own
            object.__setattr__(self, "n_w", n_w)
        n = _check_common(self)
        if self.M is None:  # the family's own, at most the run
            object.__setattr__(self, "M", min(M, n))
        for name in ("D", "eps", "rate_max", "cond_max"):
            check_positive(name, getattr(self, name))
        if self.a_max is not None:
            check_positive("a_max", self.a_max)
        for name in ("a2", "a3"):
            if not math.isfinite(float(getattr(self, name))):
                value = getattr(self, name)
                raise ValueError(f"{name} must be finite; got {name}={value!r}")
        check_integer("M", self.M, 4, n, _RUN)
        check_integer("N_rts", self.N_rts, 1, n, _RUN)
        check_integer("n_w", self.n_w, 1, MAX_N_W)
        check_integer("substeps", self.substeps, 1, MAX_SUBSTEPS)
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
        check_choice("quadrature", self.quadrature, QUADRATURES)
        check_choice("solver", self.solver, SOLVERS)
        check_choice("excitation", self.excitation, FORMS)
        _check_ekf(self)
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
        squares), which the compiled driver runs; `changes` as keywords."""
        changes.setdefault("weights", "cosine")
        changes.setdefault("solver", "ls")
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

    def window_crlb(self, x, v, u, p: dict, noise: float) -> dict:
        """Cramér–Rao bound of one window from its first true state
        (``x[0], v[0]``) and its forces `u` at parameters `p`
        (`rtcontrol.design.crlb_duffing_window`)."""
        from ..design.bounds import crlb_duffing_window

        return crlb_duffing_window((x[0], v[0]), u, self.dt, self.D, self.eps,
                                   p["a2"], p["a3"], noise, substeps=self.substeps)


#: Modes a two-mass run tracks (``modes``): the lower, the upper, or both.
TWOMASS_MODES = ("1", "2", "1,2")


@dataclass(frozen=True, kw_only=True)
class TwoMassScenario(_Scenario):
    """The two-mass system (`rtcontrol.mimo`): plant, steps and settings.

    Around Table 1: m1 = 100 ng, m2 = 120 ng, c1 = c2 = 30 N/m, c12 = 4 N/m,
    d1 = d2 = 3e-5 Ns/m (modes 16.3e3 and 18.9e3 rad/s, 16 % apart, Q 63 and
    65); a mass step on m1 (+10 %) at t_sim / 3 and a coupling-spring step
    (c12 -20 %) at 2 t_sim / 3; every other ``<p>_step`` is (1.0, value):
    none inside the run.

    Parameters
    ----------
    dt, t_sim : float
        As `LinearScenario` (Table 1's dt).
    x0 : float
        Set point of each tracked mode's largest physical amplitude in m.
    m1, m2, c1, c12, c2, d1, d2 : float
        Initial true parameters.
    m1_step ... d2_step : (float, float)
        ``(fraction of t_sim, new value)``.
    modes : {'1', '2', '1,2'}
        The mode(s) the loop tracks and excites.
    N_exc : int
        Excitation update interval in samples.
    L : int
        Output-error window in samples (`rtcontrol.estimators.mimo_oe`).
    obs_ratio : float
        Observer decay rate per mode as a multiple of its frequency
        (`rtcontrol.mimo.observer_gain`; the SISO default 0.43).
    eta, amp_gain : float
        Frequency ratio and amplitude gain of each mode's matching law
        (`rtcontrol.blocks.controllers.matching_excitation`; as `LinearScenario`).
    iters : int
        Most Levenberg-Marquardt steps per window fit
        (`rtcontrol.estimators.mimo_oe.oe_window_update`).
    sigma_ref : float
        Sensor noise in m at which identifiability is judged where the
        residual is smaller (default: 60 dB, 1e-3 x0).
    width : float
        Relative prior width of each window fit around the estimate at the
        window's noise (`rtcontrol.estimators.mimo_oe.oe_window_update`).
    w_se_max, zeta_se_max : float
        The model takes a fit only while every tracked mode's frequency and
        damping ratio have relative standard errors at most these
        (`rtcontrol.blocks.modal.ModalHoldSettings`).

    The loop: `rtcontrol.loops.twomass` (``rtcontrol run twomass``).
    """

    dt: float = 3.6e-6
    t_sim: float = 0.018
    x0: float = 0.02
    m1: float = 100e-9
    m2: float = 120e-9
    c1: float = 30.0
    c12: float = 4.0
    c2: float = 30.0
    d1: float = 3e-5
    d2: float = 3e-5
    m1_step: tuple = (1 / 3, 110e-9)
    m2_step: tuple = (1.0, 120e-9)
    c1_step: tuple = (1.0, 30.0)
    c12_step: tuple = (2 / 3, 3.2)
    c2_step: tuple = (1.0, 30.0)
    d1_step: tuple = (1.0, 3e-5)
    d2_step: tuple = (1.0, 3e-5)
    modes: str = "1,2"
    N_exc: int = 50
    L: int = 300
    obs_ratio: float = 0.43
    eta: float = 1.0
    amp_gain: float = 10.0
    iters: int = 20
    sigma_ref: float = 2e-5
    width: float = 0.05
    w_se_max: float = 1e-3
    zeta_se_max: float = 0.1

    kind = "twomass"
    parameters = ("m1", "m2", "c1", "c12", "c2", "d1", "d2")
    channels = ("1", "2")  # x1, x2 -> y1, y2

    def __post_init__(self):
        # squares of positions and forces stay finite (as LinearScenario's 1e100)
        check_positive("x0", self.x0, 1e100, "m", 1e-100)
        for name in ("dt", "t_sim", "sigma_ref", "width", "w_se_max",
                     "zeta_se_max", *self.parameters):
            check_positive(name, getattr(self, name))
        # Omega / omega_i near resonance, as LinearScenario
        check_positive("eta", self.eta, 10.0, "", 0.1)
        # the observer poles exp(-obs_ratio omega dt) stay placeable (measured:
        # 20 places, 50 does not)
        check_positive("obs_ratio", self.obs_ratio, 10.0)
        check_nonnegative("amp_gain", self.amp_gain)
        check_integer("iters", self.iters, 1, 50)
        n = check_run_length(self.t_sim, self.dt)
        for name in self.parameters:
            _check_step(name, getattr(self, f"{name}_step"), positive=True)
        check_choice("modes", self.modes, TWOMASS_MODES)
        check_integer("N_exc", self.N_exc, 1, n, _RUN)
        check_integer("L", self.L, 20, n, _RUN)
        from ..mimo import check_modes, twomass_matrices

        sched = self.schedule
        for t in (0.0, *sched.step_times):  # the plant before and after each step
            p = sched(t)
            M, D, K = twomass_matrices(*(p[k] for k in self.parameters))
            check_modes(M, D, K, self.dt, f" (the plant at t={t:g})")
            check_modes(M, D, K, self.dt / self.eta,
                        f" at the excitation frequency eta omega (eta={self.eta:g}, "
                        f"the plant at t={t:g})")

    @property
    def tracked_modes(self) -> tuple:
        """Indices (0: the lower) of the modes the loop tracks."""
        return tuple(int(m) - 1 for m in self.modes.split(","))

    @property
    def amplitude(self) -> float:
        """The set point of each tracked mode's largest amplitude, x0."""
        return float(self.x0)
