"""Tests of the POMCP-style planner on the product belief MDP (toolkit.pomcp).

The references are tiny products where the right first action is known by hand, and a
brute-force expectimax over the belief tree (Product.successors) with the planner's reward
scheme: 1 per model step taken from an accepting LDBA state, discounted; a universal state is
worth 1 / (1 - discount), a dead state or the sink 0; epsilon-moves earn nothing and take no
time.
"""

from __future__ import annotations

import pickle

import numpy as np
import pytest

from automata.translator import translate
from toolkit.domains import tag
from toolkit.errors import IltlError, ModelError, PolicyError, ProductError
from toolkit.model import POMDP
from toolkit.policy import as_controller
from toolkit.pomcp import POMCP
from toolkit.product import SINK, EpsilonMove, Product, product
from toolkit.simulate import HistoryRecorder, simulate
from verification.montecarlo import verify_montecarlo

# -- tiny models -------------------------------------------------------------------------------


def coin_model() -> POMDP:
    """From ``start``, ``sure`` reaches ``goal`` surely, ``coin`` reaches ``goal`` or the trap
    with probability 1/2 each; goal and trap are absorbing; the state is observed."""
    names = ["start", "goal", "trap"]
    sure = np.array([[0, 1, 0], [0, 1, 0], [0, 0, 1]], dtype=float)
    coin = np.array([[0, 0.5, 0.5], [0, 1, 0], [0, 0, 1]], dtype=float)
    return POMDP.create(names, ["coin", "sure"], names, [coin, sure], np.eye(3), np.zeros(3),
                        0.95, np.array([1.0, 0.0, 0.0]), regions={"goal": ["goal"]})


def tiger_model(accuracy: float = 0.85) -> POMDP:
    """Tiger with an end: opening a door moves to ``won`` or ``lost`` (absorbing, both shown
    as ``done``), so ``P(won)`` after opening is the belief the tiger was behind the other
    door. ``F (P(won) > 0.9)`` needs two agreeing listens first."""
    names = ["tiger-left", "tiger-right", "won", "lost"]
    open_left = np.array([[0, 0, 0, 1], [0, 0, 1, 0], [0, 0, 1, 0], [0, 0, 0, 1]], dtype=float)
    open_right = np.array([[0, 0, 1, 0], [0, 0, 0, 1], [0, 0, 1, 0], [0, 0, 0, 1]], dtype=float)
    a = accuracy
    hear = np.array([[a, 1 - a, 0], [1 - a, a, 0], [0, 0, 1], [0, 0, 1]])
    done = np.array([[0, 0, 1]] * 4, dtype=float)
    return POMDP.create(names, ["listen", "open-left", "open-right"],
                        ["hear-left", "hear-right", "done"], [np.eye(4), open_left, open_right],
                        [hear, done, done], np.zeros(4), 0.95, np.array([0.5, 0.5, 0, 0]))


@pytest.fixture(scope="module")
def coin() -> Product:
    return product(coin_model(), translate("F (P(goal) > 0.9)"))


@pytest.fixture(scope="module")
def coin_fg() -> Product:
    return product(coin_model(), translate("F G (P(goal) > 0.5)"))


@pytest.fixture(scope="module")
def tiger() -> Product:
    return product(tiger_model(), translate("F (P(won) > 0.9)"))


def planner(prod: Product, seed: int = 0, **kw: object) -> POMCP:
    return POMCP(prod, rng=np.random.default_rng(seed), **kw)  # type: ignore[arg-type]


# -- brute force -------------------------------------------------------------------------------


