"""Exact verification: exploration against product.successors, values against independent
derivations, sound and tightening bounds, budgets, bad input, exports."""

from __future__ import annotations

import itertools
import json
import math

import networkx as nx
import numpy as np
import pytest
import scipy.sparse as sp
from hypothesis import given, settings
from hypothesis import strategies as st

from automata.translator import translate
from tests.conftest import random_model
from toolkit.domains import exact_landmark_gridworld, tag, tiger
from toolkit.errors import IltlError, ModelError
from toolkit.policy import (
    BeliefPolicy,
    FiniteStateController,
    alpha_policy,
    as_controller,
)
from toolkit.product import SINK, product
from verification.exact import (
    ACCEPT,
    ExplorationProgress,
    VerificationError,
    _bayes,
    automaton_verdicts,
    explore,
    explore_all_actions,
    graph_bounds,
    verify_exact,
)

LISTEN = 0
GF_LEFT = 'G F (P("tiger-left") > 0.9)'
F_LEFT = 'F (P("tiger-left") > 0.9)'
PAPER = "F G (P(hazard) < 0.1) | F G (P(goal) > 0.8)"


@pytest.fixture(scope="module")
def tiger_gf():
    return product(tiger(), translate(GF_LEFT))


@pytest.fixture(scope="module")
def tiger_f():
    return product(tiger(), translate(F_LEFT))


def grid_model():
    """The paper's grid world with exact position readings; hazard and goal absorbing, so the
    satisfaction probability is P(absorbed in the goal) under the policy."""
    return exact_landmark_gridworld(absorbing=((1, 2), (3, 3)), slip=0.2)


def north_then_east(b: np.ndarray) -> int:
    """Go north along x = 0 to the top row, then east (passing next to the hazard)."""
    s = int(np.argmax(b))
    x, y = s % 4, s // 4
    if y < 3:
        return 0  # north
    return 2 if x < 3 else 4  # east, then stay


@pytest.fixture(scope="module")
def grid_product():
    return product(grid_model(), translate(PAPER))


# -- the batched Bayes update equals a dense reference ---------------------------------------------


def _reference_successors(prod, b: np.ndarray, q: int, a: int):
    """The Bayes successors of ``(b, q)`` by dense textbook arithmetic, independent of the
    kernel in toolkit.belief that both the exploration and Product.successors use."""
    from toolkit.product import ProductSuccessors

    model = prod.model
    if a >= model.n_actions:  # an epsilon-move: no Bayes update
        return prod.successors(b, q, a)
    T = model.T[a].toarray() if sp.issparse(model.T[a]) else np.asarray(model.T[a])
    Z = np.asarray(model.Z[a])
    pred = np.einsum("s,st->t", b, T)
    joint = pred[:, None] * Z  # (S, O)
    p = joint.sum(axis=0)
    obs = np.flatnonzero(p > 0)
    q_next = int(prod.automaton_step(q, b[None, :])[0]) if q != SINK else SINK
    return ProductSuccessors(p[obs] / p[obs].sum(), (joint[:, obs] / p[obs]).T,
                             np.full(obs.size, q_next, dtype=np.int64), obs.astype(np.int64))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_batched_bayes_update_equals_the_dense_reference(seed: int) -> None:
    rng = np.random.default_rng(seed)
    models = [random_model(rng, 6, 3, 4, zeros=0.5), tiger(), tag()]
    for model in models:
        prod = product(model, translate("true"))
        S = model.n_states
        B = rng.random((5, S)) * (rng.random((5, S)) < 0.4)
        B[:, int(rng.integers(S))] += 0.1
        B /= B.sum(axis=1, keepdims=True)
        for a, Bin in itertools.product(range(model.n_actions), (B, sp.csr_array(B))):
            # Dense beliefs and a dense T take the dense path; csr beliefs the sparse one.
            ptr, cols, vals, _, where, probs, obs = _bayes(Bin, list(range(5)), model.T[a],
                                                           model.Z[a], 1e-12)
            for r in range(5):
                ref = _reference_successors(prod, B[r], prod.initial_state, a)
                lo, hi = where[r]
                assert obs[lo:hi].tolist() == ref.observations.tolist()
                np.testing.assert_allclose(probs[lo:hi], ref.probabilities, rtol=1e-13)
                for j, k in enumerate(range(lo, hi)):
                    b = np.zeros(S)
                    b[cols[ptr[k]:ptr[k + 1]]] = vals[ptr[k]:ptr[k + 1]]
                    np.testing.assert_allclose(b, ref.beliefs[j], rtol=1e-13, atol=1e-300)


