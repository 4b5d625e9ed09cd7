"""Policies Storm can check: the Markov chains a policy induces, as DRN, and FSCs as JSON.

A policy verified by :func:`verification.exact.verify_exact` induces a finite Markov chain on
the belief graph its exploration reached. This module writes that chain in Storm's explicit
DRN format, so that Storm (or any DRN reader) can check iltl's verdict on its own:
``P=? [ G F "acc" ]`` at the state labelled ``init`` is iltl's value.

:func:`induced_chain`
    The chain on the explored nodes ``(b, q, m)``: the policy's choice at every node; where
    the verifier resolved the epsilon-moves (the default ``epsilon="optimal"``, and learned
    policies), its choice is fixed by the memoryless strategy of
    :func:`~verification.mdp.max_buchi` that attains the maximum, so the chain's value is the
    value iltl reports. Frontier (unexplored) nodes are absorbing, accepting or not by the
    ``frontier`` treatment: ``"reject"`` gives the lower bound, ``"accept"`` the upper bound.
:func:`state_chain`
    The same chain unfolded over the model's states: one state per pair ``(s, i)`` of a graph
    node ``i`` and a state ``s`` of its belief's support, with the model's own probabilities
    ``T[a](s, s') Z[a](s', o)`` and one added start state that draws ``s`` from ``p0``. Its
    probabilities come from the model, not from iltl's Bayes updates, so Storm's value on it
    also checks the belief arithmetic and the observation probabilities of the graph. For a
    finite-state controller it is the product of the POMDP, the LDBA and the controller over
    (model state, automaton state, controller node), with the belief that decides the labels
    as part of the node.

:func:`chain_to_drn` writes either, with the labels ``init``, ``acc`` (accepting for the
chosen frontier treatment), ``frontier`` (unexplored nodes), ``q<k>`` (the LDBA state),
``decided_reject`` / ``decided_accept`` (the one node for all rejecting / all accepting
automaton verdicts), ``ap<i>`` (atomic proposition ``i`` true at the node's belief) and
``m<k>`` (the controller's memory, where it is a number), and ``//`` comments that say what
the chain is and name the propositions.

:func:`fsc_to_json` writes a :class:`~toolkit.policy.FiniteStateController` as JSON: the
file ``iltl verify --policy`` reads, with the same controller in the layout of the
``.fsc.json`` files PAYNT writes (``action_function``/``update_function`` indexed by node and
observation); :func:`fsc_to_storm_json` in the layout of Storm 2.0's
``ObservationBasedFiniteStateController.to_json``. ``docs/exact-verification.md`` (section
"Exports Storm can check") documents both and says what was checked.
"""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path
from typing import Any, Literal

import numpy as np
import scipy.sparse as sp

from toolkit.errors import VerificationError
from toolkit.fileio import atomic_write_text
from toolkit.model import POMDP
from toolkit.policy import FiniteStateController
from toolkit.product import SINK
from verification.exact import ACCEPT, BeliefGraph
from verification.mdp import FiniteMDP, chain_buchi_probability, max_buchi
from verification.storm import drn_text

__all__ = [
    "ExportedChain",
    "chain_labels",
    "chain_to_drn",
    "fsc_from_json",
    "fsc_to_json",
    "fsc_to_storm_json",
    "induced_chain",
    "state_chain",
    "write_chain_drn",
    "write_chains",
    "write_fsc_json",
]

Frontier = Literal["reject", "accept"]
#: Transitions as coordinates: rows, columns, probabilities.
_Rows = tuple[np.ndarray, np.ndarray, np.ndarray]


