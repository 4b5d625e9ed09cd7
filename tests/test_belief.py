"""The Bayes filter against a loop-by-loop reference of the paper's eq. "belief update"."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tests.conftest import random_model
from toolkit import belief
from toolkit.errors import ModelError, ZeroProbabilityObservation


def _reference_update(T, Z, b, a, o):
    """The equation written out with scalar loops, independent of the vectorised code."""
    n = len(b)
    num = [Z[a][s2][o] * sum(T[a][s][s2] * b[s] for s in range(n)) for s2 in range(n)]
    den = sum(num)
    return ([x / den for x in num] if den > 0 else None), den


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n_s=st.integers(1, 7), n_o=st.integers(1, 4),
       sparse=st.booleans())
def test_update_matches_reference(seed, n_s, n_o, sparse):
    rng = np.random.default_rng(seed)
    m = random_model(rng, n_s, 2, n_o)
    if sparse:
        m = m.with_storage("sparse")
    T, Z = m.T_dense().tolist(), m.Z.tolist()
    B = rng.dirichlet(np.ones(n_s), size=5)
    for a in range(m.n_actions):
        probs = belief.observation_probabilities(m, B, a)
        succ = belief.successors(m, B, a)
        np.testing.assert_allclose(succ.probabilities, probs, atol=1e-12)
        np.testing.assert_allclose(probs.sum(axis=1), 1.0, atol=1e-12)
        for i, b in enumerate(B):
            for o in range(n_o):
                ref, p = _reference_update(T, Z, b.tolist(), a, o)
                assert probs[i, o] == pytest.approx(p, abs=1e-12)
                if p > 0:
                    np.testing.assert_allclose(belief.update(m, b, a, o), ref, atol=1e-12)
                    np.testing.assert_allclose(succ.beliefs[i, o], ref, atol=1e-12)
                else:
                    assert not succ.beliefs[i, o].any()


def test_batched_update_with_per_belief_observations(tiger):
    rng = np.random.default_rng(0)
    B = rng.dirichlet([1, 1], size=100)
    obs = rng.integers(2, size=100)
    out = belief.update(tiger, B, "listen", obs)
    for i in range(100):
        np.testing.assert_allclose(out[i], belief.update(tiger, B[i], "listen", int(obs[i])))
    assert np.isfinite(out).all() and np.allclose(out.sum(axis=1), 1)


def test_tiger_listening_numbers(tiger):
    b = belief.update(tiger, tiger.p0, "listen", "tiger-left")
    np.testing.assert_allclose(b, [0.85, 0.15])
    b = belief.update(tiger, b, "listen", "tiger-left")
    np.testing.assert_allclose(b, [0.85**2 / (0.85**2 + 0.15**2), 0.15**2 / (0.85**2 + 0.15**2)])
    np.testing.assert_allclose(belief.update(tiger, b, "open-left", 0), [0.5, 0.5])
    assert belief.expected_reward(tiger, [0.5, 0.5], "listen") == -1.0


def test_zero_probability_observation_is_an_error_naming_a_and_o(tiger):
    import dataclasses

    Z = tiger.Z.copy()
    Z[0] = [[1.0, 0.0], [0.0, 1.0]]  # a perfect sensor
    exact = dataclasses.replace(tiger, Z=Z)
    b = np.array([1.0, 0.0])
    with pytest.raises(ZeroProbabilityObservation) as e:
        belief.update(exact, b, "listen", "tiger-right")
    assert "'tiger-right'" in str(e.value) and "'listen'" in str(e.value)
    with pytest.raises(ZeroProbabilityObservation):
        belief.update(exact, np.array([[0.5, 0.5], [1.0, 0.0]]), "listen", "tiger-right")
    succ = belief.successors(exact, b, "listen")
    np.testing.assert_array_equal(succ.probabilities, [1.0, 0.0])
    assert np.isfinite(succ.beliefs).all()


def test_bad_shapes_and_names(tiger):
    with pytest.raises(ModelError, match="belief must have shape"):
        belief.update(tiger, np.ones(3) / 3, 0, 0)
    with pytest.raises(ModelError, match="unknown action 'jump'"):
        belief.update(tiger, tiger.p0, "jump", 0)
    with pytest.raises(ModelError, match="unknown observation 'roar'"):
        belief.update(tiger, tiger.p0, 0, "roar")
    with pytest.raises(ModelError, match="out of range"):
        belief.update(tiger, np.tile(tiger.p0, (2, 1)), 0, np.array([0, 5]))


def test_large_sparse_batch():
    # RockSample-sized state space, 10^3 beliefs in one call, no Python loop over beliefs.
    import scipy.sparse as sp

    from toolkit.model import POMDP

    n = 12545
    rng = np.random.default_rng(3)
    perm = rng.permutation(n)
    T = sp.csr_array((np.ones(n), (np.arange(n), perm)), shape=(n, n))
    Z = np.zeros((1, n, 2))
    Z[0, :, 0] = 0.7
    Z[0, :, 1] = 0.3
    m = POMDP.create(n, 1, 2, [T], Z, np.zeros((1, n)), 0.95)
    assert m.is_sparse
    B = sp.random_array((1_000, n), density=5e-4, random_state=1).toarray() + 1e-9
    B /= B.sum(axis=1, keepdims=True)
    out = belief.update(m, B, 0, 1)
    np.testing.assert_allclose(out[:, perm], B, rtol=1e-9)
