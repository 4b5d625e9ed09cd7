"""Discounted reward of a policy on the product, estimated by simulating the true POMDP.

The reward half of the lexicographic objective (``docs/corrections.md``, section 6): the
satisfaction half is the verifier's job (:mod:`verification`). Runs are simulated with the
hidden state drawn by :class:`toolkit.simulate.Simulator`, the belief tracked by the Bayes
filter and the LDBA by the label of the belief being left, exactly as the policy would run:
the closed loop of :func:`toolkit.simulate.simulate`, batched over runs.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from toolkit.checks import check_int, check_open_unit, check_rng
from toolkit.policy import EpsilonRule
from toolkit.product import Product
from toolkit.simulate import simulate


@dataclasses.dataclass(frozen=True)
class RewardEstimate:
    """Mean discounted return over ``runs`` runs of ``horizon`` steps.

    ``lower``/``upper`` is a normal-approximation interval at ``confidence`` widened by
    ``truncation``, the most the steps after the horizon can add or take away
    (``gamma^H * max|R| / (1 - gamma)``).
    """

    mean: float
    stderr: float
    lower: float
    upper: float
    confidence: float
    runs: int
    horizon: int
    truncation: float

    def __str__(self) -> str:
        return (f"{self.mean:.4g} (±{self.upper - self.mean:.2g} at "
                f"{100 * self.confidence:g}%, {self.runs} runs of {self.horizon} steps)")


def discounted_return(product: Product, policy: Any, *, rng: np.random.Generator,
                      runs: int = 1000, horizon: int = 200, confidence: float = 0.99,
                      epsilon: EpsilonRule = "first") -> RewardEstimate:
    """Estimate ``E[sum_t gamma^t r_t]`` of ``policy`` from ``(p0, q0)`` (the paper's eq.
    "objective"), by ``runs`` simulated runs of ``horizon`` steps
    (:func:`toolkit.simulate.simulate`, all runs at once).

    Epsilon-moves cost no time and earn no reward; for policies that do not choose them the
    ``epsilon`` rule decides (it cannot change the reward of a belief policy).
    """
    n = check_int("runs", runs, 2)
    h = check_int("horizon", horizon, 1)
    c = check_open_unit("confidence", confidence)
    check_rng(rng)
    model = product.model
    total = simulate(product, policy, rng, runs=n, horizon=h, epsilon=epsilon).returns
    from scipy.stats import norm

    gamma = model.discount
    mean = float(total.mean())
    se = float(total.std(ddof=1) / math.sqrt(n))
    z = float(norm.ppf(0.5 + c / 2))
    rmax = float(np.abs(model.R).max())
    trunc = gamma**h * rmax / (1 - gamma) if gamma < 1 else math.inf
    return RewardEstimate(mean, se, mean - z * se - trunc, mean + z * se + trunc, c, n, h, trunc)
