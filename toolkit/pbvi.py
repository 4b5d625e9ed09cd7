"""The unconstrained model-based solver (formula ``true``): point-based value iteration with
heuristic belief search.

The paper's Q_r (section "Learning Algorithm") is, when the model is known, the optimal value
of the belief MDP, computed here as alpha vectors by the exact-expectation Bellman backup
(:func:`toolkit.alphavectors.backup`, the ``n -> infinity`` limit of the sampled update). Which
beliefs to back up is chosen as in HSVI2 (Smith & Simmons, 2004/2005) and SARSOP (Kurniawati et
al., 2008):

* a lower bound ``Gamma`` (alpha vectors) started from the blind policies (one vector per
  action: always play it), so ``max alpha . p0`` is a true lower bound at every moment;
* an upper bound started from the fast informed bound (Hauskrecht, 2000) at the corners of the
  simplex, refined by belief/value points with the sawtooth interpolation;
* trials from ``p0``, stopping where the gap is below ``eps gamma^{-t}``, after which every
  belief of the trial is backed up (both bounds), deepest first. Two kinds alternate:
  HSVI's trials (the action best for the upper bound, the observation of largest weighted
  excess gap ``P(o) (U - L)(b') - P(o) eps gamma^{-(t+1)}``) with a shallow ``eps``, and deep
  trials that follow the lower bound's own policy with observations drawn from ``P(o | b, a)``
  (they improve the lower bound on the beliefs its policy reaches, much as SARSOP's sampling
  near the optimal policy does; on Tag they halve the distance to SARSOP's bound);
* the lower bound is pruned point-wise against the beliefs backed up so far (the paper's
  remarks rem:1 and rem:2: the recorded beliefs are the witnesses); LP pruning
  (:func:`toolkit.alphavectors.prune_lp`) is available for the final set.

``eps`` of a trial is ``max(precision, kappa * gap(p0))`` (shallow) or
``max(precision, kappa * deep * gap(p0))`` (deep): a fraction of the current root gap, so
trials get deeper as the bounds close. The ``rng`` draws the observations of the deep trials.

Beliefs are handled through their support: the successors of a belief are computed only on the
states reachable from it, which is what makes RockSample(7,8) (12,545 states, 256 reachable
rock configurations per cell) and Tag tractable with dense alpha vectors. Expanded beliefs are
cached (least recently used first out, within a memory budget): a belief met again (the root
every trial, its neighbours often, each belief of a trial on the way back up) is only brought
up to date with the vectors and sawtooth points added since (both bounds are a max / a min
over them), which on Tag is most of the work saved; pruning renumbers the vectors, so it
resets the cached lower bounds. A sawtooth point whose value drops is re-added at the end
(the old entry retired) so the cached expansions see the change.
"""

from __future__ import annotations

import contextlib
import ctypes
import dataclasses
import sys
import time
from collections import OrderedDict
from collections.abc import Callable, Iterator
from typing import Any, Literal

import numpy as np
import scipy.sparse as sp

from toolkit.alphavectors import (
    backup,
    prune_duplicates,
    prune_lp,
    prune_pointwise,
    right_multiply,
)
from toolkit.errors import ModelError
from toolkit.model import POMDP
from toolkit.policy import AlphaVectorPolicy

Prune = Literal["pointwise", "lp", "both"]
Progress = Callable[[str], None] | bool | None


@dataclasses.dataclass(frozen=True, eq=False)
class SolverResult:
    """What :func:`solve_unconstrained` found.

    ``lower`` is ``max alpha . p0`` of the returned vectors (a true lower bound on the optimal
    value at ``p0``: every vector is the value of a policy); ``upper`` an upper bound at ``p0``
    (sawtooth over the fast informed bound). ``history`` holds ``(seconds, lower, upper)``
    after each trial, for time-to-value. ``witnesses`` (CSR, ``(W, S)``) are the beliefs backed
    up, the witness set used for point-wise pruning.
    """

    policy: AlphaVectorPolicy
    lower: float
    upper: float
    iterations: int
    seconds: float
    history: tuple[tuple[float, float, float], ...]
    witnesses: sp.csr_array
    converged: bool

    def time_to(self, value: float) -> float:
        """Seconds until the lower bound first reached ``value`` (``inf`` if never)."""
        for t, lo, _ in self.history:
            if lo >= value:
                return t
        return float("inf")


def progress_printer(progress: Progress) -> Callable[[str], None]:
    """A logging function: ``True`` writes lines to stderr, a callable is used as given."""
    if progress is True:
        return lambda msg: print(msg, file=sys.stderr, flush=True)
    if callable(progress):
        return progress
    return lambda msg: None


