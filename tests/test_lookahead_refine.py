"""Satisfaction-first lookahead of learned policies, their batched execution, the resumable
learner session and the learn-verify-refine loop (issue 12)."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pytest
import scipy.sparse as sp
from hypothesis import given, settings
from hypothesis import strategies as st

from automata.translator import translate
from toolkit.belief import BayesAction, successors
from toolkit.domains import exact_landmark_gridworld, gridworld
from toolkit.domains.localise import localise, localise_formula
from toolkit.errors import IltlError, ModelError
from toolkit.learned import LearnedPolicy, _Group, node_key
from toolkit.learner import LearnerSession, learn
from toolkit.product import SINK, Product, product
from verification.exact import verify_exact
from verification.refine import counterexamples, learn_verified

GRID: dict[str, Any] = dict(width=3, height=3, hazard=((1, 1),), goal=((2, 2),),
                            absorbing=((2, 2),))


@pytest.fixture(scope="module")
def tiny_localise() -> tuple[Product, LearnedPolicy]:
    """A 2 x 1 localise task (4 states): entering the goal before being confident is fatal."""
    m = localise(2, 1, p_move=0.2, p_detect=0.9, p_adjacent=0.7, p_false=0.0)
    P = product(m, translate(localise_formula(2)))
    # an iteration budget, not a time budget: the same graph on any machine
    res = learn(P, rng=np.random.default_rng(0), max_seconds=120, max_iterations=30, qp="exact",
                merge_decimals=9)
    return P, res.policy


@pytest.fixture(scope="module")
def grid_policy() -> tuple[Product, LearnedPolicy]:
    P = product(gridworld(4, 4), translate("G (P(hazard) < 0.5) & F (P(goal) > 0.5)"))
    return P, learn(P, rng=np.random.default_rng(0), max_seconds=3).policy


def test_lookahead_is_on_for_model_based_policies(tiny_localise: tuple[Product, LearnedPolicy],
                                                  ) -> None:
    P, pol = tiny_localise
    assert pol.lookahead
    m = P.model
    pb = learn(P, rng=np.random.default_rng(0), max_seconds=1, mode="sample-based").policy
    assert not pb.lookahead  # the sample-based learner may not read T and Z
    assert m.n_states == 4


def test_entering_the_goal_unconfident_is_worth_nothing(
        tiny_localise: tuple[Product, LearnedPolicy]) -> None:
    P, pol = tiny_localise
    b0 = P.initial_belief
    letter = int(P.letters(b0[None, :])[0])
    qp = pol.lookahead_batch(b0[None, :], np.array([P.initial_state]), np.array([letter]))[0]
    east = P.model.actions.index("east")
    # brute force on the formula: after "east" the drone is in the goal (absorbing), so the
    # run satisfies it exactly when that belief is already confident (the until's right side
    # holds there); an unconfident entry fails the left side for good
    succ = successors(P.model, b0, east)
    pos = succ.probabilities > 0
    agent = succ.beliefs[pos].reshape(-1, 2, 2).sum(axis=1)
    confident = agent.max(axis=1) > 0.9
    assert confident.any() and not confident.all()
    assert qp[east] == pytest.approx(float(succ.probabilities[pos][confident].sum()), abs=1e-12)
    assert np.nanmax(qp) > qp[east]  # looking first is worth more


def test_lookahead_never_below_the_graph_values(
        tiny_localise: tuple[Product, LearnedPolicy]) -> None:
    """The node values solve Q_p's Bellman equation on the learner's exact graph, where an
    unexpanded successor counts 0; the lookahead values those by the automaton's verdicts or
    their recorded neighbours, so from a recorded belief it gives at least the node's value."""
    P, pol = tiny_localise
    rec = np.flatnonzero(~np.isnan(pol.node_qp).all(axis=1))
    assert rec.size >= 3
    B, Q = pol.node_beliefs[rec], pol.node_q[rec]
    la = pol.lookahead_batch(B, Q, P.letters(B))
    equal = 0
    for k, i in enumerate(rec):
        known = ~np.isnan(pol.node_qp[i]) & ~np.isnan(la[k])
        assert known.any()
        diff = la[k][known] - pol.node_qp[i][known]
        assert diff.min() >= -1e-9
        equal += int((np.abs(diff) < 1e-9).sum())
    assert equal > 0


