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

The rows of the N_rts newest windows are solved by the Givens QR of
`_fading` (`qr_update` with the window weights, `qr_solve`): the same
column-scaled least squares as `weighted_lstsq`, the same condition number.
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import jit
from ._fading import qr_solve, qr_update

__all__ = ["SlidingPlan", "sliding_plan", "sliding_state_size", "sliding_sweep",
           "sliding_update"]


class SlidingPlan:
    """Arrays of the sliding evaluation for one `ModulatingPlan` (cosine weights)."""

    def __init__(self, plan, dt: float, q: np.ndarray, orders: np.ndarray):
        M, n_w = plan.M, plan.K.shape[0]
        self.M, self.N_rts, self.n_w = M, plan.N_rts, n_w
        self.dt = float(dt)
        self.a = np.array([2 * math.pi * i / (M * dt) for i in range(n_w + 1)])
        tau = (np.arange(M + 1) - M) * dt
        ph = self.a[:, None] * tau[None, :]
        self.c_tab, self.s_tab = np.cos(ph), np.sin(ph)  # e^{j a tau_j}
        self.rot_c, self.rot_s = np.cos(self.a * dt), np.sin(self.a * dt)
        self.w_even = float(q[2]) if M >= 2 else float(q[0])
        self.w_odd = float(q[1])
        pattern = np.where(np.arange(M + 1) % 2 == 0, self.w_even, self.w_odd)
        corr = q - pattern
        self.corr_idx = np.flatnonzero(corr != 0).astype(np.int64)
        self.corr_w = corr[self.corr_idx].copy()
        self.powers = np.ascontiguousarray(plan.powers, float)
        self.orders = np.ascontiguousarray(orders, np.int64)
        self.S = np.ascontiguousarray(plan.S, float)
        self.known = np.ascontiguousarray(plan.known, float)
        self.row_w = np.ascontiguousarray(plan.weights, float)
        self.n_unk = plan.S.shape[1]
        self.deg = plan.powers.shape[1]

    def args(self):
        """Positional arguments of `sliding_update` after (x, yk, uk)."""
        return (self.M, self.N_rts, self.n_w, self.deg, self.n_unk, self.dt,
                self.a, self.c_tab, self.s_tab, self.rot_c, self.rot_s,
                self.w_even, self.w_odd, self.corr_idx, self.corr_w, self.powers,
                self.orders, self.S, self.known, self.row_w)


def sliding_plan(plan, dt: float, q, orders) -> SlidingPlan:
    """Build the `SlidingPlan` of a cosine-weight `ModulatingPlan`."""
    return SlidingPlan(plan, dt, np.asarray(q, float), np.asarray(orders))


def sliding_state_size(sp: SlidingPlan) -> int:
    """Length of the block state (layout: see `sliding_update`)."""
    L, nf = sp.M + sp.N_rts, sp.n_w + 1
    return (2 * L + 2 + 4 * nf * sp.deg + 2 * nf
            + (sp.N_rts - 1) * sp.n_w * (sp.n_unk + 1) + sp.n_unk + 2)


@jit
def _anchor(yw, uw, M, nf, deg, c_tab, s_tab, E, Od, U):
    """Parity sums E, O (nf, deg, 2) and U (nf, 2) directly from the window."""
    for f in range(nf):
        for p in range(deg):
            for k in range(2):
                E[f, p, k] = 0.0
                Od[f, p, k] = 0.0
        U[f, 0] = 0.0
        U[f, 1] = 0.0
        for j in range(M + 1):
            c, s = c_tab[f, j], s_tab[f, j]
            z = 1.0
            for p in range(deg):
                if j % 2 == 0:
                    E[f, p, 0] += c * z
                    E[f, p, 1] += s * z
                else:
                    Od[f, p, 0] += c * z
                    Od[f, p, 1] += s * z
                z *= yw[j]
            if j < M:
                U[f, 0] += c * uw[j]
                U[f, 1] += s * uw[j]


