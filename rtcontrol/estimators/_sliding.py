"""Sliding (recursive) modulating-function integrals for cosine weights.

For Table 2's weighting functions w_i = cos(a_i tau) - 1 (a_i = 2 pi i /
(M dt), `cosine_weights`) every integral of (7)-(9) is a combination of

    C_p(a) = sum_j q_j e^{j a tau_j} y_j**p      (p = 0 ... deg - 1)
    U(a)   = sum_j u_j e^{j a tau_j}              (j = 0 ... M - 1)

over the window, tau_j = (j - M) dt, for a in {0, a_1, ..., a_n_w}: with
w, w', w'' = Re C - C(0), -a Im C, -a**2 Re C, and the exact interval
integrals of w times the held u from U. When the window moves on by one
sample every retained term's tau drops by dt (a factor e^{-j a dt}) and its
position changes parity, so the quadrature weights q_j (Simpson: 2h/3, 4h/3
alternating) are carried by two parity sums E, O; the sample that leaves and
the one that enters are the only new terms, and the few weights that differ
from the parity pattern (the window's ends, Simpson's 3/8 tail for odd M)
are corrected explicitly from the window. Cost per sample Od(n_w deg),
independent of M.

Drift: the rotations and the running sums accumulate rounding, so the sums
are re-anchored, recomputed directly from the window, every `M` samples
(amortised cost Od(n_w deg) again). Between anchors the sums differ from the
direct ones by a few M eps relative (tests/test_fast.py checks the rows
against `modulating_rows` to 1e-9 and the estimates against the batch
solve).

The samples live in ring buffers (one write per sample) and the kernel
`sliding_step` updates the state in place, so nothing per sample scales
with M; the block's pure update function `sliding_update` is a copy of the
state followed by `sliding_step`.

The rows of the N_rts newest windows are solved by the Givens QR of
`_fading` (`qr_update` with the window weights, `qr_solve`): the same
column-scaled least squares as `weighted_lstsq`, the same condition number.

Standard errors (`_se.py`'s convention; the math is that of
`rtcontrol.estimators.modulating`, Notes of `modulating_fit`): white sensor
noise n (variance sigma**2) moves the rows' residuals by G n, G the
quadrature-weighted adjoint of (7)/(9) at theta_hat (`row_noise_gain`), so
the least-squares estimate moves by Z n with Z = pinv(W A) W G, and
Cov(theta) = sigma_hat**2 Z Z^T (the sandwich
(A^T W^2 A)^-1 A^T W^2 C W^2 A (A^T W^2 A)^-1 with C = G G^T, W = diag(row
weights)). pinv(W A) comes from the Givens factor R (Q = W A R^-1 by
forward substitution, pinv = R^-1 Q^T), never from the normal equations.
sigma_hat**2 is the mean over the L samples of the ring of (Delta^4 y)**2
/ 70 (`noise_variance`). G depends on the window of y and on theta_hat, so
this part costs O(M) per sample (`_se_window`); compiled, one-pass scalar
loops, interpreted (numba absent), a NumPy form (`_se_window_numpy`) that
does the same sums in another order (agreement ~1e-13 relative, tested):
the interpreted loops would cost ~10 ms per sample at M = 200.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .._jit import HAVE_NUMBA, jit
from ._fading import column_norms, qr_solve, qr_update
from ._se import SE_UNBOUNDED, bounded_se

__all__ = ["SlidingPlan", "noise_variance", "sliding_outputs", "sliding_plan",
           "sliding_state_size", "sliding_step", "sliding_sweep", "sliding_update"]


class SlidingPlan(NamedTuple):
    """What the sliding kernels need for one `ModulatingPlan` (cosine
    weights), built by `sliding_plan`: the window (M samples, N_rts windows,
    n_w weights), the model's term powers and orders, the selection of the
    unknowns S and the known coefficients, the row weights, the weights'
    frequencies a_i with their phase tables e^{j a tau_j} and one-sample
    rotations e^{j a dt}, the parity quadrature weights and their
    corrections, and the standard errors' weight tables Kk, dpowers."""

    M: int
    N_rts: int
    n_w: int
    deg: int
    n_unk: int
    dt: float
    a: np.ndarray
    c_tab: np.ndarray
    s_tab: np.ndarray
    rot_c: np.ndarray
    rot_s: np.ndarray
    w_even: float
    w_odd: float
    corr_idx: np.ndarray
    corr_w: np.ndarray
    powers: np.ndarray
    orders: np.ndarray
    S: np.ndarray
    known: np.ndarray
    row_w: np.ndarray
    Kk: np.ndarray
    dpowers: np.ndarray
    se: bool = True

    def args(self) -> tuple:
        """Arguments of `sliding_update` after (x, yk, uk): the plan itself."""
        return (self,)


