"""Parameter estimators: kernels, python-control blocks, offline paths."""

from ._fading import fading_weights, weighted_lstsq, window_rows
from .arx import (
    arx_estimator,
    arx_from_physical,
    arx_solve,
    arx_to_physical,
    estimate_linear,
)
from .modulating import (
    cosine_weights,
    estimate_modulating,
    modulating_estimator,
    modulating_plan,
    modulating_solve,
    quadrature_weights,
)
from .output_error import (
    estimate_output_error,
    mc_identified,
    oe_estimator,
    oe_residual,
    oe_step,
)

__all__ = [
    "arx_estimator",
    "arx_from_physical",
    "arx_solve",
    "arx_to_physical",
    "cosine_weights",
    "estimate_linear",
    "estimate_modulating",
    "estimate_output_error",
    "fading_weights",
    "mc_identified",
    "modulating_estimator",
    "modulating_plan",
    "modulating_solve",
    "oe_estimator",
    "oe_residual",
    "oe_step",
    "quadrature_weights",
    "weighted_lstsq",
    "window_rows",
]
