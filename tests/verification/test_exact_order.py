"""Exploration order of the exact verifier: breadth-first and most-probable-first.

The bounds are sound whatever the order (they are computed on the explored graph with the
frontier rejecting and accepting); the order only decides which graph a budget buys. With
fewer pending nodes than a batch (``verification.exact._BATCH``) both orders expand the same
nodes, so the tests that compare orders on small models make the batch small.
"""

from __future__ import annotations

import hashlib
import json
from unittest import mock

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import verification.exact as exact
from automata.translator import translate
from tests.model_strategies import observed_model
from toolkit.cli import build_parser, main
from toolkit.domains import tag, tiger
from toolkit.model import POMDP
from toolkit.policy import as_controller
from toolkit.product import product
from verification.exact import (
    DEFAULT_ORDER,
    ORDERS,
    VerificationError,
    explore,
    explore_all_actions,
    graph_bounds,
    verify_exact,
)

REACH_GOAL = "F (P(goal) > 0.5)"


def fork(k: int = 6, width: int = 4) -> POMDP:
    """A fully observable chain: from state 0, with probability 0.9 a path of ``k`` states to
    the absorbing ``goal``, with probability 0.1 a binary tree of depth ``width`` whose leaves
    loop. ``F (P(goal) > 0.5)`` holds with probability exactly 0.9 (the tree never reaches
    the goal). Breadth-first spends a budget on the tree (``2^(d-1)`` nodes at depth ``d``);
    most probable first walks the path (probability 0.9) before the tree (at most 0.1)."""
    tree = 2 ** (width + 1) - 1
    S = 1 + k + 1 + tree
    goal, root = k + 1, k + 2
    T = np.zeros((1, S, S))
    T[0, 0, 1], T[0, 0, root] = 0.9, 0.1
    for i in range(1, k + 1):
        T[0, i, i + 1] = 1.0
    T[0, goal, goal] = 1.0
    for j in range(tree):  # heap numbering: node j has children 2j + 1 and 2j + 2
        if 2 * j + 2 < tree:
            T[0, root + j, [root + 2 * j + 1, root + 2 * j + 2]] = 0.5
        else:
            T[0, root + j, root + j] = 1.0
    p0 = np.zeros(S)
    p0[0] = 1.0
    return POMDP.create(S, 1, S, T, np.eye(S), np.zeros((1, S)), 0.9, p0,
                        regions={"goal": [goal]}, name="fork")


def test_probability_first_buys_a_tighter_lower_bound_on_the_fork() -> None:
    """Expanding one node at a time, most probable first reaches the goal within ``k + 4``
    nodes (the start, the path, the tree's root, the goal and the accepting node): lower bound
    0.9, the exact value. Breadth-first, with the same budget, has not reached depth ``k + 1``:
    lower bound 0. Both intervals contain the value of the closed graph."""
    k = 6
    prod = product(fork(k), translate(REACH_GOAL))
    pol = as_controller(lambda b: 0, prod)
    closed = explore(prod, pol, max_nodes=10_000)
    assert closed.complete
    exact_value = graph_bounds(closed).lower
    assert abs(exact_value - 0.9) < 1e-12
    with mock.patch.object(exact, "_BATCH", 1):
        by_prob = explore(prod, pol, max_nodes=k + 4, order="probability")
        by_depth = explore(prod, pol, max_nodes=k + 4, order="breadth")
    lp, lb = graph_bounds(by_prob), graph_bounds(by_depth)
    assert by_prob.n_nodes <= k + 4 and by_depth.n_nodes <= k + 4
    assert not by_prob.complete and not by_depth.complete
    assert abs(lp.lower - 0.9) < 1e-12 and lb.lower == 0.0
    for b in (lp, lb):
        assert b.lower - 1e-12 <= exact_value <= b.upper + 1e-12
    # The tree's root, reached with probability 0.1, is the only node left unexpanded.
    assert by_prob.frontier.sum() == 1 and by_depth.frontier.sum() > 1


