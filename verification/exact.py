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

Belief merging (``tolerance``)
    Two beliefs are the same node only when they have the same support and, on it,
    ``|b(s) - b'(s)| <= tolerance * max(b(s), b'(s))`` for every state ``s`` (a *relative*
    tolerance: equal up to rounding noise). A new belief is looked up by a hash of its support
    and of ``floor(log b(s) / log1p(tolerance))``, then compared with the node found there; a
    belief within the tolerance that falls into a neighbouring bucket is kept as a separate
    node, which is always sound. ``tolerance = 0`` merges only bitwise-equal beliefs. An
    absolute tolerance would be unsound in a way that matters: on Tiger under "always listen"
    it merges ``(1 - 1e-13, 1e-13)`` with ``(1 - 1e-14, 1e-14)`` and turns a transient random
    walk into a recurrent one.

Floating point
    Beliefs are Bayes updates in double precision. Entries that fall below the smallest normal
    double (about ``2.2e-308``) are set to 0 and the belief renormalised: there floating point
    has no relative precision left, and keeping them would multiply near-duplicate nodes. On
    Tiger under "always listen" this makes the belief ``(1, 0)`` absorbing after about 430
    consistent readings, which is where the float computation ends anyway; the probability of
    ever coming back from there is below ``1e-300``. The bounds are sound for the explored
    graph; rounding (about ``1e-16`` per update) is outside that guarantee.

Decided nodes
    All product states whose automaton state is the rejecting sink, or an LDBA state from which
    no run is accepting, are one node with ``q = -1`` (:data:`~toolkit.product.SINK`); all
    whose automaton state accepts every word are one node with ``q = -2`` (:data:`ACCEPT`),
    see :func:`automaton_verdicts`. Neither is expanded, and both are exact, not frontier.
"""

from __future__ import annotations

import dataclasses
import math
import sys
import time
from collections import deque
from collections.abc import Callable, Hashable
from typing import Any, Literal, NamedTuple

import numpy as np
import scipy.sparse as sp

from toolkit.errors import IltlError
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
    "ExplorationProgress",
    "ACCEPT",
    "GraphBounds",
    "VerificationError",
    "automaton_verdicts",
    "explore",
    "explore_all_actions",
    "graph_bounds",
    "verify_exact",
]

#: Beliefs expanded together (one vectorised Bayes update per action and batch).
_BATCH = 256


class VerificationError(IltlError, ValueError):
    """Bad verification settings (budgets, tolerance) or a graph that cannot be analysed."""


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

    Node ``i`` is ``(beliefs[i], automaton_states[i], memories[i])`` found at BFS depth
    ``depths[i]``; node 0 is the initial node ``(p0, q0, memory0)``. ``beliefs`` is a sparse
    ``(N, S)`` csr_array (use :meth:`belief` for one dense row). The choices of an expanded
    node ``i`` are ``choice_start[i] : choice_start[i + 1]``, each with its product action in
    ``choice_actions``; frontier nodes and the decided nodes (``q = -1``: rejecting, ``q = -2``:
    accepting) have none. Edge ``k`` goes from ``src[k]`` to ``dst[k]`` with probability
    ``prob[k]`` under choice ``choice[k]``
    (product action ``action[k]``, observation ``observation[k]``, -1 after an
    epsilon-action). ``frontier[i]`` marks nodes the budgets left unexpanded, ``accepting[i]``
    nodes whose automaton state is accepting. ``stopped_by`` names the budget that cut the
    exploration (None when it completed).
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
        ``accepting``, ``memory`` (text) and ``support`` (number of states with positive
        belief); one edge per (choice, observation) with ``prob``, ``action`` (name) and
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


#: The smallest normal double. Belief entries below it are set to 0 after each update:
#: floating point has lost its relative precision there (see the module docstring).
_TINY = float(np.finfo(float).tiny)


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
    """
    import networkx as nx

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


# -- belief keys ----------------------------------------------------------------------------------


def _belief_keys(B: np.ndarray, tolerance: float) -> list[bytes]:
    """One hashable key per row of ``B``: its support and the bucket of each positive entry."""
    rows, cols = np.nonzero(B)
    ptr = np.searchsorted(rows, np.arange(B.shape[0] + 1))
    return _sparse_keys(ptr, cols, B[rows, cols], tolerance)


