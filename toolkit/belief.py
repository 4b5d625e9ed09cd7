"""The Bayes filter over beliefs (the paper's eq. "belief update").

For a belief ``b``, action ``a`` and observation ``o``::

    b'(s') = Z[a, s', o] * sum_s T[a, s, s'] b(s)  /  P(o | b, a)
    P(o | b, a) = sum_s' Z[a, s', o] * sum_s T[a, s, s'] b(s)

:func:`sparse_successors` is the sparse, batched kernel: it takes a batch of beliefs and one
action (prepared once as a :class:`BayesAction`; :func:`bayes_actions` keeps one per model
action) and returns, sparsely, the update for every observation of positive probability, with
the *structural* support of each successor (see below). The exact verifier and the product's
successors (:meth:`toolkit.product.Product.successors`) use it.

The dense front-ends share one private core (``_predict_dense``: ``B T[a]`` as one matrix
product, also the kernel's dense path; ``_normalise_rows``: division by dense row sums):
:func:`update_rows` is the one-observation-per-row form for dense beliefs (the sampler, the
executed learned policy), reporting impossible observations as zero rows; :func:`update` is
the same raising :class:`~toolkit.errors.ZeroProbabilityObservation`; :func:`successors` gives
every observation at once. They keep values below the double range as they are (a dense
belief's support is its nonzero entries) and give the numbers they always gave.

Nothing here loops over beliefs in Python; dense and sparse ``T[a]`` are handled alike, and a
sparse ``T[a]`` is never made dense.

Supports and floating point (:func:`sparse_successors`)
    The structural support of the successor of ``b`` under ``(a, o)`` is
    ``{s' : T[a](s, s') > 0 for some s in supp(b), Z[a](s', o) > 0}``, whatever the values;
    a sparse input's pattern is its support (explicit zeros are states whose value
    underflowed). Where a value of the update is below the smallest normal double
    (``2.2e-308``) it is set to 0 and the successor renormalised: the state stays in the
    support with value 0 (in a batch where some value may underflow, every successor is
    renormalised). An observation of positive structural probability whose float
    probability is 0 has no successor computed; its belief is reported in ``lost``.
    A batch whose beliefs cannot underflow in the update (every value at least
    :attr:`BayesAction.floor`) has the float support as structural support and, for a dense
    ``T[a]`` and dense beliefs, takes plain dense matrix products.

An observation of probability zero has no Bayes update; :func:`update` then raises
:class:`~toolkit.errors.ZeroProbabilityObservation` naming the action and the observation, and
:func:`successors` and :func:`update_rows` report probability 0 with an all-zero row, never a
NaN belief.
"""

from __future__ import annotations

import math
import weakref
from collections.abc import Sequence
from functools import cached_property
from typing import Any, NamedTuple

import numpy as np
import scipy.sparse as sp

try:  # scipy's C++ csr kernels, called without building scipy objects (see _matmul)
    from scipy.sparse import _sparsetools as _st
except ImportError:  # pragma: no cover
    _st = None

from toolkit.errors import ModelError, ZeroProbabilityObservation
from toolkit.model import POMDP

__all__ = [
    "BayesAction",
    "RowUpdates",
    "SparseSuccessors",
    "Successors",
    "bayes_actions",
    "expected_reward",
    "observation_probabilities",
    "predict",
    "sparse_successors",
    "successors",
    "update",
    "update_rows",
]

#: The smallest normal double: below it a belief value has lost its relative precision and
#: :func:`sparse_successors` sets it to 0 (the state stays in the structural support).
TINY = float(np.finfo(float).tiny)


# -- one action, prepared for the kernel ----------------------------------------------------------


class _Csr(NamedTuple):
    """The arrays of a csr matrix: row ``r`` is ``cols/vals[ptr[r]:ptr[r + 1]]``."""

    ptr: np.ndarray
    cols: np.ndarray
    vals: np.ndarray


