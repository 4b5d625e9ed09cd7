"""verification.mdp against brute-force references written here (dense numpy, networkx,
enumeration of strategies and of state subsets)."""

from __future__ import annotations

import itertools

import networkx as nx
import numpy as np
import pytest
import scipy.sparse as sp
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from toolkit.errors import IltlError
from verification.mdp import (
    FiniteMDP,
    MDPError,
    bottom_sccs,
    chain_buchi_probability,
    max_buchi,
    max_reachability,
    maximal_end_components,
    reach_probability,
)

SETTINGS = settings(max_examples=60, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow])


# -- generators -----------------------------------------------------------------------------------


@st.composite
def distributions(draw: st.DrawFn, n: int) -> np.ndarray:
    """A distribution over ``n`` states with 1 to 3 successors; weights are drawn so that
    probabilities like 0.1 and 1/3 (not exact in binary) appear."""
    k = draw(st.integers(1, min(3, n)))
    succ = draw(st.lists(st.integers(0, n - 1), min_size=k, max_size=k, unique=True))
    w = np.array(draw(st.lists(st.sampled_from([1, 2, 3, 7, 10]), min_size=k, max_size=k)),
                 dtype=float)
    row = np.zeros(n)
    row[succ] = w / w.sum()
    return row


@st.composite
def chains(draw: st.DrawFn, max_n: int = 9) -> tuple[np.ndarray, np.ndarray]:
    n = draw(st.integers(1, max_n))
    P = np.array([draw(distributions(n)) for _ in range(n)])
    acc = np.array(draw(st.lists(st.booleans(), min_size=n, max_size=n)))
    return P, acc


@st.composite
def mdps(draw: st.DrawFn, max_n: int = 5, max_choices: int = 3) -> FiniteMDP:
    n = draw(st.integers(1, max_n))
    rows: list[np.ndarray] = []
    row_start = [0]
    for _ in range(n):
        k = draw(st.integers(1, max_choices))
        rows.extend(draw(distributions(n)) for _ in range(k))
        row_start.append(row_start[-1] + k)
    acc = np.array(draw(st.lists(st.booleans(), min_size=n, max_size=n)))
    return FiniteMDP(sp.csr_array(np.array(rows)), np.array(row_start), acc)


# -- references -----------------------------------------------------------------------------------


def ref_bottom_sccs(P: np.ndarray) -> list[frozenset[int]]:
    G = nx.DiGraph()
    G.add_nodes_from(range(P.shape[0]))
    G.add_edges_from(zip(*np.nonzero(P), strict=True))
    return [frozenset(int(s) for s in c) for c in nx.attracting_components(G)]


