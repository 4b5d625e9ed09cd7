"""toolkit.simulate's closed-loop runner (simulate, ClosedLoop, Runs, HistoryRecorder) against a
plain per-run reference loop, on small random models and on Tiger."""

from __future__ import annotations

from collections.abc import Hashable
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from model_strategies import rewards, transitions

from automata.ldba import LDBA
from automata.translator import translate
from toolkit import belief
from toolkit.checks import check_int, check_open_unit, check_rng
from toolkit.domains import tiger
from toolkit.errors import IltlError, ModelError
from toolkit.evaluate import discounted_return
from toolkit.model import POMDP
from toolkit.policy import (
    AlphaVectorPolicy,
    Controller,
    FiniteStateController,
    PolicyError,
    as_controller,
)
from toolkit.product import Product, product
from toolkit.simulate import (
    HistoryRecorder,
    HistoryStep,
    Simulator,
    closed_loop,
    rollout,
    simulate,
)

FORMULAS = (
    "F G (P(s0) > 0.5)",
    "G F (P(s1) > 0.3)",
    "(P(s0) < 0.5) U (P(s1) > 0.5)",
    "F G (P(s0) > 0.5) | G F (P(s1) > 0.4)",
    "true",
)
_LDBAS: dict[str, LDBA] = {}
TIGER_F = 'F G (P("tiger-left") < 0.95) | F G (P("tiger-right") < 0.95)'


def _ldba(formula: str) -> LDBA:
    return _LDBAS.setdefault(formula, translate(formula))


@st.composite
def small_models(draw: st.DrawFn) -> POMDP:
    """A random POMDP with 2 to 4 states (named s0, s1, ...), 1 to 3 actions and observations."""
    S, A, n_obs = draw(st.integers(2, 4)), draw(st.integers(1, 3)), draw(st.integers(1, 3))
    row = st.lists(st.integers(1, 3), min_size=n_obs, max_size=n_obs)
    Z = np.array([[draw(row) for _ in range(S)] for _ in range(A)], float)
    p0 = np.array(draw(st.lists(st.integers(0, 3), min_size=S, max_size=S)), float)
    p0[draw(st.integers(0, S - 1))] += 1
    return POMDP.create([f"s{i}" for i in range(S)], A, n_obs, transitions(draw, S, A),
                        Z / Z.sum(axis=2, keepdims=True), rewards(draw, S, A, -3, 3), 0.9,
                        p0 / p0.sum())


def _policies(prod: Product, seed: int) -> list[tuple[Any, Any]]:
    """Policies of every kind the loop runs differently, with the epsilon rule to run them by:
    vectorised alpha vectors, a plain function (asked run by run), a tabled finite-state
    controller, the same controller with memory and jumps ("first"), a user rule, and a
    controller whose memory counts its own jumps and remembers the last observation."""
    model = prod.model
    g = np.random.default_rng(seed)
    S, A, n_obs = model.n_states, model.n_actions, model.n_observations
    alphas = AlphaVectorPolicy(g.integers(-3, 4, (A, S)).astype(float), np.arange(A))
    w = g.integers(-3, 4, (S, A)).astype(float)
    fn = lambda b: int(np.argmax(b @ w))  # noqa: E731
    fsc = FiniteStateController(tuple(int(x) for x in g.integers(0, A, 3)),
                                tuple(tuple(int(x) for x in g.integers(0, 3, n_obs))
                                      for _ in range(3)))

    def act(b: np.ndarray, q: int, m: Any) -> int:
        jumps, last = m
        eps = prod.epsilon_actions_at(q)
        if eps and jumps == 0:
            return eps[-1]
        return int((jumps + last + fn(b)) % A)

    def nxt(m: Any, a: int, o: int) -> Hashable:
        jumps, last = m
        return (jumps + 1, last) if o < 0 else (jumps, o)

    own = Controller(prod, (0, 0), act, nxt)
    return [(alphas, "optimal"), (alphas, "first"), (fn, "first"), (fn, "never"),
            (fsc, "optimal"), (fsc, "first"), (fn, lambda b, q: None), (own, "first")]


