"""The formula type: constructors, operators, structural equality, hashing, deep formulas."""

from __future__ import annotations

import pickle
from fractions import Fraction

import pytest
import sympy

import automata
from automata import (
    FALSE,
    TRUE,
    And,
    F,
    FormulaError,
    G,
    M,
    Next,
    Not,
    Or,
    P,
    Prop,
    R,
    Rel,
    U,
    W,
    X,
    atoms,
    belief,
    entropy,
    iff,
    implies,
    parse,
    prop,
    xor,
)
from toolkit.errors import IltlError

p, q, r = prop("p"), prop("q"), prop("r")


def test_constructors_and_operators() -> None:
    assert F(G(p)) == parse("F G p")
    assert p & q == parse("p & q")
    assert p | q == parse("p | q")
    assert ~p == parse("!p")
    assert p ^ q == parse("p xor q") == xor(p, q)
    assert implies(p, q) == parse("p -> q")
    assert iff(p, q) == parse("p <-> q")
    assert U(p, q) == parse("p U q")
    assert R(p, q) == parse("p R q")
    assert W(p, q) == parse("p W q")
    assert M(p, q) == parse("p M q")
    assert X(p) == parse("X p")
    assert X(p, 3) == parse("X[3] p") == Next(Next(Next(p)))
    assert X(p, 0) == p


def test_bounded_constructors() -> None:
    assert F(p, 5) == parse("F[0:5] p") == parse("F[<=5] p")
    assert G(p, (2, 7)) == parse("G[2:7] p")
    assert U(p, q, 3) == parse("p U[<=3] q") == parse("p U[0:3] q")
    assert U(p, q, (1, None)) == parse("p U[1:] q") == parse("p U[1:$] q")
    assert R(p, q, (0, 2)) == parse("p R[0:2] q")
    assert F(p, 4).lo == 0 and F(p, 4).hi == 4 and F(p, 4).is_bounded
    assert not F(p).is_bounded


@pytest.mark.parametrize(
    "make",
    [
        lambda: F(prop("p"), -1),
        lambda: F(prop("p"), (3, 2)),
        lambda: G(prop("p"), (1.5, 2)),
        lambda: U(prop("p"), prop("q"), (True, 2)),
        lambda: X(prop("p"), -2),
        lambda: prop(""),
        lambda: Not("p"),  # type: ignore[arg-type]
        lambda: And((prop("p"),)),
    ],
)
def test_bad_constructions_raise_iltl_errors(make) -> None:
    with pytest.raises(IltlError):
        make()


def test_coercion() -> None:
    assert F("p") == F(p)
    assert conj_true() == TRUE
    assert F(True) == F(TRUE)
    rel = F(P("hazard") < 0.1)
    assert isinstance(rel.arg, Rel)
    assert rel == parse("F (P(hazard) < 0.1)")
    # floats are read through their shortest decimal form: 0.1 is exactly 1/10
    assert rel.arg.rhs == sympy.Rational(1, 10)
    assert Rel(belief("s1"), ">", Fraction(1, 3)).rhs == sympy.Rational(1, 3)
    # a bare expression is the paper's "f(b) > 0"
    assert G(0.1 - P("hazard")) == parse("G (0.1 - P(hazard))")
    # sympy relations combine with formulas from both sides
    assert (P("goal") > 0.8) & p == parse("P(goal) > 0.8 & p")
    assert p | (P("goal") > 0.8) == parse("p | P(goal) > 0.8")


def conj_true():
    return automata.conj()


def test_relation_canonical_form() -> None:
    # a number on the left is mirrored to the right
    assert parse("0.1 > P(hazard)") == parse("P(hazard) < 0.1")
    # names in P() are a set
    assert P("s2", "s1", "s1") == P("s1", "s2")
    # strict and non-strict relations are different propositions
    assert parse("P(goal) > 0.8") != parse("P(goal) >= 0.8")
    # exact numbers: different spellings of one number give one proposition
    assert parse("b[s1] < 0.5") == parse("b[s1] < 1/2") == parse("b[s1] < 5e-1")


def test_relation_rejects_non_belief_symbols() -> None:
    x = sympy.Symbol("x")
    with pytest.raises(FormulaError, match="not a belief quantity"):
        Rel(x, ">", 0)
    with pytest.raises(FormulaError, match="unsupported function"):
        Rel(sympy.sin(belief("s1")), ">", 0)
    with pytest.raises(FormulaError):
        Rel(belief("s1"), "==", 0)  # type: ignore[arg-type]
    with pytest.raises(FormulaError):
        Rel("b[s1]", ">", 0)


def test_complement_of_relation() -> None:
    r1 = parse("P(goal) > 0.8")
    assert isinstance(r1, Rel)
    assert r1.complement() == parse("P(goal) <= 0.8")
    assert r1.complement() != Not(r1)


def test_equality_and_hash_are_structural() -> None:
    a = parse("F G (P(hazard) < 0.1) | F G (P(goal) > 0.8)")
    b = parse("F G (P(hazard) < 0.1) | F G (P(goal) > 0.8)")
    assert a == b and hash(a) == hash(b) and a is not b
    assert len({a, b}) == 1
    assert parse("p & q") != parse("q & p")  # structural, not semantic
    assert parse("p & (q & r)") == parse("(p & q) & r")  # n-ary, flattened
    assert isinstance(parse("p | q | r"), Or) and len(parse("p | q | r").args) == 3
    assert (p == 1) is False


def test_pickle_round_trip() -> None:
    f = parse("F G (P(hazard) < 0.1) | p U[2:5] q & entropy(b) <= 0.5")
    g = pickle.loads(pickle.dumps(f))
    assert g == f and hash(g) == hash(f)


def test_atoms_in_order_of_first_appearance() -> None:
    f = parse("G (q -> F p) & (P(goal) > 0.8) U q & p")
    assert atoms(f) == (q, p, parse("P(goal) > 0.8"))


def test_deep_formulas_need_no_recursion() -> None:
    f = p
    g = prop("p")
    for _ in range(20000):
        f = Next(f)
        g = Next(g)
    assert f == g and hash(f) == hash(g) and f.depth == 20001
    assert f != Next(g)
    text = automata.to_text(f)
    assert text.startswith("X X X") and text.endswith("p")
    assert automata.size(f) == 20001
    assert automata.simplify(f) == f
    assert automata.nnf(Not(f)) != f


def test_prop_is_atom_and_entropy_symbol() -> None:
    assert Prop("x").is_atom and parse("entropy(b) <= 0.5").is_atom
    assert not (p & q).is_atom
    assert entropy() == entropy()
    assert FALSE != TRUE