@dataclasses.dataclass(frozen=True, eq=False)
class ExportedChain:
    """A finite Markov chain a policy induces on an explored :class:`BeliefGraph`.

    ``transitions`` is the ``(n, n)`` stochastic matrix, ``accepting`` the Büchi states (for
    the ``frontier`` treatment), ``initial`` the initial state. ``node[k]`` is the graph node
    state ``k`` stands for (-1 for the start state of a :func:`state_chain`), and
    ``model_state[k]`` its model state (-1 where the state stands for the whole node: the
    chain of :func:`induced_chain`, unexpanded nodes, the start state). ``node_choice[i]`` is
    the graph choice (an index into the graph's choices) the chain follows at node ``i``, -1
    where the node has none. ``kind`` is ``"belief"`` or ``"state"``.
    """

    graph: BeliefGraph
    kind: str
    frontier: str
    transitions: sp.csr_array
    accepting: np.ndarray
    initial: int
    node: np.ndarray
    model_state: np.ndarray
    node_choice: np.ndarray

    @property
    def n_states(self) -> int:
        return int(self.accepting.size)

    def to_finite_mdp(self) -> FiniteMDP:
        """The chain as a :class:`~verification.mdp.FiniteMDP` with one choice per state."""
        return FiniteMDP.from_chain(self.transitions, self.accepting)

    def values(self) -> np.ndarray:
        """iltl's ``P(G F acc)`` from every state of the chain (sparse direct solve)."""
        return chain_buchi_probability(self.transitions, self.accepting)

    def value(self) -> float:
        """iltl's ``P(G F acc)`` from the initial state."""
        return float(self.values()[self.initial])


def _check_frontier(frontier: Any) -> Frontier:
    if frontier not in ("reject", "accept"):
        raise VerificationError(f"frontier must be 'reject' or 'accept', got {frontier!r}")
    return frontier


def _chosen(graph: BeliefGraph, frontier: Frontier) -> tuple[FiniteMDP, np.ndarray, np.ndarray]:
    """The graph's MDP for ``frontier``, the row each node follows (the max_buchi strategy
    where the graph has several choices) and the graph choice of each node (-1: none)."""
    mdp = graph.to_finite_mdp(frontier)
    if graph.nondeterministic:
        _, rows = max_buchi(mdp)
    else:
        rows = mdp.row_start[:-1].copy()
    own = np.diff(graph.choice_start)
    node_choice = np.where(own > 0, graph.choice_start[:-1] + rows - mdp.row_start[:-1], -1)
    return mdp, np.asarray(rows, dtype=np.int64), node_choice.astype(np.int64)


def induced_chain(graph: BeliefGraph, frontier: Frontier = "reject") -> ExportedChain:
    """The Markov chain the policy induces on the explored ``graph``, frontier ``frontier``.

    Node ``i`` of the graph is state ``i`` of the chain (state 0 is the initial node). Nodes
    without choices (frontier, decided nodes) are absorbing; frontier nodes are accepting
    exactly when ``frontier="accept"``. Where the graph is an MDP (the verifier's
    epsilon-moves) the chain follows the attaining strategy of
    :func:`~verification.mdp.max_buchi`, so its value is iltl's bound for that treatment:
    ``verify_exact(...).lower`` for ``"reject"``, ``.upper`` for ``"accept"``.

    Examples
    --------
    >>> from automata.translator import translate
    >>> from toolkit.domains import tiger
    >>> from toolkit.policy import as_controller
    >>> from toolkit.product import product
    >>> from verification.exact import explore
    >>> prod = product(tiger(), translate('F (P("tiger-left") > 0.9)'))
    >>> g = explore(prod, as_controller(lambda b: 0, prod), max_nodes=20)
    >>> round(induced_chain(g, "reject").value(), 10), induced_chain(g, "accept").value()
    (0.5155709343, 1.0)
    """
    frontier = _check_frontier(frontier)
    mdp, rows, node_choice = _chosen(graph, frontier)
    n = graph.n_nodes
    P = sp.csr_array(mdp.transitions[rows], shape=(n, n))
    return ExportedChain(graph, "belief", frontier, P, mdp.accepting.copy(), 0,
                         np.arange(n, dtype=np.int64), np.full(n, -1, dtype=np.int64),
                         node_choice)