def _node_index(pol: LearnedPolicy, letters: np.ndarray) -> dict[Any, int]:
    """The recorded nodes by :func:`node_key`, a dict (the last node of a key wins)."""
    return {node_key(b, int(q), int(x), pol.merge_decimals): i for i, (b, q, x) in
            enumerate(zip(pol.node_beliefs, pol.node_q, letters, strict=True))}


def _reference_lookahead(P: Product, pol: LearnedPolicy, b: np.ndarray, q: int) -> np.ndarray:
    """Q_p by one step of lookahead, written out with the dense Bayes update and brute-force
    nearest neighbours (model actions only)."""
    ldba = P.ldba
    dead, universal = ldba.dead_states(), ldba.universal_states
    q2 = int(ldba.step_batch(np.array([q]), P.letters(b[None, :]))[0])
    expanded = ~np.isnan(pol.node_qp).all(axis=1)
    node_letters = P.letters(pol.node_beliefs)
    index = _node_index(pol, node_letters)
    out = np.zeros(P.n_model_actions)
    for a in range(P.n_model_actions):
        succ = successors(P.model, b, a)
        for p, b2 in zip(succ.probabilities, succ.beliefs, strict=True):
            if p <= 0:
                continue
            x = int(P.letters(b2[None, :])[0])
            q3 = int(ldba.step_batch(np.array([q2]), np.array([x]))[0]) if q2 != SINK else SINK
            if q3 == SINK or q3 in dead:
                continue
            if q3 in universal:
                out[a] += p
                continue
            node = index.get(node_key(b2, q2, x, pol.merge_decimals))
            if node is None or not expanded[node]:
                same = np.flatnonzero(expanded & (pol.node_q == q2) & (node_letters == x))
                if same.size == 0:
                    continue
                node = same[np.argmin(((pol.node_beliefs[same] - b2) ** 2).sum(axis=1))]
            out[a] += p * np.nanmax(pol.node_qp[node])
    return out


def test_lookahead_against_a_reference(grid_policy: tuple[Product, LearnedPolicy]) -> None:
    P, pol = grid_policy
    rng = np.random.default_rng(7)
    B = np.concatenate([rng.dirichlet(np.ones(P.model.n_states) * 0.3, size=6),
                        pol.node_beliefs[:4]])
    Q = np.full(B.shape[0], P.initial_state)
    got = pol.lookahead_batch(B, Q, P.letters(B))
    for k in range(B.shape[0]):
        want = _reference_lookahead(P, pol, B[k], P.initial_state)
        np.testing.assert_allclose(got[k, :P.n_model_actions], want, rtol=1e-9, atol=1e-12)


def test_lookahead_batch_equals_row_by_row(grid_policy: tuple[Product, LearnedPolicy]) -> None:
    P, pol = grid_policy
    rng = np.random.default_rng(3)
    B = rng.dirichlet(np.ones(P.model.n_states) * 0.3, size=12)
    Q = np.full(12, P.initial_state)
    L = P.letters(B)
    batch = pol.lookahead_batch(B, Q, L)
    for k in range(12):
        one = pol.lookahead_batch(B[k:k + 1], Q[k:k + 1], L[k:k + 1])[0]
        np.testing.assert_array_equal(np.isnan(one), np.isnan(batch[k]))
        np.testing.assert_allclose(one[~np.isnan(one)], batch[k][~np.isnan(one)], rtol=1e-12)


def test_leaf_values_of_the_sink_are_zero(grid_policy: tuple[Product, LearnedPolicy]) -> None:
    P, pol = grid_policy
    B = np.full((2, P.model.n_states), 1.0 / P.model.n_states)
    assert (pol.leaf_values(B, SINK, P.letters(B)) == 0).all()


