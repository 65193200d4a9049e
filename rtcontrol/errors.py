"""Errors of the simulation drivers, importable without the numerical stack."""

from __future__ import annotations

__all__ = ["SimulationError", "check_finite_signals"]


class SimulationError(RuntimeError):
    """A loop simulation failed; the message says when and what."""

    def __init__(self, t0: float, t1: float, cause: Exception):
        super().__init__(f"simulation failed between t={t0:.6g} and t={t1:.6g}: "
                         f"{type(cause).__name__}: {cause}")
        self.t0, self.t1, self.cause = t0, t1, cause


def check_finite_signals(Y, times, labels, t0: float, t1: float, engine: str,
                         exempt=("y",)) -> None:
    """Raise `SimulationError` naming the first sample and signal of `Y`
    (signals x samples, rows named `labels`) that is not finite; the
    `exempt` signals may be NaN (y where a sample is lost)."""
    import numpy as np

    bad = ~np.isfinite(Y)
    for name in exempt:
        if name in labels:
            bad[list(labels).index(name)] = False
    if not bad.any():
        return
    k = int(np.flatnonzero(bad.any(axis=0))[0])
    name = list(labels)[int(np.flatnonzero(bad[:, k])[0])]
    raise SimulationError(t0, t1, FloatingPointError(
        f"non-finite signal at t={times[k]:.6g} ({name}, {engine} engine)"))