class BayesAction:
    """``T[a]`` (dense or scipy sparse, ``(S, S)``) and ``Z[a]`` (``(S, O)``) of one action,
    prepared once for the Bayes kernel (eq. "belief update"); :func:`bayes_actions` keeps one
    per model action. Derived forms are built on first use and cached; a sparse ``T`` is
    never made dense."""

    def __init__(self, T: Any, Z: Any) -> None:
        self.T = T
        # As stored (not made contiguous): the dense products then add in the model's own
        # memory order, so results do not depend on how Z is laid out here.
        self.Z = np.asarray(Z, dtype=float)
        self.n_states, self.n_observations = self.Z.shape
        self.dense_T = not sp.issparse(T)

    @cached_property
    def floor(self) -> float:
        """Beliefs whose values are all at least ``floor`` cannot underflow in this update:
        ``floor * min T * min Z >= 4 * tiny`` over the positive entries."""
        scale = _min_positive(self.T) * _min_positive(self.Z)
        return 4 * TINY / scale if scale > 0 else math.inf

    @cached_property
    def Ts(self) -> _Csr:
        """``T`` in csr form: sorted int64 indices, only its positive entries."""
        Ts = sp.csr_array(self.T)
        if not (Ts.data > 0).all():
            Ts = sp.csr_array((Ts.data * (Ts.data > 0), Ts.indices, Ts.indptr), shape=Ts.shape)
            Ts.eliminate_zeros()
        if not Ts.has_sorted_indices:
            Ts = Ts.copy()
            Ts.sort_indices()
        return _Csr(Ts.indptr.astype(np.int64), Ts.indices.astype(np.int64), Ts.data)

    @cached_property
    def Tc(self) -> _Csr:
        """``T + 0j``: one sparse product with ``B + 1j`` (``1j`` on the support) gives the
        values of ``b T`` as its real part and the structural pattern as its nonzero
        imaginary part (a sum of positive ``T`` entries)."""
        Ts = self.Ts
        return _Csr(Ts.ptr, Ts.cols, Ts.vals.astype(complex))

    @cached_property
    def Tt(self) -> sp.csr_array:
        """``T`` transposed, in csr form with sorted indices: ``Tt @ b`` is ``b T`` for one
        dense belief without building a transposed matrix on every call."""
        Tt = sp.csr_array(sp.csr_array(self.T).T)
        Tt.sort_indices()
        return Tt

    def predict(self, b: np.ndarray) -> np.ndarray:
        """``b T`` for dense beliefs ``(S,)`` or ``(N, S)`` (a sparse ``T`` stays sparse)."""
        if self.dense_T or b.ndim != 1:
            return _predict_dense(b, self.T)
        return np.asarray(self.Tt @ b)

    @cached_property
    def Zs(self) -> sp.csr_array:
        """``Z`` as csr with its positive entries."""
        return sp.csr_array(self.Z * (self.Z > 0))

    @cached_property
    def single_observation(self) -> bool:
        """Whether every state has exactly one observation of positive probability."""
        return bool((np.diff(self.Zs.indptr) == 1).all())


def _min_positive(M: Any) -> float:
    data = M.data if sp.issparse(M) else np.asarray(M).ravel()
    pos = data[data > 0]
    return float(pos.min()) if pos.size else 1.0


_KERNELS: weakref.WeakKeyDictionary[POMDP, tuple[BayesAction, ...]] = (
    weakref.WeakKeyDictionary())


def bayes_actions(model: POMDP) -> tuple[BayesAction, ...]:
    """One :class:`BayesAction` per action of ``model``, built once per model and kept for
    as long as the model lives."""
    got = _KERNELS.get(model)
    if got is None:
        got = _KERNELS[model] = tuple(BayesAction(model.T[a], model.Z[a])
                                      for a in range(model.n_actions))
    return got


# -- the kernel: all observations, sparse, structural supports ------------------------------------


class SparseSuccessors(NamedTuple):
    """The Bayes successors of some beliefs under one action (:func:`sparse_successors`).

    Successor ``j`` is the update of belief ``row[j]`` (a row of the input) for observation
    ``observations[j]``, of probability ``probabilities[j] = P(o | b, a)``; its structural
    support is ``cols[ptr[j]:ptr[j + 1]]`` (ascending) and its values ``vals[...]`` (0 where
    the double underflowed). Successors are grouped by belief in the order of ``rows``: those
    of ``rows[k]`` are ``start[k]:start[k + 1]``, by ascending observation. ``lost`` lists the
    rows with an observation of positive structural probability whose float probability is
    0: that successor is missing.
    """

    ptr: np.ndarray
    cols: np.ndarray
    vals: np.ndarray
    row: np.ndarray
    start: np.ndarray
    probabilities: np.ndarray
    observations: np.ndarray
    lost: np.ndarray

    def normalised(self) -> np.ndarray:
        """``probabilities`` divided by their sum per belief: the belief MDP's edge
        probabilities (for a ``lost`` belief, over the successors that were computed)."""
        tot = np.bincount(self.row, weights=self.probabilities)
        return self.probabilities / tot[self.row]