def test_batched_lookup_equals_node_of(grid_policy: tuple[Product, LearnedPolicy]) -> None:
    P, pol = grid_policy
    rng = np.random.default_rng(4)
    B = np.concatenate([pol.node_beliefs[:40], rng.dirichlet(np.ones(P.model.n_states),
                                                                size=20)])
    B[5] = B[5] + 1e-4  # rounds to the same node at 2 decimals
    Q = np.concatenate([pol.node_q[:40], np.full(20, P.initial_state)])
    L = P.letters(B)
    got = pol._lookup(B, Q, L)
    index = _node_index(pol, P.letters(pol.node_beliefs))
    want = [index.get(node_key(b, int(q), int(x), pol.merge_decimals), -1)
            for b, q, x in zip(B, Q, L, strict=True)]
    assert got.tolist() == want
    assert (got[:40] >= 0).all()
    assert [pol.node_of(b, int(q), int(x)) for b, q, x in zip(B, Q, L, strict=True)] == [
        None if w < 0 else w for w in want]


def test_equal_keys_resolve_to_the_last_node(grid_policy: tuple[Product, LearnedPolicy]) -> None:
    """Two recorded nodes with one key: the later one is found (a dict keyed by node_key,
    built in node order, keeps the last)."""
    P, pol = grid_policy
    n = pol.node_beliefs.shape[0]
    dup = dataclasses.replace(
        pol, node_beliefs=np.concatenate([pol.node_beliefs, pol.node_beliefs[:1]]),
        node_q=np.append(pol.node_q, pol.node_q[0]),
        node_qr=np.concatenate([pol.node_qr, pol.node_qr[:1]]),
        node_qp=np.concatenate([pol.node_qp, pol.node_qp[:1]]),
        node_attractor=np.append(pol.node_attractor, pol.node_attractor[0]))
    assert pol.node_of(pol.node_beliefs[0], int(pol.node_q[0])) == 0
    assert dup.node_of(pol.node_beliefs[0], int(pol.node_q[0])) == n


def test_records_batch_equals_records(grid_policy: tuple[Product, LearnedPolicy]) -> None:
    P, pol = grid_policy
    rng = np.random.default_rng(6)
    B = np.concatenate([pol.node_beliefs[:30], rng.dirichlet(np.ones(P.model.n_states),
                                                                size=10)])
    Q = np.concatenate([pol.node_q[:30], np.full(10, P.initial_state)])
    got = pol.records_batch(B, Q)
    assert got.tolist() == [pol.records(b, int(q)) for b, q in zip(B, Q, strict=True)]
    assert got.any() and not got.all()


def test_two_discount_lookahead_adds_the_step(grid_policy: tuple[Product, LearnedPolicy]) -> None:
    """With two-discount Q_p the lookahead is the scheme's step on top of the expectation:
    at a non-accepting q, gamma times it (the learner's ``gamma``)."""
    P, pol = grid_policy
    assert pol.qp == "two-discount" and not P.is_accepting(P.initial_state)
    b = P.initial_belief[None, :]
    Q, L = np.array([P.initial_state]), P.letters(b)
    exact = dataclasses.replace(pol, qp="exact")
    A = P.n_model_actions
    np.testing.assert_allclose(pol.lookahead_batch(b, Q, L)[0, :A],
                               pol.info["gamma"] * exact.lookahead_batch(b, Q, L)[0, :A],
                               rtol=1e-12)


@settings(max_examples=40, deadline=None)
@given(st.integers(2, 30), st.integers(2, 12), st.integers(0, 2**32 - 1), st.booleans())
def test_nearest_is_the_euclidean_nearest(n: int, S: int, seed: int, dense: bool) -> None:
    rng = np.random.default_rng(seed)
    C = rng.dirichlet(np.ones(S), size=n)
    C[rng.random((n, S)) < 0.3] = 0.0  # sparse beliefs
    idx = np.arange(n) + 7
    beliefs = np.zeros((n + 7, S))
    beliefs[idx] = C
    X = rng.dirichlet(np.ones(S), size=9)
    grp = _Group(idx, beliefs, dense)
    assert isinstance(grp.C, np.ndarray) == dense
    got = grp.nearest(X)
    d = ((X[:, None, :] - C[None, :, :]) ** 2).sum(axis=2)
    best = d.min(axis=1)
    assert np.allclose(d[np.arange(9), got - 7], best, atol=1e-12)


