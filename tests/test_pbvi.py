"""The unconstrained solver (toolkit.pbvi) against known optimal values and SARSOP's bounds."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from tests.conftest import random_model, shared_path
from toolkit import domains
from toolkit.cassandra import read_pomdp
from toolkit.domains import rocksample
from toolkit.errors import ModelError
from toolkit.model import POMDP
from toolkit.pbvi import (
    blind_lower_bound,
    fast_informed_bound,
    mdp_values,
    solve_unconstrained,
)
from toolkit.policy import read_sarsop_policy, write_sarsop_policy
from toolkit.simulate import Simulator

TIGER_VALUE = 19.372  # ../shared/anchors/README.md: optimal value at p0, 5 alpha vectors


@pytest.fixture(scope="module")
def tiger_solutions():
    """One solve per pruning mode (shared by the Tiger tests to keep them fast); the domain
    generator's Tiger equals tiger.95 (tests/test_domains.py)."""
    return {
        mode: solve_unconstrained(
            domains.tiger(), max_seconds=20, rng=np.random.default_rng(0), prune=mode
        )
        for mode in ("pointwise", "lp", "both")
    }


def test_tiger_value_and_five_vectors(tiger, tiger_solutions):
    assert domains.tiger().allclose(tiger)
    r = tiger_solutions["lp"]
    assert r.converged
    assert r.lower == pytest.approx(TIGER_VALUE, rel=1e-3)
    assert r.lower <= r.upper + 1e-12 and r.upper - r.lower <= 1e-3
    assert r.policy.alphas.shape == (5, 2)
    # the listen vectors and the two opening vectors: both doors are opened somewhere
    assert set(r.policy.actions.tolist()) == {0, 1, 2}
    # symmetric problem: the vector set is symmetric under swapping the two states
    a = r.policy.alphas
    mirrored = a[:, ::-1]
    for v in mirrored:
        assert np.min(np.max(np.abs(a - v), axis=1)) < 1e-3


def test_tiger_value_matches_simulation(tiger, tiger_solutions):
    """An independent check of the lower bound: the policy's simulated discounted return."""
    r = tiger_solutions["pointwise"]
    rng = np.random.default_rng(5)
    sim = Simulator(tiger)
    n, horizon = 20_000, 120
    s = sim.initial_states(n, rng)
    B = np.tile(tiger.p0, (n, 1))
    ret = np.zeros(n)
    T, Z = tiger.T_dense(), tiger.Z
    for t in range(horizon):
        a = r.policy.act_batch(B)
        step = sim.step(s, a, rng)
        ret += tiger.discount**t * step.reward
        pred = np.einsum("ns,nst->nt", B, T[a])
        B = pred * Z[a, :, step.observation]
        B /= B.sum(axis=1, keepdims=True)
        s = step.state
    mean, se = ret.mean(), ret.std() / np.sqrt(n)
    # within 4 standard errors (the horizon cut-off is 0.95**120 * 20 < 0.05 of bias)
    assert abs(mean - r.lower) < 4 * se + 0.05


ANCHORS = [
    # model file, SARSOP lower, SARSOP upper (../shared/anchors/README.md)
    ("4x3.95.pomdp", 1.88988, 1.89085),
    ("cheese.95.pomdp", 3.48525, 3.48624),
    ("shuttle.95.pomdp", 32.8890, 32.8897),
    ("network.pomdp", 293.185, 293.348),
]


@pytest.mark.parametrize(("name", "lower", "upper"), ANCHORS, ids=[a[0] for a in ANCHORS])
def test_classic_models_against_sarsop(name, lower, upper):
    m = read_pomdp(shared_path("models", "cassandra_paynt", name), renormalize=True)
    # a trial budget, not seconds, so that the figure does not depend on the machine's load
    # (20 to 40 trials reach these values; time to value is in benchmarks/unconstrained.py)
    r = solve_unconstrained(m, max_seconds=600, max_iterations=80, rng=np.random.default_rng(0))
    assert r.lower >= lower * (1 - 5e-3) if lower > 0 else r.lower >= lower * (1 + 5e-3)
    # soundness against the oracle: our lower bound cannot exceed SARSOP's upper bound, and
    # our upper bound cannot be below SARSOP's lower bound
    assert r.lower <= upper + 1e-4
    assert r.upper >= lower - 1e-4
    assert r.lower == pytest.approx(float(np.max(r.policy.alphas @ m.p0)))


def test_rocksample_4_4_against_sarsop():
    r = solve_unconstrained(rocksample(4, 4), max_seconds=600, max_iterations=80,
                            rng=np.random.default_rng(0))
    assert r.lower >= 17.9245 * (1 - 5e-3)
    assert r.lower <= 17.9245 + 1e-3 <= r.upper + 2e-3