def test_verify_exact_passes_the_order_on() -> None:
    prod = product(fork(), translate(REACH_GOAL))
    with mock.patch.object(exact, "_BATCH", 1):
        rs = {o: verify_exact(prod, lambda b: 0, max_nodes=10, order=o) for o in ORDERS}
    assert rs["probability"].lower > rs["breadth"].lower
    for o, r in rs.items():
        assert r.parameters["order"] == o and json.loads(r.to_json())["parameters"]["order"] == o
        lo, hi = r.details["max_over_policies"]
        assert lo - 1e-12 <= 0.9 <= hi + 1e-12  # one action: the best policy is this one


FORMULAS = [REACH_GOAL, "G F (P(goal) > 0.5)", "F G (P(goal) < 0.5)",
            "(P(goal) < 0.5) U (P(goal) > 0.5)", "G (P(goal) < 0.5) | F G (P(goal) > 0.5)"]


@st.composite
def small_cases(draw: st.DrawFn) -> tuple[POMDP, list[int], str]:
    m = observed_model(draw, (2, 6), (1, 3), (0, 0), "random", mixed_start=True)
    acts = draw(st.lists(st.integers(0, m.n_actions - 1), min_size=m.n_states,
                         max_size=m.n_states))
    return m, acts, draw(st.sampled_from(FORMULAS))


@settings(max_examples=30, deadline=None)
@given(small_cases(), st.sampled_from(["optimal", "first"]), st.integers(1, 30),
       st.sampled_from([1, 2, 3, 256]))
def test_every_order_and_budget_brackets_the_closed_value(case, epsilon: str, budget: int,
                                                          batch: int) -> None:
    """On random fully observable models (the belief graph closes), the bounds of every order,
    budget and batch size contain the value of the closed graph, for the policy's graph and
    for the all-actions belief MDP."""
    model, acts, formula = case
    prod = product(model, translate(formula))
    pol = as_controller(lambda b: acts[int(np.argmax(b))], prod, epsilon=epsilon)
    closed = explore(prod, pol, max_nodes=100_000)
    closed_all = explore_all_actions(prod, max_nodes=100_000)
    assert closed.complete and closed_all.complete
    value, best = graph_bounds(closed).lower, graph_bounds(closed_all).lower
    with mock.patch.object(exact, "_BATCH", batch):
        for order in ORDERS:
            g = graph_bounds(explore(prod, pol, max_nodes=budget, order=order))
            assert g.lower - 1e-9 <= value <= g.upper + 1e-9
            a = graph_bounds(explore_all_actions(prod, max_nodes=budget, order=order))
            assert a.lower - 1e-9 <= best <= a.upper + 1e-9


@settings(max_examples=20, deadline=None)
@given(small_cases(), st.integers(1, 20), st.sampled_from([1, 3]))
def test_probability_bounds_are_nested_as_the_budget_grows(case, budget: int,
                                                           batch: int) -> None:
    """The most-probable-first exploration is the same sequence of expansions whatever the
    budget, cut later for a larger one: its bounds are nested."""
    model, acts, formula = case
    prod = product(model, translate(formula))
    pol = as_controller(lambda b: acts[int(np.argmax(b))], prod)
    with mock.patch.object(exact, "_BATCH", batch):
        small = graph_bounds(explore(prod, pol, max_nodes=budget, order="probability"))
        large = graph_bounds(explore(prod, pol, max_nodes=3 * budget, order="probability"))
    assert small.lower - 1e-12 <= large.lower <= large.upper <= small.upper + 1e-12