def _recorded_values_by_hand(pol: LearnedPolicy, b: np.ndarray, q: int, letter: int
                             ) -> list[tuple[np.ndarray, np.ndarray, int]]:
    """The module docstring's rule, one belief at a time, by brute force: an expanded recorded
    node's own values; else the vectors tagged (q, a, letter), with the nearest expanded node
    of the same q (same label preferred) filling Q_r where no vector exists and giving Q_p and
    the attractor. All the answers of nodes tied for nearest (to 1e-12)."""
    nA = pol.product.n_actions
    expanded = ~np.isnan(pol.node_qp).all(axis=1)
    key = node_key(b, q, letter, pol.merge_decimals)
    letters = pol.product.letters(pol.node_beliefs)
    same = [i for i in range(pol.node_q.size)
            if node_key(pol.node_beliefs[i], int(pol.node_q[i]), int(letters[i]),
                        pol.merge_decimals) == key]
    if same and expanded[same[-1]]:
        i = same[-1]
        return [(pol.node_qr[i], pol.node_qp[i], int(pol.node_attractor[i]))]
    qr = np.full(nA, -np.inf)
    for k in range(pol.alphas.shape[0]):
        if pol.alpha_q[k] == q and pol.alpha_label[k] == letter:
            a = int(pol.alpha_action[k])
            qr[a] = max(qr[a], float(pol.alphas[k] @ b))
    cand = np.flatnonzero(expanded & (pol.node_q == q) & (letters == letter))
    if cand.size == 0:
        cand = np.flatnonzero(expanded & (pol.node_q == q))
    if cand.size == 0:
        return [(qr, np.where(np.isfinite(qr), 0.0, np.nan), -1)]
    d = ((pol.node_beliefs[cand] - b) ** 2).sum(axis=1)
    return [(np.where(np.isfinite(qr), qr, pol.node_qr[i]), pol.node_qp[i],
             int(pol.node_attractor[i])) for i in cand[d <= d.min() + 1e-12]]


