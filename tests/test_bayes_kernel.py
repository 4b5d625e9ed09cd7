"""The one Bayes kernel (toolkit.belief.sparse_successors) and its front-ends against a
brute-force reference of the paper's eq. "belief update" with structural supports."""

from __future__ import annotations

import gc
import tracemalloc
import weakref

import numpy as np
import pytest
import scipy.sparse as sp
from hypothesis import event, given, settings
from hypothesis import strategies as st

from automata.translator import translate
from tests.model_strategies import transitions
from toolkit import belief
from toolkit.belief import (
    TINY,
    BayesAction,
    bayes_actions,
    sparse_successors,
    update_rows,
)
from toolkit.errors import ZeroProbabilityObservation
from toolkit.model import POMDP
from toolkit.product import product


@st.composite
def models(draw: st.DrawFn) -> POMDP:
    """A small POMDP: one or two successors per (s, a) (tests.model_strategies), observation
    rows with structural zeros, dense or sparse T."""
    S = draw(st.integers(1, 6))
    n_obs = draw(st.integers(1, 4))
    T = transitions(draw, S, 2)
    Z = np.zeros((2, S, n_obs))
    for a in range(2):
        for s in range(S):
            obs = draw(st.lists(st.integers(0, n_obs - 1), min_size=1, max_size=n_obs, unique=True))
            w = draw(st.lists(st.integers(1, 4), min_size=len(obs), max_size=len(obs)))
            Z[a, s, obs] = np.array(w, float) / sum(w)
    m = POMDP.create(S, 2, n_obs, list(T), Z, np.zeros((2, S)), 0.9)
    return m.with_storage("sparse") if draw(st.booleans()) else m.with_storage("dense")


@st.composite
def sparse_beliefs(draw: st.DrawFn, S: int) -> sp.csr_array:
    """A batch of 1 to 4 beliefs as csr arrays: random supports, some support entries
    explicit zeros (a state whose value underflowed), values spread over many magnitudes."""
    n = draw(st.integers(1, 4))
    rows, cols, vals = [], [], []
    for r in range(n):
        supp = draw(st.lists(st.integers(0, S - 1), min_size=1, max_size=S, unique=True))
        supp.sort()
        v = [draw(st.sampled_from([1.0, 0.5, 1e-3, 1e-200, 1e-307, 0.0])) for _ in supp]
        v[0] = v[0] or 1.0  # a belief has some mass
        tot = sum(v)
        rows += [r] * len(supp)
        cols += supp
        vals += [x / tot for x in v]
    B = sp.csr_array((vals, (rows, cols)), shape=(n, S))
    B.sort_indices()
    return B


def _reference(model: POMDP, B: sp.csr_array, a: int) -> list[dict[int, tuple]]:
    """Per belief and observation: (P(o | b, a), structural support, values) by loops; values
    of the support below the smallest normal double are 0 and the rest renormalised."""
    T, Z = model.T_dense()[a], model.Z[a]
    S, n_obs = Z.shape
    out = []
    for r in range(B.shape[0]):
        supp = B.indices[B.indptr[r]:B.indptr[r + 1]].tolist()
        b = B.toarray()[r]
        res = {}
        for o in range(n_obs):
            struct = [t for t in range(S) if Z[t, o] > 0 and any(T[s, t] > 0 for s in supp)]
            if not struct:
                continue
            num = [Z[t, o] * sum(T[s, t] * b[s] for s in supp) for t in struct]
            res[o] = (sum(num), struct, num)
        out.append(res)
    return out


@settings(max_examples=150, deadline=None)
@given(data=st.data())
def test_kernel_matches_the_brute_force_reference(data: st.DataObject) -> None:
    model = data.draw(models())
    B = data.draw(sparse_beliefs(model.n_states))
    for a in range(model.n_actions):
        act = BayesAction(model.T[a], model.Z[a])
        u = sparse_successors(B, act)
        ref = _reference(model, B, a)
        assert u.start[0] == 0 and u.start[-1] == u.observations.size
        for r, want in enumerate(ref):
            lo, hi = int(u.start[r]), int(u.start[r + 1])
            got_obs = u.observations[lo:hi].tolist()
            positive = [o for o, (p, _, _) in sorted(want.items()) if p > 0]
            if r in u.lost.tolist():  # an observation whose probability underflowed
                event("lost")
                assert set(got_obs) < set(want)
            else:
                assert got_obs == positive
            assert (u.row[lo:hi] == r).all()
            for j, o in zip(range(lo, hi), got_obs, strict=True):
                p, struct, num = want[o]
                assert u.probabilities[j] == pytest.approx(p, rel=1e-12, abs=1e-300)
                cols = u.cols[u.ptr[j]:u.ptr[j + 1]]
                vals = u.vals[u.ptr[j]:u.ptr[j + 1]]
                assert cols.tolist() == struct  # the structural support, ascending
                exact = np.array(num) / p
                big = exact >= 1e-290
                np.testing.assert_allclose(vals[big], exact[big], rtol=1e-12)
                assert (vals[exact < TINY] == 0).all()  # underflow: 0, still in the support
                if (vals == 0).any():
                    event("a support entry of value 0")
                assert vals.sum() == pytest.approx(1.0, rel=1e-12)
            if hi > lo and r not in u.lost.tolist():
                assert u.normalised()[lo:hi].sum() == pytest.approx(1.0, rel=1e-12)