def _graph_digest(g: exact.BeliefGraph) -> str:
    """A digest of the graph's arrays, its numbers rounded to 12 decimals: BLAS gives
    matrix products whose last bits depend on the batch's size (OpenBLAS 0.3.31's one-row
    and many-row kernels differ), which must not change the digest of the same graph."""
    h = hashlib.sha256()
    for a in (g.beliefs.indptr, g.beliefs.indices, g.beliefs.data, g.automaton_states,
              g.depths, g.choice_start, g.choice_actions, g.src, g.dst, g.prob, g.observation,
              g.frontier):
        a = np.asarray(a)
        if a.dtype.kind == "f":
            a = np.round(a, 12) + 0.0  # + 0.0: -0.0 and 0.0 alike
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()[:16]


def test_breadth_order_is_the_graph_it_always_was() -> None:
    """``order="breadth"`` explores the graph of the breadth-first verifier, bit for bit:
    digests of its arrays, recorded with the verifier before the order option existed."""
    tp = product(tiger(), translate('F (P("tiger-left") > 0.9)'))
    tg = product(tag(), translate("G F (P(tagged) > 0.5)"))
    graphs = {
        "tiger listen": explore(tp, as_controller(lambda b: 0, tp), max_nodes=300,
                                order="breadth"),
        "tag north": explore(tg, as_controller(lambda b: 0, tg), max_nodes=5000,
                             order="breadth"),
        "tag all actions": explore_all_actions(tg, max_nodes=5000, order="breadth"),
    }
    got = {k: (g.n_nodes, _graph_digest(g)) for k, g in graphs.items()}
    # Re-recorded with rounded numbers (on 2973bb5 and after it: the same digests), when a
    # new OpenBLAS changed the last bits of one-row products.
    assert got == {
        "tiger listen": (300, "67187b16300bcf8a"),
        "tag north": (5000, "43a02d421f67179f"),
        "tag all actions": (5000, "bb2c3c26d34b2df8"),
    }


@pytest.mark.parametrize("batch", [1, 7])
def test_max_depth_means_the_same_in_both_orders(batch: int) -> None:
    """With ``max_depth`` and no other budget, both orders explore the same graph: every node
    closer than ``max_depth`` to the root expanded, the nodes at ``max_depth`` frontier, each
    node's depth its shortest distance. The default tolerance (a few units in the last place)
    makes the node set independent of which path found a belief first, and of the batch a
    belief was updated in: BLAS's one-row and many-row products may differ in the last bit
    (with tolerance 0, tiger's beliefs after listening left, then right, are bitwise equal to
    the start in one order and not in the other). Tag's beliefs do not collapse."""
    prod = product(tag(), translate("G F (P(tagged) > 0.5)"))

    def nodes(g: exact.BeliefGraph) -> list[tuple[int, int, bool, tuple[float, ...]]]:
        B = np.round(g.beliefs.toarray(), 12)
        return sorted(zip(g.automaton_states.tolist(), g.depths.tolist(), g.frontier.tolist(),
                          [tuple(row) for row in B.tolist()], strict=True))

    with mock.patch.object(exact, "_BATCH", batch):
        graphs = {o: explore_all_actions(prod, max_depth=3, order=o) for o in ORDERS}
    a, b = graphs["breadth"], graphs["probability"]
    assert a.n_nodes == b.n_nodes > 100 and a.stopped_by == b.stopped_by == "max_depth"
    # Breadth-first numbers the nodes by depth; most probable first did not find them so.
    assert (np.diff(a.depths) >= 0).all() and (np.diff(b.depths) < 0).any()
    assert nodes(a) == nodes(b)
    for g in (a, b):
        live = g.automaton_states >= 0
        assert set(np.flatnonzero(g.frontier)) == set(np.flatnonzero(live & (g.depths == 3)))
        assert graph_bounds(g) == graph_bounds(a)


