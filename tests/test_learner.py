"""Tests of the constrained learner (issue 6, Algorithm 1 with docs/corrections.md).

The judge is the LEARNED policy's own product chain, explored exactly: by
verification.exact.verify_exact and by an independent brute-force exploration here. The reference
values come from brute force on the finite product belief MDP (enumerated with
Product.successors): maximal Büchi probability by a textbook MEC decomposition and an LP (HiGHS);
the best reward among maximally satisfying policies as the optimum of the MDP restricted to
value-preserving choices (the supremum over such policies; the learner's progress switch gets
within gamma**patience of it).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.csgraph as csg
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from literal_rules import LiteralPolicy, learn_literal
from model_strategies import observed_model
from scipy.optimize import linprog
from scipy.sparse.linalg import spsolve

from automata.translator import translate
from toolkit.domains import exact_landmark_gridworld
from toolkit.errors import ModelError
from toolkit.learned import belief_key
from toolkit.learner import format_record, learn
from toolkit.model import POMDP
from toolkit.product import SINK, Product, product

# -- brute force -------------------------------------------------------------------------------


def key(b: np.ndarray, q: int) -> tuple[int, bytes]:
    return int(q), (np.round(b, 9) + 0.0).tobytes()


@dataclasses.dataclass
class Enumerated:
    beliefs: list[np.ndarray]
    qs: list[int]
    # choices[i] = list of (product action, successor ids, probabilities, reward, discount)
    choices: list[list[tuple[int, np.ndarray, np.ndarray, float, float]]]
    accepting: np.ndarray


def enumerate_product(P: Product, max_nodes: int = 20_000) -> Enumerated:
    ids: dict[tuple[int, bytes], int] = {}
    beliefs: list[np.ndarray] = []
    qs: list[int] = []
    choices: list[list[Any]] = []

    def node(b: np.ndarray, q: int) -> int:
        k = key(b, q)
        if k not in ids:
            ids[k] = len(beliefs)
            beliefs.append(np.asarray(b, dtype=float))
            qs.append(int(q))
            choices.append([])
            todo.append(ids[k])
        return ids[k]

    todo: list[int] = []
    node(P.initial_belief, P.initial_state)
    A = P.n_model_actions
    while todo:
        i = todo.pop()
        assert len(beliefs) <= max_nodes, "belief set not finite enough for brute force"
        b, q = beliefs[i], qs[i]
        for a in P.enabled_actions(q):
            out = P.successors(b, q, a)
            succ = np.array([node(bb, qq) for bb, qq in zip(out.beliefs, out.states, strict=True)])
            if a < A:
                r, d = float(b @ P.model.R[a]), float(P.model.discount)
            else:
                r, d = 0.0, 1.0
            choices[i].append((int(a), succ, np.asarray(out.probabilities, float), r, d))
    acc = np.array([q != SINK and bool(P.is_accepting(q)) for q in qs])
    return Enumerated(beliefs, qs, choices, acc)


def _sccs(n: int, edges: list[tuple[int, int]]) -> np.ndarray:
    if not edges:
        return np.arange(n)
    r, c = zip(*edges, strict=True)
    G = sp.csr_array((np.ones(len(r)), (r, c)), shape=(n, n))
    return csg.connected_components(G, directed=True, connection="strong")[1]


def max_buchi(E: Enumerated) -> np.ndarray:
    """Max P(G F accepting) per node: MECs holding an accepting node, then max reachability."""
    n = len(E.qs)
    alive = [set(range(len(E.choices[i]))) for i in range(n)]
    states = np.ones(n, dtype=bool)
    while True:
        edges = [(i, int(j)) for i in range(n) if states[i] for c in alive[i]
                 for j in E.choices[i][c][1]]
        comp = _sccs(n, edges)
        changed = False
        for i in range(n):
            if not states[i]:
                continue
            for c in list(alive[i]):
                succ = E.choices[i][c][1]
                if any((not states[j]) or comp[j] != comp[i] for j in succ):
                    alive[i].discard(c)
                    changed = True
            if not alive[i]:
                states[i] = False
                changed = True
        if not changed:
            break
    target = np.zeros(n, dtype=bool)
    for cid in np.unique(comp[states]):
        members = np.flatnonzero(states & (comp == cid))
        if E.accepting[members].any():
            target[members] = True
    return max_reach(E, target)


def max_reach(E: Enumerated, target: np.ndarray) -> np.ndarray:
    """Least fixed point of the max-Bellman operator (an LP): max P(F target)."""
    n = len(E.qs)
    rows, cols, vals, rhs = [], [], [], []
    k = 0
    for i in range(n):
        if target[i]:
            continue
        for _, succ, prob, _, _ in E.choices[i]:
            # sum_j p_j x_j - x_i <= 0
            acc: dict[int, float] = {}
            for j, p in zip(succ, prob, strict=True):
                acc[int(j)] = acc.get(int(j), 0.0) + float(p)
            acc[i] = acc.get(i, 0.0) - 1.0
            for j, v in acc.items():
                rows.append(k)
                cols.append(j)
                vals.append(v)
            rhs.append(0.0)
            k += 1
    A = sp.csr_array((vals, (rows, cols)), shape=(k, n)) if k else None
    bounds = [(1.0, 1.0) if target[i] else (0.0, 1.0) for i in range(n)]
    res = linprog(np.ones(n), A_ub=A, b_ub=np.array(rhs) if k else None, bounds=bounds,
                  method="highs")
    assert res.success, res.message
    return np.clip(res.x, 0.0, 1.0)


def best_reward_among_max_satisfying(E: Enumerated, vp: np.ndarray, tol: float = 1e-7,
                                     iterations: int = 5000) -> float:
    """Sup of the discounted reward at the root over policies with maximal satisfaction: the
    optimum of the MDP restricted to value-preserving choices (value iteration)."""
    n = len(E.qs)
    keep = [[c for c in E.choices[i] if float(c[2] @ vp[c[1]]) >= vp[i] - tol]
            for i in range(n)]
    V = np.zeros(n)
    for _ in range(iterations):
        V2 = np.array([max(r + d * float(p @ V[s]) for _, s, p, r, d in keep[i])
                       for i in range(n)])
        if np.max(np.abs(V2 - V)) < 1e-11:
            V = V2
            break
        V = V2
    return float(V[0])


def policy_chain(P: Product, controller: Any, max_states: int = 200_000) -> tuple[Any, ...]:
    """Explore the chain of (b, q, memory) under a controller; returns (transition matrix,
    accepting mask, reward vector, discount vector)."""
    ids: dict[Any, int] = {}
    order: list[tuple[np.ndarray, int, Any]] = []

    def node(b: np.ndarray, q: int, m: Any) -> int:
        k = (*key(b, q), m)
        if k not in ids:
            ids[k] = len(order)
            order.append((b, q, m))
        return ids[k]

    node(P.initial_belief, P.initial_state, controller.memory0)
    rows, cols, vals, rew, disc = [], [], [], [], []
    A = P.n_model_actions
    i = 0
    while i < len(order):
        assert len(order) <= max_states
        b, q, m = order[i]
        a = controller.act(b, q, m)
        out = P.successors(b, q, a)
        for bb, qq, p, o in zip(out.beliefs, out.states, out.probabilities, out.observations,
                                strict=True):
            j = node(bb, int(qq), controller.next_memory(m, a, int(o)))
            rows.append(i)
            cols.append(j)
            vals.append(float(p))
        rew.append(float(b @ P.model.R[a]) if a < A else 0.0)
        disc.append(float(P.model.discount) if a < A else 1.0)
        i += 1
    n = len(order)
    T = sp.csr_array((vals, (rows, cols)), shape=(n, n))
    acc = np.array([q != SINK and bool(P.is_accepting(q)) for _, q, _ in order])
    return T, acc, np.array(rew), np.array(disc)


def chain_values(P: Product, controller: Any) -> tuple[float, float, int]:
    """(satisfaction probability, discounted reward, chain size) at the root of the chain."""
    T, acc, rew, disc = policy_chain(P, controller)
    n = T.shape[0]
    comp = csg.connected_components(T, directed=True, connection="strong")[1]
    good = np.zeros(n, dtype=bool)
    Tc = T.tocoo()
    leaving = np.zeros(comp.max() + 1, dtype=bool)
    np.logical_or.at(leaving, comp[Tc.row], comp[Tc.row] != comp[Tc.col])
    for c in np.unique(comp):
        if not leaving[c]:
            members = comp == c
            if acc[members].any():
                good |= members
    # reachability of good BSCCs: solve on states that can reach them
    Gr = sp.csr_array((np.ones(Tc.nnz), (Tc.col, Tc.row)), shape=(n, n))
    reach = np.zeros(n, dtype=bool)
    for s in np.flatnonzero(good):
        if not reach[s]:
            reach[csg.breadth_first_order(Gr, int(s), directed=True,
                                          return_predecessors=False)] = True
    x = np.zeros(n)
    x[good] = 1.0
    maybe = reach & ~good
    if maybe.any():
        idx = np.flatnonzero(maybe)
        Tm = T[idx][:, idx]
        rhs = np.asarray(T[idx][:, np.flatnonzero(good)].sum(axis=1)).ravel()
        x[idx] = spsolve(sp.csc_matrix(sp.eye(idx.size) - Tm), rhs)
    V = spsolve(sp.csc_matrix(sp.eye(n) - sp.diags_array(disc) @ T), rew)
    return float(x[0]), float(np.atleast_1d(V)[0]), n


# -- models with finite reachable belief sets ------------------------------------------------


def stay_go() -> POMDP:
    """'stay' earns 1 in the start state; 'go' moves to an absorbing goal (earning 0)."""
    T = np.array([[[1, 0], [0, 1]], [[0, 1], [0, 1]]], float)
    Z = np.array([np.eye(2)] * 2)
    R = np.array([[1, 0], [0, 0]], float)
    return POMDP.create(["start", "goal"], ["stay", "go"], ["ostart", "ogoal"], T, Z, R, 0.95,
                        [1, 0], regions={"goal": ["goal"]}, name="stay-go")


def perfect_tiger() -> POMDP:
    """Tiger with an exact but expensive 'listen': beliefs stay in {p0, point masses}."""
    T = np.array([np.eye(2), [[.5, .5], [.5, .5]], [[.5, .5], [.5, .5]]])
    Z = np.array([[[1, 0, 0], [0, 1, 0]], [[0, 0, 1], [0, 0, 1]], [[0, 0, 1], [0, 0, 1]]], float)
    R = np.array([[-40, -40], [-30, 10], [10, -30]], float)
    return POMDP.create(["tl", "tr"], ["listen", "open-left", "open-right"], ["hl", "hr", "none"],
                        T, Z, R, 0.95, [.5, .5], name="perfect-tiger")


CASES = {
    "grid-safe-goal": (
        lambda: exact_landmark_gridworld(3, 3, hazard=((1, 1),), goal=((2, 2),),
                                         absorbing=((2, 2),)),
        "G (P(hazard) < 0.5) & F G (P(goal) > 0.5)"),
    "grid-safe": (
        lambda: exact_landmark_gridworld(3, 2, hazard=((1, 1),), goal=((2, 1),),
                                         absorbing=((2, 1),)),
        "G (P(hazard) < 0.5)"),
    "stay-go": (stay_go, "G F (P(goal) > 0.5)"),
    "perfect-tiger": (perfect_tiger, "G F (P(tl) > 0.9 | P(tr) > 0.9)"),
}

_REF: dict[str, tuple[Product, float, float]] = {}


def reference(name: str) -> tuple[Product, float, float]:
    """(product, maximal satisfaction, best reward among maximally satisfying policies)."""
    if name not in _REF:
        make, formula = CASES[name]
        P = product(make(), translate(formula))
        E = enumerate_product(P)
        vp = max_buchi(E)
        _REF[name] = (P, float(vp[0]), best_reward_among_max_satisfying(E, vp))
    return _REF[name]


def judge(P: Product, policy: Any) -> tuple[float, float]:
    """Satisfaction (verify_exact and the brute-force chain must agree) and reward."""
    from verification.exact import verify_exact

    c = policy.controller(epsilon="policy")  # the policy's own epsilon-moves: one chain
    sat, rew, _ = chain_values(P, c)
    v = verify_exact(P, c, compare_max=False)
    assert abs(v.value - sat) < 1e-9, (v.value, sat)
    # the default controller leaves the LDBA's jumps to the verifier (same model actions): its
    # figure is P(belief sequence satisfies phi), never below the policy's own run's
    if not isinstance(policy, LiteralPolicy):  # the literal rules always use their own moves
        by_verifier = verify_exact(P, policy.controller(), compare_max=False)
        assert by_verifier.value >= sat - 1e-9, (by_verifier.value, sat)
    return sat, rew


SETTINGS: dict[str, dict[str, Any]] = {
    "model-based": dict(mode="model-based"),
    "sample-based": dict(mode="sample-based", samples=200, precision=1e-4),
}


@pytest.mark.parametrize("mode", list(SETTINGS))
@pytest.mark.parametrize("name", list(CASES))
def test_learned_policy_is_lexicographically_optimal(name: str, mode: str) -> None:
    P, max_sat, best = reference(name)
    res = learn(P, rng=np.random.default_rng(7), max_seconds=20, **SETTINGS[mode])
    assert res.mode == mode and res.filter_model == "given" and res.converged
    sat, rew = judge(P, res.policy)
    assert abs(sat - max_sat) <= 1e-3
    assert rew >= best - 0.01 * abs(best)
    # ... and no policy beats the brute-force bound (the reference is right)
    assert rew <= best + 1e-6 * max(1.0, abs(best))


def test_reference_values_are_nontrivial() -> None:
    """The cases trade satisfaction against reward: the unconstrained optimum is not maximally
    satisfying (so the constraint matters) in the grid and tiger cases."""
    P, max_sat, best = reference("grid-safe-goal")
    assert 0.5 < max_sat < 0.99
    P, max_sat, best = reference("perfect-tiger")
    assert max_sat == pytest.approx(1.0)
    # blind opening forever earns -10 per step: the sup of reward among satisfying policies
    assert best == pytest.approx(-10 / 0.05, rel=1e-9)


@pytest.mark.parametrize("name", ["grid-safe-goal", "grid-safe", "stay-go"])
def test_two_discount_qp_close_to_exact(name: str) -> None:
    P, max_sat, _ = reference(name)
    ex = learn(P, rng=np.random.default_rng(3), qp="exact").policy
    td_res = learn(P, rng=np.random.default_rng(3), qp="two-discount")
    td = td_res.policy
    assert td_res.qp == "two-discount"
    idx = {belief_key(b, q): i for i, (b, q) in enumerate(zip(ex.node_beliefs, ex.node_q,
                                                               strict=True))}
    common = [(i, idx[belief_key(b, q)]) for i, (b, q) in enumerate(
        zip(td.node_beliefs, td.node_q, strict=True)) if belief_key(b, q) in idx]
    assert len(common) == len(idx)
    a, b = np.array(common).T
    both = ~np.isnan(td.node_qp[a]) & ~np.isnan(ex.node_qp[b])
    diff = np.abs(td.node_qp[a] - ex.node_qp[b])[both]
    # the two-discount values approach the satisfaction probability as gamma_B -> 1
    assert diff.max() <= 0.02
    assert td_res.graph_satisfaction == pytest.approx(max_sat, abs=0.02)
    sat, _ = judge(P, td)
    assert abs(sat - max_sat) <= 1e-3


# -- the paper's literal rules fail; the corrected ones succeed --------------------------------


def test_literal_a_safe_loops_in_value_preserving_state() -> None:
    """A_safe = {Q_p = 1}: 'stay' and 'go' both have Q_p = 1, reward prefers 'stay' and the
    executed policy never visits the goal. Ours (tolerance + progress) satisfies surely."""
    P, max_sat, best = reference("stay-go")
    lit = learn_literal(P, rng=np.random.default_rng(0))
    assert lit.graph_satisfaction == 1.0  # what the literal rules believe
    sat_lit, _ = judge(P, lit.policy)
    assert sat_lit == 0.0
    ours = learn(P, rng=np.random.default_rng(0))
    sat, rew = judge(P, ours.policy)
    assert sat == pytest.approx(1.0, abs=1e-12)
    assert rew >= 0.99 * best


def test_literal_vp_one_on_accepting_states_is_unsound() -> None:
    """G(b1 - 0.5 > 0) with a static belief b1 = 0.4: q0 is accepting, so 'V_p = 1 on accepting
    states' claims 1; the truth is 0 (docs/corrections.md, section 3)."""
    m = POMDP.create(["s1", "s2"], ["wait"], ["o"], [np.eye(2)], np.ones((1, 2, 1)),
                     np.zeros((1, 2)), 0.95, [0.4, 0.6], name="static")
    P = product(m, translate("G (b[s1] - 0.5 > 0)"))
    assert P.is_accepting(P.initial_state)
    lit = learn_literal(P, rng=np.random.default_rng(0))
    ours = learn(P, rng=np.random.default_rng(0))
    assert lit.graph_satisfaction == 1.0
    assert ours.graph_satisfaction == 0.0
    sat, _ = judge(P, ours.policy)
    assert sat == 0.0


