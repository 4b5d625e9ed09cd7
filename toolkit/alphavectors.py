"""Alpha vectors: the point-based Bellman backup and pruning.

A value function over beliefs is represented, as usual for POMDPs, by a finite set of alpha
vectors ``Gamma = {alpha_k}`` with ``V(b) = max_k alpha_k . b`` (piecewise linear and convex).

* :func:`backup` -- the point-based Bellman backup (Pineau et al., 2003) at a batch of beliefs,
  the exact-expectation (``n -> infinity``) form of the paper's Q_r update::

      alpha_{a,o}^b = argmax_k  (b T_a o Z_{a,o}) . alpha_k            (o: elementwise)
      alpha_a^b     = R_a + gamma T_a sum_o Z_{a,o} o alpha_{a,o}^b
      backup(b)     = argmax_a  alpha_a^b . b

  ``(b T_a o Z_{a,o}) . alpha_k = b . g_{a,o}^k`` with the projections
  ``g_{a,o}^k = gamma T_a (Z_{a,o} o alpha_k)``; we evaluate the left side (one matrix product
  of the ``N x O`` unnormalised successor beliefs with the alpha matrix, restricted to the
  successors' support), which needs no ``K x O x S`` projection table and is the same number.
* :func:`prune_pointwise` -- keep the vectors that are best at some witness belief (the
  paper's remarks rem:1 and rem:2, witnesses = the recorded beliefs).
* :func:`prune_lp` -- exact dominance: keep ``alpha_i`` iff some belief of the simplex
  (optionally intersected with a label region ``{b : A_ub b <= b_ub}``) prefers it to every
  other kept vector by more than ``tol``; one small LP per vector through HiGHS.
* :func:`prune_duplicates` -- merge vectors that agree within ``tol`` in every entry.

Pruning with a region polytope is what keeps vectors from being pruned across label regions
(corrections.md: an alpha vector is valid only in the region where it was computed); callers
prune each region's set separately.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.optimize
import scipy.sparse as sp

from toolkit.errors import IltlError, ModelError
from toolkit.model import POMDP

#: Upper limit on the number of floats in one (beliefs x observations x vectors) block.
_BLOCK = 1 << 22


def left_multiply(B: np.ndarray, T_a: Any) -> np.ndarray:
    """``B @ T_a`` as a dense array, for dense or scipy.sparse ``T_a``."""
    return np.asarray(B @ T_a)


def right_multiply(T_a: Any, X: np.ndarray) -> np.ndarray:
    """``T_a @ X`` as a dense array, for dense or scipy.sparse ``T_a``."""
    return np.asarray(T_a @ X)


def _as_alphas(alphas: Any, n_states: int | None = None) -> np.ndarray:
    al = np.asarray(alphas, dtype=float)
    if al.ndim != 2 or al.shape[0] == 0:
        raise ModelError(f"alpha vectors must be a non-empty (K, S) array, got shape {al.shape}")
    if n_states is not None and al.shape[1] != n_states:
        raise ModelError(f"alpha vectors have {al.shape[1]} entries, the model has {n_states}")
    return al


def backup(
    model: POMDP,
    beliefs: np.ndarray,
    alphas: np.ndarray,
    *,
    actions_mask: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The point-based Bellman backup of ``alphas`` at each belief (see the module docstring).

    ``beliefs`` is ``(N, S)`` (or ``(S,)``), ``alphas`` ``(K, S)``. ``actions_mask`` (``(A,)`` or
    ``(N, A)`` booleans) restricts the actions allowed at each belief (the paper's
    ``A_safe``, eq. ``eq:allowed``). Returns ``(new_alphas (N, S), actions (N,), values (N,))``
    where ``values[n] = new_alphas[n] . beliefs[n]``. Ties go to the lowest action and the
    lowest vector index. Vectorised over beliefs and vectors; the loops run over actions only.
    """
    B = np.atleast_2d(np.asarray(beliefs, dtype=float))
    n_s, n_a = model.n_states, model.n_actions
    if B.ndim != 2 or B.shape[1] != n_s:
        raise ModelError(f"beliefs must have shape (N, {n_s}), got {np.shape(beliefs)}")
    al = _as_alphas(alphas, n_s)
    N = B.shape[0]
    if actions_mask is None:
        mask = np.ones((N, n_a), dtype=bool)
    else:
        mask = np.broadcast_to(np.asarray(actions_mask, dtype=bool), (N, n_a))
        empty = np.flatnonzero(~mask.any(axis=1))
        if empty.size:
            raise IltlError(f"belief {int(empty[0])} has no allowed action in actions_mask")
    gamma = model.discount
    Zt = np.transpose(model.Z, (0, 2, 1))  # (A, O, S)
    n_o = Zt.shape[1]
    AT = np.ascontiguousarray(al.T)  # (S, K): rows gathered by support
    K = al.shape[0]
    q = np.full((n_a, N), -np.inf)
    best = np.zeros((n_a, N, n_o), dtype=np.int64)
    chunk = max(1, _BLOCK // max(1, n_o * K))
    for a in range(n_a):
        rows = np.flatnonzero(mask[:, a])
        if rows.size == 0:
            continue
        tau = left_multiply(B[rows], model.T[a])  # (n, S) predicted state distributions
        supp = np.flatnonzero(np.any(tau != 0.0, axis=0))
        A_s = AT[supp]  # (U, K)
        fut = np.zeros(rows.size)
        for start in range(0, rows.size, chunk):
            sl = slice(start, start + chunk)
            succ = tau[sl][:, supp][:, None, :] * Zt[a][:, supp][None]  # (n, O, U)
            vals = succ @ A_s  # (n, O, K)
            k = np.argmax(vals, axis=2)
            best[a, rows[sl]] = k
            fut[sl] = np.take_along_axis(vals, k[..., None], axis=2)[..., 0].sum(axis=1)
        q[a, rows] = B[rows] @ model.R[a] + gamma * fut
    act = np.argmax(q, axis=0)
    new = np.empty((N, n_s))
    for a in np.unique(act):
        rows = np.flatnonzero(act == a)
        # sum_o Z_{a,o} o alpha_{k(n,o)}, accumulated over o to keep memory at (n, S)
        acc = np.zeros((rows.size, n_s))
        for o in range(n_o):
            acc += al[best[a, rows, o]] * Zt[a, o][None, :]
        new[rows] = model.R[a][None, :] + gamma * right_multiply(model.T[a], acc.T).T
    values = np.einsum("ns,ns->n", new, B)
    return new, act.astype(np.int64), values


def prune_pointwise(alphas: np.ndarray, witnesses: np.ndarray) -> np.ndarray:
    """Indices (sorted) of the vectors that are best at some witness belief (rem:1, rem:2).

    ``witnesses`` is ``(W, S)``, dense or scipy.sparse. Ties go to the lowest index. The max at
    every witness is unchanged; elsewhere the kept set is a lower approximation.
    """
    al = _as_alphas(alphas)
    W = witnesses
    if sp.issparse(W):
        if W.shape[1] != al.shape[1]:
            raise ModelError(f"witnesses have {W.shape[1]} entries, the vectors {al.shape[1]}")
        W = sp.csr_array(W)
    else:
        W = np.atleast_2d(np.asarray(W, dtype=float))
        if W.shape[1] != al.shape[1]:
            raise ModelError(f"witnesses have {W.shape[1]} entries, the vectors {al.shape[1]}")
    AT = al.T
    keep = np.zeros(al.shape[0], dtype=bool)
    n_w = W.shape[0]
    chunk = max(1, _BLOCK // max(1, al.shape[0]))
    for start in range(0, n_w, chunk):
        vals = np.asarray(W[start : start + chunk] @ AT)
        keep[np.argmax(vals, axis=1)] = True
    return np.flatnonzero(keep)


def prune_duplicates(alphas: np.ndarray, tol: float = 1e-9) -> np.ndarray:
    """Indices (sorted) of vectors left after merging those within ``tol`` of an earlier kept
    one in every entry (max-norm). The max at any belief drops by at most ``tol``.
    """
    al = _as_alphas(alphas)
    K = al.shape[0]
    sums = al.sum(axis=1)
    order = np.argsort(sums, kind="stable")
    s_sorted = sums[order]
    n_s = al.shape[1]
    removed = np.zeros(K, dtype=bool)
    # vectors within tol in every entry have row sums within S * tol: compare only that window
    hi = np.searchsorted(s_sorted, s_sorted + n_s * tol, side="right")
    for pos in range(K):
        i = order[pos]
        if removed[i] or hi[pos] <= pos + 1:
            continue
        cand = order[pos + 1 : hi[pos]]
        cand = cand[~removed[cand]]
        if cand.size == 0:
            continue
        close = np.max(np.abs(al[cand] - al[i]), axis=1) <= tol
        for j in cand[close]:
            # keep the earlier index of each merged pair, so the result is order-independent
            if j > i:
                removed[j] = True
            else:
                removed[i] = True
                break
    return np.flatnonzero(~removed)


def prune_lp(
    alphas: np.ndarray,
    *,
    A_ub: np.ndarray | None = None,
    b_ub: np.ndarray | None = None,
    tol: float = 1e-9,
) -> np.ndarray:
    """Indices (sorted) of the vectors that are not dominated (exact LP dominance).

    Vector ``i`` is kept iff ``max_{b, d} d`` subject to ``b . (alpha_i - alpha_j) >= d`` for
    every other vector ``j`` still kept, ``b`` in the simplex and ``A_ub b <= b_ub``, exceeds
    ``tol``. Vectors are examined in order against all others not yet removed, so of two equal
    vectors the later one survives and the max over the region changes by at most ``tol`` per
    removed vector. An empty region (infeasible polytope) keeps nothing. Vectors that win a
    corner of the simplex by more than ``tol`` need no LP (this is only a shortcut when the
    region is the whole simplex).
    """
    al = _as_alphas(alphas)
    K, n_s = al.shape
    if (A_ub is None) != (b_ub is None):
        raise IltlError("prune_lp: give both A_ub and b_ub, or neither")
    Ar = None if A_ub is None else np.atleast_2d(np.asarray(A_ub, dtype=float))
    br = None if b_ub is None else np.atleast_1d(np.asarray(b_ub, dtype=float))
    if Ar is not None and (Ar.shape[1] != n_s or br is None or br.shape != (Ar.shape[0],)):
        raise IltlError(f"prune_lp: A_ub must be (m, {n_s}) and b_ub (m,)")
    alive = np.ones(K, dtype=bool)
    sure = np.zeros(K, dtype=bool)
    if Ar is None and K > 1:
        # corner shortcut: the winner at a vertex by a margin > tol is never dominated
        top2 = np.argsort(-al, axis=0, kind="stable")[:2]  # (2, S)
        cols = np.arange(n_s)
        margin = al[top2[0], cols] - al[top2[1], cols]
        sure[top2[0][margin > tol]] = True
    # variables x = (b_1..b_S, d); minimise -d
    c = np.zeros(n_s + 1)
    c[-1] = -1.0
    A_eq = np.ones((1, n_s + 1))
    A_eq[0, -1] = 0.0
    bounds = [(0.0, None)] * n_s + [(None, None)]
    if K == 1:
        if Ar is None:
            return np.array([0])
        res = scipy.optimize.linprog(
            np.zeros(n_s), A_ub=Ar, b_ub=br, A_eq=np.ones((1, n_s)), b_eq=[1.0],
            bounds=[(0.0, None)] * n_s, method="highs",
        )
        return np.array([0]) if res.status == 0 else np.array([], dtype=np.int64)
    for i in range(K):
        if sure[i]:
            continue
        others = np.flatnonzero(alive)
        others = others[others != i]
        if others.size == 0:
            break
        # b . (alpha_j - alpha_i) + d <= 0
        rows = np.hstack([al[others] - al[i], np.ones((others.size, 1))])
        if Ar is not None:
            rows = np.vstack([rows, np.hstack([Ar, np.zeros((Ar.shape[0], 1))])])
            rhs = np.concatenate([np.zeros(others.size), br])
        else:
            rhs = np.zeros(others.size)
        res = scipy.optimize.linprog(
            c, A_ub=rows, b_ub=rhs, A_eq=A_eq, b_eq=[1.0], bounds=bounds, method="highs"
        )
        if res.status == 2:  # infeasible: the region is empty
            return np.array([], dtype=np.int64)
        if res.status != 0:
            raise IltlError(f"prune_lp: the LP for vector {i} failed ({res.message})")
        if -res.fun <= tol:
            alive[i] = False
    return np.flatnonzero(alive)


def values(alphas: np.ndarray, beliefs: np.ndarray) -> np.ndarray:
    """``max_k alpha_k . b`` for each belief (``(N,)``; a scalar array for one belief)."""
    al = _as_alphas(alphas)
    return np.asarray(np.asarray(beliefs, dtype=float) @ al.T).max(axis=-1)


__all__ = [
    "backup",
    "left_multiply",
    "prune_duplicates",
    "prune_lp",
    "prune_pointwise",
    "right_multiply",
    "values",
]
