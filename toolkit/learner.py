"""The constrained learner of the paper's Algorithm 1, with the corrections of
``docs/corrections.md`` (sections 3 to 6).

It learns, on the product belief MDP of a POMDP and the LDBA of an iLTL formula,

* ``Q_p`` -- the maximal probability of the Büchi condition ``G F B x`` -- by default
  (``qp="auto"``) two-discount values while the sampled graph is open and the exact analysis
  once it is closed under the policy; explicitly either by **exact
  analysis of the sampled belief graph** (``qp="exact"``: the recorded product beliefs as the
  states of a finite MDP, accepting maximal end components, then maximal reachability; through
  :func:`verification.mdp.max_buchi`) or by the **two-discount scheme** of Bozkurt et al.
  (``qp="two-discount"``: reward ``1 - gamma_B`` and discount ``gamma_B`` on accepting steps,
  ``0`` and ``gamma`` elsewhere, solved on the same graph by policy iteration);
* ``Q_r`` -- discounted reward -- as alpha vectors ``Theta_{q, a}`` (eq. "piecewise linear"),
  tagged with the label region ``L(b)`` they were computed in (section 4), updated by the
  sample-based backup (eq. "theta update", in its back-projected form below) or, with
  ``mode="model-based"``, by the exact-expectation backup (the ``n -> infinity`` limit:
  point-based value iteration on the recorded beliefs);
* the lexicographic policy (section 6): ``A_safe(b, q) = {a : Q_p >= max Q_p - tau}`` (never
  empty) in the learner's graph; the executed policy admits a deficit above rounding noise
  only while its run has loss budget left (at most ``tau`` in all, so that small losses cannot
  compound), ``Q_r``-greedy among ``A_safe``, and the progress mechanism of section 3 (after
  ``patience`` steps without an accepting automaton state, the attractor action of the ``Q_p``
  analysis until one is visited); see :mod:`toolkit.learned`.

Algorithm 1, as implemented (one *iteration* = lines 9-16 for a batch of product beliefs):

1. the visited product beliefs are the current one of a trajectory from ``(p0, q0)`` plus
   restarts drawn uniformly from the recorded ones (line 16); a product belief seen for the first
   time is expanded under every enabled action (its successors are recorded);
2. at each, an action is chosen epsilon-greedily: with probability ``1 - epsilon`` the
   lexicographic action (``A_safe`` first), otherwise uniformly among the enabled actions
   (lines 10-11); the sample-based learner then draws ``n = samples`` more successors of that
   pair through the simulator (line 12, :class:`toolkit.sampler.ProductSampler`), which update
   the empirical law (eq. "empirical") and the record ``Xi`` of ``((b, q), a, (b', q'))``
   (eq. "record", line 14);
3. ``Q_p`` is recomputed on the sampled graph, then ``A_safe``; ``Q_r`` is swept by the backup
   (line 15) over every recorded pair until its Bellman residual is below ``precision`` (at
   most ``sweeps`` sweeps per iteration).

The run stops when it has converged -- the Bellman residual on the recorded beliefs is below
``precision``, ``A_safe`` and the attractor did not change for ``stable_iterations``
iterations, and no unexpanded product belief is reachable from ``(p0, q0)`` under the policy's
own actions -- or when ``max_iterations`` or ``max_seconds`` run out.

The backup. The paper's eq. "theta update" adds ``r + (gamma/n) sum_i argmax_theta theta . b'_i``,
whose product with ``b`` is *not* the value of eq. "qr update empirical" (the ``theta`` are
evaluated at ``b'_i``, not at ``b``). The vector with the right value at ``b`` is the
back-projection ``alpha = R_a + gamma sum_o (n_o / n) / P(o | b, a) * g_{a,o}`` with
``g_{a,o}(s) = sum_s' T(s, s') Z(s', o) theta_o(s')`` (``T``, ``Z`` and ``P(o | b, a)`` of the
Bayes filter's model): then ``alpha . b = b . R_a + (gamma/n) sum_i theta_i . b'_i`` exactly.
With exact probabilities ``n_o / n = P(o | b, a)`` it is the point-based backup of PBVI. The
successor's ``theta_o`` is the vector of the best action in ``A_safe`` at the successor's own
recorded belief: a vector computed at one belief and evaluated at another of the same label may
stand for a plan that leaves ``A_safe`` there, so values at recorded beliefs are taken from the
vectors computed at them (node-local), and the tagged vector sets serve other beliefs.

Epsilon-actions move ``q`` only: no reward and no discount (the belief sequence does not advance).
The rules that make ``A_safe`` and the policy from ``Q_p`` are a :class:`Rules` object
(``rules``, default: the corrected rules above), an extension point for experiments: the tests
state the paper's literal rules with one, to show that they fail.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import sys
import time
from collections.abc import Callable
from typing import Any, Literal, cast

import numpy as np
import scipy.sparse as sp
import scipy.sparse.csgraph as csg
import scipy.sparse.linalg as spla

from toolkit.checks import check_rng
from toolkit.errors import ModelError
from toolkit.learned import KEY_DECIMALS, MERGE_DECIMALS, TIE, LearnedPolicy, is_trivial
from toolkit.pbvi import mdp_values
from toolkit.product import Product
from toolkit.sampler import ProductSampler

log = logging.getLogger("iltl.learner")

#: frontier="auto": guidance begins where optimistic exploration has proven less than this.
_GUIDE_BELOW = 0.01
#: ... and not before this many iterations.
_GUIDE_ITERATIONS = 10
#: Q_r sweeps per iteration while the reachable frontier is not empty (warm-started).
_EXPLORE_SWEEPS = 5
#: Two-discount Q_p: value-iteration sweeps per iteration while exploring (warm-started).
_QP_SWEEPS = 50
#: Frontier nodes expanded per iteration (at least ``batch``), most likely first.
_EXPAND = 256

Mode = Literal["model-based", "sample-based"]
QpMethod = Literal["exact", "two-discount"]
Progress = Callable[[dict[str, Any]], None] | bool | None


@dataclasses.dataclass(frozen=True)
class LearnResult:
    """What :func:`learn` returns.

    ``graph_value`` and ``graph_satisfaction`` are the learner's own **estimates** of ``V_r``
    and ``V_p`` at ``(p0, q0)``: optima of its sampled belief graph (two-discount surrogates
    while ``qp`` is ``"two-discount"``), not figures of the returned policy. The policy is
    judged by the verifier (:func:`verification.report.verify_policy`, which ``iltl solve``
    runs): its satisfaction can be far below ``graph_satisfaction`` where the graph merges
    beliefs (``merged_beliefs``) or was cut short. ``records`` is ``|Xi|`` (recorded
    transitions, counting repeats), ``nodes`` the distinct recorded product beliefs,
    ``alpha_vectors`` the vectors kept after pruning, ``filter_model`` ``"given"`` or
    ``"estimated"``. ``converged`` says that the iteration converged *on the learner's graph*.
    ``merged_beliefs`` counts successor beliefs that were merged into a recorded node with a
    different belief (``merge_distance``: the largest max-norm difference).
    """

    policy: LearnedPolicy
    graph_value: float
    graph_satisfaction: float
    iterations: int
    alpha_vectors: int
    records: int
    nodes: int
    residual: float
    seconds: float
    converged: bool
    mode: str
    qp: str
    filter_model: str
    notes: tuple[str, ...] = ()
    history: tuple[dict[str, Any], ...] = ()
    merged_beliefs: int = 0
    merge_distance: float = 0.0

    def summary(self) -> str:
        return (f"{self.mode} learner ({self.qp} Q_p, {self.filter_model} filter): estimates on "
                f"its belief graph: value {self.graph_value:.6g}, satisfaction "
                f"{self.graph_satisfaction:.6g}; {self.iterations} iterations, {self.nodes} "
                f"beliefs, |Xi| = {self.records}, {self.alpha_vectors} alpha vectors, residual "
                f"{self.residual:.3g}, {self.seconds:.2f} s"
                + ("" if self.converged else " (not converged)"))


# -- the sampled belief graph ----------------------------------------------------------------


class _Graph:
    """Recorded product beliefs (nodes), expanded pairs and their successor frequencies."""

    def __init__(self, product: Product, decimals: int) -> None:
        self.product = product
        self.decimals = decimals
        S = product.model.n_states
        self.nA = product.n_actions
        self.B = np.zeros((16, S))
        self.q = np.zeros(16, dtype=np.int64)
        self.n = 0
        self.index: dict[tuple[int, int, bytes], int] = {}
        self.pair_of = np.full((16, self.nA), -1, dtype=np.int64)
        self.pair_node: list[int] = []
        self.pair_action: list[int] = []
        # per pair: (successor node, observation) -> [count, filter probability]; the
        # observation is part of the key because merged beliefs can share a node
        self.succ: list[dict[tuple[int, int], list[float]]] = []
        self.records = 0
        self.version = 0  # bumped on any change of nodes, pairs or counts
        self.merged = 0  # beliefs merged into a node whose belief differs
        self.merge_distance = 0.0

    def add(self, B: np.ndarray, Q: np.ndarray) -> np.ndarray:
        """Node ids of product beliefs ``(B[k], Q[k])``, new nodes for new keys
        (:func:`toolkit.learned.node_key`: ``q``, label and rounded belief)."""
        ids = np.empty(B.shape[0], dtype=np.int64)
        letters = self.product.letters(B) if B.shape[0] else np.zeros(0, dtype=np.int64)
        R = np.round(np.asarray(B, dtype=float), self.decimals) + 0.0
        for k, (b, q) in enumerate(zip(B, Q, strict=True)):
            key = (int(q), int(letters[k]), R[k].tobytes())
            i = self.index.get(key)
            if i is None:
                i = self.n
                if i == self.B.shape[0]:
                    self.B = np.concatenate([self.B, np.zeros_like(self.B)])
                    self.q = np.concatenate([self.q, np.zeros_like(self.q)])
                    self.pair_of = np.concatenate(
                        [self.pair_of, np.full_like(self.pair_of, -1)])
                self.B[i] = np.round(b, 15)
                self.q[i] = int(q)
                self.index[key] = i
                self.n += 1
                self.version += 1
            else:
                d = float(np.max(np.abs(self.B[i] - b))) if b.size else 0.0
                if d > 1e-12:  # rounding noise aside, a different belief shares this node
                    self.merged += 1
                    self.merge_distance = max(self.merge_distance, d)
            ids[k] = i
        return ids

    @property
    def n_pairs(self) -> int:
        return len(self.pair_node)

    def pair(self, node: int, action: int) -> int:
        p = int(self.pair_of[node, action])
        if p < 0:
            p = self.n_pairs
            self.pair_of[node, action] = p
            self.pair_node.append(int(node))
            self.pair_action.append(int(action))
            self.succ.append({})
            self.version += 1
        return p

    def expanded(self, node: int) -> bool:
        return bool((self.pair_of[node] >= 0).any())

    def record(self, pairs: np.ndarray, succ: np.ndarray, counts: np.ndarray,
               fprob: np.ndarray, obs: np.ndarray, exact: bool) -> None:
        for p, j, c, f, o in zip(pairs, succ, counts, fprob, obs, strict=True):
            d = self.succ[int(p)]
            if exact:
                d[(int(j), int(o))] = [float(c), float(f)]
            else:
                e = d.setdefault((int(j), int(o)), [0.0, float(f)])
                e[0] += float(c)
        self.records += int(round(float(np.sum(counts)))) if not exact else len(pairs)
        self.version += 1

    def arrays(self) -> tuple[np.ndarray, ...]:
        """Flattened successors: pair, successor node, weight (frequency), filter probability
        ``P(o | b, a)``, observation."""
        P, J, W, F, Ob = [], [], [], [], []
        for p, d in enumerate(self.succ):
            if not d:
                continue
            tot = sum(v[0] for v in d.values())
            for (j, o), (c, f) in d.items():
                P.append(p)
                J.append(j)
                W.append(c / tot)
                F.append(f)
                Ob.append(o)
        return (np.asarray(P, dtype=np.int64), np.asarray(J, dtype=np.int64),
                np.asarray(W, dtype=float), np.asarray(F, dtype=float),
                np.asarray(Ob, dtype=np.int64))


# -- Q_p on the sampled graph ----------------------------------------------------------------


def _graph_mdp(g: _Graph, arrs: tuple[np.ndarray, ...],
               optimistic: bool,
               proxy: np.ndarray | None = None,
               heuristic: np.ndarray | None = None) -> tuple[Any, np.ndarray, np.ndarray]:
    """The sampled graph as a :class:`verification.mdp.FiniteMDP` with one extra absorbing state
    standing for the unexpanded beliefs: accepting while exploring (``optimistic``, so that the
    greedy policy is drawn to what it does not know yet), non-accepting for the final values.
    With ``proxy``, an unexpanded belief moves to its proxy (the nearest expanded belief) instead.
    With ``heuristic`` (and ``optimistic``), unexpanded node ``i`` is worth ``heuristic[i]``:
    it moves to the accepting sink with that probability and to a rejecting one otherwise.
    Returns ``(mdp, choice_of_pair, pair_of_choice)``."""
    from toolkit.finite_mdp import FiniteMDP

    N = g.n
    P, J, W = arrs[0], arrs[1], arrs[2]
    pair_node = np.asarray(g.pair_node, dtype=np.int64)
    pair_action = np.asarray(g.pair_action, dtype=np.int64)
    order = np.lexsort((pair_action, pair_node))
    counts = np.bincount(pair_node, minlength=N)
    frontier = np.flatnonzero(counts == 0)
    n_ch_node = np.maximum(counts, 1)
    row_start = np.concatenate([[0], np.cumsum(np.append(n_ch_node, 1))]).astype(np.int64)
    choice_of_pair = np.empty(g.n_pairs, dtype=np.int64)
    # choices of node i: its pairs in action order, at row_start[i] ...
    pos = row_start[pair_node[order]] + (np.arange(order.size) - np.concatenate(
        [[0], np.cumsum(counts)])[pair_node[order]])
    choice_of_pair[order] = pos
    n_choices = int(row_start[-1])
    if optimistic and heuristic is not None:
        # two sinks: N accepting, N + 1 rejecting; frontier node i splits h_i : 1 - h_i
        row_start = np.append(row_start, n_choices + 1)
        h = np.clip(heuristic[frontier], 0.0, 1.0)
        rows = np.concatenate([choice_of_pair[P], row_start[frontier], row_start[frontier],
                               [n_choices - 1, n_choices]])
        cols = np.concatenate([J, np.full(frontier.size, N), np.full(frontier.size, N + 1),
                               [N, N + 1]])
        vals = np.concatenate([W, h, 1.0 - h, [1.0, 1.0]])
        T = sp.csr_array((vals, (rows, cols)), shape=(n_choices + 1, N + 2))
        T.sum_duplicates()
        T.eliminate_zeros()
        labels = np.full(n_choices + 1, -1, dtype=np.int64)
        labels[choice_of_pair] = pair_action
        pair_of_choice = np.full(n_choices + 1, -1, dtype=np.int64)
        pair_of_choice[choice_of_pair] = np.arange(g.n_pairs)
        acc = np.append(np.asarray(g.product.is_accepting(g.q[:N]), dtype=bool), [True, False])
        return FiniteMDP(T, row_start, acc, labels), choice_of_pair, pair_of_choice
    rows = np.concatenate([choice_of_pair[P], row_start[frontier], [n_choices - 1]])
    fr_to = np.full(frontier.size, N)
    if proxy is not None:
        fr_to = np.where(proxy[frontier] >= 0, proxy[frontier], N)
    cols = np.concatenate([J, fr_to, [N]])
    vals = np.concatenate([W, np.ones(frontier.size), [1.0]])
    T = sp.csr_array((vals, (rows, cols)), shape=(n_choices, N + 1))
    T.sum_duplicates()
    labels = np.full(n_choices, -1, dtype=np.int64)
    labels[choice_of_pair] = pair_action
    pair_of_choice = np.full(n_choices, -1, dtype=np.int64)
    pair_of_choice[choice_of_pair] = np.arange(g.n_pairs)
    acc = np.append(np.asarray(g.product.is_accepting(g.q[:N]), dtype=bool), optimistic)
    return FiniteMDP(T, row_start, acc, labels), choice_of_pair, pair_of_choice


def state_satisfaction(product: Product, discount: float | None = None,
                       gamma_b: float = 0.99) -> np.ndarray:
    """``V(s, q)``: the best probability of the Büchi condition on the fully observable product,
    with each state labelled as its point-mass belief (``L(delta_s)``), shape ``(S, n_q)``.

    With ``discount``: instead, the two-discount value (reward ``1 - gamma_b`` and discount
    ``gamma_b`` at accepting states, ``discount`` elsewhere), about ``discount ** d`` for a state
    ``d`` steps from acceptance, so that it says how far acceptance is, not only whether.

    Not a bound for beliefs (a mixture's label is not its states' labels); the learner uses
    ``b . V(., q)`` as the value of unexpanded beliefs while it explores, so that the search
    heads for acceptance (as ``b . V_MDP`` guides the reward), instead of counting every
    unexplored belief as accepting."""
    from toolkit.finite_mdp import FiniteMDP, max_buchi

    model, ldba = product.model, product.ldba
    S, nq, A = model.n_states, ldba.n_states, product.n_model_actions
    # the point masses' labels, 1024 at a time (never the whole S x S identity)
    letters = np.concatenate([product.letters(np.eye(min(1024, S - k), S, k))
                              for k in range(0, S, 1024)])
    eps = [product.epsilon_actions_at(q) for q in range(nq)]
    n_ch = np.append(np.tile([A + len(e) for e in eps], S), 1)
    row_start = np.concatenate([[0], np.cumsum(n_ch)]).astype(np.int64)
    sink = S * nq
    rows, cols, vals = [np.array([row_start[sink]])], [np.array([sink])], [np.ones(1)]
    for q in range(nq):
        qn = ldba.step_batch(np.full(S, q), letters)  # delta(q, L(delta_s)) for every s
        for a in range(A):
            T = sp.coo_array(model.T[a]) if sp.issparse(model.T[a]) else \
                sp.coo_array(np.asarray(model.T[a]))
            r, c = np.asarray(T.row), np.asarray(T.col)
            rows.append(row_start[r * nq + q] + a)
            cols.append(np.where(qn[r] >= 0, c * nq + qn[r], sink))
            vals.append(np.asarray(T.data, dtype=float))
        for k, e in enumerate(eps[q]):
            dst = product.epsilon_actions[e - A][1]
            rows.append(row_start[np.arange(S) * nq + q] + A + k)
            cols.append(np.arange(S) * nq + dst)
            vals.append(np.ones(S))
    Tm = sp.csr_array((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                      shape=(int(row_start[-1]), sink + 1))
    acc = np.append(np.tile(np.asarray(product.is_accepting(np.arange(nq)), dtype=bool), S),
                    False)
    if discount is not None and not 0 < discount < 1:
        raise ModelError(f"discount = {discount!r}: must lie strictly between 0 and 1")
    mdp = FiniteMDP(Tm, row_start, acc)
    V = max_buchi(mdp)[0] if discount is None else _two_discount(mdp, discount, gamma_b)[0]
    return np.asarray(V[:sink], dtype=float).reshape(S, nq)


def _two_discount(mdp: Any, gamma: float, gamma_b: float, max_iterations: int = 200,
                  V0: np.ndarray | None = None,
                  sweeps: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Bozkurt et al.'s two-discount values on a finite MDP: reward ``1 - gamma_B`` and discount
    ``gamma_B`` on accepting states, ``0`` and ``gamma`` elsewhere.

    With ``sweeps > 0``: that many value-iteration sweeps from ``V0`` (warm start; used while the
    graph still grows). Otherwise policy iteration with exact sparse solves, started from the
    greedy choice of ``V0`` when given. Returns ``(V, Q)`` over states and choices."""
    n = mdp.n_states
    T = mdp.transitions
    cs = mdp.choice_state
    acc = mdp.accepting[cs]
    r = np.where(acc, 1.0 - gamma_b, 0.0)
    d = np.where(acc, gamma_b, gamma)
    rs = mdp.row_start
    if sweeps > 0:
        V = np.zeros(n) if V0 is None else np.asarray(V0, dtype=float)
        for _ in range(sweeps):
            V = np.maximum.reduceat(r + d * (T @ V), rs[:-1])
        return V, r + d * (T @ V)
    choice = rs[:-1].copy()
    if V0 is not None:
        Q0 = r + d * (T @ V0)
        best0 = np.maximum.reduceat(Q0, rs[:-1])
        idx = np.flatnonzero(Q0 >= best0[cs] - 1e-12)[::-1]
        choice[cs[idx]] = idx
    V = np.zeros(n)
    for _ in range(max_iterations):
        Pp = T[choice]
        A = sp.eye(n, format="csc") - sp.diags_array(d[choice]) @ Pp
        V = spla.spsolve(sp.csc_matrix(A), r[choice])
        Q = r + d * (T @ V)
        best = np.maximum.reduceat(Q, rs[:-1])
        # switch only on a clear improvement, to the first best choice
        new = choice.copy()
        improve = best > Q[choice] + 1e-12
        if not improve.any():
            break
        isbest = Q >= best[cs] - 1e-12
        first = np.full(n, -1, dtype=np.int64)
        idx = np.flatnonzero(isbest)[::-1]
        first[cs[idx]] = idx
        new[improve] = first[improve]
        choice = new
    return np.asarray(V), np.asarray(r + d * (T @ V))