def test_literal_rules_lose_satisfaction_on_grid() -> None:
    P, max_sat, _ = reference("grid-safe-goal")
    lit = learn_literal(P, rng=np.random.default_rng(0))
    sat, _ = judge(P, lit.policy)
    assert sat < max_sat - 0.1


# -- budgets, seeds, options, logging ----------------------------------------------------------


def test_same_seed_same_result() -> None:
    P, _, _ = reference("grid-safe")
    a = learn(P, mode="sample-based", samples=50, precision=1e-4, rng=np.random.default_rng(5))
    b = learn(P, mode="sample-based", samples=50, precision=1e-4, rng=np.random.default_rng(5))
    assert (a.graph_value, a.records, a.iterations) == (b.graph_value, b.records, b.iterations)
    np.testing.assert_array_equal(a.policy.alphas, b.policy.alphas)


def test_budgets_and_log_records() -> None:
    P, _, _ = reference("grid-safe-goal")
    recs: list[dict[str, Any]] = []
    res = learn(P, rng=np.random.default_rng(0), max_iterations=2, progress=recs.append,
                log_every=1)
    assert res.iterations == 2 and not res.converged
    assert any("max_iterations" in n for n in res.notes)
    assert recs and {"iteration", "records", "alpha_vectors", "residual", "value",
                     "satisfaction"} <= set(recs[0])
    line = format_record(recs[-1])
    assert "|Xi|" in line and "alpha vectors" in line and "satisfaction" in line
    res = learn(P, rng=np.random.default_rng(0), max_seconds=0.0)
    assert any("max_seconds" in n for n in res.notes)


