"""Windowed output error for the two-mass system.

The SISO default (`rtcontrol.estimators.output_error`) generalised to the
MIMO ZOH model: over a window of L samples, the model output is the free
response of an unknown initial state (4 numbers, eliminated by linear least
squares: the residual is projected off the span of the observability
matrix) plus the forced response of the exact ZOH plant
(`rtcontrol.sampling.zoh_matrices`) to the recorded forces; Levenberg-
damped Gauss-Newton on the seven log-parameters, the Jacobian by forward
differences, warm-started from the previous window. The math is the kernels'
of `rtcontrol.estimators._mimo_fit` (compiled with numba); the functions here
are their Python faces. Unlike the ARX
(`rtcontrol.estimators.mimo_arx`), whose equation error makes sensor noise
a regressor error (biased: d off by 900 % at 60 dB, tests/test_mimo.py),
the output error is the maximum-likelihood fit under white sensor noise.

The loop's block (`MimoOESettings`) runs `oe_window_update` every N_exc
samples, warm-started, and fuses the fits since the last change (each
Levenberg-Marquardt step costs 15 residuals: a residual is two complex
first-order recursions in the model's eigenbasis, the modes' conjugate pairs).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._modal import eigen_zoh
from .._modal import modal_quantities as _modal_quantities
from .._validation import check_integer, check_positive
from ..initial import declare_initial_state
from ..mimo import TWOMASS_PARAMETERS
from ._mimo_fit import (CHANGE_CHI2, CONSISTENT, FD_STEP, RATIO, WIRE_INF, MimoOEPlan,
                        mimo_oe_update, responses, window_jacobian, window_residual,
                        window_update)
from ._mimo_fit import fuse as _fuse
from ._mimo_fit import standard_errors as _standard_errors
from ._mimo_fit import window_information as _window_information

__all__ = ["MODAL", "MimoOESettings", "OE_MIMO_OUTPUTS", "estimate_twomass_oe", "twomass_start",
           "modal_quantities", "oe_window_fit", "oe_window_jacobian", "oe_window_residual",
           "oe_window_update", "standard_errors", "window_information", "window_response",
           "fuse", "CHANGE_CHI2", "CONSISTENT", "FD_STEP", "RATIO"]



def _window(lt, y, u):
    """The kernels' arguments: contiguous float arrays."""
    return (np.ascontiguousarray(lt, float), np.ascontiguousarray(y, float),
            np.ascontiguousarray(u, float))


def window_response(lt, u, dt):
    """(forced response (L, 2) from zero state, observability (2L, 4)) of
    ln-parameters `lt` to the forces `u` (`_mimo_fit.responses`)."""
    lt, _, u = _window(lt, np.zeros((1, 2)), u)
    _, e, V, Vi, W = eigen_zoh(np.exp(lt), float(dt))
    return responses(e, V, Vi, W, u)


def oe_window_residual(lt, y, u, dt: float):
    """Residual of one window with the initial state eliminated (flattened,
    both outputs), for ln-parameters `lt` (order `TWOMASS_PARAMETERS`)."""
    return window_residual(*_window(lt, y, u), float(dt), False)


def oe_window_fit(lt0, y, u, dt: float, *, iters: int = 20, tol: float = 1e-12):
    """Least-squares fit of one window from `lt0` (`oe_window_update`
    without a prior); returns (ln-parameters, residual RMS)."""
    lt, rms, _, _ = oe_window_update(lt0, y, u, dt, iters=iters, tol=tol)
    return lt, rms