def sliding_plan(plan, dt: float, q, orders, se: bool = True) -> SlidingPlan:
    """Build the `SlidingPlan` of a cosine-weight `ModulatingPlan` with the
    quadrature weights `q` (M + 1) and the derivative order of each term;
    `se`: compute the standard errors (else they read `SE_UNBOUNDED`)."""
    q, orders = np.asarray(q, float), np.ascontiguousarray(orders, np.int64)
    M, n_w = plan.M, plan.K.shape[0]
    dt = float(dt)
    a = np.array([2 * math.pi * i / (M * dt) for i in range(n_w + 1)])
    tau = (np.arange(M + 1) - M) * dt
    ph = a[:, None] * tau[None, :]
    w_even = float(q[2]) if M >= 2 else float(q[0])
    w_odd = float(q[1])
    corr = q - np.where(np.arange(M + 1) % 2 == 0, w_even, w_odd)
    corr_idx = np.flatnonzero(corr != 0).astype(np.int64)
    # (-1)**k q_j w_l^(k)(tau_j) by derivative order k = 0, 1, 2 (plan.K is
    # per term; terms of one order share it), and the coefficients of g'
    Kk = np.zeros((n_w, 3, M + 1))
    for t, k in enumerate(orders):
        Kk[:, k, :] = plan.K[:, t, :]
    return SlidingPlan(
        M=int(M), N_rts=int(plan.N_rts), n_w=int(n_w), deg=int(plan.powers.shape[1]),
        n_unk=int(plan.S.shape[1]), dt=dt, a=a, c_tab=np.cos(ph), s_tab=np.sin(ph),
        rot_c=np.cos(a * dt), rot_s=np.sin(a * dt), w_even=w_even, w_odd=w_odd,
        corr_idx=corr_idx, corr_w=corr[corr_idx].copy(),
        powers=np.ascontiguousarray(plan.powers, float), orders=orders,
        S=np.ascontiguousarray(plan.S, float),
        known=np.ascontiguousarray(plan.known, float),
        row_w=np.ascontiguousarray(plan.weights, float), Kk=Kk,
        dpowers=np.ascontiguousarray(plan.dpowers, float), se=bool(se))


def sliding_state_size(sp: SlidingPlan) -> int:
    """Length of the block state (layout: see `sliding_step`)."""
    L, nf = sp.M + sp.N_rts, sp.n_w + 1
    return (2 * L + 3 + 4 * nf * sp.deg + 2 * nf
            + (sp.N_rts - 1) * sp.n_w * (sp.n_unk + 1)
            + 1 + sp.n_unk * sp.n_unk + 2 * sp.n_unk + 2)


def sliding_outputs(sp: SlidingPlan) -> int:
    """Number of outputs, the last entries of the state: (theta, cond, valid,
    theta_se)."""
    return 2 * sp.n_unk + 2


@jit
def _ring(x, base, L, head, age):
    """Sample of the given age (0: newest) in the ring buffer at `base`."""
    return x[base + (head - 1 - age + L) % L]