def test_progress_bar_writes_to_stderr(capsys: pytest.CaptureFixture[str]) -> None:
    P, _, _ = reference("stay-go")
    learn(P, rng=np.random.default_rng(0), progress=True, log_every=1)
    err = capsys.readouterr().err
    assert "[" in err and "|Xi|" in err


def test_lp_and_pointwise_pruning_agree_on_recorded_beliefs() -> None:
    P, max_sat, best = reference("grid-safe-goal")
    pw = learn(P, rng=np.random.default_rng(2), prune="pointwise").policy
    lp = learn(P, rng=np.random.default_rng(2), prune="lp").policy
    for pol in (pw, lp):
        # the kept vectors reproduce the node values at every recorded belief of their region
        letters = P.letters(pol.node_beliefs)
        for i, (b, q) in enumerate(zip(pol.node_beliefs, pol.node_q, strict=True)):
            sel = (pol.alpha_q == q) & (pol.alpha_label == letters[i])
            for a in np.flatnonzero(np.isfinite(pol.node_qr[i])):
                s2 = sel & (pol.alpha_action == a)
                assert s2.any()
                assert np.max(pol.alphas[s2] @ b) >= pol.node_qr[i, a] - 1e-9
        # never across label regions: each kept vector's tag is that of a node it came from
        tags = {(int(q), int(a), int(lab)) for q, a, lab in zip(
            pol.alpha_q, pol.alpha_action, pol.alpha_label, strict=True)}
        node_tags = {(int(q), int(a), int(letters[i])) for i, q in enumerate(pol.node_q)
                     for a in np.flatnonzero(np.isfinite(pol.node_qr[i]))}
        assert tags <= node_tags
    assert lp.alphas.shape[0] <= pw.alphas.shape[0] + len(pw.node_q) * P.n_actions