def _check_edges_against_successors(graph) -> None:
    """Every edge is an exact Bayes update (merged only within the relative tolerance) of the
    belief it leaves, with the automaton step of that belief's label."""
    prod = graph.product
    universal, dead = automaton_verdicts(prod.ldba)
    tol = max(graph.tolerance, 1e-15)
    for c in range(graph.choice_actions.size):
        sel = np.flatnonzero(graph.choice == c)
        i = int(graph.src[sel[0]])
        a = int(graph.choice_actions[c])
        ref = _reference_successors(prod, graph.belief(i), int(graph.automaton_states[i]), a)
        assert graph.observation[sel].tolist() == ref.observations.tolist()
        np.testing.assert_allclose(graph.prob[sel], ref.probabilities, rtol=1e-12)
        for k, j in enumerate(graph.dst[sel]):
            want_q = int(ref.states[k])
            if want_q in dead:
                want_q = SINK
            elif want_q in universal:
                want_q = ACCEPT
            assert int(graph.automaton_states[j]) == want_q
            if want_q < 0:
                continue
            got = graph.belief(int(j))
            big = np.maximum(got, ref.beliefs[k])
            assert np.array_equal(got > 0, ref.beliefs[k] > 0)
            assert np.all(np.abs(got - ref.beliefs[k]) <= tol * big + 1e-300)


def test_explored_edges_are_bayes_updates_tiger(tiger_gf) -> None:
    g = explore(tiger_gf, as_controller(lambda b: LISTEN, tiger_gf), max_nodes=300)
    _check_edges_against_successors(g)


def test_explored_edges_are_bayes_updates_tag() -> None:
    prod = product(tag(), translate("G F (P(tagged) > 0.5)"))
    pol = BeliefPolicy(lambda b: 1, batch=lambda B: np.ones(len(B), dtype=np.int64))
    g = explore(prod, as_controller(pol, prod), max_nodes=400)
    assert g.n_nodes <= 400 and g.stopped_by == "max_nodes"
    _check_edges_against_successors(g)


def test_explored_edges_are_bayes_updates_with_epsilon_choices(grid_product) -> None:
    g = explore(grid_product, as_controller(north_then_east, grid_product))
    assert g.nondeterministic and g.complete
    _check_edges_against_successors(g)


# -- values ---------------------------------------------------------------------------------------


def test_gridworld_value_is_probability_of_absorption_in_goal(grid_product) -> None:
    """Every belief of the exact-landmark world is the point mass on the true cell, so
    F G (P(hazard) < 0.1) | F G (P(goal) > 0.8) holds iff the robot is absorbed in the goal
    (both absorbing; the policy drives every run into one of them). Reference: the dense
    absorption probability of the 16-cell Markov chain under the policy."""
    model = grid_model()
    S = model.n_states
    P = np.array([model.T_dense()[north_then_east(np.eye(S)[s]), s] for s in range(S)])
    goal, hazard = model.region("goal")[0], model.region("hazard")[0]
    transient = [s for s in range(S) if s not in (goal, hazard)]
    A = np.eye(len(transient)) - P[np.ix_(transient, transient)]
    x = np.linalg.solve(A, P[transient, goal])
    start = transient.index(int(np.argmax(model.p0)))
    r = verify_exact(grid_product, north_then_east)
    assert r.lower == r.upper == r.value
    assert abs(r.value - x[start]) < 1e-12
    assert 0.3 < r.value < 0.95  # a non-trivial number, not 0 or 1
    assert r.details["frontier"] == 0 and r.details["graph"].startswith("mdp")
    # The best policy on the same graph does at least as well.
    lo, hi = r.details["max_over_policies"]
    assert lo == hi and lo >= r.value - 1e-12


