"""Issue 10, items 1-3: what the learner and ``iltl solve`` report about a policy is that policy's.

* A_safe's tolerance must not compound: a risk of ``1e-7`` a step is below ``tau = 1e-6``, and a
  policy that takes it forever loses everything (the literal per-step rule did); the executed
  policy's loss budget gives up at most ``tau`` per run.
* ``iltl solve`` prints the returned policy's satisfaction as the exact verifier bounds it, and
  the learner's graph optimum under its own name.
* Merged beliefs are reported: a chain whose belief creeps across a threshold (crossing at
  ``t = 228``) looks like a fixed point to a graph rounded to 2 decimals.
"""

from __future__ import annotations

import contextlib
import io
import json

import numpy as np
import pytest

from automata.translator import translate
from toolkit.cassandra import write_pomdp
from toolkit.cli import main
from toolkit.learned import LOSS_UNITS, NOISE
from toolkit.learner import learn
from toolkit.model import POMDP
from toolkit.product import product
from verification.exact import verify_exact


def risky_home(risk: float) -> POMDP:
    """Fully observable: ``safe`` stays home (reward 0); ``risky`` pays 1 and dies w.p. ``risk``."""
    T = np.array([[[1, 0], [0, 1]], [[1 - risk, risk], [0, 1]]], float)
    Z = np.array([np.eye(2)] * 2)
    R = np.array([[0, 0], [1, 0]], float)
    return POMDP.create(["home", "dead"], ["safe", "risky"], ["ohome", "odead"], T, Z, R, 0.95,
                        [1, 0], regions={"home": ["home"]}, name="risky-home")


def creeping_chain() -> POMDP:
    """One action, one observation: ``b_t(s0) = 0.5 + 0.5 * 0.98^t`` (below 0.505 from t = 228)."""
    T = np.array([[[0.99, 0.01], [0.01, 0.99]]])
    return POMDP.create(["s0", "s1"], ["wait"], ["o"], T, np.ones((1, 2, 1)),
                        np.array([[1.0, 0.0]]), 0.95, [1, 0], name="creeping-chain")


@pytest.mark.parametrize(
    ("risk", "qp", "formula"),
    [(1e-7, "auto", "G F (P(home) > 0.5)"),       # the reproducer
     (1e-9, "auto", "G F (P(home) > 0.5)"),
     (3e-7, "exact", "F G (P(home) > 0.5)"),
     (5e-7, "auto", "G (P(home) > 0.5)"),
     (1e-4, "two-discount", "G F (P(home) > 0.5)"),  # the two-discount reproducer
     (4e-4, "two-discount", "G (P(home) > 0.5)")],
)
def test_small_risks_do_not_compound(risk: float, qp: str, formula: str) -> None:
    P = product(risky_home(risk), translate(formula))
    res = learn(P, rng=np.random.default_rng(0), max_seconds=10, qp=qp)
    assert risk < res.policy.tau  # the per-step rule would admit "risky" at every step
    budget = res.policy.budget_total
    assert budget == res.policy.tau * (10 if qp == "two-discount" else 1)
    v = verify_exact(P, res.policy, max_nodes=200_000, compare_max=False)
    assert v.converged
    # at most the budget in all, not tau per step (two-discount deficits: ~gamma_B * risk)
    assert v.lower >= 1.0 - 1.1 * budget, v
    # and the reward-greedy choice is still taken while the budget lasts
    assert v.lower < 1.0 or risk < NOISE


def test_the_budget_is_spent_not_renewed() -> None:
    """A controller run: the budget falls with each risky step and then the policy stays safe."""
    P = product(risky_home(1e-7), translate("G F (P(home) > 0.5)"))
    res = learn(P, rng=np.random.default_rng(0), max_seconds=10)
    ctrl = res.policy.controller()
    b, q, m = P.initial_belief, P.initial_state, ctrl.memory0
    actions = []
    for _ in range(40):
        a = ctrl.act(b, q, m)
        actions.append(a)
        m = ctrl.next_memory(m, a, 0)  # observation "ohome": still home
    risky = actions.count(1)
    assert res.policy.budget_units == LOSS_UNITS
    assert 1 <= risky <= LOSS_UNITS and actions[-20:] == [0] * 20, actions


