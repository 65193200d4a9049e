"""Kernels of the two-mass output-error fit (`rtcontrol.estimators.mimo_oe`).

Over a window of L samples the model output is the free response of an
unknown initial state (eliminated: the residual is projected off the span of
the observability matrix) plus the forced response of the exact ZOH model to
the recorded forces, both in the model's eigenbasis (`rtcontrol._modal.
eigen_zoh`): four first-order complex recursions. The fit is Levenberg-damped
Gauss-Newton on the seven ln-parameters with a prior around the warm start,
the Jacobian by forward differences; `fuse` and `window_information` combine
the windows since the last change, `mimo_oe_update` is the estimator block's
update (one sample, in place).

The recursions and the projection exist twice, the same math: ``*_loops``
with scalar loops (compiled when numba is installed, `rtcontrol._jit`) and
``*_numpy`` with `scipy.signal.lfilter` and LAPACK's QR, which run interpreted
far faster than the loops would; `responses` and `project_off` are the ones
this process runs, so every caller (the block,
the offline path, the compiled driver) computes the same numbers. Everything
else is written once, in NumPy operations numba compiles as they are.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .._jit import HAVE_NUMBA, jit, jit_sums
from .._modal import eigen_zoh, modal_quantities

__all__ = ["CHANGE_CHI2", "CONSISTENT", "FD_STEP", "MimoOEPlan", "N_OUT", "RATIO", "WIRE_INF",
           "fuse",
           "mimo_oe_update", "responses", "standard_errors", "window_information",
           "window_jacobian", "window_residual", "window_update"]

FD_STEP = 1e-6  # step of the differences (ln parameters)

#: A window fit restarts the estimate when the estimate's residual on that
#: window exceeds the fit's by more than this many noise variances (chi-square
#: with at most 7 degrees of freedom for a linear model and constant
#: parameters, upper 1e-7 quantile 45.7); why this test and not a
#: Mahalanobis one: benchmarks/README.md, "The two-mass change test".
CHANGE_CHI2 = 50.0

#: A fit is consistent while its residual RMS is at most this multiple of
#: the noise estimate (the smallest recent RMS; the RMS of 600 residuals
#: scatters by about 3 %, the smallest of a few dozen lies some 8 % low).
CONSISTENT = 1.3

#: A fit is plausible within this factor of the nominal parameters (as the
#: SISO output error's ``ratio``): the scenarios' steps are 10-20 %.
RATIO = 10.0

#: Outputs of the estimator block (`rtcontrol.estimators.mimo_oe.OE_MIMO_OUTPUTS`).
N_OUT = 42

#: What the estimator's outputs carry on a signal where they are not finite
#: (an unbounded standard error, a condition number before the first fit):
#: NaN or inf on a wire would stop python-control's ``interconnect``.
WIRE_INF = 1e300


def _pairs(e) -> bool:
    """Whether e = (e1, e2, conj e1, conj e2), as `eigen_zoh` gives oscillating
    modes: then the real parts of the first two, twice, are the sums."""
    return bool(e[2] == e[0].conjugate() and e[3] == e[1].conjugate())


def responses_numpy(e, V, Vi, W, u, basis=False):
    """`responses_loops` with `scipy.signal.lfilter` and vector operations."""
    import scipy.signal

    L = u.shape[0]
    z = np.empty((L, 4), complex)
    for i in range(4):  # z_(k+1) = e z_k + W u_k, z_0 = 0
        z[:, i] = scipy.signal.lfilter([0.0, 1.0], [1.0, -e[i]], u @ W[i])
    yf = (z @ V[:2].T).real
    powers = np.exp(np.log(e)[None, :] * np.arange(L)[:, None])  # e**k, (L, 4)
    if basis and _pairs(e):
        free = (powers[:, None, :2] * V[None, :2, :2]).reshape(2 * L, 2)
        return yf, np.hstack([free.real, free.imag])
    T = (V[:2].T[:, :, None] * Vi[:, None, :]).reshape(4, -1)  # C V_i x Vi_i
    return yf, (powers @ T).real.reshape(2 * L, 4)


def responses_loops(e, V, Vi, W, u, basis=False):
    """(forced response (L, 2) from zero state, observability (2L, 4)) of the
    eigenbasis model (e, V, Vi, W) of `eigen_zoh` to the forces `u` (L, 2).

    Modal state i: z_(k+1) = e_i z_k + W_i u_k; y_k = Re(C V z_k); the free
    response of x_0 is C Phi^k x_0 = Re(C V diag(e**k) V^-1) x_0 (row 2k + c
    of the observability matrix is output c at sample k). With `basis`, for
    conjugate pairs, another basis of its column space instead, the real and
    imaginary parts of C V_i e_i**k of the two modes (what the residual's
    projection needs, at a quarter of the work)."""
    L = u.shape[0]
    yf = np.zeros((L, 2))
    O = np.zeros((2 * L, 4))
    pairs = _pairs(e)
    modes, f = (2, 2.0) if pairs else (4, 1.0)
    for i in range(modes):
        z = 0j
        p = 1.0 + 0j
        a0, a1 = f * V[0, i], f * V[1, i]
        w0, w1 = W[i, 0], W[i, 1]
        for k in range(L):
            yf[k, 0] += (a0 * z).real
            yf[k, 1] += (a1 * z).real
            z = e[i] * z + w0 * u[k, 0] + w1 * u[k, 1]
            if basis and pairs:
                b0, b1 = V[0, i] * p, V[1, i] * p
                O[2 * k, i], O[2 * k, 2 + i] = b0.real, b0.imag
                O[2 * k + 1, i], O[2 * k + 1, 2 + i] = b1.real, b1.imag
            else:
                b0, b1 = a0 * p, a1 * p
                for j in range(4):
                    O[2 * k, j] += (b0 * Vi[i, j]).real
                    O[2 * k + 1, j] += (b1 * Vi[i, j]).real
            p *= e[i]
    return yf, O


def project_off_numpy(O, r):
    """`project_off_loops` by LAPACK's QR."""
    Q, _ = np.linalg.qr(O)
    return r - Q @ (Q.T @ r)