@contextlib.contextmanager
def single_threaded_blas() -> Iterator[None]:
    """Hold the loaded OpenBLAS libraries to one thread while the search runs.

    The search multiplies small matrices, one belief at a time; multi-threaded OpenBLAS spends
    more time synchronising than computing (ten times slower on a loaded 2-core machine). This
    is what threadpoolctl does, reduced to OpenBLAS; where no OpenBLAS is found it does
    nothing.
    """
    handles = []
    try:
        with open("/proc/self/maps", encoding="ascii", errors="replace") as f:
            paths = {ln.split()[-1] for ln in f if "openblas" in ln.lower() and "/" in ln}
    except OSError:
        paths = set()
    for path in sorted(paths):
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for prefix in ("scipy_openblas", "openblas"):
            for suffix in ("64_", ""):
                get = getattr(lib, f"{prefix}_get_num_threads{suffix}", None)
                put = getattr(lib, f"{prefix}_set_num_threads{suffix}", None)
                if get is not None and put is not None:
                    handles.append((put, int(get())))
                    put(1)
                    break
            else:
                continue
            break
    try:
        yield
    finally:
        for put, n in handles:
            put(n)


# -- initial bounds ----------------------------------------------------------------------------


def blind_lower_bound(
    model: POMDP, *, tol: float = 1e-6, max_iterations: int = 100_000
) -> np.ndarray:
    """The blind-policy alpha vectors ``(A, S)``: ``alpha_a = R_a + gamma T_a alpha_a``.

    Iterated from the constant ``min R / (1 - gamma)``, so every iterate is the value of
    "play ``a`` for n steps, then something no better than the worst reward" and a valid lower
    bound; stops when a sweep changes nothing by more than ``tol``.
    """
    gamma = _check_discount(model)
    V = np.full((model.n_actions, model.n_states), model.R.min() / (1.0 - gamma))

    def step(V: np.ndarray) -> np.ndarray:
        return np.stack(
            [model.R[a] + gamma * right_multiply(model.T[a], V[a]) for a in range(model.n_actions)]
        )

    return _iterate(step, V, tol, max_iterations)


def mdp_values(
    model: POMDP, *, tol: float = 1e-6, max_iterations: int = 100_000,
    initial: np.ndarray | None = None,
) -> np.ndarray:
    """Q-values ``(A, S)`` of the fully observable MDP (an upper bound on the POMDP's: ``V(b)
    <= b . max_a Q[a]``), by value iteration until no value ``max_a Q`` changes by more than
    ``tol``. Iterated from ``initial`` values ``(S,)``, by default down from the constant
    ``max R / (1 - gamma)`` (then every iterate is an upper bound).
    """
    gamma = _check_discount(model)
    n_a, n_s = model.n_actions, model.n_states
    big = _stack_rows([model.T[a] for a in range(n_a)])
    V = (np.full(n_s, model.R.max() / (1.0 - gamma)) if initial is None
         else np.asarray(initial, dtype=float))

    def step(V: np.ndarray) -> np.ndarray:
        return model.R + gamma * np.asarray(big @ V).reshape(n_a, n_s)

    return _iterate(step, np.repeat(V[None], n_a, axis=0), tol, max_iterations,
                    value=lambda Q: Q.max(axis=0))


def _iterate(step: Callable[[np.ndarray], np.ndarray], x: np.ndarray, tol: float,
             max_iterations: int,
             value: Callable[[np.ndarray], np.ndarray] | None = None) -> np.ndarray:
    """Value iteration ``x <- step(value(x))`` until no entry of ``value(x)`` (default: ``x``
    itself) changes by more than ``tol``, or ``max_iterations``; returns the last ``x``."""
    v = x if value is None else value(x)
    for _ in range(max_iterations):
        x = step(v)
        vn = x if value is None else value(x)
        done = np.max(np.abs(vn - v)) <= tol
        v = vn
        if done:
            break
    return x


def fast_informed_bound(
    model: POMDP, *, tol: float = 1e-4, max_iterations: int = 100_000,
    max_seconds: float = float("inf"),
) -> np.ndarray:
    """The fast informed bound ``Q (A, S)`` (Hauskrecht 2000)::

        Q(a, s) = R(a, s) + gamma sum_o max_a' sum_s' T_a(s, s') Z(a, s', o) Q(a', s')

    iterated from the MDP's Q-values (:func:`mdp_values`). The operator is monotone and maps
    the MDP's Q below itself, so every iterate is an upper bound on the optimal Q and stopping
    early (``tol``, ``max_seconds``) is safe.
    """
    gamma = _check_discount(model)
    n_a, n_s, n_o = model.n_actions, model.n_states, model.n_observations
    deadline = time.perf_counter() + max_seconds
    blocks = []
    for a in range(n_a):
        T = model.T[a]
        for o in range(n_o):
            if sp.issparse(T):
                blocks.append(T @ sp.diags_array(model.Z[a, :, o]))
            else:
                blocks.append(np.asarray(T) * model.Z[a, :, o][None])
    big = _stack_rows(blocks)  # rows (a, o, s)
    Q = mdp_values(model, tol=tol)
    for _ in range(max_iterations):
        nxt = np.asarray(big @ np.ascontiguousarray(Q.T))  # (A*O*S, A')
        Qn = model.R + gamma * nxt.max(axis=1).reshape(n_a, n_o, n_s).sum(axis=1)
        Qn = np.minimum(Qn, Q)  # monotone from above; guards rounding
        done = np.max(Q - Qn) <= tol
        Q = Qn
        if done or time.perf_counter() > deadline:
            break
    return Q