@jit
def _slide(y_old, u_old, y_new, u_new, M, nf, deg, c_tab, s_tab, rot_c, rot_s,
           E, Od, U):
    """Move the sums on by one sample (see the module docstring)."""
    for f in range(nf):
        rc, rs = rot_c[f], -rot_s[f]  # e^{-j a dt}
        c0, s0 = c_tab[f, 0], s_tab[f, 0]
        z = 1.0
        for p in range(deg):
            # old even positions (minus the leaving j = 0) become odd, old odd
            # become even; every term turns by e^{-j a dt}
            er, ei = E[f, p, 0] - c0 * z, E[f, p, 1] - s0 * z
            orr, oi = Od[f, p, 0], Od[f, p, 1]
            Od[f, p, 0], Od[f, p, 1] = rc * er - rs * ei, rc * ei + rs * er
            E[f, p, 0], E[f, p, 1] = rc * orr - rs * oi, rc * oi + rs * orr
            z *= y_old
        zn = 1.0
        for p in range(deg):  # the new sample at j = M, tau = 0
            if M % 2 == 0:
                E[f, p, 0] += zn
            else:
                Od[f, p, 0] += zn
            zn *= y_new
        ur, ui = U[f, 0] - c0 * u_old, U[f, 1] - s0 * u_old
        U[f, 0], U[f, 1] = rc * ur - rs * ui, rc * ui + rs * ur
        U[f, 0] += c_tab[f, M - 1] * u_new  # the input held over the last
        U[f, 1] += s_tab[f, M - 1] * u_new  # interval, at j = M - 1


