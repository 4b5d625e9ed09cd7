"""The LDBA's cached analyses (automata.ldba) and the reductions (automata.reductions).

Each analysis is checked against a brute-force reference written here (networkx, explicit cycle
search, the greatest fixpoint spelled out), against the semantics on lasso words, and against
the verifiers' previous versions, kept here as references (the networkx fixpoint of
``verification.exact.automaton_verdicts``, the scipy tables of
``verification.montecarlo.automaton_tables``, the learned policy's step table), on random
automata and on the benchmark formulas.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import json
import pickle
from collections.abc import Sequence
from typing import Any

import networkx as nx
import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from test_hoa import lassos

from automata.ldba import (
    LDBA,
    Edge,
    SCCs,
    check_ldba,
    live_states,
    new_manager,
    reachable,
    strongly_connected_components,
)
from automata.reductions import graph_of, ldba_of, merge_bisimilar, reduce_ldba, trim
from automata.syntax import parse
from automata.translator import translate

SETTINGS = settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow])
#: for the tests that run every automaton on every short lasso word
FEW = settings(SETTINGS, max_examples=40)


# -- random automata -----------------------------------------------------------------------------


def _minterm(bdd: Any, x: int, n_aps: int) -> Any:
    g = bdd.true
    for i in range(n_aps):
        v = bdd.var(f"a{i}")
        g &= v if x >> i & 1 else ~v
    return g


@st.composite
def ldbas(draw: st.DrawFn, valid: bool = True, n_aps: int = 2, max_states: int = 6) -> LDBA:
    """Small random automata with deterministic letter edges (each letter: one target or the
    sink), now and then a false guard. ``valid``: an LDBA (:func:`check_ldba`); otherwise
    epsilon-edges and accepting states may be anywhere and letters may leave ``Q_A``."""
    n = draw(st.integers(1, max_states))
    n_qi = draw(st.integers(0, n - 1)) if valid else draw(st.integers(0, n))
    qi, qa = list(range(n_qi)), list(range(n_qi, n))
    bdd = new_manager(n_aps)
    edges, epsilon = [], []
    for q in range(n):
        allowed = list(range(n)) if q < n_qi or not valid else qa
        targets = [draw(st.none() | st.sampled_from(allowed)) for _ in range(1 << n_aps)]
        guards: dict[int, Any] = {}
        for x, t in enumerate(targets):
            if t is not None:
                guards[t] = guards.get(t, bdd.false) | _minterm(bdd, x, n_aps)
        row = [Edge(g, t) for t, g in guards.items()]
        if draw(st.integers(0, 4)) == 0:
            row.append(Edge(bdd.false, draw(st.sampled_from(allowed))))
        edges.append(tuple(row))
        jump_to = (qa if q < n_qi else []) if valid else list(range(n))
        epsilon.append(tuple(sorted(draw(st.sets(st.sampled_from(jump_to), max_size=2)))
                             if jump_to else ()))
    acc_from = qa if valid else list(range(n))
    accepting = frozenset(draw(st.sets(st.sampled_from(acc_from)))) if acc_from else frozenset()
    aut = LDBA(tuple(f"p{i}" for i in range(n_aps)), draw(st.integers(0, n - 1)), tuple(edges),
               tuple(epsilon), accepting, frozenset(qi), bdd)
    if valid:
        check_ldba(aut)
    return aut


def graphs(max_nodes: int = 7) -> st.SearchStrategy[tuple[list[list[int]], set[int]]]:
    """Successor lists on ``0 .. n-1`` (self-loops and parallel edges allowed) and a set of
    accepting nodes."""
    return st.integers(1, max_nodes).flatmap(lambda n: st.tuples(
        st.lists(st.lists(st.integers(0, n - 1), max_size=3), min_size=n, max_size=n),
        st.sets(st.integers(0, n - 1))))


# -- brute-force references ------------------------------------------------------------------


def _digraph(succ: list[list[int]] | tuple[tuple[int, ...], ...]) -> nx.DiGraph:
    g = nx.DiGraph()
    g.add_nodes_from(range(len(succ)))
    g.add_edges_from((q, t) for q, ts in enumerate(succ) for t in ts)
    return g


def _live_reference(succ: Any, accepting: set[int]) -> set[int]:
    """The nodes with a path to an accepting node that lies on a cycle (explicit search)."""
    on_cycle = {a for a in accepting if any(a in reachable(succ, [s]) for s in succ[a])}
    return {q for q in range(len(succ)) if reachable(succ, [q]) & on_cycle}


def _state_graph(aut: LDBA, epsilon: bool = True) -> list[list[int]]:
    return [[e.target for e in aut.edges[q] if e.guard != aut.bdd.false]
            + (list(aut.epsilon[q]) if epsilon else []) for q in range(aut.n_states)]


def _universal_reference(aut: LDBA) -> set[int]:
    """The greatest fixpoint of ``verification.exact.automaton_verdicts``, spelled out."""
    bdd = aut.bdd
    u = set(aut.accepting)
    while True:
        keep = set()
        for q in u:
            cover = bdd.false
            for e in aut.edges[q]:
                cover |= e.guard
            stays = all(e.target in u for e in aut.edges[q] if e.guard != bdd.false)
            if stays and cover == bdd.true and not aut.epsilon[q]:
                keep.add(q)
        if keep == u:
            return u
        u = keep


# -- the generic graph analyses ------------------------------------------------------------------


@SETTINGS
@given(graphs())
def test_components_live_states_and_reachability_match_networkx(graph):
    succ, acc = graph
    comps = [set(c) for c in strongly_connected_components(succ)]
    assert sorted(map(sorted, comps)) == sorted(map(sorted, nx.strongly_connected_components(
        _digraph(succ))))
    # reverse topological order: no edge enters a component listed later
    where = {v: i for i, c in enumerate(comps) for v in c}
    assert all(where[t] <= where[q] for q, ts in enumerate(succ) for t in ts)
    assert live_states(succ, acc) == _live_reference(succ, acc)
    for q in range(len(succ)):
        assert reachable(succ, [q]) == nx.descendants(_digraph(succ), q) | {q}
    # any hashable nodes, through a mapping
    named = {("n", q): [("n", t) for t in ts] for q, ts in enumerate(succ)}
    assert live_states(named, {("n", a) for a in acc}) == {("n", q) for q in
                                                           _live_reference(succ, acc)}


@SETTINGS
@given(graphs())
def test_scc_condensation(graph):
    succ, acc = graph
    sccs = SCCs.of(succ)
    g = _digraph(succ)
    assert sorted(sccs.components) == sorted(tuple(sorted(c))
                                             for c in nx.strongly_connected_components(g))
    for c, members in enumerate(sccs.components):
        assert all(sccs.component_of[v] == c for v in members)
        assert sccs.cyclic[c] == (len(members) > 1 or g.has_edge(members[0], members[0]))
        out = {sccs.component_of[t] for v in members for t in succ[v]} - {c}
        assert sccs.successors[c] == tuple(sorted(out))
        assert all(d < c for d in sccs.successors[c])
    assert sccs.live(acc) == _live_reference(succ, acc)
    closed = sccs.closed(acc)
    assert closed == {q for q in range(len(succ)) if reachable(succ, [q]) <= acc}


# -- the LDBA's analyses ---------------------------------------------------------------------


def _check_analyses(aut: LDBA) -> None:
    n = aut.n_states
    full, letters_only = _state_graph(aut), _state_graph(aut, epsilon=False)
    assert aut.successor_lists() == tuple(tuple(sorted(set(ts))) for ts in full)
    assert aut.successor_lists(epsilon=False) == tuple(tuple(sorted(set(ts)))
                                                       for ts in letters_only)
    assert aut.dead_states() == set(range(n)) - _live_reference(full, set(aut.accepting))
    assert aut.dead_states(epsilon=False) == set(range(n)) - _live_reference(
        letters_only, set(aut.accepting))
    assert aut.universal_states == _universal_reference(aut)
    assert sorted(map(sorted, aut.sccs.components)) == sorted(map(
        sorted, nx.strongly_connected_components(_digraph(full))))
    table = aut.step_table(max_cells=None)
    assert table is not None and not table.flags.writeable
    for q in range(n):
        row = aut.step_batch(np.full(1 << aut.n_aps, q), np.arange(1 << aut.n_aps))
        assert np.array_equal(table[q], row)
        assert [aut.step(q, x) for x in range(1 << aut.n_aps)] == [
            None if t < 0 else int(t) for t in row]
    for x in range(min(1 << aut.n_aps, 16)):
        on_x = [[int(t) for t in [table[q, x]] if t >= 0] for q in range(n)]
        assert aut.successor_lists(letter=x) == tuple(
            tuple(sorted(set(on_x[q]) | set(aut.epsilon[q]))) for q in range(n))
        assert aut.dead_states(letter=x, epsilon=False) == set(range(n)) - _live_reference(
            on_x, set(aut.accepting))
    src, tgt = aut.epsilon_arrays
    assert list(zip(src.tolist(), tgt.tolist(), strict=True)) == aut.epsilon_edges
    assert {(int(q), int(t)) for q, t in zip(*np.nonzero(aut.epsilon_matrix), strict=True)} == set(
        aut.epsilon_edges)


@SETTINGS
@given(ldbas())
def test_analyses_of_random_ldbas(aut):
    _check_analyses(aut)


@SETTINGS
@given(ldbas(valid=False))
def test_analyses_of_random_automata_that_are_not_ldbas(aut):
    _check_analyses(aut)


@FEW
@given(ldbas())
def test_dead_and_universal_states_decide_every_word(aut):
    # From a dead state no lasso word is accepted, from a universal one every word is.
    decided = aut.dead_states() | aut.universal_states
    assume(decided)  # hypothesis fails the test if it cannot find such automata
    for q in decided:
        start = dataclasses.replace(aut, initial=q)
        for prefix, loop in lassos(1 << aut.n_aps, max_prefix=2, max_loop=2):
            assert start.accepts(prefix, loop) == (q in aut.universal_states)


def test_step_table_limits():
    aut = translate(parse("G F a & F G b"))
    assert aut.step_table() is aut.step_table()  # cached
    assert aut.step_table(max_aps=1) is None
    assert aut.step_table(max_cells=aut.n_states * 4 - 1) is None
    assert aut.step_table(max_aps=2, max_cells=None) is aut.step_table()
    wide = LDBA.empty([f"p{i}" for i in range(17)], new_manager(17))
    assert wide.step_table(max_cells=None) is None  # more than MAX_TABLE_APS propositions


def test_analyses_survive_pickles_and_copies():
    aut = translate(parse("F G a | G F b"))
    before = pickle.dumps(aut)
    dead, universal, table = aut.dead_states(), aut.universal_states, aut.step_table()
    assert pickle.dumps(aut) == before  # the caches are not pickled
    for other in (pickle.loads(before), copy.copy(aut), copy.deepcopy(aut)):
        assert other != aut  # identity equality, as before
        assert other.dead_states() == dead and other.universal_states == universal
        assert np.array_equal(other.step_table(), table)


def test_empty_automaton():
    aut = translate(parse("a & !a"))
    assert aut.n_states == 1 and aut.dead_states() == {0} and not aut.universal_states
    assert LDBA.empty(aut.aps, aut.bdd, "x").state_names == ("ff",)
    assert translate(parse("true")).universal_states == {0}


# -- agreement with the verifiers' own analyses --------------------------------------------------


def _reference_verdicts(ldba: Any) -> tuple[frozenset[int], frozenset[int]]:
    """The previous ``verification.exact.automaton_verdicts`` (networkx), kept as the
    reference."""
    bdd = ldba.bdd
    n = ldba.n_states
    U = set(ldba.accepting)
    changed = True
    while changed:
        changed = False
        for q in sorted(U):
            cover = bdd.false
            ok = True
            for e in ldba.edges[q]:
                if e.guard == bdd.false:
                    continue
                if e.target not in U:
                    ok = False
                    break
                cover = cover | e.guard
            if not ok or cover != bdd.true or ldba.epsilon[q]:
                U.discard(q)
                changed = True
    G = nx.DiGraph()
    G.add_nodes_from(range(n))
    for q in range(n):
        G.add_edges_from((q, e.target) for e in ldba.edges[q] if e.guard != bdd.false)
        G.add_edges_from((q, t) for t in ldba.epsilon[q])
    on_cycle = set()
    for comp in nx.strongly_connected_components(G):
        if len(comp) > 1 or any(G.has_edge(q, q) for q in comp):
            on_cycle |= comp & set(ldba.accepting)
    alive = set(on_cycle)
    for q in on_cycle:
        alive |= nx.ancestors(G, q)
    return frozenset(U), frozenset(range(n)) - frozenset(alive)


def _reach(succ: Sequence[Sequence[int]], sources: Sequence[int]) -> set[int]:
    """The previous montecarlo ``_reach``, by networkx here."""
    g = nx.DiGraph([(q, t) for q, ts in enumerate(succ) for t in ts])
    g.add_nodes_from(range(len(succ)))
    return set(sources).union(*(nx.descendants(g, v) for v in sources))


def _rejecting(n: int, succ: Sequence[Sequence[int]], accepting: np.ndarray) -> np.ndarray:
    """States from which no cycle through an accepting state is reachable."""
    from scipy.sparse import csr_array
    from scipy.sparse.csgraph import connected_components

    rows = [q for q in range(n) for _ in succ[q]]
    cols = [t for q in range(n) for t in succ[q]]
    g = csr_array((np.ones(len(rows)), (rows, cols)), shape=(n, n))
    _, comp = connected_components(g, directed=True, connection="strong")
    good: list[int] = []
    for c in np.unique(comp):
        members = np.flatnonzero(comp == c)
        cyclic = members.size > 1 or int(members[0]) in succ[int(members[0])]
        if cyclic and accepting[members].any():
            good.extend(int(m) for m in members)
    pred: list[list[int]] = [[] for _ in range(n)]
    for q in range(n):
        for t in succ[q]:
            pred[t].append(q)
    alive = _reach(pred, good)
    return np.array([q not in alive for q in range(n)], dtype=bool)


def _reference_tables(ldba: Any) -> dict[str, Any]:
    """The previous ``verification.montecarlo.automaton_tables`` (scipy), as a dict."""
    n = ldba.n_states
    cubes = tuple(tuple(c) for c in ldba.cubes)
    k = ldba.n_aps
    table = None
    if k <= 16 and n * (1 << k) <= 1 << 22:
        letters = np.arange(1 << k, dtype=np.int64)
        table = np.full((n, 1 << k), -1, dtype=np.int64)
        for q in range(n):
            for mask, value, target in cubes[q]:
                table[q, (letters & mask) == value] = target
    accepting = np.zeros(n, dtype=bool)
    accepting[sorted(ldba.accepting)] = True
    eps = np.zeros((n, n), dtype=bool)
    for q, t in ldba.epsilon_edges:
        eps[q, t] = True
    letter_succ = [sorted({t for _, _, t in cubes[q]}) for q in range(n)]
    full_succ = [sorted(set(letter_succ[q]) | set(ldba.epsilon[q])) for q in range(n)]
    bdd = ldba.bdd
    complete = [
        functools.reduce(lambda a, b: a | b, (e.guard for e in ldba.edges[q]), bdd.false)
        == bdd.true
        for q in range(n)
    ]
    acc_sink = np.zeros(n, dtype=bool)
    for q in range(n):
        r = _reach(full_succ, [q])
        acc_sink[q] = all(accepting[x] and complete[x] for x in r)
    src = np.array([q for q, _ in ldba.epsilon_edges], dtype=np.int64)
    tgt = np.array([t for _, t in ldba.epsilon_edges], dtype=np.int64)
    return {"cubes": cubes, "table": table, "accepting": accepting, "epsilon": eps,
            "eps_source": src, "eps_target": tgt, "accepting_sink": acc_sink,
            "rejecting": _rejecting(n, full_succ, accepting),
            "rejecting_no_eps": _rejecting(n, letter_succ, accepting)}


def _reference_constant_word(ref: dict[str, Any], ldba: LDBA, letter: int
                             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The previous ``AutomatonTables.constant_word``, on the reference tables."""
    n = ldba.n_states
    x = np.array([int(letter)], dtype=np.int64)
    nxt = [int(ldba.step_batch(np.array([q]), x)[0]) for q in range(n)]
    lsucc = [[t] if t >= 0 else [] for t in nxt]
    full = [sorted(set(lsucc[q]) | {int(t) for t in np.flatnonzero(ref["epsilon"][q])})
            for q in range(n)]
    has_eps = [bool(ref["epsilon"][q].any()) for q in range(n)]
    jumps = np.array([any(has_eps[r] for r in _reach(full, [q])) for q in range(n)], dtype=bool)
    return (~_rejecting(n, full, ref["accepting"]), ~_rejecting(n, lsucc, ref["accepting"]),
            jumps)