def expectimax(prod: Product, b: np.ndarray, q: int, depth: int, gamma: float) -> dict[int, float]:
    """The ``depth``-step expectimax Q-values at ``(b, q)`` of the acceptance reward."""
    ldba = prod.ldba
    end = {SINK: 0.0, **dict.fromkeys(ldba.dead_states(), 0.0),
           **dict.fromkeys(ldba.universal_states, 1.0 / (1.0 - gamma))}
    A = prod.n_model_actions

    def value(b: np.ndarray, q: int, d: int) -> float:
        if q in end:
            return end[q]
        return 0.0 if d == 0 else max(values(b, q, d).values())

    def values(b: np.ndarray, q: int, d: int) -> dict[int, float]:
        out = {}
        for a in prod.enabled_actions(q):
            succ = prod.successors(b, q, a)
            if a >= A:
                out[a] = value(b, int(succ.states[0]), d)
                continue
            later = sum(p * value(bb, int(qq), d - 1) for p, bb, qq in
                        zip(succ.probabilities, succ.beliefs, succ.states, strict=True))
            out[a] = float(prod.is_accepting(q)) + gamma * later
        return out

    return values(b, q, depth)


# -- choosing the right action -----------------------------------------------------------------


def test_sure_beats_coin(coin: Product) -> None:
    pl = planner(coin, simulations=200)
    assert pl.act(coin.initial_belief, coin.initial_state) == coin.model.action_index("sure")
    st = pl.last_stats
    assert st is not None and st.simulations == 200
    # sure: the goal belief is left one step later, then the universal state: gamma^2 / (1 - gamma)
    assert st.value(1) == pytest.approx(0.99**2 / 0.01)
    assert st.value(0) < st.value(1)
    assert sum(n for _, n, _ in st.action_values) == 200
    assert st.tree_nodes >= st.new_nodes >= 2 and not st.reused


def test_tiger_listens_until_sure(tiger: Product) -> None:
    pl = planner(tiger, simulations=300, depth=20)
    model = tiger.model
    assert pl.act(tiger.initial_belief, 0) == model.action_index("listen")
    st = pl.last_stats
    assert st is not None and st.value(0) > max(st.value(1), st.value(2)) + 10
    sure_left = np.array([0.97, 0.03, 0.0, 0.0])
    assert pl.act(sure_left, 0) == model.action_index("open-right")
    assert pl.act(sure_left[[1, 0, 2, 3]], 0) == model.action_index("open-left")


def test_values_converge_to_expectimax(tiger: Product) -> None:
    gamma, depth = 0.9, 4
    ref = expectimax(tiger, tiger.initial_belief, 0, depth, gamma)
    assert ref[0] > 1 and ref[1] == ref[2] == 0  # listen twice, open, then accepted

    def error(sims: int) -> float:
        pl = planner(tiger, simulations=sims, depth=depth, rollout_depth=0, discount=gamma)
        pl.act(tiger.initial_belief, 0)
        st = pl.last_stats
        assert st is not None
        return max(abs(st.value(a) - v) for a, v in ref.items()) * (1 - gamma)

    few, many = error(200), error(20000)
    assert many < 0.01
    assert many < few / 4


def test_values_converge_with_epsilon_moves(coin_fg: Product) -> None:
    gamma, depth = 0.9, 3
    ref = expectimax(coin_fg, coin_fg.initial_belief, 0, depth, gamma)
    assert len(ref) == 3  # coin, sure, the jump
    pl = planner(coin_fg, simulations=20000, depth=depth, rollout_depth=0, discount=gamma)
    best = max(ref, key=ref.__getitem__)
    assert best == coin_fg.model.action_index("sure")
    assert pl.act(coin_fg.initial_belief, 0) == best
    st = pl.last_stats
    assert st is not None
    assert abs(st.value(best) - ref[best]) * (1 - gamma) < 0.01
    assert abs(st.value(2) - ref[2]) * (1 - gamma) < 0.01  # jumping now: one accepting step


# -- determinism, statistics, reuse ------------------------------------------------------------