def _stack_rows(blocks: list[Any]) -> Any:
    if any(sp.issparse(b) for b in blocks):
        return sp.vstack([sp.csr_array(b) for b in blocks], format="csr")
    return np.vstack(blocks)


def _check_discount(model: POMDP) -> float:
    if not model.discount < 1.0:
        raise ModelError(
            f"discount = {model.discount}: the solver needs a discount below 1 (infinite "
            "horizon, discounted)"
        )
    return model.discount


# -- growing storage ---------------------------------------------------------------------------


class _SparseRows:
    """Append-only sparse rows (CSR pieces with capacity doubling)."""

    def __init__(self) -> None:
        self.indices = np.empty(1024, dtype=np.int64)
        self.data = np.empty(1024)
        self._ptr = np.zeros(256, dtype=np.int64)
        self.n = 0
        self.nnz = 0

    def append(self, idx: np.ndarray, val: np.ndarray) -> None:
        k = idx.size
        if self.nnz + k > self.indices.size:
            cap = max(2 * self.indices.size, self.nnz + k)
            self.indices = np.resize(self.indices, cap)
            self.data = np.resize(self.data, cap)
        if self.n + 2 > self._ptr.size:
            self._ptr = np.resize(self._ptr, 2 * self._ptr.size)
        self.indices[self.nnz : self.nnz + k] = idx
        self.data[self.nnz : self.nnz + k] = val
        self.nnz += k
        self.n += 1
        self._ptr[self.n] = self.nnz

    @property
    def ptr(self) -> np.ndarray:
        return self._ptr[: self.n + 1]

    def __len__(self) -> int:
        return self.n

    def csr(self, n_cols: int) -> sp.csr_array:
        return sp.csr_array(
            (self.data[: self.nnz].copy(), self.indices[: self.nnz].copy(), self.ptr.copy()),
            shape=(self.n, n_cols),
        )


@dataclasses.dataclass
class _Node:
    supp: np.ndarray  # states reachable in one step
    tz: np.ndarray  # (A, O, U) unnormalised successor beliefs on supp
    po: np.ndarray  # (A, O) observation probabilities
    kbest: np.ndarray  # (A, O) best lower-bound vector at each successor
    lbv: np.ndarray  # (A, O) P(o) * lower bound at the successor
    ubv: np.ndarray  # (A, O) P(o) * upper bound at the successor
    qlb: np.ndarray  # (A,)
    qub: np.ndarray  # (A,)
    rb: np.ndarray  # (A,) R_a . b
    live: np.ndarray  # flat (a, o) indices of the successors that can happen
    # (rows, states, unnormalised successors on states) per group of equal supports
    groups: list[tuple[np.ndarray, np.ndarray, np.ndarray]]
    k_seen: int = 0  # vectors [0, k_seen) are in lbv / kbest
    m_seen: int = -1  # sawtooth points [0, m_seen) are in ubv (-1: ubv not evaluated)

    @property
    def nbytes(self) -> int:
        return 2 * self.tz.nbytes + 4 * self.po.nbytes + self.supp.nbytes


