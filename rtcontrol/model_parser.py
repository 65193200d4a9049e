"""Parse a model equation written as text into a `Model` (Sections 4.2, 5.2.2).

``parse_model("m*ddx + d*dx + k1*x + k3*x^3 + p0 = u")`` returns the `Model`
with unknowns m, d, k1, k3, p0. The text is read by a small tokenizer and a
recursive-descent parser; it is never evaluated as Python.

Grammar (whitespace between tokens is ignored)::

    equation := side '=' rhs
    side     := [sign] term (sign term)*          sign := '+' | '-'
    term     := factor ('*' factor)*
    factor   := NUMBER | NAME | basis
    basis    := 'x' ['^' INT] | 'dx' ['^' INT] | 'ddx' ['^' INT]
    rhs      := [sign] factor ('*' factor)*   with u once, numbers, at most
                                              one unknown name, no basis

NUMBER is an unsigned decimal, ``2``, ``0.5``, ``.5``, ``1e-3``, ``2.5E+2``;
INT is an unsigned integer >= 1; NAME is ``[A-Za-z_][A-Za-z0-9_]*`` other
than the reserved words x, dx, ddx, u (and d...dx, rejected as a derivative of
order 3 or more). The factors of a term multiply; the product of its bases
must be one of

=================  =====  ======================
written            order  g(x)
=================  =====  ======================
(no basis)         0      1   (constant term)
``x``, ``x^n``     0      x**n
``dx``             1      x
``x^n*dx``         1      x**(n+1)/(n+1)  (d/dt of it is x**n dx)
``ddx``            2      x
=================  =====  ======================

``x*x`` is read as ``x^2`` and ``x*dx`` as ``x^1*dx``. Products such as
``dx^2``, ``x*ddx`` or ``dx*ddx`` are refused: their weighted integrals cannot
be integrated by parts into functions of the sensed position x alone
(Section 5.2.2). The powers of x in a term may add up to at most `MAX_POWER`.

Signs and numbers multiply into one leading number of the term's coefficient,
which is left out when it is 1 and the term has a name (``-2*D*dx`` gives
``Term((-2.0, 'D'), 1, (0.0, 1.0))``, ``m*ddx`` gives ``Term(('m',), 2, ...)``,
``ddx`` gives ``Term((1.0,), 2, ...)``). Names are unknowns unless given in
`known`; a term may hold at most one unknown, once. A right-hand side
``k*u`` with a number k divides every coefficient by k, so u's coefficient is
1. An unknown input gain, ``b*u`` (or ``k*b*u``), is an unknown of the model
(`Model.gain`) when a term of the left-hand side has a numeric or known
coefficient, which fixes the scale (``2e-3*ddx + d*dx + k*x = b*u``); with
every coefficient unknown (``m*ddx + d*dx + k*x = b*u``) any multiple of the
unknowns describes the same motion, and the model is refused.

Every refusal raises `ModelSyntaxError`, a `ValueError`, with a one-line
message that quotes the offending text and, for syntax errors, the column
(1-based character position).
"""

from __future__ import annotations

import math
import string
from collections.abc import Mapping
from dataclasses import dataclass
from numbers import Real

from ._validation import _show
from .models import Model, Term

__all__ = ["MAX_POWER", "MAX_TEXT", "ModelSyntaxError", "names_in", "parse_model"]

#: Largest total power of x in one term (x^n, or x^n*dx with g of degree n+1).
MAX_POWER = 32
#: Longest model text in characters (an equation of a few dozen terms fits
#: in a few hundred).
MAX_TEXT = 10_000

RESERVED = ("x", "dx", "ddx", "u")

_SUPPORTED = "supported: ddx, dx, x, x^n, x^n*dx, constants"
_LINEAR = "the model must be linear in its unknowns"
_DIGITS = frozenset(string.digits)
_NAME_START = frozenset(string.ascii_letters + "_")
_NAME_REST = _NAME_START | _DIGITS
_SPACE = frozenset(" \t\r\n\f\v")
_OPERATORS = frozenset("+-*^=")
_BASES = ("x", "dx", "ddx")
_HINTS = {
    "/": "division is not supported; write the reciprocal, e.g. 0.5*u",
    "(": "parentheses are not supported; expand the product, "
         "e.g. -alpha*dx + alpha*x^2*dx",
    ")": "parentheses are not supported; expand the product, "
         "e.g. -alpha*dx + alpha*x^2*dx",
}