def sparse_successors(beliefs: Any, action: BayesAction, rows: Sequence[int] | None = None, *,
                      dense: np.ndarray | None = None, flush: bool = True) -> SparseSuccessors:
    """The Bayes updates (eq. "belief update") of ``beliefs[rows]`` under one action, for
    every observation of positive probability at once, with structural supports (module
    docstring).

    ``beliefs`` is a batch ``(N, S)``: a scipy sparse array whose pattern is each belief's
    support (explicit zeros allowed), the ``(indptr, indices, data)`` of such a csr array
    (sorted indices), or a dense array (support: the nonzero entries). ``rows`` are distinct
    row indices (default: all rows). ``dense``, if given, is the same batch as a dense array:
    with a dense ``T`` it lets a batch that cannot underflow take dense matrix products.
    ``flush=False`` keeps values below the smallest normal double as computed (for callers
    that return dense beliefs without their structural supports, where a flushed value would
    read as outside the support).
    """
    if sp.issparse(beliefs) or isinstance(beliefs, tuple):
        B, D = _csr(beliefs, action.n_states), dense
    else:
        D = np.atleast_2d(np.asarray(beliefs, dtype=float))
        B = _csr(D, action.n_states)
    n_all = B.ptr.size - 1
    idx = np.arange(n_all) if rows is None else np.asarray(rows, dtype=np.intp).reshape(-1)
    if idx.size == 0:
        return _empty_successors()
    everything = rows is None or (idx.size == n_all and bool((idx == np.arange(n_all)).all()))
    Br = B if everything else _take(B, idx)
    risky = bool(Br.vals.size) and float(Br.vals.min()) < action.floor
    if D is not None and action.dense_T and not risky:
        return _dense_successors(D if everything else D[idx], action, idx)
    return _sparse_successors(Br, action, idx, risky, flush)


def _csr(B: Any, n_states: int) -> _Csr:
    """The csr arrays of beliefs ``B`` (int64 indices, sorted; the pattern is the support):
    a scipy sparse array, its ``(indptr, indices, data)``, or a dense array."""
    if isinstance(B, tuple):
        ptr, cols, vals = B
        shape: tuple[int, ...] = (len(ptr) - 1, n_states)
    elif sp.issparse(B):
        Bs = sp.csr_array(B)
        if not Bs.has_sorted_indices:
            Bs = Bs.copy()
            Bs.sort_indices()
        ptr, cols, vals, shape = Bs.indptr, Bs.indices, Bs.data, Bs.shape
    else:
        D = np.atleast_2d(np.asarray(B, dtype=float))
        rr, cols = np.nonzero(D)
        ptr, vals, shape = np.searchsorted(rr, np.arange(D.shape[0] + 1)), D[rr, cols], D.shape
    if len(shape) != 2 or shape[1] != n_states:
        raise ModelError(f"beliefs must have shape (N, {n_states}), got {shape}")
    return _Csr(np.asarray(ptr, dtype=np.int64), np.asarray(cols, dtype=np.int64),
                np.asarray(vals, dtype=float))


def _take(B: _Csr, idx: np.ndarray) -> _Csr:
    """Rows ``idx`` of ``B``."""
    lens = B.ptr[idx + 1] - B.ptr[idx]
    ptr = np.zeros(idx.size + 1, dtype=np.int64)
    np.cumsum(lens, out=ptr[1:])
    pos = np.repeat(B.ptr[idx] - ptr[:-1], lens) + np.arange(int(ptr[-1]))
    return _Csr(ptr, B.cols[pos], B.vals[pos])


def _empty_successors() -> SparseSuccessors:
    z = np.zeros(0, dtype=np.int64)
    return SparseSuccessors(np.zeros(1, dtype=np.int64), z, np.zeros(0), z,
                            np.zeros(1, dtype=np.int64), np.zeros(0), z, z)