def _remove_loops(Q, m, v) -> None:
    """v minus its projections on the first `m` (orthonormal) rows of Q, twice
    (the second pass takes up what rounding left), in place."""
    n = v.shape[0]
    for _ in range(2):
        for i in range(m):
            c = 0.0
            for k in range(n):
                c += Q[i, k] * v[k]
            for k in range(n):
                v[k] -= c * Q[i, k]


def project_off_loops(O, r):
    """r with its component in the span of the columns of O removed:
    classical Gram-Schmidt with one reorthogonalisation (as accurate as
    Householder's QR for a few columns), by explicit loops."""
    n, p = O.shape
    Q = np.empty((p, n))
    for j in range(p):
        q = O[:, j].copy()
        _remove_loops(Q, j, q)
        norm = 0.0
        for k in range(n):
            norm += q[k] * q[k]
        norm = math.sqrt(norm)
        for k in range(n):
            Q[j, k] = q[k] / norm
    out = r.copy()
    _remove_loops(Q, p, out)
    return out


if HAVE_NUMBA:  # pragma: no cover - depends on the environment
    _pairs, _remove_loops = jit(_pairs), jit_sums(_remove_loops)
    responses, project_off = jit(responses_loops), jit_sums(project_off_loops)
else:
    responses, project_off = responses_numpy, project_off_numpy


