"""Issue 10: the satisfaction bounds reported for a learned policy contain Storm's value.

Random small POMDPs whose belief MDP is finite (the state is observed after the first step; the
initial belief may be a mixture). For the policy the learner returns (model-based and
sample-based), and for random belief-threshold policies under the epsilon rules, the induced
product is explored here independently of ``verification.exact``:
nodes ``(belief, LDBA state, controller memory)``, the controller's actions, the verifier's
epsilon-moves as nondeterminism. Storm (exact rational arithmetic) computes
``Pmax=? [G F "acc"]`` on it, and the bounds :func:`verification.report.verify_policy` reports
(or :func:`verification.exact.verify_exact`) must contain that value.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
import scipy.sparse as sp
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from model_strategies import observed_model

from automata.translator import translate
from toolkit.learner import learn
from toolkit.model import POMDP
from toolkit.policy import as_controller
from toolkit.product import SINK, Product, product
from verification.exact import verify_exact
from verification.mdp import FiniteMDP
from verification.report import verify_policy
from verification.storm import storm_available, storm_buchi

pytestmark = pytest.mark.skipif(not storm_available(), reason="stormpy is not installed")

FORMULAS = ["G F (P(goal) > 0.5)", "F G (P(goal) > 0.5)", "F (P(goal) > 0.6)",
            "G (P(goal) < 0.5) | F G (P(goal) > 0.5)", "(P(goal) < 0.5) U (P(goal) > 0.5)",
            "G F (P(goal) > 0.5) & G F (P(goal) < 0.5)"]


def induced_mdp(P: Product, controller: Any, max_nodes: int = 50_000) -> FiniteMDP:
    """The product the controller induces, explored by plain breadth-first search."""
    model = P.model
    A = model.n_actions
    ids: dict[tuple[Any, ...], int] = {}
    nodes: list[tuple[np.ndarray, int, Any]] = []
    rows: list[dict[int, float]] = []
    row_start = [0]

    def node(b: np.ndarray, q: int, m: Any) -> int:
        key = ((np.round(b, 12) + 0.0).tobytes(), int(q), m)
        if key not in ids:
            ids[key] = len(nodes)
            nodes.append((b, int(q), m))
        return ids[key]

    node(np.asarray(model.p0, float), P.initial_state, controller.memory0)
    i = 0
    while i < len(nodes):
        assert len(nodes) <= max_nodes, "the induced product is not small"
        b, q, m = nodes[i]
        choices: list[dict[int, float]] = []
        if q == SINK:
            choices.append({i: 1.0})
        elif (a := controller.act(b, q, m)) >= A:  # the policy's own epsilon-move: q only
            target = P.ldba.epsilon_edges[a - A][1]
            choices.append({node(b, target, controller.next_memory(m, a, -1)): 1.0})
        else:
            step = P.ldba.step(q, int(P.letters(b[None, :])[0]))
            q2 = SINK if step is None else int(step)
            succ: dict[int, float] = {}
            Ta = model.T[a]
            pred = np.asarray(b @ (Ta.toarray() if sp.issparse(Ta) else np.asarray(Ta)))
            for o in range(model.n_observations):
                joint = pred * np.asarray(model.Z[a])[:, o]
                p = float(joint.sum())
                if p > 0:
                    j = node(joint / p, q2, controller.next_memory(m, a, o))
                    succ[j] = succ.get(j, 0.0) + p
            choices.append(succ)
            # the verifier's epsilon-moves, where the controller leaves them to it: q only
            for k, (source, target) in enumerate(P.ldba.epsilon_edges):
                if source == q and controller.epsilon_by_verifier:
                    choices.append({node(b, target, controller.next_memory(m, A + k, -1)): 1.0})
        for c in choices:
            rows.append(c)
        row_start.append(row_start[-1] + len(choices))
        i += 1
    data, r, c = [], [], []
    for k, row in enumerate(rows):
        for j, p in row.items():
            r.append(k)
            c.append(j)
            data.append(p)
    T = sp.csr_array((data, (r, c)), shape=(len(rows), len(nodes)))
    acc = np.array([q >= 0 and bool(P.is_accepting(q)) for _, q, _ in nodes])
    return FiniteMDP(T, np.asarray(row_start), acc, np.zeros(len(rows), dtype=np.int64))


@st.composite
def observed_models(draw: st.DrawFn) -> tuple[POMDP, str]:
    m = observed_model(draw, (2, 3), (1, 2), (0, 4), "observed", mixed_start=True)
    return m, draw(st.sampled_from(FORMULAS))


def _check(case: tuple[POMDP, str], mode: str) -> None:
    model, formula = case
    P = product(model, translate(formula))
    res = learn(P, mode=mode, rng=np.random.default_rng(0), max_seconds=4, samples=20)
    ctrl = res.policy.controller()
    storm = float(storm_buchi(induced_mdp(P, ctrl))[0])
    rep = verify_policy(P, res.policy, rng=np.random.default_rng(1), max_seconds=10, runs=0,
                        learned=res)
    assert rep.lower - 1e-9 <= storm <= rep.upper + 1e-9, (rep.lower, storm, rep.upper)
    assert rep.exact.converged  # finite belief MDP: the exploration completes


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(observed_models())
def test_model_based_learner_bounds_contain_storms_value(case: tuple[POMDP, str]) -> None:
    _check(case, "model-based")


@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(observed_models())
def test_sample_based_learner_bounds_contain_storms_value(case: tuple[POMDP, str]) -> None:
    _check(case, "sample-based")


@settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(observed_models(), st.integers(0, 2**32 - 1), st.sampled_from(["optimal", "first",
                                                                       "never"]))
def test_exact_verifier_bounds_contain_storms_value(case: tuple[POMDP, str], seed: int,
                                                    epsilon: str) -> None:
    """Random belief-threshold policies: the exact verifier against the independent product."""
    model, formula = case
    P = product(model, translate(formula))
    rng = np.random.default_rng(seed)
    w = rng.normal(size=(model.n_actions, model.n_states))

    def policy(b: np.ndarray) -> int:
        return int(np.argmax(w @ b))

    ctrl = as_controller(policy, P, epsilon=epsilon)
    storm = float(storm_buchi(induced_mdp(P, ctrl))[0])
    v = verify_exact(P, policy, epsilon=epsilon, compare_max=False,
                     max_nodes=int(rng.integers(2, 60)))
    assert v.lower - 1e-9 <= storm <= v.upper + 1e-9, (v.lower, storm, v.upper)