@jit
def _rows(yw, M, n_w, deg, n_unk, dt, a, c_tab, s_tab, w_even, w_odd, corr_idx,
          corr_w, powers, orders, S, known, E, Od, U, out):
    """Rows [A | b] (n_w, n_unk + 1) of the newest window from the sums."""
    nf = n_w + 1
    C = np.empty((nf, deg, 2))
    for f in range(nf):
        for p in range(deg):
            for k in range(2):
                C[f, p, k] = w_even * E[f, p, k] + w_odd * Od[f, p, k]
        for ci in range(corr_idx.shape[0]):
            j = corr_idx[ci]
            z = 1.0
            for p in range(deg):
                C[f, p, 0] += corr_w[ci] * c_tab[f, j] * z
                C[f, p, 1] += corr_w[ci] * s_tab[f, j] * z
                z *= yw[j]
    n_t = powers.shape[0]
    for i in range(n_w):
        f, ai = i + 1, a[i + 1]
        for col in range(n_unk + 1):
            out[i, col] = 0.0
        # b: exact integrals of w_i over each held interval times u
        ec, es = math.cos(ai * dt), math.sin(ai * dt)
        im_shift = es * U[f, 0] + ec * U[f, 1]  # Im(e^{j a dt} U)
        bu = (im_shift - U[f, 1]) / ai - dt * U[0, 0]
        out[i, n_unk] = bu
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
def sliding_update(x, yk, uk, M, N_rts, n_w, deg, n_unk, dt, a, c_tab, s_tab,
                   rot_c, rot_s, w_even, w_odd, corr_idx, corr_w, powers, orders,
                   S, known, row_w):
    """Update kernel of the sliding modulating-function block.

    State layout: y window, u window (L = M + N_rts each, oldest first),
    count (saturating at L), samples since the last anchor, E, O (nf x deg x
    2 each, nf = n_w + 1), U (nf x 2), the rows of the N_rts - 1 previous
    windows (oldest first, n_w x (n_unk + 1) each), outputs (theta, cond,
    valid). Returns the next state.
    """
    L, nf = M + N_rts, n_w + 1
    xn = x.copy()
    xn[0:L - 1] = x[1:L]
    xn[L - 1] = yk
    xn[L:2 * L - 1] = x[L + 1:2 * L]
    xn[2 * L - 1] = uk
    ic = 2 * L
    count = min(x[ic] + 1.0, float(L))
    xn[ic] = count
    iE = ic + 2
    iO = iE + nf * deg * 2
    iU = iO + nf * deg * 2
    iR = iU + nf * 2
    n_prev = (N_rts - 1) * n_w * (n_unk + 1)
    io = iR + n_prev
    E = x[iE:iO].copy().reshape((nf, deg, 2))
    Od = x[iO:iU].copy().reshape((nf, deg, 2))
    U = x[iU:iR].copy().reshape((nf, 2))
    xn[io:] = 0.0
    if count < M + 1:  # no full window yet
        return xn
    # (count saturates at L >= M + 1: the old count is below M + 1 only at
    # the first full window)
    yw, uw = xn[L - M - 1:L], xn[2 * L - M - 1:2 * L]
    since = x[ic + 1] + 1.0
    if x[ic] < M + 1 or since >= M:  # first full window, or time to re-anchor
        _anchor(yw, uw, M, nf, deg, c_tab, s_tab, E, Od, U)
        since = 0.0
    else:
        _slide(x[L - M - 1], x[2 * L - M - 1], yk, x[2 * L - 1], M, nf, deg,
               c_tab, s_tab, rot_c, rot_s, E, Od, U)
    xn[ic + 1] = since
    xn[iE:iO] = E.ravel()
    xn[iO:iU] = Od.ravel()
    xn[iU:iR] = U.ravel()
    rows = np.empty((n_w, n_unk + 1))
    _rows(yw, M, n_w, deg, n_unk, dt, a, c_tab, s_tab, w_even, w_odd, corr_idx,
          corr_w, powers, orders, S, known, E, Od, U, rows)
    if count >= L:
        Rz = np.zeros((n_unk, n_unk + 1))
        nr = 0
        blk = n_w * (n_unk + 1)
        for win in range(N_rts):
            for i in range(n_w):
                row = np.empty(n_unk + 1)
                for col in range(n_unk + 1):
                    if win < N_rts - 1:
                        row[col] = x[iR + win * blk + i * (n_unk + 1) + col]
                    else:
                        row[col] = rows[i, col]
                    row[col] *= row_w[nr]
                qr_update(Rz, row, 1.0)
                nr += 1
        theta, cond = qr_solve(Rz, n_w * N_rts)
        valid = True
        for j in range(n_unk):
            if not math.isfinite(theta[j]):
                valid = False
        for j in range(n_unk):
            xn[io + j] = theta[j] if valid else 0.0
        xn[io + n_unk] = cond if math.isfinite(cond) else 0.0
        xn[io + n_unk + 1] = 1.0 if valid else 0.0
    if N_rts > 1:  # shift the rows register, newest rows last
        blk = n_w * (n_unk + 1)
        xn[iR:iR + n_prev - blk] = x[iR + blk:iR + n_prev]
        for i in range(n_w):
            for col in range(n_unk + 1):
                xn[iR + n_prev - blk + i * (n_unk + 1) + col] = rows[i, col]
    return xn


@jit
def sliding_sweep(y, u, n_state, M, N_rts, n_w, deg, n_unk, dt, a, c_tab, s_tab,
                  rot_c, rot_s, w_even, w_odd, corr_idx, corr_w, powers, orders, S,
                  known, row_w):
    """Offline: outputs (theta, cond, valid) after each sample."""
    out = np.empty((y.shape[0], n_unk + 2))
    x = np.zeros(n_state)
    for k in range(y.shape[0]):
        x = sliding_update(x, y[k], u[k], M, N_rts, n_w, deg, n_unk, dt, a, c_tab,
                           s_tab, rot_c, rot_s, w_even, w_odd, corr_idx, corr_w,
                           powers, orders, S, known, row_w)
        out[k] = x[n_state - n_unk - 2:]
    return out