def _old_learner_mdp_values(model, tol=1e-9):
    """The learner's former copy of the MDP bound (value iteration up from 0), kept here as
    the reference that the shared :func:`mdp_values` must reproduce exactly."""
    R = np.asarray(model.R, dtype=float)
    gamma = float(model.discount)
    V = np.zeros(R.shape[1])
    for _ in range(100_000):
        V2 = np.max(np.stack([R[a] + gamma * np.asarray(model.T[a] @ V)
                              for a in range(len(model.T))]), axis=0)
        if np.max(np.abs(V2 - V)) < tol * (1.0 - gamma):
            return V2
        V = V2
    return V


def _old_pbvi_mdp_values(model, tol=1e-6):
    """The former :func:`mdp_values` (down from max R / (1 - gamma)), the reference."""
    gamma = model.discount
    V = np.full(model.n_states, model.R.max() / (1.0 - gamma))
    Q = np.repeat(V[None], model.n_actions, axis=0)
    for _ in range(100_000):
        Q = np.stack([model.R[a] + gamma * np.asarray(model.T[a] @ V)
                      for a in range(model.n_actions)])
        Vn = Q.max(axis=0)
        done = np.max(np.abs(Vn - V)) <= tol
        V = Vn
        if done:
            break
    return Q


@pytest.mark.parametrize("make", [domains.tiger, domains.gridworld, domains.exits_gridworld,
                                  domains.tag, domains.rocksample])
def test_one_mdp_bound_for_solver_and_learner(make):
    """The solver's and the learner's fully observable MDP bound are one function: the same
    numbers, bit for bit, as the two copies it replaced (dense and sparse T)."""
    from automata.translator import translate
    from toolkit.learner import LearnerConfig, _Learner
    from toolkit.product import product

    m = make()
    np.testing.assert_array_equal(mdp_values(m), _old_pbvi_mdp_values(m))
    learner = _Learner(product(m, translate("true")), LearnerConfig().resolved(m.discount),
                       "exact", np.random.default_rng(0))
    np.testing.assert_array_equal(learner.v_mdp, _old_learner_mdp_values(m))


@pytest.mark.parametrize("seed", range(3))
def test_bounds_are_ordered_on_random_models(seed):
    """blind <= any solver vector's value <= fast informed bound <= MDP, state by state."""
    rng = np.random.default_rng(seed)
    m = random_model(rng, 6, 3, 3)
    blind = blind_lower_bound(m).max(axis=0)
    fib = fast_informed_bound(m, tol=1e-9).max(axis=0)
    mdp = mdp_values(m, tol=1e-9).max(axis=0)
    assert np.all(blind <= fib + 1e-7) and np.all(fib <= mdp + 1e-7)
    r = solve_unconstrained(m, max_seconds=0.5, rng=np.random.default_rng(0))
    # each alpha vector is a plan's value, so below the informed bound at every corner
    assert np.all(r.policy.alphas <= fib[None] + 1e-6)
    lo = [h[1] for h in r.history]
    up = [h[2] for h in r.history]
    assert np.all(np.diff(lo) >= -1e-12) and np.all(np.diff(up) <= 1e-12)
    assert r.lower <= r.upper + 1e-9


def test_random_model_against_exhaustive_value_iteration():
    """Small model, exact reference: value iteration over all alpha vectors (pruned by LP)."""
    from toolkit.alphavectors import prune_lp

    rng = np.random.default_rng(11)
    m = dataclasses.replace(random_model(rng, 3, 2, 2), discount=0.4)
    T, Z, g = m.T_dense(), m.Z, m.discount
    gam = np.full((1, 3), m.R.min() / (1 - g))
    for _ in range(14):  # 0.4**14 * max|R| / (1 - 0.4) < 1e-4
        cands = []
        for a in range(2):
            proj = [g * (T[a] @ (Z[a, :, o][:, None] * gam.T)).T for o in range(2)]
            cross = [m.R[a] + x + y for x in proj[0] for y in proj[1]]
            cands.extend(cross)
        gam = np.array(cands)
        gam = gam[prune_lp(gam, tol=1e-12)]
    exact = float(np.max(gam @ m.p0))
    r = solve_unconstrained(m, max_seconds=5, precision=1e-4, rng=np.random.default_rng(0))
    assert r.lower == pytest.approx(exact, abs=2e-4)
    assert r.lower <= exact + 1e-4 <= r.upper + 2e-4


def test_sarsop_policy_round_trip(tiger, tiger_solutions, tmp_path):
    r = tiger_solutions["lp"]
    path = tmp_path / "tiger.policy"
    write_sarsop_policy(r.policy, path, "tiger")
    back = read_sarsop_policy(path, tiger)
    np.testing.assert_array_equal(back.alphas, r.policy.alphas)
    np.testing.assert_array_equal(back.actions, r.policy.actions)
    assert float(back.value(tiger.p0)) == r.lower