def _trace(prod: Product, seed: int) -> tuple[list[str], list[tuple[int, int, float]]]:
    pl = planner(prod, seed, simulations=60, depth=15, rollout_depth=5)
    rec = HistoryRecorder()
    simulate(prod, pl, np.random.default_rng(7), runs=3, horizon=4, recorder=rec)
    names = [h.action_name for i in range(3) for h in rec.history(i)]
    assert pl.last_stats is not None
    return names, list(pl.last_stats.action_values)


def test_seeded_determinism(tiger: Product) -> None:
    a, b = _trace(tiger, 3), _trace(tiger, 3)
    assert a == b
    assert len(a[0]) == 12


def test_subtree_reuse(tiger: Product) -> None:
    model = tiger.model
    pl = planner(tiger, simulations=200, depth=20)
    b = tiger.initial_belief
    a = pl.act(b, 0)
    assert a == 0
    heard = tiger.successors(b, 0, a).beliefs[0]
    pl.act(heard, 0)
    st = pl.last_stats
    assert st is not None and st.reused and st.tree_nodes > st.new_nodes
    # another belief: a fresh tree
    pl.act(np.array([0.3, 0.7, 0.0, 0.0]), 0)
    assert pl.last_stats is not None and not pl.last_stats.reused
    off = planner(tiger, simulations=200, depth=20, reuse=False)
    off.act(b, 0)
    off.act(heard, 0)
    assert off.last_stats is not None and not off.last_stats.reused
    assert model.actions[a] == "listen"


def test_controller_keeps_one_subtree_per_run(tiger: Product) -> None:
    pl = planner(tiger, simulations=100, depth=20)
    ctrl = as_controller(pl, tiger)
    assert ctrl.has_memory and not ctrl.epsilon_by_verifier
    b = tiger.initial_belief
    a = ctrl.act(b, 0, ctrl.memory0)
    # memory0 is shared by all runs, so the first decision leaves no subtree behind
    m1 = ctrl.next_memory(ctrl.memory0, a, 0)
    b1 = tiger.successors(b, 0, a).beliefs[0]
    a1 = ctrl.act(b1, 0, m1)
    assert pl.last_stats is not None and not pl.last_stats.reused
    succ = tiger.successors(b1, 0, a1)
    m2 = ctrl.next_memory(m1, a1, int(succ.observations[0]))
    ctrl.act(succ.beliefs[0], int(succ.states[0]), m2)
    assert pl.last_stats is not None and pl.last_stats.reused
    # the memory's subtree is used only at its own belief
    m3 = ctrl.next_memory(m1, a1, int(succ.observations[0]))
    ctrl.act(np.array([0.5, 0.5, 0.0, 0.0]), 0, m3)
    assert pl.last_stats is not None and not pl.last_stats.reused


def test_decided_root_and_time_budget(coin: Product) -> None:
    pl = planner(coin, simulations=None, seconds=0.05)
    universal = next(iter(coin.ldba.universal_states))
    assert pl.act(coin.initial_belief, universal) == 0
    st = pl.last_stats
    assert st is not None and st.simulations >= 1 and st.action_values == ()
    assert pl.act(coin.initial_belief, SINK) == 0


def test_user_rollout_policy(tiger: Product) -> None:
    calls: list[int] = []

    def listen(b: np.ndarray, q: int) -> str:
        calls.append(q)
        return "listen"

    pl = planner(tiger, simulations=100, depth=20, rollout_policy=listen)
    assert pl.act(tiger.initial_belief, 0) == 0
    assert calls
    bad = planner(tiger, simulations=20, rollout_policy=lambda b, q: 9)
    with pytest.raises(ProductError):
        bad.act(tiger.initial_belief, 0)


def test_sparse_model_tag() -> None:
    prod = product(tag(), translate("F (P(tagged) > 0.5)"))
    pl = planner(prod, simulations=20, depth=10, rollout_depth=5)
    a = pl.act(prod.initial_belief, prod.initial_state)
    assert isinstance(a, int) and 0 <= a < prod.n_model_actions
    assert pl.last_stats is not None and pl.last_stats.tree_nodes > 1