def test_estimated_filter_is_reported_and_works() -> None:
    P, max_sat, best = reference("stay-go")
    res = learn(P, mode="sample-based", filter_model="estimated", prior=0.0, samples=100,
                precision=1e-4, rng=np.random.default_rng(0))
    assert res.filter_model == "estimated"
    assert res.policy.info["filter_model"] == "estimated"
    sat, rew = judge(P, res.policy)
    assert sat == pytest.approx(max_sat, abs=1e-3) and rew >= best - 0.01 * abs(best)


def test_bad_arguments_raise_clear_errors() -> None:
    P, _, _ = reference("stay-go")
    rng = np.random.default_rng(0)
    for kw in (dict(mode="magic"), dict(qp="one"), dict(prune="all"), dict(epsilon=2.0),
               dict(samples=0), dict(tau=-1.0), dict(filter_model="guess")):
        with pytest.raises(ModelError):
            learn(P, rng=rng, **kw)
    with pytest.raises(ModelError, match="rng"):
        learn(P, rng=0)  # type: ignore[arg-type]


def test_trivial_constraint_matches_pomdp_value(tiger: POMDP) -> None:
    """Formula true: the model-based learner delegates to PBVI and reproduces Tiger's 19.372;
    the sample-based learner's own Q_r (no q dependence) agrees on a finite-belief model."""
    P = product(tiger, translate("true"))
    res = learn(P, rng=np.random.default_rng(0), max_seconds=20, precision=1e-3)
    assert res.graph_value == pytest.approx(19.372, abs=2e-3)
    assert res.policy.unconstrained
    P2 = product(perfect_tiger(), translate("true"))
    E = enumerate_product(P2)
    best = best_reward_among_max_satisfying(E, np.ones(len(E.qs)))
    own = learn(P2, mode="sample-based", samples=200, precision=1e-6,
                rng=np.random.default_rng(0))
    _, rew = judge(P2, own.policy)
    assert rew == pytest.approx(best, rel=1e-6)


# -- property test: random fully observable models -----------------------------------------

FORMULAS = ["G F (P(goal) > 0.5)", "F G (P(goal) > 0.5)", "G (P(goal) < 0.5)",
            "G F (P(goal) > 0.5) & G F (P(goal) < 0.5)",
            "F G (P(goal) < 0.5) | G F (P(goal) > 0.5)"]


@st.composite
def random_models(draw: st.DrawFn) -> tuple[POMDP, str]:
    m = observed_model(draw, (2, 4), (1, 3), (1, 5), "random")
    return m, draw(st.sampled_from(FORMULAS))


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(random_models())
def test_random_fully_observable_models(case: tuple[POMDP, str]) -> None:
    model, formula = case
    P = product(model, translate(formula))
    E = enumerate_product(P)
    vp = max_buchi(E)
    best = best_reward_among_max_satisfying(E, vp)
    res = learn(P, rng=np.random.default_rng(0), max_seconds=20)
    assert res.converged
    sat, rew = judge(P, res.policy)
    assert abs(sat - vp[0]) <= 1e-3
    assert best - 0.01 * abs(best) <= rew <= best + 1e-6 * abs(best)
    assert res.graph_satisfaction == pytest.approx(vp[0], abs=1e-6)
