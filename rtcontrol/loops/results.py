"""Simulation results and the figures of merit of a run.

`TrackingResult` wraps python-control's `TimeResponseData` of a loop run
(signals by name, ``.plot()``, ``.to_pandas()`` on ``result.response``) and
adds the CSV contract, hold spans and the metrics below, all computed from
the sampled signals:

- `relative_error`: abs(estimate - truth) / abs(truth);
- `settling_time`: time after a step until the error enters a band and
  stays there until the next step;
- `steady_state_error`: median error over the last `window` s of a segment;
- `peak_ratio`: peak abs(x) per window of samples, divided by a reference;
- `harmonic_fit`: residual RMS, amplitude and offset of x about one harmonic
  (how harmonic the response stays, Section 3.1);
- `TrackingResult.cross_coupling`: how far the other parameters move after
  a step of one (Section 4.4's "about 20 %");
- `TrackingResult.velocity_rms_error`: RMS(vhat - v) relative to abs(v) max.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import control as ct
import numpy as np

from ..estimators._se import SE_UNBOUNDED

__all__ = [
    "CSV_COLUMNS",
    "LoopResult",
    "TrackingResult",
    "excitation_level",
    "harmonic_fit",
    "peak_ratio",
    "relative_error",
    "settling_time",
    "steady_state_error",
]

CSV_COLUMNS = ["t", "u", "y", "x", "v", "xhat", "vhat", "m", "d", "c",
               "m_hat", "d_hat", "c_hat", "m_f", "d_f", "c_f", "held", "sat"]
PARAMETERS = ("m", "d", "c")


def relative_error(estimate, truth) -> np.ndarray:
    """Return abs(estimate - truth) / abs(truth) elementwise (NaN stays NaN)."""
    estimate, truth = np.asarray(estimate, float), np.asarray(truth, float)
    return np.abs(estimate - truth) / np.abs(truth)


def settling_time(t, error, t_step: float, t_end: float, tol: float) -> float:
    """Time after `t_step` from which `error` <= `tol` until `t_end`.

    Returns inf if the error is above `tol` (or NaN) at the last sample
    before `t_end`. Samples at t_step <= t < t_end are considered.
    """
    t, error = np.asarray(t), np.asarray(error)
    seg = (t >= t_step - 1e-12) & (t < t_end - 1e-12)
    ts, es = t[seg], error[seg]
    bad = ~(es <= tol)
    if not ts.size or bad[-1]:
        return np.inf
    if not bad.any():
        return 0.0
    last_bad = np.flatnonzero(bad)[-1]
    return float(ts[last_bad + 1] - t_step)


def steady_state_error(t, error, t_end: float, window: float) -> float:
    """Median of `error` over the last `window` s before `t_end`."""
    t, error = np.asarray(t), np.asarray(error)
    sel = (t >= t_end - window - 1e-12) & (t < t_end - 1e-12)
    return float(np.median(error[sel])) if sel.any() else np.nan


def peak_ratio(x, reference: float, window: int) -> np.ndarray:
    """Peak abs(x) in consecutive windows of `window` samples over `reference`."""
    x = np.abs(np.asarray(x, float))
    n = x.size // window
    return x[:n * window].reshape(n, window).max(axis=1) / abs(reference)


def harmonic_fit(t, x, omega: float, duration: float):
    """Fit x ~ a cos(omega t) + b sin(omega t) + offset over the last `duration`.

    Returns
    -------
    rms : float
        RMS of the residual: the non-harmonic part of x.
    amplitude, offset : float
    """
    t, x = np.asarray(t, float), np.asarray(x, float)
    sel = t >= t[-1] - duration - 1e-12
    A = np.column_stack([np.cos(omega * t[sel]), np.sin(omega * t[sel]),
                         np.ones(sel.sum())])
    coef = np.linalg.lstsq(A, x[sel], rcond=None)[0]
    rms = float(np.sqrt(np.mean((x[sel] - A @ coef) ** 2)))
    return rms, float(np.hypot(coef[0], coef[1])), float(coef[2])


def excitation_level(t, y, omega, window: int) -> np.ndarray:
    """Persistent-excitation level: the part of y that is not one harmonic.

    For each sample k (from `window` - 1 on): the RMS residual of the best
    fit a cos(omega t) + b sin(omega t) + offset to y over the last `window`
    samples, relative to the RMS of y there. A single steady harmonic gives 0
    and identifies only two parameters (Section 5.1); transients raise it.
    `omega` may be an array (the frequency in use at each sample).

    Returns
    -------
    ndarray, shape (len(t),)
        NaN before the first full window.
    """
    t, y = np.asarray(t, float), np.asarray(y, float)
    omega = np.broadcast_to(np.asarray(omega, float), t.shape)
    out = np.full(t.size, np.nan)
    for k in range(window - 1, t.size):
        sl = slice(k - window + 1, k + 1)
        tt = t[sl] - t[k]
        A = np.column_stack([np.cos(omega[k] * tt), np.sin(omega[k] * tt),
                             np.ones(window)])
        coef = np.linalg.lstsq(A, y[sl], rcond=None)[0]
        res = y[sl] - A @ coef
        out[k] = np.sqrt(np.mean(res**2) / np.mean(y[sl] ** 2))
    return out


def _pandas_named(response) -> None:
    """Make ``response.to_pandas()`` say which extra it needs when pandas is
    not installed (python-control's own error does not)."""
    import importlib.util

    if importlib.util.find_spec("pandas") is not None:
        return

    def to_pandas(*args, **kwargs):
        raise ImportError("to_pandas() needs pandas: pip install 'rtcontrol[pandas]'")

    response.to_pandas = to_pandas


class LoopResult:
    """What every loop's result offers, with the same names and signatures
    (`TrackingResult` for the linear and Duffing loops,
    `rtcontrol.loops.twomass.TwoMassResult`).

    A result gives its sample times `t`, signals by name (``result['x']``),
    the constant-parameter `segments`, and `quantity` (a tracked quantity's
    true value, raw estimate ``'_hat'`` or the value in use ``'_f'``); the
    figures below are computed from them. `tracked` names the quantities the
    figures cover by default.
    """

    tracked: tuple = ()

    def quantity(self, name: str, which: str = "") -> np.ndarray:
        """Signal ``name + which``."""
        return self[name + which]

    def relative_errors(self, suffix: str = "_f", names=None) -> dict:
        """abs(estimate - truth) / abs(truth) of each quantity in `names` (default
        `tracked`): the ``suffix`` signal (``'_hat'`` raw, ``'_f'`` in use)
        against the true one."""
        names = self.tracked if names is None else tuple(names)
        return {q: relative_error(self.quantity(q, suffix), self.quantity(q))
                for q in names}

    def steady_window(self, t_start: float, t_end: float) -> float:
        """Length of the steady-state window at the end of a segment."""
        return 0.2 * (t_end - t_start)

    def settling_times(self, tol: float = 0.01, suffix: str = "_hat",
                       names=None) -> list:
        """Per step: time until every quantity in `names` (default `tracked`)
        is within `tol` (relative) and stays until the next step; inf if it
        never does (a NaN estimate counts as outside)."""
        errs = list(self.relative_errors(suffix, names).values())
        err = np.fmax.reduce(errs)
        err[np.isnan(np.c_[errs]).any(axis=0)] = np.inf
        return [settling_time(self.t, err, a, b, tol) for a, b in self.segments()[1:]]

    def steady_state_errors(self, window: float | None = None, suffix: str = "_f",
                            names=None) -> list:
        """Per segment: dict of the median relative error of each quantity in
        `names` (default `tracked`) over the last `window` of the segment
        (default `steady_window`)."""
        errs = self.relative_errors(suffix, names)
        out = []
        for a, b in self.segments():
            w = self.steady_window(a, b) if window is None else window
            out.append({k: steady_state_error(self.t, e, b, w) for k, e in errs.items()})
        return out


@dataclass
class TrackingResult(LoopResult):
    """Result of a loop simulation.

    Attributes
    ----------
    response : `control.TimeResponseData`
        python-control's response; ``response.outputs`` by signal name,
        NaN where the estimator has no valid estimate (raw estimates, cond,
        standard errors) and where a standard error is not bounded (the run
        carries placeholders there: 0 and 1e300, as python-control's
        signals cannot carry NaN; the states' 1e300 too).
        ``response.to_pandas()`` needs pandas
        (``pip install 'rtcontrol[pandas]'``).
    raw : `control.TimeResponseData`
        The response as the engine produced it, placeholders included.
    scenario : object
        The scenario that was simulated.
    estimator : str
        Estimator name.
    noise : float
        Sensor noise standard deviation in m.
    seed : int or None
        Noise seed.
    """

    response: ct.TimeResponseData
    scenario: object
    estimator: str = "oe"
    noise: float = 0.0
    seed: int | None = None
    parameters: tuple = PARAMETERS
    _signals: dict = field(default_factory=dict, repr=False)
    raw: ct.TimeResponseData | None = field(default=None, repr=False)
    _unbounded: dict = field(default_factory=dict, repr=False)

    def __post_init__(self):
        if self.raw is not None:  # already cleaned (a copy of a result)
            return
        self.raw, r = self.response, self.response
        labels = r.output_labels
        y = np.array(r.y, float)
        valid = y[labels.index("valid")] != 0 if "valid" in labels else None
        for i, name in enumerate(labels):
            if name.endswith("_se"):
                self._unbounded[name] = y[i] >= SE_UNBOUNDED
                y[i, self._unbounded[name]] = np.nan
            if valid is not None and name not in ("offset_hat", "offset_se") and (
                    name.endswith(("_hat", "_se")) or name == "cond"):
                y[i, ~valid] = np.nan
        states = np.array(r.x, float) if r.x is not None and np.size(r.x) else None
        if states is not None:  # the kernels' unbounded placeholders
            states[np.abs(states) >= SE_UNBOUNDED] = np.nan
        self.response = ct.TimeResponseData(
            r.time, y, states, r.u, output_labels=labels,
            state_labels=r.state_labels if states is not None else None,
            input_labels=r.input_labels, sysname=r.sysname, title=r.title,
            issiso=False, plot_inputs=False)
        _pandas_named(self.response)

    @classmethod
    def from_responses(cls, pieces, **kw) -> "TrackingResult":
        """Stitch consecutive responses (each ends where the next starts)."""
        keep = [slice(0, -1)] * (len(pieces) - 1) + [slice(None)]
        cat = lambda attr: np.concatenate(  # noqa: E731
            [np.atleast_2d(getattr(p, attr))[:, k] for p, k in zip(pieces, keep)],
            axis=1)
        first = pieces[0]
        resp = ct.TimeResponseData(
            np.concatenate([p.time[k] for p, k in zip(pieces, keep)]),
            cat("y"), cat("x"), cat("u"),
            output_labels=first.output_labels, state_labels=first.state_labels,
            input_labels=first.input_labels, sysname=first.sysname,
            title=first.title, issiso=False, plot_inputs=False)
        return cls(resp, **kw)

    # -- signals ------------------------------------------------------------
    @property
    def t(self) -> np.ndarray:
        """Sample times in s."""
        return self.response.time

    def __getitem__(self, name: str) -> np.ndarray:
        """Signal by name; raw estimates (``*_hat``, ``cond``) and their
        standard errors (``*_se``) are NaN while the estimator has no valid
        estimate; a standard error the data do not bound is inf."""
        if name == "t":
            return self.t
        if name not in self._signals:
            labels = self.response.output_labels
            if name not in labels:
                raise KeyError(f"no signal {name!r}; signals are {labels}")
            values = np.array(self.response.y[labels.index(name)], float)
            if name in self._unbounded:  # a valid estimate the data do not bound: inf
                ok = (self.response.y[labels.index("valid")] != 0 if "valid" in labels
                      else True)
                values[self._unbounded[name] & ok] = np.inf
            self._signals[name] = values
        return self._signals[name]

    @property
    def tracked(self) -> tuple:
        """The plant parameters (the figures' default quantities)."""
        return tuple(self.parameters)

    def quantity(self, name: str, which: str = "") -> np.ndarray:
        """Signal of a parameter, or of omega_0 = sqrt(c/m) for ``'w0'``.

        `which` is the suffix: ``''`` for the true value, ``'_hat'`` for the
        raw estimate, ``'_f'`` for the one the controller uses.
        """
        if name == "w0":
            return np.sqrt(self["c" + which] / self["m" + which])
        return self[name + which]

    def columns(self, se: bool = False) -> list:
        """CSV columns of this result (the contract of the CLI): after
        ``held, sat`` the health flags ``fault`` where the loop has a health
        block (`rtcontrol.blocks.health`), then the estimated sensor offset
        ``offset_hat`` where the loop estimated one; with `se` the standard
        errors last (``m_se, d_se, c_se, w0_se`` or ``a2_se, a3_se``, then
        ``offset_se`` where the loop estimated the offset)."""
        p = self.parameters
        cols = (["t", "u", "y", "x", "v", "xhat", "vhat"] + list(p)
                + [f"{k}_hat" for k in p] + [f"{k}_f" for k in p] + ["held", "sat"])
        if "fault" in self.response.output_labels:  # the health block's flags
            cols.append("fault")
        if self.offset_estimated:
            cols.append("offset_hat")
        if se:
            cols += [c for c in self.response.output_labels if c.endswith("_se")
                     and (c != "offset_se" or self.offset_estimated)]
        return cols

    @property
    def offset_estimated(self) -> bool:
        """Whether the loop estimated a sensor offset (``offset_hat``, the one
        its gate subtracted from y: never masked, also while no estimate is
        valid)."""
        return bool(getattr(self.scenario, "offset", 0)) and \
            "offset_hat" in self.response.output_labels

    def to_csv(self, path, se: bool = False) -> None:
        """Write one row per sample with `columns` (`se`: with the standard
        errors) as header."""
        from ..io import write_columns
        write_columns(path, {c: self[c] for c in self.columns(se)})

    def hold_spans(self) -> list:
        """(t_start, t_end) of every span in which the safety logic held."""
        held = self["held"] > 0.5
        edges = np.flatnonzero(np.diff(np.r_[0, held.astype(int), 0]))
        t, dt = self.t, self.scenario.dt
        return [(t[a], t[b - 1] + dt) for a, b in zip(edges[::2], edges[1::2])]

    # -- metrics ------------------------------------------------------------
    def segments(self) -> list:
        """(t_start, t_end) of the constant-parameter segments."""
        times = sorted(set(self.scenario.schedule.step_times))
        edges = [0.0] + [s for s in times if 0 < s < self.t[-1]] + [self.t[-1]]
        return list(zip(edges[:-1], edges[1:]))

    def errors(self, suffix: str = "_f") -> dict:
        """Relative error of each parameter's ``*_hat`` or ``*_f`` signal."""
        return self.relative_errors(suffix)

    def steady_window(self, t_start: float, t_end: float) -> float:
        """The scenario's steady-state window (``scenario.steady_window``)."""
        return self.scenario.steady_window

    def resonance_errors(self, suffix: str = "_f") -> dict:
        """Relative errors of omega_0 = sqrt(c/m) and d (linear loop): what
        steady resonance identifies (Section 5.1), keys ``'w0'``, ``'d'``."""
        w0 = np.sqrt(self["c" + suffix] / self["m" + suffix])
        return {"w0": relative_error(w0, np.sqrt(self["c"] / self["m"])),
                "d": relative_error(self["d" + suffix], self["d"])}

    def resonance_settling_times(self, w0_tol: float = 0.01, d_tol: float = 0.05,
                                 suffix: str = "_f") -> list:
        """Per step: time until omega_0 is within `w0_tol` and d within
        `d_tol` (relative), and both stay there until the next step."""
        e = self.resonance_errors(suffix)
        worst = np.fmax(e["w0"] / w0_tol, e["d"] / d_tol)
        worst[np.isnan(e["w0"]) | np.isnan(e["d"])] = np.inf
        return [settling_time(self.t, worst, a, b, 1.0)
                for a, b in self.segments()[1:]]

    def summary(self) -> str:
        """Lines that say how the run went: samples and noise, settling times
        to 1 % and 5 % (raw and in use) after each step, the steady-state
        errors per segment, the peak amplitude, the share of samples held,
        and what the estimator measures (its registry note)."""
        from .registry import loop_kind, resolve

        sc, kind = self.scenario, loop_kind(self.scenario)
        unit, scale = kind.time_unit
        lines = [f"{self.t.size} samples, noise {self.noise:g}"]
        for tol in (0.01, 0.05):
            for which in ("_hat", "_f"):
                st = self.settling_times(tol, which)
                lines.append(f"  settling to {tol:.0%} ({which[1:]}): "
                             + ", ".join(f"{scale * s:.3f} {unit}".rstrip() for s in st))
        for i, e in enumerate(self.steady_state_errors(sc.steady_window, "_f")):
            lines.append(f"  segment {i + 1} steady-state error (f): "
                         + ", ".join(f"{k} {v:.2e}" for k, v in e.items()))
        pr = self.peak_ratios(sc.peak_window)
        lines.append(f"  peak |x| / x0 per {sc.peak_window} samples: "
                     f"{pr.min():.3f} ... {pr.max():.3f}")
        lines.append(f"  held: {100 * np.mean(self['held']):.1f} % of samples")
        note = kind.notes.get(self.estimator)
        if note:
            lines.append("  " + resolve(note)(self))
        if getattr(sc, "observer", None) == "none":
            lines.append("  observer=none: the paper's observer-free drive (constant "
                         "amplitude, frequency from the estimates; Section 6)")
        return "\n".join(lines)

    def peak_ratios(self, window: int | None = None) -> np.ndarray:
        """Peak abs(x) per `window` samples (default: the scenario's) over the
        initial amplitude."""
        window = self.scenario.peak_window if window is None else window
        return peak_ratio(self["x"], self.scenario.amplitude, window)

    def cross_coupling(self, duration: float, suffix: str = "_f") -> list:
        """Per step: largest relative deviation of each *other* parameter.

        Returns a list of dicts ``{'step': name, 'other': name, 'deviation':
        float, 'after': float}`` over the first `duration` after each step
        (at most until the next step), steps in time order.
        """
        t, out = self.t, []
        steps = sorted(self.scenario.schedule.steps)
        ends = [s[0] for s in steps[1:]] + [t[-1] + self.scenario.dt]
        for (t_step, name, _), t_next in zip(steps, ends):
            sel = (t >= t_step - 1e-12) & (t < min(t_step + duration, t_next) - 1e-12)
            for other in self.parameters:
                if other == name:
                    continue
                dev = relative_error(self[other + suffix][sel], self[other][sel])
                i = int(np.nanargmax(dev))
                out.append({"step": name, "other": other,
                            "deviation": float(dev[i]),
                            "after": float(t[sel][i] - t_step)})
        return out

    def identifiability(self, window: int | None = None) -> dict:
        """Condition number of the estimator's system and excitation level.

        ``cond``: the estimator's own signal (NaN where it had no estimate);
        ``level``: `excitation_level` of y over `window` samples (default:
        two excitation-update intervals) at the frequency in use.
        """
        sc = self.scenario
        window = 2 * int(sc.N_exc) if window is None else window
        if "m" in self.parameters:
            omega = sc.eta * np.sqrt(self["c_f"] / self["m_f"])
        else:
            omega = sc.eta
        return {"t": self.t, "cond": self["cond"],
                "level": excitation_level(self.t, self["y"], omega, window)}

    def velocity_rms_error(self, t_from: float = 0.0) -> float:
        """RMS(vhat - v) from `t_from` on, relative to max abs(v) there."""
        sel = self.t >= t_from
        err = self["vhat"][sel] - self["v"][sel]
        return float(np.sqrt(np.mean(err**2)) / np.abs(self["v"][sel]).max())

    # -- plots --------------------------------------------------------------
    def plot(self, **kwargs):
        """Plot the paper's figures for this run in one figure."""
        from ..plotting import plot_result
        return plot_result(self, **kwargs)
