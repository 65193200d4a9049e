"""Tests of rtcontrol.model_parser: text -> Model."""

import inspect
import re
import string

import numpy as np
import pytest

from rtcontrol import model_parser
from rtcontrol.model_parser import MAX_POWER, ModelSyntaxError, parse_model
from rtcontrol.models import (
    Model,
    Term,
    duffing_model,
    linear_model,
    vanderpol_model,
)

# g polynomials written out by hand (ascending powers)
ONE = (1,)
X = (0, 1)
X2 = (0, 0, 1)
X3 = (0, 0, 0, 1)


# -- examples that must parse -----------------------------------------------------

EXAMPLES = [
    pytest.param(
        "m*ddx + d*dx + k1*x + k3*x^3 + p0 = u",
        (Term(("m",), 2, X), Term(("d",), 1, X), Term(("k1",), 0, X),
         Term(("k3",), 0, X3), Term(("p0",), 0, ONE)),
        ("m", "d", "k1", "k3", "p0"),
        id="linear-cubic-offset"),
    pytest.param(
        "ddx + 0.2*dx + x + 0.01*a2*x^2 + 0.01*a3*x^3 = u",
        (Term((1.0,), 2, X), Term((0.2,), 1, X), Term((1.0,), 0, X),
         Term((0.01, "a2"), 0, X2), Term((0.01, "a3"), 0, X3)),
        ("a2", "a3"),
        id="duffing-numeric"),
    pytest.param(
        "ddx - alpha*dx + alpha*x^2*dx + x = u",
        (Term((1.0,), 2, X), Term((-1.0, "alpha"), 1, X),
         Term(("alpha",), 1, (0, 0, 0, 1 / 3)), Term((1.0,), 0, X)),
        ("alpha",),
        id="vanderpol"),
    pytest.param(
        "2*m*ddx + c*x = 2*u",
        (Term(("m",), 2, X), Term((0.5, "c"), 0, X)),
        ("m", "c"),
        id="rhs-number-divides"),
    pytest.param(
        "-2*D*dx + x = u",
        (Term((-2.0, "D"), 1, (0.0, 1.0)), Term((1.0,), 0, X)),
        ("D",),
        id="leading-minus"),
    pytest.param(
        "0.01*a2*x^2 = u",
        (Term((0.01, "a2"), 0, (0, 0, 1)),),
        ("a2",),
        id="brief-a2"),
    pytest.param(
        "+k*x + 3 - 1.5 = u",
        (Term(("k",), 0, X), Term((3.0,), 0, ONE), Term((-1.5,), 0, ONE)),
        ("k",),
        id="known-constant-terms"),
    pytest.param(
        "k*dx*x^3 + c*x^1 = u",
        (Term(("k",), 1, (0, 0, 0, 0, 0.25)), Term(("c",), 0, X)),
        ("k", "c"),
        id="dx-times-xn-and-x1"),
    pytest.param(
        "2.5E+2*a*x+1e-3*b*dx+.5*c*ddx+3.*e_1=-u",
        (Term((-250.0, "a"), 0, X), Term((-0.001, "b"), 1, X),
         Term((-0.5, "c"), 2, X), Term((-3.0, "e_1"), 0, ONE)),
        ("a", "b", "c", "e_1"),
        id="number-forms-minus-u"),
    pytest.param(
        "\tm *ddx\n+ k* x =  4 *u ",
        (Term((0.25, "m"), 2, X), Term((0.25, "k"), 0, X)),
        ("m", "k"),
        id="whitespace"),
    pytest.param(
        "x*x*a + b*x*dx + 2*c*x*x^2*dx = u",
        (Term(("a",), 0, X2), Term(("b",), 1, (0, 0, 0.5)),
         Term((2.0, "c"), 1, (0, 0, 0, 0, 0.25))),
        ("a", "b", "c"),
        id="products-of-x"),
    pytest.param(
        "a*x + a*x^2 - b*dx = u",
        (Term(("a",), 0, X), Term(("a",), 0, X2), Term((-1.0, "b"), 1, X)),
        ("a", "b"),
        id="same-unknown-in-two-terms"),
    pytest.param(
        "dx2*x + X*dx = u",
        (Term(("dx2",), 0, X), Term(("X",), 1, X)),
        ("dx2", "X"),
        id="names-near-reserved-words"),
]


