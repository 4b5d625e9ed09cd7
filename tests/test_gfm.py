"""The verifier's "optimal" epsilon rule needs an automaton that is good for MDPs (issue 10,
item 6): an imported LDBA that must guess the future is refused with a one-line error, unless
the caller vouches for it; the translator's automata keep working."""

from __future__ import annotations

import numpy as np
import pytest

from automata.hoa import from_hoa
from automata.translator import translate
from toolkit.model import POMDP
from toolkit.policy import (
    Controller,
    FiniteStateController,
    PolicyError,
    alpha_policy,
    as_controller,
)
from toolkit.product import EpsilonMove, product
from verification.exact import verify_exact
from verification.montecarlo import verify_montecarlo

HALF = [0.0, 0.5, 0.5]
# One fair coin flip, then the coin stays; the observation reveals the side.
COIN = POMDP.create(["start", "heads", "tails"], ["wait"], ["h", "t"],
                    T=[[HALF, [0, 1, 0], [0, 0, 1]]], Z=[[0.5, 0.5], [1, 0], [0, 1]],
                    R=[0, 0, 0], discount=0.9, p0=[1, 0, 0], name="coin")
# Every word is accepted, but the LDBA's jump (at the first belief) must guess the flip
# that the second letter shows: maximising over the jumps gives 1/2, not 1.
GUESS = """HOA: v1
States: 4
Start: 0
AP: 1 "P(heads) > 0.5"
acc-name: Buchi
Acceptance: 1 Inf(0)
--BODY--
State: 0
[t] 1
[t] 2
State: 1
[0] 3
State: 2
[!0] 3
State: 3 {0}
[t] 3
--END--
"""
SIDES = "F G (P(heads) > 0.5) | F G (P(tails) > 0.5)"


def _exact(prod, policy=lambda b: 0, **kw):
    res = verify_exact(prod, policy, compare_max=False, **kw)
    return res.lower, res.upper


def test_optimal_rule_is_refused_for_an_automaton_that_must_guess():
    prod = product(COIN, from_hoa(GUESS))
    assert prod.ldba.epsilon_edges
    for run in (lambda: verify_exact(prod, lambda b: 0),
                lambda: verify_montecarlo(prod, lambda b: 0, runs=50,
                                          rng=np.random.default_rng(0)),
                lambda: as_controller(FiniteStateController((0,), ((0, 0),)), prod),
                lambda: as_controller(alpha_policy([[1, 2, 3]], [0]), prod)):
        with pytest.raises(PolicyError) as err:
            run()
        message = str(err.value)
        assert "\n" not in message and "'optimal'" in message
        assert "epsilon=" in message and "--epsilon" in message
        assert "assume_good_for_mdps=True" in message
    # the other rules are the user's choice and stay allowed: never jumping loses, jumping at
    # once along the first edge guesses heads
    assert _exact(prod, epsilon="never") == (0.0, 0.0)
    assert _exact(prod, epsilon="first") == (0.5, 0.5)
    assert as_controller(lambda b: 0, prod, epsilon=lambda b, q: None).act(COIN.p0, 0) == 0
    assert not prod.ldba.good_for_mdps


def test_assumed_good_for_mdps_is_the_users_responsibility():
    # the user vouches for an automaton that is not good for MDPs: the maximum over the
    # jumps is reported, 1/2, although every word is accepted
    prod = product(COIN, from_hoa(GUESS, assume_good_for_mdps=True))
    assert _exact(prod) == (0.5, 0.5)


def test_translated_automata_keep_the_optimal_rule():
    ldba = translate(SIDES)
    assert ldba.epsilon_edges and ldba.good_for_mdps
    assert _exact(product(COIN, ldba)) == (1.0, 1.0)
    # its HOA text loses the mark, and telling from_hoa gives the same figure again
    with pytest.raises(PolicyError, match="not marked good for MDPs"):
        verify_exact(product(COIN, from_hoa(ldba.to_hoa())), lambda b: 0)
    assert _exact(product(COIN, from_hoa(ldba.to_hoa(), assume_good_for_mdps=True))) == (1, 1)


def test_controllers_that_leave_jumps_to_the_verifier_are_refused_too():
    prod = product(COIN, from_hoa(GUESS))
    by_verifier = Controller(prod, None, lambda b, q, m: 0, None, True)
    with pytest.raises(PolicyError, match="leaves its epsilon-moves to the verifier"):
        as_controller(by_verifier, prod)

    class Learned:  # like a LearnedPolicy: a controller(product) of its own
        def __init__(self, by_verifier):
            self.by_verifier = by_verifier

        def act(self, b, q):
            return 0

        def controller(self, product):
            return Controller(product, None, lambda b, q, m: 0, None, self.by_verifier)

    with pytest.raises(PolicyError, match=r"Learned.controller\(product\) leaves its"):
        as_controller(Learned(True), prod)
    assert not as_controller(Learned(False), prod).epsilon_by_verifier

    class Jumper:  # chooses its own jumps: heads, then nothing to do
        def act(self, b, q):
            return EpsilonMove(prod.epsilon_actions[0][1]) if q == prod.initial_state else 0

    assert _exact(prod, Jumper()) == (0.5, 0.5)