@jit
def _anchor(x, head, p, iE, iO, iU):
    """Parity sums E, O and U directly from the window (newest M + 1 samples)."""
    M, L, nf, deg, c_tab, s_tab = p.M, p.M + p.N_rts, p.n_w + 1, p.deg, p.c_tab, p.s_tab
    for f in range(nf):
        for p in range(deg):
            for k in range(2):
                x[iE + (f * deg + p) * 2 + k] = 0.0
                x[iO + (f * deg + p) * 2 + k] = 0.0
        x[iU + 2 * f] = 0.0
        x[iU + 2 * f + 1] = 0.0
        for j in range(M + 1):
            c, s = c_tab[f, j], s_tab[f, j]
            yj = _ring(x, 0, L, head, M - j)
            base = iE if j % 2 == 0 else iO
            z = 1.0
            for p in range(deg):
                x[base + (f * deg + p) * 2] += c * z
                x[base + (f * deg + p) * 2 + 1] += s * z
                z *= yj
            if j < M:
                uj = _ring(x, L, L, head, M - j)
                x[iU + 2 * f] += c * uj
                x[iU + 2 * f + 1] += s * uj


@jit
def _slide(x, y_old, u_old, y_new, u_new, p, iE, iO, iU):
    """Move the sums on by one sample (see the module docstring)."""
    M, nf, deg, c_tab, s_tab = p.M, p.n_w + 1, p.deg, p.c_tab, p.s_tab
    rot_c, rot_s = p.rot_c, p.rot_s
    for f in range(nf):
        rc, rs = rot_c[f], -rot_s[f]  # e^{-j a dt}
        c0, s0 = c_tab[f, 0], s_tab[f, 0]
        z = 1.0
        for p in range(deg):
            # old even positions (minus the leaving j = 0) become odd, old odd
            # become even; every term turns by e^{-j a dt}
            ie, io = iE + (f * deg + p) * 2, iO + (f * deg + p) * 2
            er, ei = x[ie] - c0 * z, x[ie + 1] - s0 * z
            orr, oi = x[io], x[io + 1]
            x[io], x[io + 1] = rc * er - rs * ei, rc * ei + rs * er
            x[ie], x[ie + 1] = rc * orr - rs * oi, rc * oi + rs * orr
            z *= y_old
        zn = 1.0
        base = iE if M % 2 == 0 else iO
        for p in range(deg):  # the new sample at j = M, tau = 0
            x[base + (f * deg + p) * 2] += zn
            zn *= y_new
        ur, ui = x[iU + 2 * f] - c0 * u_old, x[iU + 2 * f + 1] - s0 * u_old
        x[iU + 2 * f], x[iU + 2 * f + 1] = rc * ur - rs * ui, rc * ui + rs * ur
        x[iU + 2 * f] += c_tab[f, M - 1] * u_new  # the input held over the
        x[iU + 2 * f + 1] += s_tab[f, M - 1] * u_new  # last interval, j = M - 1


@jit
def _rows(x, head, p, iE, iO, iU, out):
    """Rows [A | b] (n_w, n_unk + 1) of the newest window from the sums."""
    M, L, n_w, deg, n_unk, dt, a = p.M, p.M + p.N_rts, p.n_w, p.deg, p.n_unk, p.dt, p.a
    c_tab, s_tab, w_even, w_odd = p.c_tab, p.s_tab, p.w_even, p.w_odd
    corr_idx, corr_w, powers, orders, S, known = (p.corr_idx, p.corr_w, p.powers,
                                                  p.orders, p.S, p.known)
    nf = n_w + 1
    C = np.empty((nf, deg, 2))
    for f in range(nf):
        for p in range(deg):
            for k in range(2):
                i = (f * deg + p) * 2 + k
                C[f, p, k] = w_even * x[iE + i] + w_odd * x[iO + i]
        for ci in range(corr_idx.shape[0]):
            j = corr_idx[ci]
            yj = _ring(x, 0, L, head, M - j)
            z = 1.0
            for p in range(deg):
                C[f, p, 0] += corr_w[ci] * c_tab[f, j] * z
                C[f, p, 1] += corr_w[ci] * s_tab[f, j] * z
                z *= yj
    n_t = powers.shape[0]
    for i in range(n_w):
        f, ai = i + 1, a[i + 1]
        for col in range(n_unk + 1):
            out[i, col] = 0.0
        # b: exact integrals of w_i over each held interval times u
        ec, es = math.cos(ai * dt), math.sin(ai * dt)
        Ur, Ui = x[iU + 2 * f], x[iU + 2 * f + 1]
        im_shift = es * Ur + ec * Ui  # Im(e^{j a dt} U)
        out[i, n_unk] = (im_shift - Ui) / ai - dt * x[iU]
        for t in range(n_t):
            k = orders[t]
            acc = 0.0
            for p in range(deg):
                if k == 0:
                    s_p = C[f, p, 0] - C[0, p, 0]
                elif k == 1:
                    s_p = -ai * C[f, p, 1]
                else:
                    s_p = -ai * ai * C[f, p, 0]
                acc += powers[t, p] * s_p
            It = -acc if k % 2 == 1 else acc
            for col in range(n_unk):
                out[i, col] += It * S[t, col]
            out[i, n_unk] -= It * known[t]


