"""verification.montecarlo: coverage against a closed-form value, the horizon rule, exact sinks,
parallel runs (process pool, Dask LocalCluster), SPRT and bad input."""

from __future__ import annotations

import importlib.util
import io
import itertools
import pickle
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from automata.ldba import LDBA
from automata.translator import translate
from toolkit.domains import exact_landmark_gridworld
from toolkit.errors import IltlError, ModelError
from toolkit.model import POMDP
from toolkit.policy import AlphaVectorPolicy, BeliefPolicy, FiniteStateController
from toolkit.product import product
from verification.exact import verify_exact
from verification.montecarlo import (
    MonteCarloError,
    automaton_tables,
    sprt,
    verify_montecarlo,
)
from verification.result import VerificationResult
from verification.stats import clopper_pearson, okamoto_sample_size, wilson

UNTIL = "(P(hazard) < 0.1) U (P(goal) > 0.8)"
PAPER = "F G (P(hazard) < 0.1) | F G (P(goal) > 0.8)"
W = 4


def _grid(**kw) -> POMDP:
    return exact_landmark_gridworld(slip=0.3, hazard=((1, 2), (2, 1)), **kw)


def _north_then_east(model: POMDP) -> BeliefPolicy:
    north, east = model.action_index("north"), model.action_index("east")

    def batch(B: np.ndarray) -> np.ndarray:
        c = np.argmax(B, axis=1)  # beliefs are point masses in this model
        return np.where(c // W < 3, north, east)

    return BeliefPolicy(lambda b: int(batch(b[None, :])[0]), batch, "north then east")


def _chain(model: POMDP) -> np.ndarray:
    """The state chain under the policy (beliefs are point masses: belief chain = state chain)."""
    T = model.T_dense()
    pol = _north_then_east(model)
    return np.array([T[pol.fn(np.eye(model.n_states)[s])][s] for s in range(model.n_states)])


def _until_value(model: POMDP, horizon: int) -> tuple[float, float]:
    """Closed form of P(not hazard U goal) from p0 by a linear solve on the state chain, and the
    probability that a run is still undecided (neither goal nor hazard) after ``horizon`` steps."""
    P = _chain(model)
    S = model.n_states
    goal = np.isin(np.arange(S), model.regions["goal"])
    haz = np.isin(np.arange(S), model.regions["hazard"])
    tr = ~goal & ~haz
    v = np.zeros(S)
    v[goal] = 1.0
    v[tr] = np.linalg.solve(np.eye(tr.sum()) - P[tr][:, tr], P[tr][:, goal].sum(axis=1))
    left = model.p0[tr] @ np.linalg.matrix_power(P[tr][:, tr], horizon)
    return float(model.p0 @ v), float(left.sum())


def test_monte_carlo_99_interval_covers_the_exact_value_in_98_of_100_repetitions() -> None:
    model = _grid()
    prod = product(model, translate(UNTIL))
    exact, undecided = _until_value(model, 60)
    assert 0.3 < exact < 0.8 and undecided < 1e-12  # the horizon cannot matter
    pol = _north_then_east(model)
    covered = 0
    values = []
    for rep in range(100):
        r = verify_montecarlo(prod, pol, runs=1000, confidence=0.99, horizon=60,
                              rng=np.random.default_rng([2024, rep]), progress=False)
        assert r.details["judged_by_horizon"] == 0
        covered += r.lower <= exact <= r.upper
        values.append(r.value)
    assert covered >= 98
    # Sharper: the mean of the 100 000 runs is within 4 standard errors of the exact value.
    assert abs(np.mean(values) - exact) < 4 * np.sqrt(exact * (1 - exact) / 100_000)


def test_result_object_fields() -> None:
    model = _grid()
    prod = product(model, translate(UNTIL))
    exact, _ = _until_value(model, 60)
    r = verify_montecarlo(prod, _north_then_east(model), runs=3000, horizon=60, window=10,
                          interval="wilson", rng=np.random.default_rng(5), progress=False)
    assert r.method == "montecarlo" and r.runs == 3000 and r.confidence == 0.99
    assert r.lower <= r.value <= r.upper and r.lower <= exact <= r.upper
    d = r.details
    assert d["accepted_exactly"] + d["rejected_exactly"] == 3000
    assert r.value == r.estimate == d["accepted_exactly"] / 3000
    # every run decided: the sound interval is Clopper-Pearson on the accepted runs, and the
    # estimate's interval is the one asked for (Wilson)
    assert (r.lower, r.upper) == clopper_pearson(d["accepted_exactly"], 3000, 0.99)
    assert r.estimate_interval == wilson(d["accepted_exactly"], 3000, 0.99)
    assert r.undecided == 0 and "every run decided exactly" in str(r).splitlines()[0]
    assert d["belief_steps"] > 3000
    p = r.parameters
    assert (p["horizon"], p["window"], p["interval"], p["seed"]) == (60, 10, "wilson", 5)
    assert p["sound_interval"] == "clopper-pearson"
    assert any("decided exactly" in n for n in r.notes)
    assert '"method": "montecarlo"' in r.to_json()


def test_sample_size_from_precision() -> None:
    model = _grid()
    prod = product(model, translate(UNTIL))
    r = verify_montecarlo(prod, _north_then_east(model), precision=0.05, confidence=0.9,
                          horizon=60, rng=np.random.default_rng(1), progress=False)
    assert r.runs == okamoto_sample_size(0.05, 0.9) == 600
    assert r.parameters["runs_from"] == "okamoto"


def test_result_depends_on_seed_and_batch_not_on_workers() -> None:
    model = _grid()
    prod = product(model, translate(UNTIL))
    pol = _north_then_east(model)

    def run(**kw):
        return verify_montecarlo(prod, pol, runs=1500, batch=400, horizon=60,
                                 rng=np.random.default_rng(77), progress=False, **kw)

    one = run()
    two = run(workers=2)
    with ThreadPoolExecutor(3) as ex:
        three = run(executor=ex)
    assert one.value == two.value == three.value and one.details["chunks"] == 4
    assert two.parameters["executor"] == "ProcessPoolExecutor"
    other = verify_montecarlo(prod, pol, runs=1500, batch=400, horizon=60,
                              rng=np.random.default_rng(78), progress=False)
    assert other.value != one.value  # (a different seed gives a different sample)


def test_dask_local_cluster() -> None:
    if importlib.util.find_spec("distributed") is None:
        pytest.skip("dask.distributed is not installed")
    from distributed import Client, LocalCluster

    model = _grid()
    prod = product(model, translate(UNTIL))
    pol = _north_then_east(model)  # holds lambdas: sent with cloudpickle
    ref = verify_montecarlo(prod, pol, runs=1200, batch=300, horizon=60,
                            rng=np.random.default_rng(9), progress=False)
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=None) as cluster, Client(cluster) as client:
        r = verify_montecarlo(prod, pol, runs=1200, batch=300, horizon=60, executor=client,
                              rng=np.random.default_rng(9), progress=False)
    assert r.value == ref.value and r.parameters["executor"] == "Client"