@settings(max_examples=80, deadline=None)
@given(data=st.data())
def test_front_ends_are_the_kernel(data: st.DataObject) -> None:
    """update_rows, successors and Product.successors give the kernel's numbers (on beliefs
    that cannot underflow: the dense front-ends have no structural supports)."""
    model = data.draw(models())
    S = model.n_states
    rng = np.random.default_rng(data.draw(st.integers(0, 2**32 - 1)))
    B = rng.dirichlet(np.ones(S), size=3) * (rng.random((3, S)) < 0.7)
    B[:, 0] += 0.2
    B /= B.sum(axis=1, keepdims=True)
    prod = product(model, translate("true"))
    for a in range(model.n_actions):
        u = sparse_successors(sp.csr_array(B), bayes_actions(model)[a])
        dense = np.zeros((u.observations.size, S))
        dense[np.repeat(np.arange(u.observations.size), np.diff(u.ptr)), u.cols] = u.vals
        rows = update_rows(model, B[u.row], a, u.observations)
        np.testing.assert_allclose(rows.beliefs, dense, rtol=1e-14, atol=1e-300)
        np.testing.assert_allclose(rows.probabilities, u.probabilities, rtol=1e-14)
        succ = belief.successors(model, B, a)
        np.testing.assert_allclose(succ.probabilities[u.row, u.observations], u.probabilities,
                                   rtol=1e-14)
        assert (succ.probabilities > 0).sum() == u.observations.size
        for r in range(3):
            sel = u.row == r
            ps = prod.successors(B[r], prod.initial_state, a)
            np.testing.assert_array_equal(ps.observations, u.observations[sel])
            np.testing.assert_allclose(ps.beliefs, dense[sel], rtol=1e-14, atol=1e-300)
            np.testing.assert_allclose(ps.probabilities, u.normalised()[sel], rtol=1e-14)


def _two_state(z_right: float) -> POMDP:
    """Two states that never move; state 0 emits "l" with probability 0.99, state 1 emits
    "r" with probability ``z_right`` (and "l" otherwise)."""
    T = np.array([np.eye(2)])
    Z = np.array([[[0.99, 0.01], [1.0 - z_right, z_right]]])
    return POMDP.create(["L", "R"], ["wait"], ["l", "r"], T, Z, np.zeros((1, 2)), 0.9)


def test_structural_support_survives_underflow() -> None:
    """A value pushed below the smallest normal double becomes 0 but its state stays in the
    support, and a zero-valued support entry keeps its state in every successor's support."""
    m = _two_state(0.99)  # "l" divides b(R) by 99 relative to b(L)
    act = bayes_actions(m)[0]
    B = sp.csr_array(np.array([[1.0 - 1e-306, 1e-306]]))
    u = sparse_successors(B, act)
    j = int(np.flatnonzero(u.observations == 0)[0])  # "l"
    cols, vals = u.cols[u.ptr[j]:u.ptr[j + 1]], u.vals[u.ptr[j]:u.ptr[j + 1]]
    assert cols.tolist() == [0, 1] and vals.tolist() == [1.0, 0.0]
    # Feed the successor back: the zero entry is structural, its state stays.
    B2 = sp.csr_array((vals, cols, [0, 2]), shape=(1, 2))
    u2 = sparse_successors(B2, act)
    assert u2.observations.tolist() == [0, 1]
    for k in range(2):
        assert u2.cols[u2.ptr[k]:u2.ptr[k + 1]].tolist() == [0, 1]
    # Product.successors returns dense beliefs without supports: it keeps the value instead.
    ps = product(m, translate("true")).successors(np.array([1.0 - 1e-306, 1e-306]), 0, 0)
    assert ps.beliefs[0][0] == 1.0 and 0 < ps.beliefs[0][1] < 1e-300
    kept = sparse_successors(B, act, flush=False)
    assert kept.cols.tolist() == u.cols.tolist() and (kept.vals[u.vals == 0] > 0).all()