# -- epsilon-moves and the Monte Carlo runner --------------------------------------------------


def test_epsilon_moves(coin_fg: Product) -> None:
    pl = planner(coin_fg, simulations=150, depth=20, rollout_depth=10)
    sure = coin_fg.model.action_index("sure")
    goal = np.array([0.0, 1.0, 0.0])
    # jumping at the start would read P(goal) = 0 in G: move first, then jump, then stay
    assert pl.act(coin_fg.initial_belief, 0) == sure
    assert pl.act(goal, 0) == EpsilonMove(1)
    a = pl.act(goal, 1)
    assert not isinstance(a, EpsilonMove) and 0 <= a < 2


def test_monte_carlo_runs_the_planner_with_its_jumps(coin_fg: Product) -> None:
    pl = planner(coin_fg, simulations=60, depth=20, rollout_depth=10)
    rec = HistoryRecorder()
    simulate(coin_fg, pl, np.random.default_rng(2), runs=1, horizon=3, recorder=rec)
    assert [h.action_name for h in rec.history(0)][:2] == ["sure", "eps1"]
    res = verify_montecarlo(coin_fg, pl, rng=np.random.default_rng(1), runs=6, horizon=6)
    assert res.parameters["epsilon"] == "policy"
    assert res.estimate == 1.0 and res.details["accepted_exactly"] == 6


def test_monte_carlo_tiger(tiger: Product) -> None:
    pl = planner(tiger, simulations=100, depth=20, rollout_depth=10)
    res = verify_montecarlo(tiger, pl, rng=np.random.default_rng(1), runs=8, horizon=12)
    est = res.estimate
    assert est is not None and est >= 0.85
    assert res.details["accepted_exactly"] == round(8 * est)


# -- errors ------------------------------------------------------------------------------------


@pytest.mark.parametrize("kw, text", [
    ({"simulations": 0}, "simulations = 0"),
    ({"simulations": 2.5}, "whole number"),
    ({"simulations": None}, "simulations or seconds"),
    ({"seconds": -1.0}, "seconds = -1.0"),
    ({"depth": 0}, "depth = 0"),
    ({"rollout_depth": -1}, "rollout_depth = -1"),
    ({"exploration": -0.5}, "exploration"),
    ({"discount": 1.0}, "discount = 1.0"),
    ({"discount": 0}, "discount = 0"),
    ({"discount": "x"}, "discount = 'x'"),
    ({"rollout_policy": 3}, "rollout_policy"),
    ({"rng": 3}, "numpy Generator"),
    ({"rng": np.random.RandomState(0)}, "numpy Generator"),
])
def test_bad_parameters(coin: Product, kw: dict[str, object], text: str) -> None:
    args: dict[str, object] = {"rng": np.random.default_rng(0), **kw}
    with pytest.raises(PolicyError) as e:
        POMCP(coin, **args)  # type: ignore[arg-type]
    assert text in str(e.value) and "\n" not in str(e.value)


def test_bad_use(coin: Product, coin_fg: Product) -> None:
    with pytest.raises(PolicyError, match="Product"):
        POMCP(coin.model, rng=np.random.default_rng(0))  # type: ignore[arg-type]
    pl = planner(coin, simulations=10)
    with pytest.raises(ModelError, match=r"shape \(3,\)"):
        pl.act(np.ones(4) / 4, 0)
    with pytest.raises(PolicyError, match="LDBA state 5"):
        pl.act(coin.initial_belief, 5)
    with pytest.raises(PolicyError, match="another product"):
        as_controller(pl, coin_fg)
    with pytest.raises(PolicyError, match="workers=1"):
        pickle.dumps(pl)
    with pytest.raises(PolicyError, match="worker processes"):
        verify_montecarlo(coin, pl, rng=np.random.default_rng(0), runs=4, horizon=3, workers=2)
    for err in (PolicyError, ModelError):
        assert issubclass(err, IltlError)