# -- the horizon rule and the exact sinks, on words known in closed form -----------------------


def _two_states(stay: bool, absorbing: bool = False) -> POMDP:
    """One observation: under action ``go`` the belief is a point mass that swaps a <-> b each
    step (or stays at a with ``stay``), so the belief word is a, b, a, b, ... (or a, a, ...).
    A second action ``swap`` (never played here) keeps ``a`` from being absorbing, so that the
    runs are left to the horizon rule; ``absorbing=True`` (with ``stay``) leaves it out."""
    T = np.eye(2) if stay else np.array([[0.0, 1.0], [1.0, 0.0]])
    Ts = [T] if absorbing else [T, np.array([[0.0, 1.0], [1.0, 0.0]])]
    A = len(Ts)
    return POMDP.create(["a", "b"], ["go", "swap"][:A], ["o"], Ts, np.ones((A, 2, 1)),
                        np.zeros((A, 2)), 0.9, [1.0, 0.0])


@pytest.mark.parametrize(
    ("formula", "stay", "code"),
    [
        # code: 1 accepted exactly, 0 rejected exactly, 3 accepted / 2 rejected by the horizon
        ("F (P(b) > 0.5)", False, 1),
        ("G (P(a) > 0.5)", False, 0),
        ("G (P(a) > 0.5)", True, 3),
        ("F G (P(a) > 0.5)", True, 3),
        ("F G (P(a) > 0.5)", False, 2),  # p holds every other step: a naive rule would accept
        ("G F (P(b) > 0.5)", False, 3),
        ("G F (P(b) > 0.5)", True, 2),
        ("F G (P(a) > 0.5) | G F (P(b) > 0.5)", False, 3),
        ("X X (P(a) > 0.5) & X (P(b) > 0.5)", False, 1),
        ("X X (P(b) > 0.5)", False, 0),
    ],
)
@pytest.mark.parametrize("epsilon", ["optimal", "first"])
def test_decisions_on_deterministic_words(formula: str, stay: bool, code: int,
                                          epsilon: str) -> None:
    model = _two_states(stay)
    ldba = translate(formula)
    prod = product(model, ldba)
    loop = [int(x) for x in prod.letters(np.eye(2)[[0]] if stay else np.eye(2))]
    assert ldba.accepts([], loop) == bool(code & 1)  # the expected codes match the semantics
    r = verify_montecarlo(prod, lambda b: 0, runs=5, horizon=40, window=10, epsilon=epsilon,
                          rng=np.random.default_rng(0), progress=False)
    names = {1: "accepted_exactly", 0: "rejected_exactly", 3: "accepted_by_horizon",
             2: "rejected_by_horizon"}
    truth = float(code & 1)
    if epsilon == "optimal":
        assert r.details[names[code]] == 5, r.details
    elif "|" not in formula:
        # One tracked run, jumping at the first chance: same verdict (possibly decided earlier).
        assert r.value == code & 1, r.details
    else:  # the first jump goes to the F G branch, whose p fails every other step
        assert r.details["rejected_exactly"] == 5, r.details
        truth = 0.0
    # the sound interval holds the truth whatever the horizon rule says
    assert r.lower <= truth <= r.upper


