"""Point-based backup and pruning (toolkit.alphavectors) against brute-force references."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from tests.conftest import random_model
from toolkit.alphavectors import backup, prune_duplicates, prune_lp, prune_pointwise, values
from toolkit.errors import IltlError, ModelError


def naive_backup(model, b, alphas, allowed=None):
    """The textbook point-based backup, one action, observation and vector at a time."""
    T = model.T_dense()
    best = (-np.inf, None, None)
    for a in range(model.n_actions):
        if allowed is not None and not allowed[a]:
            continue
        vec = model.R[a].copy()
        for o in range(model.n_observations):
            # g_{a,o}^k = gamma T_a (Z_{a,o} * alpha_k): the projections, vector by vector
            g = [model.discount * T[a] @ (model.Z[a, :, o] * al) for al in alphas]
            k = max(range(len(alphas)), key=lambda i: (g[i] @ b, -i))
            vec = vec + g[k]
        if vec @ b > best[0] + 1e-12:
            best = (vec @ b, vec, a)
    return best


def simplex(rng, n, s):
    return rng.dirichlet(np.ones(s), size=n)


@pytest.mark.parametrize("storage", ["dense", "sparse"])
@pytest.mark.parametrize("seed", range(4))
def test_backup_matches_naive_loop(seed, storage):
    rng = np.random.default_rng(seed)
    m = random_model(rng, 6, 3, 4).with_storage(storage)
    alphas = rng.normal(size=(7, 6)) * 3
    B = np.vstack([simplex(rng, 20, 6), np.eye(6)])  # corners: beliefs with small support
    new, acts, vals = backup(m, B, alphas)
    assert new.shape == (B.shape[0], 6) and acts.shape == vals.shape == (B.shape[0],)
    for n, b in enumerate(B):
        v, vec, a = naive_backup(m, b, alphas)
        assert vals[n] == pytest.approx(v, abs=1e-10)
        assert vals[n] == pytest.approx(new[n] @ b, abs=1e-10)
        # the vector itself (not only its value at b) must be the backed-up plan's value
        if np.sum(np.abs(new[n] - vec)) > 1e-9:
            # ties between actions or vectors at b: any tied plan is right, but its value at b
            # must be the same
            assert new[n] @ b == pytest.approx(vec @ b, abs=1e-10)
        else:
            assert acts[n] == a


def test_backup_respects_actions_mask():
    rng = np.random.default_rng(7)
    m = random_model(rng, 5, 4, 3)
    alphas = rng.normal(size=(4, 5))
    B = simplex(rng, 10, 5)
    mask = rng.random((10, 4)) < 0.5
    mask[np.arange(10), rng.integers(4, size=10)] = True
    new, acts, vals = backup(m, B, alphas, actions_mask=mask)
    assert mask[np.arange(10), acts].all()
    for n in range(10):
        v, _, _ = naive_backup(m, B[n], alphas, allowed=mask[n])
        assert vals[n] == pytest.approx(v, abs=1e-10)
    with pytest.raises(IltlError, match="no allowed action"):
        backup(m, B, alphas, actions_mask=np.zeros(4, dtype=bool))


def test_backup_rejects_bad_shapes():
    m = random_model(np.random.default_rng(0), 3, 2, 2)
    with pytest.raises(ModelError, match="beliefs"):
        backup(m, np.ones((2, 4)) / 4, np.zeros((1, 3)))
    with pytest.raises(ModelError, match="alpha"):
        backup(m, np.ones((2, 3)) / 3, np.zeros((1, 4)))


def test_backup_is_a_contraction_towards_the_fixed_point():
    # repeated backups at a set of beliefs never lower the max at those beliefs (monotone from
    # a lower bound) -- the blind policy value of the worst reward is such a lower bound
    rng = np.random.default_rng(3)
    m = random_model(rng, 5, 3, 3)
    B = simplex(rng, 15, 5)
    alphas = np.full((1, 5), m.R.min() / (1 - m.discount))
    prev = values(alphas, B)
    for _ in range(10):
        new, _, vals = backup(m, B, alphas)
        # the new vectors alone (not the max over a growing set, which rises for any backup):
        # from a lower bound, H V >= V at every belief, and the backup is H V at its belief
        assert np.all(vals >= prev - 1e-12)
        np.testing.assert_allclose(vals, np.einsum("ns,ns->n", new, B), atol=1e-12)
        for i in range(0, B.shape[0], 5):
            assert vals[i] == pytest.approx(naive_backup(m, B[i], alphas)[0], abs=1e-9)
        alphas = np.vstack([alphas, new])
        prev = values(alphas, B)


def test_prune_pointwise_keeps_the_max_at_witnesses():
    rng = np.random.default_rng(1)
    alphas = rng.normal(size=(40, 5))
    W = simplex(rng, 30, 5)
    keep = prune_pointwise(alphas, W)
    assert np.all(np.diff(keep) > 0)
    np.testing.assert_allclose(values(alphas[keep], W), values(alphas, W), atol=0)
    # brute force: exactly the argmax vectors of the witnesses
    assert set(keep) == {int(np.argmax(alphas @ w)) for w in W}
    import scipy.sparse as sp

    np.testing.assert_array_equal(prune_pointwise(alphas, sp.csr_array(W)), keep)


def test_prune_duplicates_merges_near_copies():
    rng = np.random.default_rng(2)
    base = rng.normal(size=(5, 4))
    alphas = np.vstack([base, base[[1, 3]] + 1e-11, base[[0]] + 1e-3])
    keep = prune_duplicates(alphas, tol=1e-9)
    np.testing.assert_array_equal(keep, [0, 1, 2, 3, 4, 7])
    np.testing.assert_array_equal(prune_duplicates(alphas, tol=1e-2), [0, 1, 2, 3, 4])


def envelope_brute_force(alphas, grid_margin=1e-7):
    """Two-state case: the vectors on the upper envelope, from a fine grid of beliefs."""
    p = np.linspace(0, 1, 200_001)
    B = np.stack([p, 1 - p], axis=1)
    V = B @ alphas.T
    top = V.max(axis=1)
    strict = set()
    for k in range(alphas.shape[0]):
        others = np.delete(V, k, axis=1).max(axis=1) if alphas.shape[0] > 1 else -np.inf
        if np.any(V[:, k] - others > grid_margin):
            strict.add(k)
    near = {k for k in range(alphas.shape[0]) if np.any(V[:, k] >= top - 1e-6)}
    return strict, near


@pytest.mark.parametrize("seed", range(6))
def test_prune_lp_two_states_against_the_envelope(seed):
    rng = np.random.default_rng(seed)
    alphas = rng.normal(size=(12, 2))
    keep = set(prune_lp(alphas).tolist())
    strict, near = envelope_brute_force(alphas)
    assert strict <= keep <= near


@pytest.mark.parametrize("seed", range(5))
def test_prune_lp_against_random_simplex_points(seed):
    rng = np.random.default_rng(seed)
    S = 4
    alphas = rng.normal(size=(30, S))
    keep = prune_lp(alphas)
    B = np.vstack([simplex(rng, 20_000, S), np.eye(S)])
    full = values(alphas, B)
    np.testing.assert_allclose(values(alphas[keep], B), full, atol=30 * 1e-9)
    # every vector that is the strict max at a sampled belief must be kept
    V = B @ alphas.T
    order = np.sort(V, axis=1)
    winners = np.argmax(V, axis=1)[order[:, -1] - order[:, -2] > 1e-9]
    assert set(winners.tolist()) <= set(keep.tolist())
    assert keep.size < alphas.shape[0]  # random vectors in 4 dimensions: some are dominated


def test_prune_lp_keeps_one_of_equal_vectors():
    a = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 0.0], [0.2, 0.2]])
    keep = prune_lp(a)
    np.testing.assert_array_equal(keep, [1, 2])


def test_prune_lp_inside_a_region():
    # vector 2 is best only near b = (1, 0, 0); the region b_0 <= 0.5 excludes that corner
    a = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [3.0, -3.0, -3.0]])
    assert 2 in prune_lp(a)
    A_ub = np.array([[1.0, 0.0, 0.0]])
    keep = prune_lp(a, A_ub=A_ub, b_ub=np.array([0.5]))
    np.testing.assert_array_equal(keep, [0, 1])
    # an empty region keeps nothing
    assert prune_lp(a, A_ub=np.array([[-1.0, -1.0, -1.0]]), b_ub=np.array([-2.0])).size == 0
    with pytest.raises(IltlError, match="A_ub"):
        prune_lp(a, A_ub=A_ub)


@settings(max_examples=60, deadline=None)
@given(
    arrays(np.float64, st.tuples(st.integers(1, 10), st.integers(2, 4)),
           elements=st.floats(-5, 5, allow_nan=False).map(lambda x: round(x, 3))),
    st.integers(0, 2**32 - 1),
)
def test_prune_lp_never_changes_the_max(alphas, seed):
    rng = np.random.default_rng(seed)
    keep = prune_lp(alphas)
    assert keep.size >= 1 and np.all(np.diff(keep) > 0)
    B = np.vstack([simplex(rng, 500, alphas.shape[1]), np.eye(alphas.shape[1])])
    tol = 1e-9 * alphas.shape[0]
    np.testing.assert_allclose(values(alphas[keep], B), values(alphas, B), atol=tol + 1e-12)


@settings(max_examples=40, deadline=None)
@given(
    arrays(np.float64, st.tuples(st.integers(1, 8), st.just(3)),
           elements=st.floats(-5, 5, allow_nan=False).map(lambda x: round(x, 3))),
    st.floats(0.2, 0.9),
    st.integers(0, 2**32 - 1),
)
def test_prune_lp_in_region_never_changes_the_max_in_the_region(alphas, cap, seed):
    rng = np.random.default_rng(seed)
    A_ub, b_ub = np.array([[0.0, 1.0, 0.0]]), np.array([cap])  # region: b_1 <= cap
    keep = prune_lp(alphas, A_ub=A_ub, b_ub=b_ub)
    B = simplex(rng, 2000, 3)
    B = B[B[:, 1] <= cap]
    tol = 1e-9 * alphas.shape[0] + 1e-12
    np.testing.assert_allclose(values(alphas[keep], B), values(alphas, B), atol=tol)