# -- the learner -----------------------------------------------------------------------------


class _Learner:
    def __init__(self, product: Product, cfg: LearnerConfig, qp: str,
                 rng: np.random.Generator) -> None:
        assert cfg.patience is not None and cfg.merge_decimals is not None
        self.product = product
        self.mode = cfg.mode
        self.qp = qp
        self.samples = cfg.samples
        self.tau = cfg.tau_of(qp)
        self.epsilon = cfg.epsilon
        self.gamma_p = cfg.gamma
        self.gamma_b = cfg.gamma_b
        self.patience = cfg.patience
        self.rules = cfg.rules
        self.rng = rng
        self.sampler = ProductSampler(product, filter_model=cfg.filter_model, rng=rng,
                                      prior=cfg.prior, samples_per_pair=cfg.estimate_samples)
        self.f = self.sampler.filter
        self.g = _Graph(product, cfg.merge_decimals)
        self.A = product.n_model_actions
        self.nA = product.n_actions
        self.gamma = float(self.f.discount)
        self.lb = float(np.min(self.f.R)) / (1.0 - self.gamma)
        self.ub = float(np.max(self.f.R)) / (1.0 - self.gamma)
        self.tie = 0.0  # set by learn() from the precision
        # the fully observable MDP's values (an upper bound of the POMDP's at every belief),
        # iterated up from 0 to within about 1e-9 of the optimum
        self.v_mdp = mdp_values(self.f, tol=1e-9 * (1.0 - self.gamma),
                                initial=np.zeros(self.f.n_states)).max(axis=0)
        # ... and the satisfaction of the fully observable product (labels of point masses),
        # the value of unexpanded beliefs while exploring (a heuristic, not a bound)
        self.vp_state: np.ndarray | None = None
        self.guide_discount = cfg.guide_discount
        self.guided_at: float | None = None  # seconds into the run when guidance began
        if cfg.frontier == "state-mdp":
            self.guide(0.0, restart=False)
        self._plan_cache: tuple[Any, ...] = ()
        self._plan_version = -1
        self.exploring = True  # two-discount Q_p: warm value iteration, exact solves at the end
        self.optimistic = True  # unexpanded beliefs: best case while exploring, worst at the end
        self.use_proxy = False  # ... or, after a run cut short, valued like their nearest belief
        self._forget_values()
        # where exploration starts: (p0, q0), then beliefs added by LearnerSession.add_beliefs
        # (the verifier's counterexamples), weighted by how likely the policy reaches them
        self.roots = np.zeros(1, dtype=np.int64)
        self.root_weights = np.ones(1)

    def guide(self, seconds: float, restart: bool = True) -> None:
        """From now on, unexpanded beliefs are worth ``b . V(., q)``: :func:`state_satisfaction`
        discounted by ``guide_discount`` on the filter's model (the sample-based learner with an
        estimated filter never reads the simulator's T); with ``restart``, exploration begins
        again from the roots (:meth:`restart`)."""
        from toolkit.product import product as make_product

        p = self.product
        filt = p if self.f is p.model else make_product(self.f, p.ldba)
        self.vp_state = state_satisfaction(filt, self.guide_discount, self.gamma_b)
        self.guided_at = seconds
        if restart:
            self.restart()

    def restart(self) -> None:
        """A fresh graph holding only the roots of exploration (their weights kept): what
        optimism explored breadth-first would slow every later backup, and its values sit at
        1."""
        old = self.g
        self.g = _Graph(self.product, old.decimals)
        self.g.records = old.records  # Xi counts every transition the learner has seen
        self.roots = self.g.add(old.B[self.roots], old.q[self.roots])
        self._forget_values()
        self.expand_nodes(self.roots)  # as a session begins: the roots expanded

    def _forget_values(self) -> None:
        """Per-node and per-pair values and the caches of the graph, empty (a new graph)."""
        self.proxy = np.zeros(0, dtype=np.int64)
        self.vec = np.zeros((0, self.product.model.n_states))
        self.qp_pair = np.zeros(0)
        self.attractor = np.zeros(0, dtype=np.int64)
        self.safe = np.zeros((0, self.nA), dtype=bool)
        self.vp = np.zeros(0)
        self._arrs: tuple[np.ndarray, ...] | None = None
        self._arrs_version = -1
        self._plan_version = -1

    def proven_satisfaction(self) -> float:
        """The best satisfaction from ``(p0, q0)`` on the graph so far, with unexpanded beliefs
        rejecting (what exploration has found, not what it hopes for)."""
        from toolkit.finite_mdp import max_buchi

        mdp = _graph_mdp(self.g, self.arrays(), False)[0]
        return float(max_buchi(mdp)[0][0])

    # -- expansion -----------------------------------------------------------------------------

    def arrays(self) -> tuple[np.ndarray, ...]:
        if self._arrs is None or self._arrs_version != self.g.version:
            self._arrs = self.g.arrays()
            self._arrs_version = self.g.version
        return self._arrs

    def sample_pairs(self, nodes: np.ndarray, actions: np.ndarray) -> None:
        """Expand (node, action) pairs: exact successors (model-based, once) or ``samples``
        simulator draws (sample-based, accumulating)."""
        g = self.g
        for a in np.unique(actions):
            sel = nodes[actions == a]
            if self.mode == "model-based" or a >= self.A:
                sel = np.array([i for i in sel if g.pair_of[i, a] < 0
                                or not g.succ[g.pair_of[i, a]]], dtype=np.int64)
                if sel.size == 0:
                    continue
                out = (self.sampler.exact(g.B[sel], g.q[sel], int(a)) if a < self.A else
                       self.sampler.sample(g.B[sel], g.q[sel], int(a), 1, self.rng))
                exact = True
            else:
                out = self.sampler.sample(g.B[sel], g.q[sel], int(a), self.samples, self.rng)
                exact = False
            pairs = np.array([g.pair(int(i), int(a)) for i in sel], dtype=np.int64)
            succ = g.add(out.beliefs, out.states)
            g.record(pairs[out.pair], succ, out.counts if not exact else out.probabilities,
                     out.filter_probabilities, out.observations, exact)

    def expand_nodes(self, nodes: np.ndarray) -> None:
        """First visit of product beliefs: every enabled action."""
        nodes = np.array([i for i in np.unique(nodes) if not self.g.expanded(int(i))],
                         dtype=np.int64)
        if nodes.size == 0:
            return
        ns, acts = [], []
        for i in nodes:
            for a in self.product.enabled_actions(int(self.g.q[i])):
                ns.append(int(i))
                acts.append(int(a))
        self.sample_pairs(np.asarray(ns, dtype=np.int64), np.asarray(acts, dtype=np.int64))

    # -- Q_p --------------------------------------------------------------------------------

    def update_qp(self) -> None:
        from toolkit.finite_mdp import max_buchi

        g = self.g
        arrs = self.arrays()
        heur = None
        if self.optimistic and self.vp_state is not None:
            qs = g.q[:g.n]
            heur = np.einsum("ns,ns->n", g.B[:g.n], self.vp_state[:, np.maximum(qs, 0)].T)
            heur[qs < 0] = 0.0  # the rejecting sink
        mdp, choice_of_pair, pair_of_choice = _graph_mdp(
            g, arrs, self.optimistic, self.proxy if self.use_proxy else None, heur)
        N = g.n
        own = self.rules.satisfaction(mdp)
        if own is not None:
            V, choice = own
            Q = mdp.transitions @ V
        elif self.qp == "exact":
            V, choice = max_buchi(mdp)
            Q = mdp.transitions @ V
        else:
            # warm start from the last values: the graph only grows, node ids are kept
            V0 = np.full(mdp.n_states, 1.0 if self.optimistic else 0.0)
            m = min(self.vp.size, N)
            V0[:m] = self.vp[:m]
            V0[N] = 1.0 if self.optimistic else 0.0
            V0[N + 1:] = 0.0  # the rejecting sink of heuristic frontier values
            V, Q = _two_discount(mdp, self.gamma_p, self.gamma_b, V0=V0 if m else None,
                                 sweeps=_QP_SWEEPS if self.exploring else 0)
            best = np.maximum.reduceat(Q, mdp.row_start[:-1])
            cs = mdp.choice_state
            idx = np.flatnonzero(Q >= best[cs] - 1e-12)[::-1]
            choice = np.full(mdp.n_states, -1, dtype=np.int64)
            choice[cs[idx]] = idx
        self.vp = np.asarray(V[:N], dtype=float)
        self.qp_pair = np.asarray(Q, dtype=float)[choice_of_pair]
        att = np.asarray(mdp.choice_labels, dtype=np.int64)[np.asarray(choice[:N], np.int64)]
        self.attractor = att
        # A_safe over recorded pairs (never empty where something was expanded)
        table = np.full((N, self.nA), np.nan)
        pn = np.asarray(g.pair_node, dtype=np.int64)
        pa = np.asarray(g.pair_action, dtype=np.int64)
        table[pn, pa] = self.qp_pair
        known = ~np.isnan(table)
        safe = known & self.rules.safe(table, known, self.tau)
        empty = ~safe.any(axis=1)
        safe[empty] = known[empty]
        self.safe = safe
        self.qp_table = table

    # -- Q_r --------------------------------------------------------------------------------

    def qr_values(self) -> np.ndarray:
        g = self.g
        pn = np.asarray(g.pair_node, dtype=np.int64)
        if self.vec.shape[0] < g.n_pairs:  # new pairs start at the pessimistic bound
            add = np.full((g.n_pairs - self.vec.shape[0], self.vec.shape[1]), self.lb)
            self.vec = np.concatenate([self.vec, add])
        return np.einsum("ps,ps->p", self.vec, g.B[pn])

    def greedy(self, qr_pair: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The lexicographic action and its pair at every node (-1: unexpanded)."""
        g = self.g
        N = g.n
        table = np.full((N, self.nA), -np.inf)
        pn = np.asarray(g.pair_node, dtype=np.int64)
        pa = np.asarray(g.pair_action, dtype=np.int64)
        table[pn, pa] = qr_pair
        masked = np.where(self.safe[:N], table, -np.inf)
        best = masked.max(axis=1)
        tol = np.maximum(self.tie, TIE * np.maximum(
            1.0, np.abs(np.where(np.isfinite(best), best, 0.0))))
        top = masked >= (best - tol)[:, None]
        act = np.argmax(top, axis=1)
        if self.rules.progress:
            att = self.attractor[:N]
            ok = att >= 0
            use = np.zeros(N, dtype=bool)
            use[ok] = top[np.flatnonzero(ok), att[ok]]
            act = np.where(use, att, act)
        act = np.where(np.isfinite(best), act, -1)
        pair = np.where(act >= 0, g.pair_of[np.arange(N), np.maximum(act, 0)], -1)
        return act, pair

    def _plan(self) -> tuple[Any, ...]:
        """Per-action gather/scatter structures of the backup, rebuilt when the graph changes."""
        if self._plan_version == self.g.version:
            return self._plan_cache
        g = self.g
        P, J, W, F, obs_of = self.arrays()
        pa = np.asarray(g.pair_action, dtype=np.int64)
        parts = []
        done = np.zeros(g.n_pairs, dtype=bool)
        for a in (np.unique(pa[P]) if P.size else []):
            rows = np.flatnonzero(pa[P] == a)
            pairs = P[rows]
            done[pairs] = True
            if a >= self.A:
                parts.append((int(a), rows, pairs, None, None))
                continue
            zc = self.f.Z[a][:, obs_of[rows]].T  # (M, S'): Z(s', o) for each successor row
            c = self.gamma * W[rows] / np.where(F[rows] > 0, F[rows], 1.0)
            upair, local = np.unique(pairs, return_inverse=True)
            M = sp.csr_array((c, (local, np.arange(rows.size))), shape=(upair.size, rows.size))
            parts.append((int(a), rows, upair, zc, M))
        self._plan_cache = (J, parts, done, np.asarray(g.pair_node, dtype=np.int64))
        self._plan_version = g.version
        return self._plan_cache

    def sweep(self) -> float:
        """One backup of every recorded pair (eq. "theta update", back-projected form)."""
        qr_old = self.qr_values()
        _, best_pair = self.greedy(qr_old)
        J, parts, done, pn = self._plan()
        bp = best_pair[J]
        src = J  # the node whose belief the successor's vector belongs to
        if self.use_proxy:
            px = self.proxy[J]
            by_proxy = (bp < 0) & (px >= 0)
            bp = np.where(by_proxy, best_pair[np.maximum(px, 0)], bp)
            src = np.where(by_proxy, px, J)
        # unexpanded successors: the fully observable MDP's value vector while exploring (an
        # upper bound of the POMDP value that still points the way, unlike the constant
        # max r / (1 - gamma)), the lower bound for the final values
        succ_vec = np.where((bp >= 0)[:, None], self.vec[np.maximum(bp, 0)],
                            self.v_mdp[None, :] if self.optimistic else self.lb)
        if self.mode == "sample-based":
            # an empirical vector, (n_o / n) / P(o | b, a) * g_{a,o}, is exact at its own belief
            # only and can grow without bound elsewhere: pass on its value there, as a flat
            # vector (the backup at the recorded belief is unchanged)
            val = np.einsum("ms,ms->m", succ_vec, self.g.B[src])
            succ_vec = np.broadcast_to(val[:, None], succ_vec.shape)
        new = self.vec.copy()
        for a, rows, pairs, zc, M in parts:
            if zc is None:  # epsilon: the successor's value, no reward, no discount
                new[pairs] = succ_vec[rows]
                continue
            G = succ_vec[rows] * zc  # (M, S') in s' space
            G = np.asarray(self.f.T[a] @ G.T).T  # back-projection to s space
            new[pairs] = self.f.R[a][None, :] + np.asarray(M @ G)
        self.vec = np.where(done[:, None], new, self.vec)
        qr_new = np.einsum("ps,ps->p", self.vec, self.g.B[pn])
        return float(np.max(np.abs(qr_new - qr_old))) if qr_new.size else 0.0

    def compute_proxy(self) -> None:
        """For every unexpanded node, the nearest expanded node (Euclidean distance) with the
        same ``q``, preferring the same label; -1 where there is none."""
        g = self.g
        N = g.n
        pn = np.asarray(g.pair_node, dtype=np.int64)
        expanded = np.bincount(pn, minlength=N) > 0
        proxy = np.where(expanded, np.arange(N), -1)
        letters = g.product.letters(g.B[:N])
        B = g.B[:N]
        sq = np.einsum("ns,ns->n", B, B)
        fr = np.flatnonzero(~expanded)
        for q in np.unique(g.q[fr]):
            cand = np.flatnonzero(expanded & (g.q[:N] == q))
            if cand.size == 0:
                continue
            rows = fr[g.q[fr] == q]
            for start in range(0, rows.size, 256):
                r = rows[start:start + 256]
                d = sq[r][:, None] + sq[cand][None, :] - 2.0 * (B[r] @ B[cand].T)
                d = d + 10.0 * (letters[r][:, None] != letters[cand][None, :])
                proxy[r] = cand[np.argmin(d, axis=1)]
        self.proxy = proxy

    # -- policy -------------------------------------------------------------------------------

    def reachable_frontier(self, act: np.ndarray) -> np.ndarray:
        """Unexpanded nodes reachable from the root under the policy's actions (greedy and
        attractor), most likely first: ordered by their discounted visit frequency from the
        root under those actions (the trajectory-based exploration of Algorithm 1, in
        expectation), then by age."""
        g = self.g
        P, J, W = self.arrays()[:3]
        N = g.n
        used = np.zeros(g.n_pairs, dtype=bool)
        ok = act >= 0
        used[g.pair_of[np.flatnonzero(ok), act[ok]]] = True
        att = self.attractor[:N] if self.attractor.size == N else np.full(N, -1)
        ok2 = att >= 0
        used[g.pair_of[np.flatnonzero(ok2), att[ok2]]] = True
        pn = np.asarray(g.pair_node, dtype=np.int64)
        e = used[P]
        # one extra node N leads to every root, so that one search finds what they reach
        roots = self.roots
        G = sp.csr_array((np.concatenate([W[e], np.ones(roots.size)]),
                          (np.concatenate([pn[P[e]], np.full(roots.size, N)]),
                           np.concatenate([J[e], roots]))), shape=(N + 1, N + 1))
        seen = np.zeros(N + 1, dtype=bool)
        seen[csg.breadth_first_order(G, N, directed=True, return_predecessors=False)] = True
        seen = seen[:N]
        G = sp.csr_array(G[:N][:, :N])
        expanded = np.bincount(pn, minlength=N) > 0
        frontier = np.flatnonzero(seen & ~expanded)
        if frontier.size <= 1:
            return frontier
        # row-normalised (greedy and attractor may both be used), then a truncated
        # discounted occupancy from the root
        rs = np.asarray(G.sum(axis=1)).ravel()
        Gt = (sp.diags_array(np.where(rs > 0, 1.0 / np.where(rs > 0, rs, 1.0), 0.0)) @ G).T
        Gt = sp.csr_array(Gt)
        x = np.zeros(N)
        np.add.at(x, self.roots, self.root_weights)
        occ = x.copy()
        for _ in range(64):
            x = self.gamma * (Gt @ x)
            occ += x
            if x.sum() < 1e-12:
                break
        return frontier[np.lexsort((frontier, -occ[frontier]))]



class Rules:
    """How the learner makes ``A_safe`` and its policy from ``Q_p``: by default the corrected
    rules of ``docs/corrections.md`` (sections 3 and 6), the default of ``LearnerConfig.rules``.

    * :meth:`satisfaction` -- ``Q_p`` on the sampled graph; ``None`` (here) for the configured
      method (``qp``: exact analysis or two-discount values);
    * :meth:`safe` -- ``A_safe`` at the recorded beliefs: ``Q_p >= max Q_p - tau``;
    * ``progress`` -- whether ``Q_r`` ties are broken toward the attractor action;
    * ``policy_class`` -- the class of the returned policy, whose
      :meth:`~toolkit.learned.LearnedPolicy.admits` and
      :attr:`~toolkit.learned.LearnedPolicy.makes_progress` are the executed policy's rules;
    * ``name`` -- the ``Q_p`` method reported (``LearnResult.qp``, ``LearnedPolicy.qp``);
      ``None``: the method's own name;
    * ``delegate_unconstrained`` -- whether the formula ``true`` (model-based, given filter)
      may go to :func:`toolkit.pbvi.solve_unconstrained`, which knows nothing of these rules.

    An extension point for experiments with other rules: subclass it and pass an instance as
    ``learn(..., rules=...)``. The tests state the paper's literal rules this way
    (``tests/literal_rules.py``), to show that they fail.
    """

    name: str | None = None
    progress: bool = True
    delegate_unconstrained: bool = True
    policy_class: type[LearnedPolicy] = LearnedPolicy

    def satisfaction(self, mdp: Any) -> tuple[np.ndarray, np.ndarray] | None:
        """``(V, choice)`` on the sampled graph as a :class:`toolkit.finite_mdp.FiniteMDP`
        (``mdp.accepting``: the accepting nodes, and the extra state of the unexpanded beliefs
        while it counts as accepting), as :func:`toolkit.finite_mdp.max_buchi` returns them; or
        ``None`` for the configured ``Q_p`` method."""
        return None

    def safe(self, table: np.ndarray, known: np.ndarray, tau: float) -> np.ndarray:
        """``A_safe`` as a mask over ``table`` (``Q_p`` of the recorded nodes x product actions,
        ``nan`` where ``known`` is false); the learner keeps the known entries of it and falls
        back to all known actions where none is safe."""
        best = np.where(known.any(axis=1), np.nanmax(np.where(known, table, -np.inf), axis=1),
                        0.0)
        return np.asarray(np.nan_to_num(table, nan=-np.inf) >= best[:, None] - tau)

    def __repr__(self) -> str:
        return f"{type(self).__name__}()"


@dataclasses.dataclass(frozen=True)
class LearnerConfig:
    """The learner's options (see :func:`learn` for each); ``None`` means the default that
    depends on the mode, the ``Q_p`` method or the budget."""

    mode: str = "model-based"
    qp: str = "auto"
    filter_model: str = "given"
    samples: int = 100
    tau: float | None = None
    epsilon: float = 0.1
    batch: int = 8
    max_iterations: int = 10_000
    max_seconds: float = 60.0
    max_nodes: int | None = None
    precision: float = 1e-6
    sweeps: int = 50
    stable_iterations: int = 3
    min_iterations: int = 1
    prune: str = "pointwise"
    gamma: float = 0.99999
    gamma_b: float = 0.99
    patience: int | None = None
    rules: Rules = dataclasses.field(default_factory=Rules)
    prior: float = 1e-3
    estimate_samples: int = 200
    merge_decimals: int | None = None
    log_every: int = 50
    frontier: str = "auto"
    guide_discount: float = 0.95
    guide_after: float = 0.1

    def tau_of(self, method: str) -> float:
        """``A_safe``'s tolerance for a ``Q_p`` method."""
        return self.tau if self.tau is not None else (1e-6 if method == "exact" else 1e-3)

    def resolved(self, discount: float) -> LearnerConfig:
        """The configuration checked, with every default filled in (``ModelError`` names the
        first bad option)."""
        c = self
        for ok, msg in (
            (c.mode in ("model-based", "sample-based"),
             f"mode = {c.mode!r}: use 'model-based' or 'sample-based'"),
            (c.qp in ("auto", "exact", "two-discount"),
             f"qp = {c.qp!r}: use 'auto', 'exact' or 'two-discount'"),
            (c.prune in ("pointwise", "lp"), f"prune = {c.prune!r}: use 'pointwise' or 'lp'"),
            (0.0 <= c.epsilon <= 1.0, f"epsilon = {c.epsilon!r}: must lie in [0, 1]"),
            (c.merge_decimals is None or 0 <= c.merge_decimals <= 15,
             f"merge_decimals = {c.merge_decimals!r}: use 0..15"),
            (c.samples >= 1, f"samples = {c.samples!r}: must be positive"),
            (0 < c.gamma_b < 1 and 0 < c.gamma < 1,
             "gamma and gamma_b must lie strictly between 0 and 1"),
            (0 < discount < 1,
             f"the learner needs a discount in (0, 1), the model has {discount}"),
            (c.tau is None or c.tau >= 0, f"tau = {c.tau!r}: must be non-negative"),
            (c.max_nodes is None or c.max_nodes >= 1,
             f"max_nodes = {c.max_nodes!r}: must be positive"),
            (isinstance(c.rules, Rules), f"rules = {c.rules!r}: must be a toolkit.learner.Rules"),
            (c.frontier in ("auto", "state-mdp", "accepting"),
             f"frontier = {c.frontier!r}: use 'auto', 'state-mdp' or 'accepting'"),
            (0 < c.guide_discount < 1,
             f"guide_discount = {c.guide_discount!r}: must lie strictly between 0 and 1"),
            (0 <= c.guide_after <= 1, f"guide_after = {c.guide_after!r}: must lie in [0, 1]"),
        ):
            if not ok:
                raise ModelError(msg)
        # the sample-based vector (n_o / n) / P(o | b, a) * g_{a,o} is exact at its own belief
        # only; evaluated at another belief of a merged node it can grow without bound
        merge = c.merge_decimals if c.merge_decimals is not None else (
            MERGE_DECIMALS if c.mode == "model-based" else KEY_DECIMALS)
        # about what the backups can sweep in the time budget
        nodes = c.max_nodes if c.max_nodes is not None else int(
            min(200_000, max(2_000, 800 * c.max_seconds)))
        patience = c.patience if c.patience is not None else int(
            min(100_000, math.ceil(math.log(1e-4) / math.log(discount))))
        return dataclasses.replace(c, merge_decimals=merge, max_nodes=nodes, patience=patience)


