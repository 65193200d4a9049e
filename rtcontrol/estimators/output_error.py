"""Windowed output-error estimator of the linear oscillator (noise-robust).

Why (measured, docs/linear.md, "Noise robustness"): the paper's ARX equation (4a) is
a second difference of a signal sampled ~100x faster than it oscillates,
so sensor noise of 1e-9 of the amplitude already breaks it; the
modulating-function rows of (1) cancel two large terms (m x'' and c x, Q
times the damping term) and leak their noise into d. The statistically
efficient fit under white sensor noise is the *output error*: find the
parameters whose exact ZOH response explains the window of sensed
positions::

    min over (m, d, c), s_0   sum_j (y_j - x_j(m, d, c, s_0, u))**2

over the last L samples, x_{j+1} = Phi x_j + Gamma u_j (the exact map of
`rtcontrol.sampling.oscillator_zoh`, eq. (5)), with the window's initial
state s_0 (and optionally a sensor offset) eliminated linearly (variable
projection). The parameters are (ln m, ln d, ln c): positive by
construction, relative steps.

One damped Gauss-Newton (Levenberg-Marquardt) step per sample, started
from the previous sample's estimate, tracks the minimum as the window
slides. The damping ``mu`` acts in the column-scaled system: directions
whose scaled singular value is far below sqrt(mu) keep their previous value.
That is how Section 5.1's limit shows here: in steady state at one
frequency the data give d and c - m Omega**2 (so omega_0 and d), not m and
c separately; that direction is held at its last identified value, and
`cond` (condition number of the scaled Jacobian) says how well it is
identified. m and c stay consistent with omega_0 = sqrt(c/m).

Trust: an estimate is flagged valid only if it explains the newest window
to the noise floor, ``rms <= (1 + kappa) sigma_hat``; sigma_hat follows the
fit residual down at once and up slowly (time constant L samples), so a
window straddling a parameter step (no single model fits it) is flagged
and held by the safety logic. Iterates are kept inside a box of a factor
`ratio` around the nominal parameters (no escape to d -> 0, where the
log-parametrised problem goes flat).

Re-acquisition (`_track`): a run of valid fits that breaks means a jump
within the last few samples. Gauss-Newton from the old values on a window
that holds 1.5 periods converges to a wrong minimum once omega_0 moved by
more than ~15 %, so the fit restarts on the post-jump samples alone, from
a global start point (`restart` in `_oe_fit`: the ARX fit of that short window,
exact on noise-free data; a grid of omega_0 with the mass eliminated; the
anchor), and lets that window grow back to L. The start of a run is a
re-acquisition too (first fit after n_min = L/5 samples).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .._jit import HAVE_NUMBA, jit, jit_inline
from .._validation import check_integer, check_positive, check_record, check_sequence
from ._fading import fading_mean_update
from ._se import bounded_se, read_se
from ._oe_fit import (
    FitStep,
    fit_work,
    gauss_newton,
    residual,
    restart,
    restart_due,
    window_count,
    window_offset,
    window_power,
)

__all__ = [
    "MC_COND",
    "OE_OUTPUTS",
    "OEPlan",
    "OESettings",
    "mc_identified",
    "estimate_output_error",
    "oe_block",
    "oe_estimator",
    "oe_residual",
    "oe_step",
    "oe_update",
]

OE_OUTPUTS = ["m_hat", "d_hat", "c_hat", "cond", "valid", "m_se", "d_se", "c_se",
              "w0_se", "offset_hat", "offset_se"]

#: `cond` above which m and c are not separately identified, only omega_0 and
#: d (Section 5.1): in steady resonance the scaled Jacobian's condition
#: number is ~1e4, with the identifiability tone ~1e3 (docs/linear.md, "Noise
#: robustness").
MC_COND = 3e3

#: Re-acquisition after a failed fit (a parameter jump): a fit on the post-jump
#: samples only is accepted once its standard errors of omega_0 and d are below
#: these (a fifth of the 1 % / 5 % settling bands: the reported estimate
#: is then inside the band with a margin of 5 standard errors). Noise-free
#: data pass at once.
SE_W0_MAX, SE_D_MAX = 2e-3, 1e-2

#: A valid run broken by a window RMS above JUMP_RMS times the noise floor is
#: a jump (re-acquisition); a smaller misfit (noise, a small change) is
#: tracked on the full window. Under white noise a full window's RMS exceeds
#: 3 sigma with probability ~0 (chi-square with ~145 dof).
JUMP_RMS = 3.0

#: The restart's grid of omega_0: [omega_0 / span, omega_0 * span] at ratio
#: steps exp(spacing).
RESTART_SPAN, RESTART_SPACING = 3.0, 0.05

#: Forward-difference step of the Jacobian (ln units) and largest change of an
#: ln-parameter per Gauss-Newton step.
FD_STEP, MAX_STEP = 1e-6, 0.2

#: A noise floor below this share of the window's power is noise-free data.
NOISE_FREE = 1e-12

#: Samples between two updates of the slow offset estimate, per window sample
#: of L: every L / 4 samples (its memory is one longest window, Lb samples).
OFFSET_EVERY = 0.25

N_MEMORY = 13  # iterate (3), anchor (3), sigma2, failed, anchored, streak, n_win,
#                offset, its information
N_OUT = len(OE_OUTPUTS)


class OEPlan(NamedTuple):
    """What `oe_update` needs (`OESettings.args`): the window L, the longest
    window Lb, the samples n_min before a first fit, ln of the nominal
    (m, d, c), the damping mu per unit noise-to-signal ratio, the trust
    test's (1 + kappa)**2, and the fit's model and box (`FitStep`)."""

    L: int
    Lb: int
    n_min: int
    lt_nom: np.ndarray
    mu: float
    tol2: float
    step: FitStep
    known: FitStep
    n_offset: int
    corrected: bool


@jit
def memory_size(Lb: int) -> int:
    """The tracker's memory: `N_MEMORY`, the iterate's noise sensitivity over
    the window (3 x Lb), the covariance of the samples gone (3 x 3) and the
    iterate's error covariance (3 x 3)."""
    return N_MEMORY + 3 * Lb + 18


