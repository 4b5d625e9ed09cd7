"""What a policy achieves, as the verifiers show it: the report ``iltl solve`` prints.

The learner's own figures are optima of its sampled belief graph (:class:`toolkit.learner.
LearnResult`'s ``graph_satisfaction`` and ``graph_value``), not figures of the policy it
returns. :func:`verify_policy` judges the returned policy itself:

* **satisfaction, sound bounds**: :func:`verification.exact.verify_exact` on the belief graph
  the policy reaches, within a time and node budget (``lower``/``upper``; the frontier counted
  as rejecting, then as accepting);
* **satisfaction, estimate**: :func:`verification.montecarlo.verify_montecarlo` on the true
  POMDP (its own sound interval and its horizon-rule estimate, each named as such);
* **discounted reward, estimate**: :func:`toolkit.evaluate.discounted_return` of the executed
  policy (a confidence interval widened by the truncation bound).

"""

from __future__ import annotations

import dataclasses
import time
from typing import Any

import numpy as np

from toolkit.checks import check_int, check_rng
from toolkit.errors import IltlError
from toolkit.evaluate import RewardEstimate, discounted_return
from toolkit.product import Product
from verification.result import VerificationResult


@dataclasses.dataclass(frozen=True)
class PolicyReport:
    """Verified figures of one policy, with the learner's own estimates beside them.

    ``lower``/``upper`` are the exact verifier's sound bounds on ``P(the policy's belief
    sequence satisfies the formula)``; ``montecarlo`` holds the simulation's interval and
    estimate; ``reward`` the discounted-return estimate. ``graph_satisfaction`` and
    ``graph_value`` (when a learner produced the policy) are the learner's estimates on its own
    graph, kept under their own names.
    """

    exact: VerificationResult
    montecarlo: VerificationResult | None
    reward: RewardEstimate | None
    graph_satisfaction: float | None = None
    graph_value: float | None = None
    seconds: float = 0.0

    @property
    def lower(self) -> float:
        return self.exact.lower

    @property
    def upper(self) -> float:
        return self.exact.upper

    @property
    def overstated(self) -> bool:
        """Whether the learner's graph estimate lies above the verified upper bound."""
        return self.graph_satisfaction is not None and self.graph_satisfaction > self.upper + 1e-9

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "satisfaction": {"lower": self.lower, "upper": self.upper,
                             "kind": "sound bounds (exact verification of the returned policy)",
                             "nodes": self.exact.nodes, "complete": self.exact.converged},
        }
        if self.montecarlo is not None:
            out["satisfaction_montecarlo"] = self.montecarlo.to_dict()
        if self.reward is not None:
            r = self.reward
            out["reward"] = {"estimate": r.mean, "lower": r.lower, "upper": r.upper,
                             "confidence": r.confidence, "runs": r.runs, "horizon": r.horizon,
                             "kind": "estimate (simulated discounted return of the policy)"}
        out["graph_satisfaction"] = self.graph_satisfaction
        out["graph_value"] = self.graph_value
        out["exact"] = self.exact.to_dict()
        out["verification_seconds"] = round(self.seconds, 4)
        return out

    def lines(self) -> list[str]:
        """The report as text lines, each figure with what it is."""
        ex = self.exact
        state = "complete" if ex.converged else f"{ex.details.get('frontier', '?')} unexplored"
        out = [f"satisfaction of the returned policy: sound bounds [{ex.lower:.6g}, "
               f"{ex.upper:.6g}] (exact verification, {ex.nodes} nodes, {state})"]
        mc = self.montecarlo
        if mc is not None:
            out.append(f"  Monte Carlo ({mc.runs} runs): sound {100 * mc.confidence:g}% "
                       f"interval [{mc.lower:.4g}, {mc.upper:.4g}], {mc.estimate_kind} "
                       f"estimate {mc.value:.4g}")
        if self.reward is not None:
            out.append(f"discounted reward of the returned policy: estimate {self.reward}")
        if self.graph_satisfaction is not None:
            out.append(f"learner's estimates on its own belief graph: satisfaction "
                       f"{self.graph_satisfaction:.6g}, value {self.graph_value:.6g}"
                       + ("  (ABOVE the verified upper bound: the graph's approximation "
                          "does not hold for the policy)" if self.overstated else ""))
        out.extend(f"  note: {n}" for n in ex.notes)
        return out

    def __str__(self) -> str:
        return "\n".join(self.lines())


def verify_policy(product: Product, policy: Any, *, rng: np.random.Generator,
                  max_seconds: float = 30.0, max_nodes: int = 200_000, runs: int = 1000,
                  horizon: int = 200, reward_runs: int = 500, learned: Any = None,
                  epsilon: Any = "optimal", exact: VerificationResult | None = None
                  ) -> PolicyReport:
    """Verify ``policy`` on ``product``: exact bounds within ``max_seconds`` (about 70% of it)
    and ``max_nodes``, then ``runs`` Monte Carlo runs of ``horizon`` steps and a discounted
    reward estimate from ``reward_runs`` runs (``runs = 0`` skips both). ``learned``, a
    :class:`toolkit.learner.LearnResult`, adds the learner's graph estimates beside the
    verified figures. ``exact``: an exact verification of this policy already made (then
    not repeated). ``rng`` is the only source of randomness."""
    from verification.exact import verify_exact
    from verification.montecarlo import verify_montecarlo

    check_rng(rng)
    check_int("runs", runs, 0)
    if not max_seconds > 0:
        raise IltlError(f"max_seconds = {max_seconds!r}: must be positive")
    t0 = time.perf_counter()
    if exact is None:
        exact = verify_exact(product, policy, epsilon=epsilon, max_nodes=max_nodes,
                             max_seconds=0.7 * max_seconds, compare_max=False)
    mc = reward = None
    if runs > 0:
        mc_rng, r_rng = rng.spawn(2)
        mc = verify_montecarlo(product, policy, rng=mc_rng, epsilon=epsilon, runs=runs,
                               horizon=horizon)
        if reward_runs >= 2:
            reward = discounted_return(product, policy, rng=r_rng, runs=reward_runs,
                                       horizon=horizon)
    return PolicyReport(
        exact, mc, reward,
        None if learned is None else float(learned.graph_satisfaction),
        None if learned is None else float(learned.graph_value),
        time.perf_counter() - t0,
    )


__all__ = ["PolicyReport", "verify_policy"]