@pytest.mark.parametrize(
    ("formula", "accepted"),
    [
        ("G (P(a) > 0.5)", True),
        ("F G (P(a) > 0.5)", True),
        ("G F (P(b) > 0.5)", False),
        ("F G (P(b) > 0.5) | G F (P(a) > 0.5)", True),
        ("X X (P(b) > 0.5)", False),
    ],
)
@pytest.mark.parametrize("epsilon", ["optimal", "first", "never"])
def test_an_absorbing_belief_decides_the_run(formula: str, accepted: bool,
                                             epsilon: str) -> None:
    """The point mass on a state that no action leaves: the word a, a, a, ... is decided on
    the automaton at once (or once the policy's jump is taken), not by the horizon rule."""
    model = _two_states(True, absorbing=True)
    ldba = translate(formula)
    prod = product(model, ldba)
    truth = ldba.accepts([], [int(prod.letters(np.eye(2)[[0]])[0])])
    r = verify_montecarlo(prod, lambda b: 0, runs=5, horizon=40, window=10, epsilon=epsilon,
                          rng=np.random.default_rng(0), progress=False)
    assert r.details["judged_by_horizon"] == 0, r.details
    if epsilon == "optimal":
        assert truth == accepted
        assert r.details["accepted_exactly" if accepted else "rejected_exactly"] == 5
        assert r.lower <= float(accepted) <= r.upper and r.estimate == float(accepted)
    elif epsilon == "never":  # no jumps: F G p and the disjunction's F G branch cannot accept
        want = accepted and "F G" not in formula
        assert r.estimate == float(want) and r.lower <= float(want) <= r.upper
    else:
        assert r.details["accepted_exactly"] + r.details["rejected_exactly"] == 5


def test_sinks_of_the_automaton_tables() -> None:
    t = automaton_tables(translate(UNTIL))
    assert t.accepting_sink.sum() == 1 and not t.rejecting.any()
    t = automaton_tables(translate("F G (P(a) > 0.5)"))
    assert not t.accepting_sink.any() and not t.rejecting.any()
    assert t.rejecting_no_eps[t.initial]  # never jumping, the initial component cannot accept
    t = automaton_tables(translate("true"))
    assert t.accepting_sink.all()