def test_initial_beliefs_progress_and_errors(tiger):
    lines: list[str] = []
    B = np.array([[0.5, 0.5], [0.9, 0.1]])
    r = solve_unconstrained(tiger, max_seconds=5, rng=np.random.default_rng(0),
                            initial_beliefs=B, progress=lines.append, max_iterations=3)
    assert r.iterations <= 3 and lines and lines[-1].startswith("pbvi: done")
    assert r.witnesses.shape[1] == 2 and r.witnesses.shape[0] >= 2
    with pytest.raises(ModelError, match="initial_beliefs"):
        solve_unconstrained(tiger, rng=np.random.default_rng(0), initial_beliefs=np.ones((1, 3)))
    with pytest.raises(ModelError, match="prune"):
        solve_unconstrained(tiger, rng=np.random.default_rng(0), prune="none")  # type: ignore[arg-type]
    undiscounted = POMDP.create(2, 1, 1, np.eye(2)[None], np.ones((1, 2, 1)), np.zeros((1, 2)), 1.0)
    with pytest.raises(ModelError, match="discount"):
        solve_unconstrained(undiscounted, rng=np.random.default_rng(0))


def test_prune_modes_agree_at_p0(tiger_solutions):
    res = tiger_solutions
    vals = [r.lower for r in res.values()]
    assert max(vals) - min(vals) < 1e-6
    assert res["both"].policy.alphas.shape[0] <= res["pointwise"].policy.alphas.shape[0]


@pytest.mark.parametrize("storage", ["dense", "sparse"])
def test_search_internals_against_brute_force(storage):
    """The support-restricted prediction and the filtered sawtooth against plain formulas."""
    import time

    from toolkit.pbvi import _Search

    rng = np.random.default_rng(4)
    m = random_model(rng, 8, 3, 3, zeros=0.6).with_storage(storage)
    s = _Search(m)
    for _ in range(6):
        s.trial(m.p0, 0.0, time.perf_counter() + 1.0, 20)
    assert len(s.points) > 3
    T = m.T_dense()
    P = s.points.csr(m.n_states).toarray()
    delta = s.p_delta[: len(s.points)]
    Q = rng.dirichlet(np.full(8, 0.3), size=100) * (rng.random((100, 8)) > 0.4)
    Q = np.vstack([Q, P, 2.0 * P[:3]])  # the points themselves, and scaled copies

    def sawtooth(q):
        v = s.corner @ q
        for i in range(P.shape[0]):
            on = P[i] > 0
            v = min(v, s.corner @ q + delta[i] * np.min(q[on] / P[i][on]))
        return v

    fast = s.upper_values(Q, np.arange(8))
    np.testing.assert_allclose(fast, [sawtooth(q) for q in Q], atol=1e-12)
    for q in Q[:20]:
        np.testing.assert_allclose(s._predict(q), np.concatenate([q @ T[a] for a in range(3)]),
                                   atol=1e-14)


@pytest.mark.parametrize("lower_trials", [True, False])
def test_reproducible_with_the_same_generator(lower_trials):
    m = random_model(np.random.default_rng(8), 6, 3, 3)
    runs = [
        solve_unconstrained(m, max_iterations=12, max_seconds=30, lower_trials=lower_trials,
                            rng=np.random.default_rng(1), polish=False)
        for _ in range(2)
    ]
    np.testing.assert_array_equal(runs[0].policy.alphas, runs[1].policy.alphas)
    assert runs[0].lower == runs[1].lower and runs[0].iterations == runs[1].iterations <= 12


@pytest.mark.parametrize("storage", ["dense", "sparse"])
def test_cached_expansions_match_fresh_ones(storage):
    """The cache of expanded beliefs (refreshed with the new vectors and points only, and
    recomputed after pruning) gives the bounds a fresh expansion computes."""
    import time

    from toolkit.pbvi import _Search

    rng = np.random.default_rng(11)
    m = random_model(rng, 9, 3, 3, zeros=0.5).with_storage(storage)
    s = _Search(m)
    s.rng = np.random.default_rng(2)
    for i in range(12):
        s.trial(m.p0, 0.0, time.perf_counter() + 1.0, 15, by_lower=i % 2 == 0)
    assert len(s._nodes) > 3

    def check():
        for key in list(s._nodes):
            n = len(key) // 16
            sup = np.frombuffer(key[: 8 * n], dtype=np.int64)
            b = np.zeros(m.n_states)
            b[sup] = np.frombuffer(key[8 * n :], dtype=np.float64)
            cached, fresh = s.node(b), s.expand(b)
            for f in ("lbv", "ubv", "qlb", "qub"):
                np.testing.assert_allclose(getattr(cached, f), getattr(fresh, f), atol=1e-12)
            # the cached lower bound's vectors are the ones that give its values
            for a in range(m.n_actions):
                for o in np.flatnonzero(cached.po[a] > 0):
                    v = cached.tz[a, o] @ s.AT[cached.supp, cached.kbest[a, o]]
                    np.testing.assert_allclose(v, cached.lbv[a, o], atol=1e-12)

    check()
    s.keep_alphas(np.arange(0, s.K, 2))  # pruning renumbers the vectors
    check()