def _solve_json(tmp_path, model: POMDP, formula: str, *extra: str) -> dict:
    path = tmp_path / f"{model.name}.pomdp"
    write_pomdp(model, path)
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = main(["solve", str(path), "--formula", formula, "--budget", "10", "-o",
                   str(tmp_path / "p.json"), "--json", "--seed", "0", "--verify-runs", "200",
                   *extra])
    assert rc == 0
    return dict(json.loads(buf.getvalue()))


def test_solve_reports_the_policys_verified_satisfaction(tmp_path) -> None:
    """The creeping chain: the learner's graph says 1, the policy's truth is 0."""
    summary = _solve_json(tmp_path, creeping_chain(), "G (b[s0] > 0.505)")
    sat = summary["satisfaction"]
    assert sat["lower"] == sat["upper"] == 0.0 and sat["complete"]
    assert "sound" in sat["kind"]
    assert summary["graph_satisfaction"] == 1.0  # the graph's optimum, under its own name
    assert summary["merged_beliefs"] >= 1
    assert any("merged" in n for n in summary["notes"])
    assert "value" not in summary and not isinstance(summary.get("satisfaction"), float)


def test_solve_text_names_each_figure(tmp_path, capsys) -> None:
    path = tmp_path / "chain.pomdp"
    write_pomdp(creeping_chain(), path)
    assert main(["solve", str(path), "--formula", "G (b[s0] > 0.505)", "--budget", "5", "-o",
                 str(tmp_path / "p"), "--quiet", "--verify-runs", "0"]) == 0
    text = capsys.readouterr().out
    assert "satisfaction of the returned policy: sound bounds [0, 0]" in text
    assert "estimates on its belief graph" in text and "ABOVE the verified upper bound" in text


@pytest.mark.parametrize("risk", [1e-7, 2e-6])
def test_solve_on_the_risky_model(tmp_path, risk: float) -> None:
    summary = _solve_json(tmp_path, risky_home(risk), "G F (P(home) > 0.5)")
    sat = summary["satisfaction"]
    assert sat["lower"] >= 1 - 1.1e-6 and sat["upper"] <= 1.0
    assert sat["lower"] <= summary["graph_satisfaction"] + 1e-9


def test_learner_notes_merging_only_when_it_happens() -> None:
    """Finite belief sets (beliefs further apart than the rounding) are kept exactly: no note."""
    P = product(risky_home(0.1), translate("G F (P(home) > 0.5)"))
    res = learn(P, rng=np.random.default_rng(0), max_seconds=5)
    assert res.merged_beliefs == 0 and not any("merged" in n for n in res.notes)
    chain = product(creeping_chain(), translate("G (b[s0] > 0.505)"))
    res2 = learn(chain, rng=np.random.default_rng(0), max_seconds=5)
    assert res2.merged_beliefs >= 1 and 0 < res2.merge_distance < 0.01
    assert any("merged" in n for n in res2.notes)


def test_solve_refines_by_default_and_reports_each_round(tmp_path) -> None:
    """The learn-verify-refine loop: every round's sound bounds beside the graph estimate; the
    printed satisfaction is the returned policy's (the best verified lower bound)."""
    summary = _solve_json(tmp_path, creeping_chain(), "G (b[s0] > 0.505)")
    rounds = summary["refine"]["rounds"]
    assert rounds and summary["refine"]["stopped"].split()[0] in ("met", "exact", "budget")
    for r in rounds:
        assert 0.0 <= r["lower"] <= r["upper"] <= 1.0
    assert summary["satisfaction"]["lower"] == max(r["lower"] for r in rounds)
    # the graph's false loop says 1; the verifier shows 0 for every round's policy
    assert rounds[0]["graph_satisfaction"] == 1.0
    assert all(r["upper"] == 0.0 for r in rounds)
    plain = _solve_json(tmp_path, creeping_chain(), "G (b[s0] > 0.505)", "--no-refine")
    assert "refine" not in plain and plain["satisfaction"]["upper"] == 0.0