def _dense_successors(B: np.ndarray, act: BayesAction, idx: np.ndarray) -> SparseSuccessors:
    """The kernel for a dense ``T`` and dense beliefs that cannot underflow: dense products,
    the float support is the structural one."""
    pred = _predict_dense(B, act.T)
    joint = pred @ act.Z
    rr, oo = np.nonzero(joint > 0)
    p = joint[rr, oo]
    Bn = pred[rr] * act.Z[:, oo].T / p[:, None]
    r2, cols = np.nonzero(Bn)
    ptr = np.searchsorted(r2, np.arange(rr.size + 1))
    start = np.searchsorted(rr, np.arange(idx.size + 1))
    return SparseSuccessors(ptr, cols, Bn[r2, cols], idx[rr], start, p, oo.astype(np.int64),
                            np.zeros(0, dtype=np.int64))


def _sparse_successors(Br: _Csr, act: BayesAction, idx: np.ndarray, risky: bool,
                       flush: bool = True) -> SparseSuccessors:
    """The kernel on csr beliefs ``Br`` (rows ``idx`` of the input). ``risky``: some value may
    underflow, so the support is propagated structurally and tiny values are flushed."""
    n, n_obs = Br.ptr.size - 1, act.n_observations
    pr, ps, pv = _predict_sparse(Br, act, risky)
    # Every predicted entry times every positive Z(s', o), in (r, s', o) order.
    Zs = act.Zs
    if act.single_observation:
        zi = ps
        er, es = pr, ps
        ev = pv * Zs.data[zi]
    else:
        cnt = np.diff(Zs.indptr)[ps]
        cs = np.cumsum(cnt)
        zi = np.repeat(Zs.indptr[ps] - (cs - cnt), cnt) + np.arange(int(cs[-1]) if cs.size else 0)
        er, es = np.repeat(pr, cnt), np.repeat(ps, cnt)
        ev = np.repeat(pv, cnt) * Zs.data[zi]
    key = er * n_obs + Zs.indices[zi]
    if key.size > 1 and not (key[1:] >= key[:-1]).all():
        order = np.argsort(key, kind="stable")  # by (r, o); states stay ascending
        key, es, ev = key[order], es[order], ev[order]
    first = np.empty(key.size, dtype=bool)
    first[:1] = True
    np.not_equal(key[1:], key[:-1], out=first[1:])
    gid = np.cumsum(first) - 1
    gkey = key[first]
    # P(o | b, a): the entries of each (r, o) in ascending states, as a sparse-dense product.
    p = np.bincount(gid, weights=ev, minlength=gkey.size)
    grow = gkey // n_obs
    lost = np.zeros(0, dtype=np.int64)
    if not (p > 0).all():  # an observation the doubles cannot represent
        ok = p > 0
        lost = idx[np.unique(grow[~ok])]
        keep = ok[gid]
        gid = (np.cumsum(ok) - 1)[gid[keep]]
        es, ev, gkey, p, grow = es[keep], ev[keep], gkey[ok], p[ok], grow[ok]
        first = np.empty(gid.size, dtype=bool)
        first[:1] = True
        np.not_equal(gid[1:], gid[:-1], out=first[1:])
    vals = ev / p[gid]
    if risky and flush:
        vals = _flush(vals, gid, p.size)
    ptr = np.append(np.flatnonzero(first), gid.size)
    start = np.searchsorted(grow, np.arange(n + 1))
    return SparseSuccessors(ptr, es, vals, idx[grow], start, p, gkey - grow * n_obs, lost)