def test_zero_probability_observations() -> None:
    """Impossible observations: no successor (kernel), a zero row (update_rows, successors),
    an error naming them (update). Positive structurally but 0 in doubles: ``lost``."""
    m = _two_state(1.0)  # state R always emits "r"
    act = bayes_actions(m)[0]
    b = np.array([1.0, 0.0])
    u = sparse_successors(b, act)  # dense input: support {L}; "r" is impossible
    assert u.observations.tolist() == [0, 1] and u.probabilities[1] == pytest.approx(0.01)
    m0 = POMDP.create(["L", "R"], ["wait"], ["l", "r"], np.array([np.eye(2)]),
                      np.array([[[1.0, 0.0], [0.0, 1.0]]]), np.zeros((1, 2)), 0.9)
    act0 = bayes_actions(m0)[0]
    u = sparse_successors(b, act0)
    assert u.observations.tolist() == [0] and not u.lost.size
    rows = update_rows(m0, np.array([b, b]), 0, np.array([0, 1]))
    assert rows.probabilities.tolist() == [1.0, 0.0]
    assert rows.beliefs.tolist() == [[1.0, 0.0], [0.0, 0.0]]
    succ = belief.successors(m0, b, 0)
    assert succ.probabilities.tolist() == [1.0, 0.0] and not succ.beliefs[1].any()
    with pytest.raises(ZeroProbabilityObservation, match="'r'"):
        belief.update(m0, b, 0, "r")
    # R in the support with value 0: "r" has positive structural probability, 0 in doubles.
    Bz = sp.csr_array((np.array([1.0, 0.0]), np.array([0, 1]), np.array([0, 2])), shape=(1, 2))
    u = sparse_successors(Bz, act0)
    assert u.lost.tolist() == [0] and u.observations.tolist() == [0]


def test_rows_select_and_group() -> None:
    rng = np.random.default_rng(0)
    from tests.conftest import random_model

    m = random_model(rng, 6, 2, 3, zeros=0.5).with_storage("sparse")
    B = rng.dirichlet(np.ones(6), size=5)
    act = bayes_actions(m)[1]
    full = sparse_successors(B, act)
    part = sparse_successors(sp.csr_array(B), act, [1, 3])
    assert part.row.tolist() == [r for r in full.row.tolist() if r in (1, 3)]
    sel = np.isin(full.row, [1, 3])
    np.testing.assert_array_equal(part.probabilities, full.probabilities[sel])
    assert part.start.tolist()[-1] == int(sel.sum())
    swapped = sparse_successors(B, act, [3, 1])  # in the order asked for
    assert swapped.row.tolist() == [3] * int((full.row == 3).sum()) + [1] * int(
        (full.row == 1).sum())
    np.testing.assert_array_equal(swapped.probabilities,
                                  np.concatenate([full.probabilities[full.row == 3],
                                                  full.probabilities[full.row == 1]]))
    perm = sparse_successors(B, act, [1, 0, 2, 3, 4])
    assert perm.row[:int((full.row == 1).sum())].tolist() == [1] * int((full.row == 1).sum())
    empty = sparse_successors(B, act, [])
    assert empty.observations.size == 0 and empty.start.tolist() == [0]


def test_bayes_actions_are_cached_per_model() -> None:
    m = _two_state(0.5)
    assert bayes_actions(m) is bayes_actions(m)
    key = weakref.ref(m)
    assert key() in belief._KERNELS
    del m
    gc.collect()
    assert key() is None  # nothing but the model kept it: the cache holds it weakly