def twomass_start(t, u, y, L: int = 300) -> dict:
    """A start for `estimate_twomass_oe` from the record itself: the ARX
    estimate (`rtcontrol.estimators.mimo_arx.estimate_twomass`) of its first
    window after a low-pass of both u and y.

    The same linear filter on input and output leaves the difference
    equation exact, and takes the sensor noise above the modes out of the
    ARX's regressors (at 60 dB the unfiltered first window is off by
    factors; filtered, within a few percent on m and c, tens on d, which the
    output error corrects): a 4th-order Butterworth at 4 times the record's
    dominant frequency (the periodogram's peak of y), at most 0.9 Nyquist.

    Returns
    -------
    dict
        ``m1 ... d2``.

    Raises
    ------
    ValueError
        If the filtered first window gives a parameter that is not positive.
    """
    import scipy.signal

    from .mimo_arx import check_twomass_record, estimate_twomass

    t, u, y, dt = check_twomass_record(t, u, y, L)
    spectrum = np.abs(np.fft.rfft(y - y.mean(axis=0), axis=0)).sum(axis=1)
    omega = 2 * np.pi * np.fft.rfftfreq(y.shape[0], dt)
    peak = omega[1 + int(np.argmax(spectrum[1:]))]
    b, a = scipy.signal.butter(4, min(4.0 * peak * dt / np.pi, 0.9))
    uf = scipy.signal.lfilter(b, a, u, axis=0)
    yf = scipy.signal.lfilter(b, a, y, axis=0)
    first = estimate_twomass(t[:L], uf[:L], yf[:L], L=L)
    start = {p: float(first[f"{p}_hat"][-1]) for p in TWOMASS_PARAMETERS}
    bad = [p for p, v in start.items() if not v > 0]
    if bad:
        raise ValueError(f"the first window (L = {L} samples) gives no start for the output "
                         f"error: {', '.join(f'{p}={start[p]:.3g}' for p in bad)}; give a "
                         "longer window (--set L=N) or a richer input")
    return start


def estimate_twomass_oe(t, u, y, *, nominal: dict, L: int = 300, every: int = 25,
                        iters: int = 20) -> dict:
    """Sliding-window output-error estimates of the two-mass parameters.

    Parameters
    ----------
    t, u, y
        As `rtcontrol.estimators.mimo_arx.estimate_twomass`.
    nominal : dict
        Start of the first fit (``m1 ... d2``); later fits start from the
        previous window's.
    L, every, iters : int
        Window, estimate interval (the others hold), Gauss-Newton steps.

    Returns
    -------
    dict
        ``t``, the ``*_hat`` columns (NaN before the first full window) and
        ``rms`` (each fit's residual RMS).
    """
    from .mimo_arx import check_twomass_record, sliding_fits

    t, u, y, dt = check_twomass_record(t, u, y, L)
    every = check_integer("every", every, 1)
    iters = check_integer("iters", iters, 1)
    missing = [p for p in TWOMASS_PARAMETERS if p not in nominal]
    if missing:
        raise ValueError(f"nominal must give {', '.join(TWOMASS_PARAMETERS)}; "
                         f"missing {', '.join(missing)}")
    lt = np.log([check_positive(f"nominal {p}", nominal[p]) for p in TWOMASS_PARAMETERS])
    out = {f"{p}_hat": np.full(t.size, np.nan) for p in TWOMASS_PARAMETERS}
    out["rms"] = np.full(t.size, np.nan)
    start = [lt]  # warm start: each window from the previous fit

    def fit(yw, uw):
        start[0], rms = oe_window_fit(start[0], yw, uw, dt, iters=iters)
        return {**{f"{p}_hat": v for p, v in zip(TWOMASS_PARAMETERS, np.exp(start[0]))},
                "rms": rms}

    sliding_fits(out, y, u, L, every, fit)
    out["t"] = t
    return out


def oe_window_jacobian(lt, y, u, dt: float):
    """(residual, Jacobian d residual / d ln-parameters) of one window, the
    Jacobian by forward differences of `FD_STEP`."""
    return window_jacobian(*_window(lt, y, u), float(dt), False)


