"""The policy the constrained learner returns: ``act(b, q)``, a tracking controller, save/load.

A :class:`LearnedPolicy` holds what Algorithm 1 returns, in the corrected form of
``docs/corrections.md``:

* ``Q_r`` as alpha vectors ``Theta_{q, a}`` (paper, eq. "piecewise linear"), each tagged with the
  automaton state ``q``, the product action ``a`` and the label ``L(b)`` of the belief where it was
  computed (section 4: a vector is valid only in its own label region);
* the recorded product beliefs (the nodes of the sampled belief graph) with their ``Q_r`` and
  ``Q_p`` values per product action and the "attractor" action of the ``Q_p`` analysis.

The action at ``(b, q)`` is lexicographic (section 6): ``A_safe(b, q) = {a : Q_p(b, q, a) >=
max_a' Q_p(b, q, a') - tau}`` (section 3; never empty), then the ``Q_r``-greedy action among them.
At a recorded belief the node's own values are used; elsewhere ``Q_r`` comes from the tagged
vectors and ``Q_p`` from the nearest recorded belief with the same ``q`` and label.

Progress (section 3): a value-preserving action may loop forever without visiting an accepting
state. The executed policy therefore counts the steps since the last accepting automaton state
and, after ``patience`` steps, plays the attractor action (the ``max_buchi`` strategy, which
reaches and revisits accepting states with the maximal probability) until an accepting state is
visited. :meth:`LearnedPolicy.controller` is that policy as a :class:`toolkit.policy.Controller`
(memory: the step counter and the tracked ``(b, q)``) -- the object the verifier must judge. By
default it plays model actions only and leaves the LDBA's jumps to the verifier (the policy's
own jumps stay inside its memory), so the verified figure is ``P(belief sequence satisfies
phi)``; ``controller(epsilon="policy")`` returns the policy's own epsilon-moves instead.
``act(b, q)`` alone is the memoryless greedy part (``steps_since_accepting`` selects the switch).

Files: :meth:`LearnedPolicy.save` writes ``name.json`` (versioned metadata, checked on load) and
``name.npz`` beside it; :func:`load_policy` reads them back and checks the model's name, sizes
and state/action/observation names and the automaton (formula text and transition table) against
the product or model given, raising :class:`toolkit.policy.PolicyError` on any mismatch.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import zipfile
import zlib
from collections.abc import Hashable
from functools import cached_property
from pathlib import Path
from typing import Any, cast

import numpy as np
import scipy.sparse as sp

from toolkit.belief import bayes_actions, sparse_successors, update_rows
from toolkit.errors import ModelError
from toolkit.model import POMDP
from toolkit.policy import AlphaVectorPolicy, Controller, PolicyError
from toolkit.product import SINK, EpsilonMove, Product

FORMAT = "iltl-learned-policy"
VERSION = 1
#: Beliefs are merged into one recorded node when equal after rounding to this many decimals.
KEY_DECIMALS = 9
#: The learner's default merging: beliefs with the same ``q`` and label that are equal after
#: rounding to this many decimals are one node of its graph (an approximation in continuous
#: belief spaces, where it gives the graph the closed loops that Q_p needs; finite belief sets
#: whose beliefs differ by more than ``0.5 * 10**-MERGE_DECIMALS`` are kept exactly).
MERGE_DECIMALS = 2
#: Q_r values within this relative distance are ties (broken toward the attractor action).
TIE = 1e-9
#: ``Q_p`` deficits up to this are rounding noise of the solve and cost nothing of the loss
#: budget (at this size a run would need 10^6 such steps to lose 1e-6).
NOISE = 1e-12
#: The loss budget of a run is spent in this many units with exact ``Q_p`` (the executed
#: policy's memory holds the units left, so a finite belief graph stays finite) ...
LOSS_UNITS = 8
#: ... and in this many with two-discount ``Q_p``, whose values differ among near-equivalent
#: actions by amounts of 1e-5 to 1e-4 a step on coarse graphs (a budget of ``tau`` would be
#: gone within ten steps there, leaving only the argmax of an approximate value).
TWO_DISCOUNT_UNITS = 100
#: The two-discount budget per run, in multiples of ``tau``.
TWO_DISCOUNT_BUDGET = 10.0
#: A key of files written by older versions: true for policies of the paper's literal rules,
#: which are refused; false (as in every other file) is ignored.
_LEGACY_LITERAL_KEY = "literal_paper_rules"


def belief_key(b: np.ndarray, q: int, decimals: int = KEY_DECIMALS) -> tuple[int, bytes]:
    """The key under which the sampled belief graph merges product states ``(b, q)``: equal
    after rounding to ``decimals`` decimals."""
    r = np.round(np.asarray(b, dtype=float), decimals) + 0.0  # +0.0: no negative zeros
    return int(q), r.tobytes()


def node_key(b: np.ndarray, q: int, letter: int,
             decimals: int = KEY_DECIMALS) -> tuple[int, int, bytes]:
    """The key of a recorded node of the learner's belief graph: ``q``, the label ``L(b)`` (as
    a letter) and ``b`` rounded to ``decimals`` decimals. With the label in the key, a node
    never straddles a label boundary, however coarse the rounding."""
    r = np.round(np.asarray(b, dtype=float), decimals) + 0.0  # +0.0: no negative zeros
    return int(q), int(letter), r.tobytes()


def _key_rows(B: np.ndarray, Q: np.ndarray, letters: np.ndarray, decimals: int) -> np.ndarray:
    """:func:`node_key` of many rows as one comparable (void) value each."""
    R = np.round(np.asarray(B, dtype=float), decimals) + 0.0
    M = np.ascontiguousarray(np.column_stack([np.asarray(Q, dtype=float),
                                              np.asarray(letters, dtype=float), R]))
    return M.view(np.dtype((np.void, M.shape[1] * 8))).ravel()


def ldba_fingerprint(product: Product) -> dict[str, Any]:
    """What identifies the product's automaton: sizes, acceptance and a hash of its transitions."""
    ldba = product.ldba
    h = hashlib.sha256()
    table = ldba.step_table(max_cells=None)
    if table is not None:
        for row in table:
            h.update(row.tobytes())
    h.update(repr(sorted(ldba.accepting)).encode())
    h.update(repr(list(ldba.epsilon_edges)).encode())
    h.update(repr(int(ldba.initial)).encode())
    return {
        "formula": str(ldba.name),
        "aps": [str(a) for a in ldba.aps],
        "n_states": int(ldba.n_states),
        "initial": int(ldba.initial),
        "accepting": sorted(int(q) for q in ldba.accepting),
        "epsilon_edges": [[int(q), int(t)] for q, t in ldba.epsilon_edges],
        "transitions_sha256": h.hexdigest(),
    }


def model_fingerprint(model: POMDP) -> dict[str, Any]:
    return {
        "name": model.name,
        "n_states": model.n_states,
        "n_actions": model.n_actions,
        "n_observations": model.n_observations,
        "states": list(model.states),
        "actions": list(model.actions),
        "observations": list(model.observations),
        "discount": model.discount,
    }


