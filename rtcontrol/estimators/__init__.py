"""Parameter estimators: kernels, python-control blocks, offline paths."""

from .arx import (
    arx_estimator,
    arx_from_physical,
    arx_solve,
    arx_to_physical,
    estimate_linear,
)
from ._fading import fading_weights, weighted_lstsq, window_rows

__all__ = [
    "arx_estimator",
    "arx_from_physical",
    "arx_solve",
    "arx_to_physical",
    "estimate_linear",
    "fading_weights",
    "weighted_lstsq",
    "window_rows",
]
