"""The generative model, the batched stepper, rollouts and the Gymnasium-style environment."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from tests.conftest import random_model
from toolkit import belief
from toolkit.errors import ModelError
from toolkit.simulate import POMDPEnv, Simulator, rollout


def _chi2_ok(counts, probs, alpha=1e-4):
    keep = probs > 0
    assert counts[~keep].sum() == 0, "sampled an outcome of probability 0"
    expected = probs[keep] * counts.sum()
    return stats.chisquare(counts[keep], expected).pvalue > alpha


@pytest.mark.parametrize("storage", ["dense", "sparse"])
def test_batched_step_frequencies_match_T_and_Z(storage):
    rng = np.random.default_rng(7)
    m = random_model(rng, 5, 2, 3).with_storage(storage)
    sim = Simulator(m)
    n = 60_000
    for a in range(2):
        for s in range(5):
            out = sim.step(np.full(n, s), a, rng)
            assert _chi2_ok(np.bincount(out.state, minlength=5), m.T_dense()[a, s])
            joint = np.bincount(out.state * 3 + out.observation, minlength=15).reshape(5, 3)
            assert _chi2_ok(joint.ravel(), (m.T_dense()[a, s][:, None] * m.Z[a]).ravel())
            assert (out.reward == m.R[a, s]).all()
    assert _chi2_ok(np.bincount(sim.initial_states(n, rng), minlength=5), m.p0)


def test_per_run_actions_and_determinism():
    m = random_model(np.random.default_rng(1), 6, 3, 2)
    sim = Simulator(m)
    s = np.arange(6).repeat(10)
    acts = np.tile([0, 1, 2], 20)
    a1 = sim.step(s, acts, np.random.default_rng(5))
    a2 = sim.step(s, acts, np.random.default_rng(5))
    np.testing.assert_array_equal(a1.state, a2.state)
    np.testing.assert_array_equal(a1.observation, a2.observation)
    np.testing.assert_array_equal(a1.reward, m.R[acts, s])
    T = m.T_dense()
    assert all(T[a, i, j] > 0 for a, i, j in zip(acts, s, a1.state, strict=True))


def test_belief_tracks_hidden_state_frequencies(tiger):
    # Under an observation-based policy, E[b_t] equals the law of s_t: a check of the filter
    # and the simulator against each other.
    rng = np.random.default_rng(11)
    sim = Simulator(tiger)
    n = 40_000
    s = sim.initial_states(n, rng)
    B = np.tile(tiger.p0, (n, 1))
    for _ in range(3):
        out = sim.step(s, "listen", rng)
        B = belief.update(tiger, B, "listen", out.observation)
        s = out.state
    left = (s == 0).mean()
    assert abs(B[:, 0].mean() - left) < 4 * np.sqrt(0.25 / n)


def test_rollout(tiger):
    traj = rollout(tiger, lambda b: "listen", 5, np.random.default_rng(0))
    assert traj.actions.tolist() == [0] * 5 and traj.beliefs.shape == (6, 2)
    assert traj.discounted_return(0.95) == pytest.approx(-sum(0.95**t for t in range(5)))
    again = rollout(tiger, lambda b: "listen", 5, np.random.default_rng(0))
    np.testing.assert_array_equal(traj.observations, again.observations)


def test_env_shows_observations_only(tiger):
    env = POMDPEnv(tiger, np.random.default_rng(0), max_steps=3)
    obs, info = env.reset(seed=42)
    assert obs is None and info == {}
    seen = []
    for t in range(3):
        o, r, term, trunc, info = env.step("listen")
        assert isinstance(o, int) and r == -1.0 and not term and info == {}
        assert trunc == (t == 2)
        seen.append(o)
    env.reset(seed=42)
    assert [env.step(0)[0] for _ in range(3)] == seen


def test_errors(tiger):
    sim = Simulator(tiger)
    rng = np.random.default_rng(0)
    with pytest.raises(ModelError, match="unknown action"):
        sim.step(0, "dance", rng)
    with pytest.raises(ModelError, match="state index out of range"):
        sim.step(5, 0, rng)
    with pytest.raises(ModelError, match="reset"):
        POMDPEnv(tiger, rng).step(0)
    with pytest.raises(ModelError, match="steps"):
        rollout(tiger, lambda b: 0, -1, rng)