def is_trivial(product: Product) -> bool:
    """Whether the constraint is trivial (formula ``true``): one accepting state that every letter
    keeps, and no epsilon-edges. ``Q_r`` then does not depend on ``q`` (corrections, section 4)."""
    ldba = product.ldba
    if ldba.n_states != 1 or 0 not in ldba.accepting or ldba.epsilon_edges:
        return False
    table = ldba.step_table(max_cells=None)
    return table is not None and bool(np.all(table[0] == 0))


#: The nearest-neighbour groups of a policy keep their beliefs dense while all of them together
#: hold at most this many entries (160 MB); sparse beyond.
_DENSE_GROUP = 20_000_000


class _Group:
    """Recorded beliefs ``beliefs[idx]`` for nearest-neighbour queries (Euclidean): products
    ``|c|^2 - 2 b . c`` in chunks, dense (BLAS) or sparse (a KD-tree is no faster than brute
    force in the dimensions of belief spaces, and beliefs are sparse)."""

    def __init__(self, idx: np.ndarray, beliefs: np.ndarray, dense: bool) -> None:
        self.idx = idx
        self.C: Any = beliefs[idx].T.copy() if dense else sp.csr_array(beliefs[idx]).T.tocsr()
        self.sq = np.einsum("ns,ns->n", beliefs[idx], beliefs[idx])

    def nearest(self, B: np.ndarray) -> np.ndarray:
        """The node index nearest to each row of ``B``."""
        out = np.empty(B.shape[0], dtype=np.int64)
        step = max(1, 2_000_000 // max(1, self.idx.size))
        dense = isinstance(self.C, np.ndarray)
        for start in range(0, B.shape[0], step):
            rows = B[start:start + step]
            prod = rows @ self.C if dense else (sp.csr_array(rows) @ self.C).todense()
            d = self.sq[None, :] - 2.0 * np.asarray(prod)
            out[start:start + step] = self.idx[np.argmin(d, axis=1)]
        return out


@dataclasses.dataclass(frozen=True, eq=False)
class LearnedPolicy:
    """A lexicographic (satisfaction first, reward second) policy on a product belief MDP.

    Arrays: ``alphas`` ``(K, S)`` with tags ``alpha_q``, ``alpha_action`` (product action),
    ``alpha_label`` (letter of ``L(b)``); recorded nodes ``node_beliefs`` ``(N, S)``, ``node_q``,
    ``node_qr`` and ``node_qp`` ``(N, n_product_actions)`` (``-inf`` / ``nan`` where an action was
    not evaluated), ``node_attractor`` ``(N,)`` (``-1``: none). ``qp`` names the ``Q_p`` method.
    ``Q_r`` values within ``tie`` (absolute; the learner sets it from its precision) or a
    relative :data:`TIE` of the best are ties, broken toward the attractor action. Beliefs
    equal after rounding to ``merge_decimals`` decimals are one recorded node.

    Extension point: the rules of ``A_safe`` are the methods :meth:`admits` (which actions
    ``A_safe`` admits) and :attr:`makes_progress` (the progress switch and the loss budget). A
    subclass may override them to state other rules; :class:`toolkit.learner.Rules` builds its
    policies with such a subclass (the tests state the paper's literal ``A_safe = {Q_p = 1}``
    this way, to show that it fails). Files keep the arrays only: :func:`load_policy` returns
    this class.
    """

    product: Product
    alphas: np.ndarray
    alpha_q: np.ndarray
    alpha_action: np.ndarray
    alpha_label: np.ndarray
    node_beliefs: np.ndarray
    node_q: np.ndarray
    node_qr: np.ndarray
    node_qp: np.ndarray
    node_attractor: np.ndarray
    qp: str = "exact"
    tau: float = 1e-6
    patience: int = 200
    unconstrained: bool = False
    tie: float = 0.0
    merge_decimals: int = KEY_DECIMALS
    info: dict[str, Any] = dataclasses.field(default_factory=dict)
    loss_budget: float | None = None
    lookahead: bool = False

    @property
    def budget_total(self) -> float:
        """The ``Q_p`` a run of the executed policy may give up in all (default: ``tau`` for
        exact ``Q_p``, ``TWO_DISCOUNT_BUDGET * tau`` for two-discount values)."""
        if self.loss_budget is not None:
            return float(self.loss_budget)
        return self.tau * (TWO_DISCOUNT_BUDGET if self.qp == "two-discount" else 1.0)

    @property
    def budget_units(self) -> int:
        """How many units the budget is spent in (see :meth:`controller`)."""
        return TWO_DISCOUNT_UNITS if self.qp == "two-discount" else LOSS_UNITS

    def __post_init__(self) -> None:
        S = self.product.model.n_states
        nA = self.product.n_actions
        al = np.asarray(self.alphas, dtype=float).reshape(-1, S)
        for name, arr in (("alpha_q", self.alpha_q), ("alpha_action", self.alpha_action),
                          ("alpha_label", self.alpha_label)):
            if np.asarray(arr).shape != (al.shape[0],):
                raise PolicyError(f"{name} must have one entry per alpha vector ({al.shape[0]})")
        nb = np.asarray(self.node_beliefs, dtype=float).reshape(-1, S)
        N = nb.shape[0]
        for name, arr, shape in (("node_q", self.node_q, (N,)),
                                 ("node_qr", self.node_qr, (N, nA)),
                                 ("node_qp", self.node_qp, (N, nA)),
                                 ("node_attractor", self.node_attractor, (N,))):
            if np.asarray(arr).shape != shape:
                raise PolicyError(f"{name} has shape {np.asarray(arr).shape}, expected {shape}")
        object.__setattr__(self, "alphas", al)
        object.__setattr__(self, "node_beliefs", nb)
        for name in ("alpha_q", "alpha_action", "alpha_label", "node_q", "node_attractor"):
            object.__setattr__(self, name, np.asarray(getattr(self, name), dtype=np.int64))
        for name in ("node_qr", "node_qp"):
            object.__setattr__(self, name, np.asarray(getattr(self, name), dtype=float))
        if al.shape[0] and (self.alpha_action.min() < 0 or self.alpha_action.max() >= nA):
            raise PolicyError(f"alpha vector actions must lie in 0..{nA - 1}")

    # -- lookup --------------------------------------------------------------------------------

    @cached_property
    def _groups(self) -> dict[tuple[int, int], _Group]:
        """Recorded expanded nodes by ``(q, letter)`` (letter ``-1``: any), for the nearest
        recorded belief."""
        out: dict[tuple[int, int], _Group] = {}
        # every expanded node is in two groups: (q, -1) and (q, its label)
        dense = 2 * int(self._expanded.sum()) * self.node_beliefs.shape[1] <= _DENSE_GROUP
        for q in np.unique(self.node_q[self._expanded]):
            same = (self.node_q == q) & self._expanded
            out[(int(q), -1)] = _Group(np.flatnonzero(same), self.node_beliefs, dense)
            for lab in np.unique(self._node_letters[same]):
                out[(int(q), int(lab))] = _Group(
                    np.flatnonzero(same & (self._node_letters == lab)), self.node_beliefs, dense)
        return out

    @cached_property
    def _expanded(self) -> np.ndarray:
        """Recorded nodes with values (the learner expanded them); the others are frontier
        beliefs, valued like their nearest expanded neighbour."""
        return np.asarray(~np.isnan(self.node_qp).all(axis=1), dtype=bool) if \
            self.node_qp.size else np.zeros(self.node_qp.shape[0], dtype=bool)

    @cached_property
    def _node_letters(self) -> np.ndarray:
        if self.node_beliefs.shape[0] == 0:
            return np.zeros(0, dtype=np.int64)
        return self.product.letters(self.node_beliefs)

    def node_of(self, b: np.ndarray, q: int, letter: int | None = None) -> int | None:
        """The recorded node of ``(b, q)`` (same label, equal after rounding), or None."""
        b = np.asarray(b, dtype=float)[None, :]
        if letter is None:
            letter = int(self.product.letters(b)[0])
        node = int(self._lookup(b, np.array([q]), np.array([letter]))[0])
        return node if node >= 0 else None

    def records_batch(self, B: np.ndarray, Q: np.ndarray) -> np.ndarray:
        """:meth:`records` for many product beliefs at once (a boolean mask)."""
        B = np.atleast_2d(np.asarray(B, dtype=float))
        return self._expanded_node(B, np.asarray(Q), self.product.letters(B)) >= 0

    def _expanded_node(self, B: np.ndarray, Q: np.ndarray, letters: np.ndarray) -> np.ndarray:
        """:meth:`_lookup`, with ``-1`` also where the recorded node was not expanded."""
        node = self._lookup(B, Q, letters)
        hit = node >= 0
        hit[hit] = self._expanded[node[hit]]
        return np.where(hit, node, -1)

    def records(self, b: np.ndarray, q: int) -> bool:
        """Whether ``(b, q)`` falls on a recorded node that the learner expanded (the policy
        then acts on that node's own values)."""
        return bool(self.records_batch(np.asarray(b, dtype=float)[None, :], np.array([q]))[0])

    def values(self, b: np.ndarray, q: int,
               letter: int | None = None) -> tuple[np.ndarray, np.ndarray, int]:
        """``(Q_r, Q_p, attractor)`` at ``(b, q)`` over all product actions (see module doc)."""
        b = np.asarray(b, dtype=float)
        if b.shape != (self.product.model.n_states,):
            raise ModelError(
                f"a belief must have shape ({self.product.model.n_states},), got {b.shape}")
        if letter is None:
            letter = 0 if self.unconstrained else int(self.product.letters(b[None, :])[0])
        return self.values_batch(b[None, :], np.array([int(q)]), np.array([letter]))[0]

    def recorded_values_batch(self, B: np.ndarray, Q: np.ndarray, letters: np.ndarray
                              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`values` from the recorded nodes and vectors alone (no lookahead), for the rows
        of ``B`` at once: ``(QR, QP, attractor)`` of shapes ``(n, nA)``, ``(n, nA)``, ``(n,)``
        (recorded nodes by one key lookup, the others by their vectors and one nearest-neighbour
        query per ``(q, label)`` group)."""
        n, nA = B.shape[0], self.product.n_actions
        QR, QP = np.full((n, nA), -np.inf), np.full((n, nA), np.nan)
        ATT = np.full(n, -1, dtype=np.int64)
        if self.unconstrained:  # every vector at every q; Q_p is 1 (formula true)
            QR[:] = self._vector_values_batch(B, np.ones(self.alphas.shape[0], dtype=bool))
            QP[:, :self.product.n_model_actions] = 1.0
            return QR, QP, ATT
        node = self._expanded_node(B, Q, letters)
        hit = node >= 0
        QR[hit], QP[hit], ATT[hit] = (self.node_qr[node[hit]], self.node_qp[node[hit]],
                                      self.node_attractor[node[hit]])
        miss = np.flatnonzero(~hit)
        for q, lab in {(int(Q[k]), int(letters[k])) for k in miss.tolist()}:
            ks = miss[(Q[miss] == q) & (letters[miss] == lab)]
            qr = self._vector_values_batch(
                B[ks], (self.alpha_q == q) & (self.alpha_label == lab))
            grp = self._groups.get((q, lab)) or self._groups.get((q, -1))
            if grp is None:
                QR[ks], QP[ks] = qr, np.where(np.isfinite(qr), 0.0, np.nan)
                continue
            near = grp.nearest(B[ks])
            QR[ks] = np.where(np.isfinite(qr), qr, self.node_qr[near])
            QP[ks], ATT[ks] = self.node_qp[near], self.node_attractor[near]
        return QR, QP, ATT

    def _vector_values_batch(self, B: np.ndarray, sel: np.ndarray) -> np.ndarray:
        """``Q_r(b, a)`` at the rows of ``B`` from the vectors ``sel`` (a mask; those tagged
        ``(q, a, L(b))``), ``-inf`` for actions without one."""
        out = np.full((B.shape[0], self.product.n_actions), -np.inf)
        for a in np.unique(self.alpha_action[sel]):
            out[:, a] = (B @ self.alphas[sel & (self.alpha_action == a)].T).max(axis=1)
        return out

    def values_batch(self, B: np.ndarray, Q: np.ndarray, letters: np.ndarray
                     ) -> list[tuple[np.ndarray, np.ndarray, int]]:
        """:meth:`values` at many product beliefs at once (the lookahead batched)."""
        B = np.atleast_2d(np.asarray(B, dtype=float))
        if B.shape[1] != self.product.model.n_states:
            raise ModelError(f"beliefs must have {self.product.model.n_states} columns, got "
                             f"{B.shape[1]}")
        Q, letters = np.asarray(Q, dtype=np.int64), np.asarray(letters, dtype=np.int64)
        QR, QP, ATT = self.recorded_values_batch(B, Q, letters)
        if self.lookahead and not self.unconstrained:
            QP = self.lookahead_batch(B, Q, letters)
        return [(QR[k], QP[k], int(ATT[k])) for k in range(B.shape[0])]

    def lookahead_batch(self, B: np.ndarray, Q: np.ndarray, letters: np.ndarray) -> np.ndarray:
        """``Q_p(b, q, a)`` by one step of exact lookahead (satisfaction first, at any belief),
        for the rows of ``B`` at once, shape ``(n, n_product_actions)``: for a model action,
        ``sum_o P(o | b, a) V_p(b'_o, q')`` with ``q' = delta(q, L(b))`` (the kernel's
        successors, labelled together) and the leaves valued by :meth:`leaf_values`; for an
        epsilon-move to ``q_k``, the best lookahead value at ``(b, q_k)``. ``nan`` where an
        action is not enabled."""
        prod = self.product
        n, A = B.shape[0], prod.n_model_actions
        out = np.full((n, prod.n_actions), np.nan)
        Q2 = prod.ldba.step_batch(Q, letters)  # the sink (q < 0) stays the sink
        acts = bayes_actions(prod.model)
        for a in range(A):
            succ = sparse_successors(B, acts[a], flush=False)
            m = succ.probabilities.size
            B2 = np.zeros((m, B.shape[1]))
            B2[np.repeat(np.arange(m), np.diff(succ.ptr)), succ.cols] = succ.vals
            leaf = self.leaf_values(B2, Q2[succ.row], prod.letters(B2))
            out[:, a] = np.bincount(succ.row, succ.probabilities * leaf, minlength=n)
        for k, (src, dst) in enumerate(prod.epsilon_actions):
            rows = np.flatnonzero(Q == src)
            if rows.size:
                sub = self.lookahead_batch(B[rows], np.full(rows.size, dst), letters[rows])
                out[rows, A + k] = np.nanmax(sub, axis=1)
        return self._step_value(out, Q)

    def _step_value(self, expected: np.ndarray, Q: np.ndarray) -> np.ndarray:
        """Two-discount ``Q_p`` (the learner's scheme): the step's reward ``1 - gamma_B`` and
        discount ``gamma_B`` at accepting ``q``, ``0`` and ``gamma`` elsewhere, on top of the
        expected successor value; exact ``Q_p`` is the expectation itself."""
        if self.qp != "two-discount" or "gamma_b" not in self.info:
            return expected
        acc = np.asarray(self.product.is_accepting(np.asarray(Q)), dtype=bool)[:, None]
        gb, g = float(self.info["gamma_b"]), float(self.info["gamma"])
        return np.where(acc, (1.0 - gb) + gb * expected, g * expected)

    def leaf_values(self, B: np.ndarray, Q: np.ndarray | int, letters: np.ndarray) -> np.ndarray:
        """``V_p`` at the product beliefs ``(B[k], Q[k])`` with labels ``letters``: 0 where the
        next automaton step is a dead state (no run can accept), 1 where it is universal (every
        run accepts); elsewhere the best ``Q_p`` of the recorded node, or of the nearest
        expanded node with the same ``q`` and label (never one of another label); 0 where there
        is none (pessimistic)."""
        n = B.shape[0]
        Q = np.broadcast_to(np.asarray(Q, dtype=np.int64), (n,))
        out = np.zeros(n)
        if n == 0:
            return out
        nxt = self.product.ldba.step_batch(Q, letters)  # the sink (q < 0) stays the sink
        verdict = np.where(nxt >= 0, self._verdicts[np.maximum(nxt, 0)], 0.0)
        out[verdict == 1.0] = 1.0
        rest = np.flatnonzero(np.isnan(verdict))
        node = self._expanded_node(B[rest], Q[rest], letters[rest])
        hit = node >= 0
        out[rest[hit]] = self._node_vp[node[hit]]
        miss = rest[~hit]
        if miss.size == 0:
            return out
        missing = miss.tolist()
        for q, lab in {(int(Q[k]), int(letters[k])) for k in missing}:
            grp = self._groups.get((q, lab))
            if grp is None:
                continue  # no recorded belief with this q and label: pessimistic 0
            ks = miss[(Q[miss] == q) & (letters[miss] == lab)]
            out[ks] = self._node_vp[grp.nearest(B[ks])]
        return out

    def _lookup(self, B: np.ndarray, Q: np.ndarray, letters: np.ndarray) -> np.ndarray:
        """The recorded node of each ``(B[k], Q[k])`` with label ``letters[k]`` (``-1``: none):
        :func:`node_key` for a batch, by binary search in the sorted keys."""
        keys, order = self._sorted_keys
        if keys.size == 0 or B.shape[0] == 0:
            return np.full(B.shape[0], -1, dtype=np.int64)
        want = _key_rows(B, Q, letters, self.merge_decimals)
        # the last node of equal keys (stable order): the one a later record would overwrite
        pos = np.maximum(np.searchsorted(keys, want, side="right") - 1, 0)
        return np.where(keys[pos] == want, order[pos], -1)

    @cached_property
    def _sorted_keys(self) -> tuple[np.ndarray, np.ndarray]:
        rows = _key_rows(self.node_beliefs, self.node_q, self._node_letters, self.merge_decimals)
        order = np.argsort(rows, kind="stable")
        return rows[order], order

    @cached_property
    def _node_vp(self) -> np.ndarray:
        """The best ``Q_p`` of every recorded node (``0`` where none is known)."""
        qp = self.node_qp
        known = ~np.isnan(qp)
        return np.where(known.any(axis=1), np.max(np.where(known, qp, -np.inf), axis=1), 0.0) \
            if qp.size else np.zeros(qp.shape[0])

    @cached_property
    def _verdicts(self) -> np.ndarray:
        """Per automaton state: 0 if dead (no run accepts), 1 if universal (every run
        accepts), ``nan`` where the word decides."""
        ldba = self.product.ldba
        out = np.full(ldba.n_states, np.nan)
        out[sorted(ldba.dead_states())] = 0.0
        out[sorted(ldba.universal_states)] = 1.0
        return out

    def loss_units(self, qp: np.ndarray) -> np.ndarray:
        """What each product action costs of the loss budget: its deficit ``max Q_p - Q_p(a)``
        in units of ``budget_total / budget_units`` (rounded up), 0 for deficits up to
        :data:`NOISE` (rounding noise of the ``Q_p`` solve); ``inf`` where ``Q_p`` is unknown
        or the deficit exceeds ``tau`` (the per-step tolerance of ``A_safe``)."""
        known = ~np.isnan(qp)
        if not known.any():
            return np.zeros(qp.shape[0])
        deficit = np.where(known, float(np.max(qp[known])) - np.nan_to_num(qp, nan=0.0),
                           np.inf)
        free = deficit <= NOISE
        total = self.budget_total
        if self.tau <= 0 or total <= 0:
            return np.where(free, 0.0, np.inf)
        units = np.ceil((deficit - NOISE) / (total / self.budget_units))
        return np.where(free, 0.0, np.where(deficit <= self.tau, units, np.inf))

    def action_costs(self, qp: np.ndarray, q: int) -> np.ndarray:
        """:meth:`loss_units` over the product actions enabled at ``q`` (``inf`` elsewhere)."""
        enabled = np.zeros(qp.shape[0], dtype=bool)
        enabled[list(self.product.enabled_actions(q))] = True
        return np.where(enabled, self.loss_units(np.where(enabled, qp, np.nan)), np.inf)

    def safe_actions(self, qp: np.ndarray, q: int, budget: int = 0,
                     costs: np.ndarray | None = None) -> np.ndarray:
        """``A_safe`` as a mask over product actions (never empty among the enabled ones): the
        actions whose ``Q_p`` deficit is rounding noise, or costs at most ``budget`` units of
        the run's loss budget (see :meth:`controller`); ``costs``: :meth:`action_costs`, when
        the caller has them."""
        enabled = np.zeros(qp.shape[0], dtype=bool)
        enabled[list(self.product.enabled_actions(q))] = True
        known = enabled & ~np.isnan(qp)
        if not known.any():
            return enabled
        safe = known & self.admits(qp, q, budget, costs)
        return safe if safe.any() else known

    def admits(self, qp: np.ndarray, q: int, budget: int = 0,
               costs: np.ndarray | None = None) -> np.ndarray:
        """The product actions ``A_safe`` admits at ``q``, as a mask: those whose
        :meth:`action_costs` (``costs``, when the caller has them) fit in ``budget``.
        :meth:`safe_actions` keeps the enabled ones with a known ``Q_p`` among them (all of
        those where none is admitted). An extension point (see the class docstring)."""
        return (self.action_costs(qp, q) if costs is None else costs) <= budget

    @property
    def makes_progress(self) -> bool:
        """Whether the executed policy has the progress switch (the attractor after
        ``patience`` steps, ties broken toward it) and spends a loss budget; False for
        unconstrained policies. An extension point (see the class docstring)."""
        return not self.unconstrained

    def decide(self, b: np.ndarray, q: int, steps_since_accepting: int = 0,
               letter: int | None = None, budget: int = 0,
               values: tuple[np.ndarray, np.ndarray, int] | None = None) -> tuple[int, int]:
        """The product action at ``(b, q)`` and the loss-budget units it uses, with ``budget``
        units left (see :meth:`act`); ``letter`` is ``L(b)`` when the caller knows it,
        ``values`` the :meth:`values` there when the caller has them (:meth:`values_batch`)."""
        qr, qp, attractor = self.values(b, q, letter) if values is None else values
        if not self.makes_progress:
            return self._lexicographic(qr, attractor, self.safe_actions(qp, q)), 0
        costs = self.action_costs(qp, q)
        a = self._lexicographic(qr, attractor, self.safe_actions(qp, q, budget, costs),
                                steps_since_accepting)
        return a, int(min(budget, costs[a])) if np.isfinite(costs[a]) else budget

    def _lexicographic(self, qr: np.ndarray, attractor: int, safe: np.ndarray,
                       steps_since_accepting: int = 0) -> int:
        use_progress = self.makes_progress
        if use_progress and attractor >= 0 and steps_since_accepting >= self.patience:
            return attractor
        cand = np.flatnonzero(safe)
        vals = qr[cand]
        if not np.isfinite(vals).any():
            return attractor if (use_progress and attractor >= 0) else int(cand[0])
        best = float(np.max(vals))
        top = cand[vals >= best - max(self.tie, TIE * max(1.0, abs(best)))]
        if use_progress and attractor in top:
            return attractor  # ties go to the action that makes progress
        return int(top[0])

    def choose(self, b: np.ndarray, q: int, steps_since_accepting: int = 0,
               letter: int | None = None, budget: int | None = None) -> int:
        """The product action index at ``(b, q)`` (see :meth:`act`); ``budget``: loss-budget
        units left (default: all)."""
        left = self.budget_units if budget is None else budget
        return self.decide(b, q, steps_since_accepting, letter, left)[0]

    def act(self, b: np.ndarray, q: int, steps_since_accepting: int = 0) -> int | EpsilonMove:
        """A model action index, or an :class:`~toolkit.product.EpsilonMove`, at ``(b, q)``.

        Lexicographic: ``A_safe`` first, then the best ``Q_r``; after ``steps_since_accepting
        >= patience`` the attractor action (progress). :meth:`controller` counts the steps.
        """
        a = self.choose(b, q, steps_since_accepting)
        A = self.product.n_model_actions
        if a >= A:
            return EpsilonMove(self.product.epsilon_actions[a - A][1])
        return a

    def check(self, product: Product) -> None:
        """Raise :class:`PolicyError` unless ``product`` has this policy's model and automaton."""
        _check_meta(self.meta(), product)

    # -- execution -----------------------------------------------------------------------------

    def controller(self, product: Product | None = None, *, patience: int | None = None,
                   filter_model: POMDP | None = None, epsilon: str = "verifier") -> Controller:
        """The executed policy (with progress and the loss budget) as a
        :class:`~toolkit.policy.Controller`.

        Memory is ``(steps since an accepting automaton state, tracked q, tracked belief,
        loss-budget units left)``; the tracked pair follows the Bayes filter of ``filter_model``
        (default: the product's model) so that the controller knows its own automaton state and
        progress counter.

        The loss budget: ``A_safe`` admits actions whose ``Q_p`` deficit exceeds rounding noise
        (:data:`NOISE`), up to ``tau``, only while the run has budget left, and each such
        choice spends its deficit (in units of ``budget_total / budget_units``, rounded up). A
        run therefore gives up at most ``budget_total`` of ``Q_p`` in all (plus :data:`NOISE`
        per step), however long it is: small per-step losses cannot compound (a risk of
        ``1e-7`` a step played forever would lose everything).

        ``epsilon`` says who resolves the epsilon-moves:

        * ``"verifier"`` (default): the controller plays model actions only. It still takes
          its own epsilon-moves, inside its memory (its choices depend on the tracked ``q``),
          but the verifier treats the LDBA's jumps as its own choice
          (:attr:`~toolkit.policy.Controller.epsilon_by_verifier`), so the verified figure is
          ``P(belief sequence satisfies phi)`` under the policy's actions -- the satisfaction
          probability of the policy. The policy's own run of the LDBA is one of the runs the
          verifier considers, so this is never below the ``"policy"`` figure.
        * ``"policy"``: the controller returns its epsilon-moves as product actions and the
          verifier follows the policy's own run of the LDBA (a certificate: a lower bound of
          the ``"verifier"`` figure, equal to it when the policy guesses the jumps right).
        """
        if epsilon not in ("verifier", "policy"):
            raise PolicyError(f"epsilon = {epsilon!r}: use 'verifier' or 'policy'")
        prod = product or self.product
        if product is not None:
            self.check(product)
        k = self.patience if patience is None else int(patience)
        pol = dataclasses.replace(self, patience=k) if k != self.patience else self
        run = _Execution(pol, prod, filter_model or prod.model, k)
        m0 = (0, int(prod.initial_state), run.key(prod.initial_belief), pol.budget_units)
        if not run.progress:
            return Controller(prod, None, run.act_memoryless, None, False, None,
                              "learned policy")
        if epsilon == "verifier":
            return Controller(prod, m0, run.act_verifier, run.next_verifier, True, None,
                              f"learned policy (patience {k}, loss budget "
                              f"{self.budget_total:g}, "
                              "epsilon-moves by the verifier)", run.act_verifier_batch)
        return Controller(prod, m0, run.act_policy, run.next_policy, False, None,
                          f"learned policy (patience {k}, loss budget {self.budget_total:g})",
                          run.act_policy_batch)

    def tracker(self, filter_model: POMDP | None = None) -> TrackingController:
        """A controller that tracks ``(b, q)`` from observations (for running in an environment)."""
        return TrackingController(self, filter_model or self.product.model)

    # -- unconstrained export ------------------------------------------------------------------

    def to_alpha_policy(self) -> AlphaVectorPolicy:
        """The ``Q_r`` vectors as an :class:`AlphaVectorPolicy` (SARSOP export); unconstrained
        policies only (a constrained policy's choice depends on ``q`` and ``Q_p``)."""
        if not self.unconstrained:
            raise PolicyError("only an unconstrained policy (formula true) is a plain set of "
                              "alpha vectors; save this one with save()")
        return AlphaVectorPolicy(self.alphas, self.alpha_action)

    @classmethod
    def from_alpha_policy(cls, policy: AlphaVectorPolicy, product: Product,
                          info: dict[str, Any] | None = None) -> LearnedPolicy:
        """An unconstrained learned policy from alpha vectors (e.g. a SARSOP ``.policy``)."""
        policy.check(product.model)
        if not is_trivial(product):
            raise PolicyError("alpha vectors alone make a policy only for the trivial "
                              "constraint (formula true)")
        K, S = policy.alphas.shape
        nA = product.n_actions
        return cls(product, policy.alphas, np.zeros(K, np.int64), policy.actions,
                   np.zeros(K, np.int64), np.zeros((0, S)), np.zeros(0, np.int64),
                   np.zeros((0, nA)), np.zeros((0, nA)), np.zeros(0, np.int64),
                   qp="none", tau=0.0, patience=0, unconstrained=True, info=dict(info or {}))

    # -- files ---------------------------------------------------------------------------------

    def meta(self) -> dict[str, Any]:
        return {
            "format": FORMAT,
            "version": VERSION,
            "model": model_fingerprint(self.product.model),
            "ldba": ldba_fingerprint(self.product),
            "qp": self.qp,
            "tau": self.tau,
            "loss_budget": self.budget_total,
            "patience": self.patience,
            "unconstrained": self.unconstrained,
            "tie": self.tie,
            "merge_decimals": self.merge_decimals,
            "lookahead": self.lookahead,
            "info": _jsonable(self.info),
        }

    def save(self, path: str | Path) -> tuple[Path, Path]:
        """Write ``path`` (JSON, ``.json`` added if missing) and the ``.npz`` beside it."""
        from toolkit.fileio import atomic_write_text

        p = Path(path)
        if p.suffix != ".json":
            p = p.with_name(p.name + ".json")
        npz = p.with_suffix(".npz")
        meta = self.meta()
        meta["arrays"] = npz.name
        tmp = npz.with_name(npz.name + ".tmp.npz")
        np.savez_compressed(
            tmp, alphas=self.alphas, alpha_q=self.alpha_q, alpha_action=self.alpha_action,
            alpha_label=self.alpha_label, node_beliefs=self.node_beliefs, node_q=self.node_q,
            node_qr=self.node_qr, node_qp=self.node_qp, node_attractor=self.node_attractor,
        )
        tmp.replace(npz)
        atomic_write_text(p, json.dumps(meta, indent=1, allow_nan=True) + "\n")
        return p, npz

_Memory = tuple[int, int, bytes, int]  # (steps since accepting, q, rounded belief, budget left)


class _Execution:
    """The executed :class:`LearnedPolicy` as memory transitions: the tracked ``(b, q)`` by the
    Bayes filter of ``filter_model``, the progress counter and the loss budget. Choices depend
    on ``(q, b, counter >= patience, budget)`` and filter steps on ``(q, b, a, o)`` only, so
    both are memoised."""

    def __init__(self, policy: LearnedPolicy, product: Product, filter_model: POMDP,
                 patience: int) -> None:
        self.policy = policy
        self.product = product
        self.filter = filter_model
        self.k = patience
        self.A = product.n_model_actions
        self.progress = policy.makes_progress
        self.accepting = frozenset(int(x) for x in product.ldba.accepting)
        self.table = product.ldba.step_table(max_aps=12, max_cells=None)
        self.letters: dict[bytes, int] = {}
        self.chosen: dict[tuple[Any, ...], tuple[int, int]] = {}
        self.moved: dict[tuple[Any, ...], tuple[int, bytes]] = {}
        self.resolved: dict[tuple[Any, ...], tuple[int, int, bool, int]] = {}

    @staticmethod
    def key(b: np.ndarray) -> bytes:
        return (np.round(np.asarray(b, float), KEY_DECIMALS) + 0.0).tobytes()

    def letter(self, b: np.ndarray, bb: bytes) -> int:
        lab = self.letters.get(bb)
        if lab is None:
            lab = self.letters[bb] = int(self.product.letters(np.asarray(b, float)[None, :])[0])
        return lab

    def choice(self, b: np.ndarray, bb: bytes, q: int, c: int, budget: int) -> tuple[int, int]:
        key = (q, bb, c >= self.k, budget)
        out = self.chosen.get(key)
        if out is None:
            out = self.chosen[key] = self.policy.decide(b, q, c, self.letter(b, bb), budget)
        return out

    def resolve(self, m: Hashable) -> tuple[int, int, int, int]:
        """``(model action, own q after the policy's epsilon-moves, counter, budget left)``."""
        c, q, bb, budget = cast(_Memory, m)
        key = (q, bb, c >= self.k, budget)
        out = self.resolved.get(key)
        if out is None:
            b = np.frombuffer(bb, dtype=np.float64)
            reset = q in self.accepting
            left = budget
            a, used = self.choice(b, bb, q, 0 if reset else c, left)
            for _ in range(self.product.ldba.n_states + 1):  # epsilon-edges: no cycles
                left -= used
                if a < self.A:
                    break
                q = self.product.epsilon_actions[a - self.A][1]
                reset = reset or q in self.accepting
                a, used = self.choice(b, bb, q, 0 if reset else c, left)
            else:
                raise PolicyError("the policy keeps choosing epsilon-moves")
            out = self.resolved[key] = (a, q, reset, left)
        return out[0], out[1], 0 if out[2] else c, out[3]

    def cost(self, b: np.ndarray, bb: bytes, q: int, a: int, budget: int) -> int:
        """The loss-budget units that product action ``a`` uses at ``(b, q)``."""
        if not self.progress:
            return 0
        _, qp, _ = self.policy.values(b, q, self.letter(b, bb))
        units = float(self.policy.action_costs(qp, q)[a])
        return int(min(budget, units)) if math.isfinite(units) else budget

    def step(self, q: int, bb: bytes, a: int, o: int) -> tuple[int, bytes]:
        key = (q, bb, a, o)
        out = self.moved.get(key)
        if out is None:
            b = np.frombuffer(bb, dtype=np.float64)
            if q == SINK:
                q2 = SINK
            elif self.table is not None:
                q2 = int(self.table[q, self.letter(b, bb)])
            else:
                q2 = int(self.product.automaton_step(q, b[None, :])[0])
            # The filter's Bayes update (toolkit.belief's kernel, one observation; a sparse
            # T stays sparse); an impossible observation keeps the belief.
            upd = update_rows(bayes_actions(self.filter)[a], b, a, o)
            b2 = upd.beliefs if upd.probabilities > 0 else b
            out = self.moved[key] = (q2, self.key(b2))
        return out

    def advance(self, c: int, q: int, bb: bytes, a: int, o: int, budget: int) -> _Memory:
        q2, bb2 = self.step(q, bb, a, o)
        c2 = 0 if q2 in self.accepting else min(int(c) + 1, self.k)
        return (c2, q2, bb2, budget)

    def prefetch(self, mems: list[Hashable], beliefs: np.ndarray | None = None) -> None:
        """Make the first choice of each memory in one batch (the lookahead is batched); the
        memo then serves :meth:`resolve` (epsilon-chains may still decide one by one).
        ``beliefs``: the beliefs to decide at, row by row (default: the memories' own)."""
        want: dict[tuple[Any, ...], tuple[int, bytes, int, int]] = {}
        rows: dict[tuple[Any, ...], int] = {}
        for r, m in enumerate(mems):
            c, q, bb, budget = cast(_Memory, m)
            c = 0 if q in self.accepting else int(c)
            key = (q, bb, c >= self.k, budget)
            if key not in self.chosen:
                want[key] = (q, bb, c, budget)
                rows.setdefault(key, r)
        if len(want) < 2:
            return
        items = list(want.items())
        B = (np.stack([np.frombuffer(v[1], dtype=np.float64) for _, v in items])
             if beliefs is None else np.asarray(beliefs, dtype=float)[[rows[k] for k, _ in items]])
        Q = np.array([v[0] for _, v in items], dtype=np.int64)
        letters = self.product.letters(B)
        if beliefs is None:
            for (_, v), x in zip(items, letters, strict=True):
                self.letters.setdefault(v[1], int(x))
        vals = self.policy.values_batch(B, Q, letters)
        for k, ((key, (q, _, c, budget)), got) in enumerate(zip(items, vals, strict=True)):
            self.chosen[key] = self.policy.decide(B[k], q, c, int(letters[k]), budget,
                                                  values=got)

    def act_verifier_batch(self, B: np.ndarray, Q: np.ndarray, mems: list[Hashable]) -> list[int]:
        self.prefetch(mems)
        return [self.resolve(m)[0] for m in mems]

    def act_policy_batch(self, B: np.ndarray, Q: np.ndarray, mems: list[Hashable]) -> list[int]:
        self.prefetch([(0 if q in self.accepting else m[0], int(q), self.key(b), m[3])
                       for b, q, m in zip(B, Q, cast(list[_Memory], mems), strict=True)],
                      beliefs=B)
        return [self.act_policy(b, int(q), m) for b, q, m in zip(B, Q, mems, strict=True)]

    def act_verifier(self, b: np.ndarray, q: int, m: Hashable) -> int:
        return self.resolve(m)[0]  # the verifier's q is not the policy's: use the own one

    def next_verifier(self, m: Hashable, a: int, o: int) -> Hashable:
        if o < 0:
            return m  # the verifier's own epsilon-moves do not touch the memory
        _, q, c, left = self.resolve(m)
        return self.advance(c, q, cast(_Memory, m)[2], a, o, left)

    def act_policy(self, b: np.ndarray, q: int, m: Hashable) -> int:
        c, _, _, budget = cast(_Memory, m)
        c = 0 if q in self.accepting else int(c)
        return self.choice(b, self.key(b), q, c, budget)[0]

    def next_policy(self, m: Hashable, a: int, o: int) -> Hashable:
        c, q, bb, budget = cast(_Memory, m)
        b = np.frombuffer(bb, dtype=np.float64)
        left = budget - self.cost(b, bb, q, a, budget)
        if a >= self.A:
            q2 = self.product.epsilon_actions[a - self.A][1]
            c2 = 0 if q2 in self.accepting else min(int(c) + 1, self.k)
            return (c2, q2, bb, left)
        return self.advance(c, q, bb, a, o, left)

    def act_memoryless(self, b: np.ndarray, q: int, m: Hashable) -> int:
        return self.choice(b, self.key(b), q, 0, self.policy.budget_units)[0]


@dataclasses.dataclass(eq=False)
class TrackingController:
    """Runs a :class:`LearnedPolicy` from observations: tracks ``(b, q)``, the progress counter
    and the loss budget (``budget``: units left, see :meth:`LearnedPolicy.controller`).

    ``act()`` returns the next *model* action (epsilon-moves chosen by the policy are applied to
    ``q`` on the spot, since they take no time); ``observe(o)`` updates the belief with the Bayes
    filter of ``filter_model`` and ``q`` with ``delta(q, L(b))``. ``reset()`` starts at
    ``(p0, q0)``.
    """

    policy: LearnedPolicy
    filter_model: POMDP
    belief: np.ndarray = dataclasses.field(init=False)
    q: int = dataclasses.field(init=False)
    steps_since_accepting: int = dataclasses.field(init=False)
    budget: int = dataclasses.field(init=False)
    last_action: int | None = dataclasses.field(init=False, default=None)

    def __post_init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        prod = self.policy.product
        self.belief = np.asarray(self.filter_model.p0, dtype=float).copy()
        self.q = int(prod.initial_state)
        self.steps_since_accepting = 0
        self.budget = self.policy.budget_units
        self.last_action = None

    def act(self) -> int:
        prod = self.policy.product
        A = prod.n_model_actions
        for _ in range(prod.ldba.n_states + 1):  # epsilon-edges go Q_I -> Q_A: no cycles
            if prod.is_accepting(self.q):
                self.steps_since_accepting = 0
            a, used = self.policy.decide(self.belief, self.q, self.steps_since_accepting,
                                         budget=self.budget)
            self.budget -= used
            if a < A:
                self.last_action = a
                return a
            self.q = prod.epsilon_actions[a - A][1]
        raise PolicyError("the policy keeps choosing epsilon-moves")

    def observe(self, observation: int) -> None:
        from toolkit.belief import update

        if self.last_action is None:
            raise PolicyError("observe() needs an act() before it")
        prod = self.policy.product
        if self.q != SINK:
            self.q = int(prod.automaton_step(self.q, self.belief[None, :])[0])
        self.belief = update(self.filter_model, self.belief, self.last_action, int(observation))
        self.steps_since_accepting = 0 if prod.is_accepting(self.q) else min(
            self.steps_since_accepting + 1, self.policy.patience)
        self.last_action = None


def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, str | int | float | bool) or x is None:
        return x
    return str(x)


#: What a policy file must share with the product it is loaded for: per section of its
#: metadata, the fingerprint function, the keys compared (in this order) and the message.
_CHECKED: tuple[tuple[str, Any, tuple[str, ...], str], ...] = (
    ("model", lambda product: model_fingerprint(product.model),
     ("n_states", "n_actions", "n_observations", "states", "actions", "observations", "name"),
     "a model with {key} = {want}, but this model has {have}"),
    ("ldba", ldba_fingerprint,
     ("formula", "aps", "n_states", "initial", "accepting", "epsilon_edges",
      "transitions_sha256"),
     "another formula or automaton ({key}: {want} vs {have})"),
)


def _check_meta(meta: dict[str, Any], product: Product, where: str = "") -> None:
    pre = f"{where}: " if where else ""
    for section, fingerprint, keys, mismatch in _CHECKED:
        want, have = meta.get(section, {}), fingerprint(product)
        if not isinstance(want, dict):
            raise PolicyError(f"{pre}field {section!r} must be an object, got {_short(want)}")
        for key in keys:
            if want.get(key) != have[key]:
                raise PolicyError(f"{pre}the policy was learned for " + mismatch.format(
                    key=key, want=_short(want.get(key)), have=_short(have[key])))


def _short(x: Any) -> str:
    s = repr(x)
    return s if len(s) <= 60 else s[:57] + "..."


def load_policy(path: str | Path, product_or_model: Product | POMDP) -> LearnedPolicy:
    """Read a policy written by :meth:`LearnedPolicy.save` and check it against the product.

    Given a :class:`~toolkit.model.POMDP` instead of a product, the stored formula is translated
    again and the resulting automaton must match the stored one. Mismatches raise
    :class:`~toolkit.policy.PolicyError` with one line naming the field.
    """
    p = Path(path)
    if p.suffix != ".json" and not p.exists():
        p = p.with_name(p.name + ".json")
    try:
        meta = json.loads(p.read_text(encoding="utf-8"))
    except OSError as e:
        raise PolicyError(f"{p}: cannot read: {e.strerror}") from e
    except json.JSONDecodeError as e:
        raise PolicyError(f"{p}: not a learned-policy file (JSON: {e.msg}, line {e.lineno})")\
            from e
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise PolicyError(f"{p}: not a learned-policy file (format is not {FORMAT!r})")
    if meta.get("version") != VERSION:
        raise PolicyError(f"{p}: learned-policy version {meta.get('version')!r}; this toolkit "
                          f"reads version {VERSION}")
    if meta.get(_LEGACY_LITERAL_KEY):
        raise PolicyError(f"{p}: the policy was learned with the paper's literal A_safe rules "
                          f"({_LEGACY_LITERAL_KEY}), which this toolkit no longer runs; learn "
                          "it again")
    if isinstance(product_or_model, Product):
        prod = product_or_model
    elif isinstance(product_or_model, POMDP):
        from automata.translator import translate
        from toolkit.product import product

        prod = product(product_or_model, translate(meta.get("ldba", {}).get("formula", "")))
    else:
        raise PolicyError(f"load_policy needs a Product or a POMDP, got "
                          f"{type(product_or_model).__name__}")
    _check_meta(meta, prod, str(p))
    npz, arrays = _policy_arrays(p, meta, prod.model.n_states)
    settings = _policy_settings(p, meta)
    try:
        return LearnedPolicy(
            prod, arrays["alphas"], arrays["alpha_q"], arrays["alpha_action"],
            arrays["alpha_label"], arrays["node_beliefs"], arrays["node_q"], arrays["node_qr"],
            arrays["node_qp"], arrays["node_attractor"], **settings,
        )
    except PolicyError as e:
        raise PolicyError(f"{npz}: {e}") from None


#: The default of a required field (:func:`_policy_settings`).
_REQUIRED = object()

_ARRAYS = ("alphas", "alpha_q", "alpha_action", "alpha_label", "node_beliefs", "node_q",
           "node_qr", "node_qp", "node_attractor")


def _policy_arrays(p: Path, meta: dict[str, Any], n_states: int
                   ) -> tuple[Path, dict[str, np.ndarray]]:
    """The npz a policy file names (beside it, read without unpickling) and its arrays,
    checked for presence, numeric types and the shapes that depend on the model."""
    name = meta.get("arrays", p.with_suffix(".npz").name)
    # A file beside the policy only: a path in a policy file must not reach elsewhere.
    if not isinstance(name, str) or not name or Path(name).name != name or name in (".", ".."):
        raise PolicyError(f"{p}: field 'arrays' must name a file beside the policy, got "
                          f"{name!r}")
    npz = p.with_name(name)
    try:
        with np.load(npz, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except (OSError, ValueError, EOFError, NotImplementedError, zipfile.BadZipFile,
            zlib.error) as e:
        # a damaged npz: not a zip, a bad member, truncated or corrupt compressed data, or
        # flags zipfile does not support (encryption, compression method, version)
        reason = " ".join(str(e).split()) or type(e).__name__
        raise PolicyError(f"{npz}: cannot read the policy's arrays: {reason}") from None
    missing = [k for k in _ARRAYS if k not in arrays]
    if missing:
        raise PolicyError(f"{npz}: missing arrays {', '.join(missing)}")
    for k in _ARRAYS:
        if arrays[k].dtype.kind not in "biuf":
            raise PolicyError(f"{npz}: array {k} has dtype {arrays[k].dtype}, not numbers")
    for k in ("alphas", "node_beliefs"):
        if arrays[k].ndim != 2 or arrays[k].shape[1] != n_states:
            raise PolicyError(f"{npz}: array {k} has shape {arrays[k].shape}, expected "
                              f"(n, {n_states})")
    return npz, arrays


def _policy_settings(p: Path, meta: dict[str, Any]) -> dict[str, Any]:
    """The policy's settings from its JSON fields, each converted, missing or bad ones named."""

    def setting(key: str, convert: Any, default: Any = _REQUIRED) -> Any:
        if key not in meta:
            if default is _REQUIRED:
                raise PolicyError(f"{p}: missing field {key!r}")
            return default
        try:
            return convert(meta[key])
        except (TypeError, ValueError, OverflowError):
            raise PolicyError(f"{p}: field {key!r} has a bad value {_short(meta[key])}") from None

    return dict(
        qp=setting("qp", str), tau=setting("tau", float), patience=setting("patience", int),
        unconstrained=setting("unconstrained", bool), tie=setting("tie", float, 0.0),
        loss_budget=setting("loss_budget", float, None),
        merge_decimals=setting("merge_decimals", int, KEY_DECIMALS),
        lookahead=setting("lookahead", bool, False), info=setting("info", dict, {}),
    )



__all__ = [
    "FORMAT",
    "VERSION",
    "LearnedPolicy",
    "TrackingController",
    "MERGE_DECIMALS",
    "belief_key",
    "node_key",
    "is_trivial",
    "ldba_fingerprint",
    "load_policy",
    "model_fingerprint",
]
