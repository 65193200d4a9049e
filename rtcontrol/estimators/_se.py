"""Standard errors on a block's outputs: the one convention of every estimator.

Each estimator outputs, after ``(<p>_hat..., cond, valid)``, the standard
error ``<p>_se`` of each raw estimate (same units as ``<p>_hat``) from its
own information: the output-error fit's Gauss-Newton Jacobian,
the ARX least-squares covariance, the modulating-function rows' covariance,
the EKF's P. A direction the data do not identify (Section 5.1) has an
unbounded standard error.

A python-control signal must be finite: `control.interconnect` multiplies
every output by its connection weight, and 0 * inf = NaN. So a block writes
an unbounded (or not computable) standard error as `SE_UNBOUNDED`, and
`rtcontrol.loops.results.TrackingResult` reads it back as inf (and as NaN where
the estimate itself is not valid, like ``<p>_hat``).
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import jit

__all__ = ["SE_UNBOUNDED", "bounded_se", "read_se"]

#: Stand-in for an unbounded standard error on a signal (finite: 0 * 1e300 = 0).
SE_UNBOUNDED = 1e300


@jit
def bounded_se(se: float) -> float:
    """`se` as a block writes it: NaN, inf or above `SE_UNBOUNDED` -> SE_UNBOUNDED."""
    if math.isfinite(se) and se < SE_UNBOUNDED:
        return abs(se)
    return SE_UNBOUNDED


def read_se(values) -> np.ndarray:
    """Standard errors as a signal carries them -> as a user reads them: a
    copy with `SE_UNBOUNDED` as inf."""
    out = np.array(values, float)
    out[out >= SE_UNBOUNDED] = np.inf
    return out
