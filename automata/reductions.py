"""Language-preserving reductions of LDBAs, on an explicit graph form.

The translator (:func:`automata.translate`) reduces every automaton it builds with
:func:`reduce_graph`, and :func:`automata.simplex.restrict_to_simplex` reduces the automaton it
prunes with :func:`reduce_ldba`. The reductions work on a :class:`Graph`: successor lists with
BDD guards, like an :class:`~automata.ldba.LDBA` but cheap to rebuild, and knowing which
states have a prefix-independent language. The steps, each of which keeps the accepted
language and adds no nondeterminism (so an automaton good for MDPs stays so):

* :func:`trim` keeps the states that are reachable from the initial state and can reach an
  accepting cycle (:func:`automata.ldba.live_states`);
* :func:`thin_acceptance` removes an accepting mark that every cycle through the state can do
  without;
* :func:`merge_bisimilar` merges bisimilar states (partition refinement);
* :func:`skip_prefix_independent` lets the target of a waiting state's only jump take its
  place, when that target's language is prefix independent.

:func:`graph_of` and :func:`ldba_of` convert between the two forms.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence, Set
from typing import Any

from automata.ldba import LDBA, Edge, live_states, reachable

__all__ = [
    "Graph",
    "graph_of",
    "ldba_of",
    "merge_bisimilar",
    "reduce_graph",
    "reduce_ldba",
    "renumber",
    "skip_prefix_independent",
    "thin_acceptance",
    "trim",
]


@dataclasses.dataclass(frozen=True, eq=False)
class Graph:
    """An LDBA as plain successor lists, for the reductions.

    ``edges[q]`` lists ``(guard, target)`` (guards are BDDs of the automaton's manager),
    ``epsilon[q]`` the epsilon-targets of ``q``; ``accepting``, ``initial_component`` and
    ``initial`` as in :class:`~automata.ldba.LDBA`; ``names[q]`` describes state ``q``.
    ``prefix_independent`` holds accepting-component states whose language is prefix
    independent (the translator's targets whose safety part is true: only GF obligations
    remain); :func:`skip_prefix_independent` relies on it, the other steps keep it up to date.
    """

    edges: Sequence[Sequence[tuple[Any, int]]]
    epsilon: Sequence[Sequence[int]]
    accepting: Set[int]
    initial_component: Set[int]
    initial: int
    names: Sequence[str]
    prefix_independent: Set[int] = frozenset()

    def successors(self) -> list[list[int]]:
        """``successors()[q]``: the targets of ``q``'s letter edges, then its epsilon-targets."""
        return [[t for _, t in es] + list(ts) for es, ts in zip(self.edges, self.epsilon,
                                                                  strict=True)]


def graph_of(ldba: LDBA) -> Graph:
    """The graph form of ``ldba``. Its prefix-independent states are the accepting-component
    states that the translator describes as ``tt ; ...`` (safety part true)."""
    free = {q for q in range(ldba.n_states) if q not in ldba.initial_component
            and ldba.state_name(q).startswith("tt ;")}
    return Graph(
        [[(e.guard, e.target) for e in es] for es in ldba.edges],
        [list(t) for t in ldba.epsilon],
        set(ldba.accepting), set(ldba.initial_component), ldba.initial,
        [ldba.state_name(q) for q in range(ldba.n_states)], free,
    )


def ldba_of(g: Graph, template: LDBA) -> LDBA:
    """An LDBA from a graph, with the propositions, manager, name and ``good_for_mdps`` mark of
    ``template`` (the reductions keep an automaton good for MDPs). A graph without states
    becomes the one-state automaton of the empty language."""
    if not g.edges:
        return LDBA.empty(template.aps, template.bdd, template.name,
                          good_for_mdps=template.good_for_mdps)
    return LDBA(
        aps=template.aps,
        initial=g.initial,
        edges=tuple(tuple(Edge(guard, t) for guard, t in es) for es in g.edges),
        epsilon=tuple(tuple(e) for e in g.epsilon),
        accepting=frozenset(g.accepting),
        initial_component=frozenset(g.initial_component),
        bdd=template.bdd,
        state_names=tuple(g.names),
        name=template.name,
        good_for_mdps=template.good_for_mdps,
    )


def renumber(g: Graph, order: Sequence[int]) -> Graph:
    """The subgraph on the states ``order``, state ``order[i]`` becoming ``i``. Edges to other
    states are dropped; parallel edges are merged into one edge (guards or-ed), sorted by
    target."""
    new = {q: i for i, q in enumerate(order)}
    edges = []
    for q in order:
        merged: dict[int, list[Any]] = {}
        for guard, t in g.edges[q]:
            if t in new:
                merged.setdefault(new[t], []).append(guard)
        edges.append([(_disjunction(gs), t) for t, gs in sorted(merged.items())])
    eps = [sorted({new[t] for t in g.epsilon[q] if t in new}) for q in order]
    return Graph(
        edges, eps,
        {new[q] for q in g.accepting if q in new},
        {new[q] for q in g.initial_component if q in new},
        new.get(g.initial, 0),
        [g.names[q] for q in order],
        {new[q] for q in g.prefix_independent if q in new},
    )


def _initial_first(g: Graph, states: Set[int]) -> list[int]:
    # The initial state becomes state 0, the others keep their order.
    return sorted(states, key=lambda q: (q != g.initial, q))


def _disjunction(guards: Sequence[Any]) -> Any:
    r = guards[0]
    for guard in guards[1:]:
        r = r | guard
    return r


def trim(g: Graph) -> Graph:
    """Keep the states reachable from the initial state that can reach an accepting cycle
    (through letter edges and epsilon-edges, every edge taken as it is: the translator and
    :func:`graph_of` give no false guards); :func:`renumber` them, the initial state first.
    Without such states the graph has none."""
    succ = g.successors()
    live = live_states(succ, g.accepting)
    if g.initial not in live:
        return renumber(g, [])
    keep = reachable([[t for t in ts if t in live] for ts in succ], [g.initial])
    return renumber(g, _initial_first(g, keep))


def _refine(g: Graph) -> list[int]:
    """The coarsest bisimulation, as a block number per state: blocks start from (component,
    acceptance) and split until every state of a block has, per letter, successors in the
    same blocks, and epsilon-targets in the same blocks."""
    n = len(g.edges)
    ids: dict[Any, int] = {}
    part = [ids.setdefault((q in g.initial_component, q in g.accepting), len(ids))
            for q in range(n)]
    # Disjunctions of guards into the same block, by the guards: the refinement
    # rounds meet the same groups of edges again and again.
    unions: dict[frozenset[Any], Any] = {}
    while True:
        sigs: dict[Any, int] = {}
        new_part = []
        for q in range(n):
            merged: dict[int, list[Any]] = {}
            for guard, t in g.edges[q]:
                merged.setdefault(part[t], []).append(guard)
            items = []
            for b, gs in merged.items():
                if len(gs) == 1:
                    items.append((b, gs[0]))
                    continue
                key = frozenset(gs)
                u = unions.get(key)
                if u is None:
                    u = unions[key] = _disjunction(gs)
                items.append((b, u))
            sig = (part[q], frozenset(items), frozenset(part[t] for t in g.epsilon[q]))
            new_part.append(sigs.setdefault(sig, len(sigs)))
        stable = len(sigs) == len(set(part))
        part = new_part
        if stable:
            return part


def merge_bisimilar(g: Graph) -> Graph:
    """Merge bisimilar states (same component and acceptance, successors in the same blocks
    on every letter, epsilon-targets in the same blocks): each block keeps its first state.
    Returns ``g`` itself when no two states are bisimilar."""
    n = len(g.edges)
    part = _refine(g)
    reps: dict[int, int] = {}
    for q in range(n):
        reps.setdefault(part[q], q)
    if len(reps) == n:
        return g
    rep_of = [reps[part[q]] for q in range(n)]
    merged = Graph(
        [[(guard, rep_of[t]) for guard, t in g.edges[q]] for q in range(n)],
        [[rep_of[t] for t in g.epsilon[q]] for q in range(n)],
        g.accepting, g.initial_component, rep_of[g.initial], g.names,
        {rep_of[q] for q in g.prefix_independent},  # bisimilar states: the same language
    )
    return renumber(merged, _initial_first(merged, set(rep_of)))


def skip_prefix_independent(g: Graph, bdd: Any) -> Graph:
    """An initial-component state that loops on every letter and has a single jump, to a
    target whose language is prefix independent, accepts exactly that target's language:
    let the target take its place (then :func:`trim`). Returns ``g`` itself when no state
    qualifies."""
    edges = [list(es) for es in g.edges]
    eps = [list(ts) for ts in g.epsilon]
    initial = g.initial
    changed = False
    for q in sorted(g.initial_component):
        if len(eps[q]) != 1 or eps[q][0] not in g.prefix_independent:
            continue
        loops = [guard for guard, t in edges[q] if t == q]
        if len(loops) != 1 or loops[0] != bdd.true or len(edges[q]) != 1:
            continue
        target = eps[q][0]
        for p in range(len(edges)):
            edges[p] = [(guard, target if t == q else t) for guard, t in edges[p]]
            eps[p] = [target if t == q else t for t in eps[p]]
        if initial == q:
            initial = target
        edges[q], eps[q] = [], []
        changed = True
    if not changed:
        return g
    return trim(dataclasses.replace(g, edges=edges, epsilon=eps, initial=initial))


def thin_acceptance(g: Graph) -> Graph:
    """Make an accepting state non-accepting when every cycle through it also passes through
    another accepting state: a run visits it infinitely often only if it visits those
    infinitely often, so the accepting runs are exactly the same (same graph, same runs, so
    no effect on the product with an MDP). Rounds completed on entering a state whose only
    way back passes an accepting state then merge with their non-accepting twins. Returns
    ``g`` itself when no mark can go."""
    acc = set(g.accepting)
    succ = [sorted({t for _, t in es}) for es in g.edges]
    for q in sorted(acc, reverse=True):
        # the letter edges from q, avoiding the other accepting states: back to q?
        blocked = acc - {q}
        seen: set[int] = set()
        todo = [t for t in succ[q] if t not in blocked]
        on_cycle = False
        while todo:
            p = todo.pop()
            if p == q:
                on_cycle = True
                break
            if p in seen:
                continue
            seen.add(p)
            todo.extend(t for t in succ[p] if t not in blocked and t not in seen)
        if not on_cycle:
            acc.discard(q)
    if acc == g.accepting:
        return g
    return dataclasses.replace(g, accepting=acc)


def reduce_graph(g: Graph, bdd: Any) -> Graph:
    """The translator's reductions, in its order: trim, merge bisimilar states, thin the
    accepting set, merge, skip waiting states, thin and merge again. ``bdd`` is the guards'
    manager."""
    # Merge first: a state on no cycle can then still join an accepting twin (``a & G a``
    # with ``G a``) before thinning takes its mark and lets it join a non-accepting one.
    merge = _memo_merge()
    g = merge(trim(g))
    g = merge(thin_acceptance(g))
    g = skip_prefix_independent(g, bdd)
    return merge(thin_acceptance(g))


def _memo_merge() -> Callable[[Graph], Graph]:
    """:func:`merge_bisimilar`, skipped on the graph that the last merge left unchanged."""
    minimal: list[Graph] = []

    def merge(h: Graph) -> Graph:
        if minimal and h is minimal[0]:
            return h
        r = merge_bisimilar(h)
        minimal[:] = [r] if r is h else []
        return r

    return merge


def reduce_ldba(ldba: LDBA) -> LDBA:
    """``ldba`` reduced by :func:`reduce_graph`: the same language, the same propositions,
    manager and ``good_for_mdps`` mark."""
    return ldba_of(reduce_graph(graph_of(ldba), ldba.bdd), ldba)
