"""Exact verification: explore the belief graph a policy reaches, then solve it as a finite graph.

From the initial product state ``(p0, q0)`` (plus the policy's initial memory), :func:`explore`
follows the policy with exact Bayes updates: a node ``(b, q, m)`` whose policy action is ``a``
has one successor per observation ``o`` with ``P(o | b, a) > 0``, namely
``(b^{a,o}, delta(q, L(b)), m')`` with probability ``P(o | b, a)`` (the product of
:mod:`toolkit.product`: the automaton reads the label of the belief it leaves). Where the
verifier resolves the epsilon-moves (:attr:`Controller.epsilon_by_verifier`), each node also has
one choice per epsilon-edge enabled at ``q``, and the graph is an MDP whose only
nondeterminism is those moves.

The explored graph is finite, so :mod:`verification.mdp` decides it exactly: bottom SCCs and the
probability of reaching the accepting ones (a chain), or accepting maximal end components and
maximal reachability (an MDP). Nodes that the budgets left unexpanded (the *frontier*) are
counted once as rejecting sinks and once as accepting sinks, which gives sound lower and upper
bounds on the satisfaction probability (paper, Definition "product"; ``docs/corrections.md``,
section 3 (b)).

Belief merging (``tolerance``, default ``DEFAULT_TOLERANCE = 1e-15``)
    Two beliefs are the same node only when they have the same (structural) support, the same
    label ``L(b)``, and, on the support, ``|b(s) - b'(s)| <= tolerance * max(b(s), b'(s))``
    for every state ``s`` (a *relative* tolerance: equal up to rounding noise). A merge
    therefore never changes a label. A new belief is looked up by a hash of its support and
    of ``floor(log b(s) / log1p(w))`` with buckets ``w = max(tolerance, 1e-12)`` much wider
    than the tolerance, then compared with the nodes found there; a belief within the
    tolerance that falls into a neighbouring bucket is kept as a separate node, which is
    always sound. ``tolerance = 0`` merges only bitwise-equal beliefs. Merges of beliefs that
    are not bitwise equal are counted (``BeliefGraph.merged_inexact``, with the largest
    relative difference) and reported in the result's notes: the bounds are those of the
    merged graph. Merging two different beliefs can still close a loop that the exact belief
    sequence does not have (a chain converging to a threshold from above, merged before it
    crosses); with ``1e-15`` this needs a threshold within about ``1e-15 / (1 - rate)`` of
    the limit, and the note says that a merge happened. An absolute tolerance would be
    unsound in a way that matters: on Tiger under "always listen" it merges
    ``(1 - 1e-13, 1e-13)`` with ``(1 - 1e-14, 1e-14)`` and turns a transient random walk into
    a recurrent one.

Supports and floating point
    Each node's *support* is tracked structurally: the successor of ``b`` under ``(a, o)`` has
    support ``{s' : T[a](s, s') > 0 for some s in supp(b), Z[a](s', o) > 0}``, whatever the
    values, so a state whose probability underflows stays in the support (with value 0; the
    ``beliefs`` of a :class:`BeliefGraph` keep it as an explicit zero). Propositions about the
    support -- ``b[s] > 0``, ``P(S) > 0``, ``b[s] <= 0``, ``P(S) >= 1``, ``P(S) < 1``,
    ``entropy(b) > 0``, nonnegative combinations of these (:mod:`automata.labels`) -- are
    decided from it. Values are Bayes updates in double precision, by the toolkit's one
    Bayes kernel (:func:`toolkit.belief.sparse_successors`). A batch whose values cannot
    underflow in an update (the float support is then the structural one) takes the plain
    update; any other batch takes one that propagates the support structurally and sets values
    below the smallest normal double (about ``2.2e-308``) to 0 inside the support (kept, they
    would lose all relative precision and multiply near-duplicate nodes). On Tiger under "always
    listen" the belief ``(1, 0)`` with support ``{left, right}`` then ends the walk after about
    430 consistent readings, and ``G (b[tiger-right] > 0)`` has the value 1. Where an
    observation of positive probability has a float probability of 0 (its only states
    underflowed), the successor cannot be computed: that node stays unexpanded and counts as
    frontier (``underflow_frontier``). Propositions about values (``P(S) > 0.9``) are decided
    from the doubles: rounding (about ``1e-16`` per update) and thresholds within rounding of
    the beliefs are outside the guarantee (``docs/exact-verification.md`` has measured
    examples).

Decided nodes
    All product states whose automaton state is the rejecting sink, or an LDBA state from which
    no run is accepting, are one node with ``q = -1`` (:data:`~toolkit.product.SINK`); all
    whose automaton state accepts every word are one node with ``q = -2`` (:data:`ACCEPT`),
    see :func:`automaton_verdicts`. Neither is expanded, and both are exact, not frontier.

Exploration order (``order``, default ``"probability"``)
    Which pending nodes a budget spends itself on: ``"probability"`` expands next those with
    the largest probability of the paths found so far from the root (a heap, in batches);
    ``"breadth"`` those found first (a FIFO). The bounds are sound in either order; where the
    graph is wide and does not close, most probable first leaves less probability on the
    frontier. A node's depth, and so ``max_depth``, is its shortest path in either order.
"""

from __future__ import annotations

import dataclasses
import functools
import heapq
import math
import sys
import time
from collections import deque
from collections.abc import Callable, Hashable
from typing import Any, Literal, NamedTuple, Protocol

import numpy as np
import scipy.sparse as sp

from toolkit.belief import TINY, BayesAction, bayes_actions, sparse_successors
from toolkit.errors import IltlError, VerificationError
from toolkit.policy import Controller, PolicyError, as_controller
from toolkit.product import SINK, Product
from verification.mdp import (
    FiniteMDP,
    bottom_sccs,
    chain_buchi_probability,
    max_buchi,
    maximal_end_components,
)
from verification.result import VerificationResult

__all__ = [
    "BeliefGraph",
    "DEFAULT_ORDER",
    "DEFAULT_TOLERANCE",
    "ExplorationProgress",
    "ACCEPT",
    "GraphBounds",
    "ORDERS",
    "VerificationError",
    "automaton_verdicts",
    "explore",
    "explore_all_actions",
    "graph_bounds",
    "verify_exact",
]

#: Beliefs expanded together (one vectorised Bayes update per action and batch).
_BATCH = 256


class ExplorationProgress(NamedTuple):
    """What a progress callback receives after each batch of expansions."""

    nodes: int
    expanded: int
    pending: int
    depth: int
    seconds: float


ProgressArg = bool | Callable[[ExplorationProgress], Any] | None


def progress_reporter(progress: ProgressArg) -> Callable[[ExplorationProgress, bool], None]:
    """The one place that turns the ``progress`` argument into a reporter.

    ``None``/``False``: silent. ``True``: a one-line counter on stderr, redrawn at most four
    times a second once a run has taken half a second. A callable is called with an
    :class:`ExplorationProgress` after every batch. The reporter's second argument says
    whether the run is over.
    """
    if progress is None or progress is False:
        return lambda p, done: None
    if callable(progress):
        fn = progress
        return lambda p, done: fn(p)
    if progress is not True:
        raise VerificationError(f"progress must be True, False, None or a callable, got "
                                f"{progress!r}")
    state = {"last": 0.0, "shown": False}

    def show(p: ExplorationProgress, done: bool) -> None:
        if p.seconds < 0.5 and not state["shown"]:
            return
        if not done and p.seconds - state["last"] < 0.25:
            return
        state["last"] = p.seconds
        state["shown"] = True
        rate = p.expanded / p.seconds if p.seconds > 0 else 0.0
        sys.stderr.write(f"\rexploring: {p.nodes} nodes, {p.pending} pending, depth {p.depth}, "
                         f"{rate:,.0f} nodes/s, {p.seconds:.1f} s ")
        if done:
            sys.stderr.write("\n")
        sys.stderr.flush()

    return show


