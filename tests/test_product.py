"""The product belief MDP (toolkit.product) against a direct, dense computation."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from automata.translator import translate
from tests.conftest import random_model
from toolkit import belief
from toolkit.domains import exact_landmark_gridworld, tag
from toolkit.errors import ModelError
from toolkit.product import SINK, EpsilonMove, ProductError, product

PAPER = "F G (P(hazard) < 0.1) | F G (P(goal) > 0.8)"


def _reference_successors(model, ldba, b, q, a):
    """Dense Bayes updates for every observation, the automaton read from the labels by hand."""
    from automata.labels import labeler

    lab = labeler(list(ldba.aps), model)
    letter = int(lab.codes(b[None, :])[0])
    q2 = ldba.step(q, letter)
    q2 = SINK if q2 is None else q2
    out = {}
    pred = b @ model.T_dense()[a]
    for o in range(model.n_observations):
        joint = pred * model.Z[a][:, o]
        p = joint.sum()
        if p > 0:
            out[o] = (p, joint / p, q2)
    return out


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n_s=st.integers(2, 6), n_o=st.integers(1, 4))
def test_successors_match_dense_reference(seed, n_s, n_o):
    rng = np.random.default_rng(seed)
    model = random_model(rng, n_s, 2, n_o)
    s0 = model.states[0]
    ldba = translate(f'G F (b["{s0}"] > 0.3) | F G (b["{s0}"] < 0.5)')
    prod = product(model, ldba)
    b = rng.dirichlet(np.ones(n_s))
    for q in range(ldba.n_states):
        for a in range(model.n_actions):
            got = prod.successors(b, q, a)
            ref = _reference_successors(model, ldba, b, q, a)
            assert sorted(int(o) for o in got.observations) == sorted(ref)
            np.testing.assert_allclose(got.probabilities.sum(), 1.0, atol=1e-12)
            for p, b2, q2, o in zip(got.probabilities, got.beliefs, got.states,
                                    got.observations, strict=True):
                rp, rb, rq = ref[int(o)]
                assert p == pytest.approx(rp, abs=1e-12)
                np.testing.assert_allclose(b2, rb, atol=1e-12)
                assert q2 == rq


def test_epsilon_actions_follow_the_ldba():
    model = exact_landmark_gridworld(3, 3, hazard=((1, 1),), goal=((2, 2),))
    ldba = translate(PAPER)
    prod = product(model, ldba)
    A = model.n_actions
    assert prod.epsilon_actions == tuple(ldba.epsilon_edges)
    assert len(prod.epsilon_actions) == 2
    q0 = prod.initial_state
    assert prod.epsilon_actions_at(q0) == (A, A + 1)
    assert prod.enabled_actions(q0) == (*range(A), A, A + 1)
    s = prod.successors(model.p0, q0, A + 1)
    assert s.probabilities.tolist() == [1.0]
    np.testing.assert_array_equal(s.beliefs[0], model.p0)
    assert int(s.states[0]) == prod.epsilon_actions[1][1]
    assert prod.action_name(A) == "eps1"
    target = prod.epsilon_actions[0][1]
    assert prod.resolve(EpsilonMove(target), q0) == A
    with pytest.raises(ProductError, match="no such epsilon-edge"):
        prod.resolve(EpsilonMove(target), target)
    with pytest.raises(ProductError, match="enabled"):
        prod.successors(model.p0, target, A)


def test_label_of_the_belief_being_left():
    # G (P(goal) < 0.5) from a point mass in the goal: the first step reads b0 and dies at once,
    # whatever the successor belief is.
    model = exact_landmark_gridworld(2, 2, hazard=(), goal=((0, 0),), start=((0, 0),))
    prod = product(model, translate("G (P(goal) < 0.5)"))
    s = prod.successors(model.p0, prod.initial_state, 0)
    assert set(s.states.tolist()) == {SINK}
    assert not prod.is_accepting(SINK)
    # and the sink stays the sink
    s2 = prod.successors(s.beliefs[0], SINK, 0)
    assert set(s2.states.tolist()) == {SINK}


def test_unknown_state_names_and_bad_beliefs():
    model = exact_landmark_gridworld(2, 2, hazard=(), goal=((1, 1),))
    with pytest.raises(ModelError, match="nowhere"):
        product(model, translate("G (P(nowhere) < 0.5)"))
    prod = product(model, translate("G (P(goal) < 0.5)"))
    with pytest.raises(ModelError, match="shape"):
        prod.successors(np.ones(3) / 3, 0, 0)
    with pytest.raises(ProductError, match="out of range"):
        prod.successors(model.p0, 0, -1)


def test_sparse_successors_on_tag_agree_with_the_dense_filter():
    model = tag()
    prod = product(model, translate("true"))
    rng = np.random.default_rng(3)
    b = model.p0
    for _ in range(5):
        a = int(rng.integers(model.n_actions))
        got = prod.successors(b, 0, a)
        ref = belief.successors(model, b, a)
        keep = np.flatnonzero(ref.probabilities > 0)
        np.testing.assert_array_equal(got.observations, keep)
        np.testing.assert_allclose(got.probabilities, ref.probabilities[keep], atol=1e-12)
        np.testing.assert_allclose(got.beliefs, ref.beliefs[keep], atol=1e-12)
        b = got.beliefs[int(rng.integers(len(keep)))]
