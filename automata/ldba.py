"""Limit-deterministic Büchi automata (the paper's Definition of an LDBA).

An :class:`LDBA` has states ``0 .. n-1``, an initial state, letter edges whose guards are Boolean
functions (BDDs, through :mod:`dd`) over the atomic propositions ``aps``, epsilon-edges, and
state-based Büchi acceptance. Its states split into an initial component ``Q_I`` and an
accepting component ``Q_A`` such that (the conditions :func:`check_ldba` verifies):

1. letter edges are deterministic: the guards leaving a state are pairwise disjoint;
2. epsilon-edges only go from ``Q_I`` to ``Q_A``;
3. ``Q_A`` is closed: letter edges from ``Q_A`` stay in ``Q_A``;
4. the accepting states ``B`` lie in ``Q_A``.

Unlike the paper's definition, the letter transition function may be partial: a missing
successor is an implicit rejecting sink (states that cannot reach an accepting cycle are
removed by the translator). A deterministic Büchi automaton is the special case ``Q_I = {}``.

A letter is an integer whose bit ``i`` is the truth value of ``aps[i]``, the bit vectors that
:mod:`automata.labels` computes from beliefs (the paper's eq. "labels"). The automaton reads the
label of the belief it leaves (``docs/corrections.md``, section 2).

Good for MDPs. Accepting the right language is not enough for the verifier's ``"optimal"``
epsilon rule (:mod:`toolkit.policy`), which resolves the epsilon-jumps by maximising over
strategies that see the past only: the automaton must also be *good for MDPs* (a jump never
has to guess the future). :attr:`LDBA.good_for_mdps` records whether it is known to be:
:func:`automata.translate` builds such automata (SEJK16's construction and its Master-Theorem
variant), deterministic ones trivially are, and :func:`automata.hoa.from_hoa` marks imported
automata with epsilon-edges as not known to be (``assume_good_for_mdps=True`` overrides).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Collection, Container, Iterable, Iterator, Mapping, Sequence
from functools import cached_property
from typing import Any, TypeAlias

import numpy as np

from automata.bdd import new_manager, top
from toolkit.errors import LDBAError

__all__ = [
    "LDBA",
    "MAX_TABLE_APS",
    "MAX_TABLE_CELLS",
    "SCCs",
    "Edge",
    "LDBAError",
    "check_ldba",
    "guard_cubes",
    "live_states",
    "new_manager",
    "reachable",
    "strongly_connected_components",
]

#: :meth:`LDBA.step_table` tabulates at most this many atomic propositions (2**16 letters) ...
MAX_TABLE_APS = 16
#: ... and, by default, at most this many entries (states times letters: 32 MiB of int64).
MAX_TABLE_CELLS = 1 << 22

#: Successor lists: indexed by the nodes ``0 .. n-1``, or a mapping from every node to them.
Successors: TypeAlias = Sequence[Collection[Any]] | Mapping[Any, Collection[Any]]


def guard_cubes(bdd: Any, guard: Any, n_aps: int,
                limit: int | None = None) -> list[tuple[int, int]]:
    """Disjoint cubes ``(mask, value)`` covering ``guard``: a letter ``x`` satisfies the guard
    iff ``x & mask == value`` for one of them (the BDD's paths to true). With ``limit``, at
    most that many (the first ones)."""
    out: list[tuple[int, int]] = []
    stack: list[tuple[Any, int, int]] = [(guard, 0, 0)]
    while stack and (limit is None or len(out) < limit):
        f, mask, value = stack.pop()
        if f == bdd.false:
            continue
        if f == bdd.true:
            out.append((mask, value))
            continue
        var = f.var
        if not var.startswith("a"):
            raise LDBAError(f"guard depends on {var!r}, not only on letter variables")
        i = int(var[1:])
        if i >= n_aps:
            raise LDBAError(f"guard names proposition {i}, beyond the {n_aps} propositions")
        _, low, high = top(f)
        stack.append((low, mask | (1 << i), value))
        stack.append((high, mask | (1 << i), value | (1 << i)))
    return out


def _bits(mask: int) -> Iterator[int]:
    """The positions of the set bits of ``mask``, lowest first (linear in their number, not
    in the width: masks of 10,000 propositions are ordinary)."""
    while mask:
        low = mask & -mask
        yield low.bit_length() - 1
        mask ^= low


@dataclasses.dataclass(frozen=True, eq=False)
class Edge:
    """A letter edge: ``guard`` (a BDD over the letter variables ``a{i}``) to ``target``."""

    guard: Any
    target: int


@dataclasses.dataclass(frozen=True, eq=False)
class LDBA:
    """A limit-deterministic Büchi automaton with symbolic guards and state-based acceptance.

    ``str(ldba)`` is its HOA text (as Spot's automata print); in a notebook it shows itself as
    an SVG diagram. ``ldba.step(q, letter)`` and ``ldba.step_batch`` follow letter edges.

    ``good_for_mdps`` says whether the automaton is known to be good for MDPs, i.e. whether
    the verifier may resolve its epsilon-jumps by maximising (the ``"optimal"`` epsilon rule
    of :func:`toolkit.policy.as_controller`, which refuses it otherwise). The translator's
    automata are; :func:`automata.hoa.from_hoa` sets it False for imported automata with
    epsilon-edges. Code that builds an LDBA by hand passes ``good_for_mdps=True`` to vouch
    for it (the default is False; without epsilon-edges it makes no difference).
    :attr:`trusted_for_optimal` is what the check reads.
    Copies (``copy``, ``dataclasses.replace``) and pickles keep it.
    """

    aps: tuple[Any, ...]
    initial: int
    edges: tuple[tuple[Edge, ...], ...]
    epsilon: tuple[tuple[int, ...], ...]
    accepting: frozenset[int]
    initial_component: frozenset[int]
    bdd: Any
    state_names: tuple[str, ...] = ()
    name: str = ""
    good_for_mdps: bool = False

    @classmethod
    def empty(cls, aps: Sequence[Any], bdd: Any, name: str = "", *,
              good_for_mdps: bool = False) -> LDBA:
        """The automaton of the empty language: one state ``ff``, no edges (how the translator
        writes an unsatisfiable formula and :func:`automata.hoa.from_hoa` an automaton that
        accepts nothing)."""
        return cls(tuple(aps), 0, ((),), ((),), frozenset(), frozenset(), bdd, ("ff",), name,
                   good_for_mdps)

    # -- structure ------------------------------------------------------------------------------

    @property
    def n_states(self) -> int:
        """The number of states ``n``; they are ``0 .. n-1``."""
        return len(self.edges)

    @property
    def n_aps(self) -> int:
        """The number of atomic propositions: letters are ``0 .. 2**n_aps - 1``."""
        return len(self.aps)

    @property
    def accepting_component(self) -> frozenset[int]:
        """``Q_A``: the states outside the initial component."""
        return frozenset(range(self.n_states)) - self.initial_component

    @property
    def is_deterministic(self) -> bool:
        """True when there are no epsilon-edges (a deterministic Büchi automaton)."""
        return not any(self.epsilon)

    @property
    def trusted_for_optimal(self) -> bool:
        """Whether the verifier may resolve the epsilon-jumps by maximising: the automaton is
        known to be good for MDPs, or it has no epsilon-edges (nothing to guess)."""
        return bool(self.good_for_mdps) or self.is_deterministic

    @property
    def epsilon_edges(self) -> list[tuple[int, int]]:
        """All epsilon-edges ``(q, t)`` in a fixed order: ``epsilon_edges[k]`` is epsilon_{k+1}."""
        return [(q, t) for q in range(self.n_states) for t in self.epsilon[q]]

    def state_name(self, q: int) -> str:
        return self.state_names[q] if self.state_names else str(q)

    @cached_property
    def cubes(self) -> tuple[tuple[tuple[int, int, int], ...], ...]:
        """``cubes[q]`` lists ``(mask, value, target)``: letter ``x`` goes from ``q`` to
        ``target`` when ``x & mask == value`` (the guards' :func:`guard_cubes`, edge by edge)."""
        return tuple(
            tuple((m, v, e.target) for e in es
                  for (m, v) in guard_cubes(self.bdd, e.guard, self.n_aps))
            for es in self.edges
        )

    def step(self, q: int, letter: int) -> int | None:
        """The successor of ``q`` on ``letter`` (None: the implicit rejecting sink)."""
        for mask, value, target in self.cubes[q]:
            if letter & mask == value:
                return target
        return None

    def step_batch(self, states: np.ndarray, letters: np.ndarray) -> np.ndarray:
        """Successors of many (state, letter) pairs at once; -1 marks the rejecting sink."""
        states = np.asarray(states, dtype=np.int64)
        letters = np.asarray(letters, dtype=np.int64)
        out = np.full(states.shape, -1, dtype=np.int64)
        for q in np.unique(states[states >= 0]):
            sel = states == q
            lq = letters[sel]
            res = np.full(lq.shape, -1, dtype=np.int64)
            for mask, value, target in self.cubes[int(q)]:
                res[(lq & mask) == value] = target
            out[sel] = res
        return out

    # -- analyses (cached: the automaton is immutable) ---------------------------------------
    #
    # The state graph has an edge q -> t for each letter edge with a satisfiable guard and each
    # epsilon-edge. Cached values live in the instance's __dict__: pickles and copies, which
    # go through __reduce__ and dataclasses.replace, do not carry them.

    @cached_property
    def _memo(self) -> dict[Any, Any]:
        return {}

    def successor_lists(self, *, epsilon: bool = True,
                        letter: int | None = None) -> tuple[tuple[int, ...], ...]:
        """``successor_lists()[q]``: the successors of ``q`` in the state graph, ascending.

        ``epsilon=False`` leaves out the epsilon-edges; ``letter`` keeps, of the letter edges,
        only the one that ``letter`` takes (the graph of the constant word ``letter^omega``).
        """
        key = ("succ", epsilon, letter)
        hit = self._memo.get(key)
        if hit is None:
            if letter is None:
                letters = [{e.target for e in es if e.guard != self.bdd.false}
                           for es in self.edges]
            else:
                n = self.n_states
                step = self.step_batch(np.arange(n), np.full(n, letter))  # as step_table
                letters = [set() if t < 0 else {int(t)} for t in step]
            hit = self._memo[key] = tuple(
                tuple(sorted(ts | set(self.epsilon[q]) if epsilon else ts))
                for q, ts in enumerate(letters))
        return hit

    @cached_property
    def sccs(self) -> SCCs:
        """The strongly connected components of the state graph and its condensation."""
        return SCCs.of(self.successor_lists())

    def dead_states(self, *, epsilon: bool = True, letter: int | None = None) -> frozenset[int]:
        """The states from which no accepting cycle is reachable: no run from there accepts.

        The graph is :meth:`successor_lists` with the same arguments: ``epsilon=False`` for
        the runs that take no more epsilon-edges, ``letter`` for the constant word
        ``letter^omega``. Translated and imported automata have no dead state (their
        reductions drop them) but the one state of the empty language.
        """
        key = ("dead", epsilon, letter)
        hit = self._memo.get(key)
        if hit is None:
            if epsilon and letter is None:
                live = self.sccs.live(self.accepting)
            else:
                live = frozenset(live_states(self.successor_lists(
                    epsilon=epsilon, letter=letter), self.accepting))
            hit = self._memo[key] = frozenset(range(self.n_states)) - live
        return hit

    @cached_property
    def complete_states(self) -> frozenset[int]:
        """The states whose guards cover every letter (no letter falls to the sink)."""
        bdd = self.bdd
        out = set()
        for q, es in enumerate(self.edges):
            cover = bdd.false
            for e in es:
                cover |= e.guard
            if cover == bdd.true:
                out.add(q)
        return frozenset(out)

    @cached_property
    def universal_states(self) -> frozenset[int]:
        """The states from which every run accepts, whatever the letters.

        The greatest set of accepting, complete states without epsilon-edges whose letter
        edges (with satisfiable guards) stay in the set: from there every step visits an
        accepting state. Equivalently, the states all of whose reachable states are accepting,
        complete and without epsilon-edges. (Accepting states of an LDBA have no
        epsilon-edges, so there these are also the states all of whose reachable states are
        accepting and complete.)
        """
        base = {q for q in self.accepting & self.complete_states if not self.epsilon[q]}
        return self.sccs.closed(base)

    def step_table(self, *, max_aps: int = MAX_TABLE_APS,
                   max_cells: int | None = MAX_TABLE_CELLS) -> np.ndarray | None:
        """The letter transition function as a read-only ``(n_states, 2**n_aps)`` int64 array:
        ``step_table()[q, x]`` is the successor of ``q`` on letter ``x``, ``-1`` the rejecting
        sink (what :meth:`step_batch` gives). None when there are more than ``max_aps``
        propositions or more than ``max_cells`` entries (``max_cells=None``: no bound).
        """
        n_letters = 1 << self.n_aps
        if self.n_aps > max_aps or (max_cells is not None
                                     and self.n_states * n_letters > max_cells):
            return None
        table = self._memo.get("table")
        if table is None:
            letters = np.arange(n_letters, dtype=np.int64)
            table = np.full((self.n_states, n_letters), -1, dtype=np.int64)
            for q, cubes in enumerate(self.cubes):
                for mask, value, target in cubes:  # as step_batch: a later cube wins
                    table[q, (letters & mask) == value] = target
            table.setflags(write=False)
            self._memo["table"] = table
        return table

    @cached_property
    def epsilon_matrix(self) -> np.ndarray:
        """The epsilon-edges as a read-only ``(n_states, n_states)`` boolean adjacency matrix."""
        m = np.zeros((self.n_states, self.n_states), dtype=bool)
        for q, t in self.epsilon_edges:
            m[q, t] = True
        m.setflags(write=False)
        return m

    @cached_property
    def epsilon_arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """``(sources, targets)``: read-only int64 arrays, ``epsilon_edges[k]`` is
        ``(sources[k], targets[k])`` (product action ``A + k``)."""
        pairs = self.epsilon_edges
        src = np.array([q for q, _ in pairs], dtype=np.int64)
        tgt = np.array([t for _, t in pairs], dtype=np.int64)
        src.setflags(write=False)
        tgt.setflags(write=False)
        return src, tgt

    def guard_text(self, guard: Any, names: Sequence[str] | None = None) -> str:
        """A guard as a short Boolean formula over AP names (default: their indices)."""
        return _guard_text(self.bdd, guard, self.n_aps, names)

    # -- semantics on lasso words ------------------------------------------------------------------

    def accepts(self, prefix: Sequence[int], loop: Sequence[int]) -> bool:
        """Whether the ultimately periodic word ``prefix loop^omega`` of letters is accepted.

        Searches the product of the automaton with the word's positions, epsilon-edges
        included, for a reachable cycle through an accepting state.
        """
        if not loop:
            raise LDBAError("the loop of a lasso word must not be empty")
        word = list(prefix) + list(loop)
        n, start_loop = len(word), len(prefix)

        def nxt(pos: int) -> int:
            return pos + 1 if pos + 1 < n else start_loop

        succ: dict[tuple[int, int], list[tuple[int, int]]] = {}
        todo = [(self.initial, 0)]
        seen = {todo[0]}
        while todo:
            node = todo.pop()
            q, pos = node
            out = [(t, pos) for t in self.epsilon[q]]
            t = self.step(q, word[pos])
            if t is not None:
                out.append((t, nxt(pos)))
            succ[node] = out
            for m in out:
                if m not in seen:
                    seen.add(m)
                    todo.append(m)
        return (self.initial, 0) in live_states(succ, {v for v in succ if v[0] in self.accepting})

    # -- output --------------------------------------------------------------------------------

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready description: propositions, states, edges with guard texts, jumps."""
        from automata.syntax import to_text

        aps = [to_text(a) for a in self.aps]
        names = [a if a.isidentifier() else f"({a})" for a in aps]
        return {
            "aps": aps,
            "states": self.n_states,
            "initial": self.initial,
            "accepting": sorted(self.accepting),
            "initial_component": sorted(self.initial_component),
            "deterministic": self.is_deterministic,
            "good_for_mdps": self.trusted_for_optimal,
            "state_names": [self.state_name(q) for q in range(self.n_states)],
            "edges": [
                {"from": q, "to": e.target, "guard": self.guard_text(e.guard, names),
                 "cubes": [[m, v] for m, v in guard_cubes(self.bdd, e.guard, self.n_aps)]}
                for q in range(self.n_states) for e in self.edges[q]
            ],
            "epsilon": [{"from": q, "to": t, "label": f"eps{k + 1}"}
                        for k, (q, t) in enumerate(self.epsilon_edges)],
        }

    def to_text(self) -> str:
        """A readable listing of states and edges (what ``iltl translate --format text`` shows)."""
        from automata.syntax import to_text

        aps = [to_text(a) for a in self.aps]
        names = [a if a.isidentifier() else f"({a})" for a in aps]
        lines = [f"LDBA for {self.name}" if self.name else "LDBA", repr(self)]
        lines += [f"  AP {i}: {a}" for i, a in enumerate(aps)]
        eps_label = {qt: k + 1 for k, qt in enumerate(self.epsilon_edges)}
        for q in range(self.n_states):
            tags = []
            if q == self.initial:
                tags.append("initial")
            tags.append("Q_I" if q in self.initial_component else "Q_A")
            if q in self.accepting:
                tags.append("accepting")
            lines.append(f"state {q} [{', '.join(tags)}]  {self.state_name(q)}")
            for e in self.edges[q]:
                lines.append(f"    [{self.guard_text(e.guard, names)}] -> {e.target}")
            for t in self.epsilon[q]:
                lines.append(f"    [eps{eps_label[(q, t)]}] -> {t}")
        return "\n".join(lines)

    def to_hoa(self) -> str:
        from automata.hoa import to_hoa

        return to_hoa(self)

    def to_dot(self, **kw: Any) -> str:
        from automata.draw import to_dot

        return to_dot(self, **kw)

    def to_tikz(self) -> str:
        from automata.draw import to_tikz

        return to_tikz(self)

    def render(self, path: str, **kw: Any) -> None:
        from automata.draw import render

        render(self, path, **kw)

    def __str__(self) -> str:
        return self.to_hoa()

    def __repr__(self) -> str:
        kind = "deterministic" if self.is_deterministic else "limit-deterministic"
        return (
            f"<LDBA: {self.n_states} states ({len(self.initial_component)} initial-component), "
            f"{len(self.epsilon_edges)} epsilon-edges, {len(self.accepting)} accepting, "
            f"{self.n_aps} APs, {kind}>"
        )

    def __reduce__(self) -> tuple[Any, tuple[Any, ...]]:
        # The BDD manager cannot be pickled (dd's manager class is local to a function here),
        # so a pickle holds the guards as cubes and rebuilds them in a fresh manager.
        cubes = tuple(tuple((e.target, tuple(guard_cubes(self.bdd, e.guard, self.n_aps)))
                            for e in es) for es in self.edges)
        return (_ldba_from_cubes, (self.aps, self.initial, cubes, self.epsilon, self.accepting,
                                   self.initial_component, self.state_names, self.name,
                                   self.good_for_mdps))

    def __copy__(self) -> LDBA:
        return dataclasses.replace(self)  # immutable: the copy shares the BDD manager

    def __deepcopy__(self, memo: dict[int, Any]) -> LDBA:
        fn, args = self.__reduce__()
        return fn(*args)

    def _repr_svg_(self) -> str | None:
        from automata.draw import svg_or_none

        return svg_or_none(self)

    def _repr_mimebundle_(self, include: Any = None, exclude: Any = None) -> dict[str, str]:
        bundle = {"text/plain": repr(self)}
        svg = self._repr_svg_()
        if svg is not None:
            bundle["image/svg+xml"] = svg
        return bundle


def _ldba_from_cubes(aps: tuple[Any, ...], initial: int,
                     cubes: tuple[tuple[tuple[int, tuple[tuple[int, int], ...]], ...], ...],
                     epsilon: tuple[tuple[int, ...], ...], accepting: frozenset[int],
                     initial_component: frozenset[int], state_names: tuple[str, ...],
                     name: str, good_for_mdps: bool) -> LDBA:
    """An LDBA from its guards as cubes ``(mask, value)``, in a fresh BDD manager (unpickling)."""
    bdd = new_manager(len(aps))
    var = [bdd.var(f"a{i}") for i in range(len(aps))]
    edges = []
    for es in cubes:
        row = []
        for target, cs in es:
            g = bdd.false
            for mask, value in cs:
                c = bdd.true
                for i, v in enumerate(var):
                    if mask >> i & 1:
                        c &= v if value >> i & 1 else ~v
                g |= c
            row.append(Edge(g, target))
        edges.append(tuple(row))
    return LDBA(tuple(aps), initial, tuple(edges), tuple(epsilon), frozenset(accepting),
                frozenset(initial_component), bdd, tuple(state_names), name, good_for_mdps)


def _guard_text(bdd: Any, guard: Any, n_aps: int, names: Sequence[str] | None) -> str:
    if guard == bdd.true:
        return "t"
    if guard == bdd.false:
        return "f"
    # Prefer the shorter of the cover of the guard and the negated cover of its complement;
    # a complement of one cube is decided before the cover is listed (the disjoint cover of
    # a0 | ... | an has n^2/2 literals).
    neg = guard_cubes(bdd, ~guard, n_aps, limit=2)
    cubes = guard_cubes(bdd, guard, n_aps, limit=2 if len(neg) == 1 else None)

    def lit(i: int, pos: bool) -> str:
        s = names[i] if names is not None else str(i)
        return s if pos else "!" + s

    def cube_text(mask: int, value: int, negate: bool = False) -> str:
        parts = [lit(i, bool(value >> i & 1) != negate) for i in _bits(mask)]
        return (" | " if negate else "&").join(parts)

    if len(neg) == 1 and len(cubes) > 1:
        m, v = neg[0]
        return cube_text(m, v, negate=True)
    if len(cubes) > 1:
        return " | ".join(
            (f"({cube_text(m, v)})" if bin(m).count("1") > 1 else cube_text(m, v)) for m, v in cubes
        )
    return cube_text(*cubes[0])


# -- graph analyses --------------------------------------------------------------------------------
#
# Graphs are successor lists: a sequence indexed by the nodes 0 .. n-1, or a mapping from every
# node (any hashable) to its successors. The LDBA's analyses below, the reductions
# (:mod:`automata.reductions`) and the HOA reader all use these.


def _nodes(succ: Successors) -> Iterable[Any]:
    return succ.keys() if isinstance(succ, Mapping) else range(len(succ))


def strongly_connected_components(succ: Successors) -> Iterator[list[Any]]:
    """The strongly connected components of ``succ`` (iterative Tarjan).

    They come in reverse topological order: a component comes after every component it
    reaches, so a pass over them in this order sees a component's successors first.
    """
    index: dict[Any, int] = {}
    low: dict[Any, int] = {}
    on: set[Any] = set()
    stack: list[Any] = []
    counter = 0
    for root in _nodes(succ):
        if root in index:
            continue
        work = [(root, iter(succ[root]))]
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on.add(root)
        while work:
            v, it = work[-1]
            advanced = False
            for w in it:
                if w not in index:
                    index[w] = low[w] = counter
                    counter += 1
                    stack.append(w)
                    on.add(w)
                    work.append((w, iter(succ[w])))
                    advanced = True
                    break
                if w in on:
                    low[v] = min(low[v], index[w])
            if advanced:
                continue
            work.pop()
            if work:
                u = work[-1][0]
                low[u] = min(low[u], low[v])
            if low[v] == index[v]:
                comp = []
                while True:
                    w = stack.pop()
                    on.discard(w)
                    comp.append(w)
                    if w == v:
                        break
                yield comp


def _is_cyclic(comp: Sequence[Any], succ: Successors) -> bool:
    """Whether a strongly connected component holds a cycle: two members, or a self-loop."""
    return len(comp) > 1 or comp[0] in succ[comp[0]]


def reachable(succ: Successors, sources: Iterable[Any]) -> set[Any]:
    """The nodes reachable from ``sources`` in ``succ`` (the sources included)."""
    seen = set(sources)
    todo = list(seen)
    while todo:
        v = todo.pop()
        for w in succ[v]:
            if w not in seen:
                seen.add(w)
                todo.append(w)
    return seen


def live_states(succ: Successors, accepting: Container[Any]) -> set[Any]:
    """The nodes of ``succ`` with a path to a cycle through an ``accepting`` node.

    These are the states from which some run can be Büchi-accepting; the others are *dead*.
    One pass over the strongly connected components in reverse topological order: a component
    is live when it is cyclic and holds an accepting node, or when an edge leaves it for a
    live component.
    """
    live: set[Any] = set()
    for comp in strongly_connected_components(succ):
        if (_is_cyclic(comp, succ) and any(v in accepting for v in comp)) or any(
                w in live for v in comp for w in succ[v]):
            live.update(comp)
    return live


@dataclasses.dataclass(frozen=True, eq=False)
class SCCs:
    """The strongly connected components of a graph on the nodes ``0 .. n-1``, condensed.

    ``components[c]`` lists the members of component ``c`` (ascending). Components are numbered
    in reverse topological order (Tarjan's): every edge between two components goes from the
    higher number to the lower one. ``component_of[v]`` is the component of node ``v``,
    ``cyclic[c]`` whether ``c`` holds a cycle (two members or a self-loop), and
    ``successors[c]`` the other components that edges from ``c`` enter: the condensation, a DAG.
    """

    components: tuple[tuple[int, ...], ...]
    component_of: tuple[int, ...]
    cyclic: tuple[bool, ...]
    successors: tuple[tuple[int, ...], ...]

    @classmethod
    def of(cls, succ: Sequence[Sequence[int]]) -> SCCs:
        """The components of the graph with successor lists ``succ``."""
        comps = [tuple(sorted(c)) for c in strongly_connected_components(succ)]
        of = [0] * len(succ)
        for c, members in enumerate(comps):
            for v in members:
                of[v] = c
        nxt = tuple(tuple(sorted({of[w] for v in m for w in succ[v]} - {c}))
                    for c, m in enumerate(comps))
        return cls(tuple(comps), tuple(of), tuple(_is_cyclic(m, succ) for m in comps), nxt)

    def closed(self, members: Container[int]) -> frozenset[int]:
        """The nodes all of whose reachable nodes (themselves included) are ``members``."""
        ok: list[bool] = []
        for c, comp in enumerate(self.components):  # successors come first
            ok.append(all(v in members for v in comp) and all(ok[d] for d in self.successors[c]))
        return frozenset(v for c, comp in enumerate(self.components) if ok[c] for v in comp)

    def live(self, accepting: Container[int]) -> frozenset[int]:
        """The nodes with a path to a cycle through an ``accepting`` node (as
        :func:`live_states`, on the condensation)."""
        ok: list[bool] = []
        for c, comp in enumerate(self.components):
            ok.append((self.cyclic[c] and any(v in accepting for v in comp))
                      or any(ok[d] for d in self.successors[c]))
        return frozenset(v for c, comp in enumerate(self.components) if ok[c] for v in comp)


def check_ldba(ldba: LDBA) -> None:
    """Raise :class:`LDBAError` naming the first LDBA condition that ``ldba`` violates."""
    n = ldba.n_states
    bdd = ldba.bdd
    if not (0 <= ldba.initial < n):
        raise LDBAError(f"initial state {ldba.initial} is not a state (0..{n - 1})")
    if len(ldba.epsilon) != n:
        raise LDBAError("epsilon must list the epsilon-targets of every state")
    qi = ldba.initial_component
    if not qi <= set(range(n)) or not ldba.accepting <= set(range(n)):
        raise LDBAError("initial_component and accepting must be sets of states")
    for q, es in enumerate(ldba.edges):
        seen = bdd.false
        for e in es:
            if not (0 <= e.target < n):
                raise LDBAError(f"state {q}: edge to {e.target}, which is not a state")
            support = bdd.support(e.guard)
            if any(not (v.startswith("a") and int(v[1:]) < ldba.n_aps) for v in support):
                raise LDBAError(f"state {q}: a guard depends on {sorted(support)}, not on APs")
            if (seen & e.guard) != bdd.false:
                raise LDBAError(f"condition 1 (deterministic letter edges) fails at state {q}: "
                                "two guards overlap")
            seen |= e.guard
            if q not in qi and e.target in qi:
                raise LDBAError(f"condition 3 (Q_A closed) fails: edge from accepting-component "
                                f"state {q} to initial-component state {e.target}")
        for t in ldba.epsilon[q]:
            if not (0 <= t < n):
                raise LDBAError(f"state {q}: epsilon-edge to {t}, which is not a state")
            if q not in qi:
                raise LDBAError(f"condition 2 (epsilon-edges leave Q_I only) fails: "
                                f"epsilon-edge from accepting-component state {q}")
            if t in qi:
                raise LDBAError(f"condition 2 (epsilon-edges enter Q_A only) fails: "
                                f"epsilon-edge {q} -> {t} stays in the initial component")
    bad = ldba.accepting & qi
    if bad:
        raise LDBAError(f"condition 4 (B inside Q_A) fails: accepting state {min(bad)} is in "
                        "the initial component")
