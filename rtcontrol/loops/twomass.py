"""The two-mass resonance-tracking loop (paper Section 5.2.1).

    plant (exact ZOH) --x1, x2--> sensor (+ noise1, noise2) --y1, y2--> gate (lost1, lost2)
         ^                                  --y1_used, y2_used, ok1, ok2--> estimator --> safety
         |                                                      \\-----> observer --> controller
         \\------- u1_a, u2_a --- actuator <-------------- u1, u2 -----------------------/

joined with `control.interconnect` by signal name and run with
`control.input_output_response` (`simulate_twomass`). The blocks: the
sampled `rtcontrol.blocks.plants.twomass_plant`; the windowed output-error fit of
the seven parameters (`rtcontrol.estimators.mimo_oe.MimoOESettings`); the
hold, observer and controller of `rtcontrol.blocks.modal`. The blocks call the
kernels the compiled driver (`rtcontrol.loops.twomass_fast`) calls, so both
engines give the same numbers.

The result (`TwoMassResult`) has the CSV columns of its contract: ``t, u1, u2, y1,
y2`` (and the true x1, x2); per tracked mode i the true, raw and used modal
angular frequency and damping ratio (``w<i>, w<i>_hat, w<i>_f, zeta<i>,
zeta<i>_hat, zeta<i>_f``: raw is the estimator's output, used is what
the safety logic passes on) and the true modal amplitude ``a<i>`` (its
largest physical amplitude, in m); the true parameters and their
estimates ``<p>_hat``
(NaN where the data do not identify them at the reference noise
``sigma_ref``: either mode's frequency or damping ratio with a relative
standard error above `TwoMassScenario.w_se_max`, ``zeta_se_max``, the
parameter's above `P_SE_MAX`, or before the first fit) and ``held``; per
channel ``ok<c>`` (the gate used that sample) and ``sat<c>`` (the force was
limited) among the extras. The seven parameters need both modes excited.
"""

from __future__ import annotations

import numpy as np

from .results import LoopResult, peak_ratio
from ..mimo import TWOMASS_PARAMETERS, modal_analysis, twomass_matrices

__all__ = ["P_SE_MAX", "TwoMassResult", "loop_inputs", "simulate_twomass", "twomass_loop",
           "twomass_initial_state"]

#: A physical parameter's estimate is reported (``<p>_hat``) where its
#: relative standard error at the reference noise (``<p>_se_ref``: no less
#: than ``sigma_ref``) is at most this.
P_SE_MAX = 0.05


def loop_inputs(s) -> list:
    """The inputs of the two-mass loop: each channel's sensor disturbance
    ``noise<c>``, then its lost-sample flag ``lost<c>`` (the gate's)."""
    return [*(f"noise{c}" for c in s.channels), *(f"lost{c}" for c in s.channels)]


def twomass_loop(s):
    """The closed loop of a `TwoMassScenario` as a `control.InterconnectedSystem`
    (inputs `loop_inputs`; outputs: every block's signals), built from its
    description (`rtcontrol.loops.assembly.loop_parts`)."""
    import control as ct

    from .assembly import loop_parts

    parts = loop_parts(s)
    blocks = parts.blocks()
    outputs = []
    for b in blocks:
        outputs += [o for o in b.output_labels if o not in outputs]
    inputs = loop_inputs(s)
    return ct.interconnect(blocks, inplist=inputs, inputs=inputs, outlist=outputs,
                           outputs=outputs, check_unused=False, name=parts.name)


def twomass_initial_state(loop, s) -> np.ndarray:
    """Plant and observer at `rtcontrol.mimo.initial_deflection` (observer
    velocity unknown: zero), controller designed there at t = 0 from the
    nominal model, estimator empty, safety at the nominal model (held): the
    blocks' declared states (`rtcontrol.initial.initial_state`)."""
    from ..initial import initial_state

    return initial_state(loop, s)