class _Search:
    """The bounds and the belief search (internal state of :func:`solve_unconstrained`)."""

    def __init__(self, model: POMDP, deadline: float = float("inf")) -> None:
        self.model = model
        self.S, self.A, self.O = model.n_states, model.n_actions, model.n_observations
        self.gamma = model.discount
        self.Zt = np.ascontiguousarray(np.transpose(model.Z, (0, 2, 1)))  # (A, O, S)
        self.R = np.asarray(model.R)
        # rows (a, s'): column s' of T_a, so that one product gives b T_a for every a
        # T_a side by side, (S, A*S) CSR: the rows of b's support give b T_a for every a
        self.Tcat = sp.csr_array(sp.hstack([sp.csr_array(m) for m in model.T], format="csr"))
        blind = blind_lower_bound(model)
        self.AT = np.empty((self.S, max(64, 2 * self.A)))
        self.acts = np.empty(self.AT.shape[1], dtype=np.int64)
        self.K = 0
        for a in range(self.A):
            self._add_alpha(blind[a], a)
        budget = max(1.0, 0.1 * (deadline - time.perf_counter()))
        self.corner = fast_informed_bound(model, max_seconds=budget).max(axis=0)
        # sawtooth points: support rows, delta = v - corner . b (< 0), two pivot states
        self.points = _SparseRows()
        self.p_delta = np.empty(256)
        self.p_lo = np.empty(256, dtype=np.int64)
        self.p_hi = np.empty(256, dtype=np.int64)
        self.witnesses = _SparseRows()
        # beliefs met again (the root, every trial) update their entry instead of adding one
        self._point_ids: dict[bytes, int] = {}
        self._witness_ids: set[bytes] = set()
        self.pos = np.full(self.S + 1, -1, dtype=np.int64)  # pos[S]: retired points' pivot
        self._weights = np.random.default_rng(12345).random(self.S)  # support fingerprints
        self.backups = 0
        self.rng: np.random.Generator | None = None
        # expanded beliefs met again (the root every trial, the beliefs near it often) are
        # refreshed with the new vectors and points only; least recently used ones go first
        self._nodes: OrderedDict[bytes, _Node] = OrderedDict()
        self._node_bytes = 0
        self.node_budget = 256 << 20

    # lower bound

    def _add_alpha(self, alpha: np.ndarray, action: int) -> None:
        if self.K == self.AT.shape[1]:
            cap = 2 * self.K
            AT = np.empty((self.S, cap))
            AT[:, : self.K] = self.AT[:, : self.K]
            self.AT = AT
            self.acts = np.resize(self.acts, cap)
        self.AT[:, self.K] = alpha
        self.acts[self.K] = action
        self.K += 1

    def lower(self, b: np.ndarray) -> float:
        s = np.flatnonzero(b)
        return float(np.max(b[s] @ self.AT[s, : self.K]))

    def alphas(self) -> tuple[np.ndarray, np.ndarray]:
        return self.AT[:, : self.K].T.copy(), self.acts[: self.K].copy()

    def keep_alphas(self, keep: np.ndarray) -> None:
        AT = np.empty((self.S, max(64, 2 * keep.size)))
        AT[:, : keep.size] = self.AT[:, keep]
        acts = np.empty(AT.shape[1], dtype=np.int64)
        acts[: keep.size] = self.acts[keep]
        self.AT, self.acts, self.K = AT, acts, keep.size
        for node in self._nodes.values():  # indices changed: the lower bound is recomputed
            node.k_seen = 0
            node.lbv.ravel()[node.live] = -np.inf

    def prune(self, p0: np.ndarray) -> None:
        W = sp.vstack([self.witnesses.csr(self.S), sp.csr_array(p0[None])], format="csr")
        self.keep_alphas(prune_pointwise(self.AT[:, : self.K].T, W))

    # upper bound

    def _add_point(self, s: np.ndarray, vals: np.ndarray, delta: float) -> None:
        key = s.tobytes() + vals.tobytes()
        old = self._point_ids.get(key)
        if old is not None:
            if not delta < self.p_delta[old]:
                return
            # a lower value replaces the point by a new one at the end, which the cached
            # expansions see as new (refresh); the old one is retired (delta 0, pivot S never
            # in a support)
            self.p_delta[old] = 0.0
            self.p_lo[old] = self.p_hi[old] = self.S
        M = len(self.points)
        self._point_ids[key] = M
        if M == self.p_delta.size:
            self.p_delta = np.resize(self.p_delta, 2 * M)
            self.p_lo = np.resize(self.p_lo, 2 * M)
            self.p_hi = np.resize(self.p_hi, 2 * M)
        self.points.append(s, vals)
        self.p_delta[M] = delta
        # two pivots: a point can only matter where both lie in the support
        self.p_lo[M] = s[0]
        self.p_hi[M] = s[-1]

    def upper_values(self, Q: np.ndarray, supp: np.ndarray, m0: int = 0) -> np.ndarray:
        """Sawtooth upper bound at the rows of ``Q`` (beliefs on the states ``supp``; rows
        need not be normalised: the bound is positively homogeneous)::

            U(b) = c . b + min_i (v_i - c . b_i) min_{s : b_i(s) > 0} b(s) / b_i(s)

        Only points whose two pivot states lie in a row's support can matter. The ratio at the
        pivots bounds the full ratio from above, so after the exact value of each row's most
        promising point only the points that could still beat it are evaluated. With ``m0``,
        only the points from index ``m0`` on are used (an update of a known bound).
        """
        cq = Q @ self.corner[supp]
        M = len(self.points)
        if M == 0:
            return cq
        pos = self.pos
        pos[supp] = np.arange(supp.size)
        try:
            lo, hi = pos[self.p_lo[m0:M]], pos[self.p_hi[m0:M]]
            cand = np.flatnonzero((lo >= 0) & (hi >= 0))
            if cand.size == 0:
                return cq
            qlo, qhi = Q[:, lo[cand]], Q[:, hi[cand]]
            qj, ci = np.nonzero((qlo > 0) & (qhi > 0))
            if qj.size == 0:
                return cq
            pi = m0 + cand[ci]
            ptr, data = self.points.ptr, self.points.data
            # the pivots are the first and last entries of each point's support
            rpiv = np.minimum(qlo[qj, ci] / data[ptr[pi]], qhi[qj, ci] / data[ptr[pi + 1] - 1])
            delta = self.p_delta[pi]
            opt = delta * rpiv  # <= the point's true correction (delta < 0)
            order = np.lexsort((opt, qj))
            firsts = order[np.flatnonzero(np.r_[True, qj[order][1:] != qj[order][:-1]])]
            best = np.zeros(Q.shape[0])
            best[qj[firsts]] = delta[firsts] * self._ratios(Q, pos, qj[firsts], pi[firsts])
            rest = np.flatnonzero(opt < best[qj] - 1e-15)
            if rest.size:
                vals = delta[rest] * self._ratios(Q, pos, qj[rest], pi[rest])
                np.minimum.at(best, qj[rest], vals)
            return cq + np.minimum(best, 0.0)
        finally:
            pos[supp] = -1

    def _ratios(self, Q: np.ndarray, pos: np.ndarray, qj: np.ndarray, pi: np.ndarray
                ) -> np.ndarray:
        """``min_{s in supp b_i} q(s) / b_i(s)`` for the pairs (row ``qj``, point ``pi``)."""
        ptr = self.points.ptr
        starts = ptr[pi]
        lens = ptr[pi + 1] - starts
        offs = np.cumsum(lens) - lens
        flat = np.repeat(starts - offs, lens) + np.arange(int(offs[-1] + lens[-1]))
        cols = pos[self.points.indices[flat]]
        qv = np.where(cols >= 0, Q[np.repeat(qj, lens), np.maximum(cols, 0)], 0.0)
        return np.minimum.reduceat(qv / self.points.data[flat], offs)

    def upper(self, b: np.ndarray) -> float:
        s = np.flatnonzero(b)
        return float(self.upper_values(b[s][None], s)[0])

    # one belief

    def _predict(self, b: np.ndarray) -> np.ndarray:
        """``b T_a`` for every ``a``, concatenated (``A*S``), from the rows of b's support."""
        s = np.flatnonzero(b)
        M = self.Tcat
        starts, ends = M.indptr[s], M.indptr[s + 1]
        lens = ends - starts
        offs = np.cumsum(lens) - lens
        idx = np.repeat(starts - offs, lens) + np.arange(int(lens.sum()))
        w = M.data[idx] * np.repeat(b[s], lens)
        return np.bincount(M.indices[idx], weights=w, minlength=M.shape[1])

    def expand(self, b: np.ndarray) -> _Node:
        A, n_o = self.A, self.O
        taus = self._predict(b).reshape(A, self.S)  # b T_a for every a
        nz = taus != 0.0
        supp = np.flatnonzero(np.any(nz, axis=0))
        tz = taus[:, supp][:, None, :] * self.Zt[:, :, supp]  # (A, O, U)
        po = tz.sum(axis=2)
        flat = tz.reshape(A * n_o, supp.size)
        live = np.flatnonzero(po.ravel() > 0)  # successors that can happen
        # the lower bound per group of actions with the same successor support: the vector
        # matrix is gathered on that support only (RockSample: the check and sample actions
        # share the robot's cell)
        sub = nz[:, supp]
        # equal supports have equal fingerprints (a fixed random weight per state)
        _, first, group = np.unique(sub @ self._weights[supp], return_index=True,
                                    return_inverse=True)
        is_live = po.ravel() > 0
        groups = []
        for g in range(first.size):
            cols = np.flatnonzero(sub[first[g]])
            rows = (np.flatnonzero(group.ravel() == g)[:, None] * n_o + np.arange(n_o)).ravel()
            rows = rows[is_live[rows]]
            if rows.size:
                groups.append((rows, supp[cols], np.ascontiguousarray(flat[np.ix_(rows, cols)])))
        node = _Node(
            supp, tz, po, np.zeros((A, n_o), dtype=np.int64), np.full((A, n_o), -np.inf),
            np.zeros((A, n_o)), np.empty(A), np.empty(A), self.R @ b, live, groups,
        )
        node.lbv.ravel()[np.setdiff1d(np.arange(A * n_o), live)] = 0.0
        self.refresh(node)
        return node

    def node(self, b: np.ndarray) -> _Node:
        """``expand(b)``, from the cache of expanded beliefs where ``b`` is in it."""
        s = np.flatnonzero(b)
        key = s.tobytes() + b[s].tobytes()
        node = self._nodes.get(key)
        if node is not None:
            self._nodes.move_to_end(key)
            self.refresh(node)
            return node
        node = self.expand(b)
        self._nodes[key] = node
        self._node_bytes += node.nbytes
        while self._node_bytes > self.node_budget and len(self._nodes) > 1:
            self._node_bytes -= self._nodes.popitem(last=False)[1].nbytes
        return node

    def refresh(self, node: _Node) -> None:
        """Bring ``node``'s successor bounds up to date with the vectors and points added since
        it was last evaluated (exact: both bounds are a max / min over their elements, and
        within a trial vector and point indices do not change)."""
        A, n_o = self.A, self.O
        kb, lbv, ubv = node.kbest.ravel(), node.lbv.ravel(), node.ubv.ravel()
        k0 = node.k_seen
        if k0 < self.K:
            for rows, cols, mat in node.groups:
                vals = mat @ self.AT[cols, k0 : self.K]
                k = np.argmax(vals, axis=1)
                v = vals[np.arange(k.size), k]
                better = v > lbv[rows]  # ties keep the lower index, as one argmax would
                kb[rows[better]] = k[better] + k0
                lbv[rows[better]] = v[better]
            node.k_seen = self.K
        M = len(self.points)
        if node.m_seen < 0 or node.m_seen < M:
            live = node.live
            flat = node.tz.reshape(A * n_o, node.supp.size)
            vals = self.upper_values(flat[live], node.supp, max(node.m_seen, 0))
            ubv[live] = vals if node.m_seen < 0 else np.minimum(ubv[live], vals)
            node.m_seen = M
        node.qlb = node.rb + self.gamma * node.lbv.sum(axis=1)
        node.qub = node.rb + self.gamma * node.ubv.sum(axis=1)

    def update(self, b: np.ndarray, node: _Node, ub_hint: float | None = None
               ) -> tuple[float, float]:
        """Back up both bounds at ``b``; returns the new (lower, upper) at ``b``.

        ``ub_hint``, an upper bound at ``b`` known to the caller (from the parent's
        expansion), saves evaluating the sawtooth at ``b``; a point is added when the backup
        is below it (a stale hint only adds a point that may be redundant, never a wrong one).
        """
        self.backups += 1
        s = np.flatnonzero(b)
        key = s.tobytes() + b[s].tobytes()
        if key not in self._witness_ids:
            self._witness_ids.add(key)
            self.witnesses.append(s, b[s])
        lb = self.lower(b)
        a = int(np.argmax(node.qlb))
        if node.qlb[a] > lb + 1e-12 * (1.0 + abs(lb)):
            # every observation needs a valid vector, also those b cannot produce: the new
            # vector is a plan's value at every state, not only on b's support
            acc = np.einsum("os,so->s", self.Zt[a], self.AT[:, node.kbest[a]])
            self._add_alpha(self.R[a] + self.gamma * right_multiply(self.model.T[a], acc), a)
            lb = float(node.qlb[a])
        ub = self.upper(b) if ub_hint is None else ub_hint
        v = float(np.max(node.qub))
        cb = float(self.corner[s] @ b[s])
        if v < ub - 1e-12 * (1.0 + abs(ub)) and v < cb:
            self._add_point(s, b[s], v - cb)
            ub = v
        return lb, max(ub, lb)

    def trial(self, b0: np.ndarray, eps: float, deadline: float, max_depth: int,
              by_lower: bool = False) -> None:
        """One HSVI trial from ``b0`` with target gap ``eps`` at the root: descend choosing the
        upper bound's action and the observation of largest weighted excess gap, then back up
        the beliefs visited, deepest first."""
        path: list[tuple[np.ndarray, _Node, float | None]] = []
        b, t, hint = b0, 0, None
        while True:
            node = self.node(b)
            path.append((b, node, hint))
            # the backed-up values are valid bounds at b
            thresh = eps * self.gamma ** (-t)
            a = int(np.argmax(node.qub))
            gap = node.qub[a] - np.max(node.qlb)
            if by_lower:
                # follow the current lower bound's policy: improve it where it goes
                a = int(np.argmax(node.qlb))
            if (gap <= thresh or t >= max_depth
                    or time.perf_counter() > deadline):
                break
            score = (node.ubv[a] - node.lbv[a]) - node.po[a] * thresh / self.gamma
            score[node.po[a] <= 0] = -np.inf
            o = int(np.argmax(score))
            if not score[o] > 0:
                break
            if by_lower and self.rng is not None:
                # the lower bound's own trajectories: observations as they would happen
                o = int(self.rng.choice(self.O, p=node.po[a] / node.po[a].sum()))
            nb = np.zeros(self.S)
            nb[node.supp] = node.tz[a, o] / node.po[a, o]
            b, t, hint = nb, t + 1, float(node.ubv[a, o] / node.po[a, o])
        self.update(*path[-1])
        for b, node, hint in reversed(path[:-1]):
            # b's successors are fixed: only the vectors and points added deeper are new
            self.refresh(node)
            self.update(b, node, hint)


