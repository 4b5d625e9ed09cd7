"""Monte Carlo's figures are what their names say (issue 10, item 5).

``lower``/``upper`` of a Monte Carlo result are a sound confidence interval for
``P(the belief sequence satisfies the formula)``: runs decided exactly count as decided, every
other run counts as failing for the lower end and as satisfying for the upper end. The
horizon rule's figure is an estimate and is named as one (``estimate``, ``estimate_kind``).

The reproducer is a one-action two-state chain whose belief ``b_t(s0) = 1/2 + 1/2 r^t`` falls
below the threshold of ``G (P(s0) > threshold)`` only after thousands of steps: the formula
is false on every run (the truth is 0) while the horizon rule, looking at 100 steps, accepts
every run.
"""

from __future__ import annotations

import json
from typing import Any

import numpy as np
import pytest

from automata.translator import translate
from toolkit import belief as _belief
from toolkit.model import POMDP
from toolkit.policy import BeliefPolicy
from toolkit.product import product
from verification.exact import verify_exact
from verification.montecarlo import verify_montecarlo
from verification.result import VerificationResult
from verification.stats import clopper_pearson, wilson

FLIP = 1e-3  # the chain's switching probability: the belief approaches 1/2 at rate 1 - 2 FLIP
RATE = 1.0 - 2.0 * FLIP


def _chain() -> POMDP:
    """Two states, one action, one observation: the belief evolves deterministically."""
    T = np.array([[1.0 - FLIP, FLIP], [FLIP, 1.0 - FLIP]])
    return POMDP.create(["s0", "s1"], ["go"], ["o"], [T], np.ones((1, 2, 1)),
                        np.zeros((1, 2)), 0.9, [1.0, 0.0])


def _threshold(crossing: int) -> float:
    """A threshold that ``b_t(s0)`` stays above for ``t < crossing`` and falls to at
    ``crossing`` (halfway between ``b_{crossing-1}`` and ``b_crossing``)."""
    return 0.5 + 0.5 * RATE ** (crossing - 0.5)


def _first_time_at_or_below(model: POMDP, threshold: float, limit: int) -> int | None:
    """The first step whose belief has ``P(s0) <= threshold``, by the Bayes filter itself."""
    b = model.p0.copy()
    for t in range(limit):
        if b[0] <= threshold:
            return t
        b = _belief.update(model, b, 0, 0)
    return None


#: The only action, for every belief (with a batch form: all runs at once).
GO = BeliefPolicy(lambda b: 0, lambda B: np.zeros(len(B), dtype=np.int64), "go")


def _mc(prod, **kw) -> VerificationResult:
    return verify_montecarlo(prod, GO, progress=False, **kw)


# -- the reproducer --------------------------------------------------------------------------


def test_late_crossing_the_headline_interval_contains_the_truth() -> None:
    """Before: ``[0.9998, 1]`` (the horizon rule's judgement) with truth 0. After: the sound
    interval ``[0, 1]`` (no run is decided within 100 steps), the horizon rule's 1 named as an
    estimate."""
    model = _chain()
    theta = _threshold(3000)
    assert _first_time_at_or_below(model, theta, 4000) == 3000  # G fails at t = 3000: truth 0
    prod = product(model, translate(f"G (P(s0) > {theta!r})"))
    r = _mc(prod, rng=np.random.default_rng(0), horizon=100)  # Okamoto runs: 26492
    truth = 0.0
    assert r.lower <= truth <= r.upper, (r.lower, r.upper)
    assert (r.lower, r.upper) == (0.0, 1.0)
    n = r.runs
    assert n == 26492 and r.details["judged_by_horizon"] == n
    # the heuristic figure keeps a name that says what it is
    assert r.estimate == 1.0 and r.value == r.estimate
    assert r.estimate_kind is not None and "horizon rule" in r.estimate_kind
    assert "last 50 of 100 steps" in r.estimate_kind
    lo, hi = clopper_pearson(n, n, 0.99)
    assert r.estimate_interval == (lo, hi) and lo > 0.9997  # the old headline, renamed
    d = json.loads(r.to_json())
    assert (d["lower"], d["upper"], d["estimate"]) == (0.0, 1.0, 1.0)
    assert "horizon rule" in d["estimate_kind"] and "estimate" in d["value_kind"]
    assert "sound" in d["bounds_kind"] and d["estimate_interval"] == [lo, hi]
    head = str(r).splitlines()[0]
    assert "P(satisfy) in [0, 1]" in head and "sound" in head
    assert "horizon-rule estimate 1 (heuristic)" in head
    assert "0.9998" not in head  # the judgement's interval is not the headline


