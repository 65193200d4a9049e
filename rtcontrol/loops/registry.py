"""The tracking loops rtcontrol runs: one entry per loop kind.

Everything that answers "which loop runs which estimator" reads this table:
the command line, the drivers (`rtcontrol.loops.python_control` on python-control,
`rtcontrol.loops.compiled` compiled), `compare` and the observer tools. A scenario
names its loop (``scenario.kind``), so no caller guesses the kind from the
scenario's type or fields. The module imports nothing numerical, so the
command line can check its arguments before python-control is loaded.
"""

from __future__ import annotations

from dataclasses import dataclass, field

__all__ = ["DUFFING_SIGNALS", "ENGINES", "LOOPS", "LOOP_SIGNALS", "LoopKind", "TWOMASS_SIGNALS",
           "loop_kind", "resolve", "resolve_engine"]

#: Signals of the linear loop (Section 3, Figure 2): the estimator's outputs
#: end with the standard errors of its raw estimates (``*_se``,
#: `rtcontrol.estimators._se`; omega_0 = sqrt(c/m) has its own); then
#: ``sat`` (the force was limited, `rtcontrol.blocks.actuator`) and ``ok`` (the
#: sample was used, `rtcontrol.blocks.gate`). The CSV's columns:
#: `rtcontrol.loops.results.CSV_COLUMNS`.
LOOP_SIGNALS = ["u", "y", "x", "v", "xhat", "vhat", "m", "d", "c",
                "m_hat", "d_hat", "c_hat", "cond", "valid",
                "m_se", "d_se", "c_se", "w0_se",
                "m_f", "d_f", "c_f", "held", "sat", "ok"]

#: Signals of the Duffing loop (Section 4, Figure 5).
DUFFING_SIGNALS = ["u", "y", "x", "v", "xhat", "vhat", "a2", "a3",
                   "a2_hat", "a3_hat", "cond", "valid", "a2_se", "a3_se",
                   "a2_f", "a3_f", "held", "sat", "ok"]

#: Signals of the two-mass loop (`rtcontrol.loops.twomass`) with
#: both modes tracked: a run's CSV keeps the columns of its tracked modes.
TWOMASS_SIGNALS = (["u1", "u2", "y1", "y2", "x1", "x2"]
                   + [f"{q}{i}{s}" for i in (1, 2) for q in ("w", "zeta")
                      for s in ("", "_hat", "_f")]
                   + ["a1", "a2"]
                   + [f"{p}{s}" for s in ("", "_hat")
                      for p in ("m1", "m2", "c1", "c12", "c2", "d1", "d2")]
                   + ["held"])

#: Drivers: python-control (every estimator), the compiled per-sample loop,
#: and 'auto' (compiled where it applies).
ENGINES = ("auto", "python-control", "fast")


