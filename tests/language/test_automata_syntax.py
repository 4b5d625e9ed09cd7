"""Text syntax: Spot compatibility, relations, round trips, errors with a caret, LaTeX."""

from __future__ import annotations

import pytest
import sympy
from automata_strategies import formulas, noisy_text
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from automata import (
    FALSE,
    TRUE,
    And,
    Equiv,
    F,
    Finally,
    FormulaSyntaxError,
    G,
    Globally,
    Implies,
    Next,
    Not,
    Or,
    P,
    Prop,
    Rel,
    U,
    Until,
    WeakUntil,
    Xor,
    belief,
    parse,
    parse_expression,
    prop,
    to_latex,
    to_text,
)
from toolkit.errors import ParseError

p, q, r = prop("p"), prop("q"), prop("r")


# -- Spot-compatible plain LTL ----------------------------------------------------------------


@pytest.mark.parametrize(
    "text, expected",
    [
        ("p & q | r", Or((And((p, q)), r))),
        ("p | q & r", Or((p, And((q, r))))),
        ("p -> q -> r", Implies(p, Implies(q, r))),  # right associative
        ("p <-> q -> r", Equiv(p, Implies(q, r))),  # same level as ->
        ("p xor q & r", Xor(p, And((q, r)))),  # xor between | and &
        ("p | q xor r", Or((p, Xor(q, r)))),
        ("p U q U r", Until(p, Until(q, r))),  # right associative
        ("F p U q", Until(Finally(p), q)),  # unary binds tighter than U
        ("!p U q", Until(Not(p), q)),
        ("p U q & r", And((Until(p, q), r))),  # U binds tighter than &
        ("X p W q", WeakUntil(Next(p), q)),
        ("GFa", Globally(Finally(prop("a")))),  # Spot: GFa is G F a
        ("Fa & Gb", And((Finally(prop("a")), Globally(prop("b"))))),
        ("aUb", prop("aUb")),  # U is an operator only at the start of a word
        ("1", TRUE),
        ("0", FALSE),
        ("true U false", Until(TRUE, FALSE)),
        ('"tiger-left" & "a b"', And((prop("tiger-left"), prop("a b")))),
        ('"say \\"hi\\""', prop('say "hi"')),
        ("p && q || ~r", Or((And((p, q)), Not(r)))),
        ("p /\\ q \\/ r", Or((And((p, q)), r))),
        ("p => q <=> r", Implies(p, Equiv(q, r))),
        ("F[2:5] p", F(p, (2, 5))),
        ("G[0:3] p", G(p, 3)),
        ("X[2] p", Next(Next(p))),
        ("p U[<=4] q", U(p, q, 4)),
        ("(((p)))", p),
        ("b U P", Until(prop("b"), prop("P"))),  # b and P are names unless b[ or P(
    ],
)
def test_plain_ltl(text: str, expected) -> None:
    assert parse(text) == expected


def test_paper_example_and_relations() -> None:
    f = parse("F G (P(hazard) < 0.1) | F G (P(goal) > 0.8)")
    assert f == F(G(P("hazard") < 0.1)) | F(G(P("goal") > 0.8))
    # the paper's bare-function form means "> 0"
    g = parse("F G (0.1 - P(hazard)) | F G (P(goal) - 0.8)")
    assert g.args[0].arg.arg == Rel(sympy.Rational(1, 10) - P("hazard"), ">", 0)
    assert to_text(f) == "F G (P(hazard) < 0.1) | F G (P(goal) > 0.8)"


@pytest.mark.parametrize(
    "text, expr",
    [
        ("b[s3]*b[s4]", belief("s3") * belief("s4")),
        ("P(tiger-left)", P("tiger-left")),
        ('P("tiger-left")', P("tiger-left")),
        ("P(0, s1)", P("0", "s1")),
        ("b[0]", belief("0")),
        ("b[ tiger-left ]", belief("tiger-left")),
        ("P(F, G, true, xor)", P("F", "G", "true", "xor")),  # names, not keywords, in P()
        ("b[s]^2", belief("s") ** 2),
        ("2^-1*b[s]", belief("s") / 2),
        ("-b[s]^2", -(belief("s") ** 2)),
        ("b[a]/b[c]/2", belief("a") / belief("c") / 2),
        ("exp(-P(a)) + log(b[a]) + sqrt(b[c])", sympy.exp(-P("a")) + sympy.log(belief("a"))
         + sympy.sqrt(belief("c"))),
        ("min(b[a], 0.5) + max(b[a], b[c], 0.1) + abs(b[a] - b[c])",
         sympy.Min(belief("a"), sympy.Rational(1, 2)) + sympy.Max(belief("a"), belief("c"),
         sympy.Rational(1, 10)) + sympy.Abs(belief("a") - belief("c"))),
        ("0.1", sympy.Rational(1, 10)),
        ("1.5e-3", sympy.Rational(3, 2000)),
        ("12.", sympy.Integer(12)),
        (".25", sympy.Rational(1, 4)),
    ],
)
def test_expressions(text: str, expr) -> None:
    assert parse_expression(text) == expr


