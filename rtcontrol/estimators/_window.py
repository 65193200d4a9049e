"""The offline sweep of a window solve over a recording (`sliding_estimates`).

The blocks keep their windows in their own state (the modulating window
fit: `rtcontrol.estimators._window_fit.window_fit_step`). Alignment: a
block's output at sample k uses the samples up to k-1; the offline row k
uses the samples up to k.
"""

from __future__ import annotations

import numpy as np

__all__ = ["sliding_estimates"]


def sliding_estimates(y, u, L: int, solve, n_out: int) -> np.ndarray:
    """Offline: row k = ``solve`` on samples k-L+1 ... k (NaN before k = L-1)."""
    out = np.full((y.size, n_out), np.nan)
    for k in range(L - 1, y.size):
        out[k] = solve(y[k - L + 1:k + 1], u[k - L + 1:k + 1])
    return out
