"""Levenberg-Marquardt with accept/reject and Marquardt's diagonal scaling.

The one minimiser of the simulation-error fits (`rtcontrol.design.refine`,
the initial state of `rtcontrol.design.identification.validate`): the
caller evaluates the cost with what its step needs (the Gauss-Newton
system, or its parts), and solves the damped system; this loop accepts a
step that lowers the cost and relaxes the damping, or raises the damping
and retries.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["levenberg_marquardt"]


def levenberg_marquardt(x, evaluate, step, *, max_iter: int, report=None):
    """Minimise a sum of squares from `x`.

    Parameters
    ----------
    x : ndarray
        Start.
    evaluate : callable
        ``evaluate(x) -> (cost, parts)``: the cost (inf where x cannot be
        evaluated, e.g. a simulation diverges) and what `step` needs.
    step : callable
        ``step(parts, lam) -> dx``: the step of the Gauss-Newton system with
        its diagonal times (1 + lam); may raise `numpy.linalg.LinAlgError`
        (the step is then refused and the damping raised).
    max_iter : int
        Accepted steps at most.
    report : callable, optional
        ``report(n_iter, cost)`` after every accepted step.

    Returns
    -------
    x, cost, parts, n_iter, converged
        `converged` is False if `max_iter` steps were taken without the
        cost settling (relative decrease <= 1e-12, or steps <= 1e-9 of x);
        True also where no step lowers the cost at the largest damping.

    Raises
    ------
    ValueError
        If the cost at the start is not finite.
    """
    cost, parts = evaluate(x)
    if not math.isfinite(cost):
        raise ValueError("the cost cannot be evaluated at the start")
    lam, n_iter = 1e-3, 0
    while n_iter < max_iter:
        new = math.inf
        while lam <= 1e12:
            try:
                dx = step(parts, lam)
                new, trial = evaluate(x + dx)
            except np.linalg.LinAlgError:
                new = math.inf
            if new <= cost:
                break
            lam *= 4.0
        if new > cost:  # no step lowers the cost: a minimum
            return x, cost, parts, n_iter, True
        n_iter += 1
        gain = (cost - new) / max(cost, 1e-300)
        x, cost, parts = x + dx, new, trial
        lam = max(lam / 3.0, 1e-9)
        if report is not None:
            report(n_iter, cost)
        if gain <= 1e-12 or np.all(np.abs(dx) <= 1e-9 * (np.abs(x) + 1e-300)):
            return x, cost, parts, n_iter, True
    return x, cost, parts, n_iter, False