def test_ldba_sent_to_workers_steps_like_the_original() -> None:
    rng = np.random.default_rng(4)
    for f in (PAPER, UNTIL, "G F (P(goal) > 0.5) & F G (P(hazard) <= 0.2)",
              "(P(goal) > 0.3) R (P(hazard) < 0.2)"):
        ldba = translate(f)
        copy = pickle.loads(pickle.dumps(ldba))  # what the workers receive
        assert copy.good_for_mdps == ldba.good_for_mdps
        assert copy.epsilon_edges == ldba.epsilon_edges
        assert copy.accepting == ldba.accepting and copy.initial == ldba.initial
        Q = rng.integers(0, ldba.n_states, 200)
        L = rng.integers(0, 1 << ldba.n_aps, 200)
        assert np.array_equal(copy.step_batch(Q, L), ldba.step_batch(Q, L))


# -- the policy paths agree --------------------------------------------------------------------


def test_vectorised_per_run_and_controller_paths_agree() -> None:
    model = _grid()
    prod = product(model, translate(PAPER))
    pol = _north_then_east(model)

    def run(p):
        return verify_montecarlo(prod, p, runs=300, horizon=30, window=5,
                                 rng=np.random.default_rng(3), progress=False)

    vec = run(pol)
    loop = run(pol.fn)  # a plain function: asked run by run
    # A finite-state controller that remembers the last observed cell plays the same actions
    # (observations are exact positions here).
    acts = [pol.fn(np.eye(model.n_states)[c]) for c in range(model.n_states)]
    start = int(np.argmax(model.p0))
    fsc = FiniteStateController(
        tuple(acts) + (acts[start],),
        tuple(tuple(range(model.n_observations)) for _ in range(model.n_states + 1)),
        initial=model.n_states,
    )
    mem = run(fsc)
    assert vec.value == loop.value == mem.value
    assert vec.details == {**loop.details, "belief_steps_per_second":
                           vec.details["belief_steps_per_second"],
                           "chunk_seconds": vec.details["chunk_seconds"]}


def test_epsilon_rules_differ_where_they_should() -> None:
    model = exact_landmark_gridworld(absorbing=((3, 3),))
    prod = product(model, translate(PAPER))
    pol = _north_then_east(model)
    common: dict[str, Any] = {"runs": 400, "horizon": 60, "window": 10, "progress": False}
    opt = verify_montecarlo(prod, pol, rng=np.random.default_rng(1), **common)
    never = verify_montecarlo(prod, pol, epsilon="never", rng=np.random.default_rng(1),
                              **common)
    assert never.value == 0.0 and never.details["rejected_exactly"] == 400
    assert opt.value > 0.9


def test_against_exact_verifier_on_the_grid_world() -> None:
    model = exact_landmark_gridworld(absorbing=((3, 3), (1, 2)), slip=0.3)
    prod = product(model, translate(PAPER))
    pol = _north_then_east(model)
    ex = verify_exact(prod, pol)
    assert ex.upper - ex.lower < 1e-9
    mc = verify_montecarlo(prod, pol, runs=4000, horizon=150, window=20,
                           rng=np.random.default_rng(12), progress=False)
    assert 0.05 < ex.value < 0.95
    assert mc.lower <= ex.value <= mc.upper, (mc, ex)
    # One tracked automaton run, jumping at the first chance (asked run by run: fewer runs).
    ex1 = verify_exact(prod, pol, epsilon="first")
    mc1 = verify_montecarlo(prod, pol, epsilon="first", runs=1000, horizon=60, window=10,
                            rng=np.random.default_rng(13), progress=False)
    assert mc1.details["rejected_exactly"] > 0
    assert mc1.lower <= ex1.value <= mc1.upper, (mc1, ex1)


# -- SPRT ------------------------------------------------------------------------------------------


def test_sprt_decides_both_ways_and_uses_few_runs() -> None:
    model = _grid()
    prod = product(model, translate(UNTIL))
    exact, _ = _until_value(model, 60)
    pol = _north_then_east(model)
    up = sprt(prod, pol, exact - 0.1, indifference=0.03, horizon=60,
              rng=np.random.default_rng(1))
    down = sprt(prod, pol, exact + 0.1, indifference=0.03, horizon=60,
                rng=np.random.default_rng(1), workers=2, batch=64)
    assert up.decision == "accept" and down.decision == "reject"
    assert 0 < up.runs < 2000 and 0 < down.runs < 2000
    assert up.details["accepted_exactly"] == up.successes
    stuck = sprt(prod, pol, exact, indifference=0.005, horizon=60, max_runs=200,
                 rng=np.random.default_rng(1))
    assert stuck.decision == "undecided" and stuck.runs == 200
    assert "P >= " in str(up) and '"decision": "accept"' in up.to_json()


