"""Issue 14: policies Storm can check.

The chain a policy induces on its explored belief graph (and the same chain unfolded over the
model's states) is written as DRN, loaded by Storm as it is, and ``P=? [ G F "acc" ]`` at its
``init`` state must equal iltl's exact bounds to 1e-9 -- in Storm's exact rational arithmetic
and in its sound floating-point engine, for learned policies, finite-state controllers and
hand-written policies, with the frontier rejecting (iltl's ``lower``) and accepting
(``upper``). A perturbed chain must move Storm's value by more than 1e-9, so the comparison
is not vacuous. Finite-state controllers are also written as JSON and read back.
"""

from __future__ import annotations

import dataclasses
import json
from collections import deque
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest
import scipy.sparse as sp

from automata.translator import translate
from toolkit.domains import exact_landmark_gridworld, tiger
from toolkit.errors import VerificationError
from toolkit.learner import learn
from toolkit.policy import FiniteStateController, PolicyError, as_controller
from toolkit.product import Product, product
from verification.exact import BeliefGraph, explore, graph_bounds, verify_exact
from verification.export import (
    ExportedChain,
    chain_labels,
    chain_to_drn,
    fsc_from_json,
    fsc_to_json,
    fsc_to_storm_json,
    induced_chain,
    state_chain,
    write_chain_drn,
    write_chains,
    write_fsc_json,
)
from verification.mdp import chain_buchi_probability

PAPER = "F G (P(hazard) < 0.1) | F G (P(goal) > 0.8)"
TIGER_F = 'F (P("tiger-left") > 0.97) & G (P("tiger-right") < 0.9)'
TIGER_U = '(P("tiger-left") < 0.96) U (P("tiger-right") > 0.8)'
TOL = 1e-9


@pytest.fixture(scope="module")
def storm():
    return pytest.importorskip("stormpy")


def _grid() -> Product:
    return product(exact_landmark_gridworld(absorbing=((1, 2), (3, 3)), slip=0.2),
                   translate(PAPER))


@pytest.fixture(scope="module")
def learned() -> dict[str, tuple[Product, object]]:
    """Policies the constrained learner returns, on two small domains (it converges in about
    two seconds: 33 and 19 iterations)."""
    out = {}
    for name, prod in (("grid", _grid()), ("tiger", product(tiger(), translate(TIGER_F)))):
        res = learn(prod, rng=np.random.default_rng(0), max_seconds=60)
        assert res.converged  # so the policy does not depend on the speed of the machine
        out[name] = (prod, res.policy)
    return out


def _verified(prod: Product, policy: object, **kw: object) -> tuple[BeliefGraph, float, float]:
    graphs: list[BeliefGraph] = []
    r = verify_exact(prod, policy, compare_max=False, on_graph=graphs.append, **kw)
    return graphs[0], r.lower, r.upper


def _storm_agrees(path: Path, reference: float, *, floats: bool = True) -> None:
    """Storm on the file as written: its exact rational and its sound float value."""
    from verification.storm import storm_check_drn

    exact = storm_check_drn(path, exact=True)
    assert exact.exact is not None
    assert abs(Fraction(exact.exact) - Fraction(reference)) <= TOL, (path, exact, reference)
    assert abs(exact.value - reference) <= TOL
    if floats:
        assert abs(storm_check_drn(path, exact=False).value - reference) <= TOL


# -- the acceptance test: learned policies --------------------------------------------------------


@pytest.mark.parametrize("kind", ["belief", "state"])
@pytest.mark.parametrize(("name", "budget"), [("grid", 300), ("grid", 100_000), ("tiger", 200),
                                              ("tiger", 100_000)])
def test_learned_policy_chain_checked_by_storm_equals_exact_verifier(
        storm, learned, tmp_path: Path, name: str, budget: int, kind: str) -> None:
    prod, policy = learned[name]
    g, lower, upper = _verified(prod, policy, max_nodes=budget)
    assert g.nondeterministic == (name == "grid")  # the verifier resolves the jumps
    assert g.complete == (budget == 100_000)
    paths = write_chains(g, tmp_path / f"{name}.drn", kind=kind, description="learned")
    assert len(paths) == (1 if g.complete else 2)
    _storm_agrees(paths[0], lower)
    _storm_agrees(paths[-1], upper)
    assert paths[-1].name == (f"{name}.drn" if g.complete else f"{name}.upper.drn")


def test_the_frontier_treatments_differ_where_the_bounds_do(storm, learned,
                                                           tmp_path: Path) -> None:
    from verification.storm import storm_check_drn

    g, lower, upper = _verified(*learned["grid"], max_nodes=300)
    assert upper - lower > 0.01
    low, up = write_chains(g, tmp_path / "g.drn")
    assert storm_check_drn(low).value == pytest.approx(lower, abs=TOL)
    assert storm_check_drn(up).value == pytest.approx(upper, abs=TOL)
    text = low.read_text()
    assert "frontier nodes are absorbing and rejecting" in text
    assert "// epsilon-moves: chosen by the verifier" in text