@jit
def window_residual(lt, y, u, dt: float, offset: bool):
    """Residual of one window (flattened, both outputs, sample-major) for
    ln-parameters `lt` (order m1, m2, c1, c12, c2, d1, d2), with the initial
    state eliminated (projected off the observability matrix's span) and,
    with `offset`, a constant sensor offset per channel too. A y that is not
    finite (a lost sample of that channel) is left out: its row is zero in
    the residual and in the projection."""
    _, e, V, Vi, W = eigen_zoh(np.exp(lt), dt)
    yf, O = responses(e, V, Vi, W, u, True)
    if offset:
        Oo = np.zeros((O.shape[0], 6))
        Oo[:, :4] = O
        Oo[0::2, 4] = 1.0
        Oo[1::2, 5] = 1.0
        O = Oo
    r = (y - yf).ravel()
    for i in np.nonzero(~np.isfinite(r))[0]:
        r[i] = 0.0
        O[i, :] = 0.0
    return project_off(O, r)


@jit
def window_count(y) -> int:
    """The residuals a window has: its finite y values."""
    return int(np.sum(np.isfinite(y)))


@jit
def window_jacobian(lt, y, u, dt: float, offset: bool):
    """(residual, its Jacobian d r / d lt by forward differences of
    `FD_STEP`) of one window: seven residuals more. Their truncation error
    (~FD_STEP / 2 relative) slows no Gauss-Newton step measurably and moves
    no minimum (the residual itself is exact); the standard errors it gives
    are good to the same 1e-6."""
    r = window_residual(lt, y, u, dt, offset)
    J = np.empty((r.size, lt.size))
    for j in range(lt.size):
        hi = lt.copy()
        hi[j] += FD_STEP
        J[:, j] = (window_residual(hi, y, u, dt, offset) - r) / FD_STEP
    return r, J


@jit
def _oscillates(lt) -> bool:
    q = modal_quantities(np.exp(lt))
    return bool(np.all(np.isfinite(q)))


@jit
def window_update(lt0, y, u, dt: float, iters: int, rcond: float, width: float,
                  noise: float, max_step: float, tol: float, offset: bool):
    """Fit one window from `lt0`: the maximum a posteriori estimate under a
    prior of relative width `width` around `lt0` (`noise` < 0: none, the
    least-squares fit).

    Minimises |r(lt)|**2 + lam |lt - lt0|**2, lam = (noise / width)**2, by
    Levenberg-Marquardt in the Jacobian's singular basis, the damping mu =
    max((rcond s_max)**2, (rms / width)**2) (a trust region that scales with
    the misfit), tenfold up while a step does not lower the cost; a step is
    scaled to at most `max_step` in any ln-parameter; at most `iters` steps,
    or until one is below `tol`; `offset`: a sensor offset per channel
    eliminated with the initial state (`window_residual`).

    Returns (lt, rms, J, cond): the ln-parameters, the residual RMS (data
    only, over the finite y: `window_count`), the Jacobian at lt and its
    condition number.
    """
    lt = lt0.copy()
    r, J = window_jacobian(lt, y, u, dt, offset)
    n = max(window_count(y), 1)
    lam = 0.0 if noise < 0 else (noise / width) ** 2
    d = lt - lt0
    cost = r @ r + lam * (d @ d)
    for _ in range(iters):
        _, S, Vt = np.linalg.svd(J, False)
        mu = max((rcond * S[0]) ** 2, (r @ r) / n / (width * width))
        g = Vt @ (J.T @ r + lam * (lt - lt0))  # gradient in the singular basis
        accepted = False
        step = np.zeros(lt.size)
        new = lt
        r_new = r
        new_cost = cost
        for _ in range(12):
            step = -(Vt.T @ (g / (S * S + lam + mu)))
            big = np.max(np.abs(step))
            if big > max_step:
                step = step * (max_step / big)
            new = lt + step
            if _oscillates(new):
                r_new = window_residual(new, y, u, dt, offset)
                d = new - lt0
                new_cost = r_new @ r_new + lam * (d @ d)
                if new_cost < cost:
                    accepted = True
                    break
            mu *= 10.0
        if not accepted:
            break
        lt, r, cost = new, r_new, new_cost
        if np.max(np.abs(step)) < tol:
            break  # converged: the Jacobian at lt is the last one's
        J = window_jacobian(lt, y, u, dt, offset)[1]
    S = np.linalg.svd(J, False)[1]
    cond = S[0] / S[-1] if S[-1] > 0 else np.inf
    return lt, math.sqrt((r @ r) / n), J, cond