# -- the solver --------------------------------------------------------------------------------


def solve_unconstrained(
    model: POMDP,
    *,
    max_seconds: float = 60.0,
    precision: float = 1e-3,
    max_iterations: int | None = None,
    rng: np.random.Generator,
    progress: Progress = None,
    prune: Prune = "pointwise",
    initial_beliefs: np.ndarray | None = None,
    kappa: float = 0.5,
    deep: float = 0.1,
    lower_trials: bool = True,
    polish: bool = True,
    merge_tol: float = 1e-6,
) -> SolverResult:
    """Optimal discounted reward of ``model`` from ``p0`` (formula ``true``), as alpha vectors.

    Runs heuristic-search point-based value iteration (module docstring) until the gap at
    ``p0`` is at most ``precision``, ``max_seconds`` pass or ``max_iterations`` trials are done.
    ``initial_beliefs`` (``(N, S)``) are backed up first and join the witnesses. ``prune``
    selects the final pruning: ``"pointwise"`` (witness beliefs, rem:1/rem:2), ``"lp"`` (exact
    LP dominance after merging vectors within ``merge_tol``) or ``"both"``. With ``polish``,
    a converged search is followed by point-based value iteration sweeps over the witnesses
    (while time remains) so the vectors settle at the fixed point.

    Trials alternate (module docstring): odd ones are HSVI trials with
    ``eps = kappa * gap(p0)``; even ones use ``kappa * deep * gap(p0)`` and, with
    ``lower_trials``, follow the lower bound's policy with observations drawn by ``rng``
    (without it they are deep HSVI trials and the search is deterministic). ``eps`` is never
    below ``precision``. BLAS runs single-threaded during the call
    (:func:`single_threaded_blas`).
    """
    if not (0.0 <= deep <= 1.0 and kappa >= 0.0):
        raise ModelError(f"kappa = {kappa!r}, deep = {deep!r}: need kappa >= 0, 0 <= deep <= 1")
    opt = _Options(max_seconds, precision, max_iterations, prune, kappa, deep, lower_trials,
                   polish, merge_tol)
    with single_threaded_blas():
        return _solve(model, rng, opt, progress, initial_beliefs)