def _perturbed(chain: ExportedChain, amount: float = 0.01) -> ExportedChain:
    """``chain`` with ``amount`` of probability moved between two successors of different
    value, in the first such row reachable from the initial state."""
    values = chain.values()
    T = chain.transitions.tolil()
    seen, todo = {chain.initial}, deque([chain.initial])
    while todo:
        s = todo.popleft()
        succ = T.rows[s]
        if len(succ) >= 2:
            lo, hi = min(succ, key=lambda t: values[t]), max(succ, key=lambda t: values[t])
            if values[hi] - values[lo] > 1e-3:
                d = min(amount, T[s, lo])
                T[s, lo] -= d
                T[s, hi] += d
                return dataclasses.replace(chain, transitions=sp.csr_array(T))
        for t in succ:
            if t not in seen:
                seen.add(t)
                todo.append(t)
    raise AssertionError("no row to perturb")


@pytest.mark.parametrize("build", [induced_chain, state_chain])
def test_a_perturbed_chain_moves_storms_value(storm, learned, tmp_path: Path, build) -> None:
    """The negative check: one probability changed by 0.01 changes Storm's value by far more
    than 1e-9, and Storm then agrees with iltl's value of the perturbed chain instead."""
    from verification.storm import storm_check_drn

    g, lower, _ = _verified(*learned["grid"])
    chain = build(g, "reject")
    bad = _perturbed(chain)
    got = storm_check_drn(write_chain_drn(bad, tmp_path / "bad.drn"))
    assert abs(got.value - lower) > 1e-6
    assert abs(got.value - bad.value()) <= TOL
    # The same file with the "acc" label dropped from one state where that matters.
    labels = chain_labels(chain)
    text = chain_to_drn(chain)
    acc_state, changed = _acc_that_matters(chain)
    old = f"state {acc_state} " + " ".join(labels[acc_state])
    new = f"state {acc_state} " + " ".join(x for x in labels[acc_state] if x != "acc")
    assert text.count(old + "\n") == 1
    (tmp_path / "nolabel.drn").write_text(text.replace(old + "\n", new + "\n"))
    got = storm_check_drn(tmp_path / "nolabel.drn")
    assert abs(got.value - lower) > 1e-6 and abs(got.value - changed) <= TOL


def _acc_that_matters(chain: ExportedChain) -> tuple[int, float]:
    """An accepting state whose label alone moves the value, and the value without it."""
    base = chain.value()
    for k in np.flatnonzero(chain.accepting)[:200].tolist():
        acc = chain.accepting.copy()
        acc[k] = False
        v = float(chain_buchi_probability(chain.transitions, acc)[chain.initial])
        if abs(v - base) > 1e-3:
            return k, v
    raise AssertionError("no accepting state matters")


# -- finite-state controllers and hand-written policies ------------------------------------------


def _tiger_fsc() -> FiniteStateController:
    """Listen; open the door away from two "left" readings in a row, from one "right"."""
    return FiniteStateController((0, 0, 0, 2, 1), ((1, 2), (3, 0), (0, 4), (0, 0), (0, 0)))


def _grid_fsc(prod: Product) -> FiniteStateController:
    """Node 0 starts; node 1 + o remembers the last observation o (the cell) and goes north,
    then east along the top row."""
    m = prod.model

    def act(cell: int) -> int:
        x, y = cell % 4, cell // 4
        return 0 if y < 3 else (2 if x < 3 else 4)

    return FiniteStateController(
        (0, *(act(o) for o in range(m.n_observations))),
        tuple(tuple(1 + o for o in range(m.n_observations)) for _ in range(m.n_observations + 1)))


@pytest.mark.parametrize("kind", ["belief", "state"])
@pytest.mark.parametrize("case", ["tiger", "grid"])
def test_fsc_chain_checked_by_storm_equals_exact_verifier(storm, tmp_path: Path, case: str,
                                                         kind: str) -> None:
    if case == "tiger":
        prod = product(tiger(), translate(TIGER_U))
        fsc, expected = _tiger_fsc(), 0.5730659025787965
    else:
        prod = _grid()
        fsc, expected = _grid_fsc(prod), 0.7244979080668279  # north_then_east's value
    g, lower, upper = _verified(prod, fsc)
    assert g.complete and lower == upper == pytest.approx(expected, abs=1e-12)
    (path,) = write_chains(g, tmp_path / f"{case}.drn", kind=kind, description="fsc")
    _storm_agrees(path, lower)
    # The controller's node is a label of every state: m<k> for memory k.
    labels = chain_labels(state_chain(g) if kind == "state" else induced_chain(g))
    assert sum("m0" in labs for labs in labels) >= 1