@pytest.mark.parametrize("crossing", [300, 1500, 3000, 10_000])
@pytest.mark.parametrize("horizon", [50, 100, 250])
def test_other_crossings_and_horizons(crossing: int, horizon: int) -> None:
    model = _chain()
    theta = _threshold(crossing)
    assert _first_time_at_or_below(model, theta, crossing + 10) == crossing
    prod = product(model, translate(f"G (P(s0) > {theta!r})"))
    r = _mc(prod, rng=np.random.default_rng(crossing + horizon), runs=3000, horizon=horizon)
    assert r.lower <= 0.0 <= r.upper
    assert r.estimate == 1.0  # the horizon rule is wrong on every run here, and says so
    assert r.details["interval_horizon_free"] == [r.lower, r.upper]


def test_a_horizon_past_the_crossing_decides_every_run() -> None:
    model = _chain()
    theta = _threshold(1500)
    prod = product(model, translate(f"G (P(s0) > {theta!r})"))
    r = _mc(prod, rng=np.random.default_rng(1), runs=500, horizon=1600)
    assert r.details["rejected_exactly"] == 500 and r.details["judged_by_horizon"] == 0
    assert r.lower == 0.0 and r.upper == pytest.approx(clopper_pearson(0, 500, 0.99)[1])
    assert r.upper < 0.011 and r.estimate == 0.0
    assert "every run decided exactly" in str(r).splitlines()[0]


def test_a_threshold_below_the_limit_is_true_and_stays_undecided() -> None:
    """``P(s0)`` tends to 1/2 from above: ``G (P(s0) > 0.49)`` holds on every run (truth 1),
    which no finite prefix proves."""
    model = _chain()
    assert _first_time_at_or_below(model, 0.49, 20_000) is None
    prod = product(model, translate("G (P(s0) > 0.49)"))
    r = _mc(prod, rng=np.random.default_rng(2), runs=2000, horizon=200)
    assert r.lower <= 1.0 <= r.upper and (r.lower, r.upper) == (0.0, 1.0)
    assert r.estimate == 1.0


def test_exact_is_unchanged_and_says_what_value_is() -> None:
    model = _chain()
    prod = product(model, translate("F (P(s0) < 0.9)"))
    ex = verify_exact(prod, GO)
    assert ex.lower == ex.upper == ex.value == 1.0 and ex.estimate is None
    d = ex.to_dict()
    assert "estimate" not in d and "sound" in d["bounds_kind"]
    assert "sound bounds" in str(ex)


# -- exact decisions: narrow sound intervals that cover the exact value ------------------------

GO_ON, TO_GOAL, TO_HAZARD = 0.8, 0.15, 0.05