@dataclass(frozen=True)
class LoopKind:
    """One loop kind.

    Attributes
    ----------
    name : str
        'linear', 'duffing' or 'twomass' (the CLI's model argument).
    scenario : str
        Class name of its scenario in `rtcontrol.loops.scenarios`.
    estimators : tuple of str
        Estimators the loop runs (python-control driver); the first is the
        default.
    signals : list of str
        The loop's outputs (CSV columns).
    parameters : tuple of str
        The plant parameters the loop tracks.
    tracked, reported : tuple of str
        Quantities whose settling `compare` measures, and whose errors it
        reports (``'w0'`` is omega_0 = sqrt(c/m)).
    peak_band : (float, float)
        Band of the peak amplitude ratio `compare` counts as at resonance.
    variants : tuple of str
        Further methods `compare` lists by default, ``'<estimator>+<variant>'``:
        that estimator with the settings of `variant_settings` (``'oe+free'``:
        the observer-free drive, ``observer='none'``, the paper's Section 6;
        ``'oe+mode1'``: the two-mass loop tracking mode 1 only); `method_setup`
        reads any such name.
    variant_settings : dict
        Per variant name, its scenario settings as ``(name, value)`` pairs.
    free : tuple of str
        The estimators that also run with the observer-free drive (the
        variant ``'free'``; any other variant applies to every estimator).
    kernels : dict
        Per estimator the compiled driver runs: its run kernel, its
        per-sample kernel (the loop without its plant: the Tracker's), the
        function giving the sample kernel's settings arguments and, where
        they are not `sample_outputs`, the function naming the sample kernel's
        outputs (of the loop description), as ``'module:name'``
        (`rtcontrol.loops.compiled`).
    valid_signal : str
        The estimator output that says its raw estimates exist (1) or not (0).
    compiled_settings : tuple of (str, object)
        Scenario settings the compiled driver needs at these values (the
        compiled kernels cover the paper's laws).
    commands : tuple of str
        The command-line tools that take this loop (``run`` always).
    knobs : dict
        `rtcontrol.autotune`'s default knobs, ``{name: (low, high)}``, per
        estimator; ``'*'`` for every estimator not named.
    blocks : dict
        Per estimator, the loop's blocks with state or settings as ``(name,
        'module:Class[.constructor]')`` in the order `rtcontrol.loop_parts`
        builds them from a scenario (constructor default ``from_scenario``);
        the ``actuator`` takes the force bound of the block before it (the one
        that commands the force). With the EKF (``ekf``) the EKF, built by
        `ekf`, replaces estimator and observer.
    ekf : str
        ``'module:function'`` building the EKF block of a scenario (for
        `scenario, noise`: (block, initial state)); empty if the loop has none.
    simulate : str
        ``'module:function'``: the loop's python-control run (`scenario`,
        ``estimator=``, ``noise=``, ``seed=``, ``progress=``, ``chunks=``).
    fast : str
        ``'module:function'``: the loop's compiled run, the same arguments and
        ``record_states=``.
    costs : dict
        Per estimator, ``'module:function'`` timing its samples on a run's
        signals (`rtcontrol.studies.metrics.estimator_cost`).
    notes : dict
        Per estimator, ``'module:function'`` giving the line a run's summary
        adds about what that estimator measures (``result -> str``).
    time_unit : (str, float)
        The unit a summary gives times in, and seconds -> that unit.
    """

    name: str
    scenario: str
    estimators: tuple
    signals: list
    parameters: tuple
    tracked: tuple
    reported: tuple
    peak_band: tuple
    kernels: dict = field(compare=False)
    compiled_settings: tuple = ()
    valid_signal: str = "valid"
    variants: tuple = ()
    variant_settings: dict = field(default_factory=dict, compare=False)
    free: tuple = ()
    commands: tuple = ("run", "compare", "analyze", "track", "sweep", "tune")
    knobs: dict = field(default_factory=dict, compare=False)
    blocks: dict = field(default_factory=dict, compare=False)
    ekf: str = ""
    simulate: str = ""
    fast: str = "loops.compiled:_simulate_fast"
    costs: dict = field(default_factory=dict, compare=False)
    notes: dict = field(default_factory=dict, compare=False)
    time_unit: tuple = ("", 1.0)

    def blocks_of(self, estimator: str) -> tuple:
        """(name, reference) of the blocks of the loop with `estimator`."""
        return self.blocks[estimator]

    @property
    def ekf_estimator(self) -> str | None:
        """The estimator name of the EKF baseline (None: the loop has none)."""
        return "ekf" if self.ekf else None

    def default_knobs(self, estimator: str | None = None) -> dict:
        """`rtcontrol.autotune`'s default knobs for `estimator` (default: the
        loop's)."""
        estimator = self.default if estimator is None else estimator
        return dict(self.knobs.get(estimator, self.knobs.get("*", {})))

    @property
    def compiled(self) -> tuple:
        """Estimators the compiled driver runs."""
        return tuple(self.kernels)

    @property
    def methods(self) -> tuple:
        """What `compare` runs by default: the estimators, then `variants`."""
        return (*self.estimators, *self.variants)

    def method_setup(self, method: str) -> tuple:
        """(estimator, scenario settings) of a `compare` method name:
        ``'oe'`` -> ('oe', {}), ``'oe+free'`` -> ('oe', {'observer': 'none'})
        for the estimators in `free`.

        Raises
        ------
        ValueError
            If the loop runs no such method.
        """
        est, plus, variant = str(method).partition("+")
        if not plus and est in self.estimators:
            return est, {}
        if plus and est in self._variant_estimators(variant):
            return est, dict(self.variant_settings[variant])
        names = [*self.estimators, *(f"{e}+{v}" for v in self.variant_settings
                                     for e in self._variant_estimators(v))]
        raise ValueError(f"method must be one of {', '.join(names)}; got {method!r}")

    def _variant_estimators(self, variant: str) -> tuple:
        """The estimators that run with `variant` (none if there is no such)."""
        if variant not in self.variant_settings:
            return ()
        return self.free if variant == "free" else self.estimators

    def require(self, command: str) -> "LoopKind":
        """Return self; raise ValueError unless `command` (``'compare'``,
        ``'sweep'``, ``'tune'``, ``'track'`` ...) takes this loop."""
        if command not in self.commands:
            takes = [k for k, v in LOOPS.items() if command in v.commands]
            raise ValueError(f"{command} takes the {', '.join(takes)} loops; got the "
                             f"{self.name} loop (it runs with simulate_run / "
                             f"rtcontrol run only)")
        return self

    @property
    def se_names(self) -> tuple:
        """Quantities with a standard error (signals ``f'{q}_se'``): the
        parameters, and omega_0 (``'w0'``) in the linear loop."""
        return tuple(s[:-3] for s in self.signals if s.endswith("_se"))

    @property
    def sample_outputs(self) -> list:
        """What one sample of the loop writes (`rtcontrol.loops.compiled`'s sample
        kernels, the Tracker): the signals from u on without y and the plant's
        own (x, v and the true parameters)."""
        plant = {"y", "x", "v", *self.parameters}
        return [s for s in self.signals if s not in plant]

    @property
    def channels(self) -> tuple:
        """Suffixes of the sensed positions and forces, the scenario's
        (``('',)``: y -> u; ``('1', '2')``: y1, y2 -> u1, u2)."""
        return tuple(self.scenario_class.channels)

    @property
    def track_columns(self) -> list:
        """The row of one tracked sample (`rtcontrol.loops.tracker.Tracker.row`,
        the columns of ``rtcontrol track``): t, u, y, the observer's xhat,
        vhat, the raw and the used estimates of the parameters, held, sat
        and lost. Two channels: t, u1, u2, y1, y2, the observer's qhat1,
        qhat2, vhat1, vhat2, the raw modal estimates (``w1_hat ...
        zeta2_hat``), the seven parameters in use, held, sat1, sat2, lost1,
        lost2."""
        p = self.parameters
        if self.channels == ("",):
            return (["t", "u", "y", "xhat", "vhat"] + [f"{q}_hat" for q in p]
                    + [f"{q}_f" for q in p] + ["held", "sat", "lost"])
        ch = self.channels
        return (["t", *(f"u{c}" for c in ch), *(f"y{c}" for c in ch),
                 *(f"qhat{c}" for c in ch), *(f"vhat{c}" for c in ch)]
                + [f"{q}_hat" for q in self.tracked] + [f"{q}_f" for q in p]
                + ["held", *(f"sat{c}" for c in ch), *(f"lost{c}" for c in ch)])

    @property
    def default(self) -> str:
        """The estimator a run uses when none is given."""
        return self.estimators[0]

    @property
    def scenario_class(self):
        from . import scenarios

        return getattr(scenarios, self.scenario)

    def compiled_refusal(self, estimator: str, scenario=None) -> str | None:
        """Why the compiled driver cannot run `estimator` on `scenario`
        (None if it can)."""
        if estimator not in self.compiled:
            return f"estimator={estimator!r}"
        if scenario is not None:
            bad = [(k, getattr(scenario, k)) for k, v in self.compiled_settings
                   if getattr(scenario, k) != v]
            if bad:
                return ", ".join(f"{k}={v!r}" for k, v in bad)
        return None