@jit
def standard_errors(lt, info):
    """Relative standard errors of (omega_1, omega_2, zeta_1, zeta_2, the seven
    parameters) from the Fisher information `info` of the ln-parameters.

    A quantity q(theta) has the relative variance g^T info^-1 g with g = d ln
    q / d ln theta (central differences of `modal_quantities`); a direction
    the data do not see (a vanishing eigenvalue of `info`) gives the
    quantities that depend on it an unbounded error (inf)."""
    n = lt.size
    ev, V = np.linalg.eigh(info)
    q0 = modal_quantities(np.exp(lt))
    grads = np.zeros((n, 4 + n))
    for j in range(n):
        hi, lo = lt.copy(), lt.copy()
        hi[j] += FD_STEP
        lo[j] -= FD_STEP
        grads[j, :4] = (np.log(modal_quantities(np.exp(hi)))
                        - np.log(modal_quantities(np.exp(lo)))) / (2.0 * FD_STEP)
        grads[j, 4 + j] = 1.0
    proj = V.T @ grads  # (n, 11)
    floor = max(ev[-1], 0.0) * 1e-13
    se = np.empty(4 + n)
    for c in range(4 + n):
        var = 0.0
        blind = False
        for i in range(n):
            if ev[i] > floor:
                var += proj[i, c] * proj[i, c] / ev[i]
            elif abs(proj[i, c]) > 1e-6:
                blind = True
        se[c] = np.inf if blind else math.sqrt(var)
        if c < 4 and not math.isfinite(q0[c]):
            se[c] = np.inf
    return se


@jit
def window_information(J, sigma: float, width: float, share: float):
    """Fisher information a window fit adds: per singular value s of J the
    weight share (s / sigma)**2 s**2 / (s**2 + (sigma / width)**2), in the
    directions one window determines better than `width`, none in the
    others (else the unexcited mode's parameters would gain information
    window by window while their values never move)."""
    _, S, Vt = np.linalg.svd(J, False)
    s2 = S * S
    w = share * s2 / (sigma * sigma) * s2 / (s2 + (sigma / width) ** 2)
    Vw = Vt.T.copy()
    for i in range(w.size):
        Vw[:, i] *= w[i]
    return Vw @ Vt


@jit
def fuse(lt_est, info_est, lt_fit, info_fit):
    """Information-weighted combination of the estimate and a window fit
    (the least-squares estimate of constant parameters from both);
    directions neither sees keep the estimate's values (a tiny ridge)."""
    info = info_est + info_fit
    ridge = 1e-12 * max(np.trace(info), 1e-300)
    lhs = info + ridge * np.eye(lt_fit.size)
    rhs = info_est @ lt_est + info_fit @ lt_fit + ridge * lt_est
    return np.linalg.solve(lhs, rhs), info


class MimoOEPlan(NamedTuple):
    """The estimator block's settings as `mimo_oe_update` reads them
    (`rtcontrol.estimators.mimo_oe.MimoOESettings.args`)."""

    dt: float
    lt_nominal: np.ndarray
    L: int
    N_exc: int
    iters: int
    sigma_ref: float
    width: float
    offset: bool


