"""Reference semantics on lasso words: hand-computed cases for every operator, and a property
test against an independent brute-force evaluator."""

from __future__ import annotations

import numpy as np
import pytest
from automata_strategies import brute_force, lasso_words, ltl_formulas, tiny_model
from hypothesis import HealthCheck, given, settings

from automata import FormulaError, evaluate, evaluate_positions, parse

# Words are written as prefix, loop: lists of sets of proposition names.
E: frozenset[str] = frozenset()
P_ = {"p"}
Q_ = {"q"}
PQ = {"p", "q"}


def ev(text: str, prefix: list, loop: list) -> bool:
    return evaluate(parse(text), prefix, loop)


@pytest.mark.parametrize(
    "text, prefix, loop, expected",
    [
        # atoms, constants, Boolean connectives
        ("true", [], [E], True),
        ("false", [], [PQ], False),
        ("p", [P_], [E], True),
        ("p", [E], [P_], False),
        ("!p", [E], [P_], True),
        ("p & q", [PQ], [E], True),
        ("p & q", [P_], [PQ], False),
        ("p | q", [Q_], [E], True),
        ("p | q", [E], [PQ], False),
        ("p xor q", [P_], [E], True),
        ("p xor q", [PQ], [E], False),
        ("p -> q", [E], [E], True),
        ("p -> q", [P_], [Q_], False),
        ("p <-> q", [PQ], [E], True),
        ("p <-> q", [Q_], [E], False),
        # next
        ("X p", [E], [P_], True),
        ("X p", [P_], [E], False),
        ("X X p", [E, E], [P_, E], True),
        ("X X X p", [E, E], [P_, E], False),  # time 3 is loop position 1
        # eventually / always
        ("F p", [E, E, E], [E, P_], True),
        ("F p", [P_], [E], True),
        ("F p", [E], [E], False),
        ("G p", [P_], [P_], True),
        ("G p", [P_], [P_, E], False),
        ("G F p", [E], [E, E, P_], True),
        ("G F p", [P_, P_], [E], False),
        ("F G p", [E, E], [P_], True),
        ("F G p", [P_], [P_, E], False),
        # until: psi at some t, phi strictly before t
        ("p U q", [Q_], [E], True),  # t = 0: nothing needed before
        ("p U q", [P_, P_], [Q_], True),
        ("p U q", [P_, E], [Q_], False),
        ("p U q", [P_], [P_], False),  # q never comes
        # release: psi until and including when phi releases it, or forever
        ("p R q", [Q_], [Q_], True),
        ("p R q", [Q_, PQ], [E], True),
        ("p R q", [Q_, P_], [E], False),  # released too late: q must hold when p does
        ("p R q", [E], [Q_], False),
        # weak until, strong release
        ("p W q", [P_], [P_], True),  # G p suffices
        ("p W q", [P_, E], [Q_], False),
        ("p M q", [Q_, PQ], [E], True),
        ("p M q", [Q_], [Q_], False),  # p never comes
    ],
)
def test_hand_computed_operators(text: str, prefix: list, loop: list, expected: bool) -> None:
    assert ev(text, prefix, loop) is expected


@pytest.mark.parametrize(
    "text, prefix, loop, expected",
    [
        # bounded until: a witness exactly at t = T counts, one at T + 1 does not
        ("p U[0:3] q", [P_, P_, P_, Q_], [E], True),
        ("p U[0:2] q", [P_, P_, P_, Q_], [E], False),
        ("p U[<=3] q", [P_, P_, P_, Q_], [E], True),
        # phi only strictly before t: not needed at t itself
        ("p U[0:1] q", [P_, Q_], [E], True),
        ("p U[0:0] q", [Q_], [E], True),
        ("p U[0:0] q", [P_], [Q_], False),
        # lower bounds: psi must come at t >= lo, phi holds before
        ("p U[2:3] q", [PQ, P_, Q_], [E], True),
        ("p U[2:3] q", [Q_], [E], False),  # q at 0 is too early, and p fails at 0
        ("p U[2:3] q", [P_, E, Q_], [E], False),  # p fails at 1 < 2
        ("p U[2:] q", [P_, P_], [P_, P_, Q_], True),
        # bounded eventually / always
        ("F[0:2] p", [E, E, P_], [E], True),
        ("F[0:2] p", [E, E, E, P_], [E], False),
        ("F[2:4] p", [P_, E], [E, E, P_], True),  # time 4 = loop position 2
        ("F[2:3] p", [P_, P_], [E], False),
        ("G[0:2] p", [P_, P_, P_, E], [E], True),
        ("G[0:2] p", [P_, E, P_], [P_], False),
        ("G[1:2] p", [E, P_, P_], [E], True),
        ("G[2:] p", [E, E], [P_], True),
        ("G[2:] p", [E, E], [P_, E], False),
        # bounded release = !(!p U[l:h] !q)
        ("p R[0:2] q", [Q_, Q_, Q_], [E], True),
        ("p R[0:2] q", [Q_, E], [E], False),
        ("p R[0:2] q", [PQ, E], [E], True),
        # X[n]
        ("X[3] p", [E, E, E, P_], [E], True),
        # bounds far beyond the word's length
        ("F[1000000:1000003] p", [], [E, E, E, P_], True),
        ("F[1000000:1000002] p", [], [P_, E, E, E], True),  # 10^6 = 0 mod 4
        ("F[1000001:1000003] p", [], [P_, E, E, E], False),
        ("G[0:1000000] p", [P_], [P_, P_], True),
    ],
)
def test_hand_computed_bounded(text: str, prefix: list, loop: list, expected: bool) -> None:
    assert ev(text, prefix, loop) is expected