class _World:
    """Where the reference loop's hidden states and observations come from: the simulator and
    a generator (drawing as one run of the batched loop does), or a recorded run replayed."""

    def __init__(self, model: POMDP, rng: np.random.Generator | None = None,
                 replay: list[HistoryStep] | None = None, s0: int = 0) -> None:
        self.sim, self.rng, self.s0 = Simulator(model), rng, s0
        self.replay = None if replay is None else [h for h in replay if not h.epsilon]

    def initial(self) -> int:
        return self.s0 if self.rng is None else int(self.sim.initial_states(1, self.rng)[0])

    def step(self, t: int, s: int, a: int) -> tuple[int, int]:
        if self.replay is not None:
            h = self.replay[t]
            assert h.action == a
            return h.state, int(h.observation)  # type: ignore[arg-type]
        assert self.rng is not None
        out = self.sim.step(s, a, self.rng)
        return int(out.state[0]), int(out.observation[0])


def _reference(prod: Product, ctrl: Controller, world: _World,
               horizon: int) -> tuple[list[tuple[Any, ...]], float]:
    """The closed loop written out for one run: rows ``(t, action, observation, q, state)``
    (observation None for an epsilon-move) and the discounted return."""
    model, A = prod.model, prod.model.n_actions
    s, b, q, m = world.initial(), model.p0.copy(), prod.initial_state, ctrl.memory0
    rows: list[tuple[Any, ...]] = []
    total = 0.0
    for t in range(horizon):
        a = ctrl.act(b, q, m)
        while a >= A:  # epsilon-moves: no time step, no reward
            q = prod.epsilon_actions[a - A][1]
            m = ctrl.next_memory(m, a, -1)
            rows.append((t, a, None, q, s))
            a = ctrl.act(b, q, m)
        s2, o = world.step(t, s, a)
        total += model.discount**t * float(model.R[a, s])
        q = int(prod.automaton_step(q, b[None, :])[0])
        b = belief.update(model, b[None, :], a, np.array([o]))[0]
        m = ctrl.next_memory(m, a, o)
        s = s2
        rows.append((t, a, o, q, s))
    return rows, total


def _rows(rec: HistoryRecorder, run: int) -> list[tuple[Any, ...]]:
    return [(h.t, h.action, h.observation, h.q, h.state) for h in rec.history(run)]


@settings(max_examples=25, deadline=None)
@given(small_models(), st.sampled_from(FORMULAS), st.integers(0, 2**16), st.integers(1, 12))
def test_the_runner_matches_a_plain_reference_loop(model: POMDP, formula: str, seed: int,
                                                   horizon: int) -> None:
    prod = product(model, _ldba(formula))
    for policy, rule in _policies(prod, seed):
        ctrl = as_controller(policy, prod, epsilon=rule)
        # one run: the same draws in the same order as the plain loop
        rec = HistoryRecorder()
        one = simulate(prod, policy, np.random.default_rng(seed), horizon=horizon,
                       recorder=rec, epsilon=rule)
        ref, total = _reference(prod, ctrl, _World(model, np.random.default_rng(seed)),
                                horizon)
        assert _rows(rec, 0) == ref
        assert one.returns[0] == pytest.approx(total, abs=1e-12)
        # a batch: each run is what the plain loop does on that run's states and observations
        rec = HistoryRecorder(beliefs=False)
        many = simulate(prod, policy, np.random.default_rng(seed), runs=5, horizon=horizon,
                        recorder=rec, epsilon=rule)
        for i in range(5):
            world = _World(model, replay=rec.history(i), s0=rec.initial[i][0])
            ref, total = _reference(prod, ctrl, world, horizon)
            assert _rows(rec, i) == ref
            assert many.returns[i] == pytest.approx(total, abs=1e-12)