@jit
def noise_variance(y) -> float:
    """Estimate of the white-noise variance sigma**2 of `y` (oldest first).

    The 4th difference of white noise has variance (1 + 16 + 36 + 16 + 1)
    sigma**2 = 70 sigma**2, and it annihilates cubics: a sampled oscillation
    A cos(omega t) contributes only (omega dt)**4 A (3e-6 A at the Duffing
    scenario's dt = 0.042, omega = 1). So sigma_hat**2 = mean over the
    window of (Delta^4 y)**2 / 70; 0 if `y` has fewer than 5 samples.
    Relative spread of sigma_hat**2 for white noise: sqrt(2 * 2.63 / n)
    (n = len(y) - 4 correlated differences; 16 % at n = 198).
    """
    n = y.shape[0] - 4
    if n < 1:
        return 0.0
    acc = 0.0
    for j in range(n):
        d = y[j + 4] - 4.0 * (y[j + 3] + y[j + 1]) + 6.0 * y[j + 2] + y[j]
        acc += d * d
    return acc / (70.0 * n)


@jit
def _ls_gain(Rz, Aw, row_w):
    """Hw = pinv(Aw) diag(row_w): d theta = Hw (d b) for the weighted LS.

    `Aw` (n_rows, p) are the weighted rows whose Givens factor is
    ``Rz = [R | Q^T b]``. With the column scaling of `qr_solve`
    (R = Sc diag(scale)): Q = Aw diag(1/scale) Sc^-1 (forward substitution
    per row), pinv(Aw) = diag(1/scale) Sc^-1 Q^T (back substitution).
    """
    p, n_rows = Rz.shape[0], Aw.shape[0]
    scale = column_norms(Rz)
    Hw = np.empty((p, n_rows))
    q = np.empty(p)
    h = np.empty(p)
    for r in range(n_rows):
        for j in range(p):  # q Sc = Aw[r] / scale
            acc = Aw[r, j] / scale[j]
            for i in range(j):
                acc -= q[i] * Rz[i, j] / scale[j]
            q[j] = acc / (Rz[j, j] / scale[j])
        for i in range(p - 1, -1, -1):  # Sc h = q
            acc = q[i]
            for j in range(i + 1, p):
                acc -= Rz[i, j] / scale[j] * h[j]
            h[i] = acc / (Rz[i, i] / scale[i])
        for i in range(p):
            Hw[i, r] = h[i] / scale[i] * row_w[r]
    return Hw


@jit
def _order_coefficients(theta, S, known, orders, dpowers):
    """cpk[k, p]: coefficient of y**p in sum over terms of order k of
    coef_t g_t'(y), coef_t = known_t + S_t theta."""
    cpk = np.zeros((3, dpowers.shape[1]))
    for t in range(S.shape[0]):
        coef = known[t]
        for j in range(S.shape[1]):
            coef += S[t, j] * theta[j]
        for p in range(dpowers.shape[1]):
            cpk[orders[t], p] += coef * dpowers[t, p]
    return cpk