def _predict_sparse(Br: _Csr, act: BayesAction, structural: bool
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``b T`` for csr beliefs as sorted entries ``(row, state, value)``: the float support
    (no belief can underflow), or the structural one (values 0 where they underflowed)."""
    if structural:
        ptr, cols, vals = _matmul(_Csr(Br.ptr, Br.cols, Br.vals + 1j), act.Tc, act.n_states)
        vals = vals.real.copy()
    else:
        ptr, cols, vals = _matmul(Br, act.Ts, act.n_states)
    return np.repeat(np.arange(ptr.size - 1), np.diff(ptr)), cols, vals


def _matmul(A: _Csr, B: _Csr, n_col: int) -> _Csr:
    """The csr product ``A B`` with sorted indices: for each ``(r, s')`` the sum over ``s``
    ascending of ``A(r, s) B(s, s')`` (entries whose sum is 0 are left out), by scipy's
    sparse kernels without building scipy objects."""
    n_row = A.ptr.size - 1
    if _st is None:  # older or newer scipy without the kernels (tested by monkeypatching)
        C = sp.csr_array(sp.csr_array((A.vals, A.cols, A.ptr), shape=(n_row, B.ptr.size - 1))
                         @ sp.csr_array((B.vals, B.cols, B.ptr), shape=(B.ptr.size - 1, n_col)))
        C.sort_indices()
        return _Csr(C.indptr.astype(np.int64), C.indices.astype(np.int64), C.data)
    nnz = _st.csr_matmat_maxnnz(n_row, n_col, A.ptr, A.cols, B.ptr, B.cols)
    ptr = np.empty(n_row + 1, dtype=np.int64)
    cols = np.empty(nnz, dtype=np.int64)
    vals = np.empty(nnz, dtype=np.result_type(A.vals, B.vals))
    _st.csr_matmat(n_row, n_col, A.ptr, A.cols, A.vals, B.ptr, B.cols, B.vals, ptr, cols, vals)
    nnz = int(ptr[-1])
    cols, vals = cols[:nnz], vals[:nnz]
    _st.csr_sort_indices(n_row, ptr, cols, vals)
    return _Csr(ptr, cols, vals)


def _flush(vals: np.ndarray, gid: np.ndarray, n_groups: int) -> np.ndarray:
    """Values below the smallest normal double set to 0, and every successor renormalised
    (so a risky batch's numbers do not depend on which of its values flushed)."""
    vals[vals < TINY] = 0.0
    return vals / np.bincount(gid, weights=vals, minlength=n_groups)[gid]


# -- dense front-ends ------------------------------------------------------------------------------


def _beliefs(model: POMDP, b: Any) -> np.ndarray:
    b = np.asarray(b, dtype=float)
    if b.ndim not in (1, 2) or b.shape[-1] != model.n_states:
        raise ModelError(
            f"a belief must have shape ({model.n_states},) or (N, {model.n_states}), "
            f"got {b.shape}"
        )
    return b


def predict(model: POMDP, b: np.ndarray, action: int | str) -> np.ndarray:
    """The predicted state distribution ``b T[a]`` before the observation."""
    a = model.action_index(action)
    b = _beliefs(model, b)
    return _predict_dense(b, model.T[a])


def _predict_dense(B: np.ndarray, T: Any) -> np.ndarray:
    """``B T`` for dense beliefs (one matrix product; a sparse ``T`` stays sparse)."""
    return np.asarray(B @ T)


def observation_probabilities(model: POMDP, b: np.ndarray, action: int | str) -> np.ndarray:
    """``P(o | b, a)`` for every observation: shape ``(O,)``, or ``(N, O)`` for a batch."""
    a = model.action_index(action)
    return predict(model, b, a) @ model.Z[a]


class RowUpdates(NamedTuple):
    """One Bayes update per belief (:func:`update_rows`): ``beliefs[n]`` is the update of
    belief ``n`` for its observation, of probability ``probabilities[n] = P(o_n | b_n, a)``
    (the normaliser); a row of probability 0 is all zeros."""

    beliefs: np.ndarray
    probabilities: np.ndarray


def update_rows(model: POMDP | BayesAction, b: np.ndarray, action: int | str,
                observations: Any) -> RowUpdates:
    """The Bayes update of each dense belief ``b[n]`` after ``action`` and its own
    observation ``observations[n]`` (one observation for all if a scalar): the
    one-observation form of the Bayes update (eq. "belief update") for dense beliefs.
    ``model`` may be a :class:`BayesAction` (``action`` is then ignored and the observations
    must be indices; nothing is checked). Impossible observations are reported (probability
    0, zero row), not raised. A single belief ``(S,)`` gives shapes ``(S,)`` and ``()``."""
    if isinstance(model, BayesAction):
        act = model
        b = np.asarray(b, dtype=float)
        obs = np.asarray(observations, dtype=np.intp)
    else:
        act = bayes_actions(model)[model.action_index(action)]
        b = _beliefs(model, b)
        obs = _observation_indices(model, b, observations)
    pred = act.predict(b)
    if b.ndim == 1:
        return RowUpdates(*_normalise_rows(pred * act.Z[:, int(obs)]))
    if obs.ndim == 0:
        return RowUpdates(*_normalise_rows(pred * act.Z[:, int(obs)]))
    return RowUpdates(*_normalise_rows(pred * act.Z[:, obs].T))


def _normalise_rows(unnorm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rows of ``pred(s') Z(s', o)`` (last axis: states) divided by their sums, which are
    ``P(o | b, a)``; rows of sum 0 stay zero."""
    norm = unnorm.sum(axis=-1)
    pos = norm > 0
    if pos.all():
        return unnorm / norm[..., None], norm
    return unnorm / np.where(pos, norm, 1.0)[..., None], norm


def _observation_indices(model: POMDP, b: np.ndarray, observation: Any) -> np.ndarray:
    """Observation indices: one per belief of a batch, or one (a name or index) for all."""
    if isinstance(observation, np.ndarray) and observation.ndim == 1:
        if b.ndim != 2 or observation.shape[0] != b.shape[0]:
            raise ModelError("an array of observations needs a batch of as many beliefs")
        obs = observation.astype(np.intp)
        if obs.size and (obs.min() < 0 or obs.max() >= model.n_observations):
            raise ModelError(f"observation index out of range 0..{model.n_observations - 1}")
        return obs
    return np.asarray(model.observation_index(observation), dtype=np.intp)


def update(
    model: POMDP, b: np.ndarray, action: int | str, observation: int | str | np.ndarray
) -> np.ndarray:
    """The Bayes update of ``b`` after ``action`` and ``observation`` (eq. "belief update").

    ``b`` may be a batch ``(N, S)``; ``observation`` is then one observation for all, or an
    array of ``N`` observation indices. Raises :class:`ZeroProbabilityObservation` if the
    observation has probability zero for any belief (:func:`update_rows` reports it).

    Examples
    --------
    >>> from toolkit.domains import tiger
    >>> m = tiger()
    >>> b = update(m, m.p0, "listen", "tiger-left")
    >>> b
    array([0.85, 0.15])
    >>> np.round(update(m, b, "listen", "tiger-left"), 4)
    array([0.9698, 0.0302])

    A batch of beliefs, one observation index each:

    >>> update(m, np.tile(m.p0, (2, 1)), "listen", np.array([0, 1]))
    array([[0.85, 0.15],
           [0.15, 0.85]])
    """
    a = model.action_index(action)
    b = _beliefs(model, b)
    obs = _observation_indices(model, b, observation)
    out = update_rows(bayes_actions(model)[a], b, a, obs)
    zero = np.flatnonzero(np.atleast_1d(out.probabilities) <= 0)
    if zero.size:
        o = int(obs) if obs.ndim == 0 else int(obs[zero[0]])
        raise ZeroProbabilityObservation(model.actions[a], model.observations[o])
    return out.beliefs


class Successors(NamedTuple):
    """All observation successors of a batch of beliefs under one action.

    ``probabilities[n, o]`` is ``P(o | b_n, a)``; ``beliefs[n, o]`` is the Bayes update of
    ``b_n`` for ``o`` where that probability is positive, and all zeros where it is 0.
    """

    probabilities: np.ndarray
    beliefs: np.ndarray


def successors(model: POMDP, b: np.ndarray, action: int | str) -> Successors:
    """Bayes updates for every observation at once: shapes ``(N, O)`` and ``(N, O, S)``.

    A single belief ``(S,)`` gives shapes ``(O,)`` and ``(O, S)``. This is the belief MDP's
    transition law T_D (the paper's Definition "belief MDP") restricted to ``b``: the dense
    form of :func:`update_rows` with every observation (:func:`sparse_successors` is the
    sparse one).
    """
    a = model.action_index(action)
    b = _beliefs(model, b)
    act = bayes_actions(model)[a]
    pred = _predict_dense(np.atleast_2d(b), act.T)  # (N, S)
    beliefs, prob = _normalise_rows(pred[:, None, :] * act.Z.T[None, :, :])  # (N, O, S)
    if b.ndim == 1:
        return Successors(prob[0], beliefs[0])
    return Successors(prob, beliefs)


def expected_reward(model: POMDP, b: np.ndarray, action: int | str) -> np.ndarray | float:
    """``r_D(b, a) = sum_s b(s) R[a, s]`` (the paper's Definition "belief MDP")."""
    a = model.action_index(action)
    out = _beliefs(model, b) @ model.R[a]
    return float(out) if np.ndim(out) == 0 else out