# -- the explored graph ---------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True, eq=False)
class BeliefGraph:
    """The finite part of the product belief MDP that an exploration reached.

    Node ``i`` is ``(beliefs[i], automaton_states[i], memories[i])`` at depth ``depths[i]``
    (its shortest path from the root in the explored graph, whatever the exploration
    order); node 0 is the initial node ``(p0, q0, memory0)``. ``beliefs`` is a sparse
    ``(N, S)`` csr_array (use :meth:`belief` for one dense row). The choices of an expanded
    node ``i`` are ``choice_start[i] : choice_start[i + 1]``, each with its product action in
    ``choice_actions``; frontier nodes and the decided nodes (``q = -1``: rejecting, ``q = -2``:
    accepting) have none. Edge ``k`` goes from ``src[k]`` to ``dst[k]`` with probability
    ``prob[k]`` under choice ``choice[k]``
    (product action ``action[k]``, observation ``observation[k]``, -1 after an
    epsilon-action). ``frontier[i]`` marks nodes the budgets left unexpanded, ``accepting[i]``
    nodes whose automaton state is accepting. ``stopped_by`` names the budget that cut the
    exploration (None when it completed; ``"underflow"`` when only nodes whose successors
    floating point cannot compute were left, see the module docstring).

    The pattern of ``beliefs`` is each belief's *structural* support: a state stays in it with
    value 0 where its probability fell below the smallest normal double (``flushed_nodes``
    beliefs have such entries). ``merged_inexact`` counts the successors merged into a node
    whose belief is within the relative ``tolerance`` but not bitwise equal, and
    ``largest_merge_difference`` is their largest relative difference;
    ``underflow_frontier`` counts the frontier nodes left unexpanded because an observation
    of positive probability had a float probability of 0 there.
    """

    product: Product
    beliefs: sp.csr_array
    automaton_states: np.ndarray
    memories: tuple[Hashable, ...]
    depths: np.ndarray
    choice_start: np.ndarray
    choice_actions: np.ndarray
    src: np.ndarray
    dst: np.ndarray
    prob: np.ndarray
    action: np.ndarray
    observation: np.ndarray
    choice: np.ndarray
    frontier: np.ndarray
    accepting: np.ndarray
    tolerance: float
    nondeterministic: bool
    stopped_by: str | None
    seconds: float
    merged_inexact: int = 0
    largest_merge_difference: float = 0.0
    flushed_nodes: int = 0
    underflow_frontier: int = 0

    @property
    def n_nodes(self) -> int:
        return int(self.automaton_states.size)

    @property
    def n_edges(self) -> int:
        return int(self.src.size)

    @property
    def complete(self) -> bool:
        """Whether nothing was left unexplored (the bounds then coincide)."""
        return not bool(self.frontier.any())

    def belief(self, i: int) -> np.ndarray:
        """The belief of node ``i`` as a dense vector."""
        return np.asarray(self.beliefs[[int(i)]].toarray()).ravel()

    def to_finite_mdp(self, frontier: Literal["reject", "accept"] = "reject") -> FiniteMDP:
        """The explored graph as a :class:`~verification.mdp.FiniteMDP` on the same node numbers.

        Nodes without choices (frontier, decided nodes) get one self-loop; frontier nodes are
        rejecting (``"reject"``: a lower bound) or accepting (``"accept"``: an upper bound)
        sinks. ``choice_labels`` are product actions, -1 for the added self-loops.
        """
        if frontier not in ("reject", "accept"):
            raise VerificationError(f"frontier must be 'reject' or 'accept', got {frontier!r}")
        n = self.n_nodes
        own = np.diff(self.choice_start)
        rows_per_node = np.maximum(own, 1)
        row_start = np.concatenate([[0], np.cumsum(rows_per_node)]).astype(np.int64)
        # Row of each original choice, and of each added self-loop.
        choice_node = np.repeat(np.arange(n), own)
        choice_row = row_start[choice_node] + (np.arange(own.sum()) - self.choice_start[
            choice_node])
        loops = np.flatnonzero(own == 0)
        rows = np.concatenate([choice_row[self.choice], row_start[loops]])
        cols = np.concatenate([self.dst, loops])
        vals = np.concatenate([self.prob, np.ones(loops.size)])
        T = sp.csr_array((vals, (rows, cols)), shape=(int(row_start[-1]), n))
        T.sum_duplicates()
        labels = np.full(int(row_start[-1]), -1, dtype=np.int64)
        labels[choice_row] = self.choice_actions
        acc = self.accepting & ~self.frontier
        if frontier == "accept":
            acc = acc | self.frontier
        return FiniteMDP(T, row_start, acc, labels)

    def accepting_components(self, frontier: Literal["reject", "accept"] = "reject") -> np.ndarray:
        """Mask of the nodes in accepting bottom SCCs (a chain) or accepting maximal end
        components (an MDP) of :meth:`to_finite_mdp` -- the nodes a diagram highlights."""
        mdp = self.to_finite_mdp(frontier)
        mask = np.zeros(self.n_nodes, dtype=bool)
        for states in _components(mdp, self.nondeterministic):
            if mdp.accepting[states].any():
                mask[states] = True
        return mask

    def to_networkx(self) -> Any:
        """A :class:`networkx.MultiDiGraph`: node attributes ``q``, ``depth``, ``frontier``,
        ``accepting``, ``memory`` (text) and ``support`` (number of states in the structural
        support); one edge per (choice, observation) with ``prob``, ``action`` (name) and
        ``observation`` (name, or ``""`` after an epsilon-action)."""
        import networkx as nx

        model = self.product.model
        G = nx.MultiDiGraph()
        support = np.diff(self.beliefs.indptr)
        for i in range(self.n_nodes):
            G.add_node(
                i,
                q=int(self.automaton_states[i]),
                depth=int(self.depths[i]),
                frontier=bool(self.frontier[i]),
                accepting=bool(self.accepting[i]),
                memory="" if self.memories[i] is None else str(self.memories[i]),
                support=int(support[i]),
            )
        for k in range(self.n_edges):
            o = int(self.observation[k])
            G.add_edge(
                int(self.src[k]), int(self.dst[k]),
                prob=float(self.prob[k]),
                action=self.product.action_name(int(self.action[k])),
                observation=model.observations[o] if o >= 0 else "",
            )
        return G


def _components(mdp: FiniteMDP, nondeterministic: bool) -> list[np.ndarray]:
    if nondeterministic:
        return [s for s, _ in maximal_end_components(mdp)]
    P = sp.csr_array(mdp.transitions[mdp.row_start[:-1]], shape=(mdp.n_states,) * 2)
    return bottom_sccs(P)


#: The smallest normal double. Below it floating point has lost its relative precision: a
#: belief value that falls below it is set to 0 (the state stays in the structural support;
#: see the module docstring and :mod:`toolkit.belief`).
_TINY = TINY


#: The automaton state of the one node that stands for every product state whose automaton
#: state accepts every word (see :func:`automaton_verdicts`).
ACCEPT = -2


def automaton_verdicts(ldba: Any) -> tuple[frozenset[int], frozenset[int]]:
    """The LDBA states whose verdict does not depend on the rest of the word.

    ``universal``: the greatest set of accepting states all of whose letter edges stay in the
    set and whose guards cover every letter -- from there every run visits accepting states
    at every step, so the product state satisfies the condition with probability 1 whatever
    the belief (accepting states have no epsilon-edges, LDBA condition 2). ``dead``: the
    states with no path (letter edges with a satisfiable guard, or epsilon-edges) to an
    accepting state on a cycle -- no run from there is accepting. Exploration does not expand
    such nodes: they become the one accepting (:data:`ACCEPT`) or rejecting (:data:`SINK`)
    node, which is exact, and lets the lower bound grow before the whole graph is explored.
    Both are the LDBA's own cached analyses (:attr:`~automata.ldba.LDBA.universal_states`,
    :meth:`~automata.ldba.LDBA.dead_states`).
    """
    return ldba.universal_states, ldba.dead_states()