@dataclasses.dataclass(frozen=True)
class _Options:
    """The options of :func:`solve_unconstrained` that steer the search."""

    max_seconds: float
    precision: float
    max_iterations: int | None
    prune: Prune
    kappa: float
    deep: float
    lower_trials: bool
    polish: bool
    merge_tol: float


def _solve(model: POMDP, rng: np.random.Generator, opt: _Options, progress: Progress,
           initial_beliefs: np.ndarray | None) -> SolverResult:
    if opt.prune not in ("pointwise", "lp", "both"):
        raise ModelError(f"prune = {opt.prune!r}: use 'pointwise', 'lp' or 'both'")
    if not opt.precision > 0:
        raise ModelError(f"precision = {opt.precision!r}: must be positive")
    log = progress_printer(progress)
    start = time.perf_counter()
    deadline = start + float(opt.max_seconds)
    search = _Search(model, deadline)
    search.rng = rng
    p0 = np.asarray(model.p0, dtype=float)
    if initial_beliefs is not None:
        _back_up_initial(model, search, initial_beliefs)
    history: list[tuple[float, float, float]] = []
    trials, lb0, ub0 = _run_trials(search, model, p0, opt, start, deadline, history, log)
    converged = ub0 - lb0 <= opt.precision
    W = sp.vstack([search.witnesses.csr(model.n_states), sp.csr_array(p0[None])], format="csr")
    alphas, acts = _final_vectors(model, search, W, opt, converged, deadline)
    lower = float(np.max(alphas @ p0))
    seconds = time.perf_counter() - start
    history.append((seconds, lower, float(ub0)))
    log(f"pbvi: done {seconds:.1f}s trials {trials} lower {lower:.6g} upper {ub0:.6g} "
        f"vectors {alphas.shape[0]}")
    return SolverResult(policy=AlphaVectorPolicy(alphas, acts), lower=lower, upper=float(ub0),
                        iterations=trials, seconds=seconds, history=tuple(history),
                        witnesses=W, converged=converged)