def modal_quantities(lt) -> np.ndarray:
    """(omega_1, omega_2, zeta_1, zeta_2) of ln-parameters `lt`, lowest mode
    first (`rtcontrol.mimo.modal_analysis` without the shapes), or NaN where a
    mode does not oscillate."""
    return _modal_quantities(np.exp(np.asarray(lt, float)))


def standard_errors(lt, info) -> np.ndarray:
    """Relative standard errors of (omega_1, omega_2, zeta_1, zeta_2, the
    seven parameters) from the Fisher information `info` of the
    ln-parameters.

    A window fit's information under white sensor noise of standard
    deviation sigma is J^T J / sigma**2 (the initial state already projected
    out of the residual, so J is the profile's Jacobian); a quantity
    q(theta) has the relative variance g^T info^-1 g with g = d ln q /
    d ln theta (central differences of `modal_quantities`). A direction the
    data do not see (a mode the forces leave unexcited) has a vanishing
    eigenvalue and gives the quantities that depend on it an unbounded
    error (inf).
    """
    return _standard_errors(np.ascontiguousarray(lt, float),
                            np.ascontiguousarray(info, float))


def window_information(J, sigma: float, width: float, share: float = 1.0):
    """Fisher information a window fit adds to the estimate.

    J^T J / sigma**2 in the directions one window determines better than
    `width` (relative), none in the others: per singular value s of J the
    weight (s / sigma)**2 * s**2 / (s**2 + (sigma / width)**2), the share of
    the window's information that `oe_window_update`'s prior of that width
    lets into the fit. Without this restriction, directions no window
    identifies (the other mode's parameters while one mode is excited) would
    gain information window by window while their values never move.
    `share`: the window's weight (N_exc / L for windows that overlap).
    """
    return _window_information(np.ascontiguousarray(J, float), float(sigma), float(width),
                               float(share))


def oe_window_update(lt0, y, u, dt: float, *, iters: int = 20, rcond: float = 1e-5,
                     width: float = 0.05, noise: float | None = None,
                     max_step: float = 0.3, tol: float = 1e-9):
    """Fit one window from `lt0` (the loop's warm start): the maximum a
    posteriori estimate under a prior of relative width `width` around
    `lt0`.

    Minimises |r(lt)|**2 + lam |lt - lt0|**2 with lam = (noise / width)**2
    (`noise`: the sensor's standard deviation per sample; None: no prior,
    the least-squares fit), by Levenberg-Marquardt (`_mimo_fit.window_update`).
    A direction one window determines worse than `width` (s < noise / width)
    stays near `lt0` instead of taking up the noise: how one excited mode
    leaves the other's parameters alone. Noise-free windows (noise -> 0) are
    fitted exactly.

    Returns
    -------
    lt, rms, J, cond
        The ln-parameters, the residual RMS (data only), the Jacobian at
        `lt` and the condition number of that Jacobian (its singular
        values' ratio).
    """
    lt, rms, J, cond = window_update(
        *_window(lt0, y, u), float(dt), int(iters), float(rcond), float(width),
        -1.0 if noise is None else float(noise), float(max_step), float(tol), False)
    return lt, float(rms), J, float(cond)


#: The estimator block's outputs: its estimate of the seven parameters
#: (``<p>_est``, the window fits fused since the last detected change), the
#: estimate's modal quantities (``<q>_hat``), those of the latest window fit
#: alone (``<q>_win``), the
#: relative standard errors of the estimate (`standard_errors`) at the
#: windows' own noise (``<q>_se``) and at no less than `sigma_ref`
#: (``<q>_se_ref``: what a sensor of that noise would identify), and of the
#: latest window: its Jacobian's condition number, residual RMS, whether a
#: fit exists yet, whether it restarted the memory (a change) and whether it
#: is consistent (its RMS within `CONSISTENT` of the noise: a window across a
#: parameter step is a misfit, whatever its standard errors say).
MODAL = ("w1", "w2", "zeta1", "zeta2")
OE_MIMO_OUTPUTS = ([f"{p}_est" for p in TWOMASS_PARAMETERS]
                   + [f"{q}_hat" for q in MODAL] + [f"{q}_win" for q in MODAL]
                   + [f"{q}_se" for q in (*MODAL, *TWOMASS_PARAMETERS)]
                   + [f"{q}_se_ref" for q in (*MODAL, *TWOMASS_PARAMETERS)]
                   + ["cond", "rms", "fitted", "reset", "consistent"])