def two_ways() -> POMDP:
    """A fully observable chain with two ways to state 4: the probable one (0.9) through
    1, 2, 3 (depth 4) and the improbable one (0.1) through 5 (depth 2); then 4 -> 6 -> 7,
    the absorbing goal."""
    S = 8
    T = np.zeros((1, S, S))
    T[0, 0, 1], T[0, 0, 5] = 0.9, 0.1
    T[0, 1, 2] = T[0, 2, 3] = T[0, 3, 4] = T[0, 5, 4] = T[0, 4, 6] = T[0, 6, 7] = 1.0
    T[0, 7, 7] = 1.0
    return POMDP.create(S, 1, S, T, np.eye(S), np.zeros((1, S)), 0.9, np.eye(S)[0],
                        regions={"goal": [7]}, name="two ways")


def test_shorter_paths_found_later_lower_the_depth() -> None:
    """Expanding one node at a time, most probable first finds state 4 along the probable way
    (depth 4) before the improbable one (depth 2). The shorter path must still give 4 and the
    nodes below it their breadth-first depths; with ``max_depth=4``, 4 is passed over first and
    must be expanded once the shorter path turns up."""
    prod = product(two_ways(), translate("G F (P(goal) > 0.5)"))
    pol = as_controller(lambda b: 0, prod)

    def by_state(g: exact.BeliefGraph) -> dict[tuple[int, int], tuple[int, bool]]:
        """(state, automaton state) -> (depth, frontier)."""
        s = np.asarray(g.beliefs.argmax(axis=1)).ravel().tolist()
        return dict(zip(zip(s, g.automaton_states.tolist(), strict=True),
                        zip(g.depths.tolist(), g.frontier.tolist(), strict=True), strict=True))

    with mock.patch.object(exact, "_BATCH", 1):
        for max_depth in (None, 4):
            a, b = (explore(prod, pol, max_depth=max_depth, order=o) for o in ORDERS)
            got = by_state(b)
            assert by_state(a) == got and b.n_nodes == len(got)
            depth = {s: d for (s, q), (d, _) in got.items() if q == 1}
            assert depth == {1: 1, 5: 1, 2: 2, 4: 2, 3: 3, 6: 3, 7: 4}
            if max_depth is None:
                assert b.complete and graph_bounds(b).lower == 1.0
            else:  # the goal is at depth 4: frontier; everything above it expanded
                assert [s for (s, _), (_, f) in got.items() if f] == [7]
                assert b.stopped_by == "max_depth"
        # max_depth=6: the long way finds the goal (7) at depth 6 and passes it over; the
        # short way brings it to depth 4, and the graph closes as breadth-first.
        a, b = (explore(prod, pol, max_depth=6, order=o) for o in ORDERS)
        assert by_state(a) == by_state(b)
        assert a.complete and b.complete and b.stopped_by is None


@pytest.mark.parametrize("bad", ["bfs", "", None, 1, "Probability"])
def test_bad_order_is_one_line_error(bad) -> None:
    prod = product(tiger(), translate('F (P("tiger-left") > 0.9)'))
    calls = (lambda: explore(prod, as_controller(lambda b: 0, prod), order=bad),
             lambda: explore_all_actions(prod, order=bad),
             lambda: verify_exact(prod, lambda b: 0, order=bad))
    for call in calls:
        with pytest.raises(VerificationError) as e:
            call()
        msg = str(e.value)
        assert "\n" not in msg and "order" in msg and "'breadth'" in msg and repr(bad) in msg


def test_cli_order_option(capsys) -> None:
    assert build_parser().parse_args(
        ["verify", "tiger", "--policy", "action:listen", "--formula", "x"]).order \
        == DEFAULT_ORDER
    args = ["verify", "tiger", "--policy", "action:listen", "--formula",
            'F (P("tiger-left") > 0.9)', "--method", "exact", "--max-nodes", "50", "--json"]
    for order in ORDERS:
        assert main([*args, "--order", order]) == 0
        assert json.loads(capsys.readouterr().out)["parameters"]["order"] == order
    with pytest.raises(SystemExit) as e:
        main([*args, "--order", "depth"])
    assert e.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("iltl: error: ") and "--order" in err[0]