def state_chain(graph: BeliefGraph, frontier: Frontier = "reject") -> ExportedChain:
    """The induced chain unfolded over model states: states ``(s, i)`` for the expanded
    graph nodes ``i`` and the states ``s`` of their (structural) support, one state for each
    node without choices, and a start state (state 0) going to ``(s, 0)`` with ``p0(s)``.

    From ``(s, i)``, under the model action ``a`` the policy plays at ``i``, the chain goes
    to ``(s', j)`` with probability ``T[a](s, s') Z[a](s', o)`` summed over the observations
    ``o`` whose edge from ``i`` leads to ``j``; under an epsilon-move to ``(s, j)``. This is
    the POMDP itself under the policy, so its ``P(G F acc)`` from the start state equals
    that of :func:`induced_chain` when the beliefs of the graph are the exact Bayes beliefs
    (up to rounding and merges within the tolerance). Built with one sparse product per
    model action, all observations at once. Raises :class:`VerificationError` when a
    transition of the model leaves the graph (a successor outside the support it holds).
    """
    frontier = _check_frontier(frontier)
    mdp, _, node_choice = _chosen(graph, frontier)
    layout = _StateLayout(graph, node_choice)
    rows, cols, vals = _start_row(graph, layout)
    r2, c2, v2 = _expanded_rows(graph, layout, node_choice)
    idle = np.flatnonzero(~layout.expanded)
    n = layout.n_states
    T = sp.csr_array((np.concatenate([vals, v2, np.ones(idle.size)]),
                      (np.concatenate([rows, r2, layout.offset[idle]]),
                       np.concatenate([cols, c2, layout.offset[idle]]))), shape=(n, n))
    T.sum_duplicates()
    acc = np.zeros(n, dtype=bool)
    acc[1:] = mdp.accepting[layout.node[1:]]
    return ExportedChain(graph, "state", frontier, T, acc, 0, layout.node, layout.model_state,
                         node_choice)


class _StateLayout:
    """The numbering of a :func:`state_chain`: state 0 is the start; then node by node, an
    expanded node's support states in increasing order, or one state for a node without
    choices."""

    def __init__(self, graph: BeliefGraph, node_choice: np.ndarray) -> None:
        B = sp.csr_array(graph.beliefs)
        B.sort_indices()
        self.S = graph.product.model.n_states
        self.expanded = node_choice >= 0
        support = np.diff(B.indptr)
        count = np.where(self.expanded, support, 1)
        self.offset = 1 + np.concatenate([[0], np.cumsum(count)[:-1]]).astype(np.int64)
        self.n_states = int(1 + count.sum())
        self.node = np.concatenate([[-1], np.repeat(np.arange(graph.n_nodes), count)])
        ms = np.full(self.n_states, -1, dtype=np.int64)
        rows_of = np.repeat(np.arange(graph.n_nodes), support)
        keep = self.expanded[rows_of]
        # The pairs (s, i) of expanded nodes, in node order and increasing s: the chain's
        # states offset[i] + k for the k-th support state of node i.
        self.pair_node = rows_of[keep]
        self.pair_s = B.indices[keep].astype(np.int64)
        within = np.arange(B.nnz) - B.indptr[rows_of]
        self.pair_state = self.offset[self.pair_node] + within[keep]
        ms[self.pair_state] = self.pair_s
        self.model_state = ms
        self._keys = self.pair_node * self.S + self.pair_s  # increasing

    def state_of(self, nodes: np.ndarray, s: np.ndarray) -> np.ndarray:
        """The chain state of ``(s, node)``: the node's own state where it has no choices."""
        out = self.offset[nodes].copy()
        exp = self.expanded[nodes]
        keys = nodes[exp] * self.S + s[exp]
        pos = np.searchsorted(self._keys, keys)
        ok = (pos < self._keys.size) & (self._keys[np.minimum(pos, self._keys.size - 1)] == keys)
        if not ok.all():
            k = int(np.flatnonzero(~ok)[0])
            raise VerificationError(
                f"the model moves to state {int(s[exp][k])} at graph node "
                f"{int(nodes[exp][k])}, outside the support the graph holds there")
        out[exp] = self.pair_state[pos]
        return out


def _start_row(graph: BeliefGraph, layout: _StateLayout) -> _Rows:
    """The start state's transitions: to ``(s, 0)`` with ``p0(s)``."""
    p0 = np.asarray(graph.product.initial_belief, dtype=float)
    s = np.flatnonzero(p0 > 0)
    if not layout.expanded[0]:
        return np.zeros(1, dtype=np.int64), layout.offset[:1].copy(), np.ones(1)
    cols = layout.state_of(np.zeros(s.size, dtype=np.int64), s)
    return np.zeros(s.size, dtype=np.int64), cols, p0[s]


