"""Grey-box refinement: the simulation-error (output-error) fit of a user's model.

`batch_estimate` fits the equation error of the modulating-function rows:
fast and free of the initial state, but the sensor noise enters its
regressors, so on noisy recordings it is biased and its standard errors are
too small. `refine` starts from it and minimises the simulation error

    sum_k (y_k - x_k(theta, z))**2,

x simulated from the model's ODE with the recorded input: the maximum-
likelihood fit for white measurement noise (MATLAB's ``nlgreyest`` does the
same for its grey-box models).

Segments. Each recording is cut into segments of `segment` samples, each
simulated from an initial state (x0, v0) of its own, estimated with the
parameters: a lightly damped model simulated over a long record from a
slightly wrong start drifts in phase until the fit's cost surface has many
minima; over a segment of a few dozen periods it does not, and a segment's
simulation cannot carry a divergence into the next one. A segment's two
initial values cost two of its samples' worth of information.

Solver. Levenberg-Marquardt with Marquardt's diagonal scaling; the Jacobian
is exact (the sensitivities integrated with the state,
`rtcontrol.design._simulation`), and the initial states, which enter one
segment each, are eliminated segment by segment (Schur complement), so a
65 000-sample recording with hundreds of segments solves a system of the
unknowns' size.

Standard errors: the sandwich covariance with the segments as clusters
(the scores of a segment summed before their outer product), which holds
for coloured noise as long as its correlation time is short against a
segment; with G segments and p unknowns scaled by G / (G - p), as in
`batch_estimate`.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Mapping, Sequence

import numpy as np

from .._choices import INPUTS
from .._validation import check_choice, check_integer
from ..models import Model
from ..reporter import progress_bar, show_progress
from ._lm import levenberg_marquardt
from ._simulation import fit_state, model_arrays, model_coefficients, simulate_from
from .identification import (
    BatchEstimate,
    _initial_state,
    auto_window,
    batch_estimate,
    input_grid,
    recordings,
)

__all__ = ["refine"]

#: Default segment length in periods of y's dominant frequency.
SEGMENT_PERIODS = 20


def _start(model: Model, start, recs, input: str) -> tuple:
    """(theta0, the starting estimate as a dict) from `start`."""
    names = model.unknowns
    if start is None:
        start = batch_estimate(model, [r[0] for r in recs], [r[1] for r in recs],
                               [r[2] for r in recs], input=input)
    if isinstance(start, BatchEstimate):
        if tuple(start.names) != tuple(names):
            raise ValueError(f"start must be an estimate of this model's unknowns "
                             f"({', '.join(names)}); got one of "
                             f"{', '.join(start.names)}")
        start = start.params_
    if isinstance(start, (str, bytes)):
        raise TypeError(f"start must be a BatchEstimate, a mapping of names to values "
                        f"or a sequence of numbers; got the string {start!r}")
    if isinstance(start, Mapping):
        missing = [n for n in names if n not in start]
        if missing:
            raise ValueError(f"start must give every unknown ({', '.join(names)}); "
                             f"got no value for {missing[0]}")
        theta = [start[n] for n in names]
    elif isinstance(start, Sequence) or isinstance(start, np.ndarray):
        theta = list(start)
        if len(theta) != len(names):
            raise ValueError(f"start must hold {len(names)} values ({', '.join(names)})"
                             f"; got {len(theta)}")
    else:
        raise TypeError("start must be a BatchEstimate, a mapping of names to "
                        f"values or a sequence; got {type(start).__name__}")
    try:
        theta = np.asarray(theta, float)
    except (TypeError, ValueError):
        raise ValueError(f"start must hold numbers; got {theta!r}") from None
    if not np.all(np.isfinite(theta)):
        raise ValueError(f"start must be finite; got {dict(zip(names, theta.tolist()))}")
    return theta, dict(zip(names, theta.tolist()))


def _segments(n: int, L: int) -> list:
    """[(a, b)] cutting n samples into pieces of L, the last one up to
    L / 2 longer (n > L / 2)."""
    edges = list(range(0, n - L // 2, L)) + [n]
    return list(zip(edges[:-1], edges[1:]))


class _Problem:
    """The segments of the recordings and their simulation."""

    def __init__(self, model, recs, L, input, K):
        self.arrays = model_arrays(model)
        self.p = len(model.unknowns)
        self.K, self.held = K, input == "zoh"
        self.step = 1 if self.held else 2 * K  # entries of the input grid per sample
        self.segs = []  # (t, y, input grid from the segment's start, h, bound, first)
        for i, (t, u, y, dt) in enumerate(recs):
            if t.size <= L // 2:
                raise ValueError(f"recording {i + 1} has {t.size} samples, at most half "
                                 f"a segment (segment={L}); set a shorter segment")
            uf = input_grid(t, u, input, K)
            bound = 1e6 * max(float(np.abs(y).max()), float(np.abs(u).max()), 1e-300)
            for j, (a, b) in enumerate(_segments(t.size, L)):
                self.segs.append((t[a:b], y[a:b], uf[a * self.step:], dt / K, bound,
                                  j == 0))

    def segment(self, i, coef, z, sens=True, n=None):
        """(residual, J, final state) of segment `i` from initial state `z`
        over its samples (or `n` of them, which may reach one sample into
        the next segment), or None if its simulation diverges."""
        t, y, uf, h, bound, _ = self.segs[i]
        sim = simulate_from(z, y.size if n is None else n, uf, h, self.K, self.held,
                            bound, coef, sens)
        if sim is None:
            return None
        X, S, zf = sim
        return y - X[:y.size], S[:y.size], zf

    def fit_initial(self, theta) -> np.ndarray:
        """The initial state of every segment fitted alone at `theta`
        (`fit_state`), each segment's start the simulated end of the one
        before it: a start from a segment's first samples is poor at few
        samples per period, and the joint fit from poor initial states can
        end in a local minimum."""
        coef = model_coefficients(self.arrays, theta)
        Z = np.zeros((len(self.segs), 2))
        z = None
        for i, (t, y, uf, h, bound, first) in enumerate(self.segs):
            if first or z is None:
                z = np.array(_initial_state(t, y))
            z = Z[i] = fit_state(y, z, uf, h, self.K, self.held, bound, coef)
            last = i + 1 == len(self.segs) or self.segs[i + 1][-1]
            end = None if last else self.segment(i, coef, z, False, y.size + 1)
            z = None if end is None else end[2]  # the state at the next segment's start
        return Z

    def simulate(self, theta, Z):
        """[(residual, J, final state)] per segment, or None if a simulation
        diverges or the ddx coefficient is 0 at `theta`."""
        try:
            coef = model_coefficients(self.arrays, theta)
        except ValueError:
            return None
        out = []
        for i, z in enumerate(Z):
            seg = self.segment(i, coef, z)
            if seg is None:
                return None
            out.append(seg)
        return out


def _cost(sim) -> float:
    return math.inf if sim is None else float(sum(r @ r for r, *_ in sim))


def _normal(sim, p):
    """Per segment (A, B, C, g_theta, g_z) of the Gauss-Newton system."""
    out = []
    for r, J, _ in sim:
        Jt, Jz = J[:, :p], J[:, p:]
        out.append((Jt.T @ Jt, Jt.T @ Jz, Jz.T @ Jz, Jt.T @ r, Jz.T @ r))
    return out


def _step(parts, p, lam):
    """LM step (d_theta, d_Z) with Marquardt damping `lam` (Schur complement
    over the segments' initial states)."""
    A = sum(a for a, *_ in parts)
    g = sum(gt for *_, gt, _ in parts)
    Cinv = []
    for _, B, C, _, gz in parts:
        Cd = C + lam * np.diag(np.diag(C)) + 1e-300 * np.eye(2)
        Cinv.append(np.linalg.inv(Cd))
    Sch = A + lam * np.diag(np.diag(A))
    rhs = g.copy()
    for (_, B, _, _, gz), Ci in zip(parts, Cinv):
        Sch -= B @ Ci @ B.T
        rhs -= B @ Ci @ gz
    D = np.sqrt(np.maximum(np.diag(Sch), 1e-300))
    d_theta = np.linalg.solve(Sch / np.outer(D, D), rhs / D) / D
    d_Z = np.array([Ci @ (gz - B.T @ d_theta)
                    for (_, B, _, _, gz), Ci in zip(parts, Cinv)])
    return d_theta, d_Z


def _covariance(parts, p):
    """Cluster-robust covariance of theta (clusters: segments) and the
    condition number of the column-scaled profiled Jacobian."""
    Sch = sum(a for a, *_ in parts).copy()
    scores = []
    for (_, B, C, gt, gz) in parts:
        Ci = np.linalg.inv(C)
        Sch -= B @ Ci @ B.T
        scores.append(gt - B @ Ci @ gz)
    D = np.sqrt(np.diag(Sch))
    ev = np.linalg.eigvalsh(Sch / np.outer(D, D))
    cond = math.sqrt(ev[-1] / ev[0]) if ev[0] > 0 else math.inf
    bread = np.linalg.pinv(Sch)
    meat = sum(np.outer(s, s) for s in scores)
    G = len(parts)
    return bread @ meat @ bread * G / (G - p), cond, Sch


def refine(model: Model, t, u, y, start=None, *, segment: int | None = None,
           input: str = "interpolate", oversample: int = 8, max_iter: int = 50,
           progress: bool | None = None) -> BatchEstimate:
    """Refine a model's estimate by minimising its simulation error.

    Parameters
    ----------
    model : Model
        Equation of motion with a ddx term (it is simulated).
    t, u, y : array_like, or sequences of them
        A recording (uniform time grid, input, sensed position), or several
        (lists of arrays, one per recording): the parameters are shared,
        every segment of every recording has its own initial state.
    start : BatchEstimate, mapping or sequence, optional
        The estimate to start from (default: `batch_estimate` of the same
        recordings, the modulating-function fit).
    segment : int, optional
        Samples per segment, the same for every recording (default:
        `SEGMENT_PERIODS` periods of the first recording's dominant
        frequency, shortened to give 3 segments per unknown on short
        recordings, at least 32 samples). Each segment needs its own
        initial state: shorter segments converge from a worse start and
        cost information, longer ones need a better start.
    input : {'interpolate', 'zoh'}
        How u behaves between samples (as `simulate_model`).
    oversample : int
        RK4 sub-steps per sample (8, as `simulate_model`: at 10 samples
        per period 4 leave a 1e-4 error in the coefficients, 8 about 1e-5).
    max_iter : int
        Levenberg-Marquardt iterations at most.
    progress : bool, optional
        A progress bar on stderr (default: on a terminal or in Jupyter).

    Returns
    -------
    BatchEstimate
        With ``method='refine'``: the standard errors clustered by segment,
        ``n_windows_`` the segments, ``M_`` the segment length, ``rms_`` the
        simulation's RMS error, ``start_`` the starting estimate.

    Raises
    ------
    ValueError
        On bad data or settings, a start that cannot be simulated, fewer
        segments than unknowns + 2, or unknowns the data cannot separate.
    """
    check_choice("input", input, INPUTS)
    K = check_integer("oversample", oversample, 1)
    max_iter = check_integer("max_iter", max_iter, 1)
    recs = recordings(t, u, y)
    p = len(model.unknowns)
    if segment is None:  # SEGMENT_PERIODS periods, or 3 p segments in all
        n = sum(r[0].size for r in recs)
        try:
            M = auto_window(recs[0][0], recs[0][2])
        except ValueError:
            raise ValueError("cannot find a dominant frequency in y to size the "
                             "segments; set the segment length (segment=N samples)") \
                from None
        segment = max(32, min(SEGMENT_PERIODS * M // 2, n // (3 * p)))
    L = check_integer("segment", segment, 16)
    prob = _Problem(model, recs, L, input, K)
    G = len(prob.segs)
    if G < p + 2:
        raise ValueError(f"data must hold at least {p + 2} segments of {L} samples "
                         f"for {p} unknowns; got {G} (set a shorter segment)")
    theta, start_ = _start(model, start, recs, input)
    Z = prob.fit_initial(theta)
    n_y = sum(seg[1].size for seg in prob.segs)

    def evaluate(x):  # x = (theta, the initial states row by row)
        sim = prob.simulate(x[:p], x[p:].reshape(-1, 2))
        return (math.inf, None) if sim is None else (_cost(sim), _normal(sim, p))

    def step(parts, lam):
        d_theta, d_Z = _step(parts, p, lam)
        return np.concatenate([d_theta, d_Z.ravel()])

    show = show_progress(progress, sys.stderr)

    def report(n_iter, cost):
        if show:
            progress_bar(n_iter / max_iter, sys.stderr,
                         f"refining: iteration {n_iter} of at most {max_iter}, "
                         f"RMS {math.sqrt(cost / n_y):.4e}".ljust(50))

    try:
        x, cost, parts, n_iter, converged = levenberg_marquardt(
            np.concatenate([theta, Z.ravel()]), evaluate, step, max_iter=max_iter,
            report=report)
    except ValueError:
        raise ValueError(f"the model diverges when simulated at the start "
                         f"{start_}; give a start closer to the data or set a shorter "
                         "segment") from None
    if show:
        progress_bar(1.0, sys.stderr, f"refined in {n_iter} iterations, "
                     f"RMS {math.sqrt(cost / n_y):.4e}".ljust(50))
    theta, Z = x[:p], x[p:].reshape(-1, 2)
    try:
        cov, cond, Sch = _covariance(parts, p)
    except np.linalg.LinAlgError:
        cov, cond, Sch = None, math.inf, sum(a for a, *_ in parts)
    if not math.isfinite(cond) or cond > 1e8:
        D = np.sqrt(np.diag(Sch))
        v = np.abs(np.linalg.eigh(Sch / np.outer(D, D))[1][:, 0])
        names = [model.unknowns[i] for i in np.flatnonzero(v > 0.1 * v.max())]
        raise ValueError(f"the unknowns {', '.join(names)} are not separately "
                         f"identifiable from these data (cond {cond:.2g}); "
                         "merge them or excite the system differently")
    se = np.sqrt(np.diag(cov))
    names = model.unknowns
    return BatchEstimate(names, dict(zip(names, theta.tolist())),
                         dict(zip(names, se.tolist())), cov, cond, G, L,
                         method="refine", rms_=math.sqrt(cost / n_y), start_=start_,
                         n_iter_=n_iter, converged_=converged,
                         initial_=[tuple(z) for z in Z])
