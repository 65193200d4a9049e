"""Valid values of the blocks' string settings, without the numerical stack.

The blocks own these choices and re-export them (`rtcontrol.blocks.controllers.AUX`,
`rtcontrol.estimators.arx.CONVERSIONS`, ...); they are written here so that
`rtcontrol.loops.scenarios`, and through it the command line's argument checks,
can validate a setting without importing python-control or scipy.
"""

from __future__ import annotations

__all__ = ["AUX", "CONVERSIONS", "FORMS", "INPUTS", "OBSERVERS", "QUADRATURES", "SOLVERS"]

#: Controllers: form of the Duffing excitation (Section 4.1)
FORMS = ("exact", "paper")
#: Controllers: auxiliary excitation added to the matching one
AUX = ("none", "steps", "tone")
#: Linear loop: the state observer the excitation is designed from, or none
#: (the paper's observer-free variant, Section 6)
OBSERVERS = ("luenberger", "none")
#: ARX estimator: conversion of the ARX coefficients to (m, d, c)
CONVERSIONS = ("zoh", "tustin")
#: Modulating estimator: quadrature of the x integrals, model of the input
#: between samples, least-squares solver
QUADRATURES = ("simpson", "trapezoid")
INPUTS = ("zoh", "interpolate")
SOLVERS = ("ls", "gls")