def _expanded_rows(graph: BeliefGraph, layout: _StateLayout,
                   node_choice: np.ndarray) -> _Rows:
    """The transitions of the pairs ``(s, i)`` of expanded nodes, under the choice each node
    follows: the model's ``T[a](s, s') Z[a](s', o)`` to ``(s', succ(i, o))``, or ``(s, j)``
    after an epsilon-move."""
    model = graph.product.model
    A, n_obs = model.n_actions, model.n_observations
    chosen = graph.choice == node_choice[graph.src]
    src, dst, obs = graph.src[chosen], graph.dst[chosen], graph.observation[chosen]
    act = np.full(graph.n_nodes, -1, dtype=np.int64)
    has = node_choice >= 0
    act[has] = graph.choice_actions[node_choice[has]]
    pair_act = act[layout.pair_node]
    out: list[_Rows] = []
    eps = pair_act >= A
    if eps.any():  # an epsilon-move keeps the state: its one edge gives the node
        target_of = np.full(graph.n_nodes, -1, dtype=np.int64)
        target_of[src[obs < 0]] = dst[obs < 0]
        nodes = target_of[layout.pair_node[eps]]
        s = layout.pair_s[eps]
        out.append((layout.pair_state[eps], layout.state_of(nodes, s), np.ones(s.size)))
    keys = src[obs >= 0] * n_obs + obs[obs >= 0]
    order = np.argsort(keys, kind="stable")
    keys, targets = keys[order], dst[obs >= 0][order]
    for a in range(A):
        sel = np.flatnonzero(pair_act == a)
        if sel.size:
            out.append(_action_rows(graph, layout, sel, a, keys, targets))
    if not out:
        empty = np.zeros(0, dtype=np.int64)
        return empty, empty, np.zeros(0)
    rows, cols, vals = (np.concatenate(parts) for parts in zip(*out, strict=True))
    return rows, cols, vals


def _action_rows(graph: BeliefGraph, layout: _StateLayout, sel: np.ndarray, a: int,
                 keys: np.ndarray, targets: np.ndarray) -> _Rows:
    """The transitions of the pairs ``sel`` (all playing model action ``a``): one entry per
    ``(s', o)`` with ``T[a](s, s') Z[a](s', o) > 0``, all at once."""
    model = graph.product.model
    S, n_obs = model.n_states, model.n_observations
    Ta = sp.csr_array(model.T[a], dtype=float).copy()
    Ta.eliminate_zeros()
    Za = sp.csr_array(np.asarray(model.Z[a], dtype=float))
    Za.eliminate_zeros()
    pick = sp.csr_array((np.ones(sel.size), (np.arange(sel.size), layout.pair_s[sel])),
                        shape=(sel.size, S))
    M = sp.csr_array(pick @ Ta)
    M.sort_indices()
    r = np.repeat(np.arange(sel.size), np.diff(M.indptr))
    s2, t = M.indices.astype(np.int64), M.data
    cnt = np.diff(Za.indptr)[s2]
    first = np.repeat(Za.indptr[s2], cnt)
    within = np.arange(int(cnt.sum())) - np.repeat(np.cumsum(cnt) - cnt, cnt)
    zpos = first + within
    r, s2 = np.repeat(r, cnt), np.repeat(s2, cnt)
    prob = np.repeat(t, cnt) * Za.data[zpos]
    o = Za.indices[zpos].astype(np.int64)
    nodes_from = layout.pair_node[sel][r]
    want = nodes_from * n_obs + o
    pos = np.searchsorted(keys, want)
    ok = (pos < keys.size) & (keys[np.minimum(pos, max(keys.size - 1, 0))] == want) \
        if keys.size else np.zeros(want.size, dtype=bool)
    if not ok.all():
        k = int(np.flatnonzero(~ok)[0])
        raise VerificationError(
            f"graph node {int(nodes_from[k])} has no edge for observation "
            f"{model.observations[int(o[k])]!r}, which the model gives positive probability "
            f"from state {model.states[int(layout.pair_s[sel][r[k]])]!r} under "
            f"{model.actions[a]!r}")
    cols = layout.state_of(targets[pos], s2)
    return layout.pair_state[sel][r], cols, prob


# -- labels and DRN -------------------------------------------------------------------------------