def learn(product: Product, config: LearnerConfig | None = None, *,
          rng: np.random.Generator, progress: Progress = None, **options: Any) -> LearnResult:
    """Learn a lexicographic policy for ``product`` (Algorithm 1; module docstring).

    ``mode``: ``"model-based"`` (exact-expectation backups with the given model) or
    ``"sample-based"`` (``samples`` simulator draws per visit, eq. "empirical"). ``qp``:
    ``"exact"``, ``"two-discount"`` (with ``gamma`` and ``gamma_b``) or ``"auto"`` (default:
    two-discount while the sampled graph is open, exact once it is closed under the policy).
    ``filter_model``: ``"given"`` or ``"estimated"`` (Dirichlet ``prior``, ``estimate_samples``
    draws per pair).
    The options are the fields of :class:`LearnerConfig`, given as ``config`` or as keywords
    (keywords override the config). ``tau`` is the ``A_safe`` tolerance a step (default
    ``1e-6`` for exact ``Q_p``, ``1e-3`` for two-discount values, whose spread among
    value-preserving actions is of order ``1 - gamma_b`` times the delay); the executed
    policy's loss budget per run is ``tau`` (exact) or ``10 * tau`` (two-discount): a run
    spends its choices' ``Q_p`` deficits from it and then keeps to deficits of rounding size
    (:meth:`toolkit.learned.LearnedPolicy.controller`). ``patience`` (default: steps after
    which the discount factor is below ``1e-4``) is the progress switch. ``prune``:
    ``"pointwise"`` (witnesses:
    the recorded beliefs, rem:1/rem:2) or ``"lp"`` (exact LP dominance), within each
    ``(q, a, label)`` group. ``progress``: ``True`` for a progress bar and log lines on
    stderr, or a function called with each log record (a dict); log records go to the
    ``iltl.learner`` logger every ``log_every`` iterations. ``merge_decimals``: product beliefs with
    the same ``q`` and label, equal after rounding to so many decimals, are one recorded node
    (default 2 in model-based mode: finite belief sets with beliefs further apart are kept
    exactly; a continuous belief space gets a graph with the closed loops that ``Q_p`` needs, at
    the price of an approximation; default 9 in sample-based mode, whose backed-up vectors are
    exact only at their own belief). ``max_nodes`` defaults to ``800 * max_seconds`` (2,000 to
    200,000).

    ``rules``: a :class:`Rules` (default: the corrected rules; an extension point).
    ``frontier``: what an unexpanded belief is worth while the learner explores:
    ``"accepting"``: 1, every unknown belief counts as accepting (optimism: a breadth-first
    search in effect); ``"state-mdp"``: ``b . V(., q)`` with :func:`state_satisfaction` of the
    filter's model discounted by ``guide_discount`` (default 0.95), a heuristic that heads the
    search for acceptance where it lies deep; ``"auto"`` (default): accepting until
    ``guide_after`` (default 0.1) of ``max_seconds`` has passed, then state-mdp if the graph so
    far proves a satisfaction below 0.01 from ``(p0, q0)`` (unexpanded beliefs rejecting), so
    that optimism is kept where it finds acceptance (the notes say when guidance began). The
    heuristic trusts the fully observable product, which knows its state: on tasks that need
    information first it verified lower than optimism (localise, 60 s: 0.61 against 0.92; Tag);
    on the reach-avoid grid, where optimism proves nothing in 120 s, its policies verified
    between 0.01 and 0.93 against 0.26 to 0.29, and Monte Carlo puts them near 0.98
    (``docs/learner.md``). The switch starts exploration again from its roots: a
    :class:`LearnerSession` keeps its graph from round to round except at this switch, which
    happens at most once.

    For the trivial constraint (formula ``true``) in model-based mode the work is delegated to
    :func:`toolkit.pbvi.solve_unconstrained`, so that values match ordinary POMDP values
    (unless ``rules`` says otherwise: :attr:`Rules.delegate_unconstrained`).
    """
    t0 = time.perf_counter()
    cfg = _configured(product, config, rng, options, "learn")
    if _delegated(product, cfg):
        emit = _emitter(progress, cfg.max_iterations, cfg.max_seconds)
        return _unconstrained(product, cfg, rng, progress, emit, t0)
    return LearnerSession(product, cfg, rng=rng, progress=progress, _t0=t0).run(cfg.max_seconds)