class ModelSyntaxError(ValueError):
    """A model text that cannot be read or is not a supported model.

    Attributes
    ----------
    text : str or None
        The whole model text.
    column : int or None
        1-based position of the offending character, where one applies.
    """

    def __init__(self, message: str, *, text: str | None = None,
                 column: int | None = None):
        super().__init__(message)
        self.text = text
        self.column = column


@dataclass(frozen=True)
class _Token:
    kind: str  # "num", "name", or the operator character itself
    text: str
    start: int

    @property
    def end(self) -> int:
        return self.start + len(self.text)


@dataclass
class _Factor:
    kind: str  # "num", "param", "x", "dx", "ddx", "u" or "high" (d..dx)
    token: _Token
    value: float = 1.0
    power: int = 1
    end: int = 0

    @property
    def start(self) -> int:
        return self.token.start


def _is_name(s: str) -> bool:
    return bool(s) and s[0] in _NAME_START and all(c in _NAME_REST for c in s)


def _high_derivative_order(name: str) -> int:
    """Order of a name d...dx with three or more d's, else 0."""
    if len(name) >= 4 and name[-1] == "x" and set(name[:-1]) == {"d"}:
        return len(name) - 1
    return 0


def _scan_number(text: str, i: int) -> int:
    """End of the unsigned decimal number starting at `i`."""
    n = len(text)
    j = i
    while j < n and text[j] in _DIGITS:
        j += 1
    if j < n and text[j] == ".":
        j += 1
        while j < n and text[j] in _DIGITS:
            j += 1
    if j < n and text[j] in "eE":
        k = j + 1
        if k < n and text[k] in "+-":
            k += 1
        if k < n and text[k] in _DIGITS:
            while k < n and text[k] in _DIGITS:
                k += 1
            j = k
    return j


def _tokenize(text: str) -> list:
    tokens = []
    i, n = 0, len(text)
    while i < n:
        c = text[i]
        if c in _SPACE:
            i += 1
        elif c in _NAME_START:
            j = i + 1
            while j < n and text[j] in _NAME_REST:
                j += 1
            tokens.append(_Token("name", text[i:j], i))
            i = j
        elif c in _DIGITS or (c == "." and i + 1 < n and text[i + 1] in _DIGITS):
            j = _scan_number(text, i)
            tokens.append(_Token("num", text[i:j], i))
            i = j
        elif c == "*" and i + 1 < n and text[i + 1] == "*":
            raise ModelSyntaxError(
                f"'**' at column {i + 1} is not supported; write powers as x^n; "
                f"got {text!r}", text=text, column=i + 1)
        elif c in _OPERATORS:
            tokens.append(_Token(c, c, i))
            i += 1
        else:
            hint = f"; {_HINTS[c]}" if c in _HINTS else ""
            raise ModelSyntaxError(
                f"unexpected character {c!r} at column {i + 1}{hint}; got {text!r}",
                text=text, column=i + 1)
    return tokens


def _describe(tok) -> str:
    return "end of input" if tok is None else repr(tok.text)


