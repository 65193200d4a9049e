"""Equations of motion linear in their unknown parameters (Sections 4.2, 5.2.2).

A `Model` is a sum of `Term` s equal to the input u::

    sum_t  coef_t * d^k_t/dt^k_t g_t(x)  =  gain * u

where each g_t is a polynomial in the sensed position x and k_t <= 2. A
term's coefficient is a product of numbers and parameter names; names with a
known value (``Model.known``) are constants, the others are the unknowns the
estimator solves for. At most one unknown may appear in a term (the model is
linear in its unknowns). The input gain is 1 unless ``Model.gain`` names
factors of it; an unknown gain b (the equation ``... = b*u``) is allowed when
a term with a known coefficient fixes the scale of the equation (with every
term's coefficient unknown, multiplying all unknowns by any number would give
the same motion). Built-in models:

- `duffing_model`: eq. (6), x'' + 2D x' + x + eps (a2 x**2 + a3 x**3) = u,
  unknown a2, a3; known D, eps;
- `linear_model`: eq. (1), m x'' + d x' + c x = u, unknown m, d, c;
- `vanderpol_model`: Section 5.2.2, x'' - alpha (1 - x**2) x' + x = u,
  written with -alpha d/dt (x - x**3/3); unknown alpha.

``offset=True`` adds a constant term p0 * 1: a constant force. For a model
linear in x it is also exactly the paper's remedy for a constant sensor
offset o (Section 5.1), with p0 = -c o. In a nonlinear model a sensor offset
is *not* a constant term: substituting x = y - o into x**2 or x**3 creates
extra x and x**2 terms that shift the other coefficients, so p0 then
measures a constant force only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from ._validation import MAX_UNKNOWNS

import numpy as np

from ._jit import jit
from ._validation import check_positive

__all__ = ["Model", "Term", "duffing_force", "duffing_model", "duffing_offset_model",
           "duffing_offset_physical", "linear_model", "vanderpol_model"]


@dataclass(frozen=True)
class Term:
    """One term coef * d^order/dt^order g(x) of a model.

    Attributes
    ----------
    coef : tuple of (str or float)
        Factors of the coefficient: numbers and parameter names.
    order : int
        Derivative order k in {0, 1, 2}.
    g : tuple of float
        Polynomial g(x) by ascending powers: (0, 1) is x, (1,) is 1,
        (0, 1, 0, -1/3) is x - x**3/3.
    """

    coef: tuple
    order: int
    g: tuple

    def __post_init__(self):
        if self.order not in (0, 1, 2):
            raise ValueError(
                f"term order must be 0, 1 or 2; got order={self.order!r}")
        if not self.g or not np.all(np.isfinite(self.g)):
            raise ValueError(f"term g must be finite polynomial coefficients; "
                             f"got g={self.g!r}")

    def names(self) -> tuple:
        return tuple(f for f in self.coef if isinstance(f, str))


@dataclass(frozen=True)
class Model:
    """Sum of terms equal to gain * u; see the module docstring.

    Attributes
    ----------
    terms : tuple of Term
    known : dict
        Values of the parameter names that are known constants.
    name : str
    gain : tuple of (str or float)
        Factors of u's coefficient (numbers and parameter names, as a
        term's `coef`); empty for 1. `parse_model` divides the terms by the
        numbers and known values of the right-hand side, so its models hold
        the unknown gain's name only; the sliding estimators need a gain of
        1 (`batch_estimate` and `refine` take any).
    """

    terms: tuple
    known: dict = field(default_factory=dict)
    name: str = "model"
    gain: tuple = ()

    def __post_init__(self):
        for t in self.terms:
            unknown = [n for n in t.names() if n not in self.known]
            if len(unknown) > 1:
                raise ValueError(
                    f"term {t} has more than one unknown ({', '.join(unknown)}); "
                    "the model must be linear in its unknowns")
        unknown = [f for f in self.gain if isinstance(f, str) and f not in self.known]
        if len(unknown) > 1:
            raise ValueError(f"the input gain has more than one unknown "
                             f"({', '.join(unknown)}); the model must be linear in "
                             "its unknowns")
        if unknown and all(any(n not in self.known for n in t.names())
                           for t in self.terms):
            raise ValueError(
                f"the model must fix the scale: with the unknown input gain "
                f"{unknown[0]}, a term of the left-hand side must have a known "
                "coefficient (e.g. '2e-3*ddx + d*dx + k*x = b*u')")
        if not all(isinstance(f, str) or math.isfinite(float(f)) and float(f) != 0
                   for f in self.gain):
            raise ValueError(f"the input gain's factors must be names or nonzero "
                             f"finite numbers; got gain={self.gain!r}")
        if not self.unknowns:
            raise ValueError("model has no unknown parameter")
        n = len(self.unknowns)
        if n > MAX_UNKNOWNS:
            names = ", ".join(self.unknowns[:3])
            raise ValueError(f"a model must have at most {MAX_UNKNOWNS} unknowns; got "
                             f"{n} unknowns ({names}, ...)")

    @property
    def unknowns(self) -> tuple:
        """Unknown parameter names, in order of first appearance."""
        seen = []
        names = [n for t in self.terms for n in t.names()]
        for n in names + [f for f in self.gain if isinstance(f, str)]:
            if n not in self.known and n not in seen:
                seen.append(n)
        return tuple(seen)

    def _split(self, coef):
        factor, index = 1.0, -1
        for f in coef:
            if isinstance(f, str):
                if f in self.known:
                    factor *= float(self.known[f])
                else:
                    index = self.unknowns.index(f)
            else:
                factor *= float(f)
        return index, factor

    def split(self):
        """Return (unknown index or -1, known factor) for every term."""
        return [self._split(t.coef) for t in self.terms]

    def gain_split(self):
        """(unknown index or -1, known factor) of the input gain."""
        return self._split(self.gain)

    def residual_terms(self, x, dx, ddx, theta):
        """Evaluate sum_t coef_t d^k/dt^k g_t(x) for states and derivatives.

        Parameters
        ----------
        x, dx, ddx : array_like
            Position, velocity, acceleration.
        theta : array_like
            Values of `unknowns`.

        Returns
        -------
        ndarray
            Left-hand side of the model (equals gain * u on a solution).
        """
        x, dx, ddx = (np.asarray(a, float) for a in (x, dx, ddx))
        total = np.zeros(np.broadcast(x, dx, ddx).shape)
        for t, (i, factor) in zip(self.terms, self.split()):
            coef = factor * (theta[i] if i >= 0 else 1.0)
            g = np.polynomial.Polynomial(t.g)
            if t.order == 0:
                val = g(x)
            elif t.order == 1:
                val = g.deriv()(x) * dx
            else:
                val = g.deriv(2)(x) * dx * dx + g.deriv()(x) * ddx
            total = total + coef * val
        return total


X, X2, X3, ONE = (0.0, 1.0), (0.0, 0.0, 1.0), (0.0, 0.0, 0.0, 1.0), (1.0,)


@jit
def duffing_force(x, a2, a3, eps):
    """Nonlinear restoring force eps (a2 x**2 + a3 x**3) of eq. (6).

    The one place of this term: plant, observer and EKF call it.
    """
    return eps * (a2 * x * x + a3 * x * x * x)


def _with_offset(terms, offset):
    return terms + ((Term(("p0",), 0, ONE),) if offset else ())


def duffing_model(D: float = 0.1, eps: float = 0.01, *, offset: bool = False) -> Model:
    """Modified Duffing oscillator (6); unknown a2, a3 (and p0).

    Raises ValueError unless `D` and `eps` are positive and finite.
    """
    check_positive("D", D)
    check_positive("eps", eps)
    terms = (
        Term((1.0,), 2, X),
        Term((2.0, "D"), 1, X),
        Term((1.0,), 0, X),
        Term(("eps", "a2"), 0, X2),
        Term(("eps", "a3"), 0, X3),
    )
    return Model(_with_offset(terms, offset), {"D": D, "eps": eps}, "duffing")


def duffing_offset_model(D: float = 0.1, eps: float = 0.01) -> Model:
    """Eq. (6) sensed with an offset o, y = x + o; unknown k1, b2, a3, p0.

    Substituting x = y - o into (6) gives
    y'' + 2D y' + k1 y + eps (b2 y**2 + a3 y**3) + p0 = u with free
    coefficients k1 = 1 + eps (3 a3 o**2 - 2 a2 o), b2 = a2 - 3 a3 o and
    p0 = -o + eps (a2 o**2 - a3 o**3): linear in the unknowns, so the
    modulating-function estimator solves for them as for (6), and
    `duffing_offset_physical` recovers (a2, a3, o).
    """
    check_positive("D", D)
    check_positive("eps", eps)
    terms = (
        Term((1.0,), 2, X),
        Term((2.0, "D"), 1, X),
        Term(("k1",), 0, X),
        Term(("eps", "b2"), 0, X2),
        Term(("eps", "a3"), 0, X3),
        Term(("p0",), 0, ONE),
    )
    return Model(terms, {"D": D, "eps": eps}, "duffing_offset")


@jit
def duffing_offset_physical(b2: float, a3: float, p0: float, eps: float):
    """(a2, a3, o) from the coefficients of `duffing_offset_model`.

    o solves p0 = -o + eps (a2 o**2 - a3 o**3) with a2 = b2 + 3 a3 o, by
    fixed-point iteration from o = -p0 (a contraction while eps |a| |o| is
    small: the weak nonlinearity (6) assumes eps |a| A**2 <= 1/2); NaN if
    it has not converged to 1e-14 in 50 iterations (the caller then has no
    valid estimate).
    """
    o = -p0
    a2 = b2 + 3.0 * a3 * o
    for _ in range(50):
        o_next = -p0 + eps * (a2 * o * o - a3 * o * o * o)
        a2 = b2 + 3.0 * a3 * o_next
        if abs(o_next - o) <= 1e-14 * max(1.0, abs(o)):
            return a2, a3, o_next
        o = o_next
    return math.nan, math.nan, math.nan  # no contraction: no estimate


def linear_model(*, offset: bool = False) -> Model:
    """Linear oscillator (1); unknown m, d, c (and p0)."""
    terms = (Term(("m",), 2, X), Term(("d",), 1, X), Term(("c",), 0, X))
    return Model(_with_offset(terms, offset), {}, "linear")


def vanderpol_model(*, offset: bool = False) -> Model:
    """Van der Pol oscillator (Section 5.2.2); unknown alpha (and p0)."""
    terms = (
        Term((1.0,), 2, X),
        Term((-1.0, "alpha"), 1, (0.0, 1.0, 0.0, -1.0 / 3.0)),
        Term((1.0,), 0, X),
    )
    return Model(_with_offset(terms, offset), {}, "vanderpol")