def _configured(product: Product, config: LearnerConfig | None, rng: Any,
                options: dict[str, Any], what: str) -> LearnerConfig:
    if not isinstance(product, Product):
        raise ModelError(f"{what} needs a toolkit.product.Product, got "
                         f"{type(product).__name__}")
    try:
        cfg = dataclasses.replace(config or LearnerConfig(), **options)
    except TypeError as e:
        raise ModelError(f"{what}: {e}") from None
    check_rng(rng, ModelError)
    return cfg.resolved(float(product.model.discount))


def _delegated(product: Product, cfg: LearnerConfig) -> bool:
    """Whether :func:`learn` hands the work to the unconstrained solver (formula ``true``)."""
    return (is_trivial(product) and cfg.mode == "model-based" and cfg.filter_model == "given"
            and cfg.rules.delegate_unconstrained)


def delegated(product: Product, config: LearnerConfig | None = None, **options: Any) -> bool:
    """Whether :func:`learn` with these options hands the work to the unconstrained solver
    (the formula ``true`` in model-based mode); :class:`LearnerSession` refuses those."""
    try:
        cfg = dataclasses.replace(config or LearnerConfig(), **options)
    except TypeError as e:
        raise ModelError(f"learn: {e}") from None
    return _delegated(product, cfg)