@settings(max_examples=25, deadline=None)
@given(small_models(), st.integers(0, 2**16), st.integers(0, 10))
def test_rollout_is_the_runner_on_the_bare_model(model: POMDP, seed: int, steps: int) -> None:
    w = np.random.default_rng(seed).integers(-3, 4, (model.n_states, model.n_actions))
    traj = rollout(model, lambda b: int(np.argmax(b @ w)), steps, np.random.default_rng(seed))
    rng = np.random.default_rng(seed)  # the plain loop, drawing in the same order
    sim = Simulator(model)
    s = int(sim.initial_states(1, rng)[0])
    b = model.p0.copy()
    states, beliefs = [s], [b]
    for t in range(steps):
        a = int(np.argmax(b @ w))
        out = sim.step(s, a, rng)
        s, o = int(out.state[0]), int(out.observation[0])
        assert (traj.actions[t], traj.observations[t]) == (a, o)
        assert traj.rewards[t] == model.R[a, states[-1]]
        b = belief.update(model, b, a, o)
        states.append(s)
        beliefs.append(b)
    assert traj.states.tolist() == states
    np.testing.assert_allclose(traj.beliefs, np.array(beliefs), atol=1e-12)


def test_recorder_contents_on_tiger() -> None:
    model = tiger()
    prod = product(model, translate(TIGER_F))
    rec = HistoryRecorder()
    run = simulate(prod, lambda b: "listen", np.random.default_rng(3), runs=4, horizon=3,
                   recorder=rec)
    assert sorted(rec.initial) == [0, 1, 2, 3]
    for i in range(4):
        rows = rec.history(i)
        s0, q0, b0 = rec.initial[i]
        assert q0 == prod.initial_state and b0 is not None
        np.testing.assert_array_equal(b0, model.p0)
        # the "first" rule jumps at once: an epsilon row at t = 0, then three listens
        assert [h.action_name for h in rows] == ["eps1", "listen", "listen", "listen"]
        assert [h.t for h in rows] == [0, 0, 1, 2]
        jump = rows[0]
        assert jump.epsilon and jump.observation is None and jump.reward == 0.0
        assert jump.state == s0 and jump.q == prod.epsilon_actions[0][1]
        assert all(h.reward == -1.0 and not h.epsilon for h in rows[1:])
        assert run.runs.q is not None
        assert rows[-1].state == run.runs.s[i] and rows[-1].q == run.runs.q[i]
        np.testing.assert_array_equal(rows[-1].belief, run.runs.B[i])
        traj = rec.trajectory(i)
        assert traj.actions.tolist() == [0, 0, 0] and traj.beliefs.shape == (4, 2)
        assert traj.discounted_return(model.discount) == pytest.approx(run.returns[i])
    some = HistoryRecorder([2], beliefs=False)
    simulate(prod, lambda b: "listen", np.random.default_rng(3), runs=4, horizon=3,
             recorder=some)
    assert list(some.rows) == [2] and some.history(2)[0].belief is None
    assert [(h.t, h.action, h.observation, h.state) for h in some.history(2)] == \
        [(h.t, h.action, h.observation, h.state) for h in rec.history(2)]
    with pytest.raises(ModelError, match="beliefs"):
        some.trajectory(2)


def test_same_seed_same_history_and_returns() -> None:
    prod = product(tiger(), translate(TIGER_F))
    pol = AlphaVectorPolicy(np.array([[1.0, 1.0], [3.0, -5.0], [-5.0, 3.0]]), np.arange(3))

    def run(seed: int) -> tuple[list[list[tuple[Any, ...]]], np.ndarray]:
        rec = HistoryRecorder()
        sim = simulate(prod, pol, np.random.default_rng(seed), runs=6, horizon=20,
                       recorder=rec)
        return [_rows(rec, i) for i in range(6)], sim.returns

    a, b, c = run(11), run(11), run(12)
    assert a[0] == b[0] and np.array_equal(a[1], b[1])
    assert a[0] != c[0]