def fuse(lt_est, info_est, lt_fit, info_fit):
    """Information-weighted combination of the estimate and a new window
    fit, both ln-parameters with their Fisher information: the least-squares
    estimate of constant parameters from both. Directions neither sees keep
    the estimate's values (a tiny ridge toward it): else the warm-started
    fits, each free to move there by the prior's width, would walk them
    away window by window."""
    c = np.ascontiguousarray
    return _fuse(c(lt_est, float), c(info_est, float), c(lt_fit, float), c(info_fit, float))


@dataclass(frozen=True)
class MimoOESettings:
    """Settings of the two-mass loop's estimator block and its state layout.

    Parameters
    ----------
    dt : float
    nominal : tuple of 7 float
        Parameters the first fit starts from (order `TWOMASS_PARAMETERS`).
    L, N_exc : int
        Window and fit interval in samples (a fit every N_exc samples once
        L are recorded, right after the controller's update).
    iters : int
        Most Levenberg-Marquardt steps per fit (`oe_window_update`).
    sigma_ref : float
        Sensor noise in m the standard errors assume where the residual is
        smaller (noise-free data): identifiability is judged at this level.
    width : float
        Prior width of a window fit around the estimate, relative, at the
        window's noise (`oe_window_update`).
    offset : int
        1: each window fit eliminates a constant sensor offset per channel
        with the initial state (`rtcontrol.estimators._mimo_fit.window_residual`).

    Notes
    -----
    Every fit runs `oe_window_update` from the estimate (its prior scaled by
    the noise estimate: the smallest recent fit RMS; `sigma_ref` before the
    first). A fit whose RMS is above `CONSISTENT` times the noise estimate
    is a misfit, a window across a parameter step, and so is one outside a
    factor `RATIO` of the nominal or without two resolved oscillating
    modes: the estimate stays. Else it either fuses the fit into
    the estimate (`fuse`; each window's information weighted N_exc / L,
    since consecutive windows share all but N_exc samples, and by the
    window's own noise, its residual RMS) or, where the estimate explains
    the window worse than the fit by more than `CHANGE_CHI2` noise variances
    (a parameter step), restarts the estimate from the fit.
    The standard errors ``_se_ref`` come from a
    second sum of the same informations (the same directions) with the
    noise floored at `sigma_ref`. So the estimate's memory reaches back to
    the last change instead of one window: in steady state at 60 dB the
    damping ratios of a single window are 6-80 % uncertain (the resonant
    forces leave the modal masses weakly identified), the fused ones about
    1 % (docs/two-mass.md).

    State: the window of (u1, u2, y1, y2), oldest first (4 L numbers), the
    sample count, the samples since the last fit, the estimate's
    information and the one at `sigma_ref` (7 x 7 each), the noise
    estimate and the outputs (`OE_MIMO_OUTPUTS`).
    """

    dt: float
    nominal: tuple
    L: int
    N_exc: int
    iters: int = 20
    sigma_ref: float = 2e-5
    width: float = 0.05
    offset: int = 0

    def __post_init__(self):
        check_positive("dt", self.dt)
        check_positive("width", self.width)
        check_integer("L", self.L, 20)
        check_integer("N_exc", self.N_exc, 1)
        check_integer("iters", self.iters, 1)
        check_positive("sigma_ref", self.sigma_ref)
        if len(self.nominal) != len(TWOMASS_PARAMETERS):
            raise ValueError(f"nominal must give {len(TWOMASS_PARAMETERS)} values "
                             f"({', '.join(TWOMASS_PARAMETERS)}); got {len(self.nominal)}")
        for p, v in zip(TWOMASS_PARAMETERS, self.nominal):
            check_positive(f"nominal {p}", v)

    @classmethod
    def from_scenario(cls, s) -> "MimoOESettings":
        """The settings a `TwoMassScenario` gives the estimator."""
        return cls(s.dt, tuple(float(getattr(s, p)) for p in TWOMASS_PARAMETERS),
                   s.L, s.N_exc, s.iters, s.sigma_ref, s.width, int(s.offset))

    #: State slots a checkpoint may hold as NaN (a lost sample in the window,
    #: a window fit's modal quantities or a standard error where a mode does
    #: not oscillate) and
    #: as inf (a standard error no data bound yet, the condition number
    #: before the first fit): `rtcontrol.loops.checkpoint.check_states`.
    lost_slots = ("y1", "y2") + tuple(n for n in OE_MIMO_OUTPUTS
                                      if n.endswith(("_win", "_se", "_se_ref")))
    inf_slots = tuple(n for n in OE_MIMO_OUTPUTS if n.endswith(("_se", "_se_ref"))) + ("cond",)

    @property
    def n_window(self) -> int:
        return 4 * self.L

    def state_labels(self) -> list:
        w = [f"{s}[{k}]" for k in range(self.L) for s in ("u1", "u2", "y1", "y2")]
        info = [f"{m}[{i},{j}]" for m in ("info", "info_ref")
                for i in range(7) for j in range(7)]
        return w + ["n", "count"] + info + ["noise"] + OE_MIMO_OUTPUTS

    @property
    def n_memory(self) -> int:
        """Where the outputs start in the state."""
        return self.n_window + 2 + 98 + 1

    def input_labels(self) -> list:
        return ["u1", "u2", "y1", "y2"]

    def output_labels(self) -> list:
        return list(OE_MIMO_OUTPUTS)

    def initial_state(self, scenario=None) -> np.ndarray:
        x = np.zeros(self.n_memory + len(OE_MIMO_OUTPUTS))
        out = x[self.n_memory:]
        out[:7] = self.nominal
        out[7:11] = out[11:15] = modal_quantities(np.log(self.nominal))
        out[15:37] = np.inf
        out[37] = np.inf  # cond
        return x

    def args(self) -> MimoOEPlan:
        """The settings `mimo_oe_update` reads."""
        return MimoOEPlan(float(self.dt), np.log(np.array(self.nominal, float)), int(self.L),
                          int(self.N_exc), int(self.iters), float(self.sigma_ref),
                          float(self.width), bool(self.offset))

    def update(self, x, u1, u2, y1, y2) -> np.ndarray:
        """One sample: record (u, y), fit the window every N_exc samples
        (`rtcontrol.estimators._mimo_fit.mimo_oe_update`)."""
        x = np.array(x, float)
        mimo_oe_update(x, float(u1), float(u2), float(y1), float(y2), self._plan)
        return x

    @property
    def _plan(self) -> MimoOEPlan:
        plan = self.__dict__.get("_plan_cache")
        if plan is None:
            plan = self.args()
            object.__setattr__(self, "_plan_cache", plan)
        return plan

    def block(self, name: str = "estimator"):
        import control as ct

        W = self.n_memory

        def updfcn(t, x, u, params):
            return self.update(x, *u)

        def outfcn(t, x, u, params):
            out = np.asarray(x[W:], float)
            return np.where(np.isfinite(out), out, WIRE_INF)  # no inf on the wires

        block = ct.nlsys(updfcn, outfcn, inputs=self.input_labels(),
                         outputs=self.output_labels(), states=self.state_labels(),
                         dt=self.dt, name=name)
        return declare_initial_state(block, self.initial_state)