def simulate_twomass(s=None, *, estimator: str = "oe", noise: float = 0.0,
                     seed: int | None = None, progress: bool | None = None,
                     chunks: int = 20) -> "TwoMassResult":
    """Run the two-mass loop of `s` (default `TwoMassScenario()`) with
    `estimator` (the loop's one, ``'oe'``).

    `noise`: standard deviation in m of independent Gaussian noise on each
    sensor (seed `seed`); the run is split into `chunks` calls of
    `control.input_output_response` to show progress on stderr (default:
    when stderr is a terminal).
    """
    from .._validation import check_choice, check_integer, check_nonnegative
    from .python_control import RUN_ERRORS, run_chunks
    from .registry import LOOPS
    from .scenarios import TwoMassScenario

    s = TwoMassScenario() if s is None else s
    check_choice("estimator", estimator, LOOPS["twomass"].estimators)
    noise = check_nonnegative("noise", noise)
    chunks = check_integer("chunks", chunks, 1)
    from ..blocks.sensor import SensorSettings

    loop = twomass_loop(s)
    x = twomass_initial_state(loop, s)
    timepts = s.timepts
    w, lost = SensorSettings.from_scenario(s).disturbance(timepts.size, noise, seed)
    w = np.vstack([w, lost.astype(float)])  # the loop's inputs, `loop_inputs`
    edges = np.linspace(0, timepts.size - 1, chunks + 1).astype(int)
    # input_output_response also updates the state at a chunk's last sample,
    # which the next chunk repeats: end chunks between fits (the estimator
    # fits at samples k = 0 mod N_exc), not on them
    inner = edges[1:-1] - edges[1:-1] % s.N_exc + s.N_exc // 2
    edges = np.unique(np.clip(np.concatenate([[0], inner, [timepts.size - 1]]),
                              0, timepts.size - 1))
    # a ValueError inside (numpy's LinAlgError is one) is a model whose
    # matrices cannot be inverted: a diverged run
    pieces = run_chunks(loop, timepts, w, x, edges, progress, (*RUN_ERRORS, ValueError))
    result = TwoMassResult.from_responses(pieces, s, noise, seed)
    for i, c in enumerate(s.channels):  # what the sensor gave: NaN where lost
        result.signals[f"y{c}"] = np.where(lost[i], np.nan, result.signals[f"y{c}"])
    return result


