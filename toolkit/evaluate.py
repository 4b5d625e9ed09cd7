"""Discounted reward of a policy on the product, estimated by simulating the true POMDP.

The reward half of the lexicographic objective (``docs/corrections.md``, section 6): the
satisfaction half is the verifier's job (:mod:`verification`). Runs are simulated with the
hidden state drawn by :class:`toolkit.simulate.Simulator`, the belief tracked by the Bayes
filter and the LDBA by the label of the belief being left, exactly as the policy would run.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from toolkit import belief
from toolkit.errors import IltlError
from toolkit.policy import EpsilonRule, as_controller
from toolkit.product import SINK, Product
from toolkit.simulate import Simulator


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


def discounted_return(
    product: Product,
    policy: Any,
    *,
    rng: np.random.Generator,
    runs: int = 1000,
    horizon: int = 200,
    confidence: float = 0.99,
    epsilon: EpsilonRule = "first",
) -> RewardEstimate:
    """Estimate ``E[sum_t gamma^t r_t]`` of ``policy`` from ``(p0, q0)`` (the paper's eq.
    "objective"), by ``runs`` simulated runs of ``horizon`` steps.

    Epsilon-moves cost no time and earn no reward; for policies that do not choose them the
    ``epsilon`` rule decides (it cannot change the reward of a belief policy).
    """
    if runs < 2 or horizon < 1:
        raise IltlError(f"runs must be >= 2 and horizon >= 1, got runs={runs}, horizon={horizon}")
    if not 0 < confidence < 1:
        raise IltlError(f"confidence must be in (0, 1), got {confidence}")
    if not isinstance(rng, np.random.Generator):
        raise IltlError("rng must be a numpy Generator (np.random.default_rng(seed))")
    model = product.model
    ctrl = as_controller(policy, product, epsilon=epsilon)
    sim = Simulator(model)
    gamma = model.discount
    A = model.n_actions
    states = sim.initial_states(runs, rng)
    B = np.tile(model.p0, (runs, 1))
    Q = np.full(runs, product.initial_state, dtype=np.int64)
    M: list[Any] = [ctrl.memory0] * runs
    total = np.zeros(runs)
    for t in range(horizon):
        if ctrl.vectorised:
            acts = ctrl.act_batch(B, Q)
        else:
            acts = np.empty(runs, dtype=np.int64)
            for i in range(runs):
                # at most one epsilon-move per LDBA state: they only lead forward
                for _ in range(len(product.epsilon_actions) + 1):
                    a = ctrl.act(B[i], int(Q[i]), M[i])
                    if a < A:
                        break
                    Q[i] = product.epsilon_actions[a - A][1]
                    M[i] = ctrl.next_memory(M[i], a, -1)
                else:
                    raise IltlError("the policy keeps choosing epsilon-moves without acting")
                acts[i] = a
        out = sim.step(states, acts, rng)
        total += gamma**t * out.reward
        alive = Q != SINK
        Q2 = Q.copy()
        if alive.any():
            Q2[alive] = product.automaton_step(Q[alive], B[alive])
        for a in np.unique(acts):
            sel = acts == a
            B[sel] = belief.update(model, B[sel], int(a), out.observation[sel])
        if ctrl.has_memory:
            M = [ctrl.next_memory(m, int(a), int(o))
                 for m, a, o in zip(M, acts, out.observation, strict=True)]
        Q = Q2
        states = out.state
    from scipy.stats import norm

    mean = float(total.mean())
    se = float(total.std(ddof=1) / math.sqrt(runs))
    z = float(norm.ppf(0.5 + confidence / 2))
    rmax = float(np.abs(model.R).max())
    trunc = gamma**horizon * rmax / (1 - gamma) if gamma < 1 else math.inf
    return RewardEstimate(mean, se, mean - z * se - trunc, mean + z * se + trunc, confidence,
                          runs, horizon, trunc)
