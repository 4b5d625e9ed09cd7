"""Pruning LDBA letters that no belief can produce."""

from __future__ import annotations

import numpy as np
import pytest

from automata.labels import labeler
from automata.ldba import check_ldba, guard_cubes
from automata.simplex import restrict_to_simplex
from automata.syntax import parse
from automata.translator import translate
from toolkit.domains import gridworld


@pytest.fixture(scope="module")
def grid():
    return gridworld()


def _cubes(auto):
    return {c for es in auto.edges for e in es for c in guard_cubes(auto.bdd, e.guard, auto.n_aps)}


def test_impossible_combination_is_removed(grid):
    auto = translate(parse("G F (P(goal) > 0.8) & G (P(goal) < 0.1 | P(hazard) < 0.5)"))
    pruned, report = restrict_to_simplex(auto, grid)
    check_ldba(pruned)
    assert report.cubes_removed >= 1 and report.nonlinear_aps == ()
    i_hi = [str(a) for a in pruned.aps].index("P(goal) > 0.8")
    i_lo = [str(a) for a in pruned.aps].index("P(goal) < 0.1")
    both = (1 << i_hi) | (1 << i_lo)

    def says_both(cube):
        mask, value = cube
        return mask & both == both and value & both == both

    assert any(says_both(c) for c in _cubes(auto))
    assert not any(says_both(c) for c in _cubes(pruned))


@pytest.mark.parametrize(
    ("text", "possible"),
    [
        ("G (P(goal) >= 0.5 & P(goal) <= 0.5)", True),  # equality is a belief
        ("G (P(goal) > 0.5 & P(goal) <= 0.4)", False),
        # Slack exactly 0: within the LP tolerance, so the letter is (conservatively) kept.
        ("G (P(goal) > 0.5 & P(goal) <= 0.5)", True),
        ("G (P(goal) + P(hazard) > 1.1)", False),  # disjoint regions: at most 1
        ("G (P(goal) + P(hazard) >= 1)", True),
        ("G (b[c0_0] > 0.6 & b[c1_1] > 0.6)", False),
    ],
)
def test_strict_and_non_strict_relations(grid, text, possible):
    auto = translate(parse(text))
    pruned, _ = restrict_to_simplex(auto, grid)
    assert (pruned.n_states > 0 and bool(pruned.accepting)) == possible


def test_nonlinear_relations_are_kept(grid):
    auto = translate(parse("G (b[c0_0] * b[c1_1] > 0.3 & P(goal) > 0.8)"))
    pruned, report = restrict_to_simplex(auto, grid)
    assert report.nonlinear_aps == (0,)
    assert _cubes(pruned) == _cubes(auto)  # b0*b1 > 0.3 with P(goal) > 0.8 is not refuted


def test_language_on_belief_words_is_unchanged(grid):
    rng = np.random.default_rng(3)
    for text in ["F G (P(goal) < 0.1) | F G (P(goal) > 0.8)",
                 "G (P(hazard) < 0.2 -> X (P(goal) > 0.5 | P(goal) < 0.05)) & G F (P(goal) > 0.5)",
                 "(P(goal) < 0.3) U (P(goal) > 0.6 & P(hazard) < 0.1)"]:
        auto = translate(parse(text))
        pruned, _ = restrict_to_simplex(auto, grid)
        lab = labeler(auto.aps, grid)
        for _ in range(200):
            n_pre, n_loop = rng.integers(0, 4), rng.integers(1, 4)
            beliefs = rng.dirichlet(np.full(grid.n_states, 0.3), size=n_pre + n_loop)
            letters = [int(x) for x in lab.codes(beliefs)]
            pre, loop = letters[:n_pre], letters[n_pre:]
            assert auto.accepts(pre, loop) == pruned.accepts(pre, loop)