@pytest.mark.parametrize("text, terms, unknowns", EXAMPLES)
def test_examples(text, terms, unknowns):
    model = parse_model(text)
    assert isinstance(model, Model)
    assert model.terms == terms
    assert model.unknowns == unknowns
    assert model.known == {}


def test_known_names_are_constants():
    model = parse_model("ddx + 2*D*dx + x + eps*a2*x^2 + eps*a3*x^3 = u",
                        known={"D": 0.1, "eps": 0.01}, name="duffing-text")
    assert model.unknowns == ("a2", "a3")
    assert model.known == {"D": 0.1, "eps": 0.01}
    assert model.name == "duffing-text"
    assert model.terms == duffing_model(0.1, 0.01).terms


def test_an_unknown_input_gain_when_a_number_fixes_the_scale():
    model = parse_model("2e-3*ddx + d*dx + k1*x + k3*x^3 + p0 = b*u")
    assert model.unknowns == ("d", "k1", "k3", "p0", "b")
    assert model.gain == ("b",)
    assert model.gain_split() == (4, 1.0)
    assert model.terms[0] == Term((2e-3,), 2, (0.0, 1.0))
    # a number beside the gain divides the left-hand side, as for NUMBER*u
    halved = parse_model("2e-3*ddx + d*dx + k1*x = 2*b*u")
    assert halved.terms[0].coef == (1e-3,) and halved.gain == ("b",)
    # a known gain is a number: u's coefficient is folded into the terms
    known = parse_model("m*ddx + c*x = b*u", known={"b": 4.0})
    assert known.gain == () and known.terms[0].coef == (0.25, "m")
    # a known coefficient fixes the scale as a number does
    assert parse_model("m*ddx + c*x = b*u", known={"m": 2.0}).unknowns == ("c", "b")


# -- equivalence with the built-in models -------------------------------------------

