"""The POMDP type: validation, immutability, storage, lookups."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from tests.conftest import random_model
from toolkit.errors import ModelError
from toolkit.model import POMDP


def _args(**over):
    base = dict(
        states=["a", "b"],
        actions=["go"],
        observations=["x", "y"],
        T=np.array([[[0.5, 0.5], [0.0, 1.0]]]),
        Z=np.array([[[1.0, 0.0], [0.3, 0.7]]]),
        R=np.array([[1.0, 2.0]]),
        discount=0.9,
    )
    base.update(over)
    return base


def test_valid_model_and_defaults():
    m = POMDP.create(**_args())
    assert m.n_states == 2 and m.n_actions == 1 and m.n_observations == 2
    np.testing.assert_allclose(m.p0, [0.5, 0.5])
    assert not m.is_sparse
    assert "2 states" in repr(m)


def test_action_independent_observations_and_state_rewards():
    # The paper's Omega(s, o) and r(s): one Z and one R for all actions.
    m = POMDP.create(**_args(actions=["go", "stay"], T=np.stack([np.eye(2), np.eye(2)]),
                             Z=np.array([[1.0, 0.0], [0.3, 0.7]]), R=np.array([1.0, 2.0])))
    assert m.Z.shape == (2, 2, 2) and m.R.shape == (2, 2)
    np.testing.assert_array_equal(m.Z[0], m.Z[1])


@pytest.mark.parametrize(
    ("over", "needle"),
    [
        (dict(T=np.array([[[0.5, 0.4], [0.0, 1.0]]])), "T[go, a, :]"),
        (dict(T=np.array([[[1.5, -0.5], [0.0, 1.0]]])), "T[go, a, b] = -0.5"),
        (dict(T=np.array([[[np.nan, 1.0], [0.0, 1.0]]])), "T[go, a, a] = nan"),
        (dict(Z=np.array([[[1.0, 0.0], [0.3, 0.6]]])), "Z[go, b, :]"),
        (dict(Z=np.array([[[1.0, 0.0], [-0.3, 1.3]]])), "Z[go, b, x]"),
        (dict(R=np.array([[1.0, np.inf]])), "R[go, b]"),
        (dict(discount=1.5), "discount"),
        (dict(discount=0.0), "discount"),
        (dict(states=["a", "a"]), "duplicate state name 'a'"),
        (dict(observations=["x", "x y"]), "observation 1"),
        (dict(actions=["*"]), "action 0"),
        (dict(T=np.ones((1, 3, 3)) / 3), "T[go] has shape (3, 3)"),
        (dict(Z=np.ones((1, 2, 3)) / 3), "Z has shape"),
        (dict(p0=[0.2, 0.2]), "p0"),
        (dict(p0=[1.2, -0.2]), "p0[b]"),
    ],
)
def test_validation_errors_name_the_culprit(over, needle):
    with pytest.raises(ModelError) as e:
        POMDP.create(**_args(**over))
    assert needle in str(e.value)


def test_renormalize_on_request_only():
    T = np.array([[[0.333333, 0.666666], [0.0, 0.999999]]])
    with pytest.raises(ModelError, match="renormalize"):
        POMDP.create(**_args(T=T))
    m = POMDP.create(**_args(T=T), renormalize=True)
    np.testing.assert_allclose(m.T[0].sum(axis=1), 1.0, atol=1e-15)
    # A row of zeros is not a distribution, renormalised or not.
    with pytest.raises(ModelError, match="T\\[go, b, :\\]"):
        POMDP.create(**_args(T=np.array([[[0.5, 0.5], [0.0, 0.0]]])), renormalize=True)


def test_immutable():
    m = POMDP.create(**_args())
    with pytest.raises(AttributeError):
        m.discount = 0.5  # type: ignore[misc]
    with pytest.raises(ValueError):
        m.Z[0, 0, 0] = 0.5
    with pytest.raises(ValueError):
        m.T[0][0, 0] = 0.1
    s = m.with_storage("sparse")
    with pytest.raises(ValueError):
        s.T[0].data[0] = 0.1
    with pytest.raises(TypeError):
        m.regions["x"] = (0,)  # type: ignore[index]


def test_inputs_are_copied():
    T = np.array([[[0.5, 0.5], [0.0, 1.0]]])
    m = POMDP.create(**_args(T=T))
    T[0, 0, 0] = 7.0
    assert m.T[0][0, 0] == 0.5


def test_storage_choice_and_equivalence():
    rng = np.random.default_rng(1)
    m = random_model(rng, 6, 2, 3)
    s = m.with_storage("sparse")
    assert s.is_sparse and sp.issparse(s.T[0])
    assert m.allclose(s) and s.allclose(m)
    np.testing.assert_array_equal(s.T_dense(), m.T_dense())
    # Large, sparse transition structure goes sparse by itself.
    n = 300
    eye = [sp.identity(n, format="csr")]
    big = POMDP.create(n, 1, 1, eye, np.ones((1, n, 1)), np.zeros((1, n)), 0.9)
    assert big.is_sparse and big.nnz == n


def test_lookups():
    m = POMDP.create(**_args(), regions={"goal": ["b"], "both": [0, "b"]})
    assert m.state_index("b") == 1 and m.state_index(0) == 0
    assert m.action_index("go") == 0 and m.observation_index("y") == 1
    assert m.region("goal") == (1,) and m.region("both") == (0, 1)
    with pytest.raises(ModelError, match="unknown state 'c'"):
        m.state_index("c")
    with pytest.raises(ModelError, match="out of range"):
        m.action_index(3)
    with pytest.raises(ModelError, match="unknown region 'hazard'"):
        m.region("hazard")
    with pytest.raises(ModelError, match="unknown state 'zz'"):
        POMDP.create(**_args(), regions={"goal": ["zz"]})


def test_counts_name_entities_by_index():
    m = POMDP.create(2, 1, 2, np.array([[[1.0, 0.0], [0.0, 1.0]]]), np.ones((1, 2, 2)) / 2,
                     np.zeros((1, 2)), 0.5)
    assert m.states == ("0", "1") and m.state_index("1") == 1