def test_relation_chain_and_inline_relations() -> None:
    f = parse("0.2 <= P(x) <= 0.8")
    assert f == And((Rel(P("x"), ">=", 0.2), Rel(P("x"), "<=", 0.8)))
    g = parse("G (b[s3]*b[s4] >= 0.02 -> F[0:5] entropy(b) <= 0.5)")
    assert isinstance(g, Globally) and isinstance(g.arg, Implies)
    assert not isinstance(parse("!P(a) > 0.5"), Rel)  # ! applies to the relation
    assert parse("!P(a) > 0.5") == Not(Rel(P("a"), ">", 0.5))


# -- round trips ------------------------------------------------------------------------------

_settings = settings(
    max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow]
)


@_settings
@given(formulas())
def test_round_trip_formula_text_formula(f) -> None:
    text = to_text(f)
    g = parse(text)
    assert g == f
    assert to_text(g) == text  # text -> formula -> text -> formula is the identity


@_settings
@given(st.data())
def test_noisy_text_parses_to_the_same_formula(data) -> None:
    f = data.draw(formulas(max_leaves=6))
    text = noisy_text(f, data.draw)
    assert parse(text) == f


@pytest.mark.parametrize(
    "text",
    [
        "p -> (q -> r)",
        "(p -> q) -> r",
        "(p U q) U r",
        "p U (q R r)",
        "!(p & q)",
        "!!p",
        "X !F p",
        "(p xor q) xor r",
        "p xor (q xor r)",
        "F (P(a) > 0.5)",
        "(P(a) > 0.5) U p",
        "b[s]^(1/3) + (b[a] + b[c])^2 > 1/3",
        "-(b[a] + b[c]) < -0.5",
        "2*b[a]/(3*b[c]) > 1e-20",
        "b[\"a,b\"] + P(\"x)\", y) > 0",
        "exp(1) > b[a]",
        "G[2:$] p & F[0:0] q",
    ],
)
def test_round_trip_examples(text: str) -> None:
    f = parse(text)
    assert parse(to_text(f)) == f


# -- errors -----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "text, column, fragment",
    [
        ("F G (p & )", 10, "unexpected ')'"),
        ("p U", 4, "unexpected end"),
        ("p + 1 > 0", 1, "is a proposition, not a number"),
        ("sin(b[a]) > 0", 1, "unknown function 'sin'"),
        ("F[5:2] p", 2, "empty interval"),
        ("F[2] p", 2, "not a count"),
        ("X[0:2] p", 2, "X takes a count"),
        ("p W[0:2] q", 4, "W takes no bound"),
        ("b[s]/0 > 1", 5, "division by zero"),
        ("log(0) > 1", 5, "log(0)"),
        ("entropy(a) > 0", 9, "entropy(b)"),
        ("p $ q", 3, "unexpected"),
        ("F[1.5:2] p", 3, "whole number"),
        ("P() > 0", 3, "unexpected"),
        ("", 1, "empty formula"),
        ("(p & q) > 0.5", 2, "found a formula"),
    ],
)
def test_errors_point_at_the_problem(text: str, column: int, fragment: str) -> None:
    with pytest.raises(FormulaSyntaxError) as info:
        parse(text)
    err = info.value
    assert isinstance(err, ParseError)
    assert fragment in err.reason
    assert err.column == column, str(err)
    lines = str(err).splitlines()
    assert lines[0].startswith(f"1:{column}: ")
    assert len(lines) == 3
    # the caret sits under the offending character
    assert lines[2].index("^") - 4 == column - 1
    assert lines[1][4:] == text


def test_error_on_later_line_shows_that_line() -> None:
    with pytest.raises(FormulaSyntaxError) as info:
        parse("F G p\n  & ) q")
    err = info.value
    assert (err.line, err.column) == (2, 5)
    assert str(err).splitlines()[1].strip() == "& ) q"


# -- LaTeX ------------------------------------------------------------------------------------


def test_latex_output() -> None:
    f = parse("F G (P(hazard) < 0.1) | F G (P(goal) > 0.8)")
    tex = to_latex(f)
    assert tex == (
        r"\Diamond \Box \left(P(\text{hazard}) < 0.1\right) \lor "
        r"\Diamond \Box \left(P(\text{goal}) > 0.8\right)"
    )
    assert f._repr_latex_() == "$" + tex + "$"
    g = parse('!p U[0:3] X q & G[2:4] "tiger_left" & b[s1]*b[s2] >= 1/3 & entropy(b) <= 0.5')
    tex = to_latex(g)
    for piece in (
        r"\lnot \text{p}",
        r"\mathbin{\mathcal{U}}_{\le 3}",
        r"\bigcirc \text{q}",
        r"\Box_{[2,4]}",
        r"\text{tiger\_left}",
        r"b(\text{s1}) \cdot b(\text{s2}) \ge \frac{1}{3}",
        r"H(b) \le 0.5",
    ):
        assert piece in tex, (piece, tex)
    assert tex.count(r"\left(") == tex.count(r"\right)")
    assert to_latex(parse("sqrt(b[a]) / exp(P(x)) > 2^0.5")).count("{") == to_latex(
        parse("sqrt(b[a]) / exp(P(x)) > 2^0.5")
    ).count("}")


def test_repr_and_str() -> None:
    f = parse("p U[0:3] q")
    assert str(f) == "p U[0:3] q"
    assert repr(f) == "parse('p U[0:3] q')"
    assert isinstance(parse("p"), Prop)
