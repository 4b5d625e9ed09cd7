"""NNF, unrolling and simplification preserve the language; substitution of propositions."""

from __future__ import annotations

import pytest
from automata_strategies import lasso_words, ltl_formulas
from hypothesis import HealthCheck, given, settings

from automata import (
    FALSE,
    TRUE,
    FormulaError,
    Next,
    Not,
    Prop,
    Rel,
    evaluate,
    nnf,
    parse,
    simplify,
    substitute,
    unroll,
)
from automata import formula as fm

_settings = settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])

_NNF_OK = (fm.Const, fm.Prop, fm.Rel, fm.And, fm.Or, fm.Next, fm.Finally, fm.Globally,
           fm.Until, fm.Release, fm.WeakUntil, fm.StrongRelease)


def is_nnf(f: fm.Formula) -> bool:
    for g in fm.iter_nodes(f):
        if isinstance(g, Not):
            if not g.arg.is_atom:
                return False
        elif not isinstance(g, _NNF_OK):
            return False
    return True


@_settings
@given(ltl_formulas(), lasso_words())
def test_nnf_preserves_language(f, word) -> None:
    g = nnf(f)
    assert is_nnf(g)
    assert evaluate(g, *word) == evaluate(f, *word)
    assert evaluate(nnf(Not(f)), *word) != evaluate(f, *word)


@_settings
@given(ltl_formulas(), lasso_words())
def test_unroll_preserves_language(f, word) -> None:
    g = unroll(f)
    for h in fm.iter_nodes(g):
        assert not (isinstance(h, fm.Until | fm.Release | fm.Finally | fm.Globally)
                    and h.is_bounded)
    assert evaluate(g, *word) == evaluate(f, *word)


@_settings
@given(ltl_formulas(), lasso_words())
def test_simplify_preserves_language(f, word) -> None:
    g = simplify(f)
    assert evaluate(g, *word) == evaluate(f, *word)
    assert fm.size(g) <= fm.size(f) + 2


def test_unroll_follows_the_corrected_definition() -> None:
    # phi U[<=0] psi = psi; phi U[<=k] psi = psi | (phi & X(phi U[<=k-1] psi))
    assert unroll(parse("p U[0:0] q")) == parse("q")
    assert unroll(parse("p U[0:2] q")) == parse("q | p & X (q | p & X q)")
    assert unroll(parse("p U[1:2] q")) == parse("p & X (q | p & X q)")
    assert unroll(parse("F[0:2] p")) == parse("p | X (p | X p)")
    assert unroll(parse("G[1:2] p")) == parse("X (p & X p)")
    assert unroll(parse("p R[0:1] q")) == parse("q & (p | X q)")
    assert unroll(parse("G[2:$] p")) == parse("X X G p")
    assert unroll(parse("F G p")) == parse("F G p")


def test_unroll_shares_subformulas_and_is_bounded() -> None:
    f = unroll(parse("(a & b) U[0:3000] c"))
    assert f.depth > 3000  # deep, yet built and hashed without recursion
    assert len(set(map(id, fm.iter_nodes(f)))) < 4 * 3000 + 10
    with pytest.raises(FormulaError, match="too many nodes"):
        unroll(parse("F[0:100000000] p"))
    with pytest.raises(FormulaError):
        unroll(parse("F[0:100] p"), max_nodes=50)


def test_nnf_keeps_negated_relations() -> None:
    f = nnf(parse("!(P(goal) > 0.8 U !(b[s1] <= 0.2))"))
    assert f == parse("!(P(goal) > 0.8) R (b[s1] <= 0.2)")
    rels = [g for g in fm.iter_nodes(f) if isinstance(g, Rel)]
    assert {r.op for r in rels} == {">", "<="}  # no operator flipped
    assert nnf(parse("!(p <-> q)")) == parse("p & !q | !p & q")
    assert nnf(parse("!X F[1:3] p")) == parse("X G[1:3] !p")
    assert nnf(parse("!(p W q)")) == parse("!p M !q")


@pytest.mark.parametrize(
    "text, expected",
    [
        ("p & true", "p"),
        ("p | true", "true"),
        ("p & !p", "false"),
        ("!!p", "p"),
        ("F F p", "F p"),
        ("G G p", "G p"),
        ("F G F p", "G F p"),
        ("G F G p", "F G p"),
        ("X true", "true"),
        ("p U true", "true"),
        ("true U p", "F p"),
        ("false U p", "p"),
        ("false R p", "G p"),
        ("p W false", "G p"),
        ("p M true", "F p"),
        ("F[0:0] p", "p"),
        ("p U[0:5] false", "false"),
        ("0.2 < 0.3", "true"),
        ("exp(1) > 3", "false"),
        ("p -> false", "!p"),
        ("true xor p", "!p"),
        ("p <-> p", "true"),
        ("p & q & p", "p & q"),
    ],
)
def test_simplify_examples(text: str, expected: str) -> None:
    assert simplify(parse(text)) == parse(expected)


def test_substitute_defines_abstract_propositions() -> None:
    f = substitute(parse("G safe & F goal"), {"safe": parse("P(hazard) < 0.1"),
                                               Prop("goal"): "P(goal) > 0.8"})
    # a string value is a proposition name, not text
    assert f == parse('G (P(hazard) < 0.1) & F "P(goal) > 0.8"')
    assert substitute(parse("p U q"), {"q": TRUE}) == parse("p U true")
    with pytest.raises(FormulaError):
        substitute(parse("p"), {Next(Prop("p")): FALSE})
