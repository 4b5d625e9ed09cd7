"""The learner on a continuous belief space: the demo's noisy grid world and the paper's formula.

Its reachable beliefs are not finite (noisy position sensor), so the learner's graph is a coarse
abstraction and its Q_p an approximation. The judge is independent of it: Monte Carlo
verification (horizon 1000, where every run is decided in the absorbing goal or hazard) with a
fixed seed and a one-sided 99% Clopper-Pearson bound. In
``exits_gridworld`` hazard and goal end the task, so the satisfaction probability is that of
reaching the goal; the heuristic "north, then east, then stay" reaches about 0.85 there.
"""

from __future__ import annotations

import numpy as np

from automata.translator import translate
from toolkit.demo import go_to_goal
from toolkit.domains import exits_gridworld
from toolkit.learner import learn
from toolkit.policy import as_controller
from toolkit.product import product
from verification.montecarlo import verify_montecarlo

PAPER = "F G (P(hazard) < 0.1) | F G (P(goal) > 0.8)"


def test_noisy_grid_world_paper_formula() -> None:
    model = exits_gridworld()
    P = product(model, translate(PAPER))
    # budgets in nodes and sweeps, not seconds, so that the policy does not depend on the
    # machine's load (the time budget is measured in benchmarks/learner_grid.py)
    res = learn(P, rng=np.random.default_rng(0), max_seconds=600, max_nodes=8000, sweeps=2)
    assert "stopped recording new beliefs at max_nodes = 8000" in res.notes
    runs = 400
    # horizon 1000. Runs that end in the absorbing goal or hazard are decided exactly; the
    # others (a policy may also satisfy F G (P(hazard) < 0.1) by keeping away from the hazard)
    # count both ways in the sound interval and are judged by the horizon rule in the estimate
    v = verify_montecarlo(P, as_controller(res.policy, P), runs=runs, horizon=1000,
                          rng=np.random.default_rng(11), confidence=0.98)
    h = verify_montecarlo(P, go_to_goal(model), runs=runs, horizon=1000,
                          rng=np.random.default_rng(11), confidence=0.98)
    assert v.lower <= v.estimate <= v.upper and h.lower <= h.estimate <= h.upper
    assert v.details["accepted_exactly"] >= 0.4 * runs  # sound: at least this many satisfy
    assert v.lower >= 0.4
    # by the horizon-rule estimate (named so: not a bound), significantly better than the
    # heuristic, whose runs all end in the goal or the hazard
    assert v.estimate_interval[0] >= 0.9, v
    assert v.estimate_interval[0] > h.estimate_interval[1]
    # the learner's own estimate is an approximation, but not a vacuous one
    assert abs(res.graph_satisfaction - v.estimate) <= 0.1, (res.graph_satisfaction, v.estimate)
    assert res.qp == "two-discount"  # the graph never closes: no exact Q_p