#: Blocks every SISO loop has before its estimator (Figures 2, 5); the linear
#: loop's windows leave an unused sample out (`rtcontrol.blocks.gate.gate_fit`), the
#: Duffing loop's sliding integrals take the prediction.
_SENSING = (("plant", "blocks.plants:LinearPlantSettings"),
            ("sensor", "blocks.sensor:SensorSettings"), ("gate", "blocks.gate:GateSettings.masking"))
_DUFFING_SENSING = (("plant", "blocks.plants:DuffingPlantSettings"), _SENSING[1],
                    ("gate", "blocks.gate:GateSettings"),
                    ("health", "blocks.health:SensorHealthSettings"))
_ACTUATOR = (("actuator", "blocks.actuator:ActuatorSettings"),)
#: The linear loop's sensing with its health block (`rtcontrol.blocks.health`).
_LINEAR_SENSING = (*_SENSING, ("health", "blocks.health:HealthSettings"))


def _adaptive(estimator, safety, observer, controller, sensing=_LINEAR_SENSING) -> tuple:
    """The paper's loop: sensing, estimator, safety, observer, controller,
    actuator; `estimator` and `observer` None with the EKF."""
    blocks = [("estimator", estimator), ("safety", safety), ("observer", observer),
              ("controller", controller)]
    return (*sensing, *((b, ref) for b, ref in blocks if ref), *_ACTUATOR)


