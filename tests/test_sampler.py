"""Tests of the product sampler (eq. "empirical") and the estimated filter model."""

from __future__ import annotations

import numpy as np
import pytest

from automata.translator import translate
from toolkit import belief
from toolkit.domains import gridworld, tiger
from toolkit.errors import ModelError
from toolkit.product import Product, product
from toolkit.sampler import ProductSampler, estimate_model


def _tiger_product() -> Product:
    return product(tiger(), translate('G F (P("tiger-left") > 0.6)'))


def test_frequencies_converge_to_observation_probabilities() -> None:
    P = _tiger_product()
    s = ProductSampler(P)
    rng = np.random.default_rng(0)
    B = np.array([[0.5, 0.5], [0.85, 0.15], [0.03, 0.97]])
    Q = np.zeros(3, dtype=np.int64)
    listen = P.model.action_index("listen")
    n = 40_000
    out = s.sample(B, Q, listen, n, rng)
    ex = s.exact(B, Q, listen)
    assert not out.exact and ex.exact and out.n == n
    for i in range(3):
        for o in range(P.model.n_observations):
            p = belief.observation_probabilities(P.model, B[i], listen)[o]
            sel = (out.pair == i) & (out.observations == o)
            freq = float(out.probabilities[sel].sum())
            assert abs(freq - p) <= 5 * np.sqrt(p * (1 - p) / n) + 1e-12
            # the successor belief is the Bayes update (the filter is the given model)
            if sel.any():
                np.testing.assert_allclose(out.beliefs[sel][0],
                                           belief.update(P.model, B[i], listen, o), atol=1e-12)
                assert out.counts[sel][0] == pytest.approx(freq * n)
    # frequencies of each triple sum to one; q' = delta(q, L(b)) of the belief left
    for i in range(3):
        assert out.probabilities[out.pair == i].sum() == pytest.approx(1.0)
    np.testing.assert_array_equal(out.states, P.automaton_step(Q[out.pair], B[out.pair]))


def test_exact_successors_match_product() -> None:
    m = gridworld(3, 3, hazard=((1, 1),), goal=((2, 2),), landmarks=((0, 2),))
    P = product(m, translate("G (P(hazard) < 0.3) & F G (P(goal) > 0.5)"))
    s = ProductSampler(P)
    rng = np.random.default_rng(1)
    b = rng.dirichlet(np.ones(m.n_states))
    for a in range(m.n_actions):
        ex = s.exact(b[None, :], np.array([P.initial_state]), a)
        ref = P.successors(b, P.initial_state, a)
        np.testing.assert_allclose(ex.probabilities, ref.probabilities, atol=1e-12)
        np.testing.assert_allclose(ex.beliefs, ref.beliefs, atol=1e-12)
        np.testing.assert_array_equal(ex.states, ref.states)
        np.testing.assert_array_equal(ex.observations, ref.observations)


def test_epsilon_action_moves_q_only() -> None:
    m = gridworld(3, 3, hazard=((1, 1),), goal=((2, 2),), landmarks=((0, 2),))
    P = product(m, translate("F G (P(goal) > 0.5)"))
    assert P.epsilon_actions
    src, target = P.epsilon_actions[0]
    s = ProductSampler(P)
    B = np.random.default_rng(0).dirichlet(np.ones(m.n_states), size=4)
    out = s.sample(B, np.full(4, src), m.n_actions, 10, np.random.default_rng(0))
    np.testing.assert_array_equal(out.beliefs, B)
    assert (out.states == target).all() and (out.observations == -1).all()
    with pytest.raises(ModelError):
        s.sample(B, np.full(4, target), m.n_actions, 10, np.random.default_rng(0))


def test_same_seed_same_draws_and_bad_arguments() -> None:
    P = _tiger_product()
    s = ProductSampler(P)
    B = np.array([[0.5, 0.5]])
    a = s.sample(B, np.zeros(1), 0, 100, np.random.default_rng(3))
    b = s.sample(B, np.zeros(1), 0, 100, np.random.default_rng(3))
    np.testing.assert_array_equal(a.counts, b.counts)
    with pytest.raises(ModelError):
        s.sample(B, np.zeros(1), 0, 0, np.random.default_rng(3))
    with pytest.raises(ModelError, match="filter_model"):
        ProductSampler(P, filter_model="learned")
    with pytest.raises(ModelError, match="rng"):
        ProductSampler(P, filter_model="estimated")


def test_estimated_model_converges_to_the_simulator() -> None:
    m = gridworld(3, 3, hazard=((1, 1),), goal=((2, 2),), landmarks=((0, 2),))
    rng = np.random.default_rng(0)
    est = estimate_model(m, rng, samples_per_pair=4000, prior=1e-3)
    err_t = max(np.abs(np.asarray(est.T_dense()[a]) - np.asarray(m.T_dense()[a])).max()
                for a in range(m.n_actions))
    assert err_t < 0.03
    # Z is only observed in states that are reached; compare where the data is plentiful
    assert np.abs(est.Z - m.Z).max() < 0.05
    np.testing.assert_allclose(est.R, m.R)
    P = product(m, translate("G (P(hazard) < 0.3)"))
    s = ProductSampler(P, filter_model="estimated", rng=rng, samples_per_pair=500)
    assert s.filter_kind == "estimated" and s.filter is not m
    assert ProductSampler(P).filter_kind == "given"


def test_sample_based_learner_never_reads_the_belief_transition_law(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """The sample-based learner gets its successors only through the simulator."""
    from toolkit import product as product_module
    from toolkit.learner import learn

    m = gridworld(2, 2, hazard=(), goal=((1, 1),), landmarks="all", sensor_accuracy=1.0,
                  absorbing=((1, 1),))
    P = product(m, translate("F G (P(goal) > 0.5)"))

    def forbidden(*args: object, **kwargs: object) -> None:
        raise AssertionError("the sample-based learner read T_D (Product.successors)")

    monkeypatch.setattr(product_module.Product, "successors", forbidden)
    res = learn(P, mode="sample-based", samples=50, precision=1e-4,
                rng=np.random.default_rng(0))
    assert res.graph_satisfaction == pytest.approx(1.0) and res.records > 0
