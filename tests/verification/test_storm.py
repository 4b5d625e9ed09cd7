"""Storm as an oracle: the exact analysis equals Storm's P=? / Pmax=? [ G F "acc" ] to 1e-9.

Storm tests skip cleanly when stormpy is not installed (its wheels are Linux-only).
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from automata.translator import translate
from tests.conftest import random_model
from tests.verification.test_mdp import chains, mdps
from toolkit.domains import exact_landmark_gridworld, tag, tiger
from toolkit.policy import BeliefPolicy, as_controller
from toolkit.product import product
from verification.exact import explore, explore_all_actions, graph_bounds
from verification.mdp import FiniteMDP, chain_buchi_probability, max_buchi
from verification.storm import StormError, storm_available, storm_buchi, to_drn, write_drn

SETTINGS = settings(max_examples=25, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow,
                                           HealthCheck.function_scoped_fixture])
PAPER = "F G (P(hazard) < 0.1) | F G (P(goal) > 0.8)"


@pytest.fixture(scope="module")
def storm():
    return pytest.importorskip("stormpy")


def _parse_drn(text: str) -> tuple[np.ndarray, list[int], list[bool], list[bool]]:
    """A small DRN reader for the format test: dense matrix, row_start, init, acc."""
    rows: list[dict[int, float]] = []
    row_start = [0]
    init: list[bool] = []
    acc: list[bool] = []
    body = text.split("@model\n", 1)[1]
    n = int(text.split("@nr_states\n", 1)[1].split("\n", 1)[0])
    for line in body.splitlines():
        if line.startswith("state "):
            parts = line.split()
            if len(init):
                row_start.append(len(rows))
            init.append("init" in parts[2:])
            acc.append("acc" in parts[2:])
        elif line.startswith("\taction"):
            rows.append({})
        elif line.startswith("\t\t"):
            t, p = line.strip().split(" : ")
            rows[-1][int(t)] = float(p)
    row_start.append(len(rows))
    M = np.zeros((len(rows), n))
    for i, r in enumerate(rows):
        for t, p in r.items():
            M[i, t] = p
    return M, row_start, init, acc


@SETTINGS
@given(mdps(max_n=6))
def test_drn_text_round_trips_exactly(mdp: FiniteMDP) -> None:
    M, row_start, init, acc = _parse_drn(to_drn(mdp, initial=0))
    assert np.array_equal(M, mdp.transitions.toarray())  # repr(float) reads back exactly
    assert row_start == mdp.row_start.tolist()
    assert init == [True] + [False] * (mdp.n_states - 1)
    assert acc == mdp.accepting.tolist()
    assert ("@type: DTMC" in to_drn(mdp)) == (mdp.n_choices == mdp.n_states)


def test_write_drn_and_missing_stormpy(tmp_path, monkeypatch) -> None:
    mdp = FiniteMDP.from_chain(np.eye(2), [True, False])
    write_drn(mdp, tmp_path / "m.drn")
    assert (tmp_path / "m.drn").read_text() == to_drn(mdp)
    import builtins

    real = builtins.__import__

    def no_storm(name, *a, **k):
        if name == "stormpy":
            raise ImportError("no stormpy")
        return real(name, *a, **k)

    monkeypatch.setattr(builtins, "__import__", no_storm)
    assert not storm_available()
    with pytest.raises(StormError, match="stormpy is not installed"):
        storm_buchi(mdp)


# -- finite chains and MDPs -----------------------------------------------------------------------


@SETTINGS
@given(chains(max_n=12))
def test_chain_buchi_equals_storm(storm, chain: tuple[np.ndarray, np.ndarray]) -> None:
    P, acc = chain
    ours = chain_buchi_probability(sp.csr_array(P), acc)
    theirs = storm_buchi(FiniteMDP.from_chain(P, acc))
    np.testing.assert_allclose(ours, theirs, rtol=0, atol=1e-9)


@SETTINGS
@given(mdps(max_n=10, max_choices=3))
def test_max_buchi_equals_storm(storm, mdp: FiniteMDP) -> None:
    ours, _ = max_buchi(mdp)
    np.testing.assert_allclose(ours, storm_buchi(mdp), rtol=0, atol=1e-9)


def test_sound_float_environment_agrees(storm) -> None:
    rng = np.random.default_rng(3)
    P = rng.random((30, 30)) * (rng.random((30, 30)) < 0.1) + np.eye(30) * 0.01
    P /= P.sum(axis=1, keepdims=True)
    acc = rng.random(30) < 0.2
    ours = chain_buchi_probability(P, acc)
    np.testing.assert_allclose(ours, storm_buchi(FiniteMDP.from_chain(P, acc), exact=False),
                               rtol=0, atol=1e-9)


# -- explored belief graphs -----------------------------------------------------------------------


def _compare_graph(graph) -> None:
    """Both bounds against Storm: exact rationals for small graphs, Storm's sound float
    environment (precision 1e-12) for large ones, where rational LTL checking is slow."""
    b = graph_bounds(graph)
    exact = graph.n_nodes <= 300
    lo = storm_buchi(graph, frontier="reject", exact=exact)[0]
    hi = lo if graph.complete else storm_buchi(graph, frontier="accept", exact=exact)[0]
    assert abs(b.lower - lo) <= 1e-9 and abs(b.upper - hi) <= 1e-9


def _north_then_east(b: np.ndarray) -> int:
    s = int(np.argmax(b))
    x, y = s % 4, s // 4
    return 0 if y < 3 else (2 if x < 3 else 4)


@pytest.mark.parametrize("epsilon", ["optimal", "first"])
@pytest.mark.parametrize("absorbing", [((1, 2), (3, 3)), ()])
def test_gridworld_paper_formula_equals_storm(storm, epsilon: str, absorbing) -> None:
    model = exact_landmark_gridworld(absorbing=absorbing, slip=0.2)
    prod = product(model, translate(PAPER))
    g = explore(prod, as_controller(_north_then_east, prod, epsilon=epsilon))
    assert g.complete and g.nondeterministic == (epsilon == "optimal")
    _compare_graph(g)
    _compare_graph(explore_all_actions(prod))


@pytest.mark.parametrize(
    ("formula", "budget"),
    [('G F (P("tiger-left") > 0.9)', 5000), ('F (P("tiger-left") > 0.9)', 60),
     ('G F (P("tiger-left") > 0.9)', 200)],
)
def test_tiger_always_listen_equals_storm(storm, formula: str, budget: int) -> None:
    prod = product(tiger(), translate(formula))
    _compare_graph(explore(prod, as_controller(lambda b: 0, prod), max_nodes=budget))


def test_tag_partial_exploration_equals_storm(storm) -> None:
    prod = product(tag(), translate("G F (P(tagged) > 0.5) | F G (P(tagged) < 0.01)"))
    pol = BeliefPolicy(lambda b: 4 if b.max() > 0.3 else 0)
    g = explore(prod, as_controller(pol, prod), max_nodes=1500)
    assert not g.complete
    _compare_graph(g)


FORMULAS = ["G F (P(0) > 0.5)", "F G (P(1) < 0.3)", "G (P(0) < 0.9) & F (P(2) > 0.4)",
            "F G (P(0) > 0.6) | G F (P(1) > 0.2)", "(P(1) > 0.2) U G (P(0) < 0.5)"]


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                  HealthCheck.function_scoped_fixture])
@given(st.integers(0, 2**32 - 1), st.sampled_from(FORMULAS), st.sampled_from(["optimal",
                                                                             "first"]))
def test_random_models_and_policies_equal_storm(storm, seed: int, formula: str,
                                                epsilon: str) -> None:
    """Whole pipeline on generated POMDPs: a random belief-threshold policy, exploration with a
    small budget (frontier on both sides), Storm on the explored chain or MDP."""
    rng = np.random.default_rng(seed)
    model = random_model(rng, 3, 2, 2, zeros=0.5)
    w = rng.normal(size=3)
    prod = product(model, translate(formula))
    g = explore(prod, as_controller(lambda b: int(b @ w > 0), prod, epsilon=epsilon),
                max_nodes=int(rng.integers(5, 200)))
    _compare_graph(g)
