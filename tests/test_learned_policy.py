"""Tests of the learned policy: act(b, q), the controllers, save/load and SARSOP export."""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from automata.translator import translate
from toolkit import belief
from toolkit.domains import exact_landmark_gridworld, tiger
from toolkit.learned import LearnedPolicy, load_policy
from toolkit.learner import learn
from toolkit.policy import PolicyError, as_controller, read_sarsop_policy, write_sarsop_policy
from toolkit.product import EpsilonMove, Product, product
from toolkit.simulate import Simulator

GRID: dict[str, Any] = dict(width=3, height=3, hazard=((1, 1),), goal=((2, 2),),
                            absorbing=((2, 2),))
FORMULA = "G (P(hazard) < 0.5) & F G (P(goal) > 0.5)"


@pytest.fixture(scope="module")
def learned() -> tuple[Product, LearnedPolicy]:
    P = product(exact_landmark_gridworld(**GRID), translate(FORMULA))
    return P, learn(P, rng=np.random.default_rng(0)).policy


def test_act_returns_model_actions_or_epsilon_moves(learned: tuple[Product, LearnedPolicy]) -> None:
    P, pol = learned
    seen_eps = False
    for b, q in zip(pol.node_beliefs, pol.node_q, strict=True):
        a = pol.act(b, int(q))
        if isinstance(a, EpsilonMove):
            seen_eps = True
            assert P.resolve(a, int(q)) >= P.n_model_actions
        else:
            assert 0 <= a < P.model.n_actions
    assert seen_eps  # the LDBA of F G needs its jump somewhere
    # unrecorded beliefs fall back on the tagged vectors and the nearest recorded belief
    rng = np.random.default_rng(1)
    for _ in range(20):
        b = rng.dirichlet(np.ones(P.model.n_states))
        a = pol.act(b, P.initial_state)
        assert isinstance(a, EpsilonMove | int)


def test_save_load_round_trip(tmp_path: Path, learned: tuple[Product, LearnedPolicy]) -> None:
    P, pol = learned
    js, npz = pol.save(tmp_path / "pol")
    assert js.suffix == ".json" and npz.exists() and npz.parent == js.parent
    meta = json.loads(js.read_text())
    assert meta["version"] == 1 and meta["format"] == "iltl-learned-policy"
    back = load_policy(js, P)
    again = load_policy(js, P.model)  # the formula is translated again
    rng = np.random.default_rng(2)
    beliefs = np.concatenate([pol.node_beliefs, rng.dirichlet(np.ones(9), size=10)])
    for b in beliefs:
        for q in range(P.ldba.n_states):
            assert back.act(b, q) == pol.act(b, q) == again.act(b, q)
            assert back.act(b, q, 10_000) == pol.act(b, q, 10_000)
    np.testing.assert_array_equal(back.alphas, pol.alphas)
    assert back.patience == pol.patience and back.qp == pol.qp


def test_load_checks_model_and_formula(tmp_path: Path,
                                       learned: tuple[Product, LearnedPolicy]) -> None:
    P, pol = learned
    js, npz = pol.save(tmp_path / "pol.json")
    other = exact_landmark_gridworld(3, 2, hazard=((1, 1),), goal=((2, 1),))
    with pytest.raises(PolicyError, match="n_states"):
        load_policy(js, product(other, translate(FORMULA)))
    renamed = exact_landmark_gridworld(**GRID, name="another")
    with pytest.raises(PolicyError, match="name"):
        load_policy(js, product(renamed, translate(FORMULA)))
    with pytest.raises(PolicyError, match="formula or automaton"):
        load_policy(js, product(P.model, translate("G (P(hazard) < 0.5)")))
    meta = json.loads(js.read_text())
    meta["version"] = 99
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(meta))
    with pytest.raises(PolicyError, match="version"):
        load_policy(bad, P)
    bad.write_text("{not json")
    with pytest.raises(PolicyError, match="JSON"):
        load_policy(bad, P)
    npz.unlink()
    with pytest.raises(PolicyError, match="arrays"):
        load_policy(js, P)


def test_old_files_with_the_literal_rules_key(tmp_path: Path,
                                              learned: tuple[Product, LearnedPolicy]) -> None:
    """Files of older versions carry "literal_paper_rules": false is ignored, true refused."""
    P, pol = learned
    js, _ = pol.save(tmp_path / "pol.json")
    meta = json.loads(js.read_text())
    assert "literal_paper_rules" not in meta
    meta["literal_paper_rules"] = False
    js.write_text(json.dumps(meta))
    back = load_policy(js, P)
    assert type(back) is LearnedPolicy
    b = pol.node_beliefs[0]
    assert back.act(b, int(pol.node_q[0])) == pol.act(b, int(pol.node_q[0]))
    meta["literal_paper_rules"] = True
    js.write_text(json.dumps(meta))
    with pytest.raises(PolicyError, match="literal A_safe rules") as err:
        load_policy(js, P)
    assert "\n" not in str(err.value) and str(js) in str(err.value)


