"""Graph algorithms on finite Markov chains and MDPs with state-based Büchi acceptance.

They serve both the learner (``Q_p`` on its sampled belief graph, :mod:`toolkit.learner`) and
the verifier (explored belief graphs, :mod:`verification.exact`, which imports them as
:mod:`verification.mdp`), so they live below both. They are the finite-graph steps of exact
verification (``docs/corrections.md``, section 3 (b)):

* chains: bottom strongly connected components (:func:`bottom_sccs`), reachability by a sparse
  direct solve (:func:`reach_probability`), and ``P(G F accepting)`` as the probability of
  reaching a bottom SCC that holds an accepting state (:func:`chain_buchi_probability`);
* MDPs: maximal end components (:func:`maximal_end_components`), maximal reachability by policy
  iteration with sparse direct solves (:func:`max_reachability`), and the maximal Büchi
  probability as the maximal probability of reaching an accepting MEC (:func:`max_buchi`,
  Baier and Katoen, *Principles of Model Checking*, Theorem 10.127).

Values are exact up to floating point: qualitative pre-computations (probability 0 and 1 sets)
are graph searches, and the remaining states are solved with a sparse LU factorisation, never
with value iteration to a threshold. A finite MDP is :class:`FiniteMDP`: the choices of state
``s`` are rows ``row_start[s] : row_start[s + 1]`` of one ``(n_choices, n_states)`` sparse
matrix.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import scipy.sparse as sp
import scipy.sparse.csgraph as csgraph
import scipy.sparse.linalg as spla

from toolkit.errors import MDPError

__all__ = [
    "FiniteMDP",
    "MDPError",
    "bottom_sccs",
    "chain_buchi_probability",
    "max_buchi",
    "max_reachability",
    "maximal_end_components",
    "reach_probability",
]

#: Row sums of a transition matrix may differ from 1 by this much (floating-point noise).
_ROW_SUM_TOL = 1e-9
#: Policy iteration switches a state's choice only when it improves by more than this, so that
#: rounding noise cannot make it cycle or pick a value-preserving loop (see max_reachability).
_IMPROVE_TOL = 1e-13


def _csr(P: Any, name: str = "P") -> sp.csr_array:
    """``P`` as a float csr_array without explicit zeros."""
    try:
        M = sp.csr_array(P, dtype=float)
    except (TypeError, ValueError) as e:
        raise MDPError(f"{name} must be a 2-d matrix of probabilities: {e}") from None
    M = M.copy()
    M.eliminate_zeros()
    M.sort_indices()
    return M


def _check_stochastic(M: sp.csr_array, name: str) -> None:
    if (M.data < 0).any() or not np.isfinite(M.data).all():
        raise MDPError(f"{name} has negative or non-finite entries")
    sums = np.asarray(M.sum(axis=1)).ravel()
    bad = np.flatnonzero(np.abs(sums - 1.0) > _ROW_SUM_TOL)
    if bad.size:
        raise MDPError(f"row {int(bad[0])} of {name} sums to {sums[bad[0]]!r}, not 1")


def _mask(x: Any, n: int, name: str) -> np.ndarray:
    """A boolean state mask from a mask or an index array."""
    a = np.asarray(x)
    if a.dtype == bool:
        if a.shape != (n,):
            raise MDPError(f"{name} must be a boolean mask of shape ({n},), got {a.shape}")
        return a.copy()
    idx = a.astype(np.int64).ravel()
    if idx.size and (idx.min() < 0 or idx.max() >= n):
        raise MDPError(f"{name} names state {int(idx.max() if idx.max() >= n else idx.min())}, "
                       f"but there are {n} states")
    m = np.zeros(n, dtype=bool)
    m[idx] = True
    return m


@dataclasses.dataclass(frozen=True, eq=False)
class FiniteMDP:
    """A finite MDP with state-based Büchi acceptance.

    Choices of state ``s`` are the rows ``row_start[s] : row_start[s + 1]`` of
    ``transitions``; every state has at least one choice. ``choice_labels`` (optional) names
    each choice, e.g. by the product action it stands for.
    """

    transitions: sp.csr_array  # (n_choices, n_states), rows sum to 1
    row_start: np.ndarray  # (n_states + 1,) int64
    accepting: np.ndarray  # (n_states,) bool
    choice_labels: np.ndarray | None = None  # (n_choices,) int64

    def __post_init__(self) -> None:
        T = _csr(self.transitions, "transitions")
        rs = np.asarray(self.row_start, dtype=np.int64).ravel()
        n = rs.size - 1
        if n < 1 or T.shape[1] != n:
            raise MDPError(f"transitions must have one column per state ({n}), got shape "
                           f"{T.shape}")
        if rs[0] != 0 or rs[-1] != T.shape[0]:
            raise MDPError(f"row_start must run from 0 to n_choices ({T.shape[0]})")
        empty = np.flatnonzero(np.diff(rs) <= 0)
        if empty.size:
            raise MDPError(f"state {int(empty[0])} has no choice")
        _check_stochastic(T, "transitions")
        acc = _mask(self.accepting, n, "accepting")
        object.__setattr__(self, "transitions", T)
        object.__setattr__(self, "row_start", rs)
        object.__setattr__(self, "accepting", acc)
        if self.choice_labels is not None:
            lab = np.asarray(self.choice_labels, dtype=np.int64).ravel()
            if lab.shape != (T.shape[0],):
                raise MDPError(f"choice_labels must have one entry per choice ({T.shape[0]})")
            object.__setattr__(self, "choice_labels", lab)

    @property
    def n_states(self) -> int:
        return int(self.row_start.size - 1)

    @property
    def n_choices(self) -> int:
        return int(self.transitions.shape[0])

    @property
    def choice_state(self) -> np.ndarray:
        """The state each choice belongs to, ``(n_choices,)``."""
        return np.repeat(np.arange(self.n_states), np.diff(self.row_start))

    @classmethod
    def from_chain(cls, P: Any, accepting: Any) -> FiniteMDP:
        """The MDP with one choice per state: the Markov chain ``P`` (``(n, n)``)."""
        M = _csr(P)
        if M.shape[0] != M.shape[1]:
            raise MDPError(f"a Markov chain needs a square matrix, got shape {M.shape}")
        return cls(M, np.arange(M.shape[0] + 1, dtype=np.int64), accepting)

    def state_graph(self) -> sp.csr_array:
        """The ``(n, n)`` 0/1 graph with an edge ``s -> t`` when some choice of ``s`` can go to
        ``t``."""
        T = self.transitions
        rows = np.repeat(self.choice_state, np.diff(T.indptr))
        G = sp.csr_array((np.ones(T.nnz), (rows, T.indices)), shape=(self.n_states,) * 2)
        G.sum_duplicates()
        return G


# -- graph helpers --------------------------------------------------------------------------------


def _scc(G: sp.csr_array) -> np.ndarray:
    """Strongly connected component label of each node."""
    _, labels = csgraph.connected_components(G, directed=True, connection="strong")
    return np.asarray(labels, dtype=np.int64)


def _backward_reachable(G: sp.csr_array, target: np.ndarray) -> np.ndarray:
    """Mask of the nodes of ``G`` from which some node of ``target`` (a mask) is reachable."""
    n = G.shape[0]
    if not target.any():
        return np.zeros(n, dtype=bool)
    # One breadth-first search from a virtual node with an edge to every target, on G reversed.
    C = G.tocoo()
    tgt = np.flatnonzero(target)
    rows = np.concatenate([C.col, np.full(tgt.size, n)])
    cols = np.concatenate([C.row, tgt])
    R = sp.csr_array((np.ones(rows.size), (rows, cols)), shape=(n + 1, n + 1))
    order = csgraph.breadth_first_order(R, n, directed=True, return_predecessors=False)
    out = np.zeros(n + 1, dtype=bool)
    out[order] = True
    return out[:n]


def _reduce_max(values: np.ndarray, row_start: np.ndarray) -> np.ndarray:
    """Per-state maximum of per-choice ``values`` (every state has at least one choice)."""
    return np.maximum.reduceat(values, row_start[:-1])


def _first_argmax(values: np.ndarray, row_start: np.ndarray, best: np.ndarray) -> np.ndarray:
    """Per state, the first global choice index whose value equals ``best`` of the state."""
    n = row_start.size - 1
    state = np.repeat(np.arange(n), np.diff(row_start))
    hit = values >= best[state]
    idx = np.flatnonzero(hit)
    # The first hit of each state: hits are ordered by choice index, hence by state.
    first = np.full(n, -1, dtype=np.int64)
    s_hit = state[idx]
    keep = np.ones(idx.size, dtype=bool)
    keep[1:] = s_hit[1:] != s_hit[:-1]
    first[s_hit[keep]] = idx[keep]
    return first


def _group(items: np.ndarray, labels: np.ndarray) -> list[np.ndarray]:
    """``items`` (sorted) grouped by ``labels[items]``, groups ordered by their first item."""
    if items.size == 0:
        return []
    lab = labels[items]
    order = np.argsort(lab, kind="stable")
    cuts = np.flatnonzero(np.diff(lab[order])) + 1
    groups = np.split(items[order], cuts)
    groups.sort(key=lambda a: int(a[0]))
    return groups


# -- Markov chains --------------------------------------------------------------------------------


def bottom_sccs(P: Any) -> list[np.ndarray]:
    """The bottom strongly connected components of the chain ``P`` (``(n, n)``, sparse or dense).

    A bottom SCC is an SCC that no edge leaves; a run of a finite chain ends in one almost
    surely and then visits all its states infinitely often. Each component is a sorted array
    of states; components are ordered by their smallest state.
    """
    M = _csr(P)
    if M.shape[0] != M.shape[1]:
        raise MDPError(f"a Markov chain needs a square matrix, got shape {M.shape}")
    labels = _scc(M)
    C = M.tocoo()
    leaving = labels[C.row] != labels[C.col]
    not_bottom = np.zeros(labels.max() + 1 if labels.size else 0, dtype=bool)
    not_bottom[labels[C.row[leaving]]] = True
    return _group(np.flatnonzero(~not_bottom[labels]), labels)


def _solve_reach(P: sp.csr_array, one: np.ndarray, maybe: np.ndarray) -> np.ndarray:
    """Solve ``x = P x`` on ``maybe`` with ``x = 1`` on ``one`` and 0 elsewhere.

    Requires that from every ``maybe`` state some non-``maybe`` state is reached with positive
    probability, so that ``I - P[maybe, maybe]`` is non-singular.
    """
    n = P.shape[0]
    x = one.astype(float)
    m = np.flatnonzero(maybe)
    if m.size == 0:
        return x
    Pm = P[m][:, m]
    rhs = np.asarray(P[m][:, np.flatnonzero(one)].sum(axis=1)).ravel()
    A = (sp.identity(m.size, format="csc") - Pm.tocsc()).tocsc()
    lu = spla.splu(A)
    sol = np.atleast_1d(lu.solve(rhs))
    # One step of iterative refinement: residuals of a direct solve are tiny but not zero.
    res = rhs - A @ sol
    if np.abs(res).max(initial=0.0) > 0:
        sol = sol + np.atleast_1d(lu.solve(res))
    x[m] = np.clip(sol, 0.0, 1.0)
    assert x.shape == (n,)
    return x


def reach_probability(P: Any, target: Any) -> np.ndarray:
    """``P(F target)`` from every state of the chain ``P``, by a sparse direct solve.

    The states that cannot reach ``target`` get 0 and those that reach it almost surely get
    exactly 1 (graph searches); the rest solve ``x = P x`` (Baier and Katoen, Theorem 10.19).
    ``target`` is a boolean mask or an array of states.
    """
    M = _csr(P)
    n = M.shape[0]
    if M.shape[1] != n:
        raise MDPError(f"a Markov chain needs a square matrix, got shape {M.shape}")
    tgt = _mask(target, n, "target")
    can = _backward_reachable(M, tgt)  # P > 0
    zero = ~can
    # Probability 1: the states that cannot reach a probability-0 state without passing target.
    G = M.copy()
    G.data[:] = 1.0
    G = sp.csr_array(sp.diags_array((~tgt).astype(float)) @ G)  # no edges out of target
    G.eliminate_zeros()
    one = ~_backward_reachable(G, zero) & can
    one |= tgt
    return _solve_reach(M, one, can & ~one)


def chain_buchi_probability(P: Any, accepting: Any) -> np.ndarray:
    """``P(G F accepting)`` from every state of the chain ``P``.

    A run ends in a bottom SCC almost surely and visits all its states infinitely often, so it
    satisfies the Büchi condition iff that BSCC holds an accepting state; the value is the
    probability of reaching the union of the accepting BSCCs (Baier and Katoen, Theorem 10.56).
    """
    M = _csr(P)
    n = M.shape[0]
    acc = _mask(accepting, n, "accepting")
    target = np.zeros(n, dtype=bool)
    for comp in bottom_sccs(M):
        if acc[comp].any():
            target[comp] = True
    return reach_probability(M, target)


# -- MDPs -----------------------------------------------------------------------------------------


def _choice_graph(mdp: FiniteMDP, alive_choice: np.ndarray) -> sp.csr_array:
    """The state graph using only the choices in ``alive_choice``."""
    T = mdp.transitions
    per_row = np.diff(T.indptr)
    rows = np.repeat(mdp.choice_state, per_row)
    keep = np.repeat(alive_choice, per_row)
    G = sp.csr_array((np.ones(int(keep.sum())), (rows[keep], T.indices[keep])),
                     shape=(mdp.n_states,) * 2)
    G.sum_duplicates()
    return G


class _Reverse:
    """Reverse adjacency of an MDP: for each state, the choices that can move into it."""

    def __init__(self, mdp: FiniteMDP) -> None:
        T = mdp.transitions
        entry_choice = np.repeat(np.arange(mdp.n_choices), np.diff(T.indptr))
        order = np.argsort(T.indices, kind="stable")
        self.ptr = np.concatenate([[0], np.cumsum(np.bincount(T.indices,
                                                              minlength=mdp.n_states))])
        self.choice = entry_choice[order]
        self.entry_choice = entry_choice
        self.choice_state = mdp.choice_state

    def into(self, states: np.ndarray) -> np.ndarray:
        """The choices (with repetitions) that have a successor in ``states``."""
        return _gather(self.ptr, self.choice, states)


def _gather(ptr: np.ndarray, data: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """``data[ptr[r]:ptr[r + 1]]`` for every ``r`` in ``rows``, concatenated."""
    lo = ptr[rows]
    cnt = ptr[rows + 1] - lo
    total = int(cnt.sum())
    if total == 0:
        return data[:0]
    idx = np.repeat(lo - np.cumsum(cnt) + cnt, cnt) + np.arange(total)
    return data[idx]


def _kill_cascade(rev: _Reverse, dead: np.ndarray, alive_c: np.ndarray, n_alive: np.ndarray,
                  frontier: np.ndarray, protect: np.ndarray | None = None) -> None:
    """Propagate deaths in place: a choice with a successor in a dead state dies, and a state
    (not in ``protect``) whose choices have all died dies too; ``frontier`` holds the states
    that died last. One vectorised step per layer, so the whole cascade is linear."""
    while frontier.size:
        ch = rev.into(frontier)
        ch = np.unique(ch[alive_c[ch]])
        if ch.size == 0:
            break
        alive_c[ch] = False
        st_ = rev.choice_state[ch]
        np.subtract.at(n_alive, st_, 1)
        cand = np.unique(st_)
        new = cand[(n_alive[cand] == 0) & ~dead[cand]]
        if protect is not None:
            new = new[~protect[new]]
        dead[new] = True
        frontier = new


def maximal_end_components(mdp: FiniteMDP) -> list[tuple[np.ndarray, np.ndarray]]:
    """The maximal end components of ``mdp``, each as ``(states, choices)``.

    An end component is a set of states with, for each, a non-empty set of choices whose
    successors all stay in the set, such that the graph of those choices is strongly
    connected. The standard algorithm (Baier and Katoen, Algorithm 47): repeatedly split into
    SCCs of the graph of the remaining choices and drop the choices that can leave their SCC,
    then the states left without a choice (and, in the same linear pass, the choices that
    lead to them). ``choices`` are global choice indices (sorted); components are ordered by
    their smallest state.
    """
    T = mdp.transitions
    cs = mdp.choice_state
    rev = _Reverse(mdp)
    alive_c = np.ones(mdp.n_choices, dtype=bool)
    dead = np.zeros(mdp.n_states, dtype=bool)
    n_alive = np.diff(mdp.row_start).copy()
    while True:
        labels = np.where(dead, -1, _scc(_choice_graph(mdp, alive_c)))
        bad_entry = labels[T.indices] != labels[cs[rev.entry_choice]]
        bad = np.zeros(mdp.n_choices, dtype=bool)
        bad[rev.entry_choice[bad_entry]] = True
        bad &= alive_c
        if not bad.any():
            break
        alive_c &= ~bad
        n_alive -= np.bincount(cs[bad], minlength=mdp.n_states)
        new = np.flatnonzero((n_alive == 0) & ~dead)
        dead[new] = True
        _kill_cascade(rev, dead, alive_c, n_alive, new)
    comp_of_choice = np.where(alive_c, labels[cs], -1)
    # Choices are ordered by state, so grouping by first choice orders by smallest state.
    return [(np.unique(cs[ch]), ch) for ch in _group(np.flatnonzero(alive_c), comp_of_choice)]


def _attractor(
    mdp: FiniteMDP, target: np.ndarray, allowed: np.ndarray, *, all_inside: np.ndarray | None,
    rev: _Reverse | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """States that reach ``target`` with positive probability using ``allowed`` choices.

    Layer by layer: a state joins when one of its allowed choices has a successor in the
    current set (and, with ``all_inside``, all its successors in that mask). Returns the mask
    and, per joined non-target state, the choice that made it join (a strategy that makes
    progress: it moves to an earlier layer with positive probability); -1 elsewhere.
    """
    T = mdp.transitions
    cs = mdp.choice_state
    rev = rev or _Reverse(mdp)
    ok = allowed.copy()
    if all_inside is not None:
        leaves = np.zeros(mdp.n_choices, dtype=bool)
        leaves[rev.entry_choice[~all_inside[T.indices]]] = True
        ok &= ~leaves
    in_set = target.copy()
    how = np.full(mdp.n_states, -1, dtype=np.int64)
    frontier = np.flatnonzero(in_set)
    while frontier.size:
        choices = rev.into(frontier)
        choices = choices[ok[choices]]
        states = cs[choices]
        new = ~in_set[states]
        choices, states = choices[new], states[new]
        if choices.size == 0:
            break
        # The smallest such choice of each new state.
        order = np.lexsort((choices, states))
        states, choices = states[order], choices[order]
        first = np.ones(states.size, dtype=bool)
        first[1:] = states[1:] != states[:-1]
        states, choices = states[first], choices[first]
        in_set[states] = True
        how[states] = choices
        frontier = states
    return in_set, how


def _prob1e(mdp: FiniteMDP, target: np.ndarray, can: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """States with maximal reachability probability 1 and a strategy achieving it.

    The greatest fixpoint ``U`` of: the states that reach ``target`` with positive probability
    using only choices that stay inside ``U`` (Baier and Katoen, Algorithm 46 for the
    maximum). Each round removes the states that cannot reach ``target`` inside ``U``, then,
    in one linear pass, the choices that may leave ``U`` and the states left without choices
    (which would otherwise cost one round each along a chain). The strategy is the attractor
    choice of the last round.
    """
    T = mdp.transitions
    cs = mdp.choice_state
    rev = _Reverse(mdp)
    out = ~can
    alive_c = np.ones(mdp.n_choices, dtype=bool)
    n_alive = np.diff(mdp.row_start).copy()
    while True:
        # Choices that may reach a removed state die; states without choices follow.
        bad = np.zeros(mdp.n_choices, dtype=bool)
        bad[rev.entry_choice[out[T.indices]]] = True
        bad &= alive_c
        alive_c &= ~bad
        n_alive -= np.bincount(cs[bad], minlength=mdp.n_states)
        new = np.flatnonzero((n_alive == 0) & ~out & ~target)
        out[new] = True
        _kill_cascade(rev, out, alive_c, n_alive, new, protect=target)
        U = ~out
        R, how = _attractor(mdp, target, alive_c, all_inside=None, rev=rev)
        R &= U
        if (R == U).all():
            return U, how
        out[U & ~R] = True


def max_reachability(mdp: FiniteMDP, target: Any) -> tuple[np.ndarray, np.ndarray]:
    """The maximal probability of reaching ``target``, over all strategies, from every state.

    Returns ``(values, choice)``: ``choice[s]`` is the global index of a choice of a
    memoryless deterministic strategy that attains every value at once. Probability-0 and
    probability-1 states come from graph searches (the probability-1 strategy makes progress
    toward ``target``); the others are solved by policy iteration that starts from an
    attractor strategy, evaluates each strategy with a sparse direct solve and switches a
    state's choice only on strict improvement. Starting from a strategy that reaches the
    target with positive probability from every undecided state, strict improvement keeps
    that property (the state of largest value in a would-be closed loop could not have
    switched), so every linear system is non-singular and the final strategy makes progress.
    """
    n = mdp.n_states
    tgt = _mask(target, n, "target")
    T = mdp.transitions
    can = _backward_reachable(mdp.state_graph(), tgt)
    one, how1 = _prob1e(mdp, tgt, can)
    one |= tgt
    maybe = can & ~one
    # Initial strategy: positive-probability progress toward the probability-1 states.
    _, how = _attractor(mdp, one, np.ones(mdp.n_choices, dtype=bool), all_inside=None)
    choice = mdp.row_start[:-1].copy()
    choice[one] = np.where(how1[one] >= 0, how1[one], choice[one])
    choice[maybe] = how[maybe]
    values = one.astype(float)
    if maybe.any():
        ms = np.flatnonzero(maybe)
        # Choices of the undecided states, as one contiguous block per state.
        starts, ends = mdp.row_start[ms], mdp.row_start[ms + 1]
        lens = ends - starts
        block = np.repeat(starts - np.cumsum(lens) + lens, lens) + np.arange(lens.sum())
        sub_rs = np.concatenate([[0], np.cumsum(lens)])
        Tm = T[block]
        for _ in range(10 * n + 10):
            P = sp.csr_array(T[choice], shape=(n, n))
            values = _solve_reach(P, one, maybe)
            q = Tm @ values
            cur = P[ms] @ values
            best = _reduce_max(q, sub_rs)
            improve = best > cur + _IMPROVE_TOL
            if not improve.any():
                break
            arg = _first_argmax(q, sub_rs, best)
            new = choice.copy()
            new[ms[improve]] = block[arg[improve]]
            # In exact arithmetic strict improvement keeps every undecided state able to leave
            # the undecided set; guard against rounding noise posing as an improvement.
            Pn = sp.csr_array(T[new], shape=(n, n))
            if not _backward_reachable(Pn, ~maybe)[maybe].all():  # pragma: no cover
                break
            choice = new
        else:  # pragma: no cover - policy iteration terminates in finitely many steps
            raise MDPError("policy iteration did not converge")
    return values, choice


def max_buchi(mdp: FiniteMDP) -> tuple[np.ndarray, np.ndarray]:
    """The maximal probability of ``G F accepting`` over all strategies, from every state.

    Computed as the maximal probability of reaching the union of the accepting maximal end
    components (the MECs that hold an accepting state; Baier and Katoen, Theorem 10.127, and
    ``docs/corrections.md``, section 3 (b)). Returns ``(values, choice)``: a memoryless
    deterministic strategy attaining the values. Outside the accepting MECs it is the
    progress-making strategy of :func:`max_reachability`; inside an accepting MEC it uses only
    the MEC's choices (so it never leaves) and moves toward an accepting state of the MEC with
    positive probability, so every bottom SCC of the induced chain inside the MEC holds an
    accepting state and accepting states are visited infinitely often almost surely.
    """
    target = np.zeros(mdp.n_states, dtype=bool)
    inside = np.zeros(mdp.n_choices, dtype=bool)
    for states, choices in maximal_end_components(mdp):
        if mdp.accepting[states].any():
            target[states] = True
            inside[choices] = True
    values, choice = max_reachability(mdp, target)
    if target.any():
        acc = mdp.accepting & target
        _, how = _attractor(mdp, acc, inside, all_inside=None)
        # Accepting states of a MEC: any choice that stays in the MEC (the first one).
        first_inside = np.full(mdp.n_states, -1, dtype=np.int64)
        idx = np.flatnonzero(inside)[::-1]
        first_inside[mdp.choice_state[idx]] = idx  # the last write is the smallest index
        choice[acc] = first_inside[acc]
        rest = target & ~acc
        choice[rest] = how[rest]
    return values, choice