def test_epsilon_rules_are_never_better_than_the_verifier(grid_product) -> None:
    best = verify_exact(grid_product, north_then_east, compare_max=False).value
    for rule in ("first", "never"):
        v = verify_exact(grid_product, north_then_east, epsilon=rule, compare_max=False)
        assert v.details["graph"] == "chain"
        assert v.value <= best + 1e-12
    assert verify_exact(grid_product, north_then_east, epsilon="never",
                        compare_max=False).value == 0.0  # F G needs the epsilon-jump


def test_chain_analysis_agrees_with_max_buchi_on_the_one_choice_mdp(tiger_f) -> None:
    from verification.mdp import max_buchi

    g = explore(tiger_f, as_controller(lambda b: LISTEN, tiger_f), max_nodes=500)
    assert not g.nondeterministic
    b = graph_bounds(g)
    for side, want in (("reject", b.lower), ("accept", b.upper)):
        v, _ = max_buchi(g.to_finite_mdp(side))
        assert abs(v[0] - want) < 1e-12


def tiger_reach_value() -> float:
    """P(F P(tiger-left) > 0.9) under always listen, derived by hand.

    The state never changes and each listen is right with probability 0.85, so the belief
    after k more "left" than "right" readings is b_k = 1 / (1 + (3/17)^k); b_1 = 0.85 and
    b_2 = 0.9698, so the proposition holds iff k >= 2. Given the tiger is left, k is a walk
    with drift +0.7 and reaches 2 surely; given it is right, k steps up with probability
    0.15, and a biased walk reaches +2 with probability (0.15/0.85)^2 (gambler's ruin).
    """
    return 0.5 + 0.5 * (0.15 / 0.85) ** 2


def test_tiger_always_listen_bounds_are_sound_and_tighten(tiger_f, tiger_gf) -> None:
    """Reachable beliefs under always-listen are infinite in exact arithmetic (one per k), so
    budgets leave a frontier; the bounds must contain the true value and tighten as the
    budget grows (the frontier is the walk's far end, so the upper bound of F stays 1 until
    floating point ends the walk at b = (0, 1), about 430 readings out)."""
    true = tiger_reach_value()
    pol = as_controller(lambda b: LISTEN, tiger_f)
    last = (0.0, 1.0)
    widths = []
    for budget in (3, 6, 8, 10, 20, 1000):
        g = explore(tiger_f, pol, max_nodes=budget)
        b = graph_bounds(g)
        assert b.lower - 1e-12 <= true <= b.upper + 1e-12
        assert b.lower >= last[0] - 1e-15 and b.upper <= last[1] + 1e-15
        last = (b.lower, b.upper)
        widths.append(b.upper - b.lower)
    assert widths[0] == 1.0
    assert all(w2 < w1 for w1, w2 in zip(widths[:-1], widths[1:], strict=True))
    assert g.complete and widths[-1] < 1e-12 and abs(last[0] - true) < 1e-12
    # G F (P(tiger-left) > 0.9) under always listen is exactly 0.5: by the law of large
    # numbers k -> +inf (belief -> 1, the proposition holds forever) if the tiger is left and
    # k -> -inf (it fails forever) if right, each with probability 0.5.
    for budget in (50, 200, 4000):
        r = verify_exact(tiger_gf, lambda b: LISTEN, max_nodes=budget, compare_max=False)
        assert r.lower - 1e-12 <= 0.5 <= r.upper + 1e-12
    assert abs(r.value - 0.5) < 1e-9 and r.upper - r.lower < 1e-9


def test_depth_budget_makes_deep_nodes_frontier(tiger_gf) -> None:
    g = explore(tiger_gf, as_controller(lambda b: LISTEN, tiger_gf), max_depth=5)
    assert g.depths.max() == 5 and g.stopped_by == "max_depth"
    assert set(np.flatnonzero(g.frontier)) == set(np.flatnonzero(g.depths == 5))
    b = graph_bounds(g)
    assert b.lower <= 0.5 <= b.upper