def ref_reach(P: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Dense: 0 where target is unreachable (networkx), solve x = P x + b elsewhere."""
    n = P.shape[0]
    G = nx.DiGraph()
    G.add_nodes_from(range(n))
    G.add_edges_from(zip(*np.nonzero(P), strict=True))
    can = np.zeros(n, dtype=bool)
    for t in np.flatnonzero(target):
        can[list(nx.ancestors(G, int(t)))] = True
    x = target.astype(float)
    m = np.flatnonzero(can & ~target)
    if m.size:
        A = np.eye(m.size) - P[np.ix_(m, m)]
        b = P[np.ix_(m, np.flatnonzero(target))].sum(axis=1)
        x[m] = np.linalg.solve(A, b)
    return x


def ref_chain_buchi(P: np.ndarray, acc: np.ndarray) -> np.ndarray:
    target = np.zeros(P.shape[0], dtype=bool)
    for c in ref_bottom_sccs(P):
        if acc[list(c)].any():
            target[list(c)] = True
    return ref_reach(P, target)


def strategies(mdp: FiniteMDP) -> itertools.product:
    rs = mdp.row_start
    return itertools.product(*[range(rs[s], rs[s + 1]) for s in range(mdp.n_states)])


def ref_max_buchi(mdp: FiniteMDP) -> np.ndarray:
    """Memoryless deterministic strategies suffice for maximal Büchi probabilities in finite
    MDPs (Baier and Katoen, Lemma 10.102 with Theorem 10.127): take the best of all."""
    T = mdp.transitions.toarray()
    best = np.zeros(mdp.n_states)
    for strat in strategies(mdp):
        best = np.maximum(best, ref_chain_buchi(T[list(strat)], mdp.accepting))
    return best


def ref_max_reach(mdp: FiniteMDP, target: np.ndarray) -> np.ndarray:
    T = mdp.transitions.toarray()
    best = np.zeros(mdp.n_states)
    for strat in strategies(mdp):
        best = np.maximum(best, ref_reach(T[list(strat)], target))
    return best


def ref_mecs(mdp: FiniteMDP) -> set[tuple[frozenset[int], frozenset[int]]]:
    """By definition, over all subsets C: C is an end component with the choices that stay in
    C iff every state keeps one and the graph of those choices is strongly connected; the
    MECs are the maximal such C."""
    T = mdp.transitions.toarray()
    rs = mdp.row_start
    n = mdp.n_states
    ecs: dict[frozenset[int], frozenset[int]] = {}
    for bits in range(1, 2**n):
        C = frozenset(s for s in range(n) if bits >> s & 1)
        stay = [c for s in C for c in range(rs[s], rs[s + 1])
                if set(np.flatnonzero(T[c])) <= C]
        owners = {int(np.searchsorted(rs, c, side="right") - 1) for c in stay}
        if owners != C:
            continue
        G = nx.DiGraph()
        G.add_nodes_from(C)
        for c in stay:
            s = int(np.searchsorted(rs, c, side="right") - 1)
            G.add_edges_from((s, int(t)) for t in np.flatnonzero(T[c]))
        if nx.is_strongly_connected(G):
            ecs[C] = frozenset(stay)
    return {(C, ch) for C, ch in ecs.items() if not any(C < D for D in ecs)}


# -- chains ---------------------------------------------------------------------------------------


@SETTINGS
@given(chains())
def test_bottom_sccs_match_networkx(chain: tuple[np.ndarray, np.ndarray]) -> None:
    P, _ = chain
    got = {frozenset(c.tolist()) for c in bottom_sccs(sp.csr_array(P))}
    assert got == set(ref_bottom_sccs(P))


@SETTINGS
@given(chains(), st.data())
def test_reach_probability_matches_dense_solve(chain: tuple[np.ndarray, np.ndarray],
                                               data: st.DataObject) -> None:
    P, _ = chain
    n = P.shape[0]
    target = np.array(data.draw(st.lists(st.booleans(), min_size=n, max_size=n)))
    np.testing.assert_allclose(reach_probability(P, target), ref_reach(P, target), atol=1e-12)


@SETTINGS
@given(chains())
def test_chain_buchi_matches_reference_and_max_buchi(chain: tuple[np.ndarray, np.ndarray]
                                                     ) -> None:
    P, acc = chain
    ref = ref_chain_buchi(P, acc)
    got = chain_buchi_probability(sp.csr_array(P), acc)
    np.testing.assert_allclose(got, ref, atol=1e-12)
    # The chain as a one-choice MDP: max_buchi must agree.
    v, choice = max_buchi(FiniteMDP.from_chain(P, acc))
    np.testing.assert_allclose(v, ref, atol=1e-12)
    assert np.array_equal(choice, np.arange(P.shape[0]))


def test_reach_probability_long_chain_is_exact() -> None:
    """A gambler's-ruin walk of 2001 states: P(hit the right end) is known in closed form."""
    n, p = 2001, 0.45
    rows = [0] + list(range(1, n - 1)) * 2 + [n - 1]
    cols = [0] + list(range(2, n)) + list(range(0, n - 2)) + [n - 1]
    vals = [1.0] + [p] * (n - 2) + [1 - p] * (n - 2) + [1.0]
    P = sp.csr_array((vals, (rows, cols)), shape=(n, n))
    target = np.zeros(n, dtype=bool)
    target[-1] = True
    x = reach_probability(P, target)
    r = (1 - p) / p
    i = np.arange(n)
    # Closed form: (1 - r^i) / (1 - r^(n-1)); write it stably for large r^(n-1).
    expected = np.exp((i - (n - 1)) * np.log(r)) * (1 - r ** (-i.astype(float))) / (
        1 - r ** (-(n - 1.0)))
    np.testing.assert_allclose(x, expected, rtol=1e-9, atol=1e-300)
    assert x[0] == 0.0 and x[-1] == 1.0


# -- MDPs -----------------------------------------------------------------------------------------


@SETTINGS
@given(mdps())
def test_mecs_match_subset_enumeration(mdp: FiniteMDP) -> None:
    got = {(frozenset(s.tolist()), frozenset(c.tolist())) for s, c in
           maximal_end_components(mdp)}
    assert got == ref_mecs(mdp)


@SETTINGS
@given(mdps(), st.data())
def test_max_reachability_matches_enumeration(mdp: FiniteMDP, data: st.DataObject) -> None:
    n = mdp.n_states
    target = np.array(data.draw(st.lists(st.booleans(), min_size=n, max_size=n)))
    v, choice = max_reachability(mdp, target)
    np.testing.assert_allclose(v, ref_max_reach(mdp, target), atol=1e-12)
    # The returned strategy attains the values.
    T = mdp.transitions.toarray()
    assert ((mdp.row_start[:-1] <= choice) & (choice < mdp.row_start[1:])).all()
    np.testing.assert_allclose(ref_reach(T[choice], target), v, atol=1e-12)


@SETTINGS
@given(mdps())
def test_max_buchi_matches_enumeration_and_its_strategy_attains_it(mdp: FiniteMDP) -> None:
    v, choice = max_buchi(mdp)
    np.testing.assert_allclose(v, ref_max_buchi(mdp), atol=1e-12)
    T = mdp.transitions.toarray()
    assert ((mdp.row_start[:-1] <= choice) & (choice < mdp.row_start[1:])).all()
    np.testing.assert_allclose(ref_chain_buchi(T[choice], mdp.accepting), v, atol=1e-12)


def test_max_buchi_does_not_take_a_value_preserving_loop() -> None:
    """docs/corrections.md 3: 'stay' and 'go to the accepting sink' both have maximal
    reachability value 1 in a naive reading; only the second satisfies G F acc."""
    # state 0: choice 0 = stay, choice 1 = go to 1; state 1: accepting, absorbing.
    T = sp.csr_array(np.array([[1.0, 0.0], [0.0, 1.0], [0.0, 1.0]]))
    mdp = FiniteMDP(T, np.array([0, 2, 3]), np.array([False, True]))
    v, choice = max_buchi(mdp)
    assert v.tolist() == [1.0, 1.0]
    assert choice[0] == 1


def test_max_buchi_strategy_visits_accepting_states_inside_a_mec() -> None:
    """A MEC {0, 1} where 0 can loop on itself; the strategy must move to accepting 1."""
    T = sp.csr_array(np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 0.0]]))
    mdp = FiniteMDP(T, np.array([0, 2, 3]), np.array([False, True]))
    v, choice = max_buchi(mdp)
    assert v.tolist() == [1.0, 1.0]
    assert choice.tolist() == [1, 2]