class LearnerSession:
    """Algorithm 1 in rounds, for learn-verify-refine loops
    (:func:`verification.refine.learn_verified`).

    :meth:`run` learns for some seconds and returns a :class:`LearnResult` with the policy of
    that moment; the next :meth:`run` continues from the same graph and values (the optimism
    of exploration back on). :meth:`add_beliefs` records product beliefs -- the verifier's
    counterexamples, where the policy's choices were not backed by a recorded belief -- and
    makes them roots of the exploration. ``learn(product, ...)`` is one session with one round
    of ``max_seconds``. The options are those of :func:`learn`; ``max_seconds`` there sizes
    ``max_nodes`` (give the whole budget of the rounds).

    Examples
    --------
    >>> import numpy as np
    >>> from automata.translator import translate
    >>> from toolkit.domains import exact_landmark_gridworld
    >>> from toolkit.product import product
    >>> m = exact_landmark_gridworld(3, 3, hazard=((1, 1),), goal=((2, 2),), absorbing=((2, 2),))
    >>> s = LearnerSession(product(m, translate("F (P(goal) > 0.5)")), max_seconds=10,
    ...                    rng=np.random.default_rng(0))
    >>> round(s.run(2.0).graph_satisfaction, 6)
    1.0
    """

    def __init__(self, product: Product, config: LearnerConfig | None = None, *,
                 rng: np.random.Generator, progress: Progress = None, _t0: float | None = None,
                 **options: Any) -> None:
        t0 = time.perf_counter() if _t0 is None else _t0
        cfg = _configured(product, config, rng, options, "LearnerSession")
        if _delegated(product, cfg):
            raise ModelError("LearnerSession: the formula is true (no constraint); use learn(), "
                             "which hands the work to the unconstrained solver")
        self.product, self.config, self._t0 = product, cfg, t0
        self._emit = _emitter(progress, cfg.max_iterations, cfg.max_seconds)
        self._auto = cfg.qp == "auto"
        # "auto": two-discount values while the sampled graph is open (they need no closed
        # loops), exact analysis once nothing unexpanded is reachable under the policy
        L = _Learner(product, cfg, "two-discount" if self._auto else cfg.qp, rng)
        # a value iteration stopped at residual `precision` is within precision/(1 - gamma) of
        # its fixed point: differences below that are ties (broken toward progress)
        L.tie = 2.0 * cfg.precision / (1.0 - float(product.model.discount))
        L.g.add(np.asarray(L.f.p0, dtype=float)[None, :], np.array([product.initial_state]))
        L.expand_nodes(np.array([0]))
        self._L = L
        self._run: _Run | None = None

    @property
    def nodes(self) -> int:
        """Recorded product beliefs so far."""
        return int(self._L.g.n)

    def run(self, seconds: float) -> LearnResult:
        """Learn for about ``seconds`` more (80% exploring, the rest for the final values) and
        return the result with the policy of this moment."""
        if not seconds >= 0:  # 0: one iteration, then the final values
            raise ModelError(f"seconds = {seconds!r}: must be non-negative")
        if self._run is None:
            # the first round counts from the session's start (the set-up is part of it)
            self._run = _Run(self._L, self.config, self._auto, self._emit, self._t0)
            self._run.explore_until = self._t0 + 0.8 * seconds
            self._run.finish_by = self._t0 + seconds
        else:
            self._run.resume(seconds)
        self._run.iterate()
        return self._run.finish()

    def add_beliefs(self, beliefs: np.ndarray, states: np.ndarray,
                    weights: np.ndarray | None = None) -> int:
        """Record the product beliefs ``(beliefs[k], states[k])``, expand them and make them
        roots of the exploration (``weights``: how likely the policy reaches each; default
        equal shares of 1). Returns how many of them were new nodes (their successors, recorded
        by the expansion, not counted)."""
        L = self._L
        B = np.atleast_2d(np.asarray(beliefs, dtype=float))
        Q = np.asarray(states, dtype=np.int64).reshape(-1)
        S = self.product.model.n_states
        if B.shape[1] != S or B.shape[0] != Q.size:
            raise ModelError(f"add_beliefs: {B.shape[0]} beliefs over {B.shape[1]} states and "
                             f"{Q.size} automaton states; the model has {S} states")
        if Q.size and (Q.min() < 0 or Q.max() >= self.product.ldba.n_states):
            raise ModelError(f"add_beliefs: automaton states must lie in 0.."
                             f"{self.product.ldba.n_states - 1}")
        w = np.full(Q.size, 1.0 / max(1, Q.size)) if weights is None else \
            np.asarray(weights, dtype=float).reshape(-1)
        n_before = L.g.n
        ids = L.g.add(B, Q)
        added = int(np.unique(ids[ids >= n_before]).size)  # before expansion adds successors
        L.expand_nodes(ids)
        new = ~np.isin(ids, L.roots)
        L.roots = np.concatenate([L.roots, ids[new]])
        L.root_weights = np.concatenate([L.root_weights, w[new]])
        return added