def test_seconds_budget_stops_and_stays_sound() -> None:
    prod = product(tag(), translate("G F (P(tagged) > 0.5)"))
    r = verify_exact(prod, lambda b: 0, max_seconds=0.05, compare_max=False)
    assert r.parameters["max_seconds"] == 0.05
    assert r.details["stopped_by"] == "max_seconds" and r.nodes < 100_000
    assert 0.0 <= r.lower <= r.upper <= 1.0
    assert r.notes and "max_seconds" in r.notes[0]


def test_merging_keeps_one_node_per_belief(tiger_gf) -> None:
    """Under always-listen the belief is a function of k = #left - #right readings. The
    relative tolerance merges the rounding-noise copies reached along different orders of
    readings into one node per (k, q); tolerance 0 keeps the bitwise-different copies."""
    pol = as_controller(lambda b: LISTEN, tiger_gf)
    merged = explore(tiger_gf, pol, max_depth=30)
    exact = explore(tiger_gf, pol, max_depth=30, tolerance=0.0)
    assert merged.tolerance == 1e-15 and exact.tolerance == 0.0

    def pairs(g):
        B = g.beliefs.toarray()
        k = np.round(np.log(B[:, 0] / B[:, 1]) / np.log(17 / 3)).astype(int)
        return set(zip(k.tolist(), g.automaton_states.tolist(), strict=True))

    assert len(pairs(merged)) == merged.n_nodes
    assert pairs(exact) == pairs(merged) and exact.n_nodes > 2 * merged.n_nodes
    bm, be = graph_bounds(merged), graph_bounds(exact)
    assert bm.lower <= 0.5 <= bm.upper and be.lower <= 0.5 <= be.upper


def test_memory_nodes_are_distinct_and_values_agree(tiger_gf) -> None:
    """A 2-node controller that always listens (alternating nodes) doubles the nodes but not
    the value."""
    fsc = FiniteStateController((LISTEN, LISTEN), ((1, 1), (0, 0)))
    plain = verify_exact(tiger_gf, lambda b: LISTEN, max_nodes=4000, compare_max=False)
    mem = verify_exact(tiger_gf, fsc, max_nodes=8000, compare_max=False)
    assert mem.nodes > plain.nodes
    assert abs(mem.value - plain.value) < 1e-9 and abs(mem.upper - plain.upper) < 1e-9


def test_sink_nodes_are_one_rejecting_node() -> None:
    prod = product(tiger(), translate('G (P("tiger-left") < 0.9)'))
    g = explore(prod, as_controller(lambda b: LISTEN, prod), max_nodes=2000)
    sinks = np.flatnonzero(g.automaton_states == SINK)
    assert sinks.size == 1 and not g.frontier[sinks[0]] and not g.accepting[sinks[0]]
    b = graph_bounds(g)
    # It fails iff k ever reaches 2: the complement of the reach value.
    assert abs(b.lower - (1 - tiger_reach_value())) < 1e-9


def test_all_actions_graph_bounds_the_policy(tiger_gf) -> None:
    g = explore_all_actions(tiger_gf, max_nodes=3000)
    assert g.nondeterministic or tiger_gf.n_actions == tiger_gf.n_model_actions
    b = graph_bounds(g)
    # Opening a door resets the belief to (0.5, 0.5); listening until confident, and
    # resetting when confident the other way, visits P(left) > 0.9 infinitely often.
    assert b.lower == pytest.approx(1.0, abs=1e-9)


# -- results, progress ----------------------------------------------------------------------------


def test_json_fields(grid_product) -> None:
    r = verify_exact(grid_product, north_then_east)
    d = json.loads(r.to_json())
    for k in ("method", "value", "lower", "upper", "confidence", "nodes", "seconds"):
        assert k in d
    assert d["method"] == "exact" and d["confidence"] == 1.0
    assert d["parameters"]["tolerance"] == 1e-15 and d["parameters"]["max_nodes"] == 100_000
    for k in ("frontier", "mecs", "accepting_mecs", "max_over_policies"):
        assert k in d["details"]
    assert "sound bounds" in str(r)