_LINEAR_KERNELS = ("loops.compiled:_linear_run", "loops.compiled:_linear_sample", "loops.compiled:_linear_args")
_LINEAR = ("blocks.safety:HoldSettings.energy_rule", "blocks.observers:LuenbergerSettings",
           "blocks.controllers:MatchingSettings")
_DUFFING = ("blocks.safety:HoldSettings.rate_rule", "blocks.observers:HighGainSettings",
            "blocks.controllers:DuffingControllerSettings")

LOOPS = {
    "linear": LoopKind(
        name="linear", scenario="LinearScenario",
        estimators=("oe", "arx", "ekf", "pll"),
        signals=LOOP_SIGNALS, parameters=("m", "d", "c"), tracked=("w0", "d"),
        reported=("m", "d", "c", "w0"), peak_band=(0.9, 1.1),
        kernels={"oe": _LINEAR_KERNELS, "arx": _LINEAR_KERNELS,
                 "pll": ("loops.compiled:_pll_run", "loops.compiled:_pll_sample", "loops.compiled:_pll_args")},
        compiled_settings=(("aux", "none"),),
        variants=("oe+free",), variant_settings={"free": (("observer", "none"),)},
        free=("oe", "arx", "ekf"),
        # Section 6's knobs around the paper's values: window, update interval,
        # low-pass cut-off and order, observer rate (obs_ratio: delta_obs =
        # obs_ratio * omega_0); the PLL's own: loop speed, lock-in cut-off, sections
        knobs={"*": {"L": (60, 300), "N_exc": (10, 200), "cutoff": (0.02, 0.5),
                     "filter_order": (1, 4), "obs_ratio": (0.05, 2.0)},
               "pll": {"pll_k": (4.0, 30.0), "pll_ratio": (8.0, 40.0),
                       "pll_order": (1, 4)}},
        blocks={"oe": _adaptive("estimators.output_error:OESettings", *_LINEAR),
                "arx": _adaptive("estimators.arx:ArxSettings", *_LINEAR),
                "ekf": _adaptive(None, _LINEAR[0], None, _LINEAR[2]),
                "pll": (*_SENSING, ("pll", "blocks.pll:PLLSettings"), *_ACTUATOR)},
        ekf="blocks.ekf:linear_ekf", simulate="loops.python_control:simulate_linear",
        costs={"oe": "studies.metrics:oe_cost", "arx": "studies.metrics:arx_cost",
               "ekf": "studies.metrics:ekf_cost", "pll": "studies.metrics:pll_cost"},
        notes={"oe": "estimators.output_error:run_note", "pll": "blocks.pll:run_note"},
        time_unit=("ms", 1e3)),
    "duffing": LoopKind(
        name="duffing", scenario="DuffingScenario", estimators=("modulating", "ekf"),
        signals=DUFFING_SIGNALS, parameters=("a2", "a3"), tracked=("a2", "a3"),
        reported=("a2", "a3"), peak_band=(0.8, 1.2),
        kernels={"modulating": ("loops.compiled:_duffing_run", "loops.compiled:_duffing_sample",
                                "loops.compiled:_duffing_args")},
        knobs={"*": {"M": (120, 400), "N_exc": (25, 200), "cutoff": (0.02, 0.5),
                     "filter_order": (1, 4), "rate_max": (0.05, 3.0)}},
        blocks={"modulating": _adaptive("estimators.modulating:ModulatingSettings",
                                        *_DUFFING, _DUFFING_SENSING),
                "ekf": _adaptive(None, _DUFFING[0], None, _DUFFING[2],
                                 _DUFFING_SENSING)},
        ekf="blocks.ekf:duffing_ekf", simulate="loops.python_control:simulate_duffing",
        costs={"modulating": "studies.metrics:modulating_cost", "ekf": "studies.metrics:ekf_cost"}),
    # python-control (`rtcontrol.loops.twomass`) and compiled (`rtcontrol.loops.twomass_fast`)
    "twomass": LoopKind(
        name="twomass", scenario="TwoMassScenario", estimators=("oe",),
        signals=TWOMASS_SIGNALS, parameters=("m1", "m2", "c1", "c12", "c2", "d1", "d2"),
        tracked=("w1", "w2", "zeta1", "zeta2"), reported=("w1", "w2", "zeta1", "zeta2"),
        peak_band=(0.9, 1.1),
        kernels={"oe": ("loops.twomass_fast:_twomass_run", "loops.twomass_fast:_twomass_sample",
                        "loops.twomass_fast:_twomass_args",
                        "loops.twomass_fast:sample_outputs")},
        commands=("run", "compare", "track", "sweep", "tune"), valid_signal="fitted",
        # compare's rows per tracked mode set: both (the default), 1, 2
        variants=("oe+mode1", "oe+mode2"),
        variant_settings={"mode1": (("modes", "1"),), "mode2": (("modes", "2"),)},
        time_unit=("ms", 1e3),
        simulate="loops.twomass:simulate_twomass",
        fast="loops.twomass_fast:simulate_twomass_fast",
        # the update interval, the output-error window, the observer rate per
        # mode and the fit's prior width
        knobs={"*": {"N_exc": (10, 200), "L": (100, 600), "obs_ratio": (0.05, 2.0),
                     "width": (0.01, 0.5)}},
        # two sensed channels, each gated on its own (the estimator's window
        # leaves an unused sample out), two forces, each bounded
        blocks={"oe": (("plant", "blocks.plants:TwoMassPlantSettings"),
                       ("sensor", "blocks.sensor:SensorSettings"),
                       ("gate", "blocks.gate:GateSettings.masking"),
                       ("estimator", "estimators.mimo_oe:MimoOESettings"),
                       ("safety", "blocks.modal:ModalHoldSettings"),
                       ("observer", "blocks.modal:ModalObserverSettings"),
                       ("controller", "blocks.modal:ModalControllerSettings"),
                       *_ACTUATOR)}),
}