def _unconstrained(product: Product, cfg: LearnerConfig, rng: np.random.Generator,
                   progress: Progress, emit: Callable[[dict[str, Any] | None], None],
                   t0: float) -> LearnResult:
    """Formula ``true``: ordinary POMDP values, from :func:`toolkit.pbvi.solve_unconstrained`."""
    from toolkit import pbvi

    res = pbvi.solve_unconstrained(
        product.model, max_seconds=cfg.max_seconds, precision=max(cfg.precision, 1e-9), rng=rng,
        progress=(lambda msg: emit({"message": msg})) if progress else None,
        prune=cast(Literal["pointwise", "lp"], cfg.prune),
    )
    pol = LearnedPolicy.from_alpha_policy(res.policy, product,
                                          info={"mode": cfg.mode, "solver": "pbvi"})
    notes = ("trivial constraint: delegated to toolkit.pbvi.solve_unconstrained",)
    return LearnResult(pol, float(res.lower), 1.0, int(res.iterations),
                       int(res.policy.alphas.shape[0]), 0, int(res.witnesses.shape[0]),
                       float(res.upper - res.lower), time.perf_counter() - t0,
                       bool(res.converged), cfg.mode, "none", "given", notes)


class _Run:
    """One run of Algorithm 1 on a :class:`_Learner`: :meth:`iterate` (lines 9-16 until
    convergence or a budget), then :meth:`finish` (final values and the policy)."""

    def __init__(self, L: _Learner, cfg: LearnerConfig, auto: bool,
                 emit: Callable[[dict[str, Any] | None], None], t0: float) -> None:
        self.L, self.cfg, self.auto, self.emit, self.t0 = L, cfg, auto, emit, t0
        self.notes: list[str] = []
        self.history: list[dict[str, Any]] = []
        self.residual = float("inf")
        self.converged = False
        self.it = 0
        self.current = 0
        self.explore_until = t0 + 0.8 * cfg.max_seconds  # the rest is for the final values
        self.finish_by = t0 + cfg.max_seconds
        self.max_iterations = cfg.max_iterations
        self.checked_guide = False  # frontier="auto": the one look at what optimism has proven

    def resume(self, seconds: float) -> None:
        """Continue after :meth:`finish` for ``seconds`` more (a :class:`LearnerSession`
        round): optimism back on, the iteration counts on."""
        L, now = self.L, time.perf_counter()
        self.explore_until = now + 0.8 * seconds
        self.finish_by = now + seconds
        self.max_iterations = self.it + self.cfg.max_iterations
        self.notes = []
        self.converged = False
        L.exploring, L.optimistic, L.use_proxy = True, True, False
        if self.auto:
            L.qp, L.tau = "two-discount", self.cfg.tau_of("two-discount")

    def iterate(self) -> None:
        L, cfg, g = self.L, self.cfg, self.L.g
        stable, last_sig, explored = 0, None, False
        while self.it < self.max_iterations:
            self.it += 1
            L.update_qp()
            # while the graph still grows, a few sweeps (warm-started) steer the exploration;
            # once nothing new is reachable, the values are swept to the precision
            for _ in range(cfg.sweeps if explored else min(cfg.sweeps, _EXPLORE_SWEEPS)):
                self.residual = L.sweep()
                if self.residual < cfg.precision:
                    break
            qr_pair = L.qr_values()
            act, _ = L.greedy(qr_pair)
            sig = (g.n, g.n_pairs, L.safe[: g.n].tobytes(), L.attractor.tobytes())
            stable = stable + 1 if sig == last_sig else 0
            last_sig = sig
            frontier = L.reachable_frontier(act)
            explored = frontier.size == 0
            elapsed = time.perf_counter() - self.t0
            if self.guide_now(elapsed):
                L.guide(elapsed)  # optimism is blind here: let the fully observable product lead
                g = L.g  # a fresh graph
                stable, last_sig, self.current = 0, None, 0
                if self.auto:  # an open graph again: two-discount values while it grows
                    L.qp, L.tau = "two-discount", cfg.tau_of("two-discount")
                continue
            if self.it % max(1, cfg.log_every) == 0 or self.it == 1:
                rec = _record(L, self.it, self.residual, elapsed, qr_pair)
                self.history.append(rec)
                self.emit(rec)
            if (explored and self.residual < cfg.precision and stable >= cfg.stable_iterations
                    and self.it >= cfg.min_iterations):
                if self.auto and L.qp == "two-discount":
                    L.qp, L.tau = "exact", cfg.tau_of("exact")  # the graph is closed: exact Q_p
                    stable, last_sig = 0, None
                    continue
                self.converged = True
                return
            if time.perf_counter() > self.explore_until:  # the rest is for the final values
                self.notes.append(f"stopped after max_seconds = {cfg.max_seconds}")
                return
            assert cfg.max_nodes is not None
            if g.n >= cfg.max_nodes and not explored:
                # nothing more can be recorded, and what is reachable is not all recorded: the
                # rest of the budget goes to the final values
                self.notes.append(f"stopped recording new beliefs at max_nodes = {cfg.max_nodes}")
                return
            self.visit(act, frontier)
        self.notes.append(f"stopped after max_iterations = {cfg.max_iterations}")

    def guide_now(self, elapsed: float) -> bool:
        """``frontier="auto"``: the one look at what optimism has proven, once ``guide_after``
        of the budget and :data:`_GUIDE_ITERATIONS` iterations have passed (so that an
        iteration-budgeted run does not look before it has explored), and before the midpoint
        between the session's start and the end of exploration (a restart late in the budget
        would leave a graph with little in it); True if guidance should begin."""
        cfg, L = self.cfg, self.L
        if cfg.frontier != "auto" or L.vp_state is not None or self.checked_guide:
            return False
        if elapsed < cfg.guide_after * cfg.max_seconds or self.it < _GUIDE_ITERATIONS:
            return False
        self.checked_guide = True
        if self.t0 + elapsed > self.explore_until - 0.5 * (self.explore_until - self.t0):
            return False
        return L.proven_satisfaction() < _GUIDE_BELOW

    def visit(self, act: np.ndarray, frontier: np.ndarray) -> None:
        """Lines 9-16 of Algorithm 1 for a batch of product beliefs: the reachable frontier
        (most likely first: the trajectories, in expectation), the trajectory's current belief
        and restarts; epsilon-greedy actions; samples; the trajectory moves on."""
        L, cfg, g = self.L, self.cfg, self.L.g
        assert cfg.max_nodes is not None
        n_old = g.n  # `act` holds the lexicographic actions of these nodes
        L.expand_nodes(frontier[:max(cfg.batch, _EXPAND)])
        if g.n < cfg.max_nodes:
            L.expand_nodes(np.array([self.current]))
        visit = np.concatenate([[self.current],
                                L.rng.integers(0, n_old, size=max(0, cfg.batch - 1))])
        visit = visit[[g.expanded(int(i)) for i in visit]]
        if visit.size == 0:
            self.current = 0
            return
        chosen = np.empty(visit.size, dtype=np.int64)
        for k, i in enumerate(visit):
            enabled = L.product.enabled_actions(int(g.q[i]))
            if L.rng.random() < cfg.epsilon or act[i] < 0:
                chosen[k] = enabled[int(L.rng.integers(len(enabled)))]
            else:
                chosen[k] = act[i]
        if cfg.mode == "sample-based":
            L.sample_pairs(visit, chosen)
        else:
            g.records += visit.size  # Xi grows by the visited transitions; T^ is exact
        # the trajectory moves on by one of the recorded successors of its pair
        p = int(g.pair_of[visit[0], chosen[0]]) if visit[0] == self.current else -1
        if p >= 0 and g.succ[p]:
            succ = list(g.succ[p].items())
            w = np.array([v[0] for _, v in succ])
            self.current = int(succ[int(L.rng.choice(len(succ), p=w / w.sum()))][0][0])
        else:
            self.current = 0
        assert cfg.patience is not None
        if self.current != 0 and L.rng.random() < 1.0 / max(10, cfg.patience):
            self.current = 0  # occasional restart at (p0, q0)

    def finish(self) -> LearnResult:
        """Final values (unexpanded beliefs count as worst cases, or like their nearest
        expanded belief after a run cut short), the policy and the result."""
        L, cfg, g = self.L, self.cfg, self.L.g
        if self.auto and not self.converged and L.qp == "exact":
            L.qp, L.tau = "two-discount", cfg.tau_of("two-discount")  # open graph: no loops
        L.exploring = False
        L.optimistic = False
        L.qr_values()
        L.vec[:] = L.lb  # forget the optimism: the final values rise from the pessimistic bound
        if not self.converged:
            # cut short: the frontier is everywhere; value unexpanded beliefs like the nearest
            # expanded one (as the policy does for unrecorded beliefs), not as dead ends
            L.compute_proxy()
            L.use_proxy = True
            self.notes.append("not converged: unexpanded beliefs were valued like their "
                              "nearest expanded belief (an approximation; verify the policy)")
        deadline = max(self.finish_by, time.perf_counter() + 0.5)
        L.update_qp()  # the graph is fixed from here on, and Q_p with it
        for _ in range(100 * cfg.sweeps):
            self.residual = L.sweep()
            if self.residual < cfg.precision or time.perf_counter() > deadline:
                break
        L.update_qp()
        qr_pair = L.qr_values()
        assert cfg.patience is not None
        policy = _make_policy(L, qr_pair, cfg.prune, cfg.patience, L.tau,
                              {"mode": cfg.mode, "filter_model": L.sampler.filter_kind,
                               "samples": cfg.samples, "epsilon": cfg.epsilon,
                               "gamma": cfg.gamma, "gamma_b": cfg.gamma_b})
        rec = _record(L, self.it, self.residual, time.perf_counter() - self.t0, qr_pair)
        self.history.append(rec)
        self.emit(rec)
        self.emit(None)
        self.notes.extend(_approximation_notes(L, policy))
        if cfg.frontier == "auto" and L.guided_at is not None:
            self.notes.append(f"optimistic exploration had proven less than {_GUIDE_BELOW} after "
                              f"{L.guided_at:.1f} s: exploration restarted, guided by the fully "
                              f"observable product")
        return LearnResult(
            policy, _root_value(L, qr_pair), float(L.vp[0]) if L.vp.size else 0.0, self.it,
            int(policy.alphas.shape[0]), int(g.records), int(g.n), float(self.residual),
            time.perf_counter() - self.t0, self.converged, cfg.mode,
            cfg.rules.name or L.qp, L.sampler.filter_kind,
            tuple(self.notes), tuple(self.history), int(g.merged), float(g.merge_distance),
        )


