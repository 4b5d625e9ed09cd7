"""Labels L(b) and binding to a model: single vs batch, strict vs non-strict, margin, names."""

from __future__ import annotations

import numpy as np
import pytest
from automata_strategies import relations, tiny_model
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from automata import FormulaError, labeler, pack_labels, parse
from toolkit.errors import ModelError

MODEL = tiny_model()  # states: tiger-left, 0, s1, s2; hazard = {tiger-left, 0}; goal = {s2}


def test_labels_follow_the_papers_definition() -> None:
    f = parse("F G (P(hazard) < 0.1) | F G (P(goal) > 0.8)")
    lab = labeler(f, MODEL)
    assert [str(p) for p in lab.propositions] == ["P(hazard) < 0.1", "P(goal) > 0.8"]
    b = np.array([0.05, 0.0, 0.05, 0.9])
    assert lab.label(b).tolist() == [True, True]
    assert lab.letter(b) == frozenset(lab.propositions)
    assert lab.label([0.5, 0.0, 0.0, 0.5]).tolist() == [False, False]


def test_names_indices_quotes_and_regions() -> None:
    lab = labeler(
        parse('b[tiger-left] > 0.3 & b["0"] > 0.3 & b[1] > 0.3 & P(s1, goal) > 0.3 & b[3] > 0.3'),
        MODEL,
    )
    b = np.array([0.4, 0.0, 0.2, 0.4])
    # b[1] is the state named "0" (index 1): index only when no state has that name
    assert lab.label(b).tolist() == [True, False, False, True, True]


def test_strict_and_non_strict_differ_at_equality() -> None:
    lab = labeler(
        parse("P(goal) > 0.5 & P(goal) >= 0.5 & P(hazard) < 0.5 & P(hazard) <= 0.5"), MODEL
    )
    b = np.array([0.25, 0.25, 0.0, 0.5])
    assert lab.label(b).tolist() == [False, True, False, True]


def test_negation_is_not_the_negated_function() -> None:
    f = parse("!(b[s2] - 0.5 > 0) & 0.5 - b[s2] > 0")
    lab = labeler(f, MODEL)
    b = np.array([0.25, 0.25, 0.0, 0.5])
    # atoms: b[s2] - 0.5 > 0 (false at 0.5) and 0.5 - b[s2] > 0 (also false at 0.5)
    assert lab.label(b).tolist() == [False, False]


def test_margin_gives_robust_labels() -> None:
    f = parse("P(goal) > 0.5 & P(goal) >= 0.5 & P(goal) < 0.5 & P(goal) <= 0.5")
    b_close = np.array([0.24, 0.25, 0.0, 0.51])
    assert labeler(f, MODEL).label(b_close).tolist() == [True, True, False, False]
    assert labeler(f, MODEL, margin=0.05).label(b_close).tolist() == [False, False, False, False]
    b_far = np.array([0.1, 0.1, 0.0, 0.8])
    assert labeler(f, MODEL, margin=0.05).label(b_far).tolist() == [True, True, False, False]
    # a negative margin widens
    assert labeler(f, MODEL, margin=-0.05).label(b_close).tolist() == [True, True, True, True]
    with pytest.raises(FormulaError):
        labeler(f, MODEL, margin=float("nan"))


def test_nonlinear_functions_and_entropy() -> None:
    f = parse(
        "b[s1]*b[s2] >= 0.02 & entropy(b) <= 0.5 & sqrt(b[s1]) + exp(-P(hazard)) > 1"
        " & min(b[s1], b[s2]) < 0.2 & max(b[s1], b[s2]) > 0.6 & log(b[s2]) > -1"
        " & abs(b[s1] - b[s2]) > 0.5 & b[s2]^2/(b[s1] + 1) > 0.4"
    )
    lab = labeler(f, MODEL)
    b = np.array([0.0, 0.0, 0.1, 0.9])
    ent = -(0.1 * np.log(0.1) + 0.9 * np.log(0.9))
    expected = [
        0.1 * 0.9 >= 0.02,
        ent <= 0.5,
        np.sqrt(0.1) + np.exp(-0.0) > 1,
        True,
        True,
        np.log(0.9) > -1,
        0.8 > 0.5,
        0.81 / 1.1 > 0.4,
    ]
    assert lab.label(b).tolist() == expected
    # entropy uses 0 log 0 = 0
    assert labeler(parse("entropy(b) <= 0"), MODEL).label([0, 0, 0, 1.0]).tolist() == [True]


def test_undefined_values_are_false() -> None:
    lab = labeler(parse("b[s1]/b[s2] > 0 & b[s1]/b[s2] <= 0"), MODEL)
    # 0/0 is NaN: both relations are false (so !(f > 0) differs from f <= 0 there)
    assert lab.label([0.5, 0.5, 0.0, 0.0]).tolist() == [False, False]


def test_batch_shape_and_codes() -> None:
    lab = labeler(parse("P(goal) > 0.5 & b[s1] > 0.1 & P(hazard) < 0.2"), MODEL)
    B = np.array([[0.0, 0.0, 0.2, 0.8], [0.5, 0.5, 0.0, 0.0]])
    bits = lab.labels(B)
    assert bits.shape == (2, 3) and bits.dtype == bool
    assert lab.codes(B).tolist() == [0b111, 0b000]
    assert pack_labels(np.array([[True, False, True]])).tolist() == [5]
    assert lab.labels(np.zeros((0, 4))).shape == (0, 3)
    with pytest.raises(ModelError, match="4"):
        lab.labels(np.zeros((3, 5)))
    with pytest.raises(ModelError):
        lab.label(np.zeros((2, 4)))


def test_constant_relation_broadcasts() -> None:
    lab = labeler(parse("0.2 < 0.3 & P(goal) > 0.5"), MODEL)
    assert lab.labels(np.array([[0, 0, 0, 1.0], [1.0, 0, 0, 0]])).tolist() == [
        [True, True],
        [True, False],
    ]


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    st.lists(relations, min_size=1, max_size=4),
    st.integers(0, 2**32 - 1),
    st.sampled_from([0.0, 0.01]),
)
def test_single_and_batch_agree(rels, seed, margin) -> None:
    lab = labeler(rels, MODEL, margin=margin)
    rng = np.random.default_rng(seed)
    B = rng.dirichlet(np.ones(4), size=40)
    B[:5] = np.eye(4)[rng.integers(4, size=5)]  # vertices of the simplex: zeros everywhere
    B[5] = [0.25, 0.25, 0.25, 0.25]
    batch = lab.labels(B)
    for i in range(len(B)):
        assert (lab.label(B[i]) == batch[i]).all()


# -- binding errors ---------------------------------------------------------------------------


def test_unknown_state_is_named() -> None:
    with pytest.raises(ModelError, match="unknown state 'tiger-right' in b\\[tiger-right\\]"):
        labeler(parse("b[tiger-right] > 0.5"), MODEL)
    with pytest.raises(ModelError, match="'hazrd'.*regions: goal, hazard"):
        labeler(parse("P(hazrd) < 0.1"), MODEL)
    with pytest.raises(ModelError, match="index 7"):
        labeler(parse("b[7] > 0.5"), MODEL)


def test_abstract_propositions() -> None:
    f = parse("G (p -> F (P(goal) > 0.8))")
    # fine for rendering and translation ...
    assert str(f) == "G (p -> F (P(goal) > 0.8))"
    # ... an error where a model must label beliefs, naming the proposition
    with pytest.raises(FormulaError, match="proposition p is abstract"):
        labeler(f, MODEL)
