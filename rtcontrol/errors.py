"""Errors of the simulation drivers, importable without the numerical stack."""

from __future__ import annotations

__all__ = ["SimulationError"]


class SimulationError(RuntimeError):
    """A loop simulation failed; the message says when and what."""

    def __init__(self, t0: float, t1: float, cause: Exception):
        super().__init__(f"simulation failed between t={t0:.6g} and t={t1:.6g}: "
                         f"{type(cause).__name__}: {cause}")
        self.t0, self.t1, self.cause = t0, t1, cause