def _back_up_initial(model: POMDP, search: _Search, initial_beliefs: np.ndarray) -> None:
    """Back up the ``initial_beliefs`` of :func:`solve_unconstrained` first; they join the
    witnesses."""
    B = np.atleast_2d(np.asarray(initial_beliefs, dtype=float))
    if B.shape[1] != model.n_states:
        raise ModelError(
            f"initial_beliefs must have shape (N, {model.n_states}), got {B.shape}"
        )
    new, acts, _ = backup(model, B, search.alphas()[0])
    for v, a in zip(new, acts, strict=True):
        search._add_alpha(v, int(a))
    for b in B:
        s = np.flatnonzero(b)
        search.witnesses.append(s, b[s])


def _run_trials(search: _Search, model: POMDP, p0: np.ndarray, opt: _Options, start: float,
                deadline: float, history: list[tuple[float, float, float]],
                log: Callable[[str], None]) -> tuple[int, float, float]:
    """Trials from ``p0`` until the gap there is at most the precision, the deadline passes or
    the trials run out; ``history`` gets ``(seconds, lower, upper)`` after each. Returns the
    number of trials and the final bounds at ``p0``."""
    precision, kappa = opt.precision, opt.kappa
    # the depth where any gap is below precision: beyond it a trial cannot help
    span = (model.R.max() - model.R.min()) / (1.0 - model.discount)
    max_depth = int(np.ceil(np.log(max(span, precision) / precision) / -np.log(model.discount)))
    lb0, ub0 = search.lower(p0), search.upper(p0)
    history.append((time.perf_counter() - start, lb0, ub0))
    log(f"pbvi: start lower {lb0:.6g} upper {ub0:.6g}")
    trials = 0
    last_prune = search.K
    next_log = start + 5.0
    while ub0 - lb0 > precision and time.perf_counter() < deadline:
        if opt.max_iterations is not None and trials >= opt.max_iterations:
            break
        # alternate deep trials (HSVI's fixed eps) with shallow ones (a fraction of the gap):
        # deep ones carry distant rewards to the root, shallow ones tighten the near beliefs
        eps = max(precision, (kappa if trials % 2 else kappa * opt.deep) * (ub0 - lb0))
        search.trial(p0, eps, deadline, max_depth,
                     by_lower=opt.lower_trials and trials % 2 == 0)
        trials += 1
        lb0, ub0 = search.lower(p0), min(ub0, search.upper(p0))
        history.append((time.perf_counter() - start, lb0, ub0))
        if search.K > 2 * last_prune and search.K > 64:
            search.prune(p0)
            last_prune = search.K
        if time.perf_counter() >= next_log:
            next_log += 5.0
            log(
                f"pbvi: {history[-1][0]:.1f}s trials {trials} backups {search.backups} "
                f"lower {lb0:.6g} upper {ub0:.6g} vectors {search.K} points {len(search.points)}"
            )
    return trials, lb0, ub0