@jit
def mimo_oe_update(x, u1: float, u2: float, y1: float, y2: float, plan):
    """One sample of the estimator block, in place on its state `x`
    (`rtcontrol.estimators.mimo_oe.MimoOESettings`: the layout and the rules):
    record (u, y); every N_exc samples once L are recorded, fit the window
    from the estimate and fuse it or restart the estimate from it."""
    L = plan.L
    W = 4 * L
    for i in range(W - 4):
        x[i] = x[i + 4]
    x[W - 4], x[W - 3], x[W - 2], x[W - 1] = u1, u2, y1, y2
    n = int(x[W]) + 1
    x[W] = min(n, L)
    count = int(x[W + 1])
    x[W + 1] = (count + 1) % plan.N_exc
    if n < L or count != 0:
        return
    mem = W + 101
    out = x[mem:]
    rec = x[:W].reshape(L, 4)
    u = np.ascontiguousarray(rec[:, :2])
    y = np.ascontiguousarray(rec[:, 2:])
    info = x[W + 2:W + 51].reshape(7, 7).copy()
    info_ref = x[W + 51:W + 100].reshape(7, 7).copy()
    first = out[39] < 0.5  # no fit yet
    lt_est = np.log(out[:7])
    noise = x[mem - 1]  # the sensor noise seen so far
    lt, rms, J, cond = window_update(lt_est, y, u, plan.dt, plan.iters, 1e-5, plan.width,
                                     noise if noise > 0 else plan.sigma_ref, 0.3, 1e-9,
                                     plan.offset)
    # the fit's noise: its residual RMS, floored 120 dB below sigma_ref (far
    # below any sensor: else the rounding differences of noise-free fits,
    # 1e-13, would read as changes)
    sigma = max(rms, 1e-6 * plan.sigma_ref)
    # the sensor's noise: the smallest fit RMS, let rise 5 % per fit
    noise = sigma if not noise > 0 else min(sigma, 1.05 * noise)
    x[mem - 1] = noise
    # a fit outside a factor RATIO of the nominal, or without two
    # oscillating modes, is no plant of this family: a misfit too
    q = modal_quantities(np.exp(lt))
    plausible = (np.all(np.isfinite(q)) and max(q[0], q[1]) * plan.dt < np.pi
                 and np.all(np.abs(lt - plan.lt_nominal) <= math.log(RATIO)))
    consistent = plausible and sigma <= CONSISTENT * noise
    out[11:15] = q
    out[37], out[38], out[39], out[40] = cond, rms, 1.0, 0.0
    out[41] = 1.0 if consistent else 0.0
    if not consistent:
        # a misfit (a window across a parameter step): nothing in it about
        # constant parameters; the estimate stays, and the next fit starts
        # from it, not from this window's fit
        return
    r_est = window_residual(lt_est, y, u, plan.dt, plan.offset)
    excess = (r_est @ r_est - rms * rms * window_count(y)) / (sigma * sigma)
    reset = first or not excess <= CHANGE_CHI2
    # a window shares all but N_exc samples with the previous one. The first
    # after a change shares nothing with the memory, but counts N_exc / L
    # too: conservative (measured: at full weight a lone steady-state window
    # of one mode at 60 dB passed the gate with a damping ratio 34 % off)
    share = min(1.0, plan.N_exc / L)
    info_fit = window_information(J, sigma, plan.width, share)
    # the same directions, their information at no less than sigma_ref
    ref_fit = info_fit * (sigma / max(rms, plan.sigma_ref)) ** 2
    if reset:
        lt_new, info_new, ref_new = lt, info_fit, ref_fit
    else:
        lt_new, info_new = fuse(lt_est, info, lt, info_fit)
        ref_new = info_ref + ref_fit
    q_new = modal_quantities(np.exp(lt_new))
    if not np.all(np.isfinite(q_new)):
        out[41] = 0.0  # the fused model is no oscillator: keep the estimate
        return
    x[W + 2:W + 51] = info_new.ravel()
    x[W + 51:W + 100] = ref_new.ravel()
    out[:7] = np.exp(lt_new)
    out[7:11] = q_new
    out[15:26] = standard_errors(lt_new, info_new)
    out[26:37] = standard_errors(lt_new, ref_new)
    out[40] = 1.0 if reset else 0.0