def _approximation_notes(L: _Learner, policy: LearnedPolicy) -> list[str]:
    g = L.g
    notes = []
    if g.merged:
        notes.append(f"{g.merged} successor beliefs were merged into recorded beliefs up to "
                     f"{g.merge_distance:.3g} away (max norm; rounding to {g.decimals} "
                     "decimals): the graph approximates the belief MDP, its figures are "
                     "estimates; verify the policy")
    unit = "two-discount value" if L.qp == "two-discount" else "probability"
    notes.append(f"loss budget: a run of the policy gives up at most {policy.budget_total:g} "
                 f"of Q_p ({unit}) by its choices within A_safe (tau = {L.tau:g} a step)")
    return notes


def _root_value(L: _Learner, qr_pair: np.ndarray) -> float:
    g = L.g
    vals = [qr_pair[g.pair_of[0, a]] for a in range(L.nA)
            if g.pair_of[0, a] >= 0 and L.safe[0, a]]
    return float(max(vals)) if vals else float("nan")


def _record(L: _Learner, it: int, residual: float, seconds: float,
            qr_pair: np.ndarray) -> dict[str, Any]:
    return {
        "iteration": it, "records": int(L.g.records), "beliefs": int(L.g.n),
        "alpha_vectors": int(L.g.n_pairs), "residual": float(residual),
        "value": _root_value(L, qr_pair),
        "satisfaction": float(L.vp[0]) if L.vp.size else float("nan"),
        "seconds": float(seconds),
    }


