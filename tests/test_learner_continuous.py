"""The learner on a continuous belief space: the demo's noisy grid world and the paper's formula.

Its reachable beliefs are not finite (noisy position sensor), so the learner's graph is a coarse
abstraction and its Q_p an approximation. The judge is independent of it: Monte Carlo
verification (horizon 200) with a fixed seed and a one-sided 99% Clopper-Pearson bound. In
``exits_gridworld`` hazard and goal end the task, so the satisfaction probability is that of
reaching the goal; the heuristic "north, then east, then stay" reaches about 0.85 there.
"""

from __future__ import annotations

import time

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
    t0 = time.perf_counter()
    res = learn(P, rng=np.random.default_rng(0), max_seconds=10)
    assert time.perf_counter() - t0 < 10 + 5  # the budget holds (final values included)
    runs = 400
    v = verify_montecarlo(P, as_controller(res.policy, P), runs=runs, horizon=200,
                          rng=np.random.default_rng(11), confidence=0.98)
    # the two-sided 98% interval's lower end is the one-sided 99% Clopper-Pearson bound
    assert v.lower >= 0.9, v
    h = verify_montecarlo(P, go_to_goal(model), runs=runs, horizon=200,
                          rng=np.random.default_rng(11), confidence=0.98)
    assert v.lower > h.upper  # significantly better than the heuristic
    # the learner's own estimate is an approximation, but not a vacuous one
    assert abs(res.satisfaction - v.value) <= 0.1, (res.satisfaction, v.value)
    assert res.qp == "two-discount"  # the graph never closes: no exact Q_p