class _Parser:
    def __init__(self, text: str, tokens: list):
        self.text = text
        self.tokens = tokens
        self.i = 0

    # -- helpers -------------------------------------------------------------
    def peek(self):
        return self.tokens[self.i] if self.i < len(self.tokens) else None

    def fail(self, message: str, column: int | None = None):
        raise ModelSyntaxError(message, text=self.text, column=column)

    def column(self, tok) -> int:
        return len(self.text) + 1 if tok is None else tok.start + 1

    def where(self, tok) -> str:
        return "at end of input" if tok is None else f"at column {tok.start + 1}"

    def snippet(self, factors) -> str:
        return self.text[factors[0].start:factors[-1].end]

    # -- grammar -------------------------------------------------------------
    def side(self) -> list:
        """Terms of the left-hand side, as (sign, factors), up to the '='."""
        tok = self.peek()
        if tok is not None and tok.kind == "=":
            self.fail(f"left-hand side is empty before '=' at column "
                      f"{tok.start + 1}; expected e.g. 'm*ddx + k*x = u'; "
                      f"got {self.text!r}", tok.start + 1)
        terms, sign, op = [], 1.0, None
        if tok is not None and tok.kind in ("+", "-"):
            sign, op = (-1.0 if tok.kind == "-" else 1.0), tok
            self.i += 1
        while True:
            factors = self.product(op, "a term")
            terms.append((sign, factors))
            tok = self.peek()
            if tok is None or tok.kind == "=":
                return terms
            if tok.kind in ("+", "-"):
                sign, op = (-1.0 if tok.kind == "-" else 1.0), tok
                self.i += 1
                continue
            self.unexpected_after(factors, tok)

    def unexpected_after(self, factors, tok):
        last = self.text[factors[-1].start:factors[-1].end]
        if tok.kind in ("num", "name"):
            self.fail(f"missing operator between {last!r} and {tok.text!r} at "
                      f"column {tok.start + 1}; got {self.text!r}", tok.start + 1)
        self.fail(f"unexpected {tok.text!r} after {last!r} at column "
                  f"{tok.start + 1}; got {self.text!r}", tok.start + 1)

    def product(self, op, what: str) -> list:
        """factor ('*' factor)*; `op` is the token before it (for messages)."""
        factors = []
        while True:
            tok = self.peek()
            if tok is None or tok.kind not in ("num", "name"):
                after = ("" if op is None
                         else f" after {op.text!r} at column {op.start + 1}")
                self.fail(f"expected {what}{after}; got {_describe(tok)} "
                          f"{self.where(tok)} in {self.text!r}", self.column(tok))
            self.i += 1
            factor = self.factor(tok)
            nxt = self.peek()
            if nxt is not None and nxt.kind == "^":
                self.power(factor, nxt)
            factors.append(factor)
            nxt = self.peek()
            if nxt is None or nxt.kind != "*":
                return factors
            op, what = nxt, "a factor"
            self.i += 1

    def factor(self, tok) -> _Factor:
        if tok.kind == "num":
            value = float(tok.text)  # the text matched the unsigned-decimal scan
            if not math.isfinite(value):
                self.fail(f"number {tok.text!r} at column {tok.start + 1} is too "
                          f"large for a float; got {self.text!r}", tok.start + 1)
            return _Factor("num", tok, value=value, end=tok.end)
        name = tok.text
        if name in _BASES or name == "u":
            kind = name
        elif _high_derivative_order(name):
            kind = "high"
        else:
            kind = "param"
        return _Factor(kind, tok, end=tok.end)

    def power(self, factor: _Factor, caret: _Token):
        self.i += 1
        base = factor.token.text
        if factor.kind not in ("x", "dx", "ddx", "high"):
            nxt = self.peek()
            end = caret.end if nxt is None else nxt.end
            self.fail(f"'^' may only follow x, dx or ddx; got "
                      f"{self.text[factor.start:end]!r} at column {caret.start + 1}"
                      f" in {self.text!r}", caret.start + 1)
        tok = self.peek()
        ok = tok is not None and tok.kind == "num" and set(tok.text) <= _DIGITS
        digits = tok.text.lstrip("0") if ok else ""
        if not ok or not digits:
            end = caret.end
            if tok is not None and tok.kind in ("num", "name"):
                end = tok.end
            elif tok is not None and tok.kind in ("+", "-"):
                after = self.tokens[self.i + 1] if self.i + 1 < len(self.tokens) \
                    else None
                end = after.end if after is not None and after.kind == "num" \
                    else tok.end
            self.fail(f"exponent of {base} must be an integer >= 1; got "
                      f"{self.text[factor.start:end]!r} at column {caret.start + 2}"
                      f" in {self.text!r}", caret.start + 2)
        if len(digits) > 4:
            self.fail(f"exponent of {base} is too large; got "
                      f"{self.text[factor.start:tok.end]!r} at column "
                      f"{caret.start + 2} in {self.text!r}", caret.start + 2)
        self.i += 1
        factor.power = int(digits)
        factor.end = tok.end

    def rhs(self, eq: _Token):
        """Parse the right-hand side after `eq`: (u's number, its names)."""
        tok = self.peek()
        if tok is None:
            self.fail(f"right-hand side is missing after '=' at column "
                      f"{eq.start + 1}; expected u or NUMBER*u; got {self.text!r}",
                      eq.start + 1)
        sign, op = 1.0, eq
        if tok.kind in ("+", "-"):
            sign, op = (-1.0 if tok.kind == "-" else 1.0), tok
            self.i += 1
        factors = self.product(op, "u or NUMBER*u")
        written = self.text[eq.end:].strip()
        if self.peek() is not None:
            self.fail(f"right-hand side must be a single term 'u', 'NUMBER*u' or "
                      f"'b*u'; got {written!r} in {self.text!r}", eq.end + 1)
        kinds = [f.kind for f in factors]
        has_basis = any(k in ("x", "dx", "ddx", "high") for k in kinds)
        if kinds.count("u") != 1 or has_basis:
            self.fail(f"right-hand side must be 'u', 'NUMBER*u' or 'b*u'; got "
                      f"{written!r} in {self.text!r}")
        gain = sign * math.prod(f.value for f in factors if f.kind == "num")
        if gain == 0 or not math.isfinite(gain):
            self.fail(f"u's coefficient must be nonzero and finite; got {written!r}")
        names = tuple(f.token.text for f in factors if f.kind == "param")
        return gain, names, written