def mc_identified(cond) -> np.ndarray:
    """True where the estimator's `cond` says m and c are separately identified."""
    cond = np.asarray(cond, float)
    return np.isfinite(cond) & (cond > 0) & (cond <= MC_COND)


def run_note(result) -> str:
    """What a run's summary says about this estimator: the share of samples
    in which m and c are separately identified (`mc_identified`)."""
    share = 100 * np.mean(mc_identified(result["cond"]))
    return (f"m and c separately identified (cond <= {MC_COND:g}) in {share:.1f} % of "
            "samples; elsewhere only omega_0 = sqrt(c/m) and d are (Section 5.1; "
            "--set aux=tone adds a tone that identifies them)")


@dataclass(frozen=True)
class OESettings:
    """Settings of the output-error estimator and its state layout.

    Parameters
    ----------
    dt : float
        Sample time in s.
    nominal : sequence of 3 float
        (m, d, c) the first iteration starts from, and the centre of the box
        of iterates.
    L : int
        Window length in samples (>= 10): the window after a jump grows back
        to L before tracking resumes.
    L_max : int, optional
        Longest window (>= L; default 2 L): while the fit stays valid the
        window keeps growing up to L_max (a jump restarts it).
    mu : float
        Damping per unit noise-to-signal power ratio (see `oe_estimator`).
    kappa : float
        Trust test: valid if the fit RMS <= (1 + kappa) x the noise floor.
    ratio : float
        Iterates stay within a factor `ratio` (> 1) of `nominal`.
    offset : bool
        Also estimate a constant sensor offset (see Notes).
    corrected : bool, optional
        The y the block reads is already less its ``offset_hat`` (the loop's
        gate subtracts it); otherwise the block subtracts it itself.

    Notes
    -----
    State of the block (`state_size` numbers): the windows of y and u
    (`window` samples each, oldest first, zeros before the first sample),
    the sample count, the tracker's memory (`N_MEMORY`: iterate, anchor,
    noise floor, mode, flags, window length, offset) and the outputs
    `OE_OUTPUTS`.

    The sensor offset (``offset``) lives on its own, slower time scale: every
    ``L / 4`` samples the least-squares constant of a trusted full window
    (at its fitted parameters, `window_offset`; Section 5.1's p0) enters a
    fading average over one longest window, ``offset_hat``, which the loop
    subtracts from y before gate, observer, safety logic and estimator (its
    window is re-centred with it), and every fit takes it as known. Until
    the first offset is known each window eliminates a constant of its own;
    at the first a global start on the window follows (with noise, a free
    constant over the start's short windows also takes some of the force's
    shape: under a force limit d landed 150 % off), and a free constant in
    the short windows after a jump would correlate with the slow part of a
    fraction of a period and delay the re-acquisition several-fold
    (docs/faults.md, "Faults"). ``offset_se`` is the standard error of one
    longest window's offset. A drifting offset it follows 1.5 Lb samples
    late (a window's constant is the offset at its middle; the average
    remembers one window more).
    """

    dt: float
    nominal: tuple
    L: int
    L_max: int | None
    mu: float
    kappa: float
    ratio: float
    offset: bool
    corrected: bool = False

    def __post_init__(self):
        set_ = object.__setattr__
        set_(self, "dt", check_positive("dt", self.dt))
        set_(self, "L", check_integer("L", self.L, 10))
        set_(self, "nominal", tuple(
            check_positive(f"{k}_nom", v)
            for k, v in zip("mdc", check_sequence("nominal", self.nominal, "mdc"))))
        if self.L_max is not None:
            set_(self, "L_max", check_integer("L_max", self.L_max, self.L))
        set_(self, "mu", check_positive("mu", self.mu))
        set_(self, "kappa", check_positive("kappa", self.kappa))
        if not float(self.ratio) > 1:
            raise ValueError(f"ratio must be > 1; got ratio={self.ratio!r}")
        set_(self, "ratio", float(self.ratio))
        set_(self, "offset", bool(self.offset))
        set_(self, "corrected", bool(self.corrected))

    #: State slots that hold the sensed position's window: NaN there marks a
    #: lost sample (`rtcontrol.loops.checkpoint`), anywhere else no number is.
    lost_slots = ("y_win",)

    @classmethod
    def from_scenario(cls, s) -> "OESettings":
        """The settings a `LinearScenario` gives the estimator."""
        nom = s.nominal
        return cls(dt=s.dt, nominal=(nom["m"], nom["d"], nom["c"]), L=s.L,
                   L_max=s.L_max, mu=s.mu, kappa=s.kappa, ratio=s.trust_ratio,
                   offset=bool(s.offset))

    @property
    def window(self) -> int:
        """Samples held per signal: L_max, or 2 L."""
        return 2 * self.L if self.L_max is None else self.L_max

    @property
    def n_min(self) -> int:
        """Samples after a jump (or the start) before the first fit: L / 5."""
        return max(10, self.L // 5)

    @property
    def state_size(self) -> int:
        return 2 * self.window + 1 + memory_size(self.window) + len(OE_OUTPUTS)

    @property
    def outputs(self) -> slice:
        """State slice of the outputs `OE_OUTPUTS`."""
        i = 2 * self.window + 1 + memory_size(self.window)
        return slice(i, i + len(OE_OUTPUTS))

    @property
    def memory(self) -> slice:
        i = 2 * self.window + 1
        return slice(i, i + memory_size(self.window))

    def state_labels(self) -> list:
        Lb = self.window
        return ([f"y_win[{j}]" for j in range(Lb)] + [f"u_win[{j}]" for j in range(Lb)]
                + ["count", "ln_m", "ln_d", "ln_c", "ln_m_ok", "ln_d_ok", "ln_c_ok",
                   "sigma2", "failed", "anchored", "streak", "n_win", "offset",
                   "offset_info"]
                + [f"H[{a}][{j}]" for a in range(3) for j in range(Lb)]
                + [f"gone[{a}][{b}]" for a in range(3) for b in range(3)]
                + [f"cov[{a}][{b}]" for a in range(3) for b in range(3)]
                + list(OE_OUTPUTS))

    def input_labels(self) -> list:
        """The sensed y and the force u."""
        return ["y", "u"]

    def output_labels(self) -> list:
        return list(OE_OUTPUTS)

    def initial_state(self, scenario=None) -> np.ndarray:
        """Empty windows, no estimate yet."""
        return np.zeros(self.state_size)

    def block(self, name: str = "estimator"):
        return oe_block(self, name=name)

    def args(self) -> tuple:
        """Arguments of `oe_update` after (x, y, u): its `OEPlan`."""
        lt_nom = np.log(np.asarray(self.nominal, float))
        w = math.log(self.ratio)
        step = FitStep(float(self.dt), self.offset, lt_nom - w, lt_nom + w, FD_STEP,
                       MAX_STEP)
        known = step._replace(offset=False)
        return (OEPlan(int(self.L), int(self.window), int(self.n_min), lt_nom,
                       float(self.mu), float((1 + self.kappa) ** 2), step, known,
                       max(1, int(OFFSET_EVERY * self.L)), self.corrected),)


# -- the tracker: one update per sample -----------------------------------------

@jit
def _fit(lt, y, u, n0, n, sigma2, anchored, mu, step, w, full_map):
    """One Gauss-Newton step on the window, with the convergence test; its
    noise maps into ``w.maps`` (`noise_maps`; ``unbounded``: a direction the
    window does not identify at all). `step`, `w`: see `gauss_newton`.

    The damping scales with the noise-to-signal power ratio: noise-free data
    identify every direction, noisy data only the strong ones. Converged:
    the step is below 1 % or within the noise of the estimate (3 standard
    errors of omega_0 and d).
    """
    power = window_power(y, n0, n)
    damping = 1e-14
    if anchored and 0 < power < math.inf:
        damping = max(mu * sigma2 / power, 1e-14)
    new, rms, cond, se, V, s, scale = gauss_newton(lt, y, u, n0, n, damping, step, w)
    unbounded = noise_maps(w.Js, V, s, scale, damping, n0, n, w.maps, full_map)
    n0_noise = n1_noise = 0.0
    if sigma2 > 0:
        n0_noise = 3 * math.sqrt(sigma2) * se[0]
        n1_noise = 3 * math.sqrt(sigma2) * se[1]
    moved = max(abs(0.5 * ((new[2] - lt[2]) - (new[0] - lt[0]))) - n0_noise,
                abs(new[1] - lt[1]) - n1_noise)
    converged = (math.isfinite(rms) and math.isfinite(new[0] + new[1] + new[2])
                 and moved <= 1e-2
                 and 2 * window_count(y, n0, n) >= n)  # at most half the window lost
    return (new, rms, (cond if math.isfinite(cond) else 0.0), se, converged, power,
            unbounded)


def _filter_factors(s, mu):
    """1 / (s**2 + mu) and 1 / s**2 (0 where s = 0) per singular direction,
    and whether a direction is not identified at all (s = 0)."""
    damp, full = np.zeros(3), np.zeros(3)
    unbounded = False
    for j in range(3):
        s2 = s[j] * s[j]
        if s2 + mu > 0:
            damp[j] = 1.0 / (s2 + mu)
        if s2 > 0:
            full[j] = 1.0 / s2
        else:
            unbounded = True
    return damp, full, unbounded


_filter_factors_jit = jit(_filter_factors)


@jit
def noise_maps_loops(Js, V, s, scale, mu, n0, n, maps, full_map):
    """How one damped Gauss-Newton step moves the iterate's error (loops).

    Linearised, the step maps the error e of (ln m, ln d, ln c) and the
    window's noise w to ``M e - P w``: M = I - P J = diag(1/scale) V
    diag(mu / (s**2 + mu)) V^T diag(scale), P = diag(1/scale) V diag(1 /
    (s**2 + mu)) V^T Js^T (Js the scaled Jacobian, = U diag(s) V^T; the
    sign of P w is that of the residual y - model and cancels in every
    covariance). Writes ``maps[0]`` = M (3 x 3, in its first columns),
    ``maps[1]`` = P and, with `full_map`, ``maps[2]`` = the undamped
    pseudo-inverse (mu = 0; zero along a direction with s = 0) over the
    window's columns ``n0:n0+n`` (3 x Lb, zero before). Returns True if a
    direction has s = 0 (not identified: `_track` then reports no bound).
    """
    damp, full, unbounded = _filter_factors_jit(s, mu)
    Ad = np.empty((3, 3))  # diag(1/scale) V diag(damp)
    Af = np.empty((3, 3))
    for a in range(3):
        for j in range(3):
            Ad[a, j] = V[a, j] * damp[j] / scale[a]
            Af[a, j] = V[a, j] * full[j] / scale[a]
    for a in range(3):
        for b in range(3):
            acc = 0.0
            for j in range(3):
                acc += Ad[a, j] * mu * V[b, j]
            maps[0, a, b] = acc * scale[b]
        for c in range(n0):
            maps[1, a, c] = 0.0
            maps[2, a, c] = 0.0
    for i in range(n):
        p0 = Js[i, 0] * V[0, 0] + Js[i, 1] * V[1, 0] + Js[i, 2] * V[2, 0]
        p1 = Js[i, 0] * V[0, 1] + Js[i, 1] * V[1, 1] + Js[i, 2] * V[2, 1]
        p2 = Js[i, 0] * V[0, 2] + Js[i, 1] * V[1, 2] + Js[i, 2] * V[2, 2]
        for a in range(3):
            maps[1, a, n0 + i] = Ad[a, 0] * p0 + Ad[a, 1] * p1 + Ad[a, 2] * p2
        if full_map:
            for a in range(3):
                maps[2, a, n0 + i] = Af[a, 0] * p0 + Af[a, 1] * p1 + Af[a, 2] * p2
    return unbounded


def noise_maps_numpy(Js, V, s, scale, mu, n0, n, maps, full_map):
    """`noise_maps_loops` by matrix products (``maps[2]`` always)."""
    damp, full, unbounded = _filter_factors(s, mu)
    maps[:] = 0.0
    Vs = V / scale[:, None]  # diag(1/scale) V
    maps[0, :, 0:3] = (Vs * (mu * damp)) @ (V.T * scale)
    VtJ = V.T @ Js[:n].T
    maps[1, :, n0:n0 + n] = (Vs * damp) @ VtJ
    maps[2, :, n0:n0 + n] = (Vs * full) @ VtJ
    return unbounded


@jit_inline
def _add_outer(C, h0, h1, h2):
    """C += h h^T (upper triangle)."""
    C[0, 0] += h0 * h0
    C[0, 1] += h0 * h1
    C[0, 2] += h0 * h2
    C[1, 1] += h1 * h1
    C[1, 2] += h1 * h2
    C[2, 2] += h2 * h2


@jit
def advance_loops(H, gone, maps, tracking):
    """The tracker's noise sensitivity after one sample, in place (loops), and
    its covariance.

    ``H`` (3 x Lb) holds the iterate's error weights on the window's noise
    samples, ``gone`` (3 x 3) the covariance from samples that left the
    window. Tracking: the window moves on by one sample (the oldest column
    into ``gone``), then the step's maps, H <- M H + P, gone <- M gone M^T;
    otherwise (a fresh start: the start point taken as the window's own
    fit) H <- the undamped pseudo-inverse, gone <- 0. Returns H H^T + gone,
    the error covariance of the next iterate per unit noise variance (a
    window move leaves it unchanged).
    """
    Lb = H.shape[1]
    C = np.zeros((3, 3))
    if not tracking:
        for c in range(Lb):
            h0, h1, h2 = maps[2, 0, c], maps[2, 1, c], maps[2, 2, c]
            H[0, c], H[1, c], H[2, c] = h0, h1, h2
            _add_outer(C, h0, h1, h2)
        for a in range(3):
            for b in range(3):
                gone[a, b] = 0.0
    else:
        for a in range(3):
            for b in range(3):
                gone[a, b] += H[a, 0] * H[b, 0]
        M = maps[0, :, 0:3].copy()
        for c in range(Lb):
            if c + 1 < Lb:
                g0, g1, g2 = H[0, c + 1], H[1, c + 1], H[2, c + 1]
            else:
                g0 = g1 = g2 = 0.0
            h0 = M[0, 0] * g0 + M[0, 1] * g1 + M[0, 2] * g2 + maps[1, 0, c]
            h1 = M[1, 0] * g0 + M[1, 1] * g1 + M[1, 2] * g2 + maps[1, 1, c]
            h2 = M[2, 0] * g0 + M[2, 1] * g1 + M[2, 2] * g2 + maps[1, 2, c]
            H[0, c], H[1, c], H[2, c] = h0, h1, h2
            _add_outer(C, h0, h1, h2)
        G = np.zeros((3, 3))
        for a in range(3):
            for b in range(3):
                for k in range(3):
                    G[a, b] += M[a, k] * gone[k, b]
        for a in range(3):
            for b in range(3):
                acc = 0.0
                for k in range(3):
                    acc += G[a, k] * M[b, k]
                gone[a, b] = acc
    C[1, 0], C[2, 0], C[2, 1] = C[0, 1], C[0, 2], C[1, 2]
    for a in range(3):
        for b in range(3):
            C[a, b] += gone[a, b]
    return C


def advance_numpy(H, gone, maps, tracking):
    """`advance_loops` by matrix products."""
    if not tracking:
        H[:] = maps[2]
        gone[:] = 0.0
    else:
        gone += np.outer(H[:, 0], H[:, 0])
        H[:, :-1] = H[:, 1:]
        H[:, -1] = 0.0
        M = maps[0, :, 0:3]
        H[:] = M @ H + maps[1]
        gone[:] = M @ gone @ M.T
    return H @ H.T + gone


if HAVE_NUMBA:  # pragma: no cover - depends on the environment
    noise_maps, advance = noise_maps_loops, advance_loops
else:
    noise_maps, advance = noise_maps_numpy, advance_numpy


@jit
def _bounded(C, unbounded):
    """`C`, or inf throughout where a direction is not identified at all."""
    if unbounded:
        return np.full((3, 3), math.inf)
    return C.copy()


@jit
def _shift_sensitivity(H, gone):
    """The window moves by one sample: the oldest column of H leaves into
    ``gone``, a zero column enters."""
    Lb = H.shape[1]
    for a in range(3):
        for b in range(3):
            gone[a, b] += H[a, 0] * H[b, 0]
    for a in range(3):
        for c in range(Lb - 1):
            H[a, c] = H[a, c + 1]
        H[a, Lb - 1] = 0.0


@jit
def _fits(rms, sigma2, power, tol2):
    """To the noise floor, and explaining most of the signal: a window that does
    not excite the model (y = 0, noise alone) fits its floor."""
    r2 = rms * rms
    return r2 <= tol2 * sigma2 and 0 < power and r2 <= 0.25 * power


@jit
def _floor(sigma2, rms, power, anchored, L):
    """Noise floor: follows the residual down at once, up by at most a factor e
    per 5 L samples (a mismatch lasts about L samples)."""
    r2 = rms * rms
    if anchored or sigma2 > 0:
        r2 = min(r2, sigma2 * (1.0 + 1.0 / (5 * L)))
    return max(r2, 1e-18 * power)


@jit
def _write_outputs(out, lt, cond, valid, cov, sigma2):
    """(m, d, c, cond, valid, m_se, d_se, c_se, w0_se) at ``lt``: the standard
    errors from ``cov`` (covariance of the ln-parameters per unit noise
    variance) times the tracked noise floor, by the delta method (sd(p) =
    p sd(ln p)); `SE_UNBOUNDED` where not finite."""
    m, d, c = math.exp(lt[0]), math.exp(lt[1]), math.exp(lt[2])
    out[0], out[1], out[2], out[3], out[4] = m, d, c, cond, valid
    w0 = math.inf  # ln omega_0's, where m's and c's are bounded
    if math.isfinite(cov[0, 0] + cov[2, 2]):
        w0 = 0.25 * (cov[0, 0] + cov[2, 2] - 2.0 * cov[0, 2])
    out[5] = _se_of(m, cov[0, 0], sigma2)
    out[6] = _se_of(d, cov[1, 1], sigma2)
    out[7] = _se_of(c, cov[2, 2], sigma2)
    out[8] = _se_of(math.sqrt(c / m), w0, sigma2)


@jit
def _se_of(p, var, sigma2):
    """p sd(ln p) from the ln-variance per unit noise variance."""
    if not math.isfinite(var):
        return bounded_se(math.inf)
    return bounded_se(p * math.sqrt(max(var, 0.0) * sigma2))


@jit
def _track(mem, y, u, p, out):
    """The tracker's update on windows y, u (Lb samples; `p`: the `OEPlan`);
    writes the outputs.

    `mem` is the memory (`memory_size`: `N_MEMORY` numbers, then the
    iterate's noise sensitivity H (3 x Lb) and covariance of samples gone
    (3 x 3) and the error covariance C (3 x 3), `advance`); returns the next
    one. Modes by
    ``failed``: 0 tracking, one Gauss-Newton step per sample on the last
    ``n_win`` samples (growing from L to Lb while the fit stays valid);
    1 ... L-1 re-acquiring after the start or a jump (at most ``failed``
    samples ago): the fit runs on the post-jump samples only, from a global
    start point (`restart`) at n_min, 2 n_min, ... samples, and is valid once
    it fits to the noise floor with standard errors of omega_0 and d below
    `SE_W0_MAX`, `SE_D_MAX`; a false alarm (noise) ends when the anchor fits
    the full window again. >= L: lost, the full window with a global start
    every L samples.

    Standard errors: while tracking, those of the iterate through every
    damped step it took (`advance`; a held direction keeps the error it
    had when last identified, so m and c read large in steady resonance:
    Section 5.1); after a start, a restart or re-acquisition, the window's
    own (the undamped pseudo-inverse).
    """
    L, Lb, n_min, mu, tol2, step = p.L, p.Lb, p.n_min, p.mu, p.tol2, p.step
    w = fit_work(Lb)
    lt, lt_ok = mem[0:3].copy(), mem[3:6].copy()
    sigma2, failed, anchored = mem[6], int(mem[7]), mem[8] > 0
    streak0 = mem[9]
    streak, n_win = streak0, int(mem[10])
    nxt = mem.copy()
    ih = N_MEMORY
    H = nxt[ih:ih + 3 * Lb].reshape((3, Lb))
    gone = nxt[ih + 3 * Lb:ih + 3 * Lb + 9].reshape((3, 3))
    C = nxt[ih + 3 * Lb + 9:ih + 3 * Lb + 18].reshape((3, 3))  # of lt
    reacquiring = 0 < failed < L
    n = n_win if failed == 0 else L
    # every fit takes the slow offset as known once there is one; before, each
    # window eliminates a constant of its own
    short = p.known if step.offset and mem[12] > 0 else step
    if reacquiring:
        if anchored:
            _, rms, cond, se, _, power, free = _fit(lt_ok, y, u, Lb - L, L, sigma2,
                                                    True, mu, short, w, True)
            if _fits(rms, sigma2, power, tol2):
                nxt[0:3], nxt[3:6] = lt_ok, lt_ok
                nxt[6], nxt[7], nxt[8], nxt[9], nxt[10] = sigma2, 0, 1, streak + 1, L
                C[:, :] = advance(H, gone, w.maps, False)
                _write_outputs(out, lt_ok, cond, 1.0, _bounded(C, free), sigma2)
                return nxt
        n = failed
        if n < n_min:  # too few samples since the jump (or the start)
            nxt[0:3], nxt[3:6] = lt, lt_ok
            nxt[6], nxt[7], nxt[8], nxt[9], nxt[10] = (sigma2, failed + 1,
                                                       1.0 if anchored else 0.0, 0, L)
            out[:] = 0.0
            if anchored:  # the held values, not a fit of this window
                out[0:3] = np.exp(lt_ok)
            out[5:9] = bounded_se(math.inf)
            _shift_sensitivity(H, gone)  # no step: the iterate's error stays
            return nxt
    n0 = Lb - n
    fit_step = short
    if failed and restart_due(n if failed < L else failed, n_min, L):
        lt, _ = restart(lt, lt_ok, y, u, n0, n, fit_step, RESTART_SPAN, RESTART_SPACING,
                        w)
    tracking = failed == 0
    cov = C.copy()  # of lt, the iterate this sample reports
    new, rms, cond, se, ok, power, free = _fit(lt, y, u, n0, n, sigma2, anchored, mu,
                                               fit_step, w, not tracking)
    C[:, :] = advance(H, gone, w.maps, tracking)
    if not tracking:  # a start point, not the end of a run of steps
        cov = _bounded(C, free)
    if (not reacquiring or not anchored) and 2 * window_count(y, n0, n) >= n:
        # (a window mostly lost has no residual to learn the floor from: a
        # dropout longer than the window once drove it to 0 for good)
        sigma2 = _floor(sigma2, rms, power, anchored, L)
    ok = ok and _fits(rms, sigma2, power, tol2)
    if reacquiring:
        sigma = math.sqrt(sigma2)
        ok = ok and se[0] * sigma <= SE_W0_MAX and se[1] * sigma <= SE_D_MAX
    streak = streak + 1 if ok else 0.0
    if ok:
        lt_ok[:] = lt
        anchored = True
    first_offset = False
    if step.offset and tracking and ok and int(streak) % p.n_offset == 0:
        first_offset = nxt[12] == 0
        _offset_update(nxt, lt, y, u, n0, n, step.dt, p.n_offset / Lb, w)
        # (noise-free the window's fit was exact with its constant: no second start)
        first_offset = first_offset and nxt[12] > 0 and sigma2 > NOISE_FREE * power
    if reacquiring:
        # the post-jump window grows; at L samples tracking resumes
        failed += 1
        if failed == L and ok:
            failed = 0
    elif ok:
        # tracking: the window keeps growing up to Lb (more information in
        # steady state; a jump restarts it short)
        n_win = min(n_win + 1, Lb) if failed == 0 else L
        failed = 0
    elif failed:
        failed += 1
    elif streak0 >= L // 2 and rms * rms > JUMP_RMS ** 2 * sigma2:
        # a run of valid fits (a single pass while converging is no anchor)
        # broken by a misfit well above the noise: a jump
        failed, n_win = 1, L
    elif streak0 < L // 2:
        failed, n_win = L, L
    if first_offset:
        # the first offset is known: fit again from a global start without the
        # window's own constant (which, over the start's short windows, also
        # took some of the force's shape: d landed 150 % off under a force limit):
        # the last short window of a re-acquisition, a global start on L - 1
        # samples (`restart_due`)
        failed, n_win = L - 1, L
        new, lt_ok, anchored, streak = p.lt_nom.copy(), p.lt_nom.copy(), False, 0.0
    if not math.isfinite(new[0] + new[1] + new[2]):
        new = lt_ok.copy()
    nxt[0:3], nxt[3:6] = new, lt_ok
    nxt[6], nxt[7], nxt[8], nxt[9], nxt[10] = (sigma2, failed,
                                               1.0 if anchored else 0.0, streak, n_win)
    _write_outputs(out, lt, cond, 1.0 if ok else 0.0, cov, sigma2)
    return nxt


@jit
def _offset_update(mem, lt, y, u, n0, n, dt, rate, w):
    """Fold the offset of the window y (already less the slow offset) at
    `lt` into the slow estimate ``mem[11]`` (information ``mem[12]``, fading
    by exp(-rate) per update) and re-centre the window y on it, in place."""
    d_o, var = window_offset(lt[0], lt[1], lt[2], y, u, n0, n, dt, w.z, w.X)
    if not (var < math.inf and math.isfinite(d_o)):
        return
    shift = fading_mean_update(mem, 11, 12, d_o, var, rate)
    for j in range(y.shape[0]):
        y[j] -= shift  # a lost sample stays NaN


@jit
def _write_offset(out, mem, Lb: int, n_offset: int):
    """``offset_hat``, ``offset_se`` from the memory: the slow estimate, and
    the standard error of one longest window's offset (the fading average
    counts windows that overlap Lb / n_offset-fold)."""
    out[9] = mem[11]
    if mem[12] > 0 and mem[6] > 0:
        out[10] = bounded_se(math.sqrt(mem[6] * max(1.0, Lb / n_offset) / mem[12]))
    else:
        out[10] = bounded_se(math.inf)


@jit
def oe_update(x, yk: float, uk: float, p):
    """Update kernel of the output-error block: one sample into the fit.

    Parameters
    ----------
    x : ndarray
        State, layout of `OESettings` (windows, count, memory, outputs).
    yk, uk : float
        New sample: sensed position and held input.
    p : OEPlan
        `OESettings.args`: windows, samples before a first fit, ln of the
        nominal (m, d, c), damping, (1 + kappa)**2, the fit's model and box.

    Returns
    -------
    ndarray
        The next state; its outputs are the estimate tested on the window
        up to this sample (zeros, valid 0, until the first fit; never NaN).
    """
    Lb = p.Lb
    ic = 2 * Lb
    xn = np.empty_like(x)
    xn[0:Lb - 1] = x[1:Lb]
    # the window holds y less the slow offset (the loop's gate subtracted it)
    xn[Lb - 1] = yk if p.corrected or x[ic] == 0 else yk - x[ic + 1 + 11]
    xn[Lb:ic - 1] = x[Lb + 1:ic]
    xn[ic - 1] = uk
    xn[ic] = min(x[ic] + 1.0, float(Lb))
    nm = memory_size(Lb)
    if x[ic] > 0:
        mem = x[ic + 1:ic + 1 + nm].copy()
    else:  # the start is a re-acquisition without anchor
        mem = np.zeros(nm)
        mem[0:3], mem[3:6] = p.lt_nom, p.lt_nom
        mem[7], mem[10] = 1.0, p.L
    out = np.empty(N_OUT)
    xn[ic + 1:ic + 1 + nm] = _track(mem, xn[0:Lb], xn[Lb:ic], p, out)
    if not math.isfinite(out[0] + out[1] + out[2]):
        out[:] = 0.0
        out[5:9] = bounded_se(math.inf)
    _write_offset(out, xn[ic + 1:ic + 1 + nm], Lb, p.n_offset)
    xn[ic + 1 + nm:ic + 1 + nm + N_OUT] = out
    return xn


OEPlan.kernel = oe_update


@jit
def _oe_sweep(y, u, n_state, p):
    """Offline: the block's outputs after each sample."""
    out = np.empty((y.shape[0], N_OUT))
    x = np.zeros(n_state)
    i = 2 * p.Lb + 1 + memory_size(p.Lb)
    for k in range(y.shape[0]):
        x = oe_update(x, y[k], u[k], p)
        out[k] = x[i:i + N_OUT]
    return out


# -- single windows (for tests and studies) ------------------------------------

def oe_residual(log_theta, y, u, dt: float, offset: bool = False):
    """Output-error residual of one window, initial state eliminated.

    Parameters
    ----------
    log_theta : array_like, shape (3,)
        (ln m, ln d, ln c).
    y, u : ndarray, shape (L,)
        Sensed positions and held inputs (u[j] over [t_j, t_{j+1})), oldest
        first; u[L-1] does not enter.
    dt : float
        Sample time in s.
    offset : bool
        Also eliminate a constant sensor offset.

    Returns
    -------
    r : ndarray, shape (L,)
        y minus the best response of the model (ZOH-exact, eq. (5)) over
        all initial states (x_0, v_0) (and offsets).
    """
    y = np.ascontiguousarray(y, float)
    u = np.ascontiguousarray(u, float)
    lt = np.asarray(log_theta, float)
    w = fit_work(y.size)
    residual(lt[0], lt[1], lt[2], y, u, 0, y.size, float(dt), bool(offset), w.z, w.X,
             w.r0)
    return w.r0


def oe_step(log_theta, y, u, dt: float, *, mu: float = 1e-6, h: float = FD_STEP,
            offset: bool = False, max_step: float = MAX_STEP, box=None):
    """One damped Gauss-Newton step of the windowed output-error fit.

    Parameters
    ----------
    log_theta : ndarray, shape (3,)
        Current (ln m, ln d, ln c).
    y, u : ndarray, shape (L,)
        Window, oldest first.
    dt : float
    mu : float
        Damping in the column-scaled system (Levenberg-Marquardt): scaled
        directions with singular value s move by s**2 / (s**2 + mu) of the
        Gauss-Newton step.
    h : float
        Forward-difference step of the Jacobian in ln-units.
    offset : bool
        Eliminate a sensor offset too.
    max_step : float
        Largest change of any ln-parameter per step.
    box : (ndarray, ndarray), optional
        Lower and upper bounds of the ln-parameters.

    Returns
    -------
    log_theta_new : ndarray, shape (3,)
    rms : float
        RMS residual at the *input* `log_theta` on this window.
    cond : float
        Condition number of the column-scaled Jacobian (inf if singular).
    """
    y = np.ascontiguousarray(y, float)
    u = np.ascontiguousarray(u, float)
    n = y.size
    lo, hi = ((np.full(3, -math.inf), np.full(3, math.inf)) if box is None else
              (np.asarray(box[0], float), np.asarray(box[1], float)))
    step = FitStep(float(dt), bool(offset), lo, hi, float(h), float(max_step))
    new, rms, cond = gauss_newton(np.array(log_theta, float), y, u, 0, n, float(mu),
                                  step, fit_work(n))[:3]
    return new, rms, cond


# -- the python-control block and the offline path ------------------------------

def oe_block(settings: OESettings, *, name: str = "estimator", **kwargs):
    """The estimator of `settings` as a python-control block (see `oe_estimator`)."""
    import control as ct

    args, io = settings.args(), settings.outputs

    def updfcn(t, x, u, params):
        return oe_update(x, u[0], u[1], *args)

    def outfcn(t, x, u, params):
        return x[io]

    kwargs.setdefault("inputs", ["y", "u"])
    kwargs.setdefault("outputs", list(OE_OUTPUTS))
    return ct.nlsys(updfcn, outfcn, dt=settings.dt, name=name,
                    states=settings.state_labels(), **kwargs)


def oe_estimator(dt: float, nominal, *, L: int = 150, mu: float = 500.0,
                 kappa: float = 0.25, ratio: float = 10.0, offset: bool = False,
                 L_max: int | None = None, name: str = "estimator", **kwargs):
    """Create the windowed output-error estimator as a python-control block.

    Parameters
    ----------
    dt : float
        Sample time in s; must be positive.
    nominal : sequence of 3 float
        (m, d, c) the first iteration starts from (and the centre of the
        box of iterates).
    L : int
        Window length in samples (>= 10): the window after a jump grows
        back to L before tracking resumes.
    L_max : int, optional
        Longest window (>= L; default 2 L): while the fit stays valid the
        window keeps growing up to L_max, so the steady state uses more
        information than the window that re-acquires (a jump restarts it).
    mu : float
        Damping per unit noise-to-signal power ratio: each step uses
        `oe_step`'s ``mu = mu * sigma_hat**2 / mean(y**2)`` (at least 1e-14),
        so noise-free data are fitted exactly and, under noise, directions
        the window does not identify above the noise keep their values.
    kappa : float
        Trust test: valid if the fit RMS <= (1 + kappa) times the tracked
        noise floor.
    ratio : float
        Iterates stay within a factor `ratio` (> 1) of `nominal`.
    offset : bool
        Also eliminate a constant sensor offset in each window.
    name : str
        System name.
    **kwargs
        Passed to `control.nlsys`.

    Returns
    -------
    est : `control.NonlinearIOSystem`
        Inputs ``['y', 'u']``, outputs `OE_OUTPUTS` ``['m_hat', 'd_hat',
        'c_hat', 'cond', 'valid', 'm_se', 'd_se', 'c_se', 'w0_se']`` (same as
        `arx_estimator`): the estimate tested on the window up to sample
        k-1, valid 0 while the window fills or the fit does not reach the
        noise floor or explains less than 3/4 of the window's power (a
        window that does not excite the model); then the standard errors of
        m, d, c and omega_0 = sqrt(c/m) from the window's Gauss-Newton
        Jacobian and the tracked noise floor (`rtcontrol.estimators._se`;
        in steady resonance those of m and c are large, ``cond`` > `MC_COND`:
        Section 5.1). State layout: `OESettings`.
    """
    settings = OESettings(dt, nominal, L=L, L_max=L_max, mu=mu, kappa=kappa,
                          ratio=ratio, offset=offset)
    return oe_block(settings, name=name, **kwargs)


def estimate_output_error(t, u, y, *, nominal, L: int = 150, mu: float = 500.0,
                          kappa: float = 0.25, ratio: float = 10.0,
                          offset: bool = False, L_max: int | None = None) -> dict:
    """Estimate (m, d, c) offline, sample by sample (same kernel as the block).

    Parameters
    ----------
    t, u, y : array_like, shape (n,)
        Uniform time grid in s, input held over [t_k, t_{k+1}) in N, sensed
        position in m.
    nominal : sequence of 3 float
        Start values (m, d, c) of the first iteration.
    L, mu, kappa, ratio, offset, L_max
        As in `oe_estimator`.

    Returns
    -------
    dict of ndarray
        ``t, m_hat, d_hat, c_hat, cond, valid, m_se, d_se, c_se, w0_se``
        (with `offset` also ``offset_hat``, ``offset_se``);
        row k is the estimate tested on samples k-L+1 ... k (fewer while
        re-acquiring; NaN before the first fit, after n_min = L / 5
        samples), with the standard errors of `oe_estimator` (inf where a
        direction is not identified).
    """
    L = check_integer("L", L, 10)
    t, u, y, dt = check_record(t, u, y, min_samples=L, name_of_min="L")
    st = OESettings(dt, nominal, L=L, L_max=L_max, mu=mu, kappa=kappa, ratio=ratio,
                    offset=offset)
    with np.errstate(all="ignore"):  # absurd records give no estimate, no warning
        out = _oe_sweep(np.ascontiguousarray(y), np.ascontiguousarray(u),
                        st.state_size, *st.args())
    out[~np.any(out[:, :3] != 0, axis=1)] = np.nan  # no estimate yet
    est = {"t": t, "m_hat": out[:, 0], "d_hat": out[:, 1], "c_hat": out[:, 2],
           "cond": out[:, 3], "valid": out[:, 4]}
    for i, name in enumerate(OE_OUTPUTS[5:9]):
        est[name] = read_se(out[:, 5 + i])
    if offset:  # the slow sensor offset the fits subtracted, and its error
        est["offset_hat"], est["offset_se"] = out[:, 9], read_se(out[:, 10])
    return est