def _final_vectors(model: POMDP, search: _Search, W: sp.csr_array, opt: _Options,
                   converged: bool, deadline: float) -> tuple[np.ndarray, np.ndarray]:
    """The returned vectors: polished (``opt.polish``, once converged), then pruned as
    ``opt.prune`` says (during the search the set is pruned point-wise when it doubles)."""
    alphas, acts = search.alphas()
    if opt.polish and converged:
        alphas, acts = _polish(model, alphas, acts, W, deadline)
    if opt.prune in ("pointwise", "both"):
        keep = prune_pointwise(alphas, W)
        alphas, acts = alphas[keep], acts[keep]
    if opt.prune in ("lp", "both"):
        keep = prune_duplicates(alphas, opt.merge_tol)
        alphas, acts = alphas[keep], acts[keep]
        keep = prune_lp(alphas)
        alphas, acts = alphas[keep], acts[keep]
    return alphas, acts


def _polish(
    model: POMDP,
    alphas: np.ndarray,
    acts: np.ndarray,
    W: sp.csr_array,
    deadline: float,
    max_sweeps: int = 2000,
    tol: float = 1e-10,
) -> tuple[np.ndarray, np.ndarray]:
    """Point-based value iteration sweeps over the witness beliefs until no value at a witness
    rises by more than ``tol`` (monotone: old vectors stay until beaten at every witness)."""
    if W.shape[0] * model.n_states > 4_000_000:
        return alphas, acts
    Wd = np.unique(W.toarray(), axis=0)
    v_old = (Wd @ alphas.T).max(axis=1)
    for _ in range(max_sweeps):
        if time.perf_counter() > deadline:
            break
        new, nacts, _ = backup(model, Wd, alphas)
        alphas = np.vstack([alphas, new])
        acts = np.concatenate([acts, nacts])
        keep = prune_pointwise(alphas, Wd)
        alphas, acts = alphas[keep], acts[keep]
        v = (Wd @ alphas.T).max(axis=1)
        if np.max(v - v_old) <= tol:
            break
        v_old = v
    return alphas, acts


__all__ = [
    "SolverResult",
    "blind_lower_bound",
    "fast_informed_bound",
    "mdp_values",
    "progress_printer",
    "single_threaded_blas",
    "solve_unconstrained",
]