def _classify(parser: _Parser, factors: list):
    """(order, g) of a term's bases; refuse what cannot be integrated by parts."""
    term = parser.snippet(factors)
    col = factors[0].start + 1
    kinds = [f.kind for f in factors]
    if "u" in kinds:
        parser.fail(f"term {term!r} contains u, which may appear only on the "
                    f"right-hand side, as '... = u'; got {parser.text!r}", col)
    for f in factors:
        if f.kind == "high":
            order = _high_derivative_order(f.token.text)
            parser.fail(f"term {term!r} is not supported: {f.token.text} is a "
                        f"derivative of order {order}, and model terms are at most "
                        f"second order; {_SUPPORTED}", col)
    p = sum(f.power for f in factors if f.kind == "x")
    n_dx = sum(f.power for f in factors if f.kind == "dx")
    n_ddx = sum(f.power for f in factors if f.kind == "ddx")
    reason = None
    if n_dx >= 2:
        reason = f"dx^{n_dx}"
    elif n_ddx >= 2:
        reason = f"ddx^{n_ddx}"
    elif n_ddx and n_dx:
        reason = "dx*ddx"
    elif n_ddx and p:
        reason = "x*ddx" if p == 1 else f"x^{p}*ddx"
    if reason:
        parser.fail(f"term {term!r} is not supported: {reason} cannot be integrated "
                    "by parts into a function of x alone (Section 5.2.2); "
                    f"{_SUPPORTED}", col)
    if p > MAX_POWER:
        parser.fail(f"term {term!r} is not supported: the power of x must be at "
                    f"most {MAX_POWER}; got x^{p}", col)
    if n_ddx:
        return 2, (0.0, 1.0)
    if n_dx:
        return 1, (0.0,) * (p + 1) + (1.0 / (p + 1),)
    return 0, (0.0,) * p + (1.0,)


def _check_known(known) -> dict:
    if known is None:
        return {}
    if not isinstance(known, Mapping):
        raise TypeError("known must be a mapping of parameter names to numbers; "
                        f"got known={_show(known)}")
    out = {}
    for key, value in known.items():
        if (not isinstance(key, str) or not _is_name(key) or key in RESERVED
                or _high_derivative_order(key)):
            raise ValueError("known must map parameter names (not x, dx, ddx, u) "
                             f"to numbers; got the key {key!r}")
        if isinstance(value, bool) or not isinstance(value, Real):
            raise TypeError(f"known[{key!r}] must be a real number; "
                            f"got known[{key!r}]={_show(value)}")
        if not math.isfinite(float(value)):
            raise ValueError(f"known[{key!r}] must be finite; "
                             f"got known[{key!r}]={_show(value)}")
        out[key] = value
    return out