def test_positions() -> None:
    vals = evaluate_positions(parse("p U q"), [P_, E], [P_, Q_])
    assert vals.tolist() == [False, False, True, True]


def test_letters_as_mappings_and_atoms() -> None:
    rel = parse("P(goal) > 0.8")
    f = parse("F (P(goal) > 0.8) & G !p")
    assert evaluate(f, [{"p": False}], [{rel: True}])
    assert not evaluate(f, [{"p": True, rel: True}], [{}])
    with pytest.raises(FormulaError):
        evaluate(f, [], [])
    with pytest.raises(FormulaError):
        evaluate(f, [{3}], [E])


# -- on beliefs: strict vs non-strict at equality, negation of a relation ----------------------


def test_relations_on_beliefs() -> None:
    m = tiny_model()  # states tiger-left, 0, s1, s2; hazard = {tiger-left, 0}; goal = {s2}
    at_half = [0.25, 0.25, 0.0, 0.5]  # P(hazard) = 0.5 = P(goal)
    low = [0.1, 0.0, 0.1, 0.8]

    def holds(text: str, prefix: list, loop: list) -> bool:
        return evaluate(parse(text), prefix, loop, model=m)

    assert holds("P(goal) >= 0.5", [], [at_half])
    assert not holds("P(goal) > 0.5", [], [at_half])
    assert holds("P(hazard) <= 0.5", [], [at_half])
    assert not holds("P(hazard) < 0.5", [], [at_half])
    # negation of a relation is the negated truth value ...
    assert holds("!(b[s2] - 0.5 > 0)", [], [at_half])
    # ... which is not the relation with -f: (0.5 - b[s2]) > 0 is false at b[s2] = 0.5
    assert not holds("0.5 - b[s2] > 0", [], [at_half])
    # the bare function is "> 0"
    assert not holds("b[s2] - 0.5", [], [at_half])
    assert holds("F G (0.2 - P(hazard)) | F G (P(goal) - 0.9)", [at_half], [low])
    assert holds("F G (P(hazard) < 0.2)", [at_half], [low])
    assert not holds("G (P(hazard) < 0.2)", [at_half], [low])
    assert holds("P(goal) < 0.6 U[0:1] P(goal) > 0.7", [at_half], [low])


def test_abstract_proposition_cannot_label_beliefs() -> None:
    with pytest.raises(FormulaError, match="abstract"):
        evaluate(parse("F p"), [], [[0.25] * 4], model=tiny_model())


# -- property: agrees with an independent brute-force evaluator --------------------------------


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(ltl_formulas(), lasso_words())
def test_agrees_with_brute_force(f, word) -> None:
    prefix, loop = word
    assert evaluate(f, prefix, loop) == brute_force(f, prefix, loop)


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(ltl_formulas(max_leaves=5), lasso_words())
def test_truth_is_shift_invariant(f, word) -> None:
    """Position i of the lasso evaluates like the word that starts at i."""
    prefix, loop = word
    vals = evaluate_positions(f, prefix, loop)
    full = list(prefix) + list(loop)
    k = len(prefix)
    for i in range(len(full)):
        if i < k:
            sub_prefix, sub_loop = full[i:k], loop
        else:
            j = i - k
            sub_prefix, sub_loop = [], loop[j:] + loop[:j]
        assert vals[i] == evaluate(f, sub_prefix, sub_loop)


def test_numpy_letters_ok() -> None:
    m = tiny_model()
    beliefs = np.array([[0.25, 0.25, 0.0, 0.5], [0.1, 0.0, 0.1, 0.8]])
    assert evaluate(parse("X G (P(goal) > 0.7)"), beliefs[:1], beliefs[1:], model=m)