def test_sprt_does_not_depend_on_workers() -> None:
    model = _grid()
    prod = product(model, translate(UNTIL))
    exact, _ = _until_value(model, 60)
    pol = _north_then_east(model)
    a = sprt(prod, pol, exact - 0.05, indifference=0.02, horizon=60, batch=50,
             rng=np.random.default_rng(8))
    b = sprt(prod, pol, exact - 0.05, indifference=0.02, horizon=60, batch=50, workers=2,
             rng=np.random.default_rng(8))
    assert (a.decision, a.runs, a.successes) == (b.decision, b.runs, b.successes)


# -- progress and bad input ----------------------------------------------------------------------


def test_progress_callable_and_bar(monkeypatch) -> None:
    model = _grid()
    prod = product(model, translate(UNTIL))
    seen = []
    verify_montecarlo(prod, _north_then_east(model), runs=500, batch=100, horizon=60,
                      rng=np.random.default_rng(0), progress=lambda d, t: seen.append((d, t)))
    assert seen == [(100 * i, 500) for i in range(1, 6)]
    buf = io.StringIO()
    monkeypatch.setattr("sys.stderr", buf)
    verify_montecarlo(prod, _north_then_east(model), runs=200, batch=100, horizon=60,
                      rng=np.random.default_rng(0), progress=True)
    assert "200/200 runs" in buf.getvalue()


def test_a_policy_for_another_model_is_refused() -> None:
    model = _grid()
    prod = product(model, translate(UNTIL))
    rng = np.random.default_rng(0)
    with pytest.raises(IltlError, match="another model"):
        verify_montecarlo(prod, AlphaVectorPolicy(np.zeros((2, 3)), np.array([0, 1])),
                          runs=10, rng=rng)
    with pytest.raises(IltlError, match="observations"):
        verify_montecarlo(prod, FiniteStateController((0,), ((0, 0),)), runs=10, rng=rng)
    with pytest.raises(IltlError, match="another model"):
        verify_montecarlo(prod, BeliefPolicy(lambda b: 9, lambda B: np.full(len(B), 9)),
                          runs=10, rng=rng)
    with pytest.raises(IltlError, match="action 9"):
        verify_montecarlo(prod, lambda b: 9, runs=10, rng=rng)


def test_a_formula_naming_unknown_states_is_refused() -> None:
    with pytest.raises(ModelError, match="lava"):
        product(_grid(), translate("F (P(lava) > 0.5)"))


_BAD_SETTINGS: list[dict[str, Any]] = [
    {"runs": -5}, {"runs": 0}, {"runs": 2.5}, {"horizon": -1}, {"window": 0}, {"workers": 0},
    {"batch": -3}, {"precision": -0.01}, {"confidence": 1.5}, {"interval": "normal"},
    {"rng": 42}, {"executor": object()},
]


@pytest.mark.parametrize(
    ("kw", "field"),
    [(kw, next(iter(kw))) for kw in _BAD_SETTINGS] + [({"horizon": 10, "window": 11}, "window")],
)
def test_bad_settings_raise_one_clear_line(kw, field: str) -> None:
    model = _grid()
    prod = product(model, translate(UNTIL))
    args = {"runs": 10, "rng": np.random.default_rng(0), **kw}
    with pytest.raises(MonteCarloError, match=field) as e:
        verify_montecarlo(prod, _north_then_east(model), **args)
    assert "\n" not in str(e.value)


def test_bad_sprt_settings_and_product() -> None:
    model = _grid()
    prod = product(model, translate(UNTIL))
    pol = _north_then_east(model)
    rng = np.random.default_rng(0)
    with pytest.raises(MonteCarloError, match="max_runs"):
        sprt(prod, pol, 0.5, max_runs=-1, rng=rng)
    with pytest.raises(MonteCarloError, match="threshold"):
        sprt(prod, pol, 1.2, rng=rng)
    with pytest.raises(MonteCarloError, match="Product"):
        verify_montecarlo(model, pol, runs=10, rng=rng)