def check_scenario(scenario, name: str = "scenario"):
    """Return `scenario`; raise TypeError unless it is one of the loops'
    scenarios (`LinearScenario`, `DuffingScenario`, `TwoMassScenario`)."""
    classes = tuple(kind.scenario_class for kind in LOOPS.values())
    if not isinstance(scenario, classes):
        raise TypeError(f"{name} must be a {', '.join(c.__name__ for c in classes)}; "
                        f"got {name}={scenario!r} ({type(scenario).__name__})")
    return scenario


def resolve(ref: str):
    """The object ``'module:name[.attribute]'`` names in the package (imported
    on first use, so that this module imports nothing numerical)."""
    import importlib

    module, _, path = ref.partition(":")
    obj = importlib.import_module(f"rtcontrol.{module}")
    for part in path.split("."):
        obj = getattr(obj, part)
    return obj


def loop_kind(what) -> LoopKind:
    """The `LoopKind` of a loop name or of a scenario (its ``kind``)."""
    name = what if isinstance(what, str) else getattr(what, "kind", None)
    if name not in LOOPS:
        if isinstance(what, str):
            raise ValueError(f"model must be one of {', '.join(map(repr, LOOPS))}; "
                             f"got model={what!r}")
        raise TypeError("scenario must be a LinearScenario, DuffingScenario or "
                        "TwoMassScenario; got "
                        f"{type(what).__name__}")
    return LOOPS[name]


def _compiled_summary() -> str:
    parts = []
    for kind in LOOPS.values():
        if not kind.compiled:
            continue
        est = " and ".join(kind.compiled)
        opts = ", ".join(f"{k}={v!r}" for k, v in kind.compiled_settings)
        parts.append(f"the {kind.name} loop with the {est} estimator"
                     f"{'s' if len(kind.compiled) > 1 else ''} ({opts})")
    return " and ".join(parts)


def resolve_engine(engine: str, model: str = "linear", estimator: str | None = None,
                   scenario=None) -> str:
    """Return the engine that runs (`model`, `estimator`) for `engine`.

    ``'auto'`` is ``'fast'`` where the compiled driver applies (the
    estimators and settings of `LOOPS`) and ``'python-control'`` otherwise;
    ``'fast'`` elsewhere raises ValueError naming what it cannot run.
    `estimator` None is the loop's default.
    """
    if engine not in ENGINES:
        raise ValueError(f"engine must be one of {', '.join(map(repr, ENGINES))}; "
                         f"got engine={engine!r}")
    kind = loop_kind(model)
    estimator = kind.default if estimator is None else estimator
    refusal = kind.compiled_refusal(estimator, scenario)
    if engine == "auto":
        return "fast" if refusal is None else "python-control"
    if engine == "fast" and refusal is not None:
        raise ValueError(f"engine 'fast' runs {_compiled_summary()}; got "
                         f"model={model!r}, {refusal} (use engine 'python-control')")
    return engine