def format_record(rec: dict[str, Any]) -> str:
    """One log line for a learner record."""
    return (f"iteration {rec['iteration']}: |Xi| = {rec['records']}, {rec['beliefs']} beliefs, "
            f"{rec['alpha_vectors']} alpha vectors, residual {rec['residual']:.3g}, value "
            f"{rec['value']:.6g}, satisfaction {rec['satisfaction']:.6g} at (p0, q0)")


def _emitter(progress: Progress, max_iterations: int,
             max_seconds: float) -> Callable[[dict[str, Any] | None], None]:
    state = {"bar": False}

    def emit(rec: dict[str, Any] | None) -> None:
        if rec is None:
            if state["bar"]:
                print(file=sys.stderr, flush=True)
            return
        if "message" in rec:
            log.info("%s", rec["message"])
        else:
            log.info("%s", format_record(rec))
        if callable(progress) and progress is not True:
            progress(rec)
        elif progress is True:
            if "message" in rec:
                print(rec["message"], file=sys.stderr, flush=True)
                return
            frac = min(1.0, max(rec["iteration"] / max(1, max_iterations),
                                rec["seconds"] / max(1e-9, max_seconds)))
            n = int(round(30 * frac))
            bar = "#" * n + "." * (30 - n)
            print(f"\r[{bar}] {format_record(rec)}", end="", file=sys.stderr, flush=True)
            state["bar"] = True

    return emit


def _make_policy(L: _Learner, qr_pair: np.ndarray, prune: str, patience: int, tau: float,
                 info: dict[str, Any]) -> LearnedPolicy:
    from toolkit.alphavectors import prune_lp, prune_pointwise

    g = L.g
    N = g.n
    pn = np.asarray(g.pair_node, dtype=np.int64)
    pa = np.asarray(g.pair_action, dtype=np.int64)
    letters = g.product.letters(g.B[:N]) if N else np.zeros(0, dtype=np.int64)
    qr_table = np.full((N, L.nA), -np.inf)
    qr_table[pn, pa] = qr_pair
    # only expanded pairs whose vector was backed up at least once carry information
    tags = np.stack([g.q[pn], pa, letters[pn]], axis=1)
    keep: list[np.ndarray] = []
    for tag in np.unique(tags, axis=0):
        members = np.flatnonzero((tags == tag).all(axis=1))
        al = L.vec[members]
        if prune == "lp":
            kept = prune_lp(al)
        else:
            wit = (g.q[:N] == tag[0]) & (letters == tag[2])
            kept = prune_pointwise(al, g.B[:N][wit])
        keep.append(members[np.asarray(kept, dtype=np.int64)])
    idx = np.concatenate(keep) if keep else np.zeros(0, dtype=np.int64)
    att = L.attractor[:N] if L.attractor.size == N else np.full(N, -1)
    return L.rules.policy_class(
        g.product, L.vec[idx], g.q[pn[idx]], pa[idx], letters[pn[idx]], g.B[:N].copy(),
        g.q[:N].copy(), qr_table, L.qp_table.copy(), att.copy(),
        qp=L.rules.name or L.qp, tau=tau, patience=patience, tie=L.tie,
        merge_decimals=L.g.decimals, info=info,
        # the model is known: Q_p by exact lookahead at execution (toolkit.learned)
        lookahead=L.mode == "model-based" and L.sampler.filter_kind == "given",
    )


__all__ = ["LearnResult", "LearnerConfig", "LearnerSession", "Rules", "delegated", "format_record",
           "learn"]
