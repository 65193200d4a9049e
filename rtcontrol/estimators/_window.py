"""Sliding windows of (y, u): the shared shape of the window estimators.

Both the ARX (Section 3.2) and the modulating-function (Section 4.2)
estimators solve a small problem on the last L samples of y and u. This
module holds that plumbing once: the shift registers in a block's state
(`shift_in`), the python-control block around a window kernel
(`window_estimator`) and the offline sweep over a recording
(`sliding_estimates`). Alignment: the block's output at sample k uses the
samples up to k-1; the offline row k uses the samples up to k.
"""

from __future__ import annotations

import control as ct
import numpy as np

__all__ = ["shift_in", "sliding_estimates", "window_estimator"]


def shift_in(x, xn, L: int, y: float, u: float) -> None:
    """Write into `xn` the windows of `x` shifted by one with (y, u) appended.

    Layout: x[0:L] holds y, x[L:2L] holds u, oldest first.
    """
    xn[0:L - 1], xn[L - 1] = x[1:L], y
    xn[L:2 * L - 1], xn[2 * L - 1] = x[L + 1:2 * L], u


def window_estimator(dt: float, L: int, solve, outputs, *, name: str,
                     kwargs: dict) -> ct.NonlinearIOSystem:
    """Block running ``solve(y_window, u_window)`` once per sample.

    `solve` returns the output vector (estimates, cond, valid); until L
    samples were seen the outputs are 0 (valid = 0). State: the windows, the
    sample count, the outputs; the output function only reads the state.
    """
    ic = 2 * L

    def updfcn(t, x, u, params):
        xn = np.empty_like(x)
        shift_in(x, xn, L, u[0], u[1])
        xn[ic] = count = min(x[ic] + 1, L)
        xn[ic + 1:] = solve(xn[:L], xn[L:2 * L]) if count >= L else 0.0
        return xn

    def outfcn(t, x, u, params):
        return x[ic + 1:]

    kwargs.setdefault("inputs", ["y", "u"])
    kwargs.setdefault("outputs", list(outputs))
    states = ([f"y_win[{j}]" for j in range(L)] + [f"u_win[{j}]" for j in range(L)]
              + ["count"] + list(outputs))
    return ct.nlsys(updfcn, outfcn, dt=dt, name=name, states=states, **kwargs)


def sliding_estimates(y, u, L: int, solve, n_out: int) -> np.ndarray:
    """Offline: row k = ``solve`` on samples k-L+1 ... k (NaN before k = L-1)."""
    out = np.full((y.size, n_out), np.nan)
    for k in range(L - 1, y.size):
        out[k] = solve(y[k - L + 1:k + 1], u[k - L + 1:k + 1])
    return out