@settings(max_examples=15, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_recorded_values_batch_matches_the_rule_by_hand(
        tiny_localise: tuple[Product, LearnedPolicy], seed: int) -> None:
    P, pol = tiny_localise
    rng = np.random.default_rng(seed)
    S = P.model.n_states
    recorded = pol.node_beliefs[rng.integers(0, pol.node_q.size, size=3)]
    B = np.vstack([rng.dirichlet(np.full(S, 0.3), size=5), recorded])
    Q = rng.choice(np.unique(pol.node_q), size=B.shape[0])
    L = P.letters(B)
    QR, QP, ATT = pol.recorded_values_batch(B, Q, L)
    for k in range(B.shape[0]):
        answers = _recorded_values_by_hand(pol, B[k], int(Q[k]), int(L[k]))
        # dot products summed in another order: 1e-12
        assert any(np.allclose(QR[k], qr, rtol=1e-12, atol=0) and
                   np.array_equal(QP[k], qp, equal_nan=True) and ATT[k] == att
                   for qr, qp, att in answers)


def test_act_batch_memory_equals_act(grid_policy: tuple[Product, LearnedPolicy]) -> None:
    P, pol = grid_policy
    one, many = pol.controller(P), pol.controller(P)
    rng = np.random.default_rng(5)
    B = rng.dirichlet(np.ones(P.model.n_states) * 0.5, size=10)
    Q = np.full(10, P.initial_state)
    mems = [(0, P.initial_state, one._act.__self__.key(b), pol.budget_units) for b in B]  # type: ignore[attr-defined]
    want = [one.act(b, int(q), m) for b, q, m in zip(B, Q, mems, strict=True)]
    assert many.act_batch_memory(B, Q, mems).tolist() == want


@settings(max_examples=30, deadline=None)
@given(st.integers(2, 25), st.integers(0, 2**32 - 1))
def test_sparse_prediction_is_bit_equal(S: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    T = rng.random((S, S)) * (rng.random((S, S)) < 0.4)
    T[np.arange(S), rng.integers(0, S, S)] += 1.0
    T /= T.sum(axis=1, keepdims=True)
    act = BayesAction(sp.csr_array(T), np.ones((S, 1)))
    b = rng.dirichlet(np.ones(S))
    assert np.array_equal(act.predict(b), np.asarray(b @ sp.csr_array(T)))


# -- the learner session ---------------------------------------------------------------------


def test_session_rounds_continue_the_same_graph() -> None:
    P = product(gridworld(4, 4), translate("G (P(hazard) < 0.5) & F (P(goal) > 0.5)"))
    s = LearnerSession(P, rng=np.random.default_rng(0), max_seconds=20)
    r1 = s.run(1.0)
    n1 = s.nodes
    r2 = s.run(1.0)
    assert s.nodes >= n1 and r2.iterations > r1.iterations
    B = np.random.default_rng(1).dirichlet(np.ones(P.model.n_states), size=3)
    added = s.add_beliefs(B, np.full(3, P.initial_state))
    assert added >= 3 and s.nodes >= n1 + 3
    assert s.add_beliefs(B, np.full(3, P.initial_state)) == 0  # already recorded
    with pytest.raises(ModelError, match="automaton states"):
        s.add_beliefs(B, np.full(3, 99))
    with pytest.raises(ModelError, match="16 states"):
        s.add_beliefs(B[:, :4], np.zeros(3, dtype=np.int64))
    with pytest.raises(ModelError, match="non-negative"):
        s.run(-1.0)


def test_session_refuses_the_trivial_formula() -> None:
    P = product(gridworld(4, 4), translate("true"))
    with pytest.raises(ModelError, match="formula is true"):
        LearnerSession(P, rng=np.random.default_rng(0))


# -- learn, verify, refine -------------------------------------------------------------------


def test_refine_reports_the_verifier_figures_of_its_policy() -> None:
    m = exact_landmark_gridworld(**GRID)
    P = product(m, translate("G (P(hazard) < 0.5) & F (P(goal) > 0.5)"))
    res = learn_verified(P, rng=np.random.default_rng(0), max_seconds=10)
    again = verify_exact(P, res.policy, compare_max=False)
    assert (res.lower, res.upper) == (again.lower, again.upper)
    assert res.lower == max(r.lower for r in res.rounds)
    assert res.stopped == "met" and res.upper - res.lower <= 0.01
    assert res.rounds[-1].seconds <= res.seconds


def test_counterexamples_are_unrecorded_beliefs_by_importance() -> None:
    P = product(gridworld(4, 4), translate("G (P(hazard) < 0.5) & F (P(goal) > 0.5)"))
    pol = learn(P, rng=np.random.default_rng(0), max_seconds=0).policy  # a small graph
    graphs: list[Any] = []
    verify_exact(P, pol, max_nodes=3000, compare_max=False, on_graph=graphs.append)
    B, Q, w = counterexamples(graphs[0], pol, 50)
    assert 0 < Q.size <= 50
    assert not any(pol.records(b, int(q)) for b, q in zip(B, Q, strict=True))
    assert np.all(np.diff(w) <= 1e-15) and abs(w.sum() - 1.0) < 1e-9
    assert counterexamples(graphs[0], pol, 0)[1].size == 0


def test_refine_checks_its_arguments() -> None:
    P = product(gridworld(4, 4), translate("F (P(goal) > 0.5)"))
    for kw, msg in (({"max_seconds": 0}, "max_seconds"), ({"gap": 1.5}, "gap")):
        with pytest.raises(IltlError, match=msg):
            learn_verified(P, rng=np.random.default_rng(0), **kw)
    with pytest.raises(IltlError):
        learn_verified(P, rng=0)  # type: ignore[arg-type]


def test_recorded_values_batch_of_an_unconstrained_policy() -> None:
    from toolkit.domains import tiger

    P = product(tiger(), translate("true"))
    pol = learn(P, rng=np.random.default_rng(0), max_seconds=5).policy
    assert pol.unconstrained
    B = np.random.default_rng(1).dirichlet(np.ones(2), size=6)
    Q = np.zeros(6, dtype=np.int64)
    QR, QP, ATT = pol.recorded_values_batch(B, Q, P.letters(B))
    A = P.n_model_actions
    for k in range(6):  # by hand: the best vector of each action, Q_p 1 on model actions
        qr = np.full(P.n_actions, -np.inf)
        for alpha, a in zip(pol.alphas, pol.alpha_action, strict=True):
            qr[a] = max(qr[a], float(alpha @ B[k]))
        np.testing.assert_allclose(QR[k], qr, rtol=1e-12)
        np.testing.assert_array_equal(QP[k], np.where(np.arange(P.n_actions) < A, 1.0, np.nan))
        assert ATT[k] == -1