def _se_window_loops(yw, M, N_rts, n_w, Kk, cpk, Hw):
    """Z Z^T with Z = Hw G (see the module docstring), by scalar loops.

    Contiguous inner loops over the samples (vectorised when compiled):
    H_k(s) = sum_p cpk[k, p] y_s**p, then per row (i, w) its gain
    g_j = -sum_k Kk[w, k, j] H_k(i + j) and Z[:, i + j] += Hw[:, row] g_j.
    """
    n_unk, L, dd = Hw.shape[0], yw.shape[0], cpk.shape[1]
    Hk = np.zeros((3, L))
    for k in range(3):
        for p in range(dd - 1, -1, -1):  # Horner
            c = cpk[k, p]
            for s in range(L):
                Hk[k, s] = Hk[k, s] * yw[s] + c
    Z = np.zeros((n_unk, L))
    g = np.empty(M + 1)
    for i in range(N_rts):
        for w in range(n_w):
            for j in range(M + 1):
                g[j] = -(Kk[w, 0, j] * Hk[0, i + j] + Kk[w, 1, j] * Hk[1, i + j]
                         + Kk[w, 2, j] * Hk[2, i + j])
            for u in range(n_unk):
                c = Hw[u, i * n_w + w]
                for j in range(M + 1):
                    Z[u, i + j] += c * g[j]
    ZZ = np.empty((n_unk, n_unk))
    for u in range(n_unk):
        for v in range(u + 1):
            acc = 0.0
            for s in range(L):
                acc += Z[u, s] * Z[v, s]
            ZZ[u, v] = acc
            ZZ[v, u] = acc
    return ZZ


def _se_window_numpy(yw, M, N_rts, n_w, Kk, cpk, Hw):
    """`_se_window_loops` in NumPy (interpreted kernels: ~50x faster)."""
    Hk = cpk @ np.vander(yw, cpk.shape[1], increasing=True).T  # (3, L)
    G = np.zeros((N_rts * n_w, yw.shape[0]))
    for i in range(N_rts):
        G[i * n_w:(i + 1) * n_w, i:i + M + 1] = -np.einsum("lkj,kj->lj", Kk,
                                                           Hk[:, i:i + M + 1])
    Z = Hw @ G
    return Z @ Z.T


# compiled: the one-pass loops; interpreted: NumPy (as `_fading._extreme_sv`)
_se_window = jit(_se_window_loops) if HAVE_NUMBA else _se_window_numpy


