"""The learner's frontier heuristic: the discounted fully observable product
(:func:`toolkit.learner.state_satisfaction`) and ``frontier="auto"``, which turns to it when
optimistic exploration has proven nothing."""

from __future__ import annotations

import numpy as np
import pytest

from automata.translator import translate
from toolkit.domains.reachavoid import REACHAVOID_FORMULA, reachavoid
from toolkit.errors import ModelError
from toolkit.learner import learn, state_satisfaction
from toolkit.model import POMDP
from toolkit.product import product

GUIDED = "guided by the fully observable product"


def _open_grid(n: int = 5) -> tuple[POMDP, list[tuple[int, int]]]:
    """A deterministic n x n grid without obstacles, goal at the top middle."""
    m = reachavoid(n, obstacles=[], goal=(n // 2, n - 1), start=[(0, 0)], slip=0.0)
    cells = [(x, y) for y in range(n) for x in range(n) if (x, y) != (n // 2, n - 1)]
    return m, cells


@pytest.mark.parametrize("rho", [0.5, 0.9, 0.95])
def test_discounted_values_count_the_steps_to_acceptance(rho: float) -> None:
    # deterministic moves: V(s) = rho ** (d(s) + c) with d the Manhattan distance to the goal
    # and c the same for every cell, so that the ratio of two cells is rho to their difference
    n = 5
    m, cells = _open_grid(n)
    P = product(m, translate(REACHAVOID_FORMULA))
    V = state_satisfaction(P, rho)[:, P.initial_state]
    gx, gy = n // 2, n - 1
    near = (gy - 1) * n + gx  # the cell south of the goal, one step away
    for x, y in cells:
        d = abs(x - gx) + abs(y - gy)
        assert V[y * n + x] == pytest.approx(V[near] * rho ** (d - 1), rel=1e-9)
    assert 0 < V[near] < 1


def test_discounted_values_lie_below_the_probabilities() -> None:
    m = reachavoid(7, slip=0.2)
    P = product(m, translate(REACHAVOID_FORMULA))
    plain = state_satisfaction(P)
    disc = state_satisfaction(P, 0.95)
    assert np.all(disc <= plain + 1e-9)
    assert np.all(disc >= -1e-12)
    # and they say more: cells that reach the goal alike are told apart by their distance
    far = disc[:, P.initial_state] < 0.6 * plain[:, P.initial_state]
    near = disc[:, P.initial_state] > 0.9 * plain[:, P.initial_state]
    assert far.any() and near.any()


def test_auto_frontier_turns_to_the_heuristic_when_nothing_is_proven() -> None:
    # the goal lies far from the start: after one iteration nothing accepting is recorded
    P = product(reachavoid(), translate(REACHAVOID_FORMULA))
    rng = np.random.default_rng(0)
    guided = learn(P, rng=rng, max_seconds=60, max_iterations=3, guide_after=0.0)
    assert any(GUIDED in note for note in guided.notes)
    plain = learn(P, rng=np.random.default_rng(0), max_seconds=60, max_iterations=3,
                  guide_after=0.0, frontier="accepting")
    assert not any(GUIDED in note for note in plain.notes)
    late = learn(P, rng=np.random.default_rng(0), max_seconds=60, max_iterations=3,
                 guide_after=1.0)
    assert not any(GUIDED in note for note in late.notes)


@pytest.mark.parametrize("option", [{"guide_discount": 1.0}, {"guide_discount": 0.0},
                                    {"guide_after": -0.1}, {"guide_after": 1.5},
                                    {"frontier": "nearest"}])
def test_guide_options_are_checked(option: dict[str, object]) -> None:
    P = product(reachavoid(3), translate(REACHAVOID_FORMULA))
    name = next(iter(option))
    with pytest.raises(ModelError, match=name):
        learn(P, rng=np.random.default_rng(0), max_seconds=1, **option)  # type: ignore[arg-type]


def test_restart_keeps_the_roots_and_the_transition_count() -> None:
    from toolkit.learner import LearnerSession

    P = product(reachavoid(5), translate(REACHAVOID_FORMULA))
    session = LearnerSession(P, rng=np.random.default_rng(0), max_seconds=60,
                             max_iterations=4, frontier="accepting")
    session.run(30)
    L = session._L
    extra = np.eye(P.model.n_states)[[3, 7]]
    session.add_beliefs(extra, np.array([P.initial_state, P.initial_state]))
    before_n, records = L.g.n, L.g.records
    roots = L.g.B[L.roots].copy(), L.g.q[L.roots].copy()
    assert before_n > L.roots.size  # something was explored besides the roots
    L.restart()
    assert session._run is not None
    session._run.current = 0  # as the switch does: the trajectory starts again at (p0, q0)
    assert L.g.n == L.roots.size == 3
    np.testing.assert_array_equal(L.g.B[L.roots], roots[0])
    np.testing.assert_array_equal(L.g.q[L.roots], roots[1])
    assert L.g.records == records and L.g.n_pairs == 0
    res = session.run(30)  # and learning goes on from there
    assert res.nodes > 3