def parse_model(text: str, *, known: Mapping | None = None,
                name: str = "model") -> Model:
    """Read a model equation such as ``"m*ddx + d*dx + c*x = u"``.

    Parameters
    ----------
    text : str
        The equation; see the module docstring for the grammar.
    known : mapping, optional
        Values of parameter names that are known constants, as in
        `Model.known`; every other name is an unknown.
    name : str
        Name of the returned model.

    Returns
    -------
    Model
        With u's coefficient scaled to 1.

    Raises
    ------
    ModelSyntaxError
        (a ValueError) if the text does not follow the grammar, uses a product
        that cannot be integrated by parts into functions of x, is nonlinear
        in its unknowns, does not fix the scale (``b*u`` with every
        coefficient unknown), or has no unknown.
    TypeError
        If `text` or `name` is not a string, or a `known` value not a number.
    """
    if not isinstance(text, str):
        raise TypeError(f"text must be a string; got text={_show(text)}")
    if not isinstance(name, str):
        raise TypeError(f"name must be a string; got name={_show(name)}")
    known = _check_known(known)
    if len(text) > MAX_TEXT:
        raise ModelSyntaxError(f"model text must be at most {MAX_TEXT} characters; "
                               f"got {len(text)}")
    if not text.strip():
        raise ModelSyntaxError("model text is empty; expected e.g. "
                               f"'m*ddx + d*dx + c*x = u'; got {text!r}", text=text)
    tokens = _tokenize(text)
    equals = [t for t in tokens if t.kind == "="]
    if not equals:
        raise ModelSyntaxError(f"model must have the form '... = u'; no '=' in "
                               f"{text!r}", text=text)
    if len(equals) > 1:
        col = equals[1].start + 1
        raise ModelSyntaxError(f"model must contain exactly one '='; got a second "
                               f"'=' at column {col} in {text!r}",
                               text=text, column=col)

    parser = _Parser(text, tokens)
    lhs = parser.side()
    eq = parser.peek()
    parser.i += 1
    gain, gain_names, written = parser.rhs(eq)
    gain *= math.prod(float(known[n]) for n in gain_names if n in known)
    if gain == 0 or not math.isfinite(gain):
        parser.fail(f"u's coefficient must be nonzero and finite; got {written!r} "
                    "with the known values")

    raw, unknowns = [], []
    for sign, factors in lhs:
        term = parser.snippet(factors)
        col = factors[0].start + 1
        order, g = _classify(parser, factors)
        names = [f.token.text for f in factors if f.kind == "param"]
        free = [n for n in names if n not in known]
        distinct = list(dict.fromkeys(free))
        if len(distinct) > 1:
            count = "two" if len(distinct) == 2 else str(len(distinct))
            parser.fail(f"term {term!r} has {count} unknown coefficients "
                        f"{', '.join(distinct)}; {_LINEAR}", col)
        if len(free) > len(distinct):
            parser.fail(f"term {term!r} has the unknown {distinct[0]} more than "
                        f"once; {_LINEAR}", col)
        number = sign * math.prod(f.value for f in factors if f.kind == "num")
        number = number / gain if math.isfinite(number) else number
        if not math.isfinite(number):
            parser.fail(f"coefficient of term {term!r} is too large for a float", col)
        if number == 0:
            parser.fail(f"term {term!r} has a zero coefficient (or one that "
                        "underflows); drop the term", col)
        coef = tuple(names) if number == 1.0 and names else (number, *names)
        raw.append(Term(coef, order, g))
        unknowns.extend(distinct)
    free = [n for n in gain_names if n not in known]
    if len(free) > 1 or len(set(free)) < len(free):
        parser.fail(f"u's coefficient {written!r} has more than one unknown factor; "
                    f"{_LINEAR}")
    if free and all(any(n not in known for n in term.names()) for term in raw):
        parser.fail(f"the model must fix the scale: with the unknown input gain "
                    f"{free[0]}, a term of the left-hand side needs a numeric (or "
                    f"known) coefficient, e.g. '2e-3*ddx + d*dx + k*x = {free[0]}*u'; "
                    f"got {text!r}")
    unknowns.extend(free)
    if not unknowns:
        parser.fail(f"model has no unknown parameter; got {text!r}")
    return Model(tuple(raw), known, name, tuple(free))


def names_in(text: str) -> tuple:
    """The parameter names a model text uses, both sides, in order of
    appearance (known or not; x, dx, ddx and u are not names)."""
    names = []
    for tok in _tokenize(text):
        if (tok.kind == "name" and tok.text not in RESERVED
                and not _high_derivative_order(tok.text) and tok.text not in names):
            names.append(tok.text)
    return tuple(names)