# -- soundness of the exact decisions on random periodic words ---------------------------------

_FORMULAS = (
    "F G (P(s0) > 0.5)",
    "G F (P(s1) > 0.5)",
    "(P(s0) < 0.5) U (P(s1) > 0.5)",
    "G (P(s0) + P(s1) > 0.5)",
    "F (P(s2) > 0.5) & G F (P(s0) > 0.5)",
    "X (P(s1) > 0.5) R (P(s0) > 0.5)",
    "F G (P(s0) > 0.5) | G F (P(s1) > 0.5)",
    "X X (P(s2) > 0.5) | F (P(s1) > 0.5 & X (P(s1) > 0.5))",
)
_LDBAS: dict[str, LDBA] = {}


def _periodic(perm: tuple[int, ...] | list[int], formula: str,
              start: int) -> tuple[bool, int, VerificationResult]:
    """A permutation model with one observation: the belief word is the periodic orbit of the
    start state, whose acceptance ``LDBA.accepts`` decides independently. Returns the truth,
    the orbit's length and one Monte Carlo run's result."""
    n = len(perm)
    T = np.zeros((n, n))
    T[np.arange(n), perm] = 1.0
    p0 = np.eye(n)[start]
    model = POMDP.create([f"s{i}" for i in range(n)], ["go"], ["o"], [T], np.ones((1, n, 1)),
                         np.zeros((1, n)), 0.9, p0)
    ldba = _LDBAS.setdefault(formula, translate(formula))
    prod = product(model, ldba)
    orbit = [start]
    while perm[orbit[-1]] != start:
        orbit.append(perm[orbit[-1]])
    truth = ldba.accepts([], [int(x) for x in prod.letters(np.eye(n)[orbit])])
    r = verify_montecarlo(prod, lambda b: 0, runs=1, horizon=12, window=6,
                          rng=np.random.default_rng(0), progress=False)
    return truth, len(orbit), r


@settings(max_examples=40, deadline=None)
@given(st.permutations(list(range(5))), st.sampled_from(_FORMULAS), st.integers(0, 4))
def test_exact_decisions_agree_with_the_automaton_on_periodic_words(perm, formula, start):
    truth, _, r = _periodic(perm, formula, start)
    d = r.details
    assert d["accepted_exactly"] + d["rejected_exactly"] + d["judged_by_horizon"] == 1
    # an exact decision is never wrong, and the sound interval always holds the truth
    assert not (d["accepted_exactly"] and not truth)
    assert not (d["rejected_exactly"] and truth)
    assert r.lower <= float(truth) <= r.upper


def test_periodic_words_every_kind_of_decision_occurs_and_is_right() -> None:
    """A fixed sample of permutations (fixed points, 2-, 3- and 5-cycles), every formula and
    start: each kind of decision happens, and each one is right (the horizon rule on orbits of
    length at most 3, which the window of 6 sees twice)."""
    perms = [(0, 1, 2, 3, 4), (1, 0, 2, 4, 3), (1, 2, 0, 4, 3), (1, 2, 3, 4, 0),
             (2, 0, 1, 3, 4)]
    seen = {"accepted_exactly": 0, "rejected_exactly": 0, "absorbing": 0, "horizon": 0}
    for perm, formula, start in itertools.product(perms, _FORMULAS, range(5)):
        truth, length, r = _periodic(perm, formula, start)
        d = r.details
        if d["accepted_exactly"]:
            assert truth, (perm, formula, start)
            seen["accepted_exactly"] += 1
        elif d["rejected_exactly"]:
            assert not truth, (perm, formula, start)
            seen["rejected_exactly"] += 1
        else:
            assert d["judged_by_horizon"] == 1 and (r.lower, r.upper) == (0.0, 1.0)
            if length <= 3:
                assert r.estimate == float(truth), (perm, formula, start)
                seen["horizon"] += 1
        seen["absorbing"] += d["decided_at_absorbing_belief"]
        if d["decided_at_absorbing_belief"]:
            assert length == 1  # only fixed points are absorbing here
    assert all(v > 0 for v in seen.values()), seen