# -- belief keys ----------------------------------------------------------------------------------

#: The default merge tolerance: relative, a few units in the last place of a double. Rounding
#: noise of a few Bayes updates (different orders of the same observations) is merged; two
#: beliefs of a converging chain are kept apart until they differ by less than this.
DEFAULT_TOLERANCE = 1e-15

#: Width (relative) of the hash buckets of belief entries, or the tolerance if that is larger.
#: Much wider than the tolerance, so two beliefs within the tolerance rarely fall into
#: neighbouring buckets (that would only cost a node); beliefs that share a bucket but differ
#: by more than the tolerance are compared entry by entry and kept apart.
_BUCKET = 1e-12

#: The bucket code of a support entry whose value underflowed to 0.
_ZERO_CODE = np.iinfo(np.int64).min


def _belief_keys(B: np.ndarray, tolerance: float) -> list[bytes]:
    """One hashable key per row of ``B``: its support and the bucket of each positive entry."""
    rows, cols = np.nonzero(B)
    ptr = np.searchsorted(rows, np.arange(B.shape[0] + 1))
    return _sparse_keys(ptr, cols, B[rows, cols], tolerance)


def _sparse_keys(ptr: np.ndarray, cols: np.ndarray, vals: np.ndarray, tolerance: float
                 ) -> list[bytes]:
    """Keys of sparse beliefs: row ``j`` is ``cols/vals[ptr[j]:ptr[j + 1]]``, ``cols`` its
    structural support and ``vals`` the values there (0 where the double underflowed). The
    key holds the support and each entry's bucket (``tolerance > 0``) or its bits."""
    vals = np.ascontiguousarray(vals, dtype=float)
    data = np.empty((cols.size, 2), dtype=np.int64)
    data[:, 0] = cols
    if tolerance > 0:
        width = math.log1p(max(tolerance, _BUCKET))
        pos = vals > 0
        if pos.all():
            data[:, 1] = np.floor(np.log(vals) / width)
        else:
            codes = np.full(vals.size, _ZERO_CODE, dtype=np.int64)
            codes[pos] = np.floor(np.log(vals[pos]) / width).astype(np.int64)
            data[:, 1] = codes
    else:
        data[:, 1] = vals.view(np.int64)
    buf = data.tobytes()
    b = (np.asarray(ptr, dtype=np.int64) * 16).tolist()
    return [buf[s:e] for s, e in zip(b[:-1], b[1:], strict=True)]


def _difference(val_a: np.ndarray, val_b: np.ndarray) -> float:
    """The largest relative difference ``|a - b| / max(a, b)`` of two beliefs' values on the
    same support (0 where both are 0)."""
    diff = np.abs(val_a - val_b)
    if not diff.any():
        return 0.0
    big = np.maximum(val_a, val_b)
    return float((diff / np.where(big > 0, big, 1.0)).max())  # big = 0 only where diff = 0


# -- exploration ----------------------------------------------------------------------------------


def _check_budgets(tolerance: Any, max_nodes: Any, max_depth: Any, max_seconds: Any) -> tuple[
        float, int, int | None, float | None]:
    try:
        tol = float(tolerance)
    except (TypeError, ValueError):
        raise VerificationError(f"tolerance must be a number, got {tolerance!r}") from None
    if not (math.isfinite(tol) and 0 <= tol < 1):
        raise VerificationError(f"tolerance must be in [0, 1), got {tolerance!r}")
    if isinstance(max_nodes, bool) or not isinstance(max_nodes, (int, np.integer)) \
            or max_nodes < 1:
        raise VerificationError(f"max_nodes must be a positive integer, got {max_nodes!r}")
    if max_depth is not None and (isinstance(max_depth, bool) or not isinstance(
            max_depth, (int, np.integer)) or max_depth < 0):
        raise VerificationError(
            f"max_depth must be a non-negative integer or None, got {max_depth!r}")
    secs: float | None = None
    if max_seconds is not None:
        try:
            secs = float(max_seconds)
        except (TypeError, ValueError):
            raise VerificationError(
                f"max_seconds must be a positive number or None, got {max_seconds!r}") from None
        if not secs > 0:
            raise VerificationError(
                f"max_seconds must be a positive number or None, got {max_seconds!r}")
    return tol, int(max_nodes), None if max_depth is None else int(max_depth), secs


_Key = tuple[int, Hashable, bytes]


class _Store:
    """Nodes found so far: keys, sparse beliefs (structural support ``bidx``, values ``bval``,
    0 where the double underflowed), automaton states, memories, depths; the letters computed
    so far, and what merging did."""

    def __init__(self, tolerance: float, product: Product) -> None:
        self.tol = tolerance
        self.product = product
        self.n_states = product.model.n_states
        # Whether some proposition is decided from the support (then labels need the mask).
        self.support_rules = any(getattr(product.labeler, "support_rules", ()))
        self.index: dict[_Key, int] = {}
        self.collisions: dict[_Key, list[int]] = {}
        self.bidx: list[np.ndarray] = []
        self.bval: list[np.ndarray] = []
        self.q: list[int] = []
        self.mem: list[Hashable] = []
        self.depth: list[int] = []
        self.special: dict[int, int] = {}  # SINK / ACCEPT -> its node
        self.letters: dict[int, int] = {}  # node -> L(b), as far as computed
        self.merged = 0  # merges of beliefs that are not bitwise equal ...
        self.largest = 0.0  # ... and their largest relative difference
        self.lost: list[int] = []  # nodes left unexpanded: a successor underflowed

    def __len__(self) -> int:
        return len(self.q)

    def letter_of(self, idx: np.ndarray, val: np.ndarray) -> int:
        """``L(b)`` of a sparse belief, support propositions decided from ``idx``."""
        b = np.zeros((1, self.n_states))
        b[0, idx] = val
        mask = _mask(idx, self.n_states) if self.support_rules else None
        return int(self.product.letters(b, mask)[0])

    def letter(self, i: int) -> int:
        if i not in self.letters:
            self.letters[i] = self.letter_of(self.bidx[i], self.bval[i])
        return self.letters[i]

    def joins(self, val_a: np.ndarray, val_b: np.ndarray, letter_a: Callable[[], int],
              letter_b: Callable[[], int]) -> bool:
        """Whether a belief with values ``val_b`` is merged into one with values ``val_a`` on
        the same support (their keys are equal): bitwise equal values, or values within the
        relative tolerance and the same letter (a merge never changes a label). Merges of
        unequal values are counted."""
        if val_a.tobytes() == val_b.tobytes():  # the common case: the same belief
            return True
        d = _difference(val_a, val_b)
        if d == 0:
            return True
        if d > self.tol or letter_a() != letter_b():
            return False
        self.merged += 1
        self.largest = max(self.largest, d)
        return True

    def find(self, key: _Key, i: int, val: np.ndarray, own: Callable[[], int]) -> int:
        """The node of ``key`` (which holds the support; ``i = index[key]``) that the belief
        with values ``val`` and letter ``own()`` joins, or -2 if it joins none of them."""
        for j in (i, *self.collisions.get(key, ())):
            if self.joins(self.bval[j], val, functools.partial(self.letter, j), own):
                return j
        return -2

    def add(self, key: _Key, code: int, idx: np.ndarray, val: np.ndarray,
            q: int, mem: Hashable, depth: int) -> int:
        i = len(self.q)
        if code == -1:
            self.index[key] = i
        else:
            self.collisions.setdefault(key, []).append(i)
        self.bidx.append(np.array(idx, dtype=np.int64))  # copies: no views of batch arrays
        self.bval.append(np.array(val, dtype=float))
        self.q.append(q)
        self.mem.append(mem)
        self.depth.append(depth)
        return i

    def rows(self, ids: list[int]) -> tuple[tuple[np.ndarray, np.ndarray, np.ndarray],
                                            np.ndarray, np.ndarray | None]:
        """The beliefs of ``ids``: csr arrays ``(indptr, indices, data)`` whose pattern is
        the structural support, the same dense, and the support mask when some proposition
        is decided from the support (else None)."""
        idx = [self.bidx[i] for i in ids]
        ptr = np.zeros(len(ids) + 1, dtype=np.int64)
        np.cumsum([a.size for a in idx], out=ptr[1:])
        cols = np.concatenate(idx)
        vals = np.concatenate([self.bval[i] for i in ids])
        rr = np.repeat(np.arange(len(ids)), np.diff(ptr))
        B = np.zeros((len(ids), self.n_states))
        B[rr, cols] = vals
        mask = None
        if self.support_rules:
            mask = np.zeros((len(ids), self.n_states), dtype=bool)
            mask[rr, cols] = True
        return (ptr, cols, vals), B, mask

    def sparse(self, ids: list[int], n_states: int) -> sp.csr_array:
        """The beliefs of ``ids`` as rows of a csr array whose pattern is the structural
        support (explicit zeros where the value underflowed)."""
        idx = [self.bidx[i] for i in ids]
        ptr = np.zeros(len(ids) + 1, dtype=np.int64)
        np.cumsum([a.size for a in idx], out=ptr[1:])
        return sp.csr_array((np.concatenate([self.bval[i] for i in ids]), np.concatenate(idx),
                             ptr), shape=(len(ids), n_states))