class TwoMassResult(LoopResult):
    """A two-mass run: `signals` (name -> array over `t`), the scenario,
    noise and seed; the figures of `rtcontrol.loops.results.LoopResult` over the
    tracked modes' frequencies and damping ratios (``w1, zeta1, ...``).
    Columns: the module docstring."""

    def __init__(self, signals: dict, scenario, noise: float, seed):
        self.signals, self.scenario, self.noise, self.seed = signals, scenario, noise, seed
        self.tracked = tuple(f"{q}{i + 1}" for i in scenario.tracked_modes
                             for q in ("w", "zeta"))

    estimator = "oe"

    def summary(self) -> str:
        """Lines that say how the run went: per tracked mode the settling of
        its frequency and damping ratio in use after each step and their
        steady-state errors, its amplitude after the first window; the share
        of samples held and of samples with all seven parameters
        identified."""
        sc = self.scenario
        lines = [f"modes {sc.modes}, {self.t.size} samples, noise {self.noise:g}"]
        for i in sc.tracked_modes:
            n = i + 1
            for q in (f"w{n}", f"zeta{n}"):
                st = ", ".join(f"{1e3 * v:.3f} ms"
                               for v in self.settling_times(0.01, "_f", [q]))
                ss = ", ".join(f"{e[q]:.2e}" for e in self.steady_state_errors())
                lines.append(f"  {q}_f: settling to 1 % after the steps {st}; "
                             f"steady-state error per segment {ss}")
            a = self[f"a{n}"][sc.L:] / sc.x0
            lines.append(f"  mode {n} amplitude / x0 after the first window: "
                         f"{a.min():.3f} ... {a.max():.3f}")
        ident = np.mean(np.isfinite(self["m1_hat"]))
        lines.append(f"  held: {100 * np.mean(self['held']):.1f} % of samples; the seven "
                     f"parameters identified in {100 * ident:.1f} % (they need both "
                     "modes excited: Section 5.1's limit)")
        return "\n".join(lines)

    @classmethod
    def from_responses(cls, pieces, s, noise, seed) -> "TwoMassResult":
        """The result of the python-control run's chunks (`simulate_twomass`)."""
        labels = pieces[0].output_labels
        y = np.hstack([pieces[0].outputs] + [p.outputs[:, 1:] for p in pieces[1:]])
        t = np.concatenate([pieces[0].time] + [p.time[1:] for p in pieces[1:]])
        return cls.from_signals(t, {name: y[i] for i, name in enumerate(labels)}, s, noise,
                                seed)

    @classmethod
    def from_signals(cls, t, raw: dict, s, noise, seed) -> "TwoMassResult":
        """The result of a run's loop signals `raw` (name -> array over `t`: the
        blocks' outputs, as the python-control loop names them; either
        driver)."""
        sig = {"t": t}
        for k in ("u1", "u2", "y1", "y2", "x1", "x2"):
            sig[k] = raw[k]
        true = np.column_stack([raw[p] for p in TWOMASS_PARAMETERS])
        used = np.column_stack([raw[f"{p}_f"] for p in TWOMASS_PARAMETERS])
        fitted = raw["fitted"] > 0.5
        tw, tz, amp = _modal_tracks(true, np.vstack([raw["x1"], raw["x2"]]),
                                    np.vstack([raw["v1"], raw["v2"]]))
        fw, fz, _ = _modal_tracks(used)
        for i in s.tracked_modes:
            n = i + 1
            for q, tr, f, lim in (("w", tw, fw, s.w_se_max), ("zeta", tz, fz, s.zeta_se_max)):
                sig[f"{q}{n}"] = tr[i]
                se = _se(raw[f"{q}{n}_se"], fitted)  # NaN where not identified
                sig[f"{q}{n}_hat"] = np.where(se <= lim, raw[f"{q}{n}_hat"], np.nan)
                sig[f"{q}{n}_f"] = f[i]
                sig[f"{q}{n}_win"] = np.where(fitted, raw[f"{q}{n}_win"], np.nan)
                sig[f"{q}{n}_se"] = _se(raw[f"{q}{n}_se"], fitted)
                sig[f"{q}{n}_se_ref"] = _se(raw[f"{q}{n}_se_ref"], fitted)
            sig[f"a{n}"] = amp[i]
        for j, p in enumerate(TWOMASS_PARAMETERS):
            sig[p] = true[:, j]
        for j, p in enumerate(TWOMASS_PARAMETERS):
            sig[f"{p}_f"] = used[:, j]  # the model in use (CSV: with the extras)
        # the seven parameters need both modes: reported where the loop excites
        # both (an untracked mode is excited only while the model in use is
        # wrong, by the force shape of that model: not a measurement the loop
        # controls) and both modes' frequencies and damping ratios are
        # identified at the reference noise, and the parameter itself
        both = np.all([_se(raw[f"{q}{n}_se_ref"], fitted) <= lim for n in (1, 2)
                       for q, lim in (("w", s.w_se_max), ("zeta", s.zeta_se_max))], axis=0)
        both &= len(s.tracked_modes) == 2
        for p in TWOMASS_PARAMETERS:
            se = _se(raw[f"{p}_se_ref"], fitted)
            sig[f"{p}_hat"] = np.where(both & (se <= P_SE_MAX), raw[f"{p}_est"], np.nan)
        sig["cond"] = np.where(fitted, raw["cond"], np.nan)
        sig["held"] = raw["held"]
        for c in s.channels:  # the gate used the sample; the force was limited
            for k in (f"ok{c}", f"sat{c}"):
                sig[k] = raw[k]
        return cls(sig, s, noise, seed)

    @property
    def t(self) -> np.ndarray:
        return self.signals["t"]

    def __getitem__(self, name: str) -> np.ndarray:
        return self.signals[name]

    def columns(self, se: bool = False) -> list:
        """The CSV's columns: ``t, u1, u2, y1, y2``, per tracked mode ``w<i>,
        w<i>_hat, w<i>_f, zeta<i>, zeta<i>_hat, zeta<i>_f``, the seven true
        parameters, their ``*_hat``, ``held``; with `se` (the CLI's ``--se``)
        then the extras (true x1, x2, the modal amplitudes ``a<i>``, the
        standard errors, the window's own modal estimates ``<q>_win``, the
        model in use ``<p>_f``, ``cond``)."""
        cols = ["t", "u1", "u2", "y1", "y2"]
        for i in self.scenario.tracked_modes:
            cols += [f"{q}{i + 1}{s}" for q in ("w", "zeta") for s in ("", "_hat", "_f")]
        cols += list(TWOMASS_PARAMETERS) + [f"{p}_hat" for p in TWOMASS_PARAMETERS]
        cols.append("held")
        return cols + [c for c in self.signals if c not in cols] if se else cols

    def to_csv(self, path, se: bool = False) -> None:
        """Write one row per sample with `columns` (`se`: with the extras)."""
        from ..io import write_columns

        write_columns(path, {c: self.signals[c] for c in self.columns(se)})

    def segments(self) -> list:
        """(start, end) times of the parameter segments: a step starts at the
        first sample whose true parameters differ (the plant takes each
        interval's midpoint value, `rtcontrol.sampling.sampled_plant`); the
        last ends a sample after the last sample."""
        true = np.column_stack([self.signals[p] for p in TWOMASS_PARAMETERS])
        change = np.flatnonzero(np.any(np.diff(true, axis=0) != 0, axis=1)) + 1
        edges = [0.0, *self.t[change], float(self.t[-1]) + self.scenario.dt]
        return list(zip(edges[:-1], edges[1:]))

    def peak_ratios(self, window: int | None = None) -> np.ndarray:
        """Per tracked mode, its largest modal amplitude per `window` samples
        (default: the scenario's) over the set point x0, the modes one after
        the other."""
        s = self.scenario
        window = s.peak_window if window is None else window
        return np.concatenate([peak_ratio(self[f"a{i + 1}"], s.x0, window)
                               for i in s.tracked_modes])

    def plot(self, **kwargs):
        """Modal frequencies (true and used), damping ratios, amplitudes and
        forces over time, in one figure (`rtcontrol.plotting.plot_twomass`)."""
        from ..plotting import plot_twomass

        return plot_twomass(self, **kwargs)


def _se(se, fitted):
    from ..estimators._mimo_fit import WIRE_INF

    se = np.where(se >= WIRE_INF, np.inf, se)
    return np.where(fitted, se, np.nan)


def _modal_tracks(theta, q=None, v=None):
    """Modal frequencies, damping ratios (n_modes, N) of parameter rows
    `theta` (N, 7), and with states q, v (2, N) the modal amplitudes (largest
    physical amplitude of each mode's part of the motion)."""
    N = theta.shape[0]
    w, z, a = np.zeros((2, N)), np.zeros((2, N)), np.full((2, N), np.nan)
    rows, inverse = np.unique(theta, axis=0, return_inverse=True)
    for r, row in enumerate(rows):
        sel = inverse.ravel() == r
        M, D, K = twomass_matrices(*row)
        om, ze, phi = modal_analysis(M, D, K)
        w[:, sel], z[:, sel] = om[:, None], ze[:, None]
        if q is not None:
            for i in range(2):
                Mp = M @ phi[:, i]
                eta, deta = Mp @ q[:, sel], Mp @ v[:, sel]
                a[i, sel] = np.hypot(eta, deta / om[i]) * np.max(np.abs(phi[:, i]))
    return w, z, a