def test_tracking_controller_follows_the_controller(learned: tuple[Product, LearnedPolicy]) -> None:
    """Along simulated runs, the tracker's (b, q) is the Bayes filter and the automaton run, and
    its actions are those of the verifier-facing controller."""
    P, pol = learned
    model = P.model
    ctrl = pol.controller(epsilon="policy")
    by_verifier = pol.controller()  # the same model actions; the LDBA's jumps left to the judge
    assert by_verifier.epsilon_by_verifier and not ctrl.epsilon_by_verifier
    sim = Simulator(model)
    rng = np.random.default_rng(4)
    for _ in range(3):
        tr = pol.tracker()
        s = int(sim.initial_states(1, rng)[0])
        b, q, m = model.p0.copy(), P.initial_state, ctrl.memory0
        mv = by_verifier.memory0
        for _ in range(30):
            a = ctrl.act(b, q, m)
            while a >= model.n_actions:  # epsilon-moves: q only
                m = ctrl.next_memory(m, a, -1)
                q = P.epsilon_actions[a - model.n_actions][1]
                a = ctrl.act(b, q, m)
            assert tr.act() == a
            assert tr.q == q
            # the verifier's automaton state is not the policy's: any q gives the same action
            assert by_verifier.act(b, P.initial_state, mv) == a == by_verifier.act(b, q, mv)
            out = sim.step(s, a, rng)
            s, o = int(out.state[0]), int(out.observation[0])
            m = ctrl.next_memory(m, a, o)
            mv = by_verifier.next_memory(mv, a, o)
            q = int(P.automaton_step(q, b[None, :])[0])
            b = belief.update(model, b, a, o)
            tr.observe(o)
            np.testing.assert_allclose(tr.belief, b, atol=1e-12)
    with pytest.raises(PolicyError):
        pol.tracker().observe(0)


def test_memoryless_act_is_not_the_executed_policy() -> None:
    """On 'stay or go to the goal', the greedy act(b, q) alone stays forever; the controller's
    progress switch makes it satisfy G F goal surely (verified exactly)."""
    from test_learner import stay_go

    from verification.exact import verify_exact

    P = product(stay_go(), translate("G F (P(goal) > 0.5)"))
    pol = learn(P, rng=np.random.default_rng(0)).policy
    memoryless = SimpleNamespace(act=pol.act)  # act(b, q) alone, without the counter
    assert verify_exact(P, as_controller(memoryless, P), compare_max=False).value == 0.0
    # as_controller runs the policy's own controller, the executed policy
    assert verify_exact(P, as_controller(pol, P), compare_max=False).value == \
        pytest.approx(1.0)
    assert verify_exact(P, pol.controller(), compare_max=False).value == pytest.approx(1.0)
    assert verify_exact(P, pol.controller(epsilon="policy"), compare_max=False).value == \
        pytest.approx(1.0)
    assert verify_exact(P, pol.controller(patience=5), compare_max=False).value == \
        pytest.approx(1.0)


def test_unconstrained_sarsop_export_import(tmp_path: Path) -> None:
    P = product(tiger(), translate("true"))
    res = learn(P, rng=np.random.default_rng(0), max_seconds=10, precision=1e-2)
    pol = res.policy
    alpha = pol.to_alpha_policy()
    path = tmp_path / "tiger.policy"
    write_sarsop_policy(alpha, path, "tiger")
    back = LearnedPolicy.from_alpha_policy(read_sarsop_policy(path, P.model), P)
    rng = np.random.default_rng(0)
    for b in rng.dirichlet(np.ones(2), size=50):
        assert back.act(b, 0) == pol.act(b, 0) == alpha(b)
    js, _ = back.save(tmp_path / "tiger-learned")
    assert load_policy(js, P).act(np.array([0.9, 0.1]), 0) == alpha(np.array([0.9, 0.1]))
    constrained = learn(product(tiger(), translate('G F (P("tiger-left") > 0.6)')),
                        rng=np.random.default_rng(0), max_seconds=1, max_nodes=200).policy
    with pytest.raises(PolicyError, match="unconstrained"):
        constrained.to_alpha_policy()
    with pytest.raises(PolicyError):
        LearnedPolicy.from_alpha_policy(alpha, constrained.product)


def test_object_arrays_are_refused_without_unpickling(
        tmp_path: Path, learned: tuple[Product, LearnedPolicy]) -> None:
    # np.load(allow_pickle=True) on this file would run the pickle; it must never be read so.
    P, pol = learned
    js, npz = pol.save(tmp_path / "pol.json")
    with np.load(npz) as z:
        arrays = {k: z[k] for k in z.files}

    class Boom:
        def __reduce__(self) -> tuple[Any, ...]:
            return (Path.touch, (tmp_path / "pwned",))

    arrays["alphas"] = np.array([Boom()], dtype=object)
    np.savez(npz, **arrays)  # np.savez pickles object arrays
    with pytest.raises(PolicyError, match="cannot read the policy's arrays") as e:
        load_policy(js, P)
    assert "\n" not in str(e.value) and "pickle" in str(e.value).lower()
    assert not (tmp_path / "pwned").exists()


@pytest.mark.parametrize("name", ["../elsewhere.npz", "/etc/passwd", "a/b.npz", "", 7])
def test_the_arrays_field_names_a_file_beside_the_policy(
        tmp_path: Path, learned: tuple[Product, LearnedPolicy], name: Any) -> None:
    P, pol = learned
    js, _ = pol.save(tmp_path / "pol.json")
    meta = json.loads(js.read_text())
    meta["arrays"] = name
    js.write_text(json.dumps(meta))
    with pytest.raises(PolicyError, match="arrays") as e:
        load_policy(js, P)
    assert "\n" not in str(e.value)