def _mask(idx: np.ndarray, n_states: int) -> np.ndarray:
    m = np.zeros((1, n_states), dtype=bool)
    m[0, idx] = True
    return m


def _policy_actions(controller: Controller, B: np.ndarray, Q: np.ndarray,
                    mems: list[Hashable]) -> np.ndarray:
    """The controller's product action at each node; user errors become PolicyError."""
    product = controller.product
    A = product.n_model_actions
    try:
        if controller.vectorised:
            acts = np.asarray(controller.act_batch(B, Q), dtype=np.int64).reshape(-1)
            if acts.shape != (B.shape[0],):
                raise PolicyError(f"the policy's batch form returned {acts.shape[0]} actions "
                                  f"for {B.shape[0]} beliefs")
            bad = (acts < 0) | (acts >= A)
            if bad.any():
                raise PolicyError(f"the policy chose action {int(acts[bad][0])}, but the model "
                                  f"has actions 0..{A - 1}: a policy for another model?")
            return acts
        return controller.act_batch_memory(B, Q, mems)
    except IltlError:
        raise
    except Exception as e:
        raise PolicyError(
            f"the policy failed on a belief over this model's {product.model.n_states} states "
            f"({type(e).__name__}: {e}); is it a policy for another model?") from e


@dataclasses.dataclass
class _Context:
    """What one exploration works with, and the choices and edges it has made so far."""

    product: Product
    controller: Controller | None
    store: _Store
    qmap: np.ndarray  # automaton state -> itself, or SINK / ACCEPT when decided
    actions: tuple[BayesAction, ...]
    dense_T: bool
    done: list[int] = dataclasses.field(default_factory=list)
    choice_node: list[int] = dataclasses.field(default_factory=list)
    choice_act: list[int] = dataclasses.field(default_factory=list)
    e_choice: list[int] = dataclasses.field(default_factory=list)
    e_dst: list[int] = dataclasses.field(default_factory=list)
    e_prob: list[np.ndarray] = dataclasses.field(default_factory=list)
    e_obs: list[np.ndarray] = dataclasses.field(default_factory=list)

    def __post_init__(self) -> None:
        self.n_actions = self.product.model.n_actions
        ctl = self.controller
        self.by_verifier = ctl is None or ctl.epsilon_by_verifier
        #: The controller's memory update, or None when it has no memory.
        self.next_memory = ctl.next_memory if ctl is not None and ctl.has_memory else None


# -- exploration orders ---------------------------------------------------------------------------

#: The exploration orders (:func:`explore`'s ``order``): ``"breadth"`` expands the pending nodes
#: first found first; ``"probability"`` the pending nodes most likely to be reached first.
ORDERS = ("breadth", "probability")

#: The default exploration order.
DEFAULT_ORDER = "probability"


def _check_order(order: Any) -> str:
    if not isinstance(order, str) or order not in ORDERS:
        raise VerificationError(f"order must be one of {', '.join(map(repr, ORDERS))}, got "
                                f"{order!r}")
    return order


class _Pending(Protocol):
    """The nodes waiting to be expanded, in the order of an exploration. ``passed_over``
    counts the nodes left unexpanded (frontier) because they are at ``max_depth``."""

    passed_over: int

    def __len__(self) -> int: ...

    def take(self) -> list[int]:
        """The next batch: at most ``_BATCH`` nodes, passing over those at ``max_depth``."""

    def put_back(self, nodes: list[int]) -> None:
        """Taken nodes that were not expanded after all."""

    def expanded(self, i: int, created: list[int], dst: list[int], start: int,
                 plan: list[_Plan]) -> None:
        """Node ``i`` was expanded: its new nodes are ``created`` and its edges are
        ``dst[start:]``, choice by choice as in ``plan``."""


class _BreadthFirst:
    """Breadth-first: a FIFO of the nodes in the order they were found. A node's depth is the
    length of the path that found it, which is then the shortest one."""

    def __init__(self, store: _Store, max_depth: int | None, root: bool) -> None:
        self.store, self.max_depth = store, max_depth
        self.queue: deque[int] = deque([0] if root else [])
        self.passed_over = 0

    def __len__(self) -> int:
        return len(self.queue)

    def take(self) -> list[int]:
        queue, depth, max_depth = self.queue, self.store.depth, self.max_depth
        batch: list[int] = []
        while queue and len(batch) < _BATCH:
            if max_depth is not None and depth[queue[0]] >= max_depth:
                queue.popleft()  # stays unexpanded: a frontier node
                self.passed_over += 1
                continue
            batch.append(queue.popleft())
        return batch

    def put_back(self, nodes: list[int]) -> None:
        self.queue.extendleft(reversed(nodes))

    def expanded(self, i: int, created: list[int], dst: list[int], start: int,
                 plan: list[_Plan]) -> None:
        q = self.store.q
        self.queue.extend(n for n in created if q[n] >= 0)


# States of a node in a most-probable-first exploration.
_QUEUED, _TAKEN, _EXPANDED, _TOO_DEEP, _DECIDED = range(5)