def _node_letters(graph: BeliefGraph) -> np.ndarray:
    """``L(b)`` of every node whose automaton state is a real one (-1 for the decided nodes,
    whose belief only stands for many), support propositions decided from the structural
    support; in chunks of about 4 million dense entries."""
    product = graph.product
    S = product.model.n_states
    B = sp.csr_array(graph.beliefs)
    live = np.flatnonzero(graph.automaton_states >= 0)
    out = np.full(graph.n_nodes, -1, dtype=np.int64)
    support_rules = any(getattr(product.labeler, "support_rules", ()))
    step = max(1, (1 << 22) // S)
    for lo in range(0, live.size, step):
        ids = live[lo:lo + step]
        sub = sp.csr_array(B[ids])
        dense = sub.toarray()
        mask = None
        if support_rules:
            mask = np.zeros(dense.shape, dtype=bool)
            mask[np.repeat(np.arange(ids.size), np.diff(sub.indptr)), sub.indices] = True
        out[ids] = product.letters(dense, mask)
    return out


def _node_labels(graph: BeliefGraph) -> list[list[str]]:
    """The labels every graph node gives its chain states (``init`` and ``acc`` aside)."""
    letters = _node_letters(graph)
    n_aps = len(graph.product.ldba.aps)
    out: list[list[str]] = []
    for i in range(graph.n_nodes):
        q = int(graph.automaton_states[i])
        labs = ["frontier"] if graph.frontier[i] else []
        if q == SINK:
            labs.append("decided_reject")
        elif q == ACCEPT:
            labs.append("decided_accept")
        else:
            labs.append(f"q{q}")
            labs.extend(f"ap{k}" for k in range(n_aps) if int(letters[i]) >> k & 1)
        m = graph.memories[i]
        if isinstance(m, (int, np.integer)) and not isinstance(m, bool):
            labs.append(f"m{int(m)}")
        out.append(labs)
    return out


def chain_labels(chain: ExportedChain) -> list[list[str]]:
    """The DRN labels of every state of ``chain`` (module docstring): ``init``, ``acc``,
    then its node's ``frontier``, ``q<k>`` or ``decided_*``, ``ap<i>`` and ``m<k>``."""
    per_node = _node_labels(chain.graph)
    out: list[list[str]] = []
    for k in range(chain.n_states):
        labs = ["init"] if k == chain.initial else []
        if chain.accepting[k]:
            labs.append("acc")
        i = int(chain.node[k])
        if i >= 0:
            labs.extend(per_node[i])
        out.append(labs)
    return out


def _header(chain: ExportedChain, description: str) -> list[str]:
    """The ``//`` comment lines that say what the chain is."""
    g = chain.graph
    product = g.product
    frontier = int(g.frontier.sum())
    side = ("rejecting: the value is iltl's lower bound" if chain.frontier == "reject"
            else "accepting: the value is iltl's upper bound")
    lines = [
        "written by iltl (verification.export)",
        "the Markov chain a policy induces on the belief graph iltl explored, " + (
            "one state per graph node (b, q, m)" if chain.kind == "belief" else
            "one state per (model state, graph node) pair plus a start state"),
        f"model: {product.model.name or '(unnamed)'}; formula: {product.ldba.name}",
    ]
    if description:
        lines.append(f"policy: {description}")
    if g.nondeterministic:
        lines.append("epsilon-moves: chosen by the verifier, fixed here by the strategy of "
                     "iltl's max_buchi that attains the maximum")
    lines += [
        f"graph: {g.n_nodes} nodes, {g.n_edges} edges, {frontier} frontier (unexplored) "
        f"nodes, stopped by {g.stopped_by or 'nothing (complete)'}",
        f"frontier nodes are absorbing and {side}",
        f"iltl's value of this chain: P(G F acc) = {chain.value()!r} at the state labelled init",
        "check it: storm --explicit-drn FILE --prop 'P=? [ G F \"acc\" ]' --exact",
        "labels: acc = accepting for this frontier treatment; frontier = unexplored; q<k> = "
        "LDBA state k; decided_reject / decided_accept = every rejecting / accepting "
        "automaton verdict; m<k> = controller memory k; ap<i> = proposition i true at the "
        "belief:",
    ]
    lines += [f"  ap{k} = {ap}" for k, ap in enumerate(product.ldba.aps)]
    if chain.kind == "state":
        lines.append("states: 0 is the start (draws the model state from p0); then node by "
                     "node, one state per support state in increasing order (one state for a "
                     "node without choices)")
    return lines


def chain_to_drn(chain: ExportedChain, *, description: str = "") -> str:
    """Storm's DRN text of ``chain`` (a ``DTMC``), with the labels of :func:`chain_labels`
    and a ``//`` header saying what the chain is; ``description`` names the policy."""
    model = chain.graph.product
    names = []
    for k in range(chain.n_states):
        i = int(chain.node[k])
        c = int(chain.node_choice[i]) if i >= 0 else -1
        names.append("start" if i < 0 else "loop" if c < 0 else
                     "_".join(model.action_name(int(chain.graph.choice_actions[c])).split()))
    mdp, labels, comments = chain.to_finite_mdp(), chain_labels(chain), _header(chain, description)
    if not chain.accepting.any():
        # Storm refuses a property naming a label no state has: one unreachable accepting
        # absorbing state gives "acc" a state without changing any value (all are 0).
        n = chain.n_states
        T = sp.csr_array(sp.block_diag([mdp.transitions, sp.csr_array(np.ones((1, 1)))]))
        mdp = FiniteMDP.from_chain(T, np.append(mdp.accepting, True))
        labels.append(["acc", "unreachable"])
        names.append("loop")
        comments.append(f"no state is accepting: state {n} is an unreachable accepting state, "
                        "added so that Storm knows the label acc (every value is 0)")
    return drn_text(mdp, labels, comments=comments, action_names=names)


def write_chain_drn(chain: ExportedChain, path: str | os.PathLike[str], *,
                    description: str = "") -> Path:
    """Write :func:`chain_to_drn` of ``chain`` to ``path``, atomically; returns the path."""
    target = Path(path)
    atomic_write_text(target, chain_to_drn(chain, description=description))
    return target


def write_chains(graph: BeliefGraph, path: str | os.PathLike[str], *,
                 kind: Literal["belief", "state"] = "belief",
                 description: str = "") -> list[Path]:
    """Write the chain(s) a policy induces on ``graph`` for Storm: ``path`` holds the chain
    with the frontier rejecting (its value is iltl's ``lower``, which is the value when the
    graph is complete); where the graph has a frontier, ``<stem>.upper<suffix>`` beside it
    holds the chain with the frontier accepting (iltl's ``upper``). ``kind`` picks
    :func:`induced_chain` (``"belief"``) or :func:`state_chain` (``"state"``). Returns the
    paths written."""
    build = {"belief": induced_chain, "state": state_chain}.get(kind)
    if build is None:
        raise VerificationError(f"kind must be 'belief' or 'state', got {kind!r}")
    target = Path(path)
    out = [write_chain_drn(build(graph, "reject"), target, description=description)]
    if not graph.complete:
        upper = target.with_name(f"{target.stem}.upper{target.suffix}")
        out.append(write_chain_drn(build(graph, "accept"), upper, description=description))
    return out


# -- finite-state controllers ---------------------------------------------------------------------


def _init_observation(model: POMDP) -> str:
    """The name of the pseudo-observation of the first step (no observation yet)."""
    name = "__init__"
    while name in model.observations:
        name = f"_{name}_"
    return name


def _mealy(fsc: FiniteStateController, model: POMDP) -> tuple[list[list[int]], list[list[int]]]:
    """The controller as ``gamma(n, z)``, ``delta(n, z)`` (action and next node on reading
    observation ``z`` in node ``n``), ``z = 0 .. O - 1`` the model's observations and
    ``z = O`` the pseudo-observation of the first step: ``gamma(n, z) = actions[t]``,
    ``delta(n, z) = t`` with ``t = transitions[n][z]``, and ``gamma(n, O) = actions[n]``,
    ``delta(n, O) = n``."""
    fsc.check(model)
    act = [[fsc.actions[t] for t in row] + [fsc.actions[n]]
           for n, row in enumerate(fsc.transitions)]
    upd = [[*row, n] for n, row in enumerate(fsc.transitions)]
    return act, upd


def fsc_to_json(fsc: FiniteStateController, model: POMDP) -> dict[str, Any]:
    """``fsc`` as one JSON object: iltl's controller file, plus PAYNT's layout.

    ``kind``, ``initial`` and ``nodes`` (``{"id", "action", "next": {observation: node}}``,
    with the model's names) are the file ``iltl verify --policy`` reads (a Moore machine:
    node ``n`` plays its action, then moves on the observation). ``num_nodes``,
    ``num_observations``, ``action_function``, ``update_function``, ``action_labels`` and
    ``observation_labels`` are the same controller in the layout of the ``.fsc.json`` PAYNT
    writes (its ``FscFactored.to_json``): deterministic, indexed ``[node][observation]``, for a
    POMDP whose states carry observations (Storm's and PAYNT's kind), the last observation
    being the pseudo-observation of the first step (:func:`_mealy`).

    Examples
    --------
    >>> from toolkit.domains import tiger
    >>> fsc = FiniteStateController((0, 2, 1), ((1, 2), (0, 0), (0, 0)))
    >>> d = fsc_to_json(fsc, tiger())
    >>> d["nodes"][0]
    {'id': 0, 'action': 'listen', 'next': {'tiger-left': 1, 'tiger-right': 2}}
    >>> d["action_function"][0], d["update_function"][0]
    ([2, 1, 0], [1, 2, 0])
    """
    act, upd = _mealy(fsc, model)
    return {
        "kind": "finite-state-controller",
        "format": "iltl-fsc",
        "version": 1,
        "model": model.name,
        "initial": int(fsc.initial),
        "nodes": [{"id": n, "action": model.actions[a],
                   "next": dict(zip(model.observations, row, strict=True))}
                  for n, (a, row) in enumerate(zip(fsc.actions, fsc.transitions, strict=True))],
        "num_nodes": len(fsc.actions),
        "num_observations": model.n_observations + 1,
        "__comment_action_function": "action function has signature NxZ -> Act",
        "__comment_update_function": "update function has signature NxZ -> N",
        "__comment_observations": "the last observation is the first step's (none yet); "
                                  f"start in node {int(fsc.initial)}",
        "action_function": act,
        "update_function": upd,
        "action_labels": list(model.actions),
        "observation_labels": [*model.observations, _init_observation(model)],
    }


def fsc_to_storm_json(fsc: FiniteStateController, model: POMDP) -> dict[str, Any]:
    """``fsc`` in the layout of Storm 2.0's ``ObservationBasedFiniteStateController.to_json``
    (``initial-node``, ``deterministic``, ``nodes`` with ``transitions``: ``observation``,
    ``successor`` and ``actions`` with ``id``, ``name`` and ``probability``), as a Mealy
    machine over the model's observations plus the first step's pseudo-observation (id
    ``O``), action ids being the model's action indices (:func:`_mealy`)."""
    act, upd = _mealy(fsc, model)
    return {
        "deterministic": True,
        "initial-node": int(fsc.initial),
        "nodes": [{"id": n, "transitions": [
            {"actions": [{"id": a, "name": model.actions[a], "probability": 1.0}],
             "observation": {"id": z}, "successor": t}
            for z, (a, t) in enumerate(zip(act[n], upd[n], strict=True))]}
            for n in range(len(fsc.actions))],
    }


def fsc_from_json(data: dict[str, Any], model: POMDP) -> FiniteStateController:
    """The controller of an iltl controller object (:func:`fsc_to_json`; ``initial`` and
    ``nodes`` with the model's action and observation names). Raises
    :class:`~toolkit.errors.PolicyError` when it does not fit ``model``."""
    from toolkit.policy import PolicyError

    try:
        nodes = data["nodes"]
        actions = tuple(model.action_index(nd["action"]) for nd in nodes)
        rows = tuple(tuple(int(nd["next"][o]) for o in model.observations) for nd in nodes)
        fsc = FiniteStateController(actions, rows, int(data.get("initial", 0)))
    except (KeyError, TypeError, ValueError) as e:
        raise PolicyError(f"not an iltl finite-state controller: {type(e).__name__}: {e}"
                          ) from None
    fsc.check(model)
    return fsc


def write_fsc_json(fsc: FiniteStateController, model: POMDP, path: str | os.PathLike[str], *,
                   layout: Literal["iltl", "storm"] = "iltl") -> Path:
    """Write :func:`fsc_to_json` (``layout="iltl"``) or :func:`fsc_to_storm_json`
    (``"storm"``) to ``path``, atomically; returns the path."""
    make = {"iltl": fsc_to_json, "storm": fsc_to_storm_json}.get(layout)
    if make is None:
        raise VerificationError(f"layout must be 'iltl' or 'storm', got {layout!r}")
    target = Path(path)
    atomic_write_text(target, json.dumps(make(fsc, model), indent=1) + "\n")
    return target