# -- bad input ------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("T", "row_start", "acc", "match"),
    [
        (np.array([[0.5, 0.4]]), [0, 1, 1], [False, False], "no choice"),
        (np.array([[0.5, 0.4], [0.0, 1.0]]), [0, 1, 2], [False, False], "sums to"),
        (np.array([[1.5, -0.5], [0.0, 1.0]]), [0, 1, 2], [False, False], "negative"),
        (np.array([[1.0, 0.0], [0.0, 1.0]]), [0, 1, 2], [False], "accepting"),
        (np.array([[1.0, 0.0], [0.0, 1.0]]), [0, 2], [False, False], "one column per state"),
        (np.array([[1.0, 0.0], [0.0, 1.0]]), [0, 1, 3], [False, False], "row_start"),
    ],
)
def test_bad_mdps_are_rejected_with_one_line(T: np.ndarray, row_start: list[int],
                                              acc: list[bool], match: str) -> None:
    with pytest.raises(MDPError, match=match) as info:
        FiniteMDP(sp.csr_array(T), np.array(row_start), np.array(acc))
    assert isinstance(info.value, IltlError)
    assert "\n" not in str(info.value)


def test_bad_targets_are_rejected() -> None:
    P = np.eye(3)
    with pytest.raises(MDPError, match="names state 5"):
        reach_probability(P, np.array([5]))
    with pytest.raises(MDPError, match="square"):
        bottom_sccs(np.ones((2, 3)) / 3)