class _MostProbableFirst:
    """Most probable first: a heap of the pending nodes by their reach probability.

    A node's reach is the probability of the paths found so far from the root to it: the sum,
    over its parents expanded so far, of the parent's reach (when it was expanded) times the
    probability of the step, :func:`_step_probabilities` (a node with several choices, in an
    MDP, gives each an equal share). Probability that reaches a node after its expansion is
    not passed on. Kept as logarithms, so that deep paths do not underflow; ties go to the
    node found first. A node's depth is its shortest path found so far: a shorter path to an
    expanded node shortens its descendants', and one to a node passed over at ``max_depth``
    queues it again, so ``max_depth`` means what it means breadth-first."""

    def __init__(self, store: _Store, max_depth: int | None, root: bool) -> None:
        self.store, self.max_depth = store, max_depth
        self.log_reach = [0.0]
        self.state = bytearray([_QUEUED if root else _DECIDED])
        self.heap: list[tuple[float, int]] = [(-0.0, 0)] if root else []
        self.queued = int(root)
        self.passed_over = 0
        self.dst: list[int] = []  # the exploration's edge targets ...
        self.spans: dict[int, tuple[int, int]] = {}  # ... and those of each expanded node

    def __len__(self) -> int:
        return self.queued

    def take(self) -> list[int]:
        heap, state, log_reach = self.heap, self.state, self.log_reach
        depth, max_depth = self.store.depth, self.max_depth
        batch: list[int] = []
        while heap and len(batch) < _BATCH:
            key, i = heapq.heappop(heap)
            if state[i] != _QUEUED or -key != log_reach[i]:
                continue  # taken already, or found again with a larger probability
            self.queued -= 1
            if max_depth is not None and depth[i] >= max_depth:
                state[i] = _TOO_DEEP  # unexpanded unless a shorter path turns up
                self.passed_over += 1
                continue
            state[i] = _TAKEN
            batch.append(i)
        return batch

    def put_back(self, nodes: list[int]) -> None:
        for i in nodes:
            self.state[i] = _QUEUED
            self.queued += 1
            heapq.heappush(self.heap, (-self.log_reach[i], i))

    def expanded(self, i: int, created: list[int], dst: list[int], start: int,
                 plan: list[_Plan]) -> None:
        store, state, log_reach, heap = self.store, self.state, self.log_reach, self.heap
        first_new = len(log_reach)
        log_reach.extend([-math.inf] * len(created))
        q = store.q
        for n in created:
            live = q[n] >= 0
            state.append(_QUEUED if live else _DECIDED)
            self.queued += live
        state[i] = _EXPANDED
        self.dst = dst
        self.spans[i] = (start, len(dst))
        here, d, depth = log_reach[i], store.depth[i] + 1, store.depth
        for t, p in _step_probabilities(dst, start, plan).items():
            if depth[t] > d:
                self._shorter(t, d)
            if state[t] == _QUEUED or state[t] == _TOO_DEEP:
                old = log_reach[t]
                r = _log_add(old, here + math.log(p)) if p > 0 else old
                if r > old or t >= first_new:
                    log_reach[t] = r
                    if state[t] == _QUEUED:
                        heapq.heappush(heap, (-r, t))

    def _shorter(self, t: int, d: int) -> None:
        """A path of length ``d`` to node ``t`` was found: lower the depths it and the
        expanded nodes below it get from it, and queue the nodes passed over at ``max_depth``
        that are no longer that deep."""
        depth, state = self.store.depth, self.state
        todo = deque([(t, d)])
        while todo:
            n, dn = todo.popleft()
            if depth[n] <= dn:
                continue
            depth[n] = dn
            if state[n] == _EXPANDED:
                lo, hi = self.spans[n]
                todo.extend((m, dn + 1) for m in self.dst[lo:hi])
            elif state[n] == _TOO_DEEP and self.max_depth is not None and dn < self.max_depth:
                state[n] = _QUEUED
                self.queued += 1
                self.passed_over -= 1
                heapq.heappush(self.heap, (-self.log_reach[n], n))


def _step_probabilities(dst: list[int], start: int, plan: list[_Plan]) -> dict[int, float]:
    """For each successor node of an expansion (edges ``dst[start:]``, choice by choice as in
    ``plan``), the probability of going there in one step when the node takes one of its
    choices uniformly at random (a chain node has one choice: the policy's)."""
    out: dict[int, float] = {}
    k = start
    share = 1.0 / len(plan)
    for _, probs, tg, _ in plan:
        for t, p in zip(dst[k:k + len(tg)], probs.tolist(), strict=True):
            out[t] = out.get(t, 0.0) + share * p
        k += len(tg)
    return out


def _log_add(a: float, b: float) -> float:
    """``log(exp(a) + exp(b))``, without leaving the double range."""
    if a < b:
        a, b = b, a
    if b == -math.inf:
        return a
    return a + math.log1p(math.exp(b - a))


def _explore(
    product: Product,
    controller: Controller | None,
    *,
    tolerance: float,
    max_nodes: int,
    max_depth: int | None,
    max_seconds: float | None,
    progress: ProgressArg,
    order: str,
) -> BeliefGraph:
    t0 = time.perf_counter()
    tol, max_nodes, max_depth, max_seconds = _check_budgets(tolerance, max_nodes, max_depth,
                                                            max_seconds)
    order = _check_order(order)
    report = progress_reporter(progress)
    model = product.model
    # Automaton states whose verdict does not depend on the word: their nodes are decided.
    universal, dead = automaton_verdicts(product.ldba)
    qmap = np.arange(product.ldba.n_states + 1, dtype=np.int64)
    qmap[-1] = SINK
    qmap[sorted(dead)] = SINK
    qmap[sorted(universal)] = ACCEPT
    ctx = _Context(product, controller, _Store(tol, product), qmap,
                   bayes_actions(model),
                   not any(sp.issparse(t) for t in model.T))
    store = ctx.store
    p0 = np.asarray(product.initial_belief, dtype=float)
    q0m = int(qmap[int(product.initial_state)])
    m0 = controller.memory0 if controller is not None else None
    store.add((q0m, m0, _belief_keys(p0[None, :], tol)[0]), -1, np.flatnonzero(p0), p0[p0 > 0],
              q0m, m0, 0)
    if q0m < 0:
        store.special[q0m] = 0
    pending: _Pending = (_BreadthFirst if order == "breadth" else _MostProbableFirst)(
        store, max_depth, q0m >= 0)
    stopped: str | None = None
    depth_seen = 0
    while pending:
        if max_seconds is not None and time.perf_counter() - t0 > max_seconds:
            stopped = "max_seconds"
            break
        batch = pending.take()
        if not batch:
            break
        depth_seen = max(depth_seen, max(store.depth[i] for i in batch))
        full = _expand_batch(ctx, batch, pending, max_nodes)
        report(ExplorationProgress(len(store), len(ctx.done), len(pending), depth_seen,
                                   time.perf_counter() - t0), False)
        if full:
            stopped = "max_nodes"
            break
    if stopped is None and pending.passed_over:
        stopped = "max_depth"
    return _assemble(ctx, stopped, depth_seen, t0, report)


def _expand_batch(ctx: _Context, batch: list[int], pending: _Pending, max_nodes: int) -> bool:
    """Expand the nodes of ``batch`` (one vectorised Bayes update per action); True when the
    node budget stopped it (the rest of the batch goes back to ``pending``)."""
    store, product = ctx.store, ctx.product
    A = ctx.n_actions
    rows_b, B, mask = store.rows(batch)
    Q = np.array([store.q[i] for i in batch], dtype=np.int64)
    mems = [store.mem[i] for i in batch]
    # delta(q, L(b)): the label of the belief being left, support propositions decided from
    # the structural support; decided states mapped.
    letters = product.letters(B, mask)
    store.letters.update(zip(batch, letters.tolist(), strict=True))
    q_next = ctx.qmap[product.ldba.step_batch(Q, letters)].tolist()
    if ctx.controller is None:
        acts_per = [list(range(A)) + list(product.epsilon_actions_at(q)) for q in Q.tolist()]
    else:
        pol = _policy_actions(ctx.controller, B, Q, mems).tolist()
        acts_per = [[a] + (list(product.epsilon_actions_at(q)) if ctx.by_verifier and a < A
                           else []) for a, q in zip(pol, Q.tolist(), strict=True)]
    upd = {a: _bayes_batch(rows_b, B if ctx.dense_T else None, rows, ctx.actions[a], store.tol)
           for a in range(A) if (rows := [r for r, acts in enumerate(acts_per) if a in acts])}
    lost = frozenset().union(*(u.lost for u in upd.values()))
    letters_of = _SuccessorLetters(store, upd)
    for r, i in enumerate(batch):
        if lost and r in lost:  # rows are in an update only with its action: r is lost here
            store.lost.append(i)  # a successor cannot be computed: stays frontier
            continue
        saved = store.merged, store.largest
        plan, cand = _plan_node(ctx, upd, letters_of, r, i, q_next[r], mems[r], acts_per[r])
        if len(store) + len(cand) > max_nodes:
            store.merged, store.largest = saved
            pending.put_back(batch[r:])  # unexpanded: frontier
            return True
        _commit(ctx, pending, letters_of, i, plan, cand)
    return False