@pytest.mark.parametrize("budget", [6, 20, 1000])
def test_hand_written_policy_on_tiger_equals_storm(storm, tmp_path: Path, budget: int) -> None:
    """Always listen, ``F (P(tiger-left) > 0.9)``: [0.5, 1], [0.5155709343, 1], exact."""
    prod = product(tiger(), translate('F (P("tiger-left") > 0.9)'))
    g = explore(prod, as_controller(lambda b: 0, prod), max_nodes=budget)
    b = graph_bounds(g)
    for kind in ("belief", "state"):
        paths = write_chains(g, tmp_path / f"t{kind}.drn", kind=kind)
        _storm_agrees(paths[0], b.lower)
        _storm_agrees(paths[-1], b.upper)


def test_chain_without_accepting_states_gets_an_unreachable_one(storm, tmp_path: Path) -> None:
    from verification.storm import storm_check_drn

    prod = product(tiger(), translate("false"))
    g = explore(prod, as_controller(lambda b: 0, prod))
    chain = state_chain(g)
    assert not chain.accepting.any()
    text = chain_to_drn(chain)
    assert f"state {chain.n_states} acc unreachable" in text
    got = storm_check_drn(write_chain_drn(chain, tmp_path / "f.drn"))
    assert got.value == 0.0 and got.states == chain.n_states + 1


# -- the chains themselves, without Storm ---------------------------------------------------------


def _state_lines(text: str) -> list[list[str]]:
    return [line.split()[2:] for line in text.splitlines() if line.startswith("state ")]


def test_labels_say_what_each_node_is(learned) -> None:
    prod, policy = learned["tiger"]
    g, _, _ = _verified(prod, policy, max_nodes=200)
    chain = induced_chain(g, "reject")
    rows = _state_lines(chain_to_drn(chain))
    assert len(rows) == g.n_nodes
    assert [i for i, labs in enumerate(rows) if "init" in labs] == [0]
    n_aps = len(prod.ldba.aps)
    for i, labs in enumerate(rows):
        q = int(g.automaton_states[i])
        assert ("frontier" in labs) == bool(g.frontier[i])
        assert ("acc" in labs) == bool(chain.accepting[i])
        if q >= 0:
            assert f"q{q}" in labs
            letter = int(prod.letters(g.belief(i)[None, :])[0])
            assert {x for x in labs if x.startswith("ap")} == {
                f"ap{k}" for k in range(n_aps) if letter >> k & 1}
        else:
            assert ("decided_reject" if q == -1 else "decided_accept") in labs
    text = chain_to_drn(chain)
    assert f"// ap0 = {prod.ldba.aps[0]}" in text
    assert text.index("// written by iltl") < text.index("@type: DTMC")


def test_state_chain_uses_the_models_probabilities(learned) -> None:
    prod, policy = learned["tiger"]
    g, _, _ = _verified(prod, policy, max_nodes=200)
    chain = state_chain(g)
    T = chain.transitions
    np.testing.assert_allclose(T.sum(axis=1), 1.0, rtol=0, atol=1e-12)
    assert chain.node[0] == -1 and chain.model_state[0] == -1
    start = T[[0]].toarray().ravel()
    np.testing.assert_allclose(start[start > 0], prod.model.p0[prod.model.p0 > 0])
    # A pair (s, i) of an expanded node goes to (s', j) with T[a](s, s') Z[a](s', o).
    k = int(np.flatnonzero((chain.node == 0) & (chain.model_state >= 0))[0])
    s, c = int(chain.model_state[k]), int(chain.node_choice[0])
    a = int(g.choice_actions[c])
    row = T[[k]].toarray().ravel()
    for t in np.flatnonzero(row):
        s2, j = int(chain.model_state[t]), int(chain.node[t])
        edges = (g.src == 0) & (g.choice == c) & (g.dst == j)
        want = sum(float(prod.model.T[a][s, s2] * prod.model.Z[a][s2, o])
                   for o in g.observation[edges])
        assert row[t] == pytest.approx(want, rel=1e-12)


def test_state_chain_refuses_a_graph_the_model_leaves() -> None:
    prod = product(tiger(), translate(TIGER_U))
    g = explore(prod, as_controller(_tiger_fsc(), prod))
    obs = g.observation.copy()
    obs[obs == 1] = 0  # every "tiger-right" edge now claims "tiger-left"
    with pytest.raises(VerificationError, match="no edge for observation 'tiger-right'"):
        state_chain(dataclasses.replace(g, observation=obs))