def test_progress_callback_and_stderr(tiger_gf, capsys) -> None:
    seen: list[ExplorationProgress] = []
    explore(tiger_gf, as_controller(lambda b: LISTEN, tiger_gf), max_nodes=500,
            progress=seen.append)
    assert seen and seen[-1].nodes <= 500
    assert all(p2.nodes >= p1.nodes for p1, p2 in zip(seen, seen[1:], strict=False))
    prod = product(tag(), translate("G F (P(tagged) > 0.5)"))
    explore(prod, as_controller(lambda b: 0, prod), max_seconds=0.8, progress=True)
    err = capsys.readouterr().err
    assert "nodes" in err and "nodes/s" in err


# -- bad input ------------------------------------------------------------------------------------


def _one_line(e: pytest.ExceptionInfo[BaseException]) -> str:
    assert isinstance(e.value, IltlError)
    msg = str(e.value)
    assert "\n" not in msg
    return msg


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"max_nodes": -5}, "max_nodes"),
        ({"max_nodes": 0}, "max_nodes"),
        ({"max_nodes": 2.5}, "max_nodes"),
        ({"max_depth": -1}, "max_depth"),
        ({"max_seconds": -1.0}, "max_seconds"),
        ({"max_seconds": 0}, "max_seconds"),
        ({"tolerance": -1e-12}, "tolerance"),
        ({"tolerance": math.nan}, "tolerance"),
        ({"tolerance": "tiny"}, "tolerance"),
    ],
)
def test_bad_budgets(tiger_gf, kwargs: dict, field: str) -> None:
    with pytest.raises(VerificationError) as e:
        verify_exact(tiger_gf, lambda b: LISTEN, **kwargs)
    assert field in _one_line(e)


def test_policy_for_another_model(tiger_gf, grid_product) -> None:
    with pytest.raises(IltlError) as e:  # alpha vectors over 16 states on a 2-state model
        verify_exact(tiger_gf, alpha_policy(np.zeros((1, 16)), [0]))
    assert "another model" in _one_line(e)
    with pytest.raises(IltlError) as e:  # a controller built for the other product
        verify_exact(tiger_gf, as_controller(north_then_east, grid_product))
    assert "another product" in _one_line(e)
    with pytest.raises(IltlError) as e:  # a belief function that reads grid cells
        verify_exact(tiger_gf, lambda b: int(b[9] > 0.5))
    assert "another model" in _one_line(e)
    with pytest.raises(IltlError) as e:  # an action the model does not have
        verify_exact(tiger_gf, lambda b: 4)
    assert "4" in _one_line(e)
    pol = BeliefPolicy(lambda b: 7, batch=lambda B: np.full(len(B), 7))
    with pytest.raises(IltlError) as e:
        verify_exact(tiger_gf, pol)
    assert "action 7" in _one_line(e)


def test_formula_naming_unknown_states() -> None:
    with pytest.raises(ModelError) as e:
        product(tiger(), translate("G F (P(kitchen) > 0.5)"))
    assert "kitchen" in _one_line(e)


def test_not_a_product() -> None:
    with pytest.raises(VerificationError, match="Product"):
        verify_exact(tiger(), lambda b: 0)


# -- exports --------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def small_graph(tiger_f):
    return explore(tiger_f, as_controller(lambda b: LISTEN, tiger_f), max_nodes=25)


def test_dot_highlights_accepting_components(small_graph) -> None:
    from verification.graph import to_dot

    g = small_graph
    mask = g.accepting_components()
    assert mask.any()  # the accepting sink component of F is reached within 25 nodes
    dot = to_dot(g)
    for i in range(g.n_nodes):
        line = next(ln for ln in dot.splitlines() if ln.strip().startswith(f"{i} ["))
        block = dot[dot.index(line):].split("]", 1)[0]
        assert ("#c8f0c8" in block) == bool(mask[i])
        assert ("dashed" in block) == bool(g.frontier[i])
    assert dot.count("->") == g.n_edges + 1  # plus the initial arrow