def _check_verifiers(aut: LDBA, valid: bool) -> None:
    """The verifiers' analyses (now the LDBA's) against their previous implementations."""
    from verification.exact import automaton_verdicts
    from verification.montecarlo import automaton_tables

    assert automaton_verdicts(aut) == _reference_verdicts(aut)
    tab, ref = automaton_tables(aut), _reference_tables(aut)
    assert (tab.table is None) == (ref["table"] is None)
    if ref["table"] is not None:
        assert np.array_equal(tab.table, ref["table"])
    assert tab.cubes == ref["cubes"]
    for name in ("accepting", "epsilon", "eps_source", "eps_target", "rejecting",
                 "rejecting_no_eps", "accepting_sink"):
        assert np.array_equal(getattr(tab, name), ref[name]), name
    if valid:  # accepting states have no epsilon-edges: the accepting sinks are universal
        assert np.array_equal(np.flatnonzero(tab.accepting_sink), sorted(aut.universal_states))
    for x in range(min(1 << aut.n_aps, 8)):
        for got, want in zip(tab.constant_word(x), _reference_constant_word(ref, aut, x),
                             strict=True):
            assert np.array_equal(got, want)
    # toolkit.learned._Execution's table: one step_batch row per state, up to 12 propositions
    learned = np.array([aut.step_batch(np.full(1 << aut.n_aps, q), np.arange(1 << aut.n_aps))
                        for q in range(aut.n_states)], dtype=np.int64)
    assert np.array_equal(aut.step_table(max_aps=12, max_cells=None), learned)