@jit
def sliding_step(x, yk, uk, p) -> None:
    """Advance the sliding modulating-function state by one sample, in place.

    State layout: ring buffers of y and u (L = M + N_rts each), the ring's
    write position, count (saturating at L), samples since the last anchor,
    E, O (nf x deg x 2 each, nf = n_w + 1), U (nf x 2), the rows of the
    N_rts - 1 previous windows (oldest first, n_w x (n_unk + 1) each),
    sigma2 (the noise variance estimate `noise_variance` of the L samples
    of the ring; 0 until L samples were seen), cov (n_unk x n_unk, row
    major: the covariance of theta including sigma2; SE_UNBOUNDED on the
    diagonal, 0 elsewhere, while not valid), then the outputs (theta, cond,
    valid, theta_se): theta_se = sqrt(diag(cov)) through `bounded_se`,
    SE_UNBOUNDED while not valid. `p`: the `SlidingPlan`.
    """
    M, N_rts, n_w, deg, n_unk = p.M, p.N_rts, p.n_w, p.deg, p.n_unk
    L, nf = M + N_rts, n_w + 1
    ih = 2 * L
    iE = ih + 3
    iO = iE + nf * deg * 2
    iU = iO + nf * deg * 2
    iR = iU + nf * 2
    blk = n_w * (n_unk + 1)
    n_prev = (N_rts - 1) * blk
    isg = iR + n_prev  # sigma2
    ic = isg + 1  # cov
    io = ic + n_unk * n_unk  # outputs
    ise = io + n_unk + 2  # theta_se
    head, count_old = int(x[ih]), x[ih + 1]
    # the samples leaving the window and the input of the last interval,
    # read before the new sample overwrites the oldest slot
    y_old = _ring(x, 0, L, head, M)
    u_old = _ring(x, L, L, head, M)
    u_prev = _ring(x, L, L, head, 0)
    x[head], x[L + head] = yk, uk
    head = (head + 1) % L
    x[ih] = head
    count = min(count_old + 1.0, float(L))
    x[ih + 1] = count
    for j in range(isg, x.shape[0]):
        x[j] = 0.0
    for j in range(n_unk):  # not valid (yet): unbounded
        x[ic + j * n_unk + j] = SE_UNBOUNDED
        x[ise + j] = SE_UNBOUNDED
    if count < M + 1:  # no full window yet
        return
    since = x[ih + 2] + 1.0
    if count_old < M + 1 or since >= M:  # first full window, or re-anchor
        _anchor(x, head, p, iE, iO, iU)
        since = 0.0
    else:
        _slide(x, y_old, u_old, yk, u_prev, p, iE, iO, iU)
    x[ih + 2] = since
    rows = np.empty((n_w, n_unk + 1))
    _rows(x, head, p, iE, iO, iU, rows)
    if count >= L:
        Rz = np.zeros((n_unk, n_unk + 1))
        row = np.empty(n_unk + 1)
        Aw = np.empty((N_rts * n_w, n_unk))
        nr = 0
        for win in range(N_rts):
            for i in range(n_w):
                for col in range(n_unk + 1):
                    if win < N_rts - 1:
                        row[col] = x[iR + win * blk + i * (n_unk + 1) + col]
                    else:
                        row[col] = rows[i, col]
                    row[col] *= p.row_w[nr]
                for col in range(n_unk):
                    Aw[nr, col] = row[col]
                qr_update(Rz, row, 1.0)
                nr += 1
        theta, cond = qr_solve(Rz, n_w * N_rts)
        valid = True
        for j in range(n_unk):
            if not math.isfinite(theta[j]):
                valid = False
        for j in range(n_unk):
            x[io + j] = theta[j] if valid else 0.0
        x[io + n_unk] = cond if math.isfinite(cond) else 0.0
        x[io + n_unk + 1] = 1.0 if valid else 0.0
        if p.se:  # else the estimates only: sigma2 0, cov and the SEs unbounded
            yw = np.empty(L)  # the ring, oldest first: the oldest is at head
            for j in range(L - head):  # two copies, no modulo per sample
                yw[j] = x[head + j]
            for j in range(head):
                yw[L - head + j] = x[j]
            sigma2 = noise_variance(yw)
            x[isg] = sigma2
            if valid:
                Hw = _ls_gain(Rz, Aw, p.row_w)
                cpk = _order_coefficients(theta, p.S, p.known, p.orders, p.dpowers)
                ZZ = _se_window(yw, M, N_rts, n_w, p.Kk, cpk, Hw)
                for u in range(n_unk):
                    for v in range(n_unk):
                        x[ic + u * n_unk + v] = sigma2 * ZZ[u, v]
                    x[ise + u] = bounded_se(math.sqrt(sigma2 * ZZ[u, u]))
    if N_rts > 1:  # shift the rows register (left, in order), newest last
        for j in range(n_prev - blk):
            x[iR + j] = x[iR + blk + j]
        for i in range(n_w):
            for col in range(n_unk + 1):
                x[iR + n_prev - blk + i * (n_unk + 1) + col] = rows[i, col]


SlidingPlan.kernel = sliding_step  # the in-place update `plan_update` runs


@jit
def sliding_update(x, yk, uk, p):
    """Update function of the block: `sliding_step` on a copy of the state."""
    xn = x.copy()
    sliding_step(xn, yk, uk, p)
    return xn


@jit
def sliding_sweep(y, u, n_state, p):
    """Offline: outputs (theta, cond, valid, theta_se) after each sample."""
    n_out = 2 * p.n_unk + 2
    out = np.empty((y.shape[0], n_out))
    x = np.zeros(n_state)
    for k in range(y.shape[0]):
        sliding_step(x, y[k], u[k], p)
        out[k] = x[n_state - n_out:]
    return out