def test_graphml_round_trip(small_graph, tmp_path) -> None:
    from verification.graph import to_graphml

    path = tmp_path / "g.graphml"
    to_graphml(small_graph, path)
    G = nx.read_graphml(path)
    assert G.number_of_nodes() == small_graph.n_nodes
    assert G.number_of_edges() == small_graph.n_edges
    mask = small_graph.accepting_components()
    for i in range(small_graph.n_nodes):
        assert G.nodes[str(i)]["accepting_component"] == bool(mask[i])
        assert G.nodes[str(i)]["frontier"] == bool(small_graph.frontier[i])
    probs = sorted(d["prob"] for _, _, d in G.edges(data=True))
    np.testing.assert_allclose(probs, np.sort(small_graph.prob))


def test_render_small_and_refuse_large(small_graph, tiger_gf, tmp_path) -> None:
    from automata.draw import available_renderers
    from verification.graph import render

    big = explore(tiger_gf, as_controller(lambda b: LISTEN, tiger_gf), max_nodes=500)
    with pytest.raises(VerificationError) as e:
        render(big, tmp_path / "big.svg")
    assert "DOT" in _one_line(e)
    render(big, tmp_path / "big.dot")  # DOT text has no size limit
    assert (tmp_path / "big.dot").read_text().startswith("digraph")
    if not available_renderers():
        pytest.skip("no Graphviz renderer")
    render(small_graph, tmp_path / "g.svg")
    assert "<svg" in (tmp_path / "g.svg").read_text()


def test_to_finite_mdp_frontier_sides(small_graph) -> None:
    g = small_graph
    lo, hi = g.to_finite_mdp("reject"), g.to_finite_mdp("accept")
    f = np.flatnonzero(g.frontier)
    assert f.size and not lo.accepting[f].any() and hi.accepting[f].all()
    # Frontier nodes are absorbing in both.
    for i in f:
        row = lo.transitions[[int(lo.row_start[i])]]
        assert sp.csr_array(row).indices.tolist() == [i]
    with pytest.raises(VerificationError):
        g.to_finite_mdp("maybe")  # type: ignore[arg-type]


NESTED_FORMULAS = ["G F (P(0) > 0.5)", "F G (P(1) < 0.3)", "G (P(0) < 0.9) & F (P(2) > 0.4)",
                   "F G (P(0) > 0.6) | G F (P(1) > 0.2)"]


@settings(max_examples=20, deadline=None)
@given(st.integers(0, 2**32 - 1), st.sampled_from(NESTED_FORMULAS),
       st.sampled_from(["optimal", "first"]), st.integers(3, 60))
def test_bounds_are_nested_as_the_budget_grows(seed: int, formula: str, epsilon: str,
                                               budget: int) -> None:
    """On generated POMDPs and policies, the bounds of a larger budget lie inside those of a
    smaller one (the same exploration, cut later), so every interval contains the value."""
    rng = np.random.default_rng(seed)
    model = random_model(rng, 3, 2, 2, zeros=0.5)
    w = rng.normal(size=3)
    prod = product(model, translate(formula))
    pol = as_controller(lambda b: int(b @ w > 0), prod, epsilon=epsilon)
    small = graph_bounds(explore(prod, pol, max_nodes=budget))
    large = graph_bounds(explore(prod, pol, max_nodes=4 * budget))
    assert small.lower - 1e-12 <= large.lower <= large.upper <= small.upper + 1e-12


@pytest.mark.parametrize(
    ("formula", "universal", "dead"),
    [
        ('F (P("tiger-left") > 0.5)', {1}, set()),  # after the first p: accept everything
        ('G F (P("tiger-left") > 0.5)', set(), set()),
        ('G (P("tiger-left") > 0.5)', set(), set()),  # its failure is the implicit sink
        ("true", {0}, set()),
        ("false", set(), {0}),
        ("X false", set(), {0}),
    ],
)
def test_automaton_verdicts_and_decided_runs(formula: str, universal: set, dead: set) -> None:
    prod = product(tiger(), translate(formula))
    u, d = automaton_verdicts(prod.ldba)
    assert (set(u), set(d)) == (universal, dead)
    if prod.initial_state in u | d:  # decided at once: one node, exact value
        r = verify_exact(prod, lambda b: LISTEN, compare_max=False)
        assert r.nodes == 1 and r.lower == r.upper == (1.0 if u else 0.0)