def _assert_same_residual(parsed, reference, n_theta=5, seed=0):
    assert parsed.unknowns == reference.unknowns
    rng = np.random.default_rng(seed)
    x, dx, ddx = rng.normal(scale=2.0, size=(3, 300))
    for theta in rng.normal(scale=3.0, size=(n_theta, len(reference.unknowns))):
        np.testing.assert_allclose(parsed.residual_terms(x, dx, ddx, theta),
                                   reference.residual_terms(x, dx, ddx, theta),
                                   rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("text, known", [
    pytest.param("ddx + 2*D*dx + x + eps*a2*x^2 + eps*a3*x^3 = u",
                 {"D": 0.1, "eps": 0.01}, id="known-D-eps"),
    pytest.param("ddx + 0.2*dx + x + 0.01*a2*x^2 + 0.01*a3*x^3 = u",
                 None, id="D-eps-as-numbers"),
    pytest.param("2*ddx + 4*D*dx + 2*x + 2*eps*a2*x^2 + eps*a3*2*x^3 = 2*u",
                 {"D": 0.1, "eps": 0.01}, id="scaled-by-2"),
])
def test_duffing_equivalence(text, known):
    _assert_same_residual(parse_model(text, known=known), duffing_model(0.1, 0.01))


def test_vanderpol_equivalence():
    parsed = parse_model("ddx - alpha*dx + alpha*x^2*dx + x = u")
    _assert_same_residual(parsed, vanderpol_model())


def test_linear_equivalence_with_offset():
    parsed = parse_model("m*ddx + d*dx + c*x + p0 = u")
    _assert_same_residual(parsed, linear_model(offset=True))


def test_xn_dx_is_x_to_the_n_times_velocity():
    """d/dt of the parsed g for x^n*dx is x**n * dx (Section 5.2.2)."""
    rng = np.random.default_rng(1)
    x, dx, ddx = rng.normal(size=(3, 50))
    for n in (1, 2, 5):
        model = parse_model(f"k*x^{n}*dx = u")
        np.testing.assert_allclose(model.residual_terms(x, dx, ddx, [1.0]),
                                   x ** n * dx, rtol=1e-12)


# -- refused strings ------------------------------------------------------------

NOT_INTEGRABLE = ("cannot be integrated by parts into a function of x alone "
                  "(Section 5.2.2); supported: ddx, dx, x, x^n, x^n*dx, constants")

REFUSED = [
    # products that cannot be integrated by parts (Section 5.2.2)
    ("k*dx^2 = u", f"term 'k*dx^2' is not supported: dx^2 {NOT_INTEGRABLE}",
     "dx^2"),
    ("ddx + k*x*dx^2 = u", f"term 'k*x*dx^2' is not supported: dx^2 "
     f"{NOT_INTEGRABLE}", "k-x-dx^2"),
    ("x*dx^2 + k*x = u", f"term 'x*dx^2' is not supported: dx^2 {NOT_INTEGRABLE}",
     "x-dx^2"),
    ("k*dx*dx = u", "term 'k*dx*dx' is not supported: dx^2 cannot", "dx-dx"),
    ("k*ddx^2 = u", "term 'k*ddx^2' is not supported: ddx^2 cannot", "ddx^2"),
    ("k*x*ddx = u", "term 'k*x*ddx' is not supported: x*ddx cannot", "x-ddx"),
    ("k*x^2*ddx = u", "term 'k*x^2*ddx' is not supported: x^2*ddx cannot",
     "x^2-ddx"),
    ("k*dx*ddx = u", "term 'k*dx*ddx' is not supported: dx*ddx cannot", "dx-ddx"),
    ("k*dddx + x = u", "term 'k*dddx' is not supported: dddx is a derivative of "
     "order 3", "dddx"),
    # nonlinear in the unknowns / scale
    ("a*b*x = u", "term 'a*b*x' has two unknown coefficients a, b; the model must "
     "be linear in its unknowns", "two-unknowns"),
    ("a*b*c*x = u", "term 'a*b*c*x' has 3 unknown coefficients a, b, c",
     "three-unknowns"),
    ("a*a*x = u", "term 'a*a*x' has the unknown a more than once", "duplicate"),
    ("k^2*x = u", "'^' may only follow x, dx or ddx; got 'k^2'", "power-of-name"),
    ("m*ddx + k*x = b*u", "the model must fix the scale: with the unknown input "
     "gain b, a term of the left-hand side needs a numeric (or known) coefficient",
     "unknown-gain"),
    ("2*ddx + k*x = a*b*u", "u's coefficient 'a*b*u' has more than one unknown "
     "factor", "two-unknown-gains"),
    ("m*ddx = 0*u", "u's coefficient must be nonzero and finite; got '0*u'",
     "zero-gain"),
    ("ddx + 0.2*dx + x = u", "model has no unknown parameter", "no-unknown"),
    ("0*k*x + c*x = u", "term '0*k*x' has a zero coefficient", "zero-term"),
    # malformed
    ("", "model text is empty", "empty"),
    ("   \t", "model text is empty", "blank"),
    ("m*ddx + k*x", "model must have the form '... = u'; no '='", "no-equals"),
    ("m*ddx = u = u", "exactly one '='; got a second '=' at column 11",
     "two-equals"),
    ("= u", "left-hand side is empty before '=' at column 1", "empty-lhs"),
    ("k*x =", "right-hand side is missing after '=' at column 5", "empty-rhs"),
    ("k*x + = u", "expected a term after '+' at column 5; got '=' at column 7",
     "dangling-plus"),
    ("k*x - = u", "expected a term after '-' at column 5; got '=' at column 7",
     "dangling-minus"),
    ("k* = u", "expected a factor after '*' at column 2; got '=' at column 4",
     "dangling-star"),
    ("k*x + -m*ddx = u", "expected a term after '+' at column 5; got '-' at column 7",
     "double-sign"),
    ("* k*x = u", "expected a term; got '*' at column 1", "leading-star"),
    ("k*x = u +", "right-hand side must be a single term", "dangling-rhs"),
    ("k*x = u + x", "right-hand side must be a single term 'u', 'NUMBER*u' or "
     "'b*u'; got 'u + x'", "rhs-two-terms"),
    ("k*x = x*u", "right-hand side must be 'u', 'NUMBER*u' or 'b*u'; got 'x*u'",
     "rhs-basis"),
    ("k*x = 0", "right-hand side must be 'u', 'NUMBER*u' or 'b*u'; got '0'",
     "rhs-no-u"),
    ("k*x + u = u", "term 'u' contains u, which may appear only on the "
     "right-hand side", "u-on-lhs"),
    ("k*x = u^2", "'^' may only follow x, dx or ddx; got 'u^2'", "u-power"),
    ("k*x^ = u", "exponent of x must be an integer >= 1; got 'x^' at column 5",
     "x-caret"),
    ("k*x^0 = u", "exponent of x must be an integer >= 1; got 'x^0'", "x^0"),
    ("k*x^-1 = u", "exponent of x must be an integer >= 1; got 'x^-1'", "x^-1"),
    ("k*x^1.5 = u", "exponent of x must be an integer >= 1; got 'x^1.5'", "x^1.5"),
    ("k*x^1e2 = u", "exponent of x must be an integer >= 1; got 'x^1e2'", "x^1e2"),
    ("k*dx^0 = u", "exponent of dx must be an integer >= 1; got 'dx^0'", "dx^0"),
    ("k*x^2^3 = u", "unexpected '^' after 'x^2' at column 6", "double-power"),
    (f"k*x^{MAX_POWER + 1} = u", f"the power of x must be at most {MAX_POWER}",
     "power-too-high"),
    ("k*x^123456 = u", "exponent of x is too large; got 'x^123456'",
     "exponent-too-long"),
    ("k*x**3 = u", "'**' at column 4 is not supported; write powers as x^n",
     "python-power"),
    ("2k*x = u", "missing operator between '2' and 'k' at column 2", "2k"),
    ("m ddx = u", "missing operator between 'm' and 'ddx' at column 3",
     "juxtaposition"),
    ("k*x = u/2", "unexpected character '/' at column 8; division is not "
     "supported", "division"),
    ("(m*ddx + k*x = u", "unexpected character '(' at column 1; parentheses are "
     "not supported", "open-paren"),
    ("m*ddx + k*x) = u", "unexpected character ')' at column 12", "close-paren"),
    ("k*x = u;", "unexpected character ';' at column 8", "semicolon"),
    ("k·x = u", "unexpected character '·' at column 2", "non-ascii"),
    ("k*x² = u", "unexpected character '²' at column 4", "superscript-digit"),
    ("__import__('os') = u", "unexpected character '(' at column 11",
     "python-call"),
    ("1e999*k*x = u", "number '1e999' at column 1 is too large for a float",
     "overflowing-number"),
    ("1e300*1e300*k*x = u", "coefficient of term '1e300*1e300*k*x' is too large",
     "overflowing-product"),
    ("k*x = .*u", "unexpected character '.' at column 7", "lone-dot"),
]


@pytest.mark.parametrize("text, fragment", [
    pytest.param(text, fragment, id=ident) for text, fragment, ident in REFUSED])
def test_refused(text, fragment):
    with pytest.raises(ModelSyntaxError, match=re.escape(fragment)) as info:
        parse_model(text)
    assert isinstance(info.value, ValueError)
    message = str(info.value)
    assert "\n" not in message
    assert info.value.text == text


def test_column_attribute():
    with pytest.raises(ModelSyntaxError) as info:
        parse_model("m*ddx + k*x = u/2")
    assert info.value.column == 16
    with pytest.raises(ModelSyntaxError) as info:
        parse_model("m*ddx + k*x*dx^2 = u")
    assert info.value.column == 9


def test_messages_quote_newlines_on_one_line():
    with pytest.raises(ValueError) as info:
        parse_model("m*ddx\n+ k*x\n= u\n+")
    assert "\n" not in str(info.value)
    assert "'u\\n+'" in str(info.value)


def test_known_with_two_unknowns_still_refused():
    with pytest.raises(ValueError, match="two unknown coefficients eps, a2"):
        parse_model("eps*a2*x^2 = u", known={"D": 0.1})


@pytest.mark.parametrize("known, error, fragment", [
    pytest.param({"x": 1.0}, ValueError, "got the key 'x'", id="reserved-key"),
    pytest.param({"2a": 1.0}, ValueError, "got the key '2a'", id="bad-key"),
    pytest.param({"D": float("nan")}, ValueError, "known['D'] must be finite",
                 id="nan"),
    pytest.param({"D": "0.1"}, TypeError, "known['D'] must be a real number",
                 id="string-value"),
    pytest.param({"D": True}, TypeError, "known['D'] must be a real number",
                 id="bool-value"),
    pytest.param([("D", 0.1)], TypeError, "known must be a mapping", id="list"),
])
def test_known_validation(known, error, fragment):
    with pytest.raises(error, match=re.escape(fragment)):
        parse_model("m*ddx + D*dx = u", known=known)


@pytest.mark.parametrize("text", [None, 3, b"m*ddx = u"])
def test_non_string_text_is_type_error(text):
    with pytest.raises(TypeError, match="text must be a string"):
        parse_model(text)


def test_no_eval_of_user_text():
    source = inspect.getsource(model_parser)
    for forbidden in ("eval(", "exec(", "literal_eval", "compile(", "import ast"):
        assert forbidden not in source


# -- fuzzing ----------------------------------------------------------------

GRAMMAR_ALPHABET = "xdu abkm_0129.eE+-*^= "
FACTORS = ["x", "dx", "ddx", "x^2", "x^3", "dx^2", "ddx^2", "x^0", "dddx", "u",
           "3", "0", "0.5", "1e-3", "2.5E+2", "1e999", "m", "a", "b", "k1", "a"]
RIGHT_SIDES = ["u", "2*u", "-u", "b*u", "0*u", "x", "u + x", "", "u*u", "3"]


def _parse_or_value_error(text):
    """Return the Model, or None if a ValueError was raised; nothing else."""
    try:
        model = parse_model(text)
    except ValueError as exc:
        assert str(exc) and "\n" not in str(exc)
        return None
    assert isinstance(model, Model)
    assert model.unknowns
    assert all(t.order in (0, 1, 2) for t in model.terms)
    with np.errstate(all="ignore"):
        model.residual_terms(0.5, -0.25, 1.5, np.ones(len(model.unknowns)))
    return model


def _run_fuzz(strategy):
    hypothesis = pytest.importorskip("hypothesis")

    @hypothesis.settings(max_examples=500, deadline=None, database=None)
    @hypothesis.given(strategy(hypothesis.strategies))
    def check(text):
        _parse_or_value_error(text)

    check()


def test_fuzz_grammar_alphabet():
    _run_fuzz(lambda st: st.text(alphabet=GRAMMAR_ALPHABET, max_size=40))


def _near_models(st):
    """Sums of products of factors (valid and invalid), then one edit or none."""
    term = st.lists(st.sampled_from(FACTORS), min_size=1, max_size=3).map("*".join)
    sign = st.sampled_from(["+", "-", " + ", " - "])
    side = st.tuples(st.sampled_from(["", "-"]), term,
                     st.lists(st.tuples(sign, term), max_size=4)).map(
        lambda t: t[0] + t[1] + "".join(a + b for a, b in t[2]))
    model = st.tuples(side, st.sampled_from(["=", " = "]),
                      st.sampled_from(RIGHT_SIDES)).map("".join)

    def edit(args):
        text, where, char, kind = args
        i = where % (len(text) + 1)
        if kind == "insert":
            return text[:i] + char + text[i:]
        if kind == "delete":
            return text[:i] + text[i + 1:]
        return text

    return st.tuples(model, st.integers(0, 200),
                     st.sampled_from(GRAMMAR_ALPHABET),
                     st.sampled_from(["insert", "delete", "none"])).map(edit)


def test_fuzz_near_models():
    _run_fuzz(_near_models)


def test_fuzz_printable_and_unicode_text():
    _run_fuzz(lambda st: st.one_of(
        st.text(alphabet=string.printable, max_size=60),
        st.text(max_size=60)))


# valid models built from parts, with their terms written out independently
BASES = [("", 0, (1.0,)), ("x", 0, X), ("x^2", 0, X2), ("x^3", 0, X3),
         ("dx", 1, X), ("x^2*dx", 1, (0, 0, 0, 1 / 3)),
         ("dx*x^3", 1, (0, 0, 0, 0, 1 / 4)), ("ddx", 2, X)]
NUMBERS = [("2", 2.0), ("0.5", 0.5), ("1e-3", 1e-3), ("2.5E+2", 250.0)]
NAMES = ["a", "b_1", "K3", "p0"]
GAINS = [("u", 1.0), ("2*u", 2.0), ("-u", -1.0), ("0.5*u", 0.5)]


def test_fuzz_round_trip_of_valid_models():
    hypothesis = pytest.importorskip("hypothesis")
    st = hypothesis.strategies

    term = st.tuples(st.sampled_from([1.0, -1.0]),
                     st.none() | st.sampled_from(NUMBERS),
                     st.none() | st.sampled_from(NAMES),
                     st.sampled_from(BASES),
                     st.randoms(use_true_random=False))

    @hypothesis.settings(max_examples=500, deadline=None, database=None)
    @hypothesis.given(st.lists(term, min_size=1, max_size=6),
                      st.sampled_from(GAINS))
    def check(terms, gain):
        pieces, expected = [], []
        for k, (sign, number, name, (basis, order, g), rnd) in enumerate(terms):
            if number is None and name is None and not basis:
                number = NUMBERS[0]
            factors = [f for f in (number and number[0], name, basis) if f]
            rnd.shuffle(factors)
            op = ("-" if sign < 0 else "") if k == 0 else (" - " if sign < 0
                                                           else " + ")
            pieces.append(op + "*".join(factors))
            value = sign * (number[1] if number else 1.0) / gain[1]
            coef = ((name,) if value == 1.0 else (value, name)) if name else (value,)
            expected.append(Term(coef, order, g))
        text = "".join(pieces) + " = " + gain[0]
        if not any(name for _, _, name, _, _ in terms):
            with pytest.raises(ValueError, match="no unknown parameter"):
                parse_model(text)
            return
        got = parse_model(text).terms
        assert len(got) == len(expected), text
        for a, b in zip(got, expected):
            assert (a.order, a.g) == (b.order, pytest.approx(b.g)), text
            assert a.names() == b.names(), text
            numbers_a = [c for c in a.coef if not isinstance(c, str)]
            numbers_b = [c for c in b.coef if not isinstance(c, str)]
            assert numbers_a == pytest.approx(numbers_b, rel=1e-12), text

    check()
