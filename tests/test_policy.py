"""Policies and controllers (toolkit.policy), SARSOP .policy files."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from automata.translator import translate
from toolkit.domains import exact_landmark_gridworld, tiger
from toolkit.errors import ParseError
from toolkit.policy import (
    AlphaVectorPolicy,
    BeliefPolicy,
    FiniteStateController,
    PolicyError,
    alpha_policy,
    as_controller,
    format_sarsop_policy,
    read_sarsop_policy,
    write_sarsop_policy,
)
from toolkit.product import EpsilonMove, product

PAPER = "F G (P(hazard) < 0.1) | F G (P(goal) > 0.8)"


@pytest.fixture
def grid_product():
    model = exact_landmark_gridworld(3, 3, hazard=((1, 1),), goal=((2, 2),))
    return product(model, translate(PAPER))


def test_epsilon_rules(grid_product):
    prod = grid_product
    A = prod.model.n_actions
    q0 = prod.initial_state
    b = prod.model.p0
    opt = as_controller(lambda b: "east", prod)
    assert opt.epsilon_by_verifier and opt.act(b, q0) == prod.model.action_index("east")
    never = as_controller(lambda b: "east", prod, epsilon="never")
    assert not never.epsilon_by_verifier and never.act(b, q0) == prod.model.action_index("east")
    first = as_controller(lambda b: "east", prod, epsilon="first")
    assert first.act(b, q0) == A
    t = prod.epsilon_actions[1][1]
    user = as_controller(
        lambda b: 0, prod, epsilon=lambda b, q: EpsilonMove(t) if q == q0 else None
    )
    assert user.act(b, q0) == A + 1 and user.act(b, t) == 0
    with pytest.raises(PolicyError, match="unknown epsilon rule"):
        as_controller(lambda b: 0, prod, epsilon="sometimes")


def test_objects_with_act_choose_their_own_epsilon_moves(grid_product):
    prod = grid_product

    class Jumper:
        def act(self, b, q):
            return EpsilonMove(prod.epsilon_actions[0][1]) if q == prod.initial_state else "north"

    c = as_controller(Jumper(), prod)
    assert not c.epsilon_by_verifier
    assert c.act(prod.model.p0, prod.initial_state) == prod.model.n_actions
    assert c.act(prod.model.p0, prod.epsilon_actions[0][1]) == prod.model.action_index("north")


def test_finite_state_controller_memory():
    model = tiger()
    prod = product(model, translate("true"))
    # listen twice; open the door opposite the last roar
    fsc = FiniteStateController(actions=(0, 0, 2, 1), transitions=((1, 1), (3, 2), (0, 0), (0, 0)))
    c = as_controller(fsc, prod)
    assert c.has_memory and c.memory0 == 0
    m = c.next_memory(c.memory0, 0, 0)
    m = c.next_memory(m, 0, 1)
    assert m == 2 and c.act(model.p0, 0, m) == 2
    assert c.next_memory(m, model.n_actions, -1) == m  # an epsilon-action keeps the node
    with pytest.raises(PolicyError, match="successor node"):
        as_controller(FiniteStateController((0,), ((0,),)), prod)
    with pytest.raises(PolicyError, match="plays action 7"):
        as_controller(FiniteStateController((7,), ((0, 0),)), prod)


def test_alpha_vector_policy_for_another_model_is_rejected():
    prod = product(tiger(), translate("true"))
    with pytest.raises(PolicyError, match="another model"):
        as_controller(alpha_policy([[1, 2, 3]], [0]), prod)
    with pytest.raises(PolicyError, match="3 actions"):
        as_controller(alpha_policy([[1, 2]], [5]), prod)
    with pytest.raises(PolicyError, match="cannot use"):
        as_controller(42, prod)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), k=st.integers(1, 6), s=st.integers(2, 5))
def test_alpha_policy_batch_agrees_with_single_and_with_a_loop(seed, k, s):
    rng = np.random.default_rng(seed)
    alphas = rng.normal(size=(k, s))
    actions = rng.integers(0, 3, size=k)
    pol = AlphaVectorPolicy(alphas, actions)
    B = rng.dirichlet(np.ones(s), size=20)
    batch = pol.act_batch(B)
    for b, a in zip(B, batch, strict=True):
        values = [float(al @ b) for al in alphas]
        best = max(range(k), key=lambda i: (values[i], -i))  # first maximiser
        assert a == actions[best] == pol(b)
        assert pol.value(b) == pytest.approx(max(values))


def test_sarsop_round_trip_is_exact(tmp_path):
    rng = np.random.default_rng(0)
    pol = AlphaVectorPolicy(rng.normal(size=(5, 2)) * 100, np.array([0, 1, 2, 0, 0]))
    path = tmp_path / "tiger.policy"
    write_sarsop_policy(pol, path, model_name="tiger.95")
    back = read_sarsop_policy(path, tiger())
    np.testing.assert_array_equal(back.alphas, pol.alphas)
    np.testing.assert_array_equal(back.actions, pol.actions)
    assert "vectorLength=\"2\"" in format_sarsop_policy(pol)


def test_reads_sarsop_layout(tmp_path):
    # The layout SARSOP (APPL 0.96) writes, with its whitespace and trailing spaces.
    text = """<?xml version="1.0" encoding="ISO-8859-1"?>

<Policy version="0.1" type="value" model="tiger.95.POMDP" \
xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="policyx.xsd">
<AlphaVector vectorLength="2" numObsValue="1" numVectors="2">
<Vector action="0" obsValue="0">-81.5975 28.4025 </Vector>
<Vector action="1" obsValue="0">3.5 19.5 </Vector>
</AlphaVector> </Policy>
"""
    path = tmp_path / "t.policy"
    path.write_text(text)
    pol = read_sarsop_policy(path)
    assert pol.alphas.shape == (2, 2) and pol.actions.tolist() == [0, 1]


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("<Policy><AlphaVector>", ":1:"),
        ("<Policy></Policy>", "no <AlphaVector>"),
        ("<Policy><AlphaVector></AlphaVector></Policy>", "no <Vector>"),
        ('<Policy><AlphaVector>\n<Vector action="x">1 2</Vector></AlphaVector></Policy>',
         ":2:1: vector 0"),
        ('<Policy><AlphaVector><Vector action="0">1 2</Vector>\n<Vector action="0">1</Vector>'
         "</AlphaVector></Policy>", ":2:1: vector 1 has 1 entries"),
    ],
)
def test_malformed_policy_files_name_the_line(tmp_path, text, match):
    path = tmp_path / "bad.policy"
    path.write_text(text)
    with pytest.raises(ParseError, match=match):
        read_sarsop_policy(path)


def test_belief_policy_batch_form(grid_product):
    prod = grid_product
    pol = BeliefPolicy(lambda b: 0, batch=lambda B: np.zeros(len(B), dtype=int))
    c = as_controller(pol, prod)
    assert c.vectorised
    assert c.act_batch(np.tile(prod.model.p0, (3, 1)), np.zeros(3)).tolist() == [0, 0, 0]
    assert not as_controller(pol, prod, epsilon="first").vectorised