@SETTINGS
@given(ldbas())
def test_verifiers_agree_on_random_ldbas(aut):
    _check_verifiers(aut, valid=True)


@SETTINGS
@given(ldbas(valid=False))
def test_verifiers_agree_on_automata_that_are_not_ldbas(aut):
    _check_verifiers(aut, valid=False)


def test_verifiers_agree_on_benchmark_formulas():
    from tests.conftest import shared_path

    table = json.loads(shared_path("automata-sizes", "owl_spot_sizes.json").read_text())
    for row in table:
        aut = translate(parse(row["formula"]))
        _check_verifiers(aut, valid=True)
        _check_analyses(aut)
        assert not aut.dead_states()  # the translator's reductions leave no dead state


# -- the reductions --------------------------------------------------------------------------


@FEW
@given(ldbas())
def test_trim_keeps_the_reachable_live_states(aut):
    g = trim(graph_of(aut))
    # the graph form takes every edge as it is: a false guard still counts
    succ = [[e.target for e in es] + list(ts) for es, ts in zip(aut.edges, aut.epsilon,
                                                                 strict=True)]
    live = _live_reference(succ, set(aut.accepting))
    keep = reachable([[t for t in ts if t in live] for ts in succ],
                     [aut.initial]) if aut.initial in live else set()
    assert len(g.edges) == len(keep)
    assert [g.names[i] for i in range(len(keep))] == [
        aut.state_name(q) for q in sorted(keep, key=lambda q: (q != aut.initial, q))]
    small = ldba_of(g, aut)
    check_ldba(small)
    for prefix, loop in lassos(1 << aut.n_aps, max_prefix=2, max_loop=2):
        assert small.accepts(prefix, loop) == aut.accepts(prefix, loop)


@FEW
@given(ldbas())
def test_reductions_keep_the_language(aut):
    merged = ldba_of(merge_bisimilar(graph_of(aut)), aut)
    reduced = reduce_ldba(aut)
    for small in (merged, reduced):
        check_ldba(small)
        assert small.n_states <= aut.n_states
        for prefix, loop in lassos(1 << aut.n_aps, max_prefix=2, max_loop=2):
            assert small.accepts(prefix, loop) == aut.accepts(prefix, loop)


@pytest.mark.parametrize("formula", ["G F a & F G b", "a U (b R c)", "F G a | G F b", "true"])
def test_reduce_ldba_is_idempotent_on_translations(formula):
    aut = translate(parse(formula))
    again = reduce_ldba(aut)
    assert again.n_states == aut.n_states
    assert again.to_hoa() == aut.to_hoa()
