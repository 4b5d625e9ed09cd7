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


def _session(P: object, **options: object) -> object:
    from toolkit.learner import LearnerSession

    return LearnerSession(P, rng=np.random.default_rng(0), **options)  # type: ignore[arg-type]


def test_auto_frontier_turns_to_the_heuristic_when_nothing_is_proven() -> None:
    # the goal lies far from the start: after the first iterations nothing is proven
    P = product(reachavoid(), translate(REACHAVOID_FORMULA))
    auto = _session(P, max_seconds=60, max_iterations=14, guide_after=0.0, precision=1e-2,
                    sweeps=5)
    res = auto.run(60)  # type: ignore[attr-defined]
    assert auto._L.vp_state is not None  # type: ignore[attr-defined]
    assert any(GUIDED in note for note in res.notes)
    plain = _session(P, max_seconds=60, max_iterations=14, guide_after=0.0,
                     frontier="accepting", precision=1e-2, sweeps=5)
    plain.run(60)  # type: ignore[attr-defined]
    assert plain._L.vp_state is None  # type: ignore[attr-defined]


def test_auto_frontier_keeps_optimism_where_it_proves_acceptance() -> None:
    # a 3 x 3 grid, the goal two steps from the start: optimism proves it at once
    P = product(reachavoid(3), translate(REACHAVOID_FORMULA))
    auto = _session(P, max_seconds=60, max_iterations=14, guide_after=0.0)
    res = auto.run(60)  # type: ignore[attr-defined]
    assert auto._L.vp_state is None  # type: ignore[attr-defined]
    assert not any(GUIDED in note for note in res.notes)
    assert res.graph_satisfaction > 0.5


def test_the_switch_keeps_the_node_budget() -> None:
    # after the switch the loop must count the fresh graph's nodes, not the old graph's
    P = product(reachavoid(), translate(REACHAVOID_FORMULA))
    capped = learn(P, rng=np.random.default_rng(0), max_seconds=200, max_iterations=60,
                   max_nodes=1500, guide_after=0.0, precision=1e-2, sweeps=5)
    assert any(GUIDED in note for note in capped.notes)
    assert any("max_nodes = 1500" in note for note in capped.notes)
    assert capped.nodes < 3000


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
    # the roots come first, expanded (as a session begins), and nothing else is left
    assert L.roots.tolist() == [0, 1, 2]
    np.testing.assert_array_equal(L.g.B[L.roots], roots[0])
    np.testing.assert_array_equal(L.g.q[L.roots], roots[1])
    assert all(L.g.expanded(int(r)) for r in L.roots)
    assert not any(L.g.expanded(i) for i in range(3, L.g.n))
    assert L.g.records >= records
    res = session.run(30)  # and learning goes on from there
    assert res.nodes > 3