def test_discounted_return_is_the_runners_mean() -> None:
    prod = product(tiger(), translate(TIGER_F))
    pol = lambda b: int(np.argmax(b)) + 1 if b.max() > 0.9 else 0  # noqa: E731
    est = discounted_return(prod, pol, rng=np.random.default_rng(5), runs=300, horizon=40)
    sim = simulate(prod, pol, np.random.default_rng(5), runs=300, horizon=40)
    assert est.mean == float(sim.returns.mean()) and est.runs == 300


def test_a_closed_loop_is_built_once_and_run_again() -> None:
    prod = product(tiger(), translate(TIGER_F))
    loop = closed_loop(prod, lambda b: 0, epsilon="never")
    first = simulate(prod, loop, np.random.default_rng(0), runs=3, horizon=5)
    again = simulate(prod, loop, np.random.default_rng(0), runs=3, horizon=5)
    assert np.array_equal(first.returns, again.returns) and first.loop is loop
    assert first.runs.q is not None and again.runs.q is not None
    assert np.array_equal(first.runs.q, again.runs.q) and first.runs.t == 5


class _BatchOf:
    """A policy object whose batch form plays product action ``a`` everywhere."""

    def __init__(self, a: int) -> None:
        self.a = a

    def act(self, b: np.ndarray, q: int) -> int:
        return self.a

    def act_batch(self, B: np.ndarray, Q: np.ndarray) -> np.ndarray:
        return np.full(len(B), self.a)


def test_a_batch_form_is_checked() -> None:
    prod = product(tiger(), translate(TIGER_F))  # two epsilon-edges, both from q0
    A = prod.model.n_actions
    rng = np.random.default_rng(0)
    # eps1 from q0 is taken; asked again at its target, the same action is not enabled there
    with pytest.raises(PolicyError, match=f"epsilon-action {A} at LDBA state 1"):
        simulate(prod, _BatchOf(A), rng, runs=3, horizon=2)
    with pytest.raises(PolicyError, match="action 7"):
        simulate(prod, _BatchOf(7), rng, runs=2, horizon=1)
    rec = HistoryRecorder()
    ok = simulate(prod, _BatchOf(1), rng, runs=2, horizon=1, recorder=rec)
    for i in range(2):
        (h,) = rec.history(i)
        assert h.action == 1 and ok.returns[i] == prod.model.R[1, rec.initial[i][0]]


def test_bad_arguments() -> None:
    prod = product(tiger(), translate("true"))
    with pytest.raises(IltlError, match="Generator"):
        simulate(prod, lambda b: 0, 0)  # type: ignore[arg-type]
    with pytest.raises(IltlError, match="runs"):
        simulate(prod, lambda b: 0, np.random.default_rng(0), runs=0)
    with pytest.raises(IltlError, match="horizon"):
        simulate(prod, lambda b: 0, np.random.default_rng(0), horizon=-1)
    with pytest.raises(ModelError, match="Product or a POMDP"):
        simulate("tiger", lambda b: 0, np.random.default_rng(0))  # type: ignore[arg-type]
    with pytest.raises(PolicyError, match="function of the belief"):
        simulate(tiger(), object(), np.random.default_rng(0))


def test_checks() -> None:
    g = np.random.default_rng(0)
    assert check_rng(g) is g and check_int("n", np.int64(3), 1) == 3
    assert check_open_unit("confidence", "0.5") == 0.5
    for bad in (True, 2.5, "3"):
        with pytest.raises(IltlError, match="n = .*whole number"):
            check_int("n", bad, 0)
    with pytest.raises(IltlError, match="at least 2"):
        check_int("n", 1, 2)
    for value in (0, 1, "x", None):
        with pytest.raises(IltlError, match="confidence"):
            check_open_unit("confidence", value)

    class Mine(IltlError):
        pass

    with pytest.raises(Mine, match="numpy Generator"):
        check_rng(42, Mine)