def _exits() -> POMDP:
    """``run`` moves on to ``goal`` or ``hazard`` (both absorbing, both seen exactly)."""
    T = np.array([[GO_ON, TO_GOAL, TO_HAZARD], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    return POMDP.create(["run", "goal", "hazard"], ["go"], ["o-run", "o-goal", "o-hazard"],
                        [T], np.eye(3)[None], np.zeros((1, 3)), 0.9, [1.0, 0.0, 0.0])


REACH_GOAL = TO_GOAL / (TO_GOAL + TO_HAZARD)  # 0.75


@pytest.mark.parametrize(
    "formula",
    [
        "(P(hazard) < 0.5) U (P(goal) > 0.5)",  # decided by an accepting sink / a dead end
        "F G (P(goal) > 0.5)",  # decided once the belief is absorbing (a point mass, stuck)
        "F G (P(hazard) < 0.5) & F (P(goal) > 0.5)",
    ],
)
def test_coverage_of_the_sound_interval_over_seeds(formula: str) -> None:
    model = _exits()
    prod = product(model, translate(formula))
    ex = verify_exact(prod, GO)
    assert ex.lower == pytest.approx(REACH_GOAL, abs=1e-12)
    assert ex.upper == pytest.approx(REACH_GOAL, abs=1e-12)
    covered = 0
    for seed in range(100):
        r = _mc(prod, rng=np.random.default_rng([7, seed]), runs=400, horizon=60)
        assert r.details["judged_by_horizon"] == 0  # 0.8^60: every run decided exactly
        assert r.estimate == r.details["accepted_exactly"] / 400
        assert r.upper - r.lower < 0.2  # narrow: every run counts
        covered += r.lower <= ex.lower <= r.upper
    assert covered >= 97  # 99% confidence: about 1 miss expected


def test_coverage_with_undecided_runs_counted_both_ways() -> None:
    """A horizon of 4 leaves 0.8^4 = 41% of the runs undecided: the sound interval is wide but
    still covers the exact value; the horizon rule (which rejects them all) would not."""
    model = _exits()
    prod = product(model, translate("F G (P(goal) > 0.5)"))
    ex = verify_exact(prod, GO)
    covered = estimate_covered = 0
    for seed in range(100):
        r = _mc(prod, rng=np.random.default_rng([8, seed]), runs=400, horizon=4, window=2)
        assert r.details["judged_by_horizon"] > 100
        covered += r.lower <= ex.lower <= r.upper
        assert r.estimate_interval is not None
        lo, hi = r.estimate_interval
        estimate_covered += lo <= ex.lower <= hi
    assert covered >= 98
    assert estimate_covered == 0  # the heuristic's interval is about something else


def test_wilson_picks_the_estimate_interval_the_bounds_stay_clopper_pearson() -> None:
    model = _exits()
    prod = product(model, translate("F G (P(goal) > 0.5)"))
    r = _mc(prod, rng=np.random.default_rng(3), runs=300, horizon=3, interval="wilson")
    d = r.details
    n = r.runs
    assert (r.lower, r.upper) == (clopper_pearson(d["accepted_exactly"], n, 0.99)[0],
                                  clopper_pearson(n - d["rejected_exactly"], n, 0.99)[1])
    k = d["accepted_exactly"] + d["accepted_by_horizon"]
    assert r.estimate_interval == wilson(k, n, 0.99)
    assert r.parameters["interval"] == "wilson"


# -- parameters.epsilon says who chose the jumps -----------------------------------------------


class _JumpAtGoal:
    """A policy with act(b, q): it takes the epsilon-jump itself, once it is sure of the goal."""

    def __init__(self, prod) -> None:
        self.prod = prod

    def act(self, b, q):
        eps = self.prod.epsilon_actions_at(q)
        return eps[0] if eps and b[1] == 1.0 else 0


def test_epsilon_parameter_names_who_resolves_the_jumps() -> None:
    model = _exits()
    prod = product(model, translate("F G (P(goal) > 0.5)"))
    assert prod.epsilon_actions  # the formula has jumps to resolve
    common: dict[str, Any] = {"runs": 400, "horizon": 60}
    opt = _mc(prod, rng=np.random.default_rng(0), **common)
    assert opt.parameters["epsilon"] == "optimal"
    never = _mc(prod, epsilon="never", rng=np.random.default_rng(0), **common)
    assert never.parameters["epsilon"] == "never" and never.upper < 0.02  # never jumps: 0
    own = verify_montecarlo(prod, _JumpAtGoal(prod), progress=False,
                            rng=np.random.default_rng(0), **common)
    assert own.parameters["epsilon"] == "policy"  # not "optimal": the policy jumps itself
    # one tracked automaton run: decided once the belief is absorbing and the jump is taken
    assert own.details["judged_by_horizon"] == 0
    assert own.lower <= REACH_GOAL <= own.upper and own.upper - own.lower < 0.15


# -- the demo's verdict rests on sound bounds ----------------------------------------------------


def _result(method: str, lower: float, upper: float, estimate: float | None = None
            ) -> VerificationResult:
    return VerificationResult(method=method, value=lower if estimate is None else estimate,
                              lower=lower, upper=upper,
                              confidence=1.0 if method == "exact" else 0.99, seconds=0.0,
                              estimate=estimate, estimate_kind=None if estimate is None else
                              "horizon rule (accepting in the last 100 of 1000 steps)")


def test_demo_verdict_uses_sound_bounds_not_estimates() -> None:
    from toolkit.demo import agree, verdict

    unknown = _result("exact", 0.0, 1.0)
    # estimates far apart, sound intervals overlapping: no verdict
    a_mc, b_mc = _result("montecarlo", 0.6, 0.99, 0.97), _result("montecarlo", 0.7, 0.9, 0.8)
    assert "not told apart" in verdict(unknown, a_mc, unknown, b_mc)
    # sound Monte Carlo intervals disjoint: a verdict, and it says what it rests on
    a_mc = _result("montecarlo", 0.91, 0.99, 0.95)
    v = verdict(unknown, a_mc, unknown, b_mc)
    assert "more often" in v and "sound bounds disjoint" in v
    assert "LESS often" in verdict(unknown, b_mc, unknown, a_mc)
    # exact bounds decide first; intersected with Monte Carlo they can decide too
    assert "exact bounds disjoint" in verdict(_result("exact", 0.5, 0.6), a_mc,
                                              _result("exact", 0.1, 0.2), b_mc)
    tight = _result("exact", 0.0, 0.65)
    assert "more often" in verdict(unknown, _result("montecarlo", 0.66, 0.9, 0.7), tight,
                                   _result("montecarlo", 0.5, 0.95, 0.6))
    # the exit status checks something that can fail: exact and Monte Carlo must overlap
    assert agree(tight, _result("montecarlo", 0.6, 0.7, 0.65))
    assert not agree(tight, _result("montecarlo", 0.7, 0.8, 0.75))