def _sparse_keys(ptr: np.ndarray, cols: np.ndarray, vals: np.ndarray, tolerance: float
                 ) -> list[bytes]:
    """Keys of sparse beliefs: row ``j`` is ``cols/vals[ptr[j]:ptr[j + 1]]``."""
    if tolerance > 0:
        codes = np.floor(np.log(vals) / math.log1p(tolerance)).astype(np.int64)
    else:
        codes = vals.view(np.int64)
    data = np.empty((cols.size, 2), dtype=np.int64)
    data[:, 0] = cols
    data[:, 1] = codes
    buf = data.tobytes()
    b = (np.asarray(ptr, dtype=np.int64) * 16).tolist()
    return [buf[s:e] for s, e in zip(b[:-1], b[1:], strict=True)]


def _within(idx_a: np.ndarray, val_a: np.ndarray, idx_b: np.ndarray, val_b: np.ndarray,
            tolerance: float) -> bool:
    if idx_a.shape != idx_b.shape or not np.array_equal(idx_a, idx_b):
        return False
    return bool(np.all(np.abs(val_a - val_b) <= tolerance * np.maximum(val_a, val_b)))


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


class _Store:
    """Nodes found so far: keys, sparse beliefs, automaton states, memories, depths."""

    def __init__(self, tolerance: float) -> None:
        self.tol = tolerance
        self.index: dict[tuple[int, Hashable, bytes], int] = {}
        self.collisions: dict[tuple[int, Hashable, bytes], list[int]] = {}
        self.bidx: list[np.ndarray] = []
        self.bval: list[np.ndarray] = []
        self.q: list[int] = []
        self.mem: list[Hashable] = []
        self.depth: list[int] = []
        self.special: dict[int, int] = {}  # SINK / ACCEPT -> its node

    def __len__(self) -> int:
        return len(self.q)

    def find(self, key: tuple[int, Hashable, bytes], idx: np.ndarray, val: np.ndarray) -> int:
        """The node of ``key`` whose belief (sparse: ``idx``, ``val``) is within the tolerance;
        -1 if the key is new, -2 if it is taken by beliefs outside the tolerance."""
        i = self.index.get(key, -1)
        if i < 0 or self.tol == 0:
            return i
        if _within(self.bidx[i], self.bval[i], idx, val, self.tol):
            return i
        for j in self.collisions.get(key, ()):
            if _within(self.bidx[j], self.bval[j], idx, val, self.tol):
                return j
        return -2

    def add(self, key: tuple[int, Hashable, bytes], code: int, idx: np.ndarray, val: np.ndarray,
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

    def sparse(self, ids: list[int], n_states: int) -> sp.csr_array:
        idx = [self.bidx[i] for i in ids]
        ptr = np.zeros(len(ids) + 1, dtype=np.int64)
        np.cumsum([a.size for a in idx], out=ptr[1:])
        return sp.csr_array((np.concatenate([self.bval[i] for i in ids]), np.concatenate(idx),
                             ptr), shape=(len(ids), n_states))

    def dense(self, ids: list[int], n_states: int) -> np.ndarray:
        B = np.zeros((len(ids), n_states))
        for r, i in enumerate(ids):
            B[r, self.bidx[i]] = self.bval[i]
        return B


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
        return np.array([controller.act(b, int(q), m) for b, q, m in zip(B, Q, mems,
                                                                        strict=True)],
                        dtype=np.int64)
    except IltlError:
        raise
    except Exception as e:
        raise PolicyError(
            f"the policy failed on a belief over this model's {product.model.n_states} states "
            f"({type(e).__name__}: {e}); is it a policy for another model?") from e


def _explore(
    product: Product,
    controller: Controller | None,
    *,
    tolerance: float,
    max_nodes: int,
    max_depth: int | None,
    max_seconds: float | None,
    progress: ProgressArg,
) -> BeliefGraph:
    t0 = time.perf_counter()
    tol, max_nodes, max_depth, max_seconds = _check_budgets(tolerance, max_nodes, max_depth,
                                                            max_seconds)
    report = progress_reporter(progress)
    model = product.model
    S, A = model.n_states, model.n_actions
    by_verifier = controller is None or controller.epsilon_by_verifier
    has_memory = controller is not None and controller.has_memory
    store = _Store(tol)
    p0 = np.asarray(product.initial_belief, dtype=float)
    q0 = int(product.initial_state)
    m0 = controller.memory0 if controller is not None else None
    Zsparse = [sp.csr_array(model.Z[a]) for a in range(A)]
    dense_T = not any(sp.issparse(t) for t in model.T)
    # Automaton states whose verdict does not depend on the word: their nodes are decided.
    universal, dead = automaton_verdicts(product.ldba)
    qmap = np.arange(product.ldba.n_states + 1, dtype=np.int64)
    qmap[-1] = SINK
    qmap[sorted(dead)] = SINK
    qmap[sorted(universal)] = ACCEPT
    q0m = int(qmap[q0])
    key0 = (q0m, m0, _belief_keys(p0[None, :], tol)[0])
    store.add(key0, -1, np.flatnonzero(p0), p0[p0 > 0], q0m, m0, 0)
    if q0m < 0:
        store.special[q0m] = 0
    pending: deque[int] = deque([0] if q0m >= 0 else [])
    done_ids: list[int] = []
    choice_node: list[int] = []
    choice_act: list[int] = []
    e_choice: list[int] = []
    e_dst: list[int] = []
    e_prob: list[np.ndarray] = []
    e_obs: list[np.ndarray] = []
    stopped: str | None = None
    depth_seen = 0

    while pending:
        if max_seconds is not None and time.perf_counter() - t0 > max_seconds:
            stopped = "max_seconds"
            break
        batch: list[int] = []
        while pending and len(batch) < _BATCH:
            if max_depth is not None and store.depth[pending[0]] >= max_depth:
                pending.popleft()  # stays unexpanded: a frontier node
                stopped = "max_depth"
                continue
            batch.append(pending.popleft())
        if not batch:
            break
        depth_seen = max(depth_seen, store.depth[batch[-1]])
        Bs = store.sparse(batch, S)
        B = Bs.toarray()
        Q = np.array([store.q[i] for i in batch], dtype=np.int64)
        mems = [store.mem[i] for i in batch]
        # delta(q, L(b)): the label of the belief being left; decided states mapped.
        q_next = qmap[product.automaton_step(Q, B)]
        if controller is None:
            acts_per = [list(range(A)) + list(product.epsilon_actions_at(int(q))) for q in Q]
        else:
            pol = _policy_actions(controller, B, Q, mems)
            acts_per = [[int(a)] + (list(product.epsilon_actions_at(int(q))) if by_verifier
                                    and a < A else []) for a, q in zip(pol, Q, strict=True)]
        upd = {a: _bayes(B if dense_T else Bs, rows, model.T[a], model.Z[a], tol, Zsparse[a])
               for a in range(A)
               if (rows := [r for r, acts in enumerate(acts_per) if a in acts])}

        full = False
        for r, i in enumerate(batch):
            qn = int(q_next[r])
            m = mems[r]
            cand: list[_Candidate] = []
            new_here: dict[_Key, int] = {}

            plan: list[tuple[int, np.ndarray, list[int], np.ndarray]] = []
            for a in acts_per[r]:
                if a < A:
                    ptr, cols, vals, keys, where, probs, obs = upd[a]
                    lo, hi = where[r]
                    tg = []
                    for j in range(lo, hi):
                        o = int(obs[j])
                        m2 = controller.next_memory(m, a, o) if has_memory else m  # type: ignore[union-attr]
                        s0, s1 = ptr[j], ptr[j + 1]
                        tg.append(_target(store, cand, new_here, (qn, m2, keys[j]), cols[s0:s1],
                                          vals[s0:s1], qn, m2))
                    plan.append((a, probs[lo:hi], tg, obs[lo:hi]))
                else:
                    t = int(qmap[product.epsilon_actions[a - A][1]])
                    m2 = controller.next_memory(m, a, -1) if has_memory else m  # type: ignore[union-attr]
                    bi, bv = store.bidx[i], store.bval[i]
                    key = (t, m2, _sparse_keys(np.array([0, bi.size]), bi, bv, tol)[0])
                    plan.append((a, np.ones(1), [_target(store, cand, new_here, key, bi, bv, t,
                                                         m2)],
                                 np.array([-1], dtype=np.int64)))
            if len(store) + len(cand) > max_nodes:
                full = True
                pending.extendleft(reversed(batch[r:]))  # unexpanded: frontier
                stopped = "max_nodes"
                break
            d = store.depth[i] + 1
            created = []
            for key, code, bi, bv, qq, mm in cand:
                nid = store.add(key, code, bi, bv, qq, mm, d)
                if qq < 0:
                    store.special[qq] = nid
                else:
                    pending.append(nid)
                created.append(nid)
            done_ids.append(i)
            for a, probs, tg, obs in plan:
                c = len(choice_node)
                choice_node.append(i)
                choice_act.append(a)
                e_dst.extend([t if t >= 0 else created[-1 - t] for t in tg])
                e_choice.extend([c] * len(tg))
                e_prob.append(probs)
                e_obs.append(obs)
        report(ExplorationProgress(len(store), len(done_ids), len(pending), depth_seen,
                                   time.perf_counter() - t0), False)
        if full:
            break

    n = len(store)
    expanded = np.zeros(n, dtype=bool)
    expanded[done_ids] = True
    qs = np.array(store.q, dtype=np.int64)
    frontier = ~expanded & (qs >= 0)
    if not frontier.any():
        stopped = None
    # Choices grouped by node, in the order they were made (node ids grow along the BFS, but
    # a batch's expansions interleave, so sort stably by node).
    cn = np.array(choice_node, dtype=np.int64)
    order = np.argsort(cn, kind="stable")
    remap = np.empty_like(order)
    remap[order] = np.arange(order.size)
    counts = np.bincount(cn, minlength=n)
    choice_start = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    choice_actions = np.array(choice_act, dtype=np.int64)[order]
    ch = remap[np.array(e_choice, dtype=np.int64)]
    dst = np.array(e_dst, dtype=np.int64)
    prob = np.concatenate(e_prob).astype(float) if e_prob else np.zeros(0)
    obs = np.concatenate(e_obs).astype(np.int64) if e_obs else np.zeros(0, dtype=np.int64)
    eorder = np.argsort(ch, kind="stable")
    ch, dst, prob, obs = ch[eorder], dst[eorder], prob[eorder], obs[eorder]
    choice_of_node = np.repeat(np.arange(n), counts)
    src = choice_of_node[ch]
    act = choice_actions[ch]
    nnz = np.array([ix.size for ix in store.bidx], dtype=np.int64)
    beliefs = sp.csr_array(
        (np.concatenate(store.bval), np.concatenate(store.bidx),
         np.concatenate([[0], np.cumsum(nnz)])),
        shape=(n, S),
    )
    seconds = time.perf_counter() - t0
    report(ExplorationProgress(n, len(done_ids), int(frontier.sum()), depth_seen, seconds), True)
    return BeliefGraph(
        product=product,
        beliefs=beliefs,
        automaton_states=qs,
        memories=tuple(store.mem),
        depths=np.array(store.depth, dtype=np.int64),
        choice_start=choice_start,
        choice_actions=choice_actions,
        src=src,
        dst=dst,
        prob=prob,
        action=act,
        observation=obs,
        choice=ch,
        frontier=frontier,
        accepting=(np.asarray(product.is_accepting(np.maximum(qs, 0)), dtype=bool).reshape(n)
                   & (qs >= 0)) | (qs == ACCEPT),
        tolerance=tol,
        nondeterministic=bool((counts > 1).any()),
        stopped_by=stopped,
        seconds=seconds,
    )


_Key = tuple[int, Hashable, bytes]
_Candidate = tuple[_Key, int, np.ndarray, np.ndarray, int, Hashable]


def _target(store: _Store, cand: list[_Candidate], new_here: dict[_Key, int], key: _Key,
            bi: np.ndarray, bv: np.ndarray, q: int, mem: Hashable) -> int:
    """The node a successor goes to: an id ``>= 0``, or ``-(1 + k)`` for new candidate ``k``
    (created only if the whole expansion fits the node budget)."""
    if q < 0:  # SINK or ACCEPT: one node each, whatever the belief
        if q in store.special:
            return store.special[q]
        skey: _Key = (q, None, b"")
        if skey in new_here:
            return -1 - new_here[skey]
        new_here[skey] = len(cand)
        cand.append((skey, -1, bi, bv, q, None))
        return -len(cand)
    node = store.find(key, bi, bv)
    if node >= 0:
        return node
    k = new_here.get(key, -1)
    if k >= 0 and (store.tol == 0 or _within(cand[k][2], cand[k][3], bi, bv, store.tol)):
        return -1 - k
    if k < 0:
        new_here[key] = len(cand)
    # A second belief with a taken key but outside the tolerance becomes a collision entry.
    cand.append((key, node if k < 0 else -2, bi, bv, q, mem))
    return -len(cand)


def _bayes(B: Any, rows: list[int], T: Any, Z: np.ndarray, tol: float,
           Zs: sp.csr_array | None = None) -> tuple[
        np.ndarray, np.ndarray, np.ndarray, list[bytes], dict[int, tuple[int, int]], np.ndarray,
        np.ndarray]:
    """Bayes updates of the beliefs ``B[rows]`` (dense or csr) under one action, all
    observations at once.

    ``b^{a,o}(s') = b T[a](s') Z[a](s', o) / P(o | b, a)`` (paper, eq. "belief update"),
    computed sparsely: successor ``j`` (one per belief and observation of positive
    probability, grouped by belief) has support ``cols[ptr[j]:ptr[j + 1]]`` and values
    ``vals[...]``. Also returned: the keys, ``where[row] = (start, end)`` of each belief's
    successors, their probabilities ``P(o | b, a)`` (normalised per belief, as
    :meth:`toolkit.product.Product.successors` does) and observations.
    """
    if not sp.issparse(T) and not sp.issparse(B):
        return _bayes_dense(B[rows], T, Z, tol, rows)
    # Predicted state distributions b T[a], sparse: beliefs are usually far from full support.
    Br = B if len(rows) == B.shape[0] else B[rows]
    if not sp.issparse(Br):
        Br = sp.csr_array(Br)
    pred = sp.csr_array(Br @ T)  # also when T is dense
    pred.sort_indices()
    joint = np.asarray(pred @ Z)  # (k, O): P(o | b, a)
    rr, oo = np.nonzero(joint > 0)
    p = joint[rr, oo]
    n_obs = Z.shape[1]
    # The products pred(r, s) * Z(s, o) for every pair of positive factors, in (r, s, o) order.
    pr = np.repeat(np.arange(pred.shape[0]), np.diff(pred.indptr))
    ps, pv = pred.indices, pred.data
    if Zs is None:
        Zs = sp.csr_array(Z)
    cnt = np.diff(Zs.indptr)[ps]
    zi = np.repeat(Zs.indptr[ps], cnt) + (np.arange(cnt.sum()) - np.repeat(np.cumsum(cnt) - cnt,
                                                                          cnt))
    eo = Zs.indices[zi]
    ev = np.repeat(pv, cnt) * Zs.data[zi]
    es = np.repeat(ps, cnt)
    er = np.repeat(pr, cnt)
    pos = ev > 0  # an underflow to 0 is no successor (and its pair may not exist)
    eo, ev, es, er = eo[pos], ev[pos], es[pos], er[pos]
    pair = np.searchsorted(rr * n_obs + oo, er * n_obs + eo)
    # Group by (belief, observation); a stable sort keeps the states ascending in each group.
    order = np.argsort(pair, kind="stable")
    pair, cols, vals = pair[order], es[order], ev[order] / p[pair[order]]
    # Flush subnormal entries to 0 (and renormalise): kept, they lose relative precision
    # with every update and multiply near-duplicate nodes, and merging them would let a
    # belief that drifts towards a face of the simplex come back (a false recurrence).
    small = vals < _TINY
    if small.any():
        keep = ~small
        pair, cols, vals = pair[keep], cols[keep], vals[keep]
        vals = vals / np.bincount(pair, weights=vals, minlength=rr.size)[pair]
    ptr = np.searchsorted(pair, np.arange(rr.size + 1))
    tot = np.bincount(rr, weights=p, minlength=len(rows))
    starts = np.searchsorted(rr, np.arange(len(rows) + 1))
    where = {r: (int(starts[k]), int(starts[k + 1])) for k, r in enumerate(rows)}
    return (ptr, cols, vals, _sparse_keys(ptr, cols, vals, tol), where, p / tot[rr],
            oo.astype(np.int64))


def _bayes_dense(B: np.ndarray, T: np.ndarray, Z: np.ndarray, tol: float, rows: list[int]
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[bytes],
                            dict[int, tuple[int, int]], np.ndarray, np.ndarray]:
    """:func:`_bayes` for a dense model (small state spaces): the same numbers, dense."""
    pred = B @ T
    joint = pred @ Z
    rr, oo = np.nonzero(joint > 0)
    p = joint[rr, oo]
    Bn = pred[rr] * Z[:, oo].T / p[:, None]
    Bn[Bn < _TINY] = 0.0  # flush subnormals, as in _bayes
    Bn /= Bn.sum(axis=1, keepdims=True)
    r2, cols = np.nonzero(Bn)
    vals = Bn[r2, cols]
    ptr = np.searchsorted(r2, np.arange(rr.size + 1))
    tot = np.bincount(rr, weights=p, minlength=len(rows))
    starts = np.searchsorted(rr, np.arange(len(rows) + 1))
    where = {r: (int(starts[k]), int(starts[k + 1])) for k, r in enumerate(rows)}
    return (ptr, cols, vals, _sparse_keys(ptr, cols, vals, tol), where, p / tot[rr],
            oo.astype(np.int64))


# -- public API -----------------------------------------------------------------------------------


def explore(
    product: Product,
    controller: Controller,
    *,
    tolerance: float = 1e-12,
    max_nodes: int = 100_000,
    max_depth: int | None = None,
    max_seconds: float | None = None,
    progress: ProgressArg = None,
) -> BeliefGraph:
    """Explore the ``(b, q, memory)`` graph that ``controller`` reaches from ``(p0, q0)``.

    Breadth-first, with exact Bayes updates and edge probabilities ``P(o | b, a)``; beliefs
    are merged only within the relative ``tolerance`` (module docstring). Budgets: at most
    ``max_nodes`` nodes (an expansion that would exceed it is not made), nodes at depth
    ``max_depth`` are not expanded, and no new batch of expansions starts after
    ``max_seconds``. Unexpanded nodes form the frontier. Where
    ``controller.epsilon_by_verifier`` holds, every node also gets one choice per
    epsilon-edge at its automaton state (the graph is then an MDP).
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
                    max_depth=max_depth, max_seconds=max_seconds, progress=progress)


def explore_all_actions(
    product: Product,
    *,
    tolerance: float = 1e-12,
    max_nodes: int = 100_000,
    max_depth: int | None = None,
    max_seconds: float | None = None,
    progress: ProgressArg = None,
) -> BeliefGraph:
    """Explore the product belief MDP itself: every model action and every enabled
    epsilon-action at every node (same budgets and merging as :func:`explore`)."""
    if not isinstance(product, Product):
        raise VerificationError(f"expected a Product (toolkit.product.product), got "
                                f"{type(product).__name__}")
    return _explore(product, None, tolerance=tolerance, max_nodes=max_nodes,
                    max_depth=max_depth, max_seconds=max_seconds, progress=progress)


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
    tolerance: float = 1e-12,
    max_nodes: int = 100_000,
    max_depth: int | None = None,
    max_seconds: float | None = None,
    compare_max: bool = True,
    progress: ProgressArg = None,
    on_graph: Callable[[BeliefGraph], None] | None = None,
) -> VerificationResult:
    """Exact satisfaction probability of ``policy`` on ``product``, with sound bounds.

    ``policy`` is anything :func:`toolkit.policy.as_controller` accepts (``epsilon`` is its
    epsilon rule). The explored graph (:func:`explore`) is solved with the frontier rejecting
    and accepting: ``lower`` and ``upper``; ``value`` is ``lower``, which is the exact value
    of the explored graph when the frontier is empty (a note says when it is not). With
    ``compare_max``, the product belief MDP is explored with every action under the same
    budgets (:func:`explore_all_actions`) and the bounds on the best satisfaction
    probability of any policy on it go into ``details["max_over_policies"]``. ``on_graph``,
    if given, is called with the policy's explored graph (to export it without exploring
    twice).
    """
    t0 = time.perf_counter()
    _check_budgets(tolerance, max_nodes, max_depth, max_seconds)
    if not isinstance(product, Product):
        raise VerificationError(f"expected a Product (toolkit.product.product), got "
                                f"{type(product).__name__}")
    controller = as_controller(policy, product, epsilon=epsilon)
    budgets = dict(tolerance=tolerance, max_nodes=max_nodes, max_depth=max_depth,
                   max_seconds=max_seconds)
    graph = explore(product, controller, progress=progress, **budgets)  # type: ignore[arg-type]
    if on_graph is not None:
        on_graph(graph)
    bounds = graph_bounds(graph)
    kind = "MECs" if graph.nondeterministic else "BSCCs"
    details: dict[str, Any] = {
        "graph": "mdp (epsilon-moves resolved by the verifier)" if graph.nondeterministic
        else "chain",
        "edges": graph.n_edges,
        "frontier": int(graph.frontier.sum()),
        "depth": int(graph.depths.max(initial=0)),
        "stopped_by": graph.stopped_by,
        f"{kind.lower()}": bounds.components,
        f"accepting_{kind.lower()}": bounds.accepting_components,
        "accepting_component_nodes": bounds.accepting_nodes,
    }
    notes: list[str] = []
    if not graph.complete:
        notes.append(
            f"the exploration stopped at {graph.stopped_by} with {int(graph.frontier.sum())} "
            "unexplored nodes: value is the sound lower bound; raise the budget to tighten "
            "the bounds")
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
        "epsilon": epsilon if isinstance(epsilon, str) else "custom rule",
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