class _SuccessorLetters:
    """The letters of the successors in a batch's updates, computed per action when a merge
    check first needs one (one vectorised labelling of all of that action's successors).
    A successor's letter source is ``(a, j)`` (successor ``j`` of action ``a``'s update) or
    ``(-1, i)`` (the belief of node ``i``, after an epsilon-action)."""

    def __init__(self, store: _Store, upd: dict[int, _Updates]) -> None:
        self.store, self.upd = store, upd
        self.done: dict[int, np.ndarray] = {}

    def get(self, src: tuple[int, int]) -> int:
        a, j = src
        if a < 0:
            return self.store.letter(j)
        if a not in self.done:
            self.done[a] = _update_letters(self.store, self.upd[a])
        return int(self.done[a][j])

    def known(self, src: tuple[int, int]) -> int | None:
        a, j = src
        if a < 0:
            return self.store.letter(j)
        got = self.done.get(a)
        return None if got is None else int(got[j])


def _update_letters(store: _Store, u: _Updates) -> np.ndarray:
    """``L(b)`` of every successor of an update, support propositions from the support; in
    chunks of at most about 4 million dense entries."""
    S = store.n_states
    n = len(u.ptr) - 1
    out = np.zeros(n, dtype=np.int64)
    step = max(1, (1 << 22) // S)
    for lo in range(0, n, step):
        hi = min(n, lo + step)
        a, b = u.ptr[lo], u.ptr[hi]
        rows = np.repeat(np.arange(hi - lo), np.diff(u.ptr[lo:hi + 1]))
        B = np.zeros((hi - lo, S))
        B[rows, u.cols[a:b]] = u.vals[a:b]
        mask = None
        if store.support_rules:
            mask = np.zeros((hi - lo, S), dtype=bool)
            mask[rows, u.cols[a:b]] = True
        out[lo:hi] = store.product.letters(B, mask)
    return out


# A new node an expansion would create: key, index code, support, values, automaton state,
# memory, and where its letter comes from (see _SuccessorLetters).
_Candidate = tuple[_Key, int, np.ndarray, np.ndarray, int, Hashable, tuple[int, int]]
_Plan = tuple[int, np.ndarray, list[int], np.ndarray]


def _plan_node(ctx: _Context, upd: dict[int, _Updates], letters_of: _SuccessorLetters, r: int,
               i: int, qn: int, m: Hashable, acts: list[int]
               ) -> tuple[list[_Plan], list[_Candidate]]:
    """The choices of node ``i`` (batch row ``r``): per action its successor probabilities,
    targets (see :func:`_target`) and observations, and the new nodes it would create."""
    store = ctx.store
    A = ctx.n_actions
    nxt = ctx.next_memory
    index = store.index
    cand: list[_Candidate] = []
    new_here: dict[_Key, int] = {}
    plan: list[_Plan] = []
    for a in acts:
        if a < A:
            u = upd[a]
            lo, hi = u.where[r]
            ptr, cols, vals, keys = u.ptr_list, u.cols, u.vals, u.keys
            tg = []
            for j in range(lo, hi):
                key = (qn, m if nxt is None else nxt(m, a, u.obs_list[j]), keys[j])
                bi, bv = cols[ptr[j]:ptr[j + 1]], vals[ptr[j]:ptr[j + 1]]
                if qn >= 0 and key not in index and key not in new_here:  # a new node
                    new_here[key] = len(cand)
                    cand.append((key, -1, bi, bv, qn, key[1], (a, j)))
                    tg.append(-len(cand))
                else:
                    tg.append(_target(store, letters_of, cand, new_here, key, bi, bv, qn,
                                      (a, j)))
            plan.append((a, u.probs[lo:hi], tg, u.obs[lo:hi]))
        else:
            t = int(ctx.qmap[ctx.product.epsilon_actions[a - A][1]])
            m2 = nxt(m, a, -1) if nxt is not None else m
            bi, bv = store.bidx[i], store.bval[i]
            key = (t, m2, _sparse_keys(np.array([0, bi.size]), bi, bv, store.tol)[0])
            # The belief stays, so does its letter.
            plan.append((a, np.ones(1), [_target(store, letters_of, cand, new_here, key, bi, bv,
                                                 t, (-1, i))], np.array([-1], dtype=np.int64)))
    return plan, cand


def _commit(ctx: _Context, pending: _Pending, letters_of: _SuccessorLetters, i: int,
            plan: list[_Plan], cand: list[_Candidate]) -> None:
    """Create the new nodes of node ``i``'s expansion, record its choices and edges, and tell
    ``pending`` (the new nodes to expand, and the edges, for its order)."""
    store = ctx.store
    d = store.depth[i] + 1
    created = []
    for key, code, bi, bv, qq, mm, src in cand:
        nid = store.add(key, code, bi, bv, qq, mm, d)
        if qq < 0:
            store.special[qq] = nid
        elif src[0] < 0 or letters_of.done:  # else no successor letter is known yet
            letter = letters_of.known(src)
            if letter is not None:
                store.letters[nid] = letter
        created.append(nid)
    ctx.done.append(i)
    nodes, acts, dst, choice = ctx.choice_node, ctx.choice_act, ctx.e_dst, ctx.e_choice
    start = len(dst)
    for a, probs, tg, obs in plan:
        c = len(nodes)
        nodes.append(i)
        acts.append(a)
        dst.extend([t if t >= 0 else created[-1 - t] for t in tg])
        choice.extend([c] * len(tg))
        ctx.e_prob.append(probs)
        ctx.e_obs.append(obs)
    pending.expanded(i, created, dst, start, plan)


def _assemble(ctx: _Context, stopped: str | None, depth_seen: int, t0: float,
              report: Callable[[ExplorationProgress, bool], None]) -> BeliefGraph:
    """The :class:`BeliefGraph` of a finished exploration."""
    store, product = ctx.store, ctx.product
    n, S = len(store), product.model.n_states
    expanded = np.zeros(n, dtype=bool)
    expanded[ctx.done] = True
    qs = np.array(store.q, dtype=np.int64)
    frontier = ~expanded & (qs >= 0)
    if not frontier.any():
        stopped = None
    elif stopped is None:
        stopped = "underflow"  # only nodes whose successors floating point cannot compute
    # Choices grouped by node, in the order they were made (a batch's expansions interleave,
    # and most probable first expands nodes out of id order, so sort stably by node).
    cn = np.array(ctx.choice_node, dtype=np.int64)
    order = np.argsort(cn, kind="stable")
    remap = np.empty_like(order)
    remap[order] = np.arange(order.size)
    counts = np.bincount(cn, minlength=n)
    choice_start = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    choice_actions = np.array(ctx.choice_act, dtype=np.int64)[order]
    ch = remap[np.array(ctx.e_choice, dtype=np.int64)]
    dst = np.array(ctx.e_dst, dtype=np.int64)
    prob = np.concatenate(ctx.e_prob).astype(float) if ctx.e_prob else np.zeros(0)
    obs = (np.concatenate(ctx.e_obs).astype(np.int64) if ctx.e_obs
           else np.zeros(0, dtype=np.int64))
    eorder = np.argsort(ch, kind="stable")
    ch, dst, prob, obs = ch[eorder], dst[eorder], prob[eorder], obs[eorder]
    src = np.repeat(np.arange(n), counts)[ch]
    beliefs = store.sparse(list(range(n)), S)
    flushed = np.zeros(n, dtype=bool)
    flushed[np.repeat(np.arange(n), np.diff(beliefs.indptr))[beliefs.data == 0]] = True
    seconds = time.perf_counter() - t0
    report(ExplorationProgress(n, len(ctx.done), int(frontier.sum()), depth_seen, seconds),
           True)
    return BeliefGraph(
        product=product, beliefs=beliefs, automaton_states=qs, memories=tuple(store.mem),
        depths=np.array(store.depth, dtype=np.int64), choice_start=choice_start,
        choice_actions=choice_actions, src=src, dst=dst, prob=prob, action=choice_actions[ch],
        observation=obs, choice=ch, frontier=frontier,
        accepting=(np.asarray(product.is_accepting(np.maximum(qs, 0)), dtype=bool).reshape(n)
                   & (qs >= 0)) | (qs == ACCEPT),
        tolerance=store.tol, nondeterministic=bool((counts > 1).any()), stopped_by=stopped,
        seconds=seconds, merged_inexact=store.merged,
        largest_merge_difference=store.largest, flushed_nodes=int(flushed.sum()),
        underflow_frontier=int(frontier[store.lost].sum()) if store.lost else 0,
    )


def _target(store: _Store, letters_of: _SuccessorLetters, cand: list[_Candidate],
            new_here: dict[_Key, int], key: _Key, bi: np.ndarray, bv: np.ndarray, q: int,
            src: tuple[int, int]) -> int:
    """The node a successor goes to: an id ``>= 0``, or ``-(1 + k)`` for new candidate ``k``
    (created only if the whole expansion fits the node budget). ``src`` says where the
    successor's letter comes from (for merge checks, see :class:`_SuccessorLetters`)."""
    if q < 0:  # SINK or ACCEPT: one node each, whatever the belief
        if q in store.special:
            return store.special[q]
        skey: _Key = (q, None, b"")
        if skey in new_here:
            return -1 - new_here[skey]
        new_here[skey] = len(cand)
        cand.append((skey, -1, bi, bv, q, None, src))
        return -len(cand)
    node = store.index.get(key, -1)
    if node >= 0:
        if store.tol == 0:
            return node
        node = store.find(key, node, bv, functools.partial(letters_of.get, src))
        if node >= 0:
            return node
    k = new_here.get(key, -1)
    if k >= 0 and (store.tol == 0 or store.joins(
            cand[k][3], bv, functools.partial(letters_of.get, cand[k][6]),
            functools.partial(letters_of.get, src))):
        return -1 - k
    if k < 0:
        new_here[key] = len(cand)
    # A second belief with a taken key but not joined to it becomes a collision entry.
    cand.append((key, node if k < 0 else -2, bi, bv, q, key[1], src))
    return -len(cand)


class _Updates(NamedTuple):
    """The Bayes successors of some beliefs under one action (:func:`_bayes_batch`): those of
    :func:`toolkit.belief.sparse_successors`, with their merge keys, ``where[row] = (start,
    end)`` per batch row, probabilities normalised per belief (as
    :meth:`toolkit.product.Product.successors` gives them) and the ``lost`` rows."""

    ptr: np.ndarray
    cols: np.ndarray
    vals: np.ndarray
    keys: list[bytes]
    where: dict[int, tuple[int, int]]
    probs: np.ndarray
    obs: np.ndarray
    lost: frozenset[int]
    ptr_list: list[int]  # ptr and obs as Python ints, for the per-successor loop
    obs_list: list[int]


def _bayes(B: Any, rows: list[int], T: Any, Z: np.ndarray, tol: float) -> tuple[
        np.ndarray, np.ndarray, np.ndarray, list[bytes], dict[int, tuple[int, int]], np.ndarray,
        np.ndarray]:
    """Bayes updates of the beliefs ``B[rows]`` (dense or csr; the support is the pattern)
    under one action, all observations at once: ``(ptr, cols, vals, keys, where, probs,
    obs)`` of :func:`_bayes_batch`."""
    dense = None if sp.issparse(B) else np.asarray(B, dtype=float)
    u = _bayes_batch(B if sp.issparse(B) else sp.csr_array(B), dense, rows, BayesAction(T, Z),
                     tol)
    return u.ptr, u.cols, u.vals, u.keys, u.where, u.probs, u.obs


def _bayes_batch(Bs: Any, B: np.ndarray | None, rows: list[int], act: BayesAction,
                 tol: float) -> _Updates:
    """Bayes updates of the beliefs ``Bs[rows]`` under one action, all observations at once
    (paper, eq. "belief update"): :func:`toolkit.belief.sparse_successors`, which tracks the
    structural supports and flushes values below the double range (module docstring).
    ``Bs`` holds the beliefs with their structural support as pattern (a csr array or its
    ``(indptr, indices, data)``); ``B`` is the same dense, for a dense model, or None."""
    u = sparse_successors(Bs, act, rows, dense=B)
    starts = u.start.tolist()
    where = {r: (starts[k], starts[k + 1]) for k, r in enumerate(rows)}
    return _Updates(u.ptr, u.cols, u.vals, _sparse_keys(u.ptr, u.cols, u.vals, tol), where,
                    u.normalised(), u.observations, frozenset(u.lost.tolist()),
                    u.ptr.tolist(), u.observations.tolist())


# -- public API -----------------------------------------------------------------------------------


def explore(
    product: Product,
    controller: Controller,
    *,
    tolerance: float = DEFAULT_TOLERANCE,
    max_nodes: int = 100_000,
    max_depth: int | None = None,
    max_seconds: float | None = None,
    progress: ProgressArg = None,
    order: str = DEFAULT_ORDER,
) -> BeliefGraph:
    """Explore the ``(b, q, memory)`` graph that ``controller`` reaches from ``(p0, q0)``.

    Exact Bayes updates and edge probabilities ``P(o | b, a)``; beliefs are merged only
    within the relative ``tolerance`` (module docstring). Budgets: at most ``max_nodes``
    nodes (an expansion that would exceed it is not made), nodes at depth ``max_depth`` (the
    shortest path from the root) are not expanded, and no new batch of expansions starts
    after ``max_seconds``. Unexpanded nodes form the frontier. Where
    ``controller.epsilon_by_verifier`` holds, every node also gets one choice per
    epsilon-edge at its automaton state (the graph is then an MDP).

    ``order`` (:data:`ORDERS`) decides which pending nodes are expanded next, in batches of
    ``_BATCH``: ``"probability"`` (the default) those with the largest probability of the
    paths found to them (an MDP node's choices share equally), ``"breadth"`` those found
    first. The bounds are sound in either order; on a budget, most probable first leaves
    less probability on the frontier where the graph is wide
    (``docs/exact-verification.md``, section "Exploration order").
    """
    if not isinstance(product, Product):
        raise VerificationError(f"expected a Product (toolkit.product.product), got "
                                f"{type(product).__name__}")
    if not isinstance(controller, Controller):
        raise VerificationError(f"expected a Controller (toolkit.policy.as_controller), got "
                                f"{type(controller).__name__}")
    if controller.product is not product:
        raise PolicyError("this controller was built for another product")
    return _explore(product, controller, tolerance=tolerance, max_nodes=max_nodes,
                    max_depth=max_depth, max_seconds=max_seconds, progress=progress, order=order)


def explore_all_actions(
    product: Product,
    *,
    tolerance: float = DEFAULT_TOLERANCE,
    max_nodes: int = 100_000,
    max_depth: int | None = None,
    max_seconds: float | None = None,
    progress: ProgressArg = None,
    order: str = DEFAULT_ORDER,
) -> BeliefGraph:
    """Explore the product belief MDP itself: every model action and every enabled
    epsilon-action at every node (same budgets, merging and ``order`` as :func:`explore`)."""
    if not isinstance(product, Product):
        raise VerificationError(f"expected a Product (toolkit.product.product), got "
                                f"{type(product).__name__}")
    return _explore(product, None, tolerance=tolerance, max_nodes=max_nodes,
                    max_depth=max_depth, max_seconds=max_seconds, progress=progress, order=order)


class GraphBounds(NamedTuple):
    """Sound bounds on the satisfaction probability from the initial node of a graph."""

    lower: float
    upper: float
    components: int  # bottom SCCs (chain) or maximal end components (MDP), frontier excluded
    accepting_components: int
    accepting_nodes: int  # nodes in accepting components


def graph_bounds(graph: BeliefGraph) -> GraphBounds:
    """``P(G F accepting)`` from node 0 with the frontier rejecting (lower) and accepting
    (upper): chain analysis (:func:`~verification.mdp.chain_buchi_probability`) when every
    node has at most one choice, :func:`~verification.mdp.max_buchi` otherwise."""
    values = []
    for side in ("reject", "accept"):
        mdp = graph.to_finite_mdp(side)
        if graph.nondeterministic:
            v, _ = max_buchi(mdp)
        else:
            P = sp.csr_array(mdp.transitions[mdp.row_start[:-1]], shape=(mdp.n_states,) * 2)
            v = chain_buchi_probability(P, mdp.accepting)
        values.append(float(v[0]))
    mdp = graph.to_finite_mdp("reject")
    comps = [c for c in _components(mdp, graph.nondeterministic)
             if not (c.size == 1 and graph.frontier[c[0]])]
    acc = [c for c in comps if mdp.accepting[c].any()]
    lower, upper = values
    return GraphBounds(lower, max(upper, lower), len(comps), len(acc),
                       int(sum(c.size for c in acc)))


def verify_exact(
    product: Product,
    policy: Any,
    *,
    epsilon: Any = "optimal",
    tolerance: float = DEFAULT_TOLERANCE,
    max_nodes: int = 100_000,
    max_depth: int | None = None,
    max_seconds: float | None = None,
    compare_max: bool = True,
    progress: ProgressArg = None,
    on_graph: Callable[[BeliefGraph], None] | None = None,
    order: str = DEFAULT_ORDER,
) -> VerificationResult:
    """Exact satisfaction probability of ``policy`` on ``product``, with sound bounds.

    ``policy`` is anything :func:`toolkit.policy.as_controller` accepts (``epsilon`` is its
    epsilon rule). The explored graph (:func:`explore`) is solved with the frontier rejecting
    and accepting: ``lower`` and ``upper``; ``value`` is ``lower``, which is the exact value
    of the explored graph when the frontier is empty (a note says when it is not). Notes
    also say when beliefs that are not bitwise equal were merged (the bounds are those of
    the merged graph), when underflow left nodes unexpanded, and when beliefs have support
    entries below the double range (module docstring). With
    ``compare_max``, the product belief MDP is explored with every action under the same
    budgets (:func:`explore_all_actions`) and the bounds on the best satisfaction
    probability of any policy on it go into ``details["max_over_policies"]``. ``on_graph``,
    if given, is called with the policy's explored graph (to export it without exploring
    twice). ``order`` is the exploration order of both explorations (:func:`explore`), and
    goes into ``parameters["order"]``.

    Examples
    --------
    A 3 x 3 grid whose cells are landmarks (beliefs are point masses), the hazard in the
    middle and an absorbing goal in the corner; a policy that goes east, then north:

    >>> import numpy as np
    >>> from automata import translate
    >>> from toolkit.domains import exact_landmark_gridworld
    >>> from toolkit.product import product
    >>> m = exact_landmark_gridworld(3, 3, hazard=((1, 1),), goal=((2, 2),), absorbing=((2, 2),))
    >>> P = product(m, translate("G (P(hazard) < 0.5) & F (P(goal) > 0.5)"))
    >>> east, north = m.action_index("east"), m.action_index("north")
    >>> def edge(b):
    ...     return east if int(np.argmax(b)) % 3 < 2 else north
    >>> r = verify_exact(P, edge)
    >>> round(r.lower, 6), round(r.upper, 6), r.nodes   # complete: the bounds meet
    (0.885462, 0.885462, 11)
    >>> [round(x, 6) for x in r.details["max_over_policies"]]   # the best any policy can do
    [0.930477, 0.930477]
    """
    t0 = time.perf_counter()
    _check_budgets(tolerance, max_nodes, max_depth, max_seconds)
    _check_order(order)
    if not isinstance(product, Product):
        raise VerificationError(f"expected a Product (toolkit.product.product), got "
                                f"{type(product).__name__}")
    controller = as_controller(policy, product, epsilon=epsilon)
    budgets = dict(tolerance=tolerance, max_nodes=max_nodes, max_depth=max_depth,
                   max_seconds=max_seconds, order=order)
    graph = explore(product, controller, progress=progress, **budgets)  # type: ignore[arg-type]
    if on_graph is not None:
        on_graph(graph)
    bounds = graph_bounds(graph)
    details = _details(graph, bounds)
    notes = _graph_notes(graph)
    if compare_max:
        full = explore_all_actions(product, progress=progress, **budgets)  # type: ignore[arg-type]
        mb = graph_bounds(full)
        details["max_over_policies"] = [mb.lower, mb.upper]
        details["max_over_policies_nodes"] = full.n_nodes
        if not full.complete:
            notes.append(f"the all-actions exploration stopped at {full.stopped_by}: "
                         "max_over_policies is an interval")
    parameters = {
        "tolerance": graph.tolerance,
        "max_nodes": max_nodes,
        "max_depth": max_depth,
        "max_seconds": max_seconds,
        "order": order,
        "epsilon": _epsilon_parameter(epsilon, controller),
        "policy": controller.description,
    }
    return VerificationResult(
        method="exact",
        value=bounds.lower,
        lower=bounds.lower,
        upper=bounds.upper,
        confidence=1.0,
        seconds=time.perf_counter() - t0,
        nodes=graph.n_nodes,
        parameters=parameters,
        details=details,
        notes=tuple(notes),
    )


def _details(graph: BeliefGraph, bounds: GraphBounds) -> dict[str, Any]:
    """The ``details`` of a result about the policy's explored graph."""
    kind = "mecs" if graph.nondeterministic else "bsccs"
    return {
        "graph": "mdp (epsilon-moves resolved by the verifier)" if graph.nondeterministic
        else "chain",
        "edges": graph.n_edges,
        "frontier": int(graph.frontier.sum()),
        "depth": int(graph.depths.max(initial=0)),
        "stopped_by": graph.stopped_by,
        kind: bounds.components,
        f"accepting_{kind}": bounds.accepting_components,
        "accepting_component_nodes": bounds.accepting_nodes,
        "merged_inexact": graph.merged_inexact,
        "largest_merge_difference": graph.largest_merge_difference,
        "flushed_nodes": graph.flushed_nodes,
        "underflow_frontier": graph.underflow_frontier,
    }


def _epsilon_parameter(epsilon: Any, controller: Controller) -> str:
    """What ``parameters["epsilon"]`` says: who resolves the epsilon-moves."""
    if controller.epsilon_by_verifier:
        return "optimal"
    if epsilon == "optimal":
        # The rule was not applied: the policy chooses its own jumps (an object with
        # act(b, q), a learned policy's controller, a Controller built elsewhere).
        return "policy"
    return epsilon if isinstance(epsilon, str) else "custom rule"


def _graph_notes(graph: BeliefGraph) -> list[str]:
    """The notes of a result about what the exploration of ``graph`` left out or merged."""
    notes: list[str] = []
    budget_frontier = int(graph.frontier.sum()) - graph.underflow_frontier
    if budget_frontier > 0:
        notes.append(
            f"the exploration stopped at {graph.stopped_by} with {budget_frontier} "
            "unexplored nodes: value is the sound lower bound; raise the budget to tighten "
            "the bounds")
    if graph.underflow_frontier:
        notes.append(
            f"{graph.underflow_frontier} nodes are frontier because of underflow: an "
            "observation of positive probability has a probability below the double range "
            "there, so its successor cannot be computed (a larger budget does not help)")
    if graph.merged_inexact:
        notes.append(
            f"{graph.merged_inexact} beliefs were merged within relative tolerance "
            f"{graph.tolerance:g} with a node of the same label and support but not bitwise "
            f"equal (largest relative difference {graph.largest_merge_difference:.3g}): the "
            "bounds are those of the merged graph; tolerance=0 merges only identical beliefs")
    if graph.flushed_nodes:
        notes.append(
            f"{graph.flushed_nodes} beliefs have states in their support whose probability "
            f"is below the smallest normal double ({_TINY:.3g}): their values are 0, "
            "propositions about the support are decided from the support")
    return notes