def test_a_large_sparse_T_is_never_dense() -> None:
    """A 40,000-state permutation model: a dense T would be 12.8 GB; the kernel and the
    one-observation form stay within a few MB."""
    n = 40_000
    perm = np.random.default_rng(1).permutation(n)
    T = sp.csr_array((np.ones(n), (np.arange(n), perm)), shape=(n, n))
    Z = np.zeros((1, n, 2))
    Z[0, :, 0], Z[0, :, 1] = 0.7, 0.3
    m = POMDP.create(n, 1, 2, [T], Z, np.zeros((1, n)), 0.95)
    b = np.zeros(n)
    b[[3, 17, 999]] = [0.5, 0.25, 0.25]
    tracemalloc.start()
    u = sparse_successors(sp.csr_array(b[None, :]), bayes_actions(m)[0])
    rows = update_rows(m, b, 0, 1)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert peak < 20 * 2**20
    assert sorted(u.cols[u.ptr[0]:u.ptr[1]].tolist()) == sorted(perm[[3, 17, 999]].tolist())
    np.testing.assert_allclose(rows.beliefs[perm[[3, 17, 999]]], [0.5, 0.25, 0.25])


@settings(max_examples=40, deadline=None)
@given(data=st.data())
def test_the_public_scipy_fallback_gives_the_same_successors(data: st.DataObject) -> None:
    """Without scipy's private csr kernels (``_sparsetools``) the kernel falls back on public
    scipy products: the successors must be the same, bit for bit."""
    model = data.draw(models())
    B = data.draw(sparse_beliefs(model.n_states))
    _same_without_private_kernels(model, B)


def _same_without_private_kernels(model: POMDP, B: sp.csr_array) -> None:
    for a in range(model.n_actions):
        fast = sparse_successors(B, BayesAction(model.T[a], model.Z[a]))
        saved, belief._st = belief._st, None
        try:
            slow = sparse_successors(B, BayesAction(model.T[a], model.Z[a]))
        finally:
            belief._st = saved
        for name in ("ptr", "cols", "vals", "row", "start", "probabilities", "observations",
                     "lost"):
            np.testing.assert_array_equal(getattr(fast, name), getattr(slow, name),
                                          err_msg=name)


def test_the_fallback_test_reaches_the_sparse_products(monkeypatch: pytest.MonkeyPatch) -> None:
    """The comparison above is not vacuous: on a sparse model both paths multiply sparsely."""
    rng = np.random.default_rng(3)
    S, n_obs = 30, 4
    T = [sp.csr_array(sp.random_array((S, S), density=0.1, rng=rng) + sp.eye_array(S))
         for _ in range(2)]
    T = [sp.csr_array(t / t.sum(axis=1)[:, None]) for t in T]
    Z = rng.random((2, S, n_obs))
    Z /= Z.sum(axis=2, keepdims=True)
    model = POMDP.create([f"s{i}" for i in range(S)], ["a", "b"], [f"o{i}" for i in range(n_obs)],
                         T=T, Z=Z, R=np.zeros((2, S)), discount=0.9)
    B = sp.csr_array(rng.random((5, S)) * (rng.random((5, S)) < 0.3))
    B = sp.csr_array(B / B.sum(axis=1)[:, None])
    calls = []
    real = belief._matmul
    monkeypatch.setattr(belief, "_matmul", lambda *a: calls.append(belief._st) or real(*a))
    _same_without_private_kernels(model, B)
    assert any(c is None for c in calls) and any(c is not None for c in calls)


def test_product_successors_keep_subnormal_values() -> None:
    """A dense belief's support is its nonzero entries: Product.successors must not flush a
    subnormal value to 0, or ``b[s] > 0`` would read false for a state still possible."""
    from automata import parse
    from toolkit.domains import tiger

    m = tiger()
    P = product(m, translate(parse("G (b[tiger-right] > 0)")))
    b = np.array([1 - 1e-306, 1e-306])
    s = P.successors(b, 0, m.action_index("listen"))
    assert (s.beliefs[:, 1] > 0).all() and (s.beliefs[:, 1] < 1e-300).all()
    assert (P.letters(s.beliefs) == P.letters(b[None, :])[0]).all()


def test_the_dense_path_adds_in_the_models_memory_order() -> None:
    """The grid world stores Z with strides; the kernel's dense products must add in the
    model's own layout (bit for bit the products on the stored arrays), so that explored
    graphs do not depend on a copy made here."""
    from toolkit.domains import gridworld

    m = gridworld()
    assert not m.Z[0].flags.c_contiguous  # the case this test is about
    rng = np.random.default_rng(5)
    for size in (1, 1, 1, 20):  # a single belief takes another BLAS routine than a batch
        B = rng.dirichlet(np.ones(m.n_states), size=size)
        for a in range(m.n_actions):
            u = sparse_successors(B, BayesAction(m.T[a], m.Z[a]))
            joint = (B @ m.T[a]) @ m.Z[a]  # the products as the model stores them
            np.testing.assert_array_equal(u.probabilities, joint[u.row, u.observations])
