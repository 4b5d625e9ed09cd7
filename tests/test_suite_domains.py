"""Tests of the benchmark suite's domains (reach-avoid, patrol, the action monitor and its
RockSample / Tag applications) and of their hand-written reference policies."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from automata.translator import translate
from tests.model_strategies import transitions
from toolkit.belief import update
from toolkit.domains import DOMAINS, rocksample, tag
from toolkit.domains.monitor import flag_actions, fold_beliefs, original_states, with_regions
from toolkit.domains.patrol import PATROL_FORMULA, patrol, patrol_reference
from toolkit.domains.reachavoid import REACHAVOID_FORMULA, reachavoid, reachavoid_reference
from toolkit.domains.rocksample import PRESETS
from toolkit.domains.suite import (
    ROCKSAMPLE_SAFE_FORMULA,
    TAG_SAFE_FORMULA,
    rocksample_safe,
    rocksample_safe_reference,
    tag_safe,
    tag_safe_reference,
)
from toolkit.errors import ModelError
from toolkit.model import POMDP
from toolkit.policy import BeliefPolicy
from toolkit.product import product
from verification.exact import verify_exact
from verification.montecarlo import verify_montecarlo

SUITE = {
    "reachavoid": (reachavoid, reachavoid_reference, REACHAVOID_FORMULA),
    "patrol": (patrol, patrol_reference, PATROL_FORMULA),
    "rocksample-safe": (rocksample_safe, rocksample_safe_reference, ROCKSAMPLE_SAFE_FORMULA),
    "tag-safe": (tag_safe, tag_safe_reference, TAG_SAFE_FORMULA),
}

#: (states, actions, observations) of each default model, as documented.
SIZES = {
    "reachavoid": (121, 4, 11),
    "patrol": (108, 5, 29),
    "rocksample-safe": (3649, 12, 2),
    "tag-safe": (1682, 5, 30),
}


@pytest.fixture(scope="module")
def models() -> dict[str, POMDP]:
    return {name: ctor() for name, (ctor, _, _) in SUITE.items()}


# -- sizes, validity, registration ------------------------------------------------------------


@pytest.mark.parametrize("name", SUITE)
def test_default_models_have_the_documented_sizes(models: dict[str, POMDP], name: str) -> None:
    m = models[name]
    assert (m.n_states, m.n_actions, m.n_observations) == SIZES[name]
    assert m.n_observations <= 30
    for Ta in m.T:
        np.testing.assert_allclose(np.asarray(Ta.sum(axis=1)).ravel(), 1.0, atol=1e-12)
    np.testing.assert_allclose(m.Z.sum(axis=2), 1.0, atol=1e-12)
    assert m.p0.sum() == pytest.approx(1.0)
    assert m.is_sparse


@pytest.mark.parametrize("name", SUITE)
def test_registered_and_the_formula_is_small(models: dict[str, POMDP], name: str) -> None:
    assert DOMAINS[name] is SUITE[name][0]
    ldba = translate(SUITE[name][2])
    assert ldba.n_states <= 5
    product(models[name], ldba)  # every proposition names a region of the model


def test_localise_is_registered() -> None:
    from toolkit.domains.localise import localise

    assert DOMAINS["localise"] is localise


def test_patrol_formula_needs_three_ldba_states() -> None:
    assert translate(PATROL_FORMULA).n_states == 3


# -- reach-avoid --------------------------------------------------------------------------------


def test_reachavoid_layout_and_rules() -> None:
    m = reachavoid()
    assert m.observations == ("walls-none", "walls-W", "walls-S", "walls-SW", "walls-E",
                              "walls-ES", "walls-N", "walls-NW", "walls-NE", "bad", "goal")
    assert [m.states[i] for i in m.region("goal")] == ["c5_10"]
    assert [m.states[i] for i in m.region("bad")] == [f"c{x}_5" for x in (2, 3, 4, 6, 7, 8)]
    assert m.p0[list(m.region("start"))].tolist() == [1 / 3] * 3
    north = m.T[0].toarray()
    s = m.state_index("c5_4")  # below the gap: four neighbours
    assert north[s, m.state_index("c5_5")] == pytest.approx(0.85 + 0.15 / 4)
    assert north[s, m.state_index("c4_4")] == pytest.approx(0.15 / 4)
    for i in [*m.region("bad"), *m.region("goal")]:
        assert north[i, i] == 1.0 and m.R[:, i].tolist() == [0.0] * 4
    assert m.R[0, s] == pytest.approx(-1.0)
    top = m.state_index("c5_9")
    assert m.R[0, top] == pytest.approx(-1.0 + 50.0 * (0.85 + 0.15 / 4))
    assert m.Z[0, m.state_index("c0_0"), m.observation_index("walls-SW")] == 1.0
    assert m.Z[2, m.state_index("c2_5"), m.observation_index("bad")] == 1.0


@pytest.mark.parametrize("kwargs, word", [
    ({"n": 1}, "n"), ({"n": 2.5}, "n"), ({"slip": 1.5}, "slip"), ({"goal": (11, 0)}, "goal"),
    ({"obstacles": [(1, 1), (1, 1)]}, "obstacles"), ({"goal": (2, 5)}, "goal"),
    ({"start": [(2, 5)]}, "start"), ({"start": []}, "start"), ({"discount": 0}, "discount"),
    ({"goal_reward": float("nan")}, "goal_reward"),
])
def test_reachavoid_errors_name_the_parameter(kwargs: dict, word: str) -> None:
    with pytest.raises(ModelError, match=word):
        reachavoid(**kwargs)


# -- patrol -------------------------------------------------------------------------------------


def test_patrol_schedule_rewards_and_readings() -> None:
    m = patrol()
    n = 36
    assert m.states[0] == "c0_0_A" and m.states[n] == "c0_0_B" and m.states[2 * n] == "c0_0_C"
    assert len(m.region("A")) == 3 and len(m.region("hazard")) == 24
    east = m.T[2].toarray()
    # arriving in B while B is due advances the schedule to C, and pays
    s = m.state_index("c4_0_B")
    assert east[s, m.state_index("c5_0_C")] == pytest.approx(0.9)
    assert east[s, m.state_index("c4_0_B")] == pytest.approx(0.1)
    assert m.R[2, s] == pytest.approx(-1.0 + 10.0 * 0.9)
    # arriving in B while A is due does neither
    s = m.state_index("c4_0_A")
    assert east[s, m.state_index("c5_0_A")] == pytest.approx(0.9)
    assert m.R[2, s] == pytest.approx(-1.0)
    # readings: noisy after a move, exact after scan and in the patrol regions
    c = m.state_index("c1_1_A")  # neighbours: (0,1), (2,1), (1,0), hazard (1,2)
    assert m.Z[0, c, m.observation_index("o1_1")] == pytest.approx(0.8)
    assert m.Z[0, c, m.observation_index("hazard")] == pytest.approx(0.05)
    assert m.Z[4, c, m.observation_index("o1_1")] == 1.0
    assert m.Z[0, m.state_index("c0_5_B"), m.observation_index("o0_5")] == 1.0
    cell = np.arange(m.n_states) % n
    rows, cols = m.T[4].nonzero()
    assert np.array_equal(cell[rows], cell[cols])  # scan never moves the robot


def test_patrol_without_c_alternates() -> None:
    m = patrol(C=None)
    assert m.n_states == 72 and "C" not in m.regions
    s = m.state_index("c4_0_B")
    assert m.T[2].toarray()[s, m.state_index("c5_0_A")] == pytest.approx(0.9)


@pytest.mark.parametrize("kwargs, word", [
    ({"width": 1}, "width"), ({"width": 30, "height": 30}, "width x height"),
    ({"A": ()}, "A"), ({"B": [(1, 2)]}, "B"), ({"C": [(0, 5)]}, "C"),
    ({"start": [(1, 2)]}, "start"), ({"hazard": [(9, 9)]}, "hazard"),
    ({"sensor_accuracy": -0.1}, "sensor_accuracy"), ({"visit_reward": "x"}, "visit_reward"),
])
def test_patrol_errors_name_the_parameter(kwargs: dict, word: str) -> None:
    with pytest.raises(ModelError, match=word):
        patrol(**kwargs)


# -- the monitor construction, against a brute-force reference ----------------------------------


@st.composite
def flagged_case(draw: st.DrawFn) -> tuple[POMDP, list[np.ndarray], np.ndarray, int]:
    """A small random model, violation masks per action, a belief over the flagged model and
    an action."""
    S, A, n_obs = draw(st.integers(2, 5)), draw(st.integers(1, 3)), draw(st.integers(1, 3))
    T = transitions(draw, S, A)
    size = A * S * n_obs
    zw = np.array(draw(st.lists(st.integers(0, 3), min_size=size, max_size=size)),
                  float).reshape(A, S, n_obs)
    zw[..., 0] += 1.0  # every row has some observation
    Z = zw / zw.sum(axis=2, keepdims=True)
    R = np.arange(A * S, dtype=float).reshape(A, S)
    regions = {"r": draw(st.lists(st.integers(0, S - 1), max_size=S, unique=True))}
    model = POMDP.create(S, A, n_obs, T, Z, R, 0.9, regions=regions, name="random")
    masks = [np.array(draw(st.lists(st.booleans(), min_size=S, max_size=S))) for _ in range(A)]
    weights = np.array(draw(st.lists(st.integers(0, 4), min_size=2 * S, max_size=2 * S)), float)
    return model, masks, weights, draw(st.integers(0, A - 1))


@settings(max_examples=80, deadline=None)
@given(flagged_case())
def test_flagged_belief_is_the_probability_of_a_violation(case: tuple) -> None:
    model, masks, weights, a = case
    S = model.n_states
    fm = flag_actions(model, {i: m for i, m in enumerate(masks)})
    origin = original_states(fm)
    copies = np.asarray(fm.region("flagged"), dtype=np.int64)
    # a belief over the flagged model (copies included), and its original
    b = weights[: fm.n_states] + 1e-3
    b /= b.sum()
    b0 = fold_beliefs(b, origin)[0]
    T, Z = model.T_dense()[a], model.Z[a]
    for o in range(model.n_observations):
        joint = b0[:, None] * T * Z[None, :, o]  # P(s, s', o | b, a)
        if joint.sum() <= 0:
            continue
        brute = joint[masks[a]].sum() / joint.sum()  # P(violation | b, a, o)
        b1 = update(fm, b, a, o)
        assert b1[copies].sum() == pytest.approx(brute, abs=1e-12)
        np.testing.assert_allclose(fold_beliefs(b1, origin)[0], update(model, b0, a, o),
                                   atol=1e-12)
    # the copies are entered exactly after violations, and behave like their originals
    Tf = fm.T_dense()
    for s in range(fm.n_states):
        so = origin[s]
        for act in range(model.n_actions):
            row = Tf[act, s]
            np.testing.assert_allclose(fold_beliefs(row, origin)[0], model.T_dense()[act, so],
                                       atol=1e-12)
            on_copies = row[S:].sum()
            assert on_copies == pytest.approx(1.0 if masks[act][so] else 0.0, abs=1e-12)
            assert fm.R[act, s] == model.R[act, so]
            np.testing.assert_array_equal(fm.Z[act, s], model.Z[act, so])
    assert fm.p0[S:].sum() == 0.0
    assert set(fm.region("r")) == {s for s in range(fm.n_states) if origin[s] in model.region("r")}


def test_flag_actions_names_and_regions() -> None:
    m = tag()
    fm = flag_actions(m, {"Catch": ["r0_o1", "r0_o2"]}, region="oops")
    assert fm.states[m.n_states:] == ("r0_o1@oops", "r0_o2@oops")
    assert fm.name == "tag+oops" and len(fm.region("oops")) == 2


@pytest.mark.parametrize("flags, region, word", [
    ({"jump": [0]}, "flagged", "flags"), ({"Catch": ["nowhere"]}, "flagged", "flags"),
    ({"Catch": np.zeros(3, dtype=bool)}, "flagged", "flags"), ({"Catch": "r0_o1"}, "flagged",
                                                               "flags"),
    ({"Catch": [0]}, "tagged", "region"), ({"Catch": [0]}, "", "region"), ([0], "flagged",
                                                                          "flags"),
])
def test_flag_actions_errors_name_the_parameter(flags: object, region: str, word: str) -> None:
    with pytest.raises(ModelError, match=word):
        flag_actions(tag(), flags, region=region)  # type: ignore[arg-type]


def test_with_regions_refuses_a_used_name() -> None:
    with pytest.raises(ModelError, match="regions"):
        with_regions(tag(), {"tagged": [0]})


# -- the monitor on RockSample and Tag: the flag is not observable ------------------------------


def test_rocksample_safe_flags_exactly_the_bad_samples(models: dict[str, POMDP]) -> None:
    m = models["rocksample-safe"]
    base = rocksample(5, 7)
    assert m.n_states == base.n_states + 7 * 2**6
    assert np.all(base.Z[base.action_index("as"), :, 0] == 1.0)  # sampling always reads ogood
    assert [m.states[i] for i in m.region("exit")] == ["st"]
    # from the start (0, 2), east onto rock 2 at (1, 2): P(good) = 1/2; sampling flags 1/2
    b = update(m, m.p0, "ame", "ogood")
    b = update(m, b, "as", "ogood")
    assert b[list(m.region("sampled_bad"))].sum() == pytest.approx(0.5)
    b = update(m, b, "amn", "ogood")
    assert b[list(m.region("sampled_bad"))].sum() == 0.0


def test_tag_safe_flags_exactly_the_missed_tags(models: dict[str, POMDP]) -> None:
    m = models["tag-safe"]
    assert m.n_states == 870 + 29 * 28
    assert sorted(m.regions) == ["missed", "tagged"]
    b = np.zeros(m.n_states)
    b[[m.state_index("r3_o3"), m.state_index("r3_o4")]] = [0.7, 0.3]
    b = update(m, b, "Catch", "o3")
    assert b[list(m.region("missed"))].sum() == pytest.approx(0.3)
    assert b[list(m.region("tagged"))].sum() == pytest.approx(0.7)


def test_rocksample_safe_and_tag_safe_errors() -> None:
    with pytest.raises(ModelError, match="rock_positions"):
        rocksample_safe(4, 3)
    with pytest.raises(ModelError, match="discount"):
        tag_safe(discount=2.0)
    with pytest.raises(ModelError, match="rocksample_safe"):
        rocksample_safe_reference(tag_safe())
    with pytest.raises(ModelError, match="tag_safe"):
        tag_safe_reference(rocksample_safe())
    with pytest.raises(ModelError, match="patrol"):
        patrol_reference(reachavoid())
    with pytest.raises(ModelError, match="nearness"):
        tag_safe_reference(tag_safe(), nearness=0.0)


# -- the reference policies satisfy their formulas ----------------------------------------------


@pytest.mark.parametrize("name, runs", [("reachavoid", 400), ("rocksample-safe", 150),
                                        ("tag-safe", 150)])
def test_reference_policy_satisfies_its_formula(models: dict[str, POMDP], name: str,
                                                runs: int) -> None:
    _, reference, formula = SUITE[name]
    m = models[name]
    prod = product(m, translate(formula))
    r = verify_montecarlo(prod, reference(m), rng=np.random.default_rng(0), runs=runs,
                          horizon=300, progress=False)
    assert r.lower > 0.8, r  # a sound 99% lower confidence bound


def test_patrol_reference_satisfies_its_formula_exactly(models: dict[str, POMDP]) -> None:
    m = models["patrol"]
    prod = product(m, translate(PATROL_FORMULA))
    r = verify_exact(prod, patrol_reference(m), compare_max=False, max_seconds=20)
    assert r.details["frontier"] == 0 and r.lower == pytest.approx(1.0, abs=1e-12)
    # Monte Carlo cannot decide G F on a finite run: the sound interval stays [0, 1]; the
    # horizon rule judges the runs (and no run is rejected exactly, by the G part)
    mc = verify_montecarlo(prod, patrol_reference(m), rng=np.random.default_rng(0), runs=200,
                           horizon=200, progress=False)
    assert mc.details["rejected_exactly"] == 0
    assert mc.estimate_interval is not None and mc.estimate_interval[0] > 0.8


def _careless(name: str, m: POMDP) -> BeliefPolicy:
    """A policy that breaks the rule of its formula, so that the check above fails for it."""
    if name == "reachavoid":  # straight north, through the gap in the barrier
        return BeliefPolicy(lambda b: 0, lambda B: np.zeros(len(B), dtype=np.int64))
    if name == "rocksample-safe":  # east until on a rock, then sample it unchecked
        rocks = {f"{x}{y}" for x, y in PRESETS[(5, 7)][0]}
        at_rock = np.array([s[1:3] in rocks for s in m.states], dtype=float)
        pick = lambda B: np.where(np.atleast_2d(B) @ at_rock > 0.5, 11, 1)  # noqa: E731
        return BeliefPolicy(lambda b: int(pick(b)[0]), pick)
    return BeliefPolicy(lambda b: 4, lambda B: np.full(len(B), 4, dtype=np.int64))  # Catch


@pytest.mark.parametrize("name", ["reachavoid", "rocksample-safe", "tag-safe"])
def test_the_check_fails_for_a_careless_policy(models: dict[str, POMDP], name: str) -> None:
    m = models[name]
    prod = product(m, translate(SUITE[name][2]))
    r = verify_montecarlo(prod, _careless(name, m), rng=np.random.default_rng(0), runs=150,
                          horizon=300, progress=False)
    assert r.lower <= 0.8, r