def test_bad_arguments() -> None:
    prod = product(tiger(), translate(TIGER_U))
    g = explore(prod, as_controller(_tiger_fsc(), prod))
    with pytest.raises(VerificationError, match="frontier"):
        induced_chain(g, "maybe")  # type: ignore[arg-type]
    with pytest.raises(VerificationError, match="kind"):
        write_chains(g, "x.drn", kind="pairs")  # type: ignore[arg-type]


def test_tiny_graphs(tmp_path: Path) -> None:
    """A graph of one frontier node, and graphs decided at the root."""
    prod = product(tiger(), translate('F (P("tiger-left") > 0.9)'))
    g = explore(prod, as_controller(lambda b: 0, prod), max_nodes=1)
    for build in (induced_chain, state_chain):
        assert build(g, "reject").value() == 0.0
        assert build(g, "accept").value() == 1.0
    assert len(write_chains(g, tmp_path / "one.drn", kind="state")) == 2
    for formula, value in (("true", 1.0), ("false", 0.0)):
        p = product(tiger(), translate(formula))
        gg = explore(p, as_controller(lambda b: 0, p))
        assert state_chain(gg).value() == induced_chain(gg).value() == value


# -- finite-state controllers as JSON -------------------------------------------------------------


def _moore(fsc: FiniteStateController, obs: list[int]) -> list[int]:
    n, out = fsc.initial, [fsc.actions[fsc.initial]]
    for o in obs:
        n = fsc.transitions[n][o]
        out.append(fsc.actions[n])
    return out


def _mealy_paynt(d: dict, obs: list[int]) -> list[int]:
    init = d["num_observations"] - 1
    n, out = d["initial"], []
    for z in [init, *obs]:
        out.append(d["action_function"][n][z])
        n = d["update_function"][n][z]
    return out


def _mealy_storm(d: dict, obs: list[int]) -> list[int]:
    table = {(nd["id"], tr["observation"]["id"]): tr for nd in d["nodes"]
             for tr in nd["transitions"]}
    init = max(z for _, z in table)
    n, out = d["initial-node"], []
    for z in [init, *obs]:
        tr = table[(n, z)]
        (a,) = tr["actions"]
        assert a["probability"] == 1.0
        out.append(a["id"])
        n = tr["successor"]
    return out


@pytest.mark.parametrize("case", ["tiger", "grid"])
def test_fsc_json_layouts_play_the_same_actions(tmp_path: Path, case: str) -> None:
    prod = product(tiger(), translate(TIGER_U)) if case == "tiger" else _grid()
    fsc = _tiger_fsc() if case == "tiger" else _grid_fsc(prod)
    model = prod.model
    d = fsc_to_json(fsc, model)
    s = fsc_to_storm_json(fsc, model)
    assert d["action_labels"] == list(model.actions)
    assert d["observation_labels"][:-1] == list(model.observations)
    assert d["num_nodes"] == len(fsc.actions) == len(s["nodes"])
    rng = np.random.default_rng(0)
    for _ in range(50):
        obs = rng.integers(0, model.n_observations, size=int(rng.integers(0, 12))).tolist()
        assert _moore(fsc, obs) == _mealy_paynt(d, obs) == _mealy_storm(s, obs)
    back = fsc_from_json(json.loads(write_fsc_json(fsc, model, tmp_path / "c.json").read_text()),
                         model)
    assert (back.actions, back.transitions, back.initial) == (fsc.actions, fsc.transitions,
                                                              fsc.initial)
    assert json.loads(write_fsc_json(fsc, model, tmp_path / "s.json", layout="storm")
                      .read_text()) == s


def test_fsc_json_is_what_iltl_verify_reads(tmp_path: Path) -> None:
    from toolkit.cli import load_policy

    prod = product(tiger(), translate(TIGER_U))
    fsc = _tiger_fsc()
    path = write_fsc_json(fsc, prod.model, tmp_path / "tiger-fsc.json")
    read = load_policy(str(path), prod)
    assert isinstance(read, FiniteStateController)
    assert (read.actions, read.transitions, read.initial) == (fsc.actions, fsc.transitions,
                                                              fsc.initial)
    assert verify_exact(prod, read, compare_max=False).value == \
        verify_exact(prod, fsc, compare_max=False).value


def test_fsc_json_errors() -> None:
    model = tiger()
    with pytest.raises(PolicyError):
        fsc_from_json({"nodes": [{"action": "listen", "next": {"tiger-left": 0}}]}, model)
    with pytest.raises(PolicyError):
        fsc_from_json({"nodes": [{"action": "listen", "next": {"tiger-left": 0,
                                                               "tiger-right": 5}}]}, model)
    with pytest.raises(PolicyError):
        fsc_to_json(FiniteStateController((7,), ((0, 0),)), model)
    with pytest.raises(VerificationError, match="layout"):
        write_fsc_json(_tiger_fsc(), model, "x.json", layout="paynt")  # type: ignore[arg-type]
